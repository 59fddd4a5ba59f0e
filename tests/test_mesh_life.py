"""Head motion in 3D mesh mode (issue 17): rendered frames, per-frame meshes and the GLB's rotation animation."""

import json

import cv2
import numpy as np
import pygltflib
import pytest
import trimesh
from scipy.spatial.transform import Rotation

import imagehead
from imagehead import InputError
from imagehead.mesh import MeshRenderer, load_mesh_visemes, read_glb, write_glb

TEXT = "Bob bought a map."
SIZE = 128
BACKGROUND = np.round(np.array([0.78, 0.83, 0.87]) * 255)


@pytest.fixture(scope="module")
def utterance():
    return imagehead.utterance_from_text(TEXT)


def read_frames(directory):
    paths = sorted(directory.glob("*.png"))
    assert paths
    return np.stack([cv2.cvtColor(cv2.imread(str(p)), cv2.COLOR_BGR2RGB) for p in paths]), paths


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """Frames of a lively and of a still say, through the public API: {'lively': (frames, paths), 'still': ...}."""
    out = {}
    for name, still in (("lively", False), ("still", True)):
        directory = tmp_path_factory.mktemp(name)
        imagehead.say(TEXT, directory, mesh="sample", size=SIZE, still=still)
        out[name] = read_frames(directory)
    return out


def test_the_head_moves_and_the_border_does_not(rendered):
    lively, _ = rendered["lively"]
    still, _ = rendered["still"]
    assert lively.shape == still.shape
    # The border is background in every frame, lively or still: the picture's edge (the sample head's crown
    # comes within 2 px of it at the top) and the side bands beside the head.
    border = np.ones(lively.shape[1:3], bool)
    border[2:-2, 16:-16] = False
    assert (lively[:, border] == still[:, border]).all()
    assert (np.abs(lively[:, border].astype(int) - BACKGROUND) <= 1).all()
    # The upper head holds still in the still render (only the mouth moves) ...
    top = slice(0, 48)  # above the cheeks, which the speech moves
    assert (still[:, top] == still[0, top]).all()
    # ... and moves in the lively one: frame after frame, and against the still head by a shift of its own.
    assert (lively[1:, top] != lively[:-1, top]).any(axis=(1, 2, 3)).mean() > 0.8
    window = cv2.createHanningWindow((SIZE, top.stop), cv2.CV_64F)
    shifts = np.array([cv2.phaseCorrelate(grey(s), grey(m), window)[0]
                       for s, m in zip(still[:, top], lively[:, top], strict=True)])
    # A small motion, but a visible one: within 2% of the picture (issue 17).
    assert 0.1 < np.hypot(*shifts.T).max() < 0.02 * SIZE


def grey(frame):
    return cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY).astype(np.float64)


def test_still_frames_are_those_of_a_track_without_life(rendered, utterance, tmp_path):
    face = load_mesh_visemes()
    model = imagehead.shape_model(face)
    track = imagehead.animate(utterance, face, fps=25.0, model=model)
    assert track.life is None
    renderer = MeshRenderer(face, model, size=(SIZE, SIZE))
    imagehead.render_track(track, tmp_path / "f_%04d.png", utterance=utterance, face=face, renderer=renderer)
    _, still_paths = rendered["still"]
    mine = sorted(tmp_path.glob("f_*.png"))
    assert len(mine) == len(still_paths)
    assert all(a.read_bytes() == b.read_bytes() for a, b in zip(mine, still_paths, strict=True))
    # No head motion: the same frames again wherever the eyes are open (brows do not show on a mesh).
    imagehead.synthesize(utterance, tmp_path / "h0", mesh="sample", size=SIZE, head_motion=0)
    imagehead.synthesize(utterance, tmp_path / "h0.json", mesh="sample", head_motion=0)
    eyes = np.array([f["eyes"] for f in json.loads((tmp_path / "h0.json").read_text())["frames"]])
    calm = sorted((tmp_path / "h0").glob("*.png"))
    assert len(calm) == len(mine) == len(eyes)
    assert all(a.read_bytes() == b.read_bytes() for a, b, e in zip(calm, mine, eyes, strict=True) if e == 1.0)


