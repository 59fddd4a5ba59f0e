"""Constraint-based trajectories (thesis 5.3, 6.3): the best fit under an acceleration bound.

Per shape component the trajectory is a cubic non-uniform B-spline with a
knot at every target time (and one midway between, see :func:`knots`) and
clamped ends (eq. 5.8), ``S(t) = sum_j X_j B_j(t)`` (eq. 5.9). The control points X minimise the dominance-weighted
distance to the targets (eq. 5.5) subject to

- the boundary constraints of table 5.1 (start and end at rest, with zero
  velocity and acceleration),
- a range at every target, ``S(t_i) in [lower_i, upper_i]`` (eq. 5.6), and
- the global acceleration bound ``|S''(t)| <= gamma`` (eq. 5.7), and
- (not in the thesis) the curve staying within the span of all ranges at
  every knot, which stops it overshooting between targets.

The objective is quadratic and every constraint linear in X, so this is a
sparse convex QP, solved exactly by Clarabel (an interior-point solver). A
cubic spline's second derivative is linear between knots, so bounding it at
the knots bounds it everywhere: (5.7) holds for every t, not only at a
sampling. The matrices are banded (each basis function spans four knot
intervals), so the cost grows linearly with the utterance's length.
"""

import os

import numpy as np
import scipy.sparse as sp
from scipy.interpolate import BSpline

from ..errors import InputError

__all__ = ["spline_basis", "solve_component", "constrained", "InfeasibleError", "gamma_for", "MIN_KNOT_GAP"]

MIN_KNOT_GAP = 1e-3
"""Targets closer than this (seconds) are closer than the spline can represent."""


class InfeasibleError(InputError):
    """The ranges cannot all be met under the acceleration bound."""


def knots(times):
    """Clamped cubic knot vector: a knot at every target time (eq. 5.8) and one midway between.

    Eq. (5.8)'s n + 2 control points leave a single degree of freedom once
    the six boundary conditions of table 5.1 are imposed at the first and
    last targets, so the trajectory could not reach its first and last
    speech targets at all; a knot between each pair of targets gives
    2n + 1 control points, enough to interpolate every target when gamma
    allows it.
    """
    t = np.asarray(times, dtype=np.float64)
    every = np.empty(2 * len(t) - 1)
    every[0::2] = t
    every[1::2] = 0.5 * (t[1:] + t[:-1])
    return np.concatenate([[t[0]] * 3, every, [t[-1]] * 3])


def spline_basis(x, knot_vector, derivative=0):
    """Sparse matrix of the cubic B-spline basis (or its derivatives) at `x`, eqs. (5.9)-(5.11).

    Returns
    -------
    B : (len(x), n_control) scipy.sparse.csr_matrix
    """
    T = np.asarray(knot_vector, dtype=np.float64)
    # At the last knot the lower-degree bases used for derivatives are all
    # zero in scipy's convention; the spline is smooth there, so take the
    # limit from the left (one ulp inside).
    x = np.clip(np.asarray(x, dtype=np.float64), T[3], np.nextafter(T[-4], -np.inf))
    m = len(T)
    basis = BSpline.design_matrix(x, T, 3 - derivative)
    # d/dt B_{i,d} = d / (T[i+d] - T[i]) B_{i,d-1} - d / (T[i+d+1] - T[i+1]) B_{i+1,d-1}
    # (0/0 terms vanish): lift the lower-degree basis one degree at a time.
    for degree in range(4 - derivative, 4):
        n = m - degree - 1
        left = T[degree:degree + n] - T[:n]
        right = T[degree + 1:degree + 1 + n] - T[1:n + 1]
        a = np.divide(degree, left, out=np.zeros(n), where=left > 0)
        b = np.divide(degree, right, out=np.zeros(n), where=right > 0)
        rows = np.concatenate([np.arange(n), np.arange(1, n + 1)])
        cols = np.concatenate([np.arange(n), np.arange(n)])
        basis = basis @ sp.csr_matrix((np.concatenate([a, -b]), (rows, cols)), shape=(n + 1, n))
    return sp.csr_matrix(basis)


def gamma_for(variances, articulation=0.5):
    """Return the acceleration bound per component for an articulation style.

    ``articulation`` runs from 0 (hypo: little motion) to 1 (hyper: close to
    interpolating the targets). The bound scales with each component's
    standard deviation: ``gamma_c = kappa * sqrt(lambda_c)`` with kappa from
    2000 to 50000 s^-2 (log-spaced; 10000 at the default 0.5). A 3-sigma
    jaw opening in 80 ms needs about 2000 sigma/s^2; on four test sentences
    the least kappa meeting every range was 200-5700 depending on the
    component, so the default meets the ranges of ordinary speech.
    """
    if not 0.0 <= articulation <= 1.0:
        raise InputError(f"articulation={articulation} must be in [0, 1] (0 hypo, 1 hyper)")
    kappa = 2000.0 * 25.0 ** articulation
    return kappa * np.sqrt(np.asarray(variances, dtype=np.float64))


