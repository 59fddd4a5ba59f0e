"""The sample head reads as a face (issue 19): closed lips, teeth and tongue in their cavity, eyes that shut,
a z-buffered renderer that hides what is behind, and a GLB with normals that the Khronos validator passes."""

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from imagehead.mesh import Camera, MeshRenderer, load_mesh_visemes, read_glb, render_mesh, sample_head_path, write_glb
from imagehead.mesh._geometry import vertex_normals
from imagehead.mesh.head import head_mesh
from imagehead.mesh.raster import rasterise


@pytest.fixture(scope="module")
def face():
    return load_mesh_visemes()


@pytest.fixture(scope="module")
def head():
    return head_mesh()


def half_pixel(size=512):
    """Half a pixel at the mouth, in mesh units, seen by the renderer's camera at `size` (the lips 'touch')."""
    camera = Camera(size, size)
    return 0.5 * (camera.distance - 0.9) / camera.focal


def mouth_columns(face, head):
    """Grid columns across the mouth: where the lips part when the jaw opens."""
    upper, lower = (head.grid[r] for r in head.lip_rows)
    shape = face.full(face.geometry("open"))
    gap = np.linalg.norm(shape[upper] - shape[lower], axis=1)
    return np.flatnonzero(gap > 0.01)


@pytest.mark.parametrize("label", ["rest", "bilabial"])
def test_closed_lips_touch_along_the_whole_mouth_on_a_smooth_line(face, head, label):
    columns = mouth_columns(face, head)
    upper, lower = (head.grid[r][columns] for r in head.lip_rows)
    shape = face.full(face.geometry(label))
    width = np.ptp(shape[upper, 0])
    assert width > 0.25  # the mouth is most of the way between the cheeks (the corners at about +-0.16)
    assert len(columns) >= 30  # enough vertices across it for a smooth line
    assert np.linalg.norm(shape[upper] - shape[lower], axis=1).max() < half_pixel()
    # Smooth: no vertex of the line stands off the line through its neighbours by a visible amount.
    line = shape[upper][np.argsort(shape[upper, 0])]
    bend = line[1:-1, 1] - 0.5 * (line[:-2, 1] + line[2:, 1])
    assert np.abs(bend).max() < half_pixel()


def winding_numbers(points, vertices, faces):
    """Generalised winding numbers of `points` with respect to a closed triangle mesh (1 inside, 0 outside)."""
    out = np.zeros(len(points))
    for start in range(0, len(points), 256):
        p = points[start:start + 256, None, None, :]
        a, b, c = (vertices[faces[:, k]][None] - p[:, :, 0] for k in range(3))
        la, lb, lc = (np.linalg.norm(v, axis=-1) for v in (a, b, c))
        det = np.einsum("pfk,pfk->pf", a, np.cross(b, c))
        div = la * lb * lc + np.einsum("pfk,pfk->pf", a, b) * lc + np.einsum("pfk,pfk->pf", b, c) * la \
            + np.einsum("pfk,pfk->pf", c, a) * lb
        out[start:start + 256] = 2 * np.arctan2(det, div).sum(axis=1) / (4 * np.pi)
    return out


def segments_cross_triangles(starts, ends, vertices, faces):
    """Whether any segment crosses any triangle (Moller-Trumbore, after a bounding-box test)."""
    tri = vertices[faces]
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    seg_lo, seg_hi = np.minimum(starts, ends), np.maximum(starts, ends)
    for k in range(len(starts)):
        near = np.flatnonzero(((lo <= seg_hi[k]) & (hi >= seg_lo[k])).all(axis=1))
        if len(near) == 0:
            continue
        a, b, c = tri[near, 0], tri[near, 1], tri[near, 2]
        direction = ends[k] - starts[k]
        e1, e2 = b - a, c - a
        p = np.cross(direction, e2)
        det = np.einsum("ij,ij->i", e1, p)
        ok = np.abs(det) > 1e-12
        inv = np.where(ok, 1 / np.where(ok, det, 1), 0)
        s = starts[k] - a
        u = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, e1)
        v = (q @ direction) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        if (ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)).any():
            return True
    return False


def edges(faces):
    pairs = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return np.unique(np.sort(pairs, axis=1), axis=0)


