import importlib.util
import subprocess

import imageio_ffmpeg
import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

import imagehead
from imagehead import InputError
from imagehead.cli import main
from imagehead.mesh import load_mesh_visemes, read_glb, sample_head_path, write_glb
from imagehead.mesh.head import head_mesh


def lip_pair(visemes):
    """Indices (into the moving vertices) of the mid upper-lip and lower-lip edge vertices."""
    head = head_mesh()
    rows = head.grid[list(head.lip_rows)]
    middle = np.argmin(np.abs(head.vertices[rows[0], 0]) - (head.vertices[rows[0], 2] > 0))
    place = {int(i): k for k, i in enumerate(visemes.moving)}
    return place[int(rows[0, middle])], place[int(rows[1, middle])]


def test_sample_head_is_closed_parts_with_muscle_visemes():
    data = read_glb(sample_head_path())
    names = data["part_names"]
    skin = np.isin(data["parts"], [names.index(n) for n in ("skin", "lips", "mouth")])
    # The skin (with the mouth's cavity) is one closed surface; the teeth, tongue and eyeballs closed shells.
    assert 10_000 < len(data["faces"]) < 60_000
    for faces in (data["faces"][skin], data["faces"][~skin]):
        part = trimesh.Trimesh(data["vertices"], faces, process=False)
        assert part.is_watertight and part.is_winding_consistent and part.volume > 0
    shells = trimesh.Trimesh(data["vertices"], data["faces"][~skin], process=False).split(only_watertight=False)
    assert len(shells) == 5  # upper and lower teeth, tongue, two eyeballs
    v = load_mesh_visemes()
    assert v.labels[0] == "rest" and len(v.labels) == 10 and 100 < len(v.moving) < len(v.vertices)
    assert v.blink is not None and "blink" not in v.labels
    upper, lower = lip_pair(v)
    gap = {label: np.linalg.norm(v.geometry(label)[upper] - v.geometry(label)[lower]) for label in v.labels}
    assert gap["bilabial"] < 0.005 and gap["rest"] < 0.005  # the lips touch
    assert gap["open"] == max(gap.values()) and gap["open"] > 0.2  # the jaw opens
    front = v.vertices[v.moving]
    chin = np.argmin(np.where((front[:, 2] > 0.5) & (np.abs(front[:, 0]) < 0.05), front[:, 1], np.inf))
    assert v.geometry("open")[chin, 1] < v.geometry("rest")[chin, 1] - 0.05


def test_sample_head_is_rebuilt_byte_for_byte(tmp_path):
    tool = sample_head_path().parents[1] / "tools" / "make_sample_head.py"
    if not tool.is_file():
        pytest.skip("tools/ is not beside the sample head (installed package)")
    spec = importlib.util.spec_from_file_location("make_sample_head", tool)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main(tmp_path / "head.glb")
    assert (tmp_path / "head.glb").read_bytes() == sample_head_path().read_bytes()


@pytest.fixture(scope="module")
def spoken():
    return imagehead.utterance_from_text("Bob bought a map.")


def test_glb_carries_the_track_as_morph_weight_animation(tmp_path, spoken):
    out = tmp_path / "bob.glb"
    summary = imagehead.synthesize(spoken, out, mesh="sample")
    assert (tmp_path / "bob.wav").is_file()
    scene = trimesh.load(out, force="mesh", process=False)  # plain glTF readers see the mesh, a primitive a part
    data = read_glb(out)
    assert len(scene.faces) == len(data["faces"]) and len(data["part_names"]) == 6
    assert data["normals"] is not None and np.allclose(np.linalg.norm(data["normals"], axis=1), 1, atol=1e-5)
    times, weights = data["animation"]
    weights = weights[:, :-1]  # the blink's weight is the eyes' closure (tests/test_mesh_life.py)
    track = imagehead.animate(spoken, load_mesh_visemes(), fps=25)
    assert len(times) == summary.frames == len(track)
    assert np.allclose(times, track.times, atol=1e-6)
    assert np.allclose(weights, track.params, atol=1e-3 * np.abs(track.params).max())
    # The shape components, and the blink (eyes shut) last.
    assert data["target_names"] == [*(f"pc{j + 1}" for j in range(weights.shape[1])), "blink"]
    # base + sum of weight * target reproduces the track's geometry.
    v = load_mesh_visemes()
    frame = 5
    rebuilt = data["vertices"] + np.tensordot(weights[frame], data["targets"][:-1], axes=1)
    assert np.allclose(rebuilt[v.moving], track.geometry(frame), atol=1e-4)


