"""The manifest schema: one validator returning every problem, the loader over it, and save_visemes."""

import json
import re
import shutil

import numpy as np
import pytest

from imagehead import InputError
from imagehead.visemes import load_visemes, sample_visemes_path, save_visemes, validate_manifest

SAMPLE = sample_visemes_path()


def sample_data():
    return json.loads((SAMPLE / "visemes.json").read_text())


def write(root, data):
    (root / "visemes.json").write_text(json.dumps(data))
    return root


def test_the_sample_is_valid_with_and_without_its_images():
    assert validate_manifest(sample_data(), SAMPLE) == []
    assert validate_manifest(sample_data()) == []


def test_every_problem_is_returned_each_naming_its_field(face):
    data = sample_data()
    data["visemes"][3]["points"].pop()
    data["visemes"][2]["points"][5] = [float("nan"), 3]
    data["visemes"][4]["points"][40] = ["12", 3]
    data["visemes"][5]["points"][41] = [float("inf"), 3]
    data["visemes"][6]["label"] = "rest"
    data["visemes"][7]["phones"] = ["zork"]
    data["image_size"] = [512, 0]
    data["map"] = "nope"
    problems = validate_manifest(data, face)
    assert "visemes[3].points: 55 points, the landmarks list has 56 (viseme 'dental')" in problems
    assert "visemes[2].points[5]: x must be a finite number, got nan (viseme 'labiodental')" in problems
    assert "visemes[4].points[40]: x must be a finite number, got '12' (viseme 'alveolar')" in problems
    assert "visemes[5].points[41]: x must be a finite number, got inf (viseme 'postalveolar')" in problems
    assert "visemes[6].label: duplicate viseme label 'rest' (also visemes[0])" in problems
    assert any(p.startswith("visemes[7].phones: lists 'zork'") for p in problems)
    assert any(p.startswith("image_size: must be [width, height] in pixels, got [512, 0]") for p in problems)
    assert any(p.startswith("map: unknown map 'nope'") for p in problems)
    assert len(problems) == 8


def test_the_loader_raises_the_first_problem_and_counts_the_others(face):
    data = sample_data()
    data["visemes"][3]["points"].pop()
    data["visemes"][5]["points"].append([1, 2])
    data["visemes"][7]["points"][0] = ["x", 0]
    with pytest.raises(InputError) as caught:
        load_visemes(write(face, data))
    first, *rest = str(caught.value).splitlines()
    assert first == (f"{face / 'visemes.json'}: visemes[3].points: 55 points, the landmarks list has 56 "
                     "(viseme 'dental') (and 2 more problems)")
    assert rest == ["visemes[5].points: 57 points, the landmarks list has 56 (viseme 'postalveolar')",
                    "visemes[7].points[0]: x must be a finite number, got 'x' (viseme 'rounded')"]


@pytest.mark.parametrize(("change", "message"), [
    (lambda d: d.update(visemes=5), r"visemes: must be a list of viseme objects, got 5"),
    (lambda d: d.update(landmarks="x"), r"landmarks: must be a non-empty list .* got 'x'"),
    (lambda d: d.update(landmarks=[{"name": f"p{i}"} for i in range(1001)]), r"1001 landmarks, more than the 1000"),
    (lambda d: d["visemes"][1].update(points="12"), r"visemes\[1\]\.points: must be a list of \[x, y\] pairs"),
    (lambda d: d["visemes"][1]["points"].__setitem__(3, [1, 2, 3]), r"visemes\[1\]\.points\[3\]: must be an \[x, y\]"),
    (lambda d: d["visemes"][1]["points"].__setitem__(3, [1, 10 ** 400]), r"points\[3\]: y must be a finite number"),
    (lambda d: d["visemes"][1]["points"].__setitem__(3, [True, 2]), r"points\[3\]: x must be a finite number, got True"),
    (lambda d: d["visemes"][1].update(phones="p"), r"visemes\[1\]\.phones: must be a list of phone names"),
    (lambda d: d["visemes"][1].update(dominance={"alpha": float("nan")}), r"dominance\.alpha: must be a finite"),
    (lambda d: d["visemes"][1].update(range=[]), r"visemes\[1\]\.range: an empty list"),
    (lambda d: d["landmarks"][0].update(fixed="yes"), r"landmarks\[0\]\.fixed: must be true or false"),
    (lambda d: d["landmarks"][3].update(name="corner_tl"), r"landmarks\[3\]\.name: duplicate landmark name"),
    (lambda d: d.update(phone_map=[1]), r"phone_map: must be an object"),
    (lambda d: d.update(rest="nobody"), r"rest: the rest viseme 'nobody' is not among the visemes"),
    (lambda d: d.update(version="1"), r"version: must be a positive integer"),
    (lambda d: d["visemes"].__setitem__(2, 7), r"visemes\[2\]: must be an object"),
])
def test_broken_structures_are_one_clear_error(face, change, message):
    data = sample_data()
    change(data)
    assert any(re.search(message, p) for p in validate_manifest(data, face)), validate_manifest(data, face)
    with pytest.raises(InputError, match=message):
        load_visemes(write(face, data))