def test_teeth_and_tongue_stay_inside_the_cavity_in_every_viseme(face):
    names = list(face.part_names)
    part = np.asarray(face.parts)
    inside = np.isin(part, [names.index("teeth"), names.index("tongue")])
    skin = np.isin(part, [names.index(n) for n in ("skin", "lips", "mouth")])
    cavity = face.faces[part == names.index("mouth")]
    # The cavity closed across the lips' opening by a tent: each edge on its rim joined to a point in front.
    rim = np.concatenate([cavity[:, [0, 1]], cavity[:, [1, 2]], cavity[:, [2, 0]]])
    key = np.sort(rim, axis=1)
    _, where, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    rim = rim[count[where.ravel()] == 1]
    inner = np.unique(face.faces[inside])
    for label in face.labels:
        shape = face.full(face.geometry(label))
        centre = len(shape)
        closed = np.concatenate([cavity, np.column_stack([rim[:, 1], rim[:, 0], np.full(len(rim), centre)])])
        edge = shape[np.unique(rim)]
        apex = [edge[:, 0].mean(), edge[:, 1].mean(), edge[:, 2].max() + 0.1]
        points = np.concatenate([shape, [apex]])
        # The cavity's triangles face into it (its air is outside the head's flesh): inside, the winding is -1.
        winding = winding_numbers(shape[inner], points, closed)
        assert winding.max() < -0.5, f"{label}: a tooth or the tongue is outside the mouth's cavity"
        # Nothing of the teeth or tongue passes through the skin (lips, cavity), nor the skin through them.
        mouth_faces = face.faces[skin]
        nearby = np.abs(shape[mouth_faces].mean(axis=1)[:, 1] + 0.42) < 0.5
        teeth_edges = edges(face.faces[inside])
        assert not segments_cross_triangles(shape[teeth_edges[:, 0]], shape[teeth_edges[:, 1]], shape,
                                            mouth_faces[nearby]), label
        skin_edges = edges(mouth_faces[nearby])
        assert not segments_cross_triangles(shape[skin_edges[:, 0]], shape[skin_edges[:, 1]], shape,
                                            face.faces[inside]), label


def recoloured(face, name, colour=(0.0, 1.0, 0.0)):
    """The face's colours with the part `name` painted one flat colour."""
    colours = face.colours.copy()
    colours[np.unique(face.faces[np.asarray(face.parts) == list(face.part_names).index(name)])] = colour
    return colours


def green(image):
    return (image[..., 1].astype(int) - image[..., 0] > 100) & (image[..., 1].astype(int) - image[..., 2] > 100)


def test_the_renderer_hides_what_is_behind(face):
    """Teeth behind closed lips and eyeballs under shut lids do not show; open, they do."""
    camera = Camera(256, 256)
    teeth = recoloured(face, "teeth")
    rest = render_mesh(face.full(face.geometry("rest")), face.faces, teeth, camera, parts=face.parts)
    opened = render_mesh(face.full(face.geometry("open")), face.faces, teeth, camera, parts=face.parts)
    assert green(rest).sum() == 0 and green(opened).sum() > 40
    eyes = recoloured(face, "eyes")
    still = face.full(face.geometry("rest"))
    open_eyes = render_mesh(still, face.faces, eyes, camera, parts=face.parts)
    shut = render_mesh(still + face.blink, face.faces, eyes, camera, parts=face.parts)
    assert green(open_eyes).sum() > 40 and green(shut).sum() == 0
    # The same inputs, the same bytes.
    again = render_mesh(face.full(face.geometry("open")), face.faces, teeth, camera, parts=face.parts)
    assert np.array_equal(opened, again)


@pytest.mark.parametrize("label", ["rest", "open"])
def test_the_outer_surface_first_and_the_cached_normals_change_no_byte(face, label):
    """Culling what is inside the outer surface by tiles, and normals kept where nothing moves, are exact."""
    import imagehead

    renderer = MeshRenderer(face, imagehead.shape_model(face), size=(256, 256))
    shape = face.full(face.geometry(label)) + (face.blink if label == "open" else 0)
    normals = vertex_normals(shape, face.faces, outer=renderer.outer)
    assert np.array_equal(renderer._normals(shape), normals)
    common = dict(materials=renderer.materials, normals=normals, parts=renderer.parts)
    culled = render_mesh(shape, face.faces, face.colours, renderer.camera, outer=renderer.outer, **common)
    assert np.array_equal(culled, render_mesh(shape, face.faces, face.colours, renderer.camera, **common))
    assert np.array_equal(culled, renderer.render(shape))