def test_bilabial_frames_close_the_lips_and_vowels_open_the_jaw(spoken):
    v = load_mesh_visemes()
    track = imagehead.animate(spoken, v, fps=100)
    upper, lower = lip_pair(v)
    geometry = track.geometry()
    gap = np.linalg.norm(geometry[:, upper] - geometry[:, lower], axis=1)
    at = [gap[int(np.argmin(abs(track.times - 0.5 * (a + b))))] for p, a, b in spoken if p in ("p", "b", "m")]
    assert max(at) < 0.05 * gap.max() and gap.max() > 0.15


def test_rendered_video_and_frame_meshes(tmp_path, spoken):
    out = tmp_path / "bob.mp4"
    summary = imagehead.synthesize(spoken, out, mesh="sample", size=256)
    info = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(out)], capture_output=True,
                          text=True).stderr
    assert "Video: h264" in info and "Audio: aac" in info and "256x256" in info
    raw = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-i", str(out), "-f", "rawvideo",
                          "-pix_fmt", "rgb24", "-"], capture_output=True).stdout
    frames = np.frombuffer(raw, np.uint8).reshape(-1, 256, 256, 3)
    assert len(frames) == summary.frames
    mouth = frames[:, 150:200, 100:156].astype(float)
    assert mouth.std(axis=0).mean() > 5  # the mouth moves
    assert frames[:, :40].std(axis=0).mean() < 1  # the top of the head does not
    meshes = tmp_path / "m_%04d.ply"
    imagehead.synthesize(spoken, meshes, mesh="sample")
    first = trimesh.load(tmp_path / "m_0000.ply", process=False)
    assert len(first.vertices) == len(load_mesh_visemes().vertices)


def bad_glb(path, **changes):
    v = load_mesh_visemes()
    targets = v.points - v.vertices[v.moving][None]
    full = np.zeros((len(v.labels), *v.vertices.shape))
    full[:, v.moving] = targets
    args = dict(targets=full, target_names=list(v.labels))
    args.update(changes)
    write_glb(path, v.vertices, v.faces, **args)
    return path


@pytest.mark.parametrize(("changes", "message"), [
    ({"target_names": ["rest", "bilabial", "labiodental", "dental", "alveolar", "postalveolar", "velar",
                       "rounded", "spread", "wide"]}, r"unknown viseme names \['wide'\]; known: rest"),
    ({"targets": None, "target_names": None}, "has no morph targets"),
])
def test_bad_meshes(tmp_path, changes, message):
    with pytest.raises(InputError, match=message):
        load_mesh_visemes(bad_glb(tmp_path / "bad.glb", **changes))


def test_mesh_where_nothing_moves_and_mismatched_targets(tmp_path):
    v = load_mesh_visemes()
    still = tmp_path / "still.glb"
    write_glb(still, v.vertices, v.faces, targets=np.zeros((2, *v.vertices.shape)), target_names=["rest", "open"])
    with pytest.raises(InputError, match="no vertex moves"):
        load_mesh_visemes(still)
    with pytest.raises(InputError, match="does not exist"):
        load_mesh_visemes(tmp_path / "none.glb")
    (tmp_path / "junk.glb").write_bytes(b"glTF not really")
    with pytest.raises(InputError, match="cannot read"):
        load_mesh_visemes(tmp_path / "junk.glb")


def test_cli_mesh_mode(tmp_path):
    result = CliRunner().invoke(main, ["say", "bob", "--mesh", "sample", "-o", str(tmp_path / "b.glb")])
    assert result.exit_code == 0, result.output
    result = CliRunner().invoke(main, ["say", "bob", "--mesh", str(tmp_path / "none.glb"), "-o", str(tmp_path / "x.glb")])
    assert result.exit_code == 2 and "does not exist" in result.output
    assert not (tmp_path / "x.glb").exists()