def test_unreadable_manifests_are_one_clear_error(face, tmp_path):
    (face / "visemes.json").unlink()
    (face / "visemes.json").mkdir()
    with pytest.raises(InputError, match=r"visemes.json: is a directory"):
        load_visemes(face)
    with pytest.raises(InputError, match=r"visemes.json: is a directory"):
        load_visemes(face / "visemes.json")
    (face / "visemes.json").rmdir()
    (face / "visemes.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(InputError, match="nested too deeply"):
        load_visemes(face)
    (face / "visemes.json").write_bytes(b'{"schema": "imagehead.visemes", "about": "caf\xe9"}')
    with pytest.raises(InputError, match=r"not UTF-8 text \(byte 45 is 0xe9\); save it as UTF-8"):
        load_visemes(face)
    (face / "visemes.json").write_text("5")
    with pytest.raises(InputError, match="the manifest must be a JSON object, got 5"):
        load_visemes(face)
    (face / "visemes.json").write_text('{"x": ' + "1" * 5000 + "}")
    with pytest.raises(InputError, match="not valid JSON"):
        load_visemes(face)


@pytest.mark.parametrize("kind", ["dotdot", "absolute", "symlink", "symlinked_dir"])
def test_images_outside_the_set_are_refused(face, tmp_path, kind):
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    shutil.copyfile(SAMPLE / "open.png", outside / "x.png")  # a real image: only its place is wrong
    data = sample_data()
    if kind == "dotdot":
        name = "../elsewhere/x.png"
    elif kind == "absolute":
        name = str(outside / "x.png")
    elif kind == "symlink":
        (face / "link.png").symlink_to(outside / "x.png")
        name = "link.png"
    else:
        (face / "sub").symlink_to(outside)
        name = "sub/x.png"
    data["visemes"][9]["image"] = name
    with pytest.raises(InputError, match=rf"visemes\[9\]\.image: '{re.escape(name)}' (is|leads) outside the set's "
                                         r"directory.* \(viseme 'open'\)"):
        load_visemes(write(face, data))
    if kind in ("dotdot", "absolute"):  # refused from the name alone
        assert any("outside the set's directory" in p for p in validate_manifest(data))


def test_a_symlink_inside_the_set_is_fine(face):
    (face / "sub").mkdir()
    shutil.move(face / "open.png", face / "sub" / "open.png")
    (face / "open.png").symlink_to(face / "sub" / "open.png")
    assert load_visemes(face).image("open").shape == (512, 512, 3)


def test_save_visemes_round_trips_and_prints_short_numbers(face):
    data = sample_data()
    data["visemes"][9]["points"][40] = [0.1 + 0.2 + 250, 410.123456789]  # 250.30000000000001
    data["visemes"][9]["points"][41] = [np.float32(251.3), np.float64(400.00001)]
    data["visemes"][9]["dominance"] = {"alpha": 0.1 + 0.2, "c": [1.0, 2.5]}
    path = save_visemes(data, face)
    text = path.read_text()
    assert path == face / "visemes.json" and not list(face.glob(".*part*"))
    assert not re.search(r"\d\.\d{5,}", text)  # no 0.5700000000000001, no 17-digit floats
    assert "[250.3, 410.1235]" in text and "[251.3, 400]" in text and '"alpha": 0.3' in text
    assert '{"name": "chin", "group": "jaw", "fixed": false}' in text  # a landmark per line
    v = load_visemes(face)
    assert list(v.geometry("open")[40]) == [250.3, 410.1235]
    assert v.dominance["open"]["alpha"] == 0.3 and list(v.dominance["open"]["c"]) == [1.0, 2.5]
    assert json.loads(text)["about"] == data["about"]


def test_save_visemes_writes_a_loaded_set_back(face, tmp_path):
    data = sample_data()
    data["visemes"][9].update(phones=["hh"], range=[0.1, 0.2])
    original = load_visemes(write(face, data))
    save_visemes(original, face)
    again = load_visemes(face)
    assert np.array_equal(again.points, original.points) and again.labels == original.labels
    assert again.phone_map == original.phone_map and again.viseme_of("hh") == "open"
    assert list(again.ranges["open"]) == [0.1, 0.2] and again.groups == original.groups
    assert np.array_equal(again.fixed, original.fixed)


def test_save_visemes_refuses_a_bad_manifest_and_writes_nothing(face, tmp_path):
    before = (face / "visemes.json").read_bytes()
    data = sample_data()
    data["visemes"][1]["points"][0] = [float("nan"), 0]
    data["visemes"][2]["points"].append([1, 1])
    with pytest.raises(InputError, match=r"visemes.json: not saved: visemes\[1\]\.points\[0\]: x must be a finite "
                                         r"number, got nan .*\(and 1 more problem\)"):
        save_visemes(data, face)
    data = sample_data()
    data["about"] = float("nan")  # a field the schema does not know, still not JSON
    with pytest.raises(InputError, match="not saved: it holds a value JSON cannot store"):
        save_visemes(data, face)
    with pytest.raises(InputError, match="not a directory"):
        save_visemes(sample_data(), tmp_path / "nowhere")
    assert (face / "visemes.json").read_bytes() == before and not list(face.glob(".*part*"))
