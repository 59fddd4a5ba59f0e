"""Geometric muscle functions (thesis 3.2.2, 6.1): Waters linear and sphincter muscles, jaw rotation.

Each function takes vertex positions ``(n, 3)`` and returns displacements
``(n, 3)``; a viseme is a vector of actuations, and its mesh is the neutral
mesh plus the sum of every muscle's displacement. The lips are kept apart by
a discontinuity plane: a mask says which vertices a muscle may move, so the
upper lip's muscles never drag the lower lip and the other way round.
"""

import numpy as np

__all__ = ["linear_muscle", "sphincter_muscle", "jaw_rotation", "smoothstep"]


def smoothstep(x):
    """Return 0 below 0, 1 above 1, C1 in between."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def linear_muscle(vertices, *, attachment, insertion, k, angle=0.7, falloff_start=None, mask=None):
    """Return the displacements of a linear muscle pulling skin towards its bony attachment, eq. (3.12).

    Vertices inside the cone with apex `attachment`, axis towards `insertion`
    and half-angle `angle`, and no farther from the apex than the insertion
    (R_f), move towards the apex by ``k * a * r``: the angular factor ``a``
    falls from 1 on the axis to 0 at the cone's side, the radial factor
    ``r`` rises as ``cos((1 - D / R_s) pi / 2)`` up to ``R_s`` and falls as
    ``cos((D - R_s) / (R_f - R_s) pi / 2)`` beyond, so nothing moves at the
    muscle's border.

    Parameters
    ----------
    vertices : (n, 3) ndarray
    attachment, insertion : (3,) array_like
        X_ins (the apex, fixed to bone) and the skin end of the muscle.
    k : float
        Actuation (distance units of full contraction).
    angle : float
        Half-angle of the cone, radians (0.7, about 40 degrees).
    falloff_start : float, optional
        R_s; default 0.7 R_f.
    mask : (n,) bool ndarray, optional
        Vertices the muscle may move (the lip discontinuity).
    """
    attachment = np.asarray(attachment, dtype=np.float64)
    axis = np.asarray(insertion, dtype=np.float64) - attachment
    rf = np.linalg.norm(axis)
    rs = 0.7 * rf if falloff_start is None else falloff_start
    to_vertex = vertices - attachment
    distance = np.linalg.norm(to_vertex, axis=1)
    cos_gamma = (to_vertex @ axis) / np.maximum(distance * rf, 1e-12)
    angular = np.clip((cos_gamma - np.cos(angle)) / (1.0 - np.cos(angle)), 0.0, 1.0)
    radial = np.where(distance <= rs, np.cos((1.0 - distance / rs) * np.pi / 2),
                      np.cos(np.clip((distance - rs) / (rf - rs), 0.0, 1.0) * np.pi / 2))
    radial = np.where(distance > rf, 0.0, radial)
    weight = k * angular * radial
    if mask is not None:
        weight = weight * mask
    return -weight[:, None] * to_vertex / np.maximum(distance, 1e-12)[:, None]


def sphincter_muscle(vertices, *, centre, lx, ly, k, pucker=0.0, mask=None):
    """Return the displacements of a sphincter muscle squeezing skin to an ellipse's centre, eq. (3.13).

    A vertex at in-plane offset (x, y) from `centre` moves towards it by
    ``k f g`` with ``f = 1 - sqrt(ly^2 x^2 + lx^2 y^2) / (lx ly)`` (1 at the
    centre, 0 on the ellipse, so nothing moves at its border) and ``g =
    |C - V| / lx``. `pucker` extends it as the thesis's system does: the
    squeezed skin also moves forward (+z) by ``pucker * f``.
    """
    centre = np.asarray(centre, dtype=np.float64)
    offset = vertices - centre
    x, y = offset[:, 0], offset[:, 1]
    f = np.clip(1.0 - np.sqrt(ly ** 2 * x ** 2 + lx ** 2 * y ** 2) / (lx * ly), 0.0, 1.0)
    inplane = np.column_stack([x, y, np.zeros_like(x)])
    distance = np.linalg.norm(inplane, axis=1)
    g = distance / lx
    move = -(k * f * g)[:, None] * inplane / np.maximum(distance, 1e-12)[:, None]
    move[:, 2] += pucker * f
    if mask is not None:
        move *= mask[:, None]
    return move


def jaw_rotation(vertices, *, pivot, angle, weights):
    """Rotate vertices about the horizontal (x) axis through `pivot` by `angle`, weighted per vertex.

    Positive angles open the mouth (the chin goes down and back).
    """
    pivot = np.asarray(pivot, dtype=np.float64)
    p = vertices - pivot
    a = angle * np.asarray(weights, dtype=np.float64)
    y = p[:, 1] * np.cos(a) - p[:, 2] * np.sin(a)
    z = p[:, 1] * np.sin(a) + p[:, 2] * np.cos(a)
    rotated = np.column_stack([p[:, 0], y, z]) + pivot
    return rotated - vertices
