"""3D mesh mode's renderer: per-frame meshes from a Track, drawn on the CPU (thesis 6.1, 6.3).

A lively track (:attr:`Track.life <imagehead.Track>`) turns the whole head
rigidly about the top of the neck by each frame's roll, pitch and yaw (see
:mod:`imagehead.mesh._pose`); the camera and the light stay where they are.
"""

import numpy as np

from ._pose import head_pivot, pose_quaternions, posed, quaternion_matrices
from .raster import Camera, render_mesh

__all__ = ["MeshRenderer", "DEFAULT_MESH_SIZE"]

DEFAULT_MESH_SIZE = (512, 512)
"""Rendered size when none is asked for."""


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
        False: a mesh head has no eyelid morph targets yet, so a lively
        track's blinks (and brow raises) do not show in 3D; its head motion does.
    """

    # A viseme head's morph targets are visemes only (load_mesh_visemes refuses other names), so there is
    # no eyelid to close: the pipeline then notes that the face does not blink.
    blinks = False
    no_blinks = "the head has no eyelid morph targets: it does not blink (its head still moves)"

    def __init__(self, face, model, *, size=DEFAULT_MESH_SIZE):
        self.face, self.model = face, model
        self.width, self.height = size
        self.landmark_names = [f"v{i}" for i in face.moving]
        self.viseme_labels = face.labels
        self.camera = Camera(self.width, self.height)
        self.colours = face.colours if face.colours is not None else np.full((len(face.vertices), 3), 0.8)
        self.folds = []
        self.pivot = head_pivot(face.vertices)

    def vertices(self, track):
        """Yield every frame's whole mesh, ``(n_vertices, 3)``, turned by the frame's head pose if any."""
        life = getattr(track, "life", None)
        rotations = None if life is None or not life.head.any() else quaternion_matrices(pose_quaternions(life.head))
        for index in range(len(track)):
            vertices = self.face.full(track.geometry(index))
            # A frame at rest is left exactly as it was, not turned by an identity that rounds.
            if rotations is not None and life.head[index].any():
                vertices = posed(vertices, rotations[index], self.pivot)
            yield vertices

    def frames(self, track, *, workers=1):
        """Yield every frame as (height, width, 3) uint8 RGB (one at a time: `workers` is not used)."""
        for vertices in self.vertices(track):
            yield render_mesh(vertices, self.face.faces, self.colours, self.camera)

    def fold_warning(self):
        """Meshes do not fold the way image warps do: always None."""
        return None