def _qp(P, q, A_eq, b_eq, G, h):
    import clarabel

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    A = sp.vstack([A_eq, G]).tocsc()
    b = np.concatenate([b_eq, h])
    cones = [clarabel.ZeroConeT(A_eq.shape[0]), clarabel.NonnegativeConeT(G.shape[0])]
    solution = clarabel.DefaultSolver(sp.triu(P).tocsc(), q, A, b, cones, settings).solve()
    return solution


def solve_component(target_times, values, weights, *, gamma, lower=None, upper=None, start=None, end=None,
                    extra=(), ranges_slack=False):
    """Solve one component's QP; return the spline's knot vector and control points.

    Parameters
    ----------
    target_times : (n,) float ndarray
        Strictly increasing; the first and last are the boundaries.
    values, weights : (n,) float ndarray
        Targets V_i and dominances omega_i (eq. 5.5).
    gamma : float
        Acceleration bound (eq. 5.7), > 0.
    lower, upper : (n,) float ndarray, optional
        Ranges (eq. 5.6); NaN or missing means unbounded.
    start, end : float, optional
        Boundary positions (table 5.1); default: the first and last targets.
    extra : iterable of (time, derivative, value)
        More equality constraints: S^(derivative)(time) = value.
    ranges_slack : bool
        Minimise range violations instead of enforcing them (used to find
        which targets make a problem infeasible).

    Returns
    -------
    knot_vector : ndarray
    control : (2n + 1,) ndarray
    slack : (n,) ndarray or None
        With `ranges_slack`, each target's range violation.
    """
    t = np.asarray(target_times, dtype=np.float64)
    lower = np.full(len(t), np.nan) if lower is None else np.asarray(lower, dtype=np.float64)
    upper = np.full(len(t), np.nan) if upper is None else np.asarray(upper, dtype=np.float64)
    T = knots(t)
    n_control = len(T) - 4
    at_targets = spline_basis(t, T)
    w = np.asarray(weights, dtype=np.float64)
    # Obj = sum_i w_i (S(t_i) - V_i)^2 = X^T (A^T W A) X - 2 (A^T W V)^T X + const (eq. 5.13).
    P = 2.0 * (at_targets.T @ sp.diags(w) @ at_targets)
    q = -2.0 * (at_targets.T @ (w * values))
    start = values[0] if start is None else start
    end = values[-1] if end is None else end
    rows, rhs = [], []
    for time, value in ((t[0], start), (t[-1], end)):
        for derivative, target in ((0, value), (1, 0.0), (2, 0.0)):
            rows.append(spline_basis([time], T, derivative))
            rhs.append(target)
    for time, derivative, value in extra:
        if not t[0] <= time <= t[-1]:
            raise InputError(f"extra constraint at {time:g} s is outside the utterance ({t[0]:g}-{t[-1]:g} s)")
        rows.append(spline_basis([time], T, int(derivative)))
        rhs.append(float(value))
    A_eq = sp.vstack(rows)
    b_eq = np.array(rhs)
    # S'' is linear between knots: bounding it at every knot bounds it everywhere.
    every_knot = np.unique(T)
    acceleration = spline_basis(every_knot, T, 2)
    n_acc = acceleration.shape[0]
    G_rows, h = [acceleration, -acceleration], [np.full(n_acc, gamma), np.full(n_acc, gamma)]
    # Nor may the curve leave the span of the ranges between targets: an
    # unbounded spline overshoots there (closed lips pressing through each
    # other after a bilabial, measured -8 px of lip gap on the sample face).
    finite_lower = lower[np.isfinite(lower)] if lower is not None else np.array([])
    finite_upper = upper[np.isfinite(upper)] if upper is not None else np.array([])
    low_hull = min(np.min(values), finite_lower.min()) if finite_lower.size else np.min(values)
    high_hull = max(np.max(values), finite_upper.max()) if finite_upper.size else np.max(values)
    position = spline_basis(every_knot, T)
    G_rows += [position, -position]
    h += [np.full(n_acc, high_hull), np.full(n_acc, -low_hull)]
    inner = np.arange(1, len(t) - 1)
    has_upper, has_lower = inner[np.isfinite(upper[inner])], inner[np.isfinite(lower[inner])]
    n_slack = len(t) if ranges_slack else 0
    pad = lambda m: sp.hstack([m, sp.csr_matrix((m.shape[0], n_slack))]) if n_slack else m  # noqa: E731
    G_rows, A_eq = [pad(g) for g in G_rows], pad(A_eq)
    if len(has_upper):
        block = at_targets[has_upper]
        if n_slack:
            block = sp.hstack([block, -sp.csr_matrix((np.ones(len(has_upper)), (np.arange(len(has_upper)), has_upper)),
                                                     shape=(len(has_upper), n_slack))])
        G_rows.append(block)
        h.append(upper[has_upper])
    if len(has_lower):
        block = -at_targets[has_lower]
        if n_slack:
            block = sp.hstack([block, -sp.csr_matrix((np.ones(len(has_lower)), (np.arange(len(has_lower)), has_lower)),
                                                     shape=(len(has_lower), n_slack))])
        G_rows.append(block)
        h.append(-lower[has_lower])
    if n_slack:
        G_rows.append(sp.hstack([sp.csr_matrix((n_slack, n_control)), -sp.identity(n_slack)]))
        h.append(np.zeros(n_slack))
        # Violations first (by far), closeness second.
        P = sp.block_diag([P * 1e-6, sp.csr_matrix((n_slack, n_slack))])
        q = np.concatenate([q * 1e-6, np.ones(n_slack)])
    solution = _qp(sp.csr_matrix(P), np.asarray(q), A_eq, b_eq, sp.vstack(G_rows), np.concatenate(h))
    status = str(solution.status).rsplit(".", 1)[-1]
    if status not in ("Solved", "AlmostSolved"):
        return T, None, status
    x = np.asarray(solution.x)
    return T, x[:n_control], (x[n_control:] if n_slack else status)


