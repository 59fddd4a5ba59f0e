"""Pictures of the shape model and of trajectories (matplotlib, imported here only)."""

import numpy as np

from ._io import atomic_path
from .visemes.template import CONTOURS

__all__ = ["plot_modes", "plot_track"]

_GROUP_COLOURS = {"outer_lip": "#c0392b", "inner_lip": "#8e44ad", "jaw": "#2c7fb8", "cheek": "#31a354",
                  "nose": "#7f7f7f", "eye": "#7f7f7f", "brow": "#7f7f7f", "outline": "#7f7f7f",
                  "anchor": "#bdbdbd"}
_CONTOUR_GROUP = {"outer_lip": "outer_lip", "inner_lip": "inner_lip", "jaw": "jaw", "nose": "nose",
                  "nostrils": "nose", "eye_l": "eye", "eye_r": "eye"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _draw_geometry(ax, visemes, points, *, colour=None, alpha=1.0, linewidth=1.6):
    index = {name: i for i, name in enumerate(visemes.names)}
    for contour, names in CONTOURS.items():
        if all(n in index for n in names):
            xy = points[[index[n] for n in names]]
            ax.plot(xy[:, 0], xy[:, 1], "-", color=colour or _GROUP_COLOURS[_CONTOUR_GROUP[contour]],
                    alpha=alpha, linewidth=linewidth)
    moving = ~visemes.fixed
    ax.scatter(points[moving, 0], points[moving, 1], s=6, color=colour or "#222222", alpha=alpha, zorder=3)


def _mouth_box(visemes, geometries, margin=0.25):
    """Return a square view (x0, x1, y1, y0) around everything that moves in `geometries`."""
    moving = geometries[:, ~visemes.fixed].reshape(-1, 2)
    lo, hi = moving.min(axis=0), moving.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo).max() * (1 + margin)
    return centre[0] - half, centre[0] + half, centre[1] + half, centre[1] - half


def plot_modes(model, visemes, path, *, n_modes=4):
    """Draw each principal component as mean +/- 3 sqrt(lambda), thesis fig. 6.5.

    Top row: mean + 3 sqrt(lambda_i); bottom row: mean - 3 sqrt(lambda_i); the
    mean in grey under each. A bar chart gives each component's share of the
    variance and the cumulative share.

    Parameters
    ----------
    model : ShapeModel
    visemes : VisemeSet
        For the landmark names and contours, and the rest image behind.
    path : str or os.PathLike
        PNG to write (atomically).
    n_modes : int
        Components to draw (at most the model's).
    """
    plt = _pyplot()
    n = min(n_modes, model.n_components)
    fig = plt.figure(figsize=(3.0 * n + 3.6, 6.4), dpi=110)
    grid = fig.add_gridspec(2, n + 1, width_ratios=[1] * n + [1.2], wspace=0.08, hspace=0.12)
    mean = model.mean
    shapes = []
    for i in range(n):
        step = np.zeros(model.n_components)
        step[i] = 3.0 * np.sqrt(model.variances[i])
        shapes.append((model.reconstruct(step), model.reconstruct(-step)))
    box = _mouth_box(visemes, np.array([s for pair in shapes for s in pair]))
    rest = visemes.image(visemes.rest)
    share = model.explained_variance_ratio
    for i, (plus, minus) in enumerate(shapes):
        for row, (shape, sign) in enumerate(((plus, "+"), (minus, "-"))):
            ax = fig.add_subplot(grid[row, i])
            ax.imshow(np.clip(rest, 0, 1), alpha=0.35, extent=(0, visemes.width, visemes.height, 0))
            _draw_geometry(ax, visemes, mean, colour="#9e9e9e", alpha=0.8, linewidth=1.0)
            _draw_geometry(ax, visemes, shape)
            ax.set_xlim(box[0], box[1])
            ax.set_ylim(box[2], box[3])
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(f"mode {i + 1}: {100 * share[i]:.1f}%", fontsize=11)
            ax.text(0.03, 0.05, f"mean {sign} 3\u221a\u03bb{i + 1}", transform=ax.transAxes, fontsize=8)
    ax = fig.add_subplot(grid[:, n])
    k = np.arange(1, model.n_components + 1)
    ax.bar(k, 100 * share, color="#2c7fb8", label="component")
    ax.plot(k, 100 * np.cumsum(share), "o-", color="#d95f0e", label="cumulative")
    ax.axhline(99, color="#636363", linestyle=":", linewidth=1)
    ax.set_xticks(k)
    ax.set_ylim(0, 105)
    ax.set_xlabel("component")
    ax.set_ylabel("% of variance")
    ax.set_title(f"{model.n_components} components, {100 * share.sum():.2f}%", fontsize=11)
    ax.legend(loc="center right", fontsize=8)
    fig.suptitle(f"Shape model of {visemes.root.name}: {len(visemes)} visemes, {len(visemes.names)} landmarks",
                 fontsize=12)
    _save(fig, path)