def test_mesh_renderer_blinks_with_the_heads_blink_target(tmp_path):
    face = load_mesh_visemes()
    assert MeshRenderer(face, imagehead.shape_model(face)).blinks is True
    # A head without one does not.
    data = read_glb(face.root)
    keep = [i for i, n in enumerate(data["target_names"]) if n != "blink"]
    write_glb(tmp_path / "open.glb", data["vertices"], data["faces"], targets=data["targets"][keep],
              target_names=[data["target_names"][i] for i in keep])
    plain = load_mesh_visemes(tmp_path / "open.glb")
    assert plain.blink is None and MeshRenderer(plain, imagehead.shape_model(plain)).blinks is False


def accessor_values(gltf, index):
    accessor = gltf.accessors[index]
    view = gltf.bufferViews[accessor.bufferView]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[accessor.type]
    data = gltf.binary_blob()[view.byteOffset + (accessor.byteOffset or 0):][:accessor.count * width * 4]
    return np.frombuffer(data, "<f4").reshape(accessor.count, width)


@pytest.fixture(scope="module")
def lively_glb(utterance, tmp_path_factory):
    """A lively GLB, the track file (with its head poses) and the per-frame meshes of the same utterance."""
    root = tmp_path_factory.mktemp("glb")
    summary = imagehead.synthesize(utterance, root / "bob.glb", mesh="sample")
    imagehead.synthesize(utterance, root / "bob.json", mesh="sample")
    imagehead.synthesize(utterance, root / "m_%04d.ply", mesh="sample")
    frames = json.loads((root / "bob.json").read_text())["frames"]
    return root, summary, frames


def test_glb_turns_the_head_node_by_the_lifes_poses(lively_glb):
    root, summary, frames = lively_glb
    gltf = pygltflib.GLTF2().load(str(root / "bob.glb"))
    (animation,) = gltf.animations
    rotations = [c for c in animation.channels if c.target.path == "rotation"]
    (weights,) = [c for c in animation.channels if c.target.path == "weights"]
    assert len(rotations) == 1
    neck = gltf.nodes[rotations[0].target.node]
    mesh_node = gltf.nodes[weights.target.node]
    assert mesh_node.mesh == 0 and neck.children == [weights.target.node]
    assert gltf.scenes[gltf.scene].nodes == [rotations[0].target.node]
    # The neck sits at the pivot, the mesh under it is moved back by it: at rest the mesh is where it was.
    pivot = np.array(neck.translation)
    assert np.array_equal(np.array(mesh_node.translation), -pivot)
    vertices = load_mesh_visemes().vertices
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    middle = (lo + hi) / 2
    assert pivot[1] < middle[1] and pivot[2] < middle[2] and abs(pivot[0] - middle[0]) < 1e-6
    # One key per frame, on the weights' keys and with their interpolation.
    sampler = animation.samplers[rotations[0].sampler]
    assert sampler.interpolation == animation.samplers[weights.sampler].interpolation == "LINEAR"
    assert sampler.input == animation.samplers[weights.sampler].input
    times = accessor_values(gltf, sampler.input)[:, 0]
    q = accessor_values(gltf, sampler.output)
    assert len(q) == len(times) == summary.frames == len(frames)
    assert np.allclose(times, [f["time"] for f in frames], atol=1e-6)
    roll, pitch, yaw = np.array([f["head"] for f in frames]).T
    assert np.abs(pitch).max() > 0.2  # the head does nod
    # Turn by yaw about +y, then pitch about x (nod down), then roll about z (clockwise as seen: -z).
    expected = Rotation.from_euler("YXZ", np.column_stack([yaw, pitch, -roll]), degrees=True).as_quat()
    expected *= np.sign(expected[:, 3:])
    assert np.abs(q - expected).max() < 1e-5
    assert np.allclose(np.linalg.norm(q, axis=1), 1, atol=1e-6)


