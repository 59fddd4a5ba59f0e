"""glTF binary (GLB) with morph targets, a morph-weight animation and the head's rotation.

trimesh reads and writes glTF geometry but drops morph targets and their
animation, which are the point here. Writing builds the glTF structures with
pygltflib (a maintained glTF 2.0 object model) and packs the binary buffer
with NumPy. Reading parses the GLB container and its JSON directly and checks
every index, offset, count and type against the file before decoding, so that
a user's malformed head is one :class:`~imagehead.errors.InputError` line
naming the file and the fault; sizes beyond :data:`MAX_VERTICES`,
:data:`MAX_FACES`, :data:`MAX_TARGETS`, :data:`MAX_KEYFRAMES` and
:data:`MAX_VALUES` are refused.
"""

import json
import struct
from pathlib import Path

import numpy as np

from .._io import atomic_path
from ..errors import InputError
from ._geometry import vertex_normals

__all__ = ["write_glb", "read_glb", "MAX_VERTICES", "MAX_FACES", "MAX_TARGETS", "MAX_KEYFRAMES",
           "MAX_VALUES"]

MAX_VERTICES = 2_000_000
"""The most vertices :func:`read_glb` accepts in a mesh (and in each morph target)."""
MAX_FACES = 4_000_000
"""The most triangles :func:`read_glb` accepts."""
MAX_TARGETS = 256
"""The most morph targets :func:`read_glb` accepts (a viseme set needs 10 to 15)."""
MAX_KEYFRAMES = 1_000_000
"""The most keyframes :func:`read_glb` accepts in a morph-weight animation."""
MAX_VALUES = 100_000_000
"""The most numbers :func:`read_glb` decodes from one file, all accessors together (800 MB as float64).

Accessors may share bytes or be zero-filled, so a small file could otherwise
ask for many gigabytes."""

_MAGIC, _VERSION = b"glTF", 2
_JSON_CHUNK, _BIN_CHUNK = 0x4E4F534A, 0x004E4942
_COMPONENTS = {5120: ("BYTE", "<i1"), 5121: ("UNSIGNED_BYTE", "<u1"), 5122: ("SHORT", "<i2"),
               5123: ("UNSIGNED_SHORT", "<u2"), 5125: ("UNSIGNED_INT", "<u4"), 5126: ("FLOAT", "<f4")}
_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_UNSIGNED = (5121, 5123, 5125)
# Required extensions that change how geometry is stored; imagehead cannot decode them.
_UNDECODABLE = ("KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_meshopt_compression")

_FLOAT, _UINT32 = 5126, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
# Roughness of each named part's material (metal-free PBR; the vertex colours are the base colour).
_ROUGHNESS = {"skin": 0.7, "lips": 0.45, "mouth": 0.8, "teeth": 0.3, "tongue": 0.5, "eyes": 0.12}


