import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from click.testing import CliRunner

import imagehead
from imagehead import InputError, cues
from imagehead.cli import main
from imagehead.visemes import VISEME_SETS

SENTENCE = "Bob bought a map. Maybe my mom made pie."


@pytest.fixture(scope="module")
def spoken_cues():
    v = imagehead.load_visemes()
    u = imagehead.utterance_from_text(SENTENCE)
    track = imagehead.animate(u, v, fps=24)
    return v, u, track


@pytest.mark.parametrize("shapes", cues.SHAPE_SETS)
def test_every_bilabial_closes_within_a_frame_and_holds_are_respected(spoken_cues, shapes):
    v, u, track = spoken_cues
    made = cues.make_cues(track, u, v, shapes=shapes, min_hold=0.08)
    closed, rest = cues.closed_shape(shapes), cues.rest_shape(shapes)

    def shape_at(t):
        return next(c.shape for c in made if c.start <= t < c.end)

    for phone, start, end in u:
        if phone in ("p", "b", "m"):
            centre = 0.5 * (start + end)
            nearby = {shape_at(min(max(centre + d / 24, 0), made[-1].end - 1e-9)) for d in (-1, 0, 1)}
            assert closed in nearby, (phone, centre)
    # Contiguous from the first frame to the end, all shapes from the set.
    assert made[0].start == 0.0 and made[-1].end >= u.bounds[-1]
    assert all(a.end == b.start for a, b in zip(made, made[1:], strict=False))
    assert {c.shape for c in made} <= set(VISEME_SETS[shapes])
    # No cue shorter than the hold (two frames at 24 fps) except closures.
    for c in made:
        if c.end - c.start < 0.08 - 1e-9 and c is not made[-1]:
            assert c.shape == closed, c
    # The pause after "map." shows rest.
    pause = max(((a, b) for p, a, b in u if p in ("sp", "sil")), key=lambda ab: ab[1] - ab[0])
    assert pause[1] - pause[0] > 0.2
    assert shape_at(0.5 * (pause[0] + pause[1])) == rest


def test_shapes_follow_the_trajectory_not_a_lookup(spoken_cues):
    v, u, track = spoken_cues
    names, weights = cues.shape_weights(track, "rhubarb")
    assert np.allclose(weights.sum(axis=1), 1.0)
    labels, _ = cues.frame_shapes(track, u, v, shapes="rhubarb")
    table = imagehead.visemes.MAPS["rhubarb"]
    phone_at = [u.phones[min(int(np.searchsorted(u.bounds, t, side="right")) - 1, len(u) - 1)] for t in track.times]
    lookup = [table[p] for p in phone_at]
    speaking = [k for k, p in enumerate(phone_at) if p not in ("sil", "sp")]
    differs = [k for k in speaking if labels[k] != lookup[k]]
    # Coarticulation: some frames of a phone show a neighbour's shape (a
    # dominant closure spreading into a weak phone), but most show their own.
    assert 0 < len(differs) < 0.5 * len(speaking)
    assert any(labels[k] == "A" and lookup[k] != "A" for k in differs)


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    root = tmp_path_factory.mktemp("cues")
    runner = CliRunner()
    for suffix in ("tsv", "json", "xml", "dat", "csv"):
        result = runner.invoke(main, ["cues", SENTENCE, "-o", str(root / f"c.{suffix}")])
        assert result.exit_code == 0, result.output
    return root


def test_rhubarb_tsv(outputs):
    lines = [line.split("\t") for line in (outputs / "c.tsv").read_text().splitlines()]
    times = [float(t) for t, _ in lines]
    assert times == sorted(times) and times[0] == 0.0
    assert lines[-1][1] == "X"  # the last line ends with the mouth closed
    assert all(shape in "ABCDEFGHX" and len(shape) == 1 for _, shape in lines)


def rhubarb_consumer(path):
    """What a Rhubarb-consuming tool does with the JSON (e.g. a game engine's importer)."""
    data = json.loads(path.read_text())
    sound, duration = data["metadata"]["soundFile"], data["metadata"]["duration"]
    assert isinstance(sound, str) and isinstance(duration, (int, float))
    cues_out = []
    for cue in data["mouthCues"]:
        assert set(cue) == {"start", "end", "value"}
        assert isinstance(cue["start"], (int, float)) and isinstance(cue["end"], (int, float))
        assert isinstance(cue["value"], str) and cue["value"] in "ABCDEFGHX"
        cues_out.append((float(cue["start"]), float(cue["end"]), cue["value"]))
    return duration, cues_out


def test_rhubarb_json_loads_as_rhubarb_consumers_expect(outputs):
    duration, loaded = rhubarb_consumer(outputs / "c.json")
    assert loaded[0][0] == 0.0 and loaded[-1][1] == pytest.approx(duration, abs=0.05)
    assert all(a[1] == b[0] for a, b in zip(loaded, loaded[1:], strict=False))
    assert set(json.loads((outputs / "c.json").read_text())) == {"metadata", "mouthCues"}


