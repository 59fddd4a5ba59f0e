"""Retargeting captured motion onto a viseme set (thesis 4.4.2): imagehead.capture.retarget, render --motion."""

import numpy as np
import pytest
import soundfile
from click.testing import CliRunner

import imagehead
from imagehead.capture import Capture, read_capture, write_capture
from imagehead.capture.retarget import (
    HYSTERESIS,
    MIN_SHARED_MOVING,
    frame_images,
    motion_targets,
    neutral_frame,
    retarget,
    retarget_points,
)
from imagehead.cli import main
from imagehead.render import FrameRenderer

from .conftest import GRID
from .test_video import decode, mouth_box, probe

FPS = 25.0
# rest, opening, open, closing onto the lips (bilabial), rest again: (from, to, frames)
SCRIPT = (("rest", "rest", 10), ("rest", "open", 5), ("open", "open", 8), ("open", "bilabial", 4),
          ("bilabial", "bilabial", 6), ("bilabial", "rest", 4), ("rest", "rest", 10))
OPEN = range(15, 23)
CLOSED = range(29, 33)
REST = (*range(0, 10), *range(39, 47))


@pytest.fixture(scope="module")
def visemes():
    return imagehead.load_visemes()


@pytest.fixture(scope="module")
def model(visemes):
    return imagehead.shape_model(visemes)


ANGLE = np.deg2rad(6.0)


def similarity(points, scale=0.4, angle=ANGLE, shift=(100.0, 60.0)):
    """A smaller face, turned and moved, as a camera might see it."""
    c, s = np.cos(angle), np.sin(angle)
    return scale * np.asarray(points) @ np.array([[c, -s], [s, c]]).T + shift


def bend(points):
    """A face of other proportions: a smooth, non-affine change of shape (mouth wider, chin longer)."""
    points = np.array(points, dtype=np.float64)
    x, y = points[..., 0] - 256.0, points[..., 1] - 380.0
    points[..., 0] += 0.15 * x * np.exp(-(y / 80.0) ** 2)
    points[..., 1] += 0.0004 * np.maximum(y, 0.0) ** 2
    return points


def geometries(visemes, script=SCRIPT):
    """The sample face's non-anchor landmarks moving through the script: ((n_frames, n, 2), names)."""
    keep = [k for k, g in enumerate(visemes.groups) if g != "anchor"]
    frames = []
    for a, b, n in script:
        ga, gb = visemes.geometry(a)[keep], visemes.geometry(b)[keep]
        frames.extend((1 - i / n) * ga + (i / n) * gb for i in range(n))
    return np.array(frames), tuple(visemes.names[k] for k in keep)


def make_capture(visemes, *, shape=lambda p: p, lost=(), drop=(), script=SCRIPT):
    """A capture of another face: the sample's motion, reshaped and seen through a similarity."""
    points, names = geometries(visemes, script)
    points = similarity(shape(points))
    points[list(lost)] = np.nan
    keep = [k for k, name in enumerate(names) if name not in drop]
    n = len(points)
    return Capture(np.arange(n) / FPS, points[:, keep], tuple(names[k] for k in keep), np.tile([0, 0, 0, 1.0], (n, 1)),
                   FPS, (320, 240))


def test_the_neutral_maps_onto_the_rest_geometry_exactly(visemes, model):
    capture = make_capture(visemes, shape=bend)
    points, info = retarget_points(capture, visemes, neutral=40)
    rest = visemes.geometry(visemes.rest)
    assert info["neutral"] == 40 and not info["carried"] and len(info["shared"]) == len(capture.names)
    assert np.abs(points[40] - rest).max() < 1e-6
    track = retarget(capture, visemes, neutral=40, model=model)
    assert np.abs(track.params[40] - model.project(rest)).max() < 1e-9
    # Every rest frame is the neutral's twin: all land on rest.
    assert np.abs(points[list(REST)] - rest).max() < 1e-6


def test_a_captured_viseme_retargets_to_the_sets_viseme(visemes, model):
    capture = make_capture(visemes)
    track = retarget(capture, visemes, model=model)
    assert len(track) == len(capture) and track.fps == FPS and np.allclose(track.times, np.arange(len(capture)) / FPS)
    for frame, label in ((18, "open"), (30, "bilabial"), (0, "rest")):
        truth = visemes.geometry(label)
        in_model = model.reconstruct(model.project(truth))
        assert np.abs(track.geometry(frame) - in_model).max() < 1e-6, label
        assert np.abs(track.geometry(frame) - truth).max() < 1.5, label  # the model's truncation, about 1 px
    gap = visemes.names.index("lower_inner_mid"), visemes.names.index("upper_inner_mid")
    lips = track.geometry()[:, gap[0], 1] - track.geometry()[:, gap[1], 1]
    # The capture's lips open 0.4 times as far; retargeted they open as far as this face's.
    assert abs(capture.lip_gap()[18] - 0.4 * 39.0) < 0.5 and abs(lips[18] - 39.0) < 1.5
    assert lips[30] < 3.0