def write_glb(path, vertices, faces, *, colours=None, targets=None, target_names=None, animation=None, weights=None,
              head_motion=None, normals=None, target_normals=None, parts=None, part_names=None):
    """Write a triangle mesh with morph targets (and optionally their weights and its rotation over time) as GLB.

    The result reads back with :func:`read_glb`. The mesh is node 0,
    ``head``; with `head_motion` it hangs under node 1, ``neck``, which sits
    at the pivot and turns (glTF turns a node about its origin, so the
    ``head`` node is moved back by the pivot: at rest the two cancel and the
    mesh is where its vertices say).

    Parameters
    ----------
    path : str or os.PathLike
    vertices : (n, 3) float ndarray
    faces : (m, 3) int ndarray
    colours : (n, 3) float ndarray, optional
        Vertex colours in [0, 1] (COLOR_0).
    targets : (k, n, 3) float ndarray, optional
        Morph-target displacements.
    target_names : list of str, optional
        Written as the mesh's ``extras.targetNames`` (what three.js and
        Blender read).
    animation : (times (f,), weights (f, k)), optional
        A LINEAR animation of the morph weights.
    weights : (k,) array_like, optional
        The mesh's default morph weights (zeros).
    head_motion : (pivot (3,), rotations (f, 4)), optional
        The head's rotation about `pivot` at each of `animation`'s times,
        as unit quaternions ``[x, y, z, w]``; animated LINEAR (spherical
        interpolation) like the weights, on the ``neck`` node.
    normals : (n, 3) float ndarray, optional
        Vertex normals (NORMAL); default area-weighted from the triangles
        (:func:`~imagehead.mesh._geometry.vertex_normals`). Written unit length.
    target_normals : (k, n, 3) float ndarray, optional
        Each morph target's normal displacements; default the change of the
        default normals from the base mesh to the base plus the target.
    parts : (m,) int ndarray, optional
        Which part each triangle belongs to: one primitive per part, each
        with its material (named by `part_names`), all sharing the
        vertices and the morph targets. Default: one primitive, no material.
    part_names : list of str, optional
        A name per part index (``skin``, ``lips``, ``teeth``, ``eyes`` ...,
        which get the roughness of their kind; others a middling one).

    Raises
    ------
    InputError
        For arrays of the wrong shape, NaN or infinite values, faces that
        index no vertex, names that do not match the targets one to one,
        parts that do not give each triangle a named part, or `head_motion`
        without `animation` or with a rotation per key that is not one unit
        quaternion.
    """
    import pygltflib as g

    vertices, faces = _checked_mesh(vertices, faces, colours, targets, target_names)
    groups = _checked_parts(parts, part_names, len(faces))
    normals, target_normals = _normals(vertices, faces, normals, target_normals, targets)
    chunks, views, accessors = [], [], []

    def add(array, component, kind, target=None, bounds=False):
        data = np.ascontiguousarray(array).tobytes()
        offset = sum(len(c) for c in chunks)
        chunks.append(data + b"\0" * (-len(data) % 4))
        views.append(g.BufferView(buffer=0, byteOffset=offset, byteLength=len(data), target=target))
        accessor = g.Accessor(bufferView=len(views) - 1, componentType=component, count=int(array.shape[0]),
                              type=kind)
        if bounds:
            flat = array.reshape(len(array), -1)
            accessor.min = [float(v) for v in flat.min(axis=0)]
            accessor.max = [float(v) for v in flat.max(axis=0)]
        accessors.append(accessor)
        return len(accessors) - 1

    attributes = g.Attributes(POSITION=add(vertices, _FLOAT, "VEC3", _ARRAY_BUFFER, bounds=True))
    if colours is not None:
        attributes.COLOR_0 = add(np.asarray(colours, dtype=np.float32), _FLOAT, "VEC3", _ARRAY_BUFFER)
    indices = [add(faces[rows].reshape(-1), _UINT32, "SCALAR", _ELEMENT_ARRAY_BUFFER) for _, rows in groups]
    targets = [] if targets is None else np.asarray(targets, dtype=np.float32)
    target_attributes = [g.Attributes(POSITION=add(t, _FLOAT, "VEC3", _ARRAY_BUFFER, bounds=True)) for t in targets]
    mesh = g.Mesh(primitives=[])
    if len(targets):
        mesh.weights = [float(w) for w in (np.zeros(len(targets)) if weights is None else weights)]
        mesh.extras = {"targetNames": list(target_names or [f"target{i}" for i in range(len(targets))])}
    pivot, rotations = _checked_motion(head_motion, animation)
    nodes = [g.Node(mesh=0, name="head")]
    if pivot is not None:
        # Node 0 stays the mesh (the weights' channel names it); the neck above it turns about the pivot.
        nodes[0].translation = [0.0 - float(c) for c in pivot]  # 0.0 - c: no "-0.0" in the JSON
        nodes.append(g.Node(name="neck", translation=[float(c) for c in pivot], children=[0]))
    gltf = g.GLTF2(scene=0, scenes=[g.Scene(nodes=[len(nodes) - 1])], nodes=nodes, meshes=[mesh],
                   asset=g.Asset(version="2.0", generator="imagehead"))
    if animation is not None:
        times, values = (np.asarray(a, dtype=np.float32) for a in animation)
        if values.shape != (len(times), len(targets)):
            raise InputError(f"animation weights have shape {values.shape}, expected ({len(times)}, {len(targets)})")
        if rotations is not None and len(rotations) != len(times):
            raise InputError(f"head_motion has {len(rotations)} rotations for {len(times)} animation times; "
                             "give one per time")
        time_accessor = add(times, _FLOAT, "SCALAR", bounds=True)
        weight_accessor = add(values.reshape(-1), _FLOAT, "SCALAR")
        samplers = [g.AnimationSampler(input=time_accessor, output=weight_accessor, interpolation="LINEAR")]
        channels = [g.AnimationChannel(sampler=0, target=g.AnimationChannelTarget(node=0, path="weights"))]
        if rotations is not None:
            # The same keys as the weights, so the head and the mouth move on the same frames.
            samplers.append(g.AnimationSampler(input=time_accessor, output=add(rotations, _FLOAT, "VEC4"),
                                               interpolation="LINEAR"))
            channels.append(g.AnimationChannel(sampler=1, target=g.AnimationChannelTarget(node=1, path="rotation")))
        gltf.animations = [g.Animation(name="speech", samplers=samplers, channels=channels)]
    # Normals last, after the accessors older files had, so those keep their numbers.
    attributes.NORMAL = add(normals, _FLOAT, "VEC3", _ARRAY_BUFFER)
    for target, delta in zip(target_attributes, target_normals, strict=True):
        target.NORMAL = add(delta, _FLOAT, "VEC3", _ARRAY_BUFFER)
    for index, (name, _) in zip(indices, groups, strict=True):
        primitive = g.Primitive(attributes=attributes, indices=index, mode=4)
        if target_attributes:
            primitive.targets = target_attributes
        if name is not None:
            primitive.material = len(gltf.materials)
            gltf.materials.append(g.Material(name=name, pbrMetallicRoughness=g.PbrMetallicRoughness(
                baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0, roughnessFactor=_ROUGHNESS.get(name, 0.6))))
        mesh.primitives.append(primitive)
    blob = b"".join(chunks)
    gltf.buffers = [g.Buffer(byteLength=len(blob))]
    gltf.bufferViews, gltf.accessors = views, accessors
    gltf.set_binary_blob(blob)
    with atomic_path(path) as tmp:
        gltf.save_binary(str(tmp))


