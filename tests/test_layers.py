"""The layered 2D frame (issue 12): still base, moving face, fold-free lips, a mouth interior with rigid teeth.

Warnings are errors in this suite, so any render below that folds fails.
"""

import json

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

import imagehead
from imagehead.cli import main
from imagehead.render import FrameRenderer
from imagehead.visemes import read_image
from imagehead.visemes.template import CONTOURS

SENTENCES = ("Pick up the map. Bob will bring a box of plums, maybe.", "Five wives fed the fat veal to Vivian.",
             "hello world")
MOVING = ("jaw", "cheek", "outer_lip", "inner_lip")


@pytest.fixture(scope="module")
def sentences():
    return [imagehead.utterance_from_text(text) for text in SENTENCES]


@pytest.fixture(scope="module")
def sets(captured):
    """The bundled drawing, and a set of real photographs: frames of the GRID speaker chosen by ``capture``."""
    out, result = captured
    assert result.exit_code == 0, result.output
    return {"sample": imagehead.load_visemes(), "grid": imagehead.load_visemes(out)}


@pytest.mark.parametrize("which", ["sample", "grid"])
@pytest.mark.parametrize("engine", ["dominance", "interpolate", "constrained"])
def test_no_frame_folds_on_the_test_sentences(sets, sentences, which, engine):
    visemes = sets[which]
    for utterance in sentences:
        count = sum(1 for _ in imagehead.frames(utterance, visemes=visemes, engine=engine))
        assert count == round(utterance.duration * 25) or abs(count - utterance.duration * 25) <= 1


def still_box(visemes):
    """A box that holds every moving landmark of every viseme with room to spare (a tenth of the face's width)."""
    moving = np.isin(visemes.groups, MOVING) & ~visemes.fixed
    points = visemes.points[:, moving].reshape(-1, 2)
    spare = 0.1 * np.ptp(points[:, 0]) + 4
    x0, y0 = np.floor(points.min(axis=0) - spare).astype(int)
    x1, y1 = np.ceil(points.max(axis=0) + spare).astype(int)
    return max(x0, 0), max(y0, 0), x1, y1


@pytest.mark.parametrize("which", ["sample", "grid"])
def test_pixels_outside_the_moving_region_are_the_base_images_in_every_frame(sets, tmp_path, which):
    visemes = sets[which]
    out = tmp_path / "frames"
    result = CliRunner().invoke(main, ["say", SENTENCES[0], "--visemes", str(visemes.root), "--still", "-o", str(out)])
    assert result.exit_code == 0, result.output
    base = np.round(np.clip(visemes.image(visemes.rest), 0, 1) * 255).astype(np.uint8)
    x0, y0, x1, y1 = still_box(visemes)
    outside = np.ones(base.shape[:2], dtype=bool)
    outside[y0:y1, x0:x1] = False
    # The eyes, the hair, the collar and the background are all outside.
    assert outside.mean() > 0.4
    files = sorted(out.glob("*.png"))
    assert len(files) > 50
    changed = 0
    for path in files:
        frame = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
        assert np.array_equal(frame[outside], base[outside]), path.name
        changed += not np.array_equal(frame, base)
    assert changed > len(files) / 2  # and the mouth does move


def inner_polygon(visemes, geometry):
    return geometry[[visemes.names.index(n) for n in CONTOURS["inner_lip"][:-1]]]


def polygon_mask(polygon, shape, erode=0):
    mask = np.zeros(shape, dtype=np.uint8)
    cv2.fillPoly(mask, [np.round(polygon * 16).astype(np.int32)], 1, shift=4)
    if erode:
        mask = cv2.erode(mask, np.ones((2 * erode + 1, 2 * erode + 1), np.uint8))
    return mask.astype(bool)