def test_glb_and_rendered_meshes_turn_alike(lively_glb):
    """What a glTF viewer plays (morph weights, then the nodes' transforms) is the per-frame meshes written."""
    root, summary, frames = lively_glb
    gltf = pygltflib.GLTF2().load(str(root / "bob.glb"))
    neck = gltf.nodes[1]
    pivot = np.array(neck.translation)
    q = accessor_values(gltf, gltf.animations[0].samplers[1].output)
    data = read_glb(root / "bob.glb")
    _, weights = data["animation"]
    for frame in (0, summary.frames // 2, int(np.argmax([abs(f["head"][1]) for f in frames]))):
        local = data["vertices"] + np.tensordot(weights[frame], data["targets"], axes=1)
        world = Rotation.from_quat(q[frame]).apply(local - pivot) + pivot
        written = trimesh.load(root / f"m_{frame:04d}.ply", process=False).vertices
        assert np.abs(world - written).max() < 1e-4
    # A nod (positive pitch) takes the nose down.
    nod = int(np.argmax([f["head"][1] for f in frames]))
    nose = np.argmax(data["vertices"][:, 2])
    rest = data["vertices"] + np.tensordot(weights[nod], data["targets"], axes=1)
    assert trimesh.load(root / f"m_{nod:04d}.ply", process=False).vertices[nose, 1] < rest[nose, 1] - 0.005


def test_still_glb_has_no_rotation_and_is_todays(utterance, tmp_path):
    imagehead.synthesize(utterance, tmp_path / "still.glb", mesh="sample", still=True)
    imagehead.synthesize(utterance, tmp_path / "calm.glb", mesh="sample", head_motion=0)
    face = load_mesh_visemes()
    model = imagehead.shape_model(face)
    track = imagehead.animate(utterance, face, fps=25.0, model=model)
    imagehead.render_track(track, tmp_path / "plain.glb", utterance=utterance, face=face,
                           renderer=MeshRenderer(face, model))
    for name in ("still", "calm"):
        gltf = pygltflib.GLTF2().load(str(tmp_path / f"{name}.glb"))
        assert [c.target.path for c in gltf.animations[0].channels] == ["weights"]
        assert len(gltf.nodes) == 1 and not gltf.nodes[0].translation
    assert (tmp_path / "still.glb").read_bytes() == (tmp_path / "plain.glb").read_bytes()
    # Without head motion the eyes still blink: the blink weight (last) moves, the speech weights are the still's.
    _, still = read_glb(tmp_path / "still.glb")["animation"]
    _, calm = read_glb(tmp_path / "calm.glb")["animation"]
    imagehead.synthesize(utterance, tmp_path / "calm.json", mesh="sample", head_motion=0)
    eyes = np.array([f["eyes"] for f in json.loads((tmp_path / "calm.json").read_text())["frames"]])
    assert np.array_equal(still[:, :-1], calm[:, :-1]) and not still[:, -1].any()
    assert np.allclose(calm[:, -1], 1 - eyes, atol=1e-3)


def test_cli_notes_only_a_mesh_that_does_not_blink(tmp_path):
    from click.testing import CliRunner

    from imagehead.cli import main

    result = CliRunner().invoke(main, ["say", "bob", "--mesh", "sample", "-o", str(tmp_path / "b.glb")])
    assert result.exit_code == 0, result.output
    assert "blink" not in result.output  # the sample head blinks
    face = load_mesh_visemes()
    data = read_glb(face.root)
    keep = [i for i, n in enumerate(data["target_names"]) if n != "blink"]
    write_glb(tmp_path / "open.glb", data["vertices"], data["faces"], targets=data["targets"][keep],
              target_names=[data["target_names"][i] for i in keep])
    result = CliRunner().invoke(main, ["say", "bob", "--mesh", str(tmp_path / "open.glb"), "-o", str(tmp_path / "o.glb")])
    assert result.exit_code == 0, result.output
    assert "note:" in result.output and "blink" in result.output  # the wording is the pipeline's


@pytest.fixture(scope="module")
def small():
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return vertices, faces


@pytest.mark.parametrize(("motion", "animation", "message"), [
    (([0, 0, 0], [[0, 0, 0, 1]]), None, "head_motion needs animation"),
    (([0, 0], [[0, 0, 0, 1]] * 2), True, r"pivot of shape \(2,\) and rotations of shape \(2, 4\), expected"),
    (([0, 0, 0], [[0, 0, 1]] * 2), True, r"rotations of shape \(2, 3\)"),
    (([0, 0, 0], [[0, 0, 0, 1]]), True, "1 rotations for 2 animation times"),
    (([0, 0, 0], [[0, 0, 0, 1], [0, 0, 0, 2]]), True, r"rotation 1 has length 2; rotations are unit quaternions"),
    (([0, np.nan, 0], [[0, 0, 0, 1]] * 2), True, "NaN or infinite"),
])
def test_write_glb_refuses_bad_head_motion(small, tmp_path, motion, animation, message):
    vertices, faces = small
    targets = np.zeros((1, *vertices.shape))
    animation = ([0.0, 0.04], np.zeros((2, 1))) if animation else None
    with pytest.raises(InputError, match=message):
        write_glb(tmp_path / "x.glb", vertices, faces, targets=targets, animation=animation, head_motion=motion)
    assert not (tmp_path / "x.glb").exists()