def _checked_parts(parts, part_names, m):
    """Check write_glb's `parts`; return [(material name or None, rows of faces)] in part order."""
    if parts is None:
        return [(None, slice(None))]
    parts = np.asarray(parts)
    names = list(part_names or [])
    if parts.shape != (m,) or parts.dtype.kind not in "iu":
        raise InputError(f"parts have shape {parts.shape} ({parts.dtype}), expected ({m},) integers: one per face")
    if parts.min() < 0 or parts.max() >= len(names):
        raise InputError(f"parts number {parts.min()} to {parts.max()}; there are {len(names)} part names")
    return [(str(names[p]), np.flatnonzero(parts == p)) for p in np.unique(parts)]


def _normals(vertices, faces, normals, target_normals, targets):
    """Return unit vertex normals (n, 3) and the targets' normal displacements (k, n, 3), float32."""
    base = vertex_normals(vertices, faces) if normals is None else np.asarray(normals, dtype=np.float64)
    if base.shape != vertices.shape or not np.isfinite(base).all():
        raise InputError(f"normals have shape {base.shape}, expected {vertices.shape}, all finite")
    length = np.linalg.norm(base, axis=1, keepdims=True)
    base = np.where(length > 0, base / np.where(length > 0, length, 1), [0.0, 0.0, 1.0])
    k = 0 if targets is None else len(targets)
    if target_normals is None:
        moved = [vertex_normals(vertices.astype(np.float64) + t, faces) - base
                 for t in np.asarray(targets if k else [])]
        target_normals = np.array(moved).reshape(k, *vertices.shape)
    target_normals = np.asarray(target_normals, dtype=np.float64)
    if target_normals.shape != (k, *vertices.shape) or not np.isfinite(target_normals).all():
        raise InputError(f"target_normals have shape {target_normals.shape}, expected ({k}, *{vertices.shape}), "
                         "all finite")
    return base.astype(np.float32), target_normals.astype(np.float32)


def _checked_motion(head_motion, animation):
    """Check write_glb's `head_motion`; return the pivot (3,) float64 and the rotations (f, 4) float32, or Nones."""
    if head_motion is None:
        return None, None
    if animation is None:
        raise InputError("head_motion needs animation: the rotations are keyed at the animation's times")
    pivot, rotations = (np.asarray(a, dtype=np.float64) for a in head_motion)
    if pivot.shape != (3,) or rotations.ndim != 2 or rotations.shape[1] != 4:
        raise InputError(f"head_motion has a pivot of shape {pivot.shape} and rotations of shape {rotations.shape}, "
                         "expected (3,) and (f, 4)")
    if not (np.isfinite(pivot).all() and np.isfinite(rotations).all()):
        raise InputError("head_motion holds NaN or infinite values")
    norms = np.linalg.norm(rotations, axis=1)
    if np.abs(norms - 1).max(initial=0.0) > 1e-6:
        raise InputError(f"head_motion rotation {int(np.argmax(np.abs(norms - 1)))} has length "
                         f"{norms[np.argmax(np.abs(norms - 1))]:.6g}; rotations are unit quaternions [x, y, z, w]")
    # Renormalised after rounding to float32: viewers and the glTF validator expect unit length.
    rotations = rotations.astype(np.float32)
    return pivot, (rotations / np.linalg.norm(rotations, axis=1, keepdims=True)).astype(np.float32)