def plot_track(track, targets, utterance, path, *, n_components=3, visemes=None, ranges=None):
    """Draw trajectories of the first components with the phones along time (thesis fig. 5.6).

    Parameters
    ----------
    track : Track
    targets : Targets
        Drawn as dots at their times and values.
    utterance : Utterance
        Its phones label the time axis; its audio, if any, is drawn on top.
    path : str or os.PathLike
        PNG to write (atomically).
    n_components : int
    visemes : VisemeSet, optional
        When given, the inner-lip opening (from the reconstructed geometry)
        is drawn too.
    ranges : (n_targets, n_components, 2) ndarray, optional
        Lower and upper bounds per target, drawn as bars.
    """
    plt = _pyplot()
    k = min(n_components, track.params.shape[1])
    gap = None
    if visemes is not None and {"upper_inner_mid", "lower_inner_mid"} <= set(visemes.names):
        geometry = track.geometry()
        gap = (geometry[:, visemes.names.index("lower_inner_mid"), 1]
               - geometry[:, visemes.names.index("upper_inner_mid"), 1])
    rows = k + (gap is not None) + (utterance.audio is not None)
    fig, axes = plt.subplots(rows, 1, figsize=(max(8.0, 3.2 * utterance.duration + 2), 1.7 * rows + 0.8),
                             dpi=110, squeeze=False)
    axes = list(axes[:, 0])
    if utterance.audio is not None:
        ax = axes.pop(0)
        audio = utterance.audio if utterance.audio.ndim == 1 else utterance.audio.mean(axis=1)
        step = max(1, len(audio) // 4000)
        ax.plot(np.arange(0, len(audio), step) / utterance.sr, audio[::step], color="#636363", linewidth=0.5)
        ax.set_ylabel("audio", fontsize=9)
        ax.set_yticks([])
    panels = [(f"b{i + 1}", track.params[:, i], targets.params[:, i], i) for i in range(k)]
    if gap is not None:
        panels.append(("lip gap\n(px)", gap, None, None))
    for ax, (name, values, target_values, component) in zip(axes, panels, strict=True):
        for start in utterance.starts[1:]:
            ax.axvline(start, color="#d9d9d9", linewidth=0.6, zorder=0)
        ax.plot(track.times, values, color="#2c7fb8", linewidth=1.6, label=track.engine)
        if target_values is not None:
            ax.plot(targets.times, target_values, "o", color="#d95f0e", markersize=3.5, label="targets")
            if ranges is not None:
                ax.vlines(targets.times, ranges[:, component, 0], ranges[:, component, 1], color="#d95f0e",
                          alpha=0.5, linewidth=3)
        ax.set_ylabel(name, fontsize=9)
    axes[0].legend(loc="upper right", fontsize=8, ncol=2)
    bottom = axes[-1]
    bottom.set_xticks(utterance.centres, utterance.phones, fontsize=7)
    bottom.tick_params(axis="x", length=0)
    bottom.set_xlabel("phones (time in seconds above)")
    span = (min(track.times[0], utterance.bounds[0]), max(track.times[-1], utterance.bounds[-1]))
    for ax in axes:
        ax.set_xlim(*span)
    fig.suptitle(f"{track.engine} trajectories, {track.fps:g} fps", fontsize=11)
    fig.tight_layout()
    _save(fig, path)


def _save(fig, path):
    plt = _pyplot()
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)
