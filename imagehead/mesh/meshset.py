"""A mesh viseme set: a neutral head and one morph target per viseme, as the engines need it.

It answers the same questions a :class:`~imagehead.visemes.VisemeSet` does
(labels, geometries, the phone map, the rest viseme), with the geometry
restricted to the vertices that move (thesis 6.3: PCA over the region that
moves), so targets, PCA and every trajectory engine work unchanged.
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..visemes.maps import MAPS, VISEME_SETS, phone_to_viseme_map
from ..visemes.template import NON_SPEECH
from .gltf import read_glb

__all__ = ["MeshVisemes", "load_mesh_visemes", "sample_head_path", "MOVE_EPS"]

MOVE_EPS = 1e-6
"""A vertex moves if some viseme displaces it farther than this (mesh units)."""


@dataclass(frozen=True, eq=False)
class MeshVisemes:
    """Visemes as morph targets of one mesh.

    Attributes
    ----------
    root : pathlib.Path
        The mesh file.
    vertices : (n, 3) ndarray
        The neutral mesh.
    faces : (m, 3) ndarray
    colours : (n, 3) ndarray or None
    labels : tuple of str
    points : (n_visemes, n_moving, 3) ndarray
        The moving vertices in each viseme (the engines' geometry).
    moving : (n_moving,) int ndarray
        Which vertices those are.
    phone_map : dict
    rest : str
    map_name : str
    parts : (m,) int ndarray or None
        Each triangle's part (the GLB primitive it came from), indexing
        `part_names`.
    part_names : tuple of str or None
        Each part's material name (``skin``, ``lips``, ``teeth``, ``eyes`` ...).
    blink : (n, 3) ndarray or None
        The ``blink`` morph target's displacements (the eyes shut), a
        non-speech target: not among `labels` and `points`, so the shape
        model and the engines never see it.
    """

    root: Path
    vertices: np.ndarray
    faces: np.ndarray
    colours: np.ndarray | None
    labels: tuple
    points: np.ndarray
    moving: np.ndarray
    phone_map: dict
    rest: str
    map_name: str
    dominance: dict = field(default_factory=dict)
    ranges: dict = field(default_factory=dict)
    parts: np.ndarray | None = None
    part_names: tuple = ()
    blink: np.ndarray | None = None

    def index(self, label):
        """Return the position of viseme `label`."""
        try:
            return self.labels.index(label)
        except ValueError:
            raise InputError(f"mesh {str(self.root)!r} has no viseme {label!r}; "
                             f"it has {', '.join(self.labels)}") from None

    def geometry(self, label):
        """Return the moving vertices of viseme `label`."""
        return self.points[self.index(label)]

    def full(self, moving_vertices):
        """Return whole meshes from moving-vertex positions: ``(..., n_moving, 3) -> (..., n, 3)``."""
        moving_vertices = np.asarray(moving_vertices)
        out = np.broadcast_to(self.vertices, (*moving_vertices.shape[:-2], *self.vertices.shape)).copy()
        out[..., self.moving, :] = moving_vertices
        return out


def sample_head_path():
    """Return the bundled sample head (GLB with one morph target per viseme)."""
    package = Path(__file__).resolve().parents[1]
    installed = package / "sample_head" / "head.glb"
    return installed if installed.is_file() else package.parent / "sample_head" / "head.glb"


def load_mesh_visemes(path=None):
    """Load a mesh whose morph targets are visemes.

    Targets are named by viseme: the default set's labels (rest, bilabial,
    ...) or the Oculus names (viseme_sil, viseme_PP, ...). A target named
    ``blink`` (eyes shut; :data:`~imagehead.visemes.template.NON_SPEECH`)
    is kept apart, in :attr:`MeshVisemes.blink`: it is no viseme and does
    not count towards the vertices that move.

    Parameters
    ----------
    path : str or os.PathLike, optional
        A GLB file, or ``"sample"`` / None for the bundled sample head.

    Raises
    ------
    InputError
        For any file :func:`~imagehead.mesh.gltf.read_glb` refuses (missing,
        truncated, not GLB, out-of-range accessors, NaN positions, sizes over
        its limits ...), and for no morph targets, viseme names that are
        unknown (listed) or repeated, no rest viseme, or no vertex that moves.
    """
    path = Path(path) if path is not None and str(path) != "sample" else sample_head_path()
    data = read_glb(path)
    speech = [i for i, n in enumerate(data["target_names"]) if n not in NON_SPEECH]
    names = [data["target_names"][i] for i in speech]
    if data["target_names"].count("blink") > 1:
        raise InputError(f"{str(path)!r}: morph targets named ['blink'] more than once; name each viseme once")
    blink = (data["targets"][data["target_names"].index("blink")] if "blink" in data["target_names"] else None)
    if not names:
        raise InputError(f"{str(path)!r} has no morph targets: give it one per viseme, named by viseme")
    if all(n.startswith("viseme_") for n in names):
        labels, map_name = tuple(n[len("viseme_"):] for n in names), "oculus"
    else:
        labels, map_name = tuple(names), "default"
    duplicates = sorted({label for label in labels if labels.count(label) > 1})
    if duplicates:
        raise InputError(f"{str(path)!r}: morph targets named {duplicates} more than once; name each viseme once")
    unknown = [label for label in labels if label not in VISEME_SETS[map_name]]
    if unknown:
        raise InputError(f"{str(path)!r}: unknown viseme names {unknown}; known: "
                         f"{', '.join(VISEME_SETS[map_name])} (or viseme_sil, viseme_PP ... for Oculus)")
    rest = MAPS[map_name]["sil"]
    if rest not in labels:
        raise InputError(f"{str(path)!r}: no morph target for the rest pose {rest!r}")
    displacement = data["targets"][speech]
    moved = np.linalg.norm(displacement, axis=2).max(axis=0) > MOVE_EPS
    moving = np.nonzero(moved)[0]
    if len(moving) == 0:
        raise InputError(f"{str(path)!r}: no vertex moves in any viseme (no mouth region to animate)")
    points = data["vertices"][None, moving] + displacement[:, moving]
    if blink is not None and not np.abs(blink).any():
        blink = None  # a blink that shuts nothing
    return MeshVisemes(root=path, vertices=data["vertices"], faces=data["faces"], colours=data["colours"],
                       labels=labels, points=points, moving=moving, phone_map=phone_to_viseme_map(map_name),
                       rest=rest, map_name=map_name, parts=data["parts"],
                       part_names=tuple(data["part_names"]), blink=blink)