def _checked_mesh(vertices, faces, colours, targets, target_names):
    """Check write_glb's arrays; return the vertices as float32 and the faces as uint32."""
    vertices, faces = np.asarray(vertices), np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
        raise InputError(f"vertices have shape {vertices.shape}, expected (n, 3) with n >= 1")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0 or faces.dtype.kind not in "iu":
        raise InputError(f"faces have shape {faces.shape} ({faces.dtype}), expected (m, 3) integers with m >= 1")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InputError(f"faces index vertices {faces.min()} to {faces.max()}; there are {len(vertices)}")
    with np.errstate(over="ignore", invalid="ignore"):  # checked as written: 1e39 is inf in float32
        arrays = {"vertices": vertices.astype(np.float32)}
        if colours is not None:
            arrays["colours"] = np.asarray(colours).astype(np.float32)
        if targets is not None and len(targets):
            arrays["targets"] = np.asarray(targets).astype(np.float32)
    if "colours" in arrays and arrays["colours"].shape != vertices.shape:
        raise InputError(f"colours have shape {arrays['colours'].shape}, expected {vertices.shape}")
    if "targets" in arrays:
        if arrays["targets"].shape[1:] != vertices.shape:
            raise InputError(f"targets have shape {arrays['targets'].shape}, expected (k, *{vertices.shape})")
        if target_names is not None and len(target_names) != len(arrays["targets"]):
            raise InputError(f"{len(target_names)} target names for {len(arrays['targets'])} targets")
    for name, array in arrays.items():
        if not np.isfinite(array).all():
            raise InputError(f"{name} hold NaN or infinite values")
    return arrays["vertices"], faces.astype(np.uint32)


