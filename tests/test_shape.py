import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from imagehead import InputError, load_visemes, shape_model
from imagehead.shape import fit_shape_model


def test_sample_face_model():
    v = load_visemes()
    model = shape_model(v)
    share = model.explained_variance_ratio
    # The fewest components reaching 99%: a handful.
    assert 2 <= model.n_components <= 5
    assert share.sum() >= 0.99 and share[:-1].sum() < 0.99
    assert np.all(np.diff(model.variances) <= 0)
    # The first component is mouth opening: it follows the inner-lip gap.
    gap = v.points[:, v.names.index("lower_inner_mid"), 1] - v.points[:, v.names.index("upper_inner_mid"), 1]
    assert abs(np.corrcoef(model.project(v.points)[:, 0], gap)[0, 1]) > 0.95
    # ... and the second is rounding against spreading: it follows mouth width.
    width = v.points[:, v.names.index("mouth_corner_r"), 0] - v.points[:, v.names.index("mouth_corner_l"), 0]
    assert abs(np.corrcoef(model.project(v.points)[:, 1], width)[0, 1]) > 0.9
    # Fixed anchors do not move in any mode.
    assert np.allclose(model.components.reshape(model.n_components, -1, 2)[:, v.fixed], 0, atol=1e-9)


def test_variance_and_component_count_are_configurable():
    v = load_visemes()
    assert shape_model(v, variance=0.9).n_components == 2
    assert shape_model(v, n_components=6).n_components == 6
    full = shape_model(v, variance=1.0)
    assert full.n_components == 9  # ten visemes span nine directions (the blink image is not one of them)
    speech = v.points[[v.index(label) for label in v.labels if label != "blink"]]
    assert np.allclose(full.reconstruct(full.project(speech)), speech, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(2, 8), st.integers(3, 10), st.just(2)),
              elements=st.floats(-500, 500, allow_nan=False, allow_subnormal=False)))
def test_pca_properties(data):
    try:
        model = fit_shape_model(data, variance=1.0)
    except InputError:
        assert np.ptp(data, axis=0).max() <= 1e-5 * max(1.0, np.abs(data).max())
        return
    c = model.components
    assert np.allclose(c @ c.T, np.eye(model.n_components), atol=1e-8)
    assert np.allclose(model.reconstruct(model.project(data)), data, atol=1e-6 * max(1.0, np.abs(data).max()))
    assert model.explained_variance_ratio.sum() == pytest.approx(1.0, abs=1e-9)
    # The same data gives the same model, signs included.
    again = fit_shape_model(data.copy(), variance=1.0)
    assert np.array_equal(again.components, model.components)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"variance": 0}, r"variance=0 must be in \(0, 1\]"),
    ({"variance": 1.5}, "must be in"),
    ({"n_components": 0}, "n_components=0 must be an integer from 1 to"),
    ({"n_components": 12}, "from 1 to 9"),
])
def test_bad_model_sizes(kwargs, message):
    with pytest.raises(InputError, match=message):
        shape_model(load_visemes(), **kwargs)


def test_too_little_data():
    with pytest.raises(InputError, match="at least two example geometries"):
        fit_shape_model(np.zeros((1, 5, 2)))
    with pytest.raises(InputError, match="all the same"):
        fit_shape_model(np.ones((3, 5, 2)))
    model = fit_shape_model(np.random.default_rng(0).normal(size=(4, 5, 2)))
    with pytest.raises(InputError, match="geometry has shape"):
        model.project(np.zeros((6, 2)))
    with pytest.raises(InputError, match="params have 1 components"):
        model.reconstruct(np.zeros(1)) if model.n_components != 1 else model.reconstruct(np.zeros(2))


def test_modes_picture_keeps_legend_and_labels_off_the_data(tmp_path):
    import matplotlib.pyplot as plt

    from imagehead.display import _modes_figure, plot_modes

    v = load_visemes()
    model = shape_model(v)
    fig = _modes_figure(model, v, n_modes=4)
    try:
        *modes, bars = fig.axes
        assert len(modes) == 8
        legend = bars.get_legend()
        assert [t.get_text() for t in legend.get_texts()] == ["cumulative", "component"]
        box = legend.get_window_extent()
        assert not any(box.overlaps(ax.get_window_extent()) for ax in fig.axes)
        assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1
        # The bar chart's axis label stands clear of the mode panels beside it.
        label = bars.yaxis.label.get_window_extent()
        assert not any(label.overlaps(ax.get_window_extent()) for ax in modes)
    finally:
        plt.close(fig)
    plot_modes(model, v, tmp_path / "modes.png")
    assert (tmp_path / "modes.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
