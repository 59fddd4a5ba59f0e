"""The head's rigid motion in 3D: the pivot it turns about, and its poses as quaternions and rotations.

A :class:`~imagehead.liveliness.Life` gives each frame's head pose as roll,
pitch and yaw in degrees, with the signs the 2D renderer draws them (see
:meth:`imagehead.render.FrameRenderer.head_transform`): a positive roll
turns the head clockwise as the viewer sees it, a positive pitch nods the
face down, a positive yaw turns it towards the viewer's right (+x). In the
mesh's frame (+x the head's left, +y up, +z forward, towards the camera)
that is a turn by yaw about +y, then by pitch about the turned +x, then by
-roll about the twice-turned +z (intrinsic y-x'-z'', the order of a head on
a neck: the turn is the lowest joint's). For the degree or two a head moves
while speaking the order changes no vertex by a visible amount; it is fixed
so that the GLB and the rendered frames agree exactly.

Both the rendered frames and the GLB get their rotations from
:func:`pose_quaternions`, so what a glTF viewer plays is what the renderer
draws.
"""

import numpy as np

__all__ = ["head_pivot", "pose_quaternions", "quaternion_matrices", "posed"]

PIVOT_HEIGHT = 0.4
"""Height of the pivot above the mesh's lowest point, as a share of the mesh's height."""
PIVOT_BEHIND = 0.1
"""Distance of the pivot behind the middle of the mesh's depth, as a share of that depth."""


def head_pivot(vertices):
    """Return the point a head mesh turns about: the top of the neck, ``(3,)``.

    A head nods and tilts at the joint between the skull and the spine (the
    atlanto-occipital joint; the turn is the joint just below it), which
    lies in the head's mid-plane a little below and behind the ears: level
    with the jaw's hinge, about 40% of the head's height above the chin, and
    a little behind the middle of its depth (the spine is behind the face).
    The point is taken from the mesh's bounding box in those proportions
    (:data:`PIVOT_HEIGHT`, :data:`PIVOT_BEHIND`), so a head of any size or
    placement gets its own. For the sample head (2.1 units tall, chin at the
    bottom, nose at the front) it is (0, -0.21, -0.09): 0.04 above the
    hinge its jaw opens about ((0, -0.25, -0.25), see
    :func:`imagehead.mesh.head.apply_actuations`) and 0.2 behind the middle
    of its depth.

    Parameters
    ----------
    vertices : (n, 3) float ndarray
        The neutral mesh, +y up and +z forward.

    Returns
    -------
    (3,) float64 ndarray
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    size = hi - lo
    return np.array([(lo[0] + hi[0]) / 2, lo[1] + PIVOT_HEIGHT * size[1],
                     (lo[2] + hi[2]) / 2 - PIVOT_BEHIND * size[2]])


def _product(a, b):
    """Hamilton product of quaternions stored ``(..., [x, y, z, w])``."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def pose_quaternions(pose):
    """Return unit quaternions ``[x, y, z, w]`` (glTF's order) for head poses.

    Parameters
    ----------
    pose : (n, 3) array_like
        Roll, pitch (nod, positive down) and yaw, degrees, as
        :attr:`imagehead.liveliness.Life.head` holds them.

    Returns
    -------
    (n, 4) float64 ndarray
        With ``w >= 0``, so consecutive keys interpolate the short way.
    """
    roll, pitch, yaw = np.radians(np.asarray(pose, dtype=np.float64)).T / 2
    zero = np.zeros_like(roll)
    turn = np.stack([zero, np.sin(yaw), zero, np.cos(yaw)], axis=-1)
    nod = np.stack([np.sin(pitch), zero, zero, np.cos(pitch)], axis=-1)
    tilt = np.stack([zero, zero, np.sin(-roll), np.cos(-roll)], axis=-1)
    q = _product(_product(turn, nod), tilt)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[:, 3:] < 0, -q, q)


def quaternion_matrices(q):
    """Return the rotation matrices ``(n, 3, 3)`` of unit quaternions ``(n, 4)`` stored ``[x, y, z, w]``."""
    x, y, z, w = np.asarray(q, dtype=np.float64).T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1)], axis=-2)


def posed(vertices, rotation, pivot):
    """Return `vertices` ``(n, 3)`` turned by `rotation` ``(3, 3)`` about `pivot` ``(3,)``."""
    return (vertices - pivot) @ rotation.T + pivot
