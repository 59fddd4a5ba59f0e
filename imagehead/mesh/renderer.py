"""3D mesh mode's renderer: per-frame meshes from a Track, drawn on the CPU (thesis 6.1, 6.3).

A lively track (:attr:`Track.life <imagehead.Track>`) shuts a head's eyes by
its ``blink`` morph target, weighted by each frame's eye closure, and turns
the whole head rigidly about the top of the neck by each frame's roll, pitch
and yaw (see :mod:`imagehead.mesh._pose`); the camera and the light stay
where they are.
"""

import numpy as np

from ._geometry import normal_sums, vertex_normals
from ._pose import head_pivot, pose_quaternions, posed, quaternion_matrices
from .raster import DEFAULT_MATERIAL, Camera, render_mesh

__all__ = ["MeshRenderer", "DEFAULT_MESH_SIZE", "MATERIALS"]

DEFAULT_MESH_SIZE = (512, 512)
"""Rendered size when none is asked for."""

MATERIALS = {"skin": (0.07, 10.0), "lips": (0.28, 28.0), "mouth": (0.05, 8.0), "teeth": (0.45, 40.0),
             "tongue": (0.3, 20.0), "eyes": (0.9, 90.0)}
"""Specular strength and shininess of each part, by the name of its material (others: matte skin)."""
_OUTER = ("skin", "lips")  # the outer surface, whose vertices take their normals from it alone
_SMOOTH_WITH = {"lips": "skin"}  # parts that meet without an edge in the picture


class MeshRenderer:
    """Yields a head mesh's frames for a Track: whole meshes, or pictures of them.

    Each frame's mesh is built when it is asked for, so memory stays flat
    however long the track.

    Parameters
    ----------
    face : MeshVisemes
    model : ShapeModel
        Fitted to the face's moving vertices.
    size : (int, int)
        Rendered (width, height).

    Attributes
    ----------
    pivot : (3,) ndarray
        The point the head turns about (:func:`~imagehead.mesh._pose.head_pivot`).
    blinks : bool
        Whether the head has a ``blink`` morph target, so that a lively
        track's blinks show (brow raises do not show in 3D; head motion does).
    """

    no_blinks = "the head has no 'blink' morph target (its eyelids shut): it does not blink (its head still moves)"

    def __init__(self, face, model, *, size=DEFAULT_MESH_SIZE):
        self.face, self.model = face, model
        self.width, self.height = size
        self.landmark_names = [f"v{i}" for i in face.moving]
        self.viseme_labels = face.labels
        self.camera = Camera(self.width, self.height)
        self.colours = face.colours if face.colours is not None else np.full((len(face.vertices), 3), 0.8)
        self.folds = []
        self.pivot = head_pivot(face.vertices)
        self.blinks = getattr(face, "blink", None) is not None
        self.materials, self.parts, self.outer = _surface(face)
        self._normals = _NormalCache(face, self.outer)

    def vertices(self, track):
        """Yield every frame's whole mesh, ``(n_vertices, 3)``, turned by the frame's head pose if any."""
        for vertices, _ in self._poses(track):
            yield vertices

    def _poses(self, track):
        """Yield every frame's whole mesh and the rotation it was turned by, ``(3, 3)`` or None."""
        life = getattr(track, "life", None)
        rotations = None if life is None or not life.head.any() else quaternion_matrices(pose_quaternions(life.head))
        shut = None if life is None or not self.blinks else 1.0 - np.asarray(life.eyes, dtype=np.float64)
        for index in range(len(track)):
            vertices = self.face.full(track.geometry(index))
            if shut is not None and shut[index] > 0:
                vertices = vertices + shut[index] * self.face.blink
            # A frame at rest is left exactly as it was, not turned by an identity that rounds.
            if rotations is not None and life.head[index].any():
                yield posed(vertices, rotations[index], self.pivot), rotations[index]
            else:
                yield vertices, None

    def frames(self, track, *, workers=1, ahead=0):
        """Yield every frame as (height, width, 3) uint8 RGB (one at a time: `workers` and `ahead` are not used)."""
        for vertices, rotation in self._poses(track):
            yield self.render(vertices, rotation=rotation)

    def render(self, vertices, *, rotation=None):
        """Render one whole mesh of this head, ``(n_vertices, 3)``: (height, width, 3) uint8 RGB.

        Parameters
        ----------
        vertices : (n_vertices, 3) float ndarray
            Only the face's moving vertices (and the blink's) moved from
            where they are at rest, all of them then turned by `rotation`
            about :attr:`pivot` if given, as :meth:`vertices` yields them.
        rotation : (3, 3) ndarray, optional
        """
        normals = self._normals(vertices, rotation)
        return render_mesh(vertices, self.face.faces, self.colours, self.camera, materials=self.materials,
                           normals=normals, parts=self.parts, outer=self.outer)

    def fold_warning(self):
        """Meshes do not fold the way image warps do: always None."""
        return None


