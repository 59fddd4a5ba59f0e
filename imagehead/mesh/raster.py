"""Drawing a mesh offscreen on the CPU: a painter's-algorithm rasteriser over OpenCV.

Triangles are transformed by a fixed perspective camera, back faces culled,
lit (Lambert, one key light and ambient) at the vertices, sorted far to near and
filled with ``cv2.fillConvexPoly`` (integer, sub-pixel) at 2x, then reduced
with area averaging for anti-aliased edges. A closed head seen from the
front has no cyclic overlaps, so depth sorting draws it correctly, and the
fill runs in OpenCV's C++ rather than a per-pixel Python loop. Chosen by
measurement (tools/bench_mesh.py): 22.6 ms a frame (44 frames/s) for the
9600-triangle sample head at 512x512, against 0.66 s for a vectorised NumPy
z-buffer of the same mesh; an OpenGL software context (Mesa llvmpipe) would
need system libraries that pip cannot install.
"""

import cv2
import numpy as np

__all__ = ["Camera", "render_mesh", "face_normals"]

_SUPERSAMPLE = 2


class Camera:
    """A fixed pinhole camera on the +z axis looking at the origin.

    Parameters
    ----------
    width, height : int
    distance : float
        From the origin, in mesh units.
    fov : float
        Vertical field of view, degrees.
    target : (3,) array_like
        The point the camera looks at.
    """

    def __init__(self, width, height, *, distance=4.6, fov=30.0, target=(0.0, -0.1, 0.0)):
        self.width, self.height = width, height
        self.distance, self.target = distance, np.asarray(target, dtype=np.float64)
        self.focal = 0.5 * height / np.tan(np.radians(fov) / 2)

    def project(self, vertices):
        """Return pixel (x, y) and depth of each vertex."""
        p = vertices - self.target
        depth = self.distance - p[:, 2]
        x = self.width / 2 + self.focal * p[:, 0] / depth
        y = self.height / 2 - self.focal * p[:, 1] / depth
        return np.column_stack([x, y]), depth


def face_normals(vertices, faces):
    """Return unit normals of the triangles (counter-clockwise from outside)."""
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    n = np.cross(b - a, c - a)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def render_mesh(vertices, faces, colours, camera, *, background=(0.78, 0.83, 0.87),
                light=(-0.4, 0.5, 0.75)):
    """Render one frame: return (height, width, 3) uint8 RGB."""
    s = _SUPERSAMPLE
    width, height = camera.width * s, camera.height * s
    canvas = np.empty((height, width, 3), np.uint8)
    canvas[:] = np.round(np.asarray(background) * 255)
    xy, depth = camera.project(vertices)
    xy = xy * s
    tri = xy[faces]
    # Back faces wind clockwise on screen (y points down).
    area = ((tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1])
            - (tri[:, 2, 0] - tri[:, 0, 0]) * (tri[:, 1, 1] - tri[:, 0, 1]))
    visible = area < 0
    # Light each vertex with its area-weighted normal and give a face the
    # mean of its vertices: much smoother than one normal per face, with
    # the same single fill per triangle.
    normals = face_normals(vertices, faces)
    vertex_normals = np.zeros_like(vertices)
    np.add.at(vertex_normals, faces.ravel(), np.repeat(normals, 3, axis=0))
    vertex_normals /= np.maximum(np.linalg.norm(vertex_normals, axis=1, keepdims=True), 1e-12)
    direction = np.asarray(light, dtype=np.float64)
    direction /= np.linalg.norm(direction)
    shade = 0.35 + 0.65 * np.clip(vertex_normals @ direction, 0.0, 1.0)
    colour = (colours * shade[:, None])[faces].mean(axis=1)
    order = np.argsort(-depth[faces].mean(axis=1)[visible], kind="stable")
    indices = np.nonzero(visible)[0][order]
    fixed = np.round(tri * 16).astype(np.int32)  # 4 bits of sub-pixel precision
    rgb = np.round(np.clip(colour, 0, 1) * 255).astype(int)
    for k in indices:
        cv2.fillConvexPoly(canvas, fixed[k], rgb[k].tolist(), lineType=cv2.LINE_AA, shift=4)
    return cv2.resize(canvas, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