def test_a_face_of_other_proportions_moves_with_the_same_motion(visemes, model):
    plain = retarget_points(make_capture(visemes), visemes)[0]
    other = retarget_points(make_capture(visemes, shape=bend), visemes)[0]
    moving = ~visemes.fixed
    # The open frame's displacement from rest carries over, reshaped only slightly by the bend.
    rest = visemes.geometry("rest")
    a, b = plain[18, moving] - rest[moving], other[18, moving] - rest[moving]
    assert np.abs(b).max() > 30 and np.abs(a - b).max() < 0.3 * np.abs(a).max()


def test_fixed_landmarks_keep_their_rest_positions(visemes):
    capture = make_capture(visemes)
    points = capture.points.copy()
    eyes = [capture.names.index(name) for name in ("eye_l_outer", "eye_r_outer", "nose_tip")]
    points[:, eyes] += np.random.default_rng(0).normal(0, 0.8, (len(points), len(eyes), 2))
    jittery = Capture(capture.times, points, capture.names, capture.pose, capture.fps, capture.size)
    mapped, _ = retarget_points(jittery, visemes, neutral=0)
    rest = visemes.geometry(visemes.rest)
    assert np.array_equal(mapped[:, visemes.fixed], np.broadcast_to(rest[visemes.fixed], mapped[:, visemes.fixed].shape))


def test_landmarks_the_capture_lacks_follow_their_neighbours(visemes):
    full, _ = retarget_points(make_capture(visemes), visemes, neutral=0)
    part, info = retarget_points(make_capture(visemes, drop=("cheek_l", "cheek_r", "jaw_l_mid")), visemes, neutral=0)
    assert info["carried"] == ("jaw_l_mid", "cheek_l", "cheek_r")
    carried = [visemes.names.index(name) for name in info["carried"]]
    assert np.abs(part[0] - visemes.geometry(visemes.rest)).max() < 1e-6
    # Where the mouth opens they move about as the tracked ones would have.
    assert np.abs(part[18, carried] - full[18, carried]).max() < 4.0
    assert (part[18, carried, 1] - part[0, carried, 1]).min() > 2.0  # down, with the jaw


def test_too_few_shared_landmarks_is_an_error(visemes):
    capture = make_capture(visemes)
    keep = [k for k, name in enumerate(capture.names)
            if not name.startswith(("jaw", "cheek", "upper", "lower", "inner", "mouth", "eyelid"))]
    keep += [capture.names.index(name) for name in ("upper_inner_mid", "lower_inner_mid")]
    few = Capture(capture.times, capture.points[:, keep], tuple(capture.names[k] for k in keep), capture.pose,
                  FPS, capture.size)
    with pytest.raises(imagehead.InputError, match=rf"share 3 moving landmark\(s\) \(chin, .*at least "
                       rf"{MIN_SHARED_MOVING}"):
        retarget(few, visemes)


def test_the_default_neutral_is_a_rest_frame(visemes):
    # Most frames near the median posture; among them the lips most closed.
    capture = make_capture(visemes, lost=(0, 1))
    index = neutral_frame(capture)
    assert index in REST and index not in (0, 1)
    # Speech that is mostly open: with an utterance, the frames in silence decide.
    script = (("open", "open", 20), ("open", "rest", 4), ("rest", "rest", 6), ("rest", "open", 4), ("open", "open", 20))
    talky = make_capture(visemes, script=script)
    u = imagehead.Utterance(("aa", "sil", "aa"), (0.0, 24 / FPS, 30 / FPS, len(talky) / FPS))
    assert neutral_frame(talky, utterance=u) in range(24, 30)
    points, info = retarget_points(talky, visemes, utterance=u)
    assert np.abs(points[info["neutral"]] - visemes.geometry("rest")).max() < 1e-6