class _NormalCache:
    """Vertex normals of a face's frames, recomputed only where its vertices move.

    A vertex's normal sums its triangles' (:func:`vertex_normals`), so only
    the vertices of triangles with a moving (or blinking) corner can have a
    new one; the rest keep the normals of the head at rest, turned with the
    head. The recomputed ones sum the same triangles in the same order as
    the whole mesh's would, so an unturned frame gets the same normals, bit
    for bit, at half the cost or less.
    """

    def __init__(self, face, outer):
        faces = face.faces
        dynamic = np.zeros(len(face.vertices), bool)
        dynamic[face.moving] = True
        blink = getattr(face, "blink", None)
        if blink is not None:
            dynamic |= np.abs(blink).max(axis=1) > 0
        changed = np.zeros(len(face.vertices), bool)
        changed[faces[dynamic[faces].any(axis=1)]] = True
        around = changed[faces].any(axis=1)  # every triangle of a vertex whose normal may change
        self.changed = np.flatnonzero(changed)
        self.faces = faces[around]
        self.outer = None if outer is None else np.asarray(outer)[around]
        self.rest = vertex_normals(face.vertices, faces, outer=outer)
        sums = normal_sums(face.vertices, faces, outer=outer)
        # Where no triangle gives a normal the fallback (+z) stays put as the head turns, as vertex_normals has it.
        self.turns = np.flatnonzero(np.isfinite(sums).all(axis=1) & (np.linalg.norm(sums, axis=1) > 0))

    def __call__(self, vertices, rotation=None):
        """Return the vertex normals ``(n, 3)`` of a frame's mesh, turned by `rotation` if it was."""
        normals = self.rest.copy()
        if rotation is not None:
            normals[self.turns] = self.rest[self.turns] @ np.asarray(rotation).T
        normals[self.changed] = vertex_normals(vertices, self.faces, outer=self.outer)[self.changed]
        return normals


def _surface(face):
    """Per-vertex materials, per-triangle smooth groups and the outer surface's triangles of a mesh face.

    A vertex's material is the mean of its triangles' parts' (:data:`MATERIALS`),
    so where the lips meet the skin the sheen changes over one ring of
    triangles rather than at their jagged edge. Without parts the head is
    all skin, one smooth surface.
    """
    n = len(face.vertices)
    parts = getattr(face, "parts", None)
    names = [name or "skin" for name in getattr(face, "part_names", ())]
    if parts is None or not names:
        return np.broadcast_to(np.asarray(DEFAULT_MATERIAL, dtype=np.float64), (n, 2)), None, None
    table = np.array([MATERIALS.get(name, DEFAULT_MATERIAL) for name in names])
    corners = face.faces.ravel()
    count = np.bincount(corners, minlength=n)
    materials = np.column_stack([np.bincount(corners, np.repeat(table[parts, k], 3), minlength=n)
                                 / np.maximum(count, 1) for k in range(2)])
    materials[count == 0] = DEFAULT_MATERIAL
    group = np.array([names.index(_SMOOTH_WITH.get(name, name)) if _SMOOTH_WITH.get(name, name) in names
                      else k for k, name in enumerate(names)])
    return materials, group[parts], np.isin(np.array(names)[parts], _OUTER)
