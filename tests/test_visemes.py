import importlib.util
import json
import shutil

import cv2
import numpy as np
import pytest

from imagehead import InputError, load_visemes
from imagehead.speech import PHONES
from imagehead.visemes import MAPS, VISEME_SETS, landmark_names, read_image, sample_visemes_path, write_image

SAMPLE = sample_visemes_path()


@pytest.fixture
def sample_copy(tmp_path):
    """A writable copy of the sample set and a function to edit its manifest."""
    root = tmp_path / "face"
    shutil.copytree(SAMPLE, root)
    manifest = root / "visemes.json"

    def edit(change):
        data = json.loads(manifest.read_text())
        change(data)
        manifest.write_text(json.dumps(data))
        return root

    return root, edit


def test_sample_face_loads_with_its_landmarks():
    v = load_visemes()
    # The ten visemes, and the blink image (not a viseme: no phone maps to it).
    assert v.labels == (*VISEME_SETS["default"], "blink")
    assert (v.width, v.height) == (512, 512) and len(v.names) >= 40
    assert v.points.shape == (11, len(v.names), 2)
    assert {"eyelid_l_upper", "eyelid_l_lower", "eyelid_r_upper", "eyelid_r_lower"} <= set(v.names)
    assert "blink" not in set(v.phone_map.values())
    corners = [v.names.index(n) for n in ("corner_tl", "corner_tr", "corner_br", "corner_bl")]
    assert np.array_equal(v.points[0, corners], [[0, 0], [512, 0], [512, 512], [0, 512]])
    assert all(v.fixed[corners]) and v.fixed[v.names.index("temple_l")] and not v.fixed[v.names.index("chin")]
    assert v.viseme_of("p") == "bilabial" and v.viseme_of("sil") == "rest"
    image = v.image("open")
    assert image.shape == (512, 512, 3) and image.dtype == np.float32 and 0 <= image.min() < image.max() <= 1


def test_only_mouth_jaw_and_cheeks_change_between_sample_images():
    v = load_visemes()
    rest = v.image("rest")
    cheekbones = v.geometry("rest")[[v.names.index("cheekbone_l"), v.names.index("cheekbone_r")], 1].min()
    for label in v.labels:
        changed = np.abs(v.image(label) - rest).max(axis=2) > 0
        ys, xs = np.nonzero(changed)
        if label == "blink":
            # The eyes and their lids alone: everything changed is between the brows and the cheekbones.
            brows = v.geometry("rest")[[v.names.index("brow_l"), v.names.index("brow_r")], 1].max()
            assert brows < ys.min() and ys.max() < cheekbones and len(ys) > 500
        elif label != "rest":
            # Eyes, brows, nose and hair never change: every change is below the cheekbones.
            assert ys.min() > cheekbones - 5, label
            assert len(ys) > 1000, label


def test_sample_images_show_what_the_phones_show():
    v = load_visemes()
    gap = {label: v.geometry(label)[v.names.index("lower_inner_mid"), 1]
           - v.geometry(label)[v.names.index("upper_inner_mid"), 1] for label in v.labels}
    width = {label: np.ptp(v.geometry(label)[[v.names.index("mouth_corner_l"), v.names.index("mouth_corner_r")], 0])
             for label in v.labels}
    assert gap["bilabial"] < 2 and gap["rest"] < 2  # closed lips
    assert gap["open"] == max(gap.values())  # the widest jaw drop
    assert width["rounded"] == min(width.values()) and width["spread"] == max(width.values())

    def mean_colour(label, name, dy=0):
        x, y = v.geometry(label)[v.names.index(name)]
        return v.image(label)[int(y) + dy - 1:int(y) + dy + 2, int(x) - 1:int(x) + 2].mean(axis=(0, 1))

    # The oral cavity is dark in the open mouth; upper teeth show white on f/v.
    middle = 0.5 * (v.geometry("open")[v.names.index("upper_inner_mid")] + v.geometry("open")[v.names.index("lower_inner_mid")])
    assert v.image("open")[int(middle[1]), int(middle[0])].mean() < 0.25
    teeth = mean_colour("labiodental", "upper_inner_mid", dy=3)
    assert teeth.min() > 0.75 and np.ptp(teeth) < 0.1  # white, not lip red
    # The tongue tip shows between the teeth for th: reddish, not white, not dark.
    tip = 0.5 * (v.geometry("dental")[v.names.index("upper_inner_mid")] + v.geometry("dental")[v.names.index("lower_inner_mid")])
    r, g, b = v.image("dental")[int(tip[1]), int(tip[0])]
    assert r > 0.5 and r > g + 0.2


def test_sample_is_regenerated_byte_for_byte(tmp_path):
    spec = importlib.util.spec_from_file_location("make_sample", SAMPLE.parent / "tools" / "make_sample_visemes.py")
    if spec is None or not (SAMPLE.parent / "tools").is_dir():
        pytest.skip("the tools/ folder is not beside the sample (installed package)")
    make = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make)
    for label in ("bilabial", "open"):
        image, points = make.draw(make.POSES[label])
        ok, encoded = cv2.imencode(".png", image[:, :, ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 9])
        assert ok and encoded.tobytes() == (SAMPLE / f"{label}.png").read_bytes()
        v = load_visemes()
        assert np.array_equal(np.array([points[n] for n in v.names]), v.geometry(label))