def test_rhubarb_xml_and_csv_agree_with_the_json(outputs):
    _, loaded = rhubarb_consumer(outputs / "c.json")
    root = ET.parse(outputs / "c.xml").getroot()
    assert root.tag == "rhubarbResult" and root.find("metadata/soundFile") is not None
    from_xml = [(float(c.get("start")), float(c.get("end")), c.text) for c in root.iter("mouthCue")]
    assert from_xml == loaded
    rows = [line.split(",") for line in (outputs / "c.csv").read_text().splitlines()]
    assert rows[0] == ["start", "end", "shape"]
    assert [r[2] for r in rows[1:]] == [c[2] for c in loaded]


def test_moho_frame_numbers_match_the_cue_times(outputs):
    lines = (outputs / "c.dat").read_text().splitlines()
    assert lines[0] == "MohoSwitch1"
    _, loaded = rhubarb_consumer(outputs / "c.json")
    frames = [(int(f), s) for f, s in (line.split() for line in lines[1:])]
    if frames[-1][1] == "X" and loaded[-1][2] != "X":
        duration = json.loads((outputs / "c.json").read_text())["metadata"]["duration"]
        assert frames.pop() == (1 + math.floor(24 * duration), "X")  # closed at the end
    assert [s for _, s in frames] == [c[2] for c in loaded]
    assert [f for f, _ in frames] == [1 + math.floor(24 * c[0]) for c in loaded]


def test_other_fps_and_shape_sets(tmp_path):
    out = tmp_path / "pb.dat"
    result = CliRunner().invoke(main, ["cues", "hello world", "--shapes", "preston_blair", "--fps", "30", "-o", str(out)])
    assert result.exit_code == 0, result.output
    shapes = {line.split()[1] for line in out.read_text().splitlines()[1:]}
    assert shapes <= set(VISEME_SETS["preston_blair"])


def test_oculus_weights(tmp_path):
    out = tmp_path / "w.csv"
    result = CliRunner().invoke(main, ["cues", SENTENCE, "--shapes", "oculus", "--format", "weights", "-o", str(out)])
    assert result.exit_code == 0, result.output
    rows = [line.split(",") for line in out.read_text().splitlines()]
    assert rows[0][:3] == ["frame", "time", "sil"] and len(rows[0]) == 2 + 15
    values = np.array([[float(x) for x in r[2:]] for r in rows[1:]])
    assert np.allclose(values.sum(axis=1), 1.0, atol=1e-4)
    assert values[:, rows[0].index("PP") - 2].max() > 0.5  # the bilabials dominate somewhere


def test_track_carries_viseme_weights(tmp_path):
    out = tmp_path / "t.json"
    imagehead.say("bob", out)
    data = json.loads(out.read_text())
    weights = np.array([f["weights"] for f in data["frames"]])
    assert len(data["visemes"]) == weights.shape[1] == 10
    assert np.allclose(weights.sum(axis=1), 1.0, atol=1e-5)


def test_machine_readable_progress(tmp_path):
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "imagehead", "cues", "hello", "-o", str(tmp_path / "h.tsv"),
                           "--machine-readable"], capture_output=True, text=True)
    events = [json.loads(line) for line in done.stderr.splitlines()]
    assert done.returncode == 0 and [e["type"] for e in events] == ["start", "progress", "success"]
    bad = subprocess.run([sys.executable, "-m", "imagehead", "cues", "hello", "-o", str(tmp_path / "x.tsv"),
                          "--fps", "5000", "--machine-readable"], capture_output=True, text=True)
    events = [json.loads(line) for line in bad.stderr.splitlines() if line.startswith("{")]
    assert bad.returncode == 2 and events[-1]["type"] == "failure" and "--fps" in events[-1]["reason"]


@pytest.mark.parametrize(("args", "message"), [
    (["--format", "srt"], "'srt' is not one of"),
    (["--shapes", "zork"], "'zork' is not one of"),
    (["--fps", "0"], "1.0<=x<=1000.0"),
    (["--fps", "2000"], "1.0<=x<=1000.0"),
    (["--min-hold", "nan"], "--min-hold"),
    (["--min-hold", "-1"], "--min-hold"),
])
def test_bad_cue_options(tmp_path, args, message):
    result = CliRunner().invoke(main, ["cues", "hello", "-o", str(tmp_path / "c.tsv"), *args])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]
    assert not list(tmp_path.iterdir())


def test_unknown_suffix_and_api_errors(tmp_path):
    result = CliRunner().invoke(main, ["cues", "hello", "-o", str(tmp_path / "c.srt")])
    assert result.exit_code == 2 and "cannot tell the cue format" in result.output
    with pytest.raises(InputError, match="unknown shape set 'zork'; known: rhubarb"):
        cues.rest_shape("zork")
    with pytest.raises(InputError, match="unknown cue format"):
        cues.cue_format_for("x.tsv", "srt")
