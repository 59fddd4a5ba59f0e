"""Evaluating a warp over every pixel, fast, and checking it does not fold.

The exact field costs one kernel evaluation per pixel and landmark, far too
much per frame. The warp is smooth, so we evaluate its displacement
``f(x) - x`` on a coarse grid, upsample it with OpenCV's bicubic resize, and
add back the identity. The coarse samples sit exactly where ``cv2.resize``
reads them, so the upsampled field is a known cubic spline of the samples;
a compactly supported correction (Wendland C2 kernels on the landmarks) then
makes it exact at every landmark. Folds are found from the Jacobian of the
coarse samples.
"""

import cv2
import numpy as np

__all__ = ["coarse_grid", "dense_maps", "fast_maps", "fast_field_at", "jacobian_min", "DEFAULT_STEP"]

DEFAULT_STEP = 8
"""Pixels between coarse samples."""

_CUBIC_A = -0.75  # OpenCV's bicubic coefficient


def coarse_grid(width, height, step=DEFAULT_STEP):
    """Pixel positions of the coarse samples: ``(xs, ys)``.

    With ``kx = ceil(width / step)`` samples across, sample k sits at
    ``(k + 0.5) * width / kx - 0.5``, the position ``cv2.resize`` maps it to.
    """
    kx, ky = max(2, -(-width // step)), max(2, -(-height // step))
    xs = (np.arange(kx) + 0.5) * width / kx - 0.5
    ys = (np.arange(ky) + 0.5) * height / ky - 0.5
    return xs, ys


_IDENTITY = {}


def _identity(width, height):
    """(height, width, 2) float32 pixel positions, cached per size."""
    key = (width, height)
    if key not in _IDENTITY:
        _IDENTITY.clear()
        ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
        _IDENTITY[key] = np.dstack([xs, ys])
    return _IDENTITY[key]


def dense_maps(warp, width, height, *, rows=64):
    """Evaluate `warp` exactly (double precision) at every pixel centre: ``(height, width, 2)`` float64."""
    field = np.empty((height, width, 2))
    xs = np.arange(width, dtype=np.float64)
    for top in range(0, height, rows):
        ys = np.arange(top, min(top + rows, height), dtype=np.float64)
        gx, gy = np.meshgrid(xs, ys)
        field[top:top + len(ys)] = warp(np.column_stack([gx.ravel(), gy.ravel()])).reshape(len(ys), width, 2)
    return field


def _cubic_weights(t):
    a = _CUBIC_A
    w0 = ((a * (t + 1) - 5 * a) * (t + 1) + 8 * a) * (t + 1) - 4 * a
    w1 = ((a + 2) * t - (a + 3)) * t * t + 1
    u = 1 - t
    w2 = ((a + 2) * u - (a + 3)) * u * u + 1
    return np.stack([w0, w1, w2, 1 - w0 - w1 - w2], axis=-1)


def _upsampled_at(samples, width, height, points):
    """Bicubic value of the coarse `samples` (ky, kx, c) at pixel `points`, as ``cv2.resize`` computes it."""
    ky, kx = samples.shape[:2]
    sx = (points[:, 0] + 0.5) * kx / width - 0.5
    sy = (points[:, 1] + 0.5) * ky / height - 0.5
    fx, fy = np.floor(sx), np.floor(sy)
    wx, wy = _cubic_weights(sx - fx), _cubic_weights(sy - fy)
    ix = np.clip(fx.astype(int)[:, None] + np.arange(-1, 3), 0, kx - 1)
    iy = np.clip(fy.astype(int)[:, None] + np.arange(-1, 3), 0, ky - 1)
    patch = samples[iy[:, :, None], ix[:, None, :]]  # (n, 4, 4, c)
    return np.einsum("nijc,ni,nj->nc", patch, wy, wx)


def _wendland(r):
    r = np.minimum(r, 1.0)
    return (1 - r) ** 4 * (4 * r + 1)


class _Correction:
    """Wendland C2 bumps on the landmarks that cancel the upsampling's residual there."""

    def __init__(self, centres, residual, radius):
        d = np.sqrt(((centres[:, None] - centres[None]) ** 2).sum(axis=2)) / radius
        self.centres, self.radius = centres, radius
        self.coefficients = np.linalg.solve(_wendland(d), residual)  # positive definite for distinct centres

    def at(self, points):
        d = np.sqrt(((points[:, None] - self.centres[None]) ** 2).sum(axis=2)) / self.radius
        return _wendland(d) @ self.coefficients

    def add_to(self, field):
        height, width = field.shape[:2]
        reach = int(np.ceil(self.radius))
        for (cx, cy), (vx, vy) in zip(self.centres, self.coefficients, strict=True):
            x0, x1 = max(0, int(cx) - reach), min(width, int(cx) + reach + 2)
            y0, y1 = max(0, int(cy) - reach), min(height, int(cy) + reach + 2)
            if x0 >= x1 or y0 >= y1:
                continue
            dx = np.arange(x0, x1) - cx
            dy = np.arange(y0, y1) - cy
            bump = _wendland(np.sqrt(dx[None, :] ** 2 + dy[:, None] ** 2) / self.radius).astype(np.float32)
            field[y0:y1, x0:x1, 0] += vx * bump
            field[y0:y1, x0:x1, 1] += vy * bump


_GRIDS = {}


def _grid_points(width, height, step):
    key = (width, height, step)
    if key not in _GRIDS:
        xs, ys = coarse_grid(width, height, step)
        gx, gy = np.meshgrid(xs, ys)
        _GRIDS[key] = (np.column_stack([gx.ravel(), gy.ravel()]), (len(ys), len(xs)))
    return _GRIDS[key]


def _coarse_displacement(warp, width, height, step):
    grid, shape = _grid_points(width, height, step)
    return (warp(grid, dtype=np.float32) - grid).reshape(*shape, 2), grid


def fast_maps(warp, width, height, *, step=DEFAULT_STEP, exact_at=None):
    """Evaluate `warp` at every pixel by coarse sampling and bicubic upsampling.

    Parameters
    ----------
    warp : RBFWarp
    width, height : int
    step : int
        Pixels between coarse samples.
    exact_at : (n, 2) ndarray, optional
        Points (normally the warp's centres) where the field is made exact
        by a local correction.

    Returns
    -------
    field : (height, width, 2) float32 ndarray
        For ``cv2.remap`` (as its one two-channel map): the source position
        of every output pixel.
    coarse : (ky, kx, 2) float ndarray
        The coarse displacement samples (for :func:`jacobian_min`).
    """
    coarse, _ = _coarse_displacement(warp, width, height, step)
    field = cv2.resize(coarse.astype(np.float32), (width, height), interpolation=cv2.INTER_CUBIC)
    np.add(field, _identity(width, height), out=field)
    if exact_at is not None and len(exact_at):
        _correction(warp, coarse, width, height, step, exact_at).add_to(field)
    return field, coarse


def _correction(warp, coarse, width, height, step, points):
    points = np.asarray(points, dtype=np.float64)
    residual = (warp(points) - points) - _upsampled_at(coarse, width, height, points)
    return _Correction(points, residual, radius=2.0 * step)


def fast_field_at(warp, width, height, points, *, step=DEFAULT_STEP, exact_at=None):
    """The continuous field that :func:`fast_maps` samples, evaluated at any `points` ((m, 2))."""
    coarse, _ = _coarse_displacement(warp, width, height, step)
    points = np.asarray(points, dtype=np.float64)
    value = points + _upsampled_at(coarse, width, height, points)
    if exact_at is not None and len(exact_at):
        value = value + _correction(warp, coarse, width, height, step, exact_at).at(points)
    return value


def jacobian_min(coarse, width, height, step=DEFAULT_STEP):
    """Smallest Jacobian determinant of the map ``x -> x + d(x)`` over the coarse samples.

    A value <= 0 means the warp folds the image over itself there.
    """
    xs, ys = coarse_grid(width, height, step)
    ddx_dy, ddx_dx = np.gradient(coarse[..., 0], ys, xs)
    ddy_dy, ddy_dx = np.gradient(coarse[..., 1], ys, xs)
    det = (1 + ddx_dx) * (1 + ddy_dy) - ddx_dy * ddy_dx
    return float(det.min())
