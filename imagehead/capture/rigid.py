"""Rigid head motion: estimated by a robust similarity fit on the stable points, and removed (thesis 4.3.2).

A talking head also nods and turns; before its landmarks can say how the
mouth moves, the motion of the head as a whole must go. The points that do
not move with speech (:data:`~imagehead.capture.record.STABLE_POINTS`: eye
corners, nose bridge, temples) are fitted, frame by frame, with the
similarity (rotation, uniform scale, translation) that takes them onto a
reference frame's, and that similarity is applied to every point.

The fit is Umeyama's closed form, weighted, inside iteratively reweighted
least squares with Tukey's biweight, so one point the detector misplaces
(a blink moving an eye corner) does not tilt the whole face. It is written
here because the library fits (scikit-image's ``SimilarityTransform``) take
no weights, which the reweighting needs.
"""

import numpy as np

from ..errors import InputError
from .record import STABLE_POINTS

__all__ = ["fit_similarity", "apply_similarity", "stabilise"]

_IRLS_STEPS = 10
_TUKEY_C = 4.685  # 95% efficiency at the normal distribution


def umeyama(src, dst, w):
    """Weighted least-squares similarity taking src (k, d) onto dst (k, d): ``(scale, rotation, translation)``.

    Umeyama's closed form in any dimension; the rotation is proper
    (determinant +1), never a reflection. ``dst ~ scale * rotation @ src + translation``.
    """
    w = w / w.sum()
    mu_s, mu_d = w @ src, w @ dst
    a, b = src - mu_s, dst - mu_d
    cov = (b * w[:, None]).T @ a
    u, sing, vt = np.linalg.svd(cov)
    d = np.ones(src.shape[1])
    d[-1] = np.sign(np.linalg.det(u) * np.linalg.det(vt)) or 1.0
    rotation = u @ np.diag(d) @ vt
    var = float(w @ (a * a).sum(axis=1))
    scale = float((sing * d).sum() / var) if var > 0 else 1.0
    return scale, rotation, mu_d - scale * rotation @ mu_s


def finite_pairs(src, dst, minimum, what):
    """Return the point pairs of `src` and `dst` with no NaN in either, as float arrays.

    Raises
    ------
    InputError
        With fewer than `minimum` such pairs (`what` names the fit).
    """
    src, dst = np.asarray(src, dtype=np.float64), np.asarray(dst, dtype=np.float64)
    ok = np.isfinite(src).all(axis=1) & np.isfinite(dst).all(axis=1)
    if ok.sum() < minimum:
        count = {2: "two", 3: "three"}.get(minimum, str(minimum))
        raise InputError(f"{what} needs at least {count} point pairs, got {int(ok.sum())}")
    return src[ok], dst[ok]


def _umeyama(src, dst, w):
    """:func:`umeyama` in 2D, as ``(tx, ty, rotation, scale)``."""
    scale, rotation, t = umeyama(src, dst, w)
    return float(t[0]), float(t[1]), float(np.arctan2(rotation[1, 0], rotation[0, 0])), scale


def tukey_fit(src, dst, solve, apply, *, minimum):
    """Fit a transform by iteratively reweighted least squares with Tukey's biweight.

    Parameters
    ----------
    src, dst : (n, d) ndarray
        Corresponding points.
    solve : callable
        ``solve(src, dst, weights) -> fit``: the weighted least-squares fit.
    apply : callable
        ``apply(points, fit) -> points``.
    minimum : int
        The fewest points with weight that still determine a fit; below it
        the last fit stands.

    Returns
    -------
    fit
        The residuals are scaled by their median absolute deviation, so a
        point the detector misplaces gets no weight whatever its size.
    """
    fit = solve(src, dst, np.ones(len(src)))
    for _ in range(_IRLS_STEPS):
        residual = np.linalg.norm(apply(src, fit) - dst, axis=1)
        spread = 1.4826 * np.median(residual)
        if spread < 1e-9:
            break
        u = residual / (_TUKEY_C * spread)
        w = np.where(u < 1, (1 - u ** 2) ** 2, 0.0)
        if w.sum() < 1e-9 or np.count_nonzero(w) < minimum:
            break
        fit = solve(src, dst, w)
    return fit


def apply_similarity(points, pose):
    """Apply ``(tx, ty, rotation, scale)`` to points ``(..., 2)``: ``scale * R(rotation) @ p + t``."""
    tx, ty, angle, scale = pose
    c, s = np.cos(angle), np.sin(angle)
    points = np.asarray(points, dtype=np.float64)
    x, y = points[..., 0], points[..., 1]
    return np.stack([scale * (c * x - s * y) + tx, scale * (s * x + c * y) + ty], axis=-1)


def fit_similarity(src, dst, *, robust=True):
    """Fit the similarity taking `src` onto `dst`.

    Parameters
    ----------
    src, dst : (n_points, 2) float array_like
        Corresponding points; rows with NaN are left out.
    robust : bool
        Down-weight points that disagree with the rest (Tukey's biweight on
        the residuals, scaled by their median absolute deviation).

    Returns
    -------
    pose : tuple of float
        ``(tx, ty, rotation, scale)``, rotation in radians: ``dst ~ scale *
        R @ src + t``.

    Raises
    ------
    InputError
        With fewer than two usable point pairs.
    """
    src, dst = finite_pairs(src, dst, 2, "a similarity")
    if not robust or len(src) < 4:
        return _umeyama(src, dst, np.ones(len(src)))
    return tukey_fit(src, dst, _umeyama, apply_similarity, minimum=2)


def stabilise(points, names, *, reference=None):
    """Remove the rigid head motion from tracked landmarks.

    Parameters
    ----------
    points : (n_frames, n_landmarks, 2) float array_like
        NaN where no face was found.
    names : sequence of str
        The landmarks' names; those of
        :data:`~imagehead.capture.record.STABLE_POINTS` present carry the fit.
    reference : (n_stable, 2) array_like or int, optional
        The stable points' positions to align onto, or a frame index.
        Default: their median over the take after a first alignment to the
        first frame with a face (so the result sits where the head usually
        is, not where it was in one frame).

    Returns
    -------
    stable : (n_frames, n_landmarks, 2) ndarray
        Every frame's points in the reference's coordinates.
    pose : (n_frames, 4) ndarray
        Each frame's ``(tx, ty, rotation, scale)``, the similarity taking
        its stable points onto the reference; NaN where no face was found.

    Raises
    ------
    InputError
        If fewer than three stable points are among `names`, or no frame
        has a face.
    """
    points = np.asarray(points, dtype=np.float64)
    names = list(names)
    stable = [names.index(name) for name in STABLE_POINTS if name in names]
    if len(stable) < 3:
        raise InputError(f"removing head motion needs at least three of {', '.join(STABLE_POINTS)}; "
                         f"the landmarks have {len(stable)}")
    found = np.isfinite(points[:, stable]).all(axis=(1, 2))
    if not found.any():
        raise InputError("no frame has a face: nothing to stabilise")
    if reference is None:
        first = points[int(np.argmax(found)), stable]
        aligned = np.stack([apply_similarity(points[k, stable], fit_similarity(points[k, stable], first))
                            for k in np.flatnonzero(found)])
        reference = np.median(aligned, axis=0)
    elif np.ndim(reference) == 0:
        reference = points[int(reference), stable]
    reference = np.asarray(reference, dtype=np.float64)
    out = np.full_like(points, np.nan)
    pose = np.full((len(points), 4), np.nan)
    for k in np.flatnonzero(found):
        pose[k] = fit_similarity(points[k, stable], reference)
        out[k] = apply_similarity(points[k], pose[k])
    return out, pose
