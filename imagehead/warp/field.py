"""Evaluating a warp over every pixel, fast, and checking it does not fold.

The exact field costs one kernel evaluation per pixel and landmark, far too
much per frame. A warp between two visemes acts only where landmarks move,
so its displacement ``f(x) - x`` is weighted by a feathered window around
them (outside it the image stays exactly still, anchors or not); inside, the
displacement is sampled on a coarse grid and, around the lips where it bends
hardest, on a fine one, upsampled with OpenCV's bicubic resize, and added
back to the identity. The samples sit exactly where
``cv2.resize`` reads them, so the upsampled field is a known cubic spline of
the samples; the smallest change of the samples that the landmarks' bicubic
weights read as their residual then makes it exact at every landmark, with
no work per pixel. Folds are found from the Jacobian of the samples, that
change included.
"""

import cv2
import numpy as np

__all__ = ["FastField", "Window", "dense_maps", "jacobian_min", "DEFAULT_STEP"]

DEFAULT_STEP = 8
"""Pixels between coarse samples."""

_CUBIC_A = -0.75  # OpenCV's bicubic coefficient
_IDENTITY = {}


def _identity(width, height):
    """(height, width, 2) float32 pixel positions, cached per size."""
    key = (width, height)
    # Held in a local: render threads share the cache, and another may clear it between our set and return.
    grid = _IDENTITY.get(key)
    if grid is None:
        ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
        grid = np.dstack([xs, ys])
        _IDENTITY.clear()
        _IDENTITY[key] = grid
    return grid


class Window:
    """Where a warp acts: fully inside `box`, fading to nothing over `feather` pixels around it.

    The weight is a product of smoothstep ramps in x and y; the displacement
    of the warp is multiplied by it. Outside ``box`` grown by ``feather`` the
    image does not move at all, however far the RBF's influence reaches.
    """

    def __init__(self, box, feather, width, height):
        self.box = tuple(float(v) for v in box)
        self.feather = float(feather)
        x0, y0, x1, y1 = self.box
        f = self.feather
        self.outer = (max(0, int(np.floor(x0 - f))), max(0, int(np.floor(y0 - f))),
                      min(width, int(np.ceil(x1 + f)) + 1), min(height, int(np.ceil(y1 + f)) + 1))

    @staticmethod
    def _ramp(v, lo, hi, f):
        t = np.clip(np.minimum(v - (lo - f), (hi + f) - v) / f, 0.0, 1.0)
        return t * t * (3.0 - 2.0 * t)

    def __call__(self, points):
        """Return the weight (in [0, 1]) at ``(n, 2)`` points."""
        x0, y0, x1, y1 = self.box
        return self._ramp(points[:, 0], x0, x1, self.feather) * self._ramp(points[:, 1], y0, y1, self.feather)