def test_the_upper_teeth_stay_with_the_skull_as_the_mouth_opens(tmp_path):
    """Half-open frames between rest and open show the open image's upper teeth where that image has them.

    A warp would have moved and stretched them with the lips; the interior
    layer places them rigidly, and a registered set holds the skull still.
    """
    timings = tmp_path / "t.lab"
    timings.write_text("0 3000000 sil\n3000000 9000000 aa\n9000000 12000000 sil\n")
    visemes = imagehead.load_visemes()
    track = imagehead.animate(imagehead.read_timings(timings), visemes, engine="interpolate")
    renderer = FrameRenderer(visemes, track.model)
    open_image = renderer.image("open")
    shape = open_image.shape[:2]
    names = visemes.names
    g_open = renderer.geometries["open"]
    middle = (g_open[names.index("upper_inner_mid"), 1] + g_open[names.index("lower_inner_mid"), 1]) / 2
    upper_open = polygon_mask(inner_polygon(visemes, g_open), shape, erode=2)
    upper_open[int(middle):] = False
    # The open image shows its upper teeth: bright pixels inside the mouth's upper half.
    assert (open_image[upper_open].mean(axis=1) > 200).sum() > 100
    half_open = 0
    for index in range(len(track)):
        mix = dict(renderer.frame_mix(track, index))
        if not 0.2 < mix.get("open", 0) < 0.8:
            continue
        half_open += 1
        geometry = renderer.frame_geometry(track, index)
        frame = renderer.frame(track, index)
        shown = polygon_mask(inner_polygon(visemes, geometry), shape, erode=3) & upper_open
        assert shown.sum() > 50
        difference = np.abs(frame[shown].astype(int) - open_image[shown]).max(axis=1)
        # The rest image's own interior (rigid too) is blended in by its weight: a
        # few grey levels. Teeth moved by even a pixel differ by ~100 at their edges
        # (white on a dark cavity), stretched ones by ~200.
        assert np.percentile(difference, 95) <= 20, index
        assert np.median(difference) <= 2, index
    assert half_open >= 2


def test_the_mouth_of_a_viseme_frame_is_the_visemes_own(tmp_path):
    """At a viseme's geometry the interior layer shows that image's mouth: no other image's teeth over it."""
    visemes = imagehead.load_visemes()
    for label in ("open", "postalveolar", "labiodental"):
        timings = tmp_path / f"{label}.lab"
        phone = {"open": "aa", "postalveolar": "sh", "labiodental": "f"}[label]
        # The phone's centre, 0.48 s, is frame 12 at 25 fps: the interpolating engine is at its target there.
        timings.write_text(f"0 2000000 sil\n2000000 7600000 {phone}\n7600000 10000000 sil\n")
        track = imagehead.animate(imagehead.read_timings(timings), visemes, engine="interpolate")
        renderer = FrameRenderer(visemes, track.model)
        index = 12
        assert dict(renderer.frame_mix(track, index)).get(label, 0) > 0.99
        frame = renderer.frame(track, index)
        mouth = polygon_mask(inner_polygon(visemes, renderer.geometries[label]), frame.shape[:2], erode=1)
        difference = np.abs(frame[mouth].astype(int) - renderer.image(label)[mouth]).max(axis=1)
        assert np.percentile(difference, 95) <= 2, label


def test_closed_lips_labelled_on_one_pixel_load_and_render_without_folding(face, tmp_path):
    manifest = json.loads((face / "visemes.json").read_text())
    names = [entry["name"] for entry in manifest["landmarks"]]
    bilabial = next(entry for entry in manifest["visemes"] if entry["label"] == "bilabial")
    for side in ("l", "mid", "r"):
        upper, lower = names.index(f"upper_inner_{side}"), names.index(f"lower_inner_{side}")
        meet = np.mean([bilabial["points"][upper], bilabial["points"][lower]], axis=0).tolist()
        bilabial["points"][upper] = bilabial["points"][lower] = meet
    (face / "visemes.json").write_text(json.dumps(manifest))
    visemes = imagehead.load_visemes(face)
    utterance = imagehead.utterance_from_text("Bob bought a map.")
    frames = list(imagehead.frames(utterance, visemes=visemes))  # a fold would raise here
    assert len(frames) >= round(utterance.duration * 25) - 1
    # At the middle of each bilabial the mouth is shut: lip colour, no dark cavity, at its centre.
    image = read_image(visemes.images[visemes.index("bilabial")])
    centre = np.array(bilabial["points"][names.index("upper_inner_mid")])
    x, y = np.round(centre).astype(int)
    lip = image[y - 1:y + 2, x - 6:x + 7].mean()
    for phone, start, end in utterance:
        if phone in ("b", "m"):
            _, frame = frames[int(round((start + end) / 2 * 25))]
            assert frame[y - 1:y + 2, x - 6:x + 7].mean() / 255 == pytest.approx(lip, abs=0.12), phone