def test_a_neutral_given_as_a_frame_or_a_geometry(visemes):
    capture = make_capture(visemes, lost=(5,))
    by_index, info = retarget_points(capture, visemes, neutral=3)
    by_geometry, info2 = retarget_points(capture, visemes, neutral=capture.points[3])
    assert info["neutral"] == 3 and info2["neutral"] is None
    assert np.allclose(by_index, by_geometry, equal_nan=True)
    with pytest.raises(imagehead.InputError, match=r"neutral=47 \(--neutral\) must be a frame of the capture: 0 to 46"):
        retarget(capture, visemes, neutral=47)
    with pytest.raises(imagehead.InputError, match="no face was found on frame 5"):
        retarget(capture, visemes, neutral=5)
    with pytest.raises(imagehead.InputError, match=rf"finite \({len(capture.names)}, 2\) geometry"):
        retarget(capture, visemes, neutral=np.zeros((3, 2)))
    with pytest.raises(imagehead.InputError, match="cannot map the capture"):
        retarget(capture, visemes, neutral=np.zeros((len(capture.names), 2)))  # every landmark in one place


def test_frames_without_a_face_are_interpolated_and_held_at_the_ends(visemes, model):
    whole = retarget(make_capture(visemes), visemes, neutral=10, model=model)
    lost = retarget(make_capture(visemes, lost=(0, 1, 12, 46)), visemes, neutral=10, model=model)
    assert lost.info["missing_frames"] == 4 and len(lost) == 47
    assert np.allclose(lost.params[12], 0.5 * (whole.params[11] + whole.params[13]))
    assert np.allclose(lost.params[0], whole.params[2]) and np.allclose(lost.params[46], whole.params[45])
    # Another frame rate: linear in the parameters between the captured frames.
    fast = retarget(make_capture(visemes), visemes, neutral=10, model=model, fps=50)
    assert len(fast) == 94 and np.allclose(fast.times, np.arange(94) / 50)
    assert np.allclose(fast.params[25], 0.5 * (whole.params[12] + whole.params[13]))
    with pytest.raises(imagehead.InputError, match="--fps"):
        retarget(make_capture(visemes), visemes, fps=0)
    with pytest.raises(imagehead.InputError, match="no frame of the capture has a face"):
        retarget(make_capture(visemes, lost=range(47)), visemes)
    with pytest.raises(imagehead.InputError, match="nothing to retarget"):
        retarget(make_capture(visemes, lost=range(47)), visemes, neutral=make_capture(visemes).points[0])


def test_each_frame_is_its_nearest_image_alone_and_a_wavering_mouth_does_not_flicker(visemes, model):
    track = retarget(make_capture(visemes), visemes, model=model)
    targets = track.targets
    assert len(targets) == len(track) and np.array_equal(targets.times, track.times)
    assert set(targets.phones) == {"sil"}
    renderer = FrameRenderer(visemes, model)
    mixes = [renderer.frame_mix(track, k) for k in range(len(track))]
    assert all(len(mix) == 1 for mix in mixes)
    drawn = [mix[0][0] for mix in mixes]
    assert {drawn[k] for k in OPEN} == {"open"} and {drawn[k] for k in REST} == {"rest"}
    assert {drawn[k] for k in CLOSED} == {"bilabial"}
    assert drawn == list(targets.labels)
    # A mouth held on the border between two images, with tracker noise.
    image_params = model.project(visemes.points)
    a, b = image_params[visemes.index("rest")], image_params[visemes.index("alveolar")]
    params = 0.5 * (a + b) + np.random.default_rng(3).normal(0, 1.0, (40, len(a)))
    switches = [(np.diff(frame_images(params, image_params, hysteresis=h)) != 0).sum() for h in (0, HYSTERESIS)]
    assert switches[0] > 8 and switches[1] <= 2
    held = motion_targets(np.arange(40) / FPS, params, image_params, visemes.labels)
    assert len(held) == 40 and set(held.labels) <= {"rest", "alveolar"}
    one = motion_targets(np.zeros(1), params[:1], image_params, visemes.labels)
    assert len(one) == 2 and one.times[1] > one.times[0]


def test_render_motion_opens_and_closes_the_mouth_where_the_motion_does(tmp_path, visemes):
    motion = tmp_path / "take.csv"
    write_capture(make_capture(visemes, shape=bend, lost=(20,)), motion)
    summary = imagehead.render_motion(motion, tmp_path / "out.mp4")
    assert summary.kind == "video" and summary.frames == 47 and abs(summary.fps - FPS) < 1e-9 and summary.engine == "motion"
    assert any("neutral: frame" in note for note in summary.notes)
    assert any("1 frame(s) without a face" in note for note in summary.notes)
    assert "Audio:" not in probe(tmp_path / "out.mp4")
    frames = decode(tmp_path / "out.mp4")
    assert len(frames) == 47
    rows, cols = mouth_box(visemes)
    dark = np.array([(f[rows, cols].max(axis=2) < 70).sum() for f in frames])
    assert dark[list(OPEN)].min() > 400
    assert dark[list(CLOSED)].max() < 0.03 * dark.max() and dark[list(REST)].max() < 0.03 * dark.max()