def read_glb(path):
    """Read the first mesh of a GLB: vertices, faces, colours, morph targets and their names, animation.

    The file is checked against the glTF 2.0 binary layout before anything is
    decoded: every index, offset, count and stride must lie inside the file, so
    a damaged or hostile file is refused with one line, never half-read.

    Parameters
    ----------
    path : str or os.PathLike
        A binary glTF (``.glb``) file; its buffers must be in the file.

    Returns
    -------
    data : dict
        ``vertices`` (n, 3), ``faces`` (m, 3), ``colours`` (n, 3) or None,
        ``normals`` (n, 3) or None, ``targets`` (k, n, 3), ``target_names``
        (k,), ``animation`` (times (f,), weights (f, k)) or None, ``parts``
        (m,) and ``part_names``: the first primitive's triangles, then
        those of every later primitive over the same vertices (a mesh split
        by material), each triangle's primitive in ``parts`` and each
        primitive's material name (None without one) in ``part_names``.

    Raises
    ------
    InputError
        For a missing, unreadable, truncated or non-GLB file; JSON that does
        not parse; a missing mesh, primitive or POSITION; an accessor, buffer
        view or buffer that is out of range or of an unknown or unsuitable
        component type or type; indices outside the vertices; targets whose
        vertex count differs from the base; NaN or infinite values; or more
        than :data:`MAX_VERTICES`, :data:`MAX_FACES`, :data:`MAX_TARGETS`,
        :data:`MAX_KEYFRAMES` or :data:`MAX_VALUES`.
    """
    glb = _Glb(Path(path))
    mesh = glb.item("meshes", 0, "the mesh")
    primitives = glb.field(mesh, "primitives", list, "mesh 0")
    if not primitives:
        glb.fail("mesh 0 has no primitives")
    primitive = glb.item_of(primitives, 0, "primitive", "mesh 0")
    attributes = glb.field(primitive, "attributes", dict, "primitive 0 of mesh 0")
    if "POSITION" not in attributes:
        glb.fail("primitive 0 of mesh 0 has no POSITION attribute")
    mode = glb.integer(primitive, "mode", "primitive 0 of mesh 0", default=4)
    if mode != 4:
        glb.fail(f"primitive 0 of mesh 0 has mode {mode}; imagehead reads triangles (mode 4)")

    vertices = glb.accessor(attributes["POSITION"], "POSITION", ("VEC3",), limit=MAX_VERTICES,
                            limit_name="MAX_VERTICES")
    n = len(vertices)
    faces = glb.faces(primitive, n)
    colours = None
    if "COLOR_0" in attributes:
        colours = glb.accessor(attributes["COLOR_0"], "COLOR_0", ("VEC3", "VEC4"), limit=MAX_VERTICES,
                               limit_name="MAX_VERTICES", normalize=True)[:, :3]
        if len(colours) != n:
            glb.fail(f"COLOR_0 has {len(colours)} colours, the mesh {n} vertices")

    parts, part_names = np.zeros(len(faces), np.int64), [glb.material_name(primitive)]
    # Further primitives over the same vertices (one per material): their triangles join the mesh.
    for p in range(1, len(primitives)):
        other = glb.item_of(primitives, p, "primitive", "mesh 0")
        shared = glb.field(other, "attributes", dict, f"primitive {p} of mesh 0").get("POSITION")
        if shared != attributes["POSITION"] or glb.integer(other, "mode", f"primitive {p} of mesh 0", default=4) != 4:
            continue
        more = glb.faces(other, n)
        faces = np.concatenate([faces, more])
        parts = np.concatenate([parts, np.full(len(more), len(part_names))])
        part_names.append(glb.material_name(other))
    if len(faces) > MAX_FACES:
        glb.fail(f"{len(faces):,} triangles, more than the {MAX_FACES:,} imagehead reads (MAX_FACES)")

    targets = glb.field(primitive, "targets", list, "primitive 0 of mesh 0", default=[])
    if len(targets) > MAX_TARGETS:
        glb.fail(f"{len(targets)} morph targets, more than the {MAX_TARGETS} imagehead reads (MAX_TARGETS)")
    displacements = np.zeros((len(targets), n, 3))
    for i in range(len(targets)):
        target = glb.item_of(targets, i, "morph target", "primitive 0")
        if "POSITION" not in target:
            continue  # a target that moves only normals or colours: no displacement
        displacement = glb.accessor(target["POSITION"], f"POSITION of morph target {i}", ("VEC3",),
                                    limit=MAX_VERTICES, limit_name="MAX_VERTICES")
        if len(displacement) != n:
            glb.fail(f"morph target {i} has {len(displacement)} vertices, the mesh {n}")
        displacements[i] = displacement
    normals = None
    if "NORMAL" in attributes:
        normals = glb.accessor(attributes["NORMAL"], "NORMAL", ("VEC3",), limit=MAX_VERTICES,
                               limit_name="MAX_VERTICES")
        if len(normals) != n:
            glb.fail(f"NORMAL has {len(normals)} normals, the mesh {n} vertices")

    return {"vertices": vertices, "faces": faces, "colours": colours, "normals": normals, "targets": displacements,
            "target_names": glb.target_names(mesh, len(targets)), "animation": glb.animation(),
            "parts": parts, "part_names": part_names}