def evaluate(knot_vector, control, times, derivative=0):
    """S^(derivative)(times) for a solved component."""
    return spline_basis(times, knot_vector, derivative) @ control


def constrained(times, targets, *, gamma, relax=False, extra=None):
    """Run the constrained engine: eq. (6.3) per component, sampled at `times`.

    Parameters
    ----------
    times : (n_times,) ndarray
    targets : Targets
        Uses ``params`` (V_i), ``alpha`` (omega_i), ``lower``/``upper``
        (ranges; NaN: none).
    gamma : (n_components,) array_like
        Acceleration bound per component (s^-2 in parameter units).
    relax : bool
        If the ranges cannot be met, raise gamma (doubling, then bisecting)
        until they can, instead of raising :class:`InfeasibleError`.
    extra : dict of int to list of (time, derivative, value), optional
        More equality constraints per component.

    Returns
    -------
    params : (n_times, n_components) ndarray
    relaxed : (n_components,) ndarray
        The factor gamma was multiplied by per component (1 where none).
    """
    gamma = np.broadcast_to(np.asarray(gamma, dtype=np.float64), (targets.params.shape[1],))
    if np.any(~np.isfinite(gamma)) or np.any(gamma <= 0):
        raise InputError(f"gamma must be > 0, got {gamma.tolist()}")
    t = targets.times
    if len(t) < 2:
        raise InputError("the constrained engine needs at least two targets (an empty utterance?)")
    gaps = np.diff(t)
    if np.any(gaps < MIN_KNOT_GAP):
        i = int(np.argmin(gaps))
        raise InputError(f"targets {targets.phones[i]!r} at {t[i]:.4f} s and {targets.phones[i + 1]!r} at "
                         f"{t[i + 1]:.4f} s are closer than the spline can represent ({MIN_KNOT_GAP * 1000:g} ms)")
    lower, upper = getattr(targets, "lower", None), getattr(targets, "upper", None)
    if lower is not None and np.any(lower > upper):
        i, c = np.argwhere(lower > upper)[0]
        raise InputError(f"target {i} ({targets.phones[i]!r}) has range lower {lower[i, c]:g} > upper "
                         f"{upper[i, c]:g} on component {c + 1}")
    def one(c):
        args = dict(lower=None if lower is None else lower[:, c], upper=None if upper is None else upper[:, c],
                    extra=(extra or {}).get(c, ()))
        values, weights = targets.params[:, c], targets.alpha[:, c]
        T, control, status = solve_component(t, values, weights, gamma=gamma[c], **args)
        factor = 1.0
        if control is None:
            if not relax:
                _, found, slack = solve_component(t, values, weights, gamma=gamma[c], ranges_slack=True, **args)
                bad = [] if found is None else np.nonzero(slack > 1e-6 * (1 + np.abs(values)))[0]
                names = ", ".join(f"{targets.phones[i]!r} at {t[i]:.3f} s" for i in bad[:6]) or "its boundaries"
                raise InfeasibleError(
                    f"component {c + 1}: gamma={gamma[c]:.4g} is too strict for the ranges of {names}; "
                    "raise the articulation or pass relax=True (--relax)")
            low, high = gamma[c], gamma[c]
            while control is None:
                low, high = high, high * 2.0
                if high > gamma[c] * 1e6:
                    raise InfeasibleError(f"component {c + 1}: the ranges cannot be met even with gamma x 1e6")
                T, control, status = solve_component(t, values, weights, gamma=high, **args)
            for _ in range(12):  # bisect to within about 0.03% of the least gamma that works
                middle = 0.5 * (low + high)
                T_m, control_m, _ = solve_component(t, values, weights, gamma=middle, **args)
                if control_m is None:
                    low = middle
                else:
                    high, T, control = middle, T_m, control_m
            factor = high / gamma[c]
        return evaluate(T, control, times), factor

    # Components are independent QPs and Clarabel releases the GIL while it
    # solves: two threads take a 60 s utterance from 200 to 120 ms here.
    from concurrent.futures import ThreadPoolExecutor

    k = targets.params.shape[1]
    with ThreadPoolExecutor(max(1, min(k, os.cpu_count() or 1))) as pool:
        results = list(pool.map(one, range(k)))
    out = np.column_stack([values for values, _ in results])
    relaxed = np.array([factor for _, factor in results])
    return out, relaxed