def test_triangles_that_share_edges_cover_every_sample_once():
    """A jittered grid of triangles leaves no crack and no gap, at any sample, and back faces are culled."""
    rng = np.random.default_rng(3)
    n = 30
    points = np.stack(np.meshgrid(np.linspace(-3, 67, n), np.linspace(-3, 67, n)), axis=-1).reshape(-1, 2)
    points = points + rng.uniform(-0.5, 0.5, points.shape)  # no triangle turns over
    cells = [(i * n + j, i * n + j + 1, (i + 1) * n + j, (i + 1) * n + j + 1) for i in range(n - 1) for j in range(n - 1)]
    faces = np.array([[a, c, b] for a, b, c, d in cells] + [[b, c, d] for a, b, c, d in cells])
    ids = rasterise(points, np.full(len(points), 2.0), faces, 64, 64)
    assert (ids >= 0).all()
    assert (rasterise(points, np.full(len(points), 2.0), faces[:, ::-1], 64, 64) == -1).all()


def test_smooth_shading_has_no_facets(face):
    """Across the cheek (one part, smoothly curved), neighbouring pixels differ by at most a few levels."""
    image = render_mesh(face.full(face.geometry("rest")), face.faces, face.colours, Camera(512, 512),
                        parts=face.parts).astype(int)
    cheek = image[245:285, 330:360]  # the left cheek (x 0.3 to 0.4, y -0.2 to 0)
    assert np.abs(np.diff(cheek, axis=0)).max() <= 3 and np.abs(np.diff(cheek, axis=1)).max() <= 3


def test_glb_round_trips_with_normals(tmp_path):
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    targets = np.zeros((1, 4, 3))
    targets[0, 3] = [0, 0, 1]
    # Without normals they are computed (area-weighted, unit length), and the targets' deltas with them.
    write_glb(tmp_path / "a.glb", vertices, faces, targets=targets, target_names=["open"])
    data = read_glb(tmp_path / "a.glb")
    assert np.allclose(np.linalg.norm(data["normals"], axis=1), 1, atol=1e-6)
    assert data["normals"][3] @ [1, 1, 1] > 0  # outward at the apex
    # Given normals come back as written (to float32), and the parts as primitives with their materials.
    normals = vertices - vertices.mean(axis=0)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    write_glb(tmp_path / "b.glb", vertices, faces, normals=normals, parts=np.array([0, 0, 1, 1]),
              part_names=["skin", "teeth"])
    data = read_glb(tmp_path / "b.glb")
    assert np.allclose(data["normals"], normals, atol=1e-6)
    assert data["part_names"] == ["skin", "teeth"] and sorted(data["parts"].tolist()) == [0, 0, 1, 1]
    assert sorted(map(tuple, data["faces"].tolist())) == sorted(map(tuple, faces.tolist()))
    # The sample head carries its normals.
    head = read_glb(sample_head_path())
    assert head["normals"] is not None and np.allclose(np.linalg.norm(head["normals"], axis=1), 1, atol=1e-5)


def validator():
    """A command that runs the Khronos glTF validator on a file (npm package gltf-validator), or None."""
    node = shutil.which("node")
    if node is None:
        return None
    for root in (Path.cwd(), Path("/tmp/gv"), Path.home()):
        if (root / "node_modules" / "gltf-validator").is_dir():
            return node, root
    return None


SCRIPT = """const v = require('gltf-validator'); const fs = require('fs');
v.validateBytes(new Uint8Array(fs.readFileSync(process.argv[1]))).then(r => {
  console.log(JSON.stringify({errors: r.issues.numErrors, warnings: r.issues.numWarnings,
    messages: r.issues.messages.slice(0, 5).map(m => m.code + ' ' + m.pointer + ': ' + m.message)}));
});"""


@pytest.mark.parametrize("which", ["sample", "animated"])
def test_glb_passes_the_khronos_validator(tmp_path, which):
    found = validator()
    if found is None:
        pytest.skip("the Khronos glTF validator is not installed (npm install gltf-validator, with node)")
    node, root = found
    path = sample_head_path()
    if which == "animated":
        import imagehead

        path = tmp_path / "bob.glb"
        imagehead.say("Bob bought a map.", path, mesh="sample")
    out = subprocess.run([node, "-e", SCRIPT, str(path)], cwd=root, capture_output=True, text=True, timeout=120)
    report = json.loads(out.stdout)
    assert report["errors"] == 0 and report["warnings"] == 0, report["messages"]