def test_render_motion_with_audio_and_other_outputs(tmp_path, visemes):
    motion = tmp_path / "take.json"
    write_capture(make_capture(visemes), motion)
    assert read_capture(motion).fps == FPS
    sr = 16000
    soundfile.write(tmp_path / "take.wav", np.zeros(int(1.9 * sr), np.float32), sr)
    result = CliRunner().invoke(main, ["render", "--motion", str(motion), "--audio", str(tmp_path / "take.wav"),
                                       "-o", str(tmp_path / "out.mp4"), "--size", "128"])
    assert result.exit_code == 0, result.output
    assert "neutral: frame" in result.output and "0 phones, motion" in result.output
    description = probe(tmp_path / "out.mp4")
    assert "Audio: aac" in description and "128x128" in description
    track = imagehead.render_motion(motion, tmp_path / "track.json", fps=50)
    assert track.kind == "track" and track.frames == 94
    frames = imagehead.render_motion(motion, tmp_path / "frames", size=64, neutral=0)
    assert frames.kind == "frames" and len(list((tmp_path / "frames").iterdir())) == 47
    soundfile.write(tmp_path / "long.wav", np.zeros(5 * sr, np.float32), sr)
    with pytest.raises(imagehead.InputError, match="lasts 5.000 s but the motion .* lasts 1.880 s"):
        imagehead.render_motion(motion, tmp_path / "x.mp4", audio=tmp_path / "long.wav")
    with pytest.raises(imagehead.InputError, match="needs phones"):
        imagehead.render_motion(motion, tmp_path / "x.tsv")
    with pytest.raises(imagehead.InputError, match="is the input"):
        imagehead.render_motion(motion, motion)
    assert not (tmp_path / "x.mp4").exists() and not (tmp_path / "x.tsv").exists()


def test_the_sound_of_the_captured_video_goes_into_the_render(tmp_path, visemes):
    # A GRID clip lasts 3 s at 25 fps: a capture of as many frames, with the clip as its audio.
    script = (("rest", "rest", 20), ("rest", "open", 5), ("open", "open", 20), ("open", "rest", 5), ("rest", "rest", 25))
    motion = tmp_path / "take.csv"
    write_capture(make_capture(visemes, script=script), motion)
    summary = imagehead.render_motion(motion, tmp_path / "out.webm", audio=GRID / "swwp2s.mpg", size=64)
    assert summary.frames == 75
    description = probe(tmp_path / "out.webm")
    assert "Audio: opus" in description and "Video: vp9" in description


@pytest.mark.parametrize(("args", "message"), [
    (["render", "{tmp}/t.lab", "--motion", "{tmp}/take.csv", "-o", "{tmp}/x.mp4"], "not both"),
    (["render", "-o", "{tmp}/x.mp4"], "give phone TIMINGS, or --motion"),
    (["render", "--motion", "{tmp}/other.csv", "-o", "{tmp}/x.mp4"], "is not an imagehead landmark CSV"),
    (["render", "--motion", "{tmp}/none.csv", "-o", "{tmp}/x.mp4"], "does not exist"),
    (["render", "--motion", "{tmp}/take.csv", "--engine", "interpolate", "-o", "{tmp}/x.mp4"],
     "--engine does not apply to --motion"),
    (["render", "--motion", "{tmp}/take.csv", "--mesh", "sample", "-o", "{tmp}/x.glb"], "--mesh does not apply"),
    (["render", "{tmp}/t.lab", "--neutral", "3", "-o", "{tmp}/x.mp4"], "--neutral chooses a frame of --motion"),
    (["render", "--motion", "{tmp}/take.csv", "--neutral", "99", "-o", "{tmp}/x.mp4"], "must be a frame"),
    (["render", "--motion", "{tmp}/take.csv", "-o", "{tmp}/x.xml"], "needs phones"),
])
def test_cli_bad_motion_input(tmp_path, visemes, args, message):
    write_capture(make_capture(visemes), tmp_path / "take.csv")
    (tmp_path / "t.lab").write_text("0 1000000 sil\n")
    (tmp_path / "other.csv").write_text("time,aperture\n0.0,1.0\n")
    before = sorted(tmp_path.iterdir())
    result = CliRunner().invoke(main, [a.format(tmp=tmp_path) for a in args])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.output
    assert sorted(tmp_path.iterdir()) == before
