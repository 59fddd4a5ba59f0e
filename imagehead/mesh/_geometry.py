"""Normals of triangle meshes, shared by the rasteriser and the GLB writer."""

import numpy as np

__all__ = ["face_normals", "vertex_normals", "normal_sums"]

_FALLBACK = np.array([0.0, 0.0, 1.0])


def face_normals(vertices, faces):
    """Return unit normals of the triangles (counter-clockwise from outside).

    Parameters
    ----------
    vertices : (n, 3) float ndarray
    faces : (m, 3) int ndarray

    Returns
    -------
    (m, 3) float64 ndarray
        A degenerate (zero-area) triangle gets +z, so every row has unit length.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    return _unit(np.cross(b - a, c - a))


def vertex_normals(vertices, faces, *, outer=None):
    """Return area-weighted unit vertex normals, ``(n, 3)`` float64 (+z where no triangle gives one).

    Each triangle adds its unnormalised normal (twice its area times its unit
    normal) to its three corners, so large triangles weigh more and slivers
    (the closed lip seam's, the lids' when the eyes are shut) next to nothing.

    Parameters
    ----------
    vertices : (n, 3) float ndarray
    faces : (m, 3) int ndarray
    outer : (m,) bool ndarray, optional
        Triangles of the outer surface. A vertex on one takes its normal
        from those alone: where the lips turn into the mouth, the lips' edge
        is shaded as the lips' surface, not as a blend with the cavity
        behind it (which would draw a dark line along the closed seam).
    """
    return _unit(normal_sums(vertices, faces, outer=outer))


def normal_sums(vertices, faces, *, outer=None):
    """:func:`vertex_normals` before they are scaled to unit length (zero where no triangle gives one)."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    n = len(vertices)
    columns = [np.ascontiguousarray(vertices[:, k]) for k in range(3)]
    corners = [np.ascontiguousarray(faces[:, c]) for c in range(3)]
    (ax, ay, az), (bx, by, bz), (cx, cy, cz) = ([v[c] for v in columns] for c in corners)
    ux, uy, uz, vx, vy, vz = bx - ax, by - ay, bz - az, cx - ax, cy - ay, cz - az
    weighted = [uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx]
    if outer is None:
        return _sums(faces, weighted, n)
    # A vertex on the outer surface sums its outer triangles, any other its (inner) ones: the same sums,
    # in the same order, as over all the triangles where a vertex has no outer one.
    outer = np.asarray(outer, dtype=bool)
    inner = ~outer
    mine = _sums(faces[outer], [w[outer] for w in weighted], n)
    rest = _sums(faces[inner], [w[inner] for w in weighted], n)
    on_outer = np.bincount(faces[outer].ravel(), minlength=n) > 0
    return np.where(on_outer[:, None], mine, rest)


def _sums(faces, weighted, n):
    """Sum each triangle's vector, given as its three components ``(m,)``, into its three corners: ``(n, 3)``."""
    corners = faces.ravel()
    return np.column_stack([np.bincount(corners, np.repeat(w, 3), minlength=n) for w in weighted])


def _unit(vectors):
    """Rows scaled to unit length; zero (or non-finite) rows become +z, as glTF wants unit normals."""
    x, y, z = (np.ascontiguousarray(vectors[:, k]) for k in range(3))
    with np.errstate(over="ignore", invalid="ignore"):
        length = np.sqrt(x * x + y * y + z * z)  # as np.linalg.norm adds them, bit for bit
        out = vectors / np.where(length > 0, length, 1.0)[:, None]
    bad = ~(np.isfinite(out[:, 0]) & np.isfinite(out[:, 1]) & np.isfinite(out[:, 2]) & (length > 0))
    out[bad] = _FALLBACK
    return out