@pytest.mark.parametrize(("suffix", "bits"), [(".png", 16), (".tif", 8), (".tif", 16), (".jpg", 8), (".exr", 16)])
def test_image_formats(sample_copy, suffix, bits):
    root, edit = sample_copy
    for png in root.glob("*.png"):
        write_image(png.with_name(f"{png.stem}_{bits}{suffix}"), read_image(png), bits=bits)
        png.unlink()
    edit(lambda d: [v.update(image=v["image"].replace(".png", f"_{bits}{suffix}")) for v in d["visemes"]])
    v = load_visemes(root)
    original = read_image(SAMPLE / "open.png")
    tolerance = 0.06 if suffix == ".jpg" else 2e-3
    assert np.abs(v.image("open") - original).mean() < tolerance


def idx(name):
    return landmark_names().index(name)


def remove_second_point(data):
    data["visemes"][1]["points"].pop()


def move_point_outside(data):
    data["visemes"][2]["points"][idx("lower_outer_r2")] = [600, 10]


def coincide(data):
    # An outer-lip point on an inner-lip one: only two inner-lip points may coincide (closed lips).
    data["visemes"][3]["points"][idx("upper_outer_r1")] = list(data["visemes"][3]["points"][idx("upper_inner_r")])


def duplicate_label(data):
    data["visemes"][4]["label"] = "rest"


def unknown_viseme_phone(data):
    data["phone_map"] = {"p": "MBP"}


def one_viseme(data):
    data["visemes"] = data["visemes"][:1]


def newer_schema(data):
    data["version"] = 99


def move_fixed(data):
    data["visemes"][5]["points"][idx("nose_tip")][1] += 4


def missing_image(data):
    data["visemes"][0]["image"] = "nowhere.png"


def unknown_phone(data):
    data["visemes"][1]["phones"] = ["zork"]


def bad_dominance(data):
    data["visemes"][1]["dominance"] = {"alpha": -1}


@pytest.mark.parametrize(("change", "message"), [
    (remove_second_point, r"visemes\[1\]\.points: 55 points, the landmarks list has 56 \(viseme 'bilabial'\)"),
    (move_point_outside, r"landmark 'lower_outer_r2' at \(600, 10\) is outside the 512x512 image"),
    (coincide, r"landmarks 'upper_outer_r1' and 'upper_inner_r' coincide"),
    (duplicate_label, "duplicate viseme label 'rest'"),
    (unknown_viseme_phone, r"phone 'p' is mapped to viseme 'MBP', which the set does not have"),
    (one_viseme, "needs at least two visemes, this one has 1"),
    (newer_schema, r"schema version 99 is newer .* upgrade imagehead"),
    (move_fixed, r"fixed landmark 'nose_tip' moves by 4.00 px"),
    (missing_image, r"image 'nowhere.png' does not exist"),
    (unknown_phone, r"visemes\[1\]\.phones: lists 'zork'"),
    (bad_dominance, r"visemes\[1\]\.dominance\.alpha: must be > 0, got -1"),
])
def test_loader_says_exactly_what_is_wrong(sample_copy, change, message):
    _, edit = sample_copy
    root = edit(change)
    with pytest.raises(InputError, match=message):
        load_visemes(root)


def test_images_of_different_sizes(sample_copy):
    root, _ = sample_copy
    write_image(root / "dental.png", read_image(root / "dental.png")[:500])
    with pytest.raises(InputError, match=r"image 'dental.png' is 512x500, but image_size is 512x512"):
        load_visemes(root)


def test_not_a_set(tmp_path):
    with pytest.raises(InputError, match="has no visemes.json"):
        load_visemes(tmp_path)
    (tmp_path / "visemes.json").write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        load_visemes(tmp_path)
    with pytest.raises(InputError, match="is not a directory"):
        load_visemes(tmp_path / "nope")


def test_unreadable_image(sample_copy):
    root, _ = sample_copy
    (root / "velar.png").write_bytes(b"not an image at all")
    with pytest.raises(InputError, match="cannot read image .*velar.png"):
        load_visemes(root)


def test_manifest_overrides_the_map(sample_copy):
    _, edit = sample_copy
    root = edit(lambda d: d["visemes"][9].update(phones=["hh"]))
    v = load_visemes(root)
    assert v.viseme_of("hh") == "open" and v.viseme_of("k") == "velar"


def test_named_maps_cover_every_phone():
    for name, table in MAPS.items():
        assert set(table) == set(PHONES), name
        assert set(table.values()) <= set(VISEME_SETS[name]), name
    expect = {  # phone: (default, preston_blair, rhubarb, rhubarb_basic, oculus)
        "p": ("bilabial", "MBP", "A", "A", "PP"), "f": ("labiodental", "FV", "G", "B", "FF"),
        "uw": ("rounded", "U", "F", "F", "ou"), "aa": ("open", "AI", "D", "D", "aa"),
        "l": ("alveolar", "L", "H", "C", "nn"), "th": ("dental", "etc", "B", "B", "TH"),
        "iy": ("spread", "E", "B", "B", "ih"), "w": ("rounded", "WQ", "F", "F", "ou"),
        "sil": ("rest", "rest", "X", "X", "sil"),
    }
    for phone, labels in expect.items():
        assert tuple(MAPS[m][phone] for m in ("default", "preston_blair", "rhubarb", "rhubarb_basic", "oculus")) \
            == labels, phone
