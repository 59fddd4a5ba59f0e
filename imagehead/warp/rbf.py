"""Radial-basis-function warps (thesis 3.2.2 "Point Deformers", 4.4.2, A.1.1).

A warp maps points of one geometry to another by scattered-data
interpolation with an affine term, eq. (A.1)::

    f(x) = sum_i w_i phi(|x - c_i|) + A [1, x, y]^T

with the compatibility constraints sum_i w_i = 0, sum_i w_i x_i = 0,
sum_i w_i y_i = 0 (eqs. A.5-A.7), which make the affine part carry all the
linear motion. One linear solve gives both coordinates.
"""

import numpy as np

from ..errors import InputError

__all__ = ["RBFWarp", "KERNELS", "WarpError"]


class WarpError(InputError):
    """A warp cannot be built: coincident or degenerate landmarks."""


# Kernels take squared distances: it saves a square root per evaluation,
# which is most of the cost of a warp field.
def _thin_plate(r2, delta):
    # r^2 log r = r2 log(r2) / 2, with its limit 0 at r = 0.
    out = np.maximum(r2, np.finfo(r2.dtype).tiny)
    np.log(out, out=out)
    out *= r2
    out *= 0.5
    return out


def _inverse_multiquadric(r2, delta):
    return 1.0 / np.sqrt(r2 + delta * delta)


def _multiquadric(r2, delta):
    return np.sqrt(r2 + delta * delta)


def _gaussian(r2, delta):
    return np.exp(-r2 / (delta * delta))


KERNELS = {
    "tps": _thin_plate,
    "inverse_multiquadric": _inverse_multiquadric,
    "multiquadric": _multiquadric,
    "gaussian": _gaussian,
}
"""Kernels of thesis table A.1: name to phi(r squared, delta)."""


class RBFWarp:
    """A 2D RBF warp that maps `src` points exactly onto `dst` points.

    Build one with :meth:`from_estimate`; call it on ``(n, 2)`` points.

    Attributes
    ----------
    centres : (n, 2) float ndarray
        The source points (where the kernels sit).
    weights : (n, 2k) float ndarray
    affine : (3, 2k) float ndarray
        Rows: constant, x, y.
    delta : (n,) float ndarray
        Per-centre kernel width (unused by 'tps').
    kernel : str
    """

    def __init__(self, centres, weights, affine, delta, kernel):
        self.centres, self.weights, self.affine, self.delta, self.kernel = centres, weights, affine, delta, kernel
        self._phi = KERNELS[kernel]

    @classmethod
    def from_estimate(cls, src, dst, *, kernel="tps", mu=1.0):
        """Solve for the warp with ``f(src[i]) == dst[i]`` for every i.

        Parameters
        ----------
        src : (n, 2) array_like
            Where the kernels sit; at least three points, not all on a line.
        dst : (n, 2) or (k, n, 2) array_like
            Where each src point goes. With k sets, one solve gives k warps
            that share their centres (and their kernel evaluations); calling
            the result then returns ``(m, 2k)``: warp j in columns 2j, 2j+1.
        kernel : {'tps', 'inverse_multiquadric', 'multiquadric', 'gaussian'}
            Thesis table A.1. 'tps' is the thin-plate spline r^2 log r.
        mu : float
            For the kernels with a width: delta_i = mu times the distance
            from centre i to its nearest neighbour (thesis eq. 4.8).

        Returns
        -------
        RBFWarp

        Raises
        ------
        WarpError
            If two source points coincide or the system is singular.
        """
        src = np.asarray(src, dtype=np.float64)
        dst = np.asarray(dst, dtype=np.float64)
        if src.ndim != 2 or src.shape[1] != 2 or dst.shape[-2:] != src.shape or dst.ndim not in (2, 3) or len(src) < 3:
            raise WarpError(f"a warp needs matching (n, 2) point arrays with n >= 3, got {src.shape} and {dst.shape}")
        if dst.ndim == 3:
            dst = np.concatenate(list(dst), axis=1)  # (n, 2k)
        if kernel not in KERNELS:
            raise WarpError(f"unknown RBF kernel {kernel!r}; known: {', '.join(KERNELS)}")
        n = len(src)
        r2 = (src[:, None, 0] - src[None, :, 0]) ** 2 + (src[:, None, 1] - src[None, :, 1]) ** 2
        off = np.sqrt(r2) + np.diag(np.full(n, np.inf))
        nearest = off.min(axis=1)
        i = int(np.argmin(nearest))
        if nearest[i] < 1e-6:
            j = int(np.argmin(off[i]))
            raise WarpError(f"landmarks {min(i, j)} and {max(i, j)} coincide at ({src[i, 0]:g}, {src[i, 1]:g}); "
                            "a warp cannot pull one point two ways")
        spread = np.linalg.svd(src - src.mean(axis=0), compute_uv=False)
        if spread[1] < 1e-6 * max(spread[0], 1.0):
            raise WarpError("the landmarks are all on one line: a 2D warp needs them spread in both directions")
        delta = mu * nearest
        system = np.zeros((n + 3, n + 3))
        system[:n, :n] = KERNELS[kernel](r2, delta[None, :])
        system[:n, n] = 1.0
        system[:n, n + 1:] = src
        system[n, :n] = 1.0
        system[n + 1:, :n] = src.T
        rhs = np.zeros((n + 3, dst.shape[1]))
        rhs[:n] = dst
        try:
            solution = np.linalg.solve(system, rhs)
        except np.linalg.LinAlgError:
            raise WarpError("the landmarks are degenerate (all on one line?): the warp's system is singular") from None
        if not np.all(np.isfinite(solution)):
            raise WarpError("the warp's system is too ill-conditioned to solve: landmarks nearly coincide")
        return cls(src, solution[:n], solution[n:], delta, kernel)

    def __call__(self, points, *, dtype=np.float64):
        """Map ``(m, 2)`` points; returns ``(m, 2)`` float64.

        ``dtype=np.float32`` evaluates the kernels in single precision, about
        four times faster and accurate to about 1e-3 px for image-sized
        coordinates; the affine part is always double.
        """
        points = np.asarray(points, dtype=np.float64)
        p, c = points.astype(dtype), self.centres.astype(dtype)
        # |p - c|^2 = |p|^2 + |c|^2 - 2 p.c: one matrix product instead of
        # two broadcast subtractions, and the kernels work in place.
        r2 = p @ (-2.0 * c.T)
        r2 += (p * p).sum(axis=1)[:, None]
        r2 += (c * c).sum(axis=1)[None, :]
        np.maximum(r2, 0.0, out=r2)
        rbf = self._phi(r2, self.delta[None, :].astype(dtype)) @ self.weights.astype(dtype)
        return rbf + self.affine[0] + points @ self.affine[1:]

    @property
    def n_warps(self):
        """How many warps share these centres."""
        return self.weights.shape[1] // 2
