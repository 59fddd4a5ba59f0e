"""glTF binary (GLB) with morph targets and a morph-weight animation, through pygltflib.

trimesh reads and writes glTF geometry but drops morph targets and their
animation, which are the point here, so this module builds and parses the
glTF structures with pygltflib (a maintained glTF 2.0 object model) and packs
the binary buffer with NumPy.
"""

from pathlib import Path

import numpy as np

from .._io import atomic_path
from ..errors import InputError

__all__ = ["write_glb", "read_glb"]

_FLOAT, _UINT32 = 5126, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def write_glb(path, vertices, faces, *, colours=None, targets=None, target_names=None, animation=None, weights=None):
    """Write a triangle mesh with morph targets (and optionally their weights over time) as GLB.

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
    """
    import pygltflib as g

    vertices = np.asarray(vertices, dtype=np.float32)
    faces = np.asarray(faces, dtype=np.uint32)
    chunks, views, accessors = [], [], []

    def add(array, component, kind, target=None, bounds=False):
        data = np.ascontiguousarray(array).tobytes()
        offset = sum(len(c) for c in chunks)
        chunks.append(data + b"\0" * (-len(data) % 4))
        views.append(g.BufferView(buffer=0, byteOffset=offset, byteLength=len(data), target=target))
        count = array.shape[0] if kind == "SCALAR" and array.ndim == 1 else array.shape[0]
        accessor = g.Accessor(bufferView=len(views) - 1, componentType=component, count=int(count), type=kind)
        if bounds:
            flat = array.reshape(len(array), -1)
            accessor.min = [float(v) for v in flat.min(axis=0)]
            accessor.max = [float(v) for v in flat.max(axis=0)]
        accessors.append(accessor)
        return len(accessors) - 1

    attributes = g.Attributes(POSITION=add(vertices, _FLOAT, "VEC3", _ARRAY_BUFFER, bounds=True))
    if colours is not None:
        attributes.COLOR_0 = add(np.asarray(colours, dtype=np.float32), _FLOAT, "VEC3", _ARRAY_BUFFER)
    indices = add(faces.reshape(-1), _UINT32, "SCALAR", _ELEMENT_ARRAY_BUFFER)
    primitive = g.Primitive(attributes=attributes, indices=indices, mode=4)
    targets = [] if targets is None else np.asarray(targets, dtype=np.float32)
    if len(targets):
        primitive.targets = [g.Attributes(POSITION=add(t, _FLOAT, "VEC3", _ARRAY_BUFFER, bounds=True)) for t in targets]
    mesh = g.Mesh(primitives=[primitive])
    if len(targets):
        mesh.weights = [float(w) for w in (np.zeros(len(targets)) if weights is None else weights)]
        mesh.extras = {"targetNames": list(target_names or [f"target{i}" for i in range(len(targets))])}
    gltf = g.GLTF2(scene=0, scenes=[g.Scene(nodes=[0])], nodes=[g.Node(mesh=0, name="head")], meshes=[mesh],
                   asset=g.Asset(version="2.0", generator="imagehead"))
    if animation is not None:
        times, values = (np.asarray(a, dtype=np.float32) for a in animation)
        if values.shape != (len(times), len(targets)):
            raise InputError(f"animation weights have shape {values.shape}, expected ({len(times)}, {len(targets)})")
        time_accessor = add(times, _FLOAT, "SCALAR", bounds=True)
        weight_accessor = add(values.reshape(-1), _FLOAT, "SCALAR")
        gltf.animations = [g.Animation(name="speech", samplers=[
            g.AnimationSampler(input=time_accessor, output=weight_accessor, interpolation="LINEAR")],
            channels=[g.AnimationChannel(sampler=0, target=g.AnimationChannelTarget(node=0, path="weights"))])]
    blob = b"".join(chunks)
    gltf.buffers = [g.Buffer(byteLength=len(blob))]
    gltf.bufferViews, gltf.accessors = views, accessors
    gltf.set_binary_blob(blob)
    with atomic_path(path) as tmp:
        gltf.save_binary(str(tmp))


def read_glb(path):
    """Read the first mesh of a GLB: vertices, faces, colours, morph targets and their names, animation.

    Returns
    -------
    data : dict
        ``vertices`` (n, 3), ``faces`` (m, 3), ``colours`` (n, 3) or None,
        ``targets`` (k, n, 3), ``target_names`` (k,), ``animation``
        (times, weights (f, k)) or None.

    Raises
    ------
    InputError
        For a missing or unreadable file, no mesh, no triangles, or targets
        whose vertex count differs from the base.
    """
    import pygltflib as g

    path = Path(path)
    if not path.is_file():
        raise InputError(f"mesh {str(path)!r} does not exist")
    try:
        gltf = g.GLTF2().load(str(path))
    except Exception as exc:  # pygltflib raises whatever its JSON/struct parsing hits
        raise InputError(f"cannot read {str(path)!r} as glTF: {exc}") from None
    blob = gltf.binary_blob()
    if not gltf.meshes or not gltf.meshes[0].primitives or blob is None:
        raise InputError(f"{str(path)!r} holds no mesh with binary data")
    sizes = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}
    dtypes = {5126: np.float32, 5125: np.uint32, 5123: np.uint16, 5121: np.uint8}

    def read(index):
        accessor = gltf.accessors[index]
        view = gltf.bufferViews[accessor.bufferView]
        width = sizes[accessor.type]
        dtype = dtypes[accessor.componentType]
        start = (view.byteOffset or 0) + (accessor.byteOffset or 0)
        array = np.frombuffer(blob, dtype=dtype, count=accessor.count * width, offset=start)
        return array.reshape(accessor.count, width) if width > 1 else array

    primitive = gltf.meshes[0].primitives[0]
    vertices = read(primitive.attributes.POSITION).astype(np.float64)
    if len(vertices) == 0 or primitive.indices is None:
        raise InputError(f"{str(path)!r}: the mesh is empty (no vertices or no triangles)")
    faces = read(primitive.indices).astype(np.int64).reshape(-1, 3)
    colours = None
    if primitive.attributes.COLOR_0 is not None:
        colours = read(primitive.attributes.COLOR_0).astype(np.float64)[:, :3]
    targets = []
    for target in primitive.targets or []:
        position = target.POSITION if hasattr(target, "POSITION") else target.get("POSITION")
        displacement = read(position).astype(np.float64)
        if displacement.shape != vertices.shape:
            raise InputError(f"{str(path)!r}: a morph target has {len(displacement)} vertices, "
                             f"the mesh {len(vertices)}")
        targets.append(displacement)
    extras = gltf.meshes[0].extras or {}
    names = list(extras.get("targetNames", [])) if isinstance(extras, dict) else []
    if len(names) != len(targets):
        names = [f"target{i}" for i in range(len(targets))]
    animation = None
    for anim in gltf.animations or []:
        for channel in anim.channels:
            if channel.target.path == "weights":
                sampler = anim.samplers[channel.sampler]
                times = read(sampler.input).astype(np.float64)
                animation = (times, read(sampler.output).astype(np.float64).reshape(len(times), -1))
    return {"vertices": vertices, "faces": faces, "colours": colours,
            "targets": np.array(targets).reshape(-1, *vertices.shape), "target_names": names, "animation": animation}