def test_teeth_landmarks_place_the_lower_teeth(face, tmp_path):
    """With ``upper_teeth`` and ``lower_teeth`` labelled, the lower teeth move by the lower_teeth landmark's motion.

    The sample's open image shows its lower incisors at the lower inner lip;
    the landmarks are put there (and at the upper incisors) in every image,
    so a frame between rest and open shows the open image's lower interior
    shifted rigidly by how far the frame's lower_teeth point is from open's.
    """
    manifest = json.loads((face / "visemes.json").read_text())
    names = [entry["name"] for entry in manifest["landmarks"]]
    manifest["landmarks"] += [{"name": "upper_teeth", "group": "teeth", "fixed": False},
                              {"name": "lower_teeth", "group": "teeth", "fixed": False}]
    # Where the open image shows the incisors; the upper stay with the skull, the lower go with the chin.
    opened = next(entry["points"] for entry in manifest["visemes"] if entry["label"] == "open")
    upper, lower = np.array(opened[names.index("upper_inner_mid")]), np.array(opened[names.index("lower_inner_mid")])
    gap = lower[1] - upper[1]
    chin = names.index("chin")
    for entry in manifest["visemes"]:
        jaw = np.array(entry["points"][chin]) - opened[chin]
        entry["points"] += [(upper + [0, 0.1 * gap]).tolist(), (lower - [0, 0.1 * gap] + jaw).tolist()]
    (face / "visemes.json").write_text(json.dumps(manifest))
    visemes = imagehead.load_visemes(face)
    timings = tmp_path / "t.lab"
    timings.write_text("0 3000000 sil\n3000000 9000000 aa\n9000000 12000000 sil\n")
    track = imagehead.animate(imagehead.read_timings(timings), visemes, engine="interpolate")
    renderer = FrameRenderer(visemes, track.model)
    open_image = renderer.image("open").astype(int)
    g_open = renderer.geometries["open"]
    lower_teeth = visemes.names.index("lower_teeth")
    middle = (g_open[visemes.names.index("upper_inner_mid"), 1] + g_open[lower_teeth, 1]) / 2
    lower_open = polygon_mask(inner_polygon(visemes, g_open), open_image.shape[:2], erode=3)
    lower_open[:int(middle) + 2] = False
    checked = 0
    for index in range(len(track)):
        mix = dict(renderer.frame_mix(track, index))
        if not 0.5 < mix.get("open", 0) < 0.95:
            continue
        geometry = renderer.frame_geometry(track, index)
        shift = geometry[lower_teeth] - g_open[lower_teeth]
        if np.hypot(*shift) < 1:
            continue
        frame = renderer.frame(track, index).astype(int)
        shown = polygon_mask(inner_polygon(visemes, geometry), frame.shape[:2], erode=3)
        matrix = np.array([[1.0, 0, shift[0]], [0, 1.0, shift[1]]])
        size = frame.shape[1::-1]
        moved = (cv2.warpAffine(lower_open.astype(np.uint8), matrix, size, flags=cv2.INTER_NEAREST) > 0) & shown
        if moved.sum() < 30:
            continue
        source = cv2.warpAffine(open_image.astype(np.float32), matrix, size, flags=cv2.INTER_LINEAR)
        difference = np.abs(frame[moved] - source[moved]).max(axis=1)
        assert np.median(difference) <= 12, (index, shift)
        checked += 1
    assert checked >= 1