class _Grid:
    """Displacement samples laid out where ``cv2.resize`` reads them, over a padded box.

    The box is `pad` pixels larger than the region on every side, so the
    clamped rim of the bicubic upsampling falls outside the region.
    """

    def __init__(self, warp, x0, y0, width, height, step, pad, window=None):
        self.x0, self.y0 = x0 - pad, y0 - pad
        self.width, self.height = width + 2 * pad, height + 2 * pad
        self.pad, self.step = pad, step
        kx, ky = max(2, -(-self.width // step)), max(2, -(-self.height // step))
        self.xs = self.x0 + (np.arange(kx) + 0.5) * self.width / kx - 0.5
        self.ys = self.y0 + (np.arange(ky) + 0.5) * self.height / ky - 0.5
        gx, gy = np.meshgrid(self.xs, self.ys)
        grid = np.column_stack([gx.ravel(), gy.ravel()])
        displacement = warp(grid, dtype=np.float32) - np.tile(grid, warp.n_warps)
        if window is not None:
            displacement *= window(grid)[:, None]
        self.samples = displacement.reshape(ky, kx, -1)

    def upsample(self, channels=slice(None)):
        """Return the displacement at every pixel of the region (without the padding), float32."""
        samples = np.ascontiguousarray(self.samples[..., channels], dtype=np.float32)
        full = cv2.resize(samples, (self.width, self.height), interpolation=cv2.INTER_CUBIC)
        p = self.pad
        return full[p:self.height - p, p:self.width - p]

    def at(self, points):
        """Return the upsampled displacement at arbitrary points (as ``cv2.resize`` interpolates)."""
        ky, kx, c = self.samples.shape
        return self.weights(points) @ self.samples.reshape(ky * kx, c).astype(np.float64)

    def weights(self, points):
        """Return the bicubic weights of every sample at `points`: ``(m, ky * kx)``, as ``cv2.resize`` has them."""
        ky, kx = self.samples.shape[:2]
        local = points - [self.x0, self.y0]
        sx = (local[:, 0] + 0.5) * kx / self.width - 0.5
        sy = (local[:, 1] + 0.5) * ky / self.height - 0.5
        fx, fy = np.floor(sx), np.floor(sy)
        wx, wy = _cubic_weights(sx - fx), _cubic_weights(sy - fy)
        # cv2.resize clamps at the rim: a clamped index takes its neighbour's weight too.
        ix = np.clip(fx.astype(int)[:, None] + np.arange(-1, 3), 0, kx - 1)
        iy = np.clip(fy.astype(int)[:, None] + np.arange(-1, 3), 0, ky - 1)
        # Clamped indices repeat, so the weights are summed (bincount: np.add.at is ten times slower).
        cells = (np.arange(len(points))[:, None, None] * (ky * kx) + iy[:, :, None] * kx + ix[:, None, :]).ravel()
        out = np.bincount(cells, (wy[:, :, None] * wx[:, None, :]).ravel(), minlength=len(points) * ky * kx)
        return out.reshape(len(points), ky * kx)

    def make_exact(self, points, displacement, tolerance=1e-3):
        """Change the samples as little as possible so the upsampled field has `displacement` at `points`.

        The smallest change (in the least-squares sense) of the samples that
        the points' bicubic weights read as the residual: a correction that
        reaches two samples around each point (as far as the bicubic kernel
        does), is in the samples themselves (so the upsampled field, the
        fold check and :meth:`at` all see it), and costs no work per pixel.
        Points whose residual is below `tolerance` px are left alone, and so
        is a point within two samples of one with a larger residual: the
        samples between two such points cannot make both exact without
        bending the field sharply between them (a small face, or a small
        output); the point keeps the upsampling's residual, a fraction of a
        sample's spacing.
        """
        ky, kx, c = self.samples.shape
        weights = self.weights(points)
        residual = displacement - weights @ self.samples.reshape(ky * kx, c).astype(np.float64)
        size = np.abs(residual).max(axis=1)
        needed = np.zeros(len(points), dtype=bool)
        reach = 2.0 * np.array([self.width / kx, self.height / ky])
        for k in np.argsort(-size, kind="stable"):
            if size[k] <= tolerance:
                break
            near = (np.abs(points[needed] - points[k]) < reach).all(axis=1)
            needed[k] = not near.any()
        if not needed.any():
            return
        weights, residual = weights[needed], residual[needed]
        gram = weights @ weights.T
        # Two points in one cell make the system nearly singular: a whisker of damping keeps the
        # change bounded there and leaves every other point exact to well under the tolerance.
        gram[np.diag_indices_from(gram)] += 1e-9 * np.trace(gram) / len(gram)
        change = weights.T @ np.linalg.solve(gram, residual)
        self.samples += change.reshape(ky, kx, c).astype(np.float32)

    def contains(self, points):
        p = self.pad
        return ((points[:, 0] >= self.x0 + p) & (points[:, 0] <= self.x0 + self.width - p - 1)
                & (points[:, 1] >= self.y0 + p) & (points[:, 1] <= self.y0 + self.height - p - 1))


def dense_maps(warp, width, height, *, window=None, rows=64):
    """Evaluate `warp` exactly (double precision) at every pixel centre: ``(height, width, 2)`` float64.

    With a :class:`Window`, the displacement is weighted by it, as
    :class:`FastField` does.
    """
    field = np.empty((height, width, 2))
    xs = np.arange(width, dtype=np.float64)
    for top in range(0, height, rows):
        ys = np.arange(top, min(top + rows, height), dtype=np.float64)
        gx, gy = np.meshgrid(xs, ys)
        points = np.column_stack([gx.ravel(), gy.ravel()])
        moved = warp(points)[:, :2]
        if window is not None:
            moved = points + (moved - points) * window(points)[:, None]
        field[top:top + len(ys)] = moved.reshape(len(ys), width, 2)
    return field


def _cubic_weights(t):
    a = _CUBIC_A
    w0 = ((a * (t + 1) - 5 * a) * (t + 1) + 8 * a) * (t + 1) - 4 * a
    w1 = ((a + 2) * t - (a + 3)) * t * t + 1
    u = 1 - t
    w2 = ((a + 2) * u - (a + 3)) * u * u + 1
    return np.stack([w0, w1, w2, 1 - w0 - w1 - w2], axis=-1)


class FastField:
    """A warp's field from samples at two densities, upsampled bicubically, exact at given points.

    Parameters
    ----------
    warp : RBFWarp
    width, height : int
        The output image.
    step : int
        Sample spacing (pixels) over the area the warp acts on.
    window : Window, optional
        Where the warp acts; the field is the identity outside
        ``window.outer``. Default: the whole image, unweighted.
    fine_region : (x0, y0, x1, y1), optional
        Where the warp bends hardest (around the lips), sampled every
        `fine_step` pixels; clipped to the active area.
    fine_step : int
    exact_at : (n, 2) ndarray, optional
        Points where the field is made exact (normally the warp's centres);
        those whose residual is below 1e-3 px are left alone.
    """

    def __init__(self, warp, width, height, *, step=DEFAULT_STEP, window=None, fine_region=None, fine_step=2,
                 exact_at=None):
        self.width, self.height, self.n_warps, self.window = width, height, warp.n_warps, window
        ax0, ay0, ax1, ay1 = window.outer if window is not None else (0, 0, width, height)
        self.active = (ax0, ay0, ax1, ay1)
        self.levels = [(_Grid(warp, ax0, ay0, ax1 - ax0, ay1 - ay0, step, pad=2 * step, window=window),
                        self.active)]
        if fine_region is not None:
            x0, y0 = max(ax0, int(np.floor(fine_region[0]))), max(ay0, int(np.floor(fine_region[1])))
            x1, y1 = min(ax1, int(np.ceil(fine_region[2]))), min(ay1, int(np.ceil(fine_region[3])))
            if x1 - x0 >= 4 and y1 - y0 >= 4:
                self.levels.append((_Grid(warp, x0, y0, x1 - x0, y1 - y0, fine_step, pad=2 * fine_step,
                                          window=window), (x0, y0, x1, y1)))
        if exact_at is not None and len(exact_at):
            points = np.asarray(exact_at, dtype=np.float64)
            points = points[self._inside_active(points)]
            exact = warp(points) - np.tile(points, warp.n_warps)
            if window is not None:
                exact *= window(points)[:, None]
            # Each point's field comes from the finest grid that holds it: that grid is made exact there.
            owner = np.full(len(points), -1)
            for level, (grid, _) in enumerate(self.levels):
                owner[grid.contains(points)] = level
            for level, (grid, _) in enumerate(self.levels):
                mine = owner == level
                if mine.any():
                    grid.make_exact(points[mine], exact[mine])

    def _inside_active(self, points):
        x0, y0, x1, y1 = self.active
        return (points[:, 0] >= x0) & (points[:, 0] <= x1 - 1) & (points[:, 1] >= y0) & (points[:, 1] <= y1 - 1)

    @property
    def grids(self):
        """The sample grids, coarsest first."""
        return [grid for grid, _ in self.levels]

    def _displacement_at(self, points):
        value = np.zeros((len(points), 2 * self.n_warps))
        for grid, _ in self.levels:
            inside = grid.contains(points)
            if inside.any():
                value[inside] = grid.at(points[inside])
        return value

    def at(self, points):
        """Return the continuous field at arbitrary `points` ((m, 2)), which :meth:`maps` samples.

        Returns ``(m, 2k)`` for k warps sharing centres.
        """
        points = np.asarray(points, dtype=np.float64)
        return np.tile(points, self.n_warps) + self._displacement_at(points)

    def active_maps(self):
        """Return the field over the active area only, and where that area starts.

        Returns
        -------
        fields : (h, w, 2) float32 ndarray, or a list of k of them
            For ``cv2.remap``: the source position of each pixel of the area.
        origin : (int, int)
            The area's top-left pixel (x, y) in the output image.
        """
        x0, y0, x1, y1 = self.active
        identity = _identity(self.width, self.height)[y0:y1, x0:x1]
        fields = []
        for j in range(self.n_warps):
            pair = slice(2 * j, 2 * j + 2)
            field = np.ascontiguousarray(self.levels[0][0].upsample(pair))
            for grid, (gx0, gy0, gx1, gy1) in self.levels[1:]:
                field[gy0 - y0:gy1 - y0, gx0 - x0:gx1 - x0] = grid.upsample(pair)
            cv2.add(field, identity, dst=field)
            fields.append(field)
        return (fields[0] if self.n_warps == 1 else fields), (x0, y0)

    def maps(self):
        """Return the field at every pixel centre, ``(height, width, 2)`` float32, for ``cv2.remap``.

        A list of k such fields for k warps sharing centres.
        """
        active, (x0, y0) = self.active_maps()
        out = []
        for field in (active if self.n_warps > 1 else [active]):
            full = _identity(self.width, self.height).copy()
            full[y0:y0 + field.shape[0], x0:x0 + field.shape[1]] = field
            out.append(full)
        return out[0] if self.n_warps == 1 else out


def jacobian_min(grid, *, per_warp=False, where=None):
    """Return the smallest Jacobian determinant of ``x -> x + d(x)`` over a field's samples.

    Parameters
    ----------
    grid : FastField or one of its grids
    per_warp : bool
        Return one value per warp sharing the centres, not the overall minimum.
    where : callable, optional
        ``where(points)`` -> bool per ``(m, 2)`` cell centre: only those
        cells count (the rest of the image is not shown from this warp).
        Where no cell counts the result is +inf.

    A value <= 0 means the warp folds the image over itself there.
    """
    grids = grid.grids if isinstance(grid, FastField) else [grid]
    smallest = None
    for g in grids:
        # Forward differences on the (uniform) sample grid.
        d_dx = np.diff(g.samples, axis=1)[:-1] / (g.xs[1] - g.xs[0])
        d_dy = np.diff(g.samples, axis=0)[:, :-1] / (g.ys[1] - g.ys[0])
        det = (1 + d_dx[..., 0::2]) * (1 + d_dy[..., 1::2]) - d_dy[..., 0::2] * d_dx[..., 1::2]
        det = det.reshape(-1, det.shape[-1])
        if where is not None:
            cx, cy = np.meshgrid((g.xs[:-1] + g.xs[1:]) / 2, (g.ys[:-1] + g.ys[1:]) / 2)
            det = det[where(np.column_stack([cx.ravel(), cy.ravel()]))]
        per = det.min(axis=0) if len(det) else np.full(det.shape[-1], np.inf)
        smallest = per if smallest is None else np.minimum(smallest, per)
    return smallest if per_warp else float(smallest.min())