class _Glb:
    """A GLB file checked as far as its container, with checked access to its JSON and binary chunk."""

    def __init__(self, path):
        self.path = path
        self.name = repr(str(path))
        if not path.exists():
            raise InputError(f"mesh {self.name} does not exist")
        if not path.is_file():
            raise InputError(f"mesh {self.name} is not a file")
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise InputError(f"cannot read {self.name}: {exc.strerror or exc}") from None
        self.doc, self.bin = self._chunks(data)
        self.budget = MAX_VALUES
        required = self.field(self.doc, "extensionsRequired", list, "the file", default=[])
        undecodable = [e for e in required if e in _UNDECODABLE]
        if undecodable:
            self.fail(f"the geometry is compressed with {', '.join(map(str, undecodable))}, which imagehead "
                      "does not decode; export the GLB without compression")

    def fail(self, reason):
        raise InputError(f"{self.name}: {reason}")

    def _container(self, reason):
        raise InputError(f"cannot read {self.name} as GLB: {reason}")

    def _chunks(self, data):
        """Split the file into its JSON document and binary chunk (or None), checking the header."""
        if data[:1] in (b"{", b" ", b"\n", b"\r", b"\t") or data[:3] == b"\xef\xbb\xbf":
            self._container("it is a JSON (.gltf) file; export the mesh as binary glTF (.glb)")
        if data[:4] != _MAGIC:
            self._container(f"it does not start with 'glTF' (it starts with {data[:4]!r})")
        if len(data) < 12:
            self._container(f"truncated: {len(data)} bytes, shorter than the 12-byte header")
        version, length = struct.unpack_from("<II", data, 4)
        if version != _VERSION:
            self._container(f"container version {version}; imagehead reads glTF 2 (version 2)")
        if length != len(data):
            what = "truncated" if length > len(data) else "trailing bytes"
            self._container(f"{what}: the header gives {length} bytes, the file has {len(data)}")
        chunks, offset = [], 12
        while offset < length and len(chunks) < 2:  # JSON, then BIN; later chunks are for extensions
            if offset + 8 > length:
                self._container(f"truncated: chunk header at byte {offset} runs past the end ({length} bytes)")
            size, kind = struct.unpack_from("<II", data, offset)
            if offset + 8 + size > length:
                self._container(f"truncated: a {size}-byte chunk at byte {offset} runs past the end "
                                f"({length} bytes)")
            chunks.append((kind, memoryview(data)[offset + 8:offset + 8 + size]))
            offset += 8 + size
        if not chunks or chunks[0][0] != _JSON_CHUNK:
            self._container("the first chunk is not the JSON chunk")
        try:
            doc = json.loads(bytes(chunks[0][1]).decode("utf-8"))
        except UnicodeDecodeError as exc:
            self._container(f"the JSON chunk is not UTF-8 ({exc.reason} at byte {exc.start})")
        except RecursionError:
            self._container("the JSON chunk is nested too deeply")
        except json.JSONDecodeError as exc:
            self._container(f"the JSON chunk is not valid JSON ({exc})")
        except ValueError:  # an integer of thousands of digits
            self._container("the JSON chunk holds a number of thousands of digits")
        if not isinstance(doc, dict):
            self._container(f"the JSON chunk holds a {type(doc).__name__}, not an object")
        binary = next((view for kind, view in chunks[1:2] if kind == _BIN_CHUNK), None)
        return doc, binary

    # -- checked access to the JSON document ---------------------------------------------------------------
    def field(self, obj, key, kind, where, *, default=None):
        """Return ``obj[key]`` if it is a `kind` (list, dict, str); `default` when absent."""
        if key not in obj:
            if default is None:
                self.fail(f"{where} has no {key!r}")
            return default
        value = obj[key]
        if not isinstance(value, kind):
            self.fail(f"{where}: {key!r} is {_show(value)}, not a JSON {_JSON_KIND[kind]}")
        return value

    def integer(self, obj, key, where, *, default=None, minimum=0):
        """Return ``obj[key]``, an integer >= `minimum`; `default` when absent (an error when None)."""
        if key not in obj and default is not None:
            return default
        value = obj.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            self.fail(f"{where}: {key!r} is {_show(value)}, not an integer >= {minimum}")
        return value

    def item_of(self, items, index, noun, where):
        """Return object `index` of the JSON list `items`, which must exist and be an object."""
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(items):
            self.fail(f"{where} refers to {noun} {_show(index)}; there are {len(items)}")
        if not isinstance(items[index], dict):
            self.fail(f"{noun} {index} is {_show(items[index])}, not a JSON object")
        return items[index]

    def item(self, collection, index, what):
        """Return ``doc[collection][index]``, checked; `what` names who refers to it."""
        items = self.field(self.doc, collection, list, "the file", default=[])
        if not items:
            self.fail(f"the file has no {collection}")
        return self.item_of(items, index, _SINGULAR[collection], what)

    # -- binary data ----------------------------------------------------------------------------------------
    def buffer(self, index, what):
        """Return the bytes of buffer `index`, which must be the GLB's binary chunk."""
        buffer = self.item("buffers", index, what)
        if "uri" in buffer:
            self.fail(f"buffer {index} is stored outside the file ({str(buffer['uri'])[:40]!r}); "
                      "export a self-contained .glb")
        length = self.integer(buffer, "byteLength", f"buffer {index}", minimum=1)
        if index != 0 or self.bin is None:
            self.fail(f"buffer {index} has no binary chunk to refer to")
        if length > len(self.bin):
            self.fail(f"buffer {index} declares {length} bytes, the binary chunk holds {len(self.bin)}")
        return self.bin[:length]

    def view(self, index, offset, count, dtype, width, what):
        """Return `count` elements of `width` `dtype` values from buffer view `index` at `offset`."""
        view = self.item("bufferViews", index, what)
        where = f"bufferView {index}"
        data = self.buffer(self.integer(view, "buffer", where), where)
        start = self.integer(view, "byteOffset", where, default=0)
        length = self.integer(view, "byteLength", where, minimum=1)
        if start + length > len(data):
            self.fail(f"{where} (bytes {start} to {start + length}) runs past the end of its buffer "
                      f"({len(data)} bytes)")
        element = dtype.itemsize * width
        stride = self.integer(view, "byteStride", where, default=element, minimum=4)
        if stride < element or stride > 252:
            self.fail(f"{where}: byteStride {stride} does not fit {what}'s {element}-byte elements "
                      "(it must lie between the element size and 252)")
        need = offset + stride * (count - 1) + element
        if need > length:
            self.fail(f"{what}: {count} elements of {element} bytes every {stride} from byte {offset} need "
                      f"{need} bytes; {where} has {length}")
        raw = data[start + offset:start + need]
        return np.ndarray((count, width), dtype=dtype, buffer=raw, strides=(stride, dtype.itemsize)).copy()

    def accessor(self, index, what, types, *, limit, limit_name, components=None, normalize=False,
                 integer=False):
        """Decode accessor `index` (used as `what`) into a (count, width) array.

        Floats are returned as float64 and must be finite; integers are kept as
        int64 when `integer`, scaled to [0, 1] / [-1, 1] when `normalize` or the
        accessor says ``normalized``, and otherwise converted as they are.
        """
        accessor = self.item("accessors", index, what)
        where = f"accessor {index} ({what})"
        component, kind = accessor.get("componentType"), accessor.get("type")
        if type(component) is not int or component not in _COMPONENTS:
            self.fail(f"{where} has componentType {_show(component)}; known: "
                      + ", ".join(f"{c} ({name})" for c, (name, _) in _COMPONENTS.items()))
        if not isinstance(kind, str) or kind not in _WIDTHS:
            self.fail(f"{where} has type {_show(kind)}; known: {', '.join(_WIDTHS)}")
        allowed = components or ((5126, 5121, 5123) if normalize else (5126,))
        if kind not in types or component not in allowed:
            self.fail(f"{where} is {kind} of {_COMPONENTS[component][0]}; expected {' or '.join(types)} of "
                      + " or ".join(_COMPONENTS[c][0] for c in allowed))
        count = self.integer(accessor, "count", where, minimum=1)
        if count > limit:
            self.fail(f"{where} has {count:,} elements, more than the {limit:,} imagehead reads ({limit_name})")
        dtype, width = np.dtype(_COMPONENTS[component][1]), _WIDTHS[kind]
        if count * width > self.budget:
            self.fail(f"{where} would take the numbers decoded from the file past {MAX_VALUES:,} "
                      "(MAX_VALUES)")
        self.budget -= count * width
        if "bufferView" in accessor:
            offset = self.integer(accessor, "byteOffset", where, default=0)
            values = self.view(accessor["bufferView"], offset, count, dtype, width, where)
        else:
            values = np.zeros((count, width), dtype=dtype)
        if "sparse" in accessor:
            self._sparse(accessor["sparse"], values, where)
        if integer:
            return values.astype(np.int64).reshape(count) if width == 1 else values.astype(np.int64)
        if dtype.kind in "iu" and (normalize or accessor.get("normalized") is True):
            scale = float(np.iinfo(dtype).max)
            values = np.maximum(values / scale, -1.0)
        values = values.astype(np.float64)
        if not np.isfinite(values).all():
            bad = np.argwhere(~np.isfinite(values))[0][0]
            self.fail(f"{where} holds NaN or infinite values (element {bad} is {values[bad].tolist()})")
        return values.reshape(count) if width == 1 else values

    def _sparse(self, sparse, values, where):
        """Apply a sparse accessor's substitutions to `values` in place."""
        if not isinstance(sparse, dict):
            self.fail(f"{where}: 'sparse' is {_show(sparse)}, not a JSON object")
        count = self.integer(sparse, "count", f"{where} sparse", minimum=1)
        if count > len(values):
            self.fail(f"{where}: sparse count {count} exceeds the accessor's {len(values)} elements")
        indices = self.field(sparse, "indices", dict, f"{where} sparse")
        component = indices.get("componentType")
        if type(component) is not int or component not in _UNSIGNED:
            self.fail(f"{where}: sparse indices have componentType {_show(component)}; expected "
                      + " or ".join(f"{c} ({_COMPONENTS[c][0]})" for c in _UNSIGNED))
        positions = self.view(indices.get("bufferView"), self.integer(indices, "byteOffset", where, default=0),
                              count, np.dtype(_COMPONENTS[component][1]), 1, f"{where} sparse indices")[:, 0]
        if positions.max() >= len(values):
            self.fail(f"{where}: sparse index {int(positions.max())} is out of range for "
                      f"{len(values)} elements")
        substitutes = self.field(sparse, "values", dict, f"{where} sparse")
        values[positions] = self.view(substitutes.get("bufferView"),
                                      self.integer(substitutes, "byteOffset", where, default=0),
                                      count, values.dtype, values.shape[1], f"{where} sparse values")

    # -- the parts read_glb needs ---------------------------------------------------------------------------
    def faces(self, primitive, n):
        """Return the (m, 3) triangles of `primitive` over `n` vertices, checked."""
        if "indices" in primitive:
            flat = self.accessor(primitive["indices"], "indices", ("SCALAR",), limit=3 * MAX_FACES,
                                 limit_name="3 x MAX_FACES", components=_UNSIGNED, integer=True)
        elif n % 3 == 0:
            flat = np.arange(n)
        else:
            self.fail(f"the mesh has no indices and {n} vertices, not a multiple of 3 (no triangles)")
        if len(flat) % 3:
            self.fail(f"{len(flat)} indices, not a multiple of 3 (triangles)")
        bad = np.flatnonzero(flat >= n)
        if len(bad):
            self.fail(f"index {int(flat[bad[0]])} (at position {int(bad[0])}) is out of range for {n} vertices")
        return flat.reshape(-1, 3)

    def material_name(self, primitive):
        """Return the name of `primitive`'s material, ``material<i>`` if it has none, or None with no material."""
        if "material" not in primitive:
            return None
        materials = self.field(self.doc, "materials", list, "the file", default=[])
        material = self.item_of(materials, primitive["material"], "material", "a primitive")
        name = material.get("name")
        return name if isinstance(name, str) else f"material{primitive['material']}"

    def target_names(self, mesh, k):
        """Return the mesh's ``extras.targetNames`` if there is one per target, else target0, target1 ..."""
        extras = mesh.get("extras")
        names = extras.get("targetNames") if isinstance(extras, dict) else None
        if names is not None and (not isinstance(names, list) or not all(isinstance(n, str) for n in names)):
            self.fail(f"mesh 0: extras.targetNames is {_show(names)}, not a list of strings")
        if names is None or len(names) != k:
            return [f"target{i}" for i in range(k)]
        return list(names)

    def animation(self):
        """Return the first morph-weight animation as (times (f,), weights (f, k)), or None."""
        animations = self.field(self.doc, "animations", list, "the file", default=[])
        for a in range(len(animations)):
            animation = self.item_of(animations, a, "animation", "the file")
            channels = self.field(animation, "channels", list, f"animation {a}")
            samplers = self.field(animation, "samplers", list, f"animation {a}")
            for c in range(len(channels)):
                channel = self.item_of(channels, c, "channel", f"animation {a}")
                target = self.field(channel, "target", dict, f"animation {a} channel {c}")
                if target.get("path") != "weights":
                    continue
                sampler = self.item_of(samplers, channel.get("sampler"), "sampler", f"animation {a} channel {c}")
                where = f"animation {a} sampler {channel['sampler']}"
                times = self.accessor(self.integer(sampler, "input", where), f"{where} input", ("SCALAR",),
                                      limit=MAX_KEYFRAMES, limit_name="MAX_KEYFRAMES")
                output = self.accessor(self.integer(sampler, "output", where), f"{where} output", ("SCALAR",),
                                       limit=MAX_KEYFRAMES * MAX_TARGETS * 3,
                                       limit_name="MAX_KEYFRAMES x MAX_TARGETS x 3", normalize=True)
                if len(output) % len(times):
                    self.fail(f"{where}: {len(output)} weights for {len(times)} keyframes, not a multiple")
                return times, output.reshape(len(times), -1)
        return None


_SINGULAR = {"meshes": "mesh", "accessors": "accessor", "bufferViews": "bufferView", "buffers": "buffer"}
_JSON_KIND = {list: "array", dict: "object", str: "string"}


def _show(value):
    """Return a short description of a JSON value for a message."""
    if isinstance(value, list):
        return f"an array of {len(value)}"
    if isinstance(value, dict):
        return "an object"
    text = json.dumps(value) if not isinstance(value, float) or np.isfinite(value) else repr(value)
    return text if len(text) <= 40 else text[:37] + "..."
