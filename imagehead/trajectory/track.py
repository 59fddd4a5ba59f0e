"""The Track: shape parameters sampled at every output frame."""

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .engines import dominance_weights, interpolate_weights
from .engines import engine as get_engine

__all__ = ["Track", "frame_times", "synthesize_track"]


@dataclass(frozen=True, eq=False)
class Track:
    """Shape parameters at every frame of the output.

    Attributes
    ----------
    times : (n_frames,) float ndarray
        Frame times in seconds (frame k is at k / fps).
    params : (n_frames, n_components) float ndarray
        The engine's output.
    model : ShapeModel
        The model the parameters live in; :meth:`geometry` uses it.
    targets : Targets
        The targets the engine ran over (the renderer morphs between the
        images of the two around each frame, thesis eq. 6.2).
    fps : float
    engine : str
    relaxed : (n_components,) ndarray or None
        Constrained engine: the factor each component's gamma had to be
        raised by to meet the ranges (1: not at all).
    """

    times: np.ndarray
    params: np.ndarray
    model: object
    targets: object
    fps: float
    engine: str
    relaxed: np.ndarray | None = None

    def geometry(self, frames=None):
        """Return landmark positions, ``(n_frames, n_points, n_dims)``, for all or some frames."""
        params = self.params if frames is None else self.params[frames]
        return self.model.reconstruct(params)

    def target_weights(self):
        """Return each target's share of every frame, ``(n_frames, n_targets)``, rows summing to 1.

        Dominance: the normalised dominance of eq. (5.2), averaged over
        components; interpolate: the two surrounding targets' shares of
        eq. (6.1).
        """
        if self.engine == "interpolate":
            return interpolate_weights(self.times, self.targets)
        # The constrained engine has no per-target blend; the dominance
        # weights of the same targets stand in for it.
        return dominance_weights(self.times, self.targets).mean(axis=2)

    def grouped_weights(self, groups, names):
        """Return the frames' target weights summed by group: ``(n_frames, len(names))``.

        ``groups[i]`` is the name (one of `names`) target i counts towards.
        """
        column = {name: i for i, name in enumerate(names)}
        owner = np.array([column[group] for group in groups])
        out = np.zeros((len(self), len(names)))
        np.add.at(out.T, owner, self.target_weights().T)
        return out

    def viseme_weights(self, labels):
        """Return the frames' weights summed per viseme label: ``(n_frames, len(labels))``."""
        return self.grouped_weights(self.targets.labels, labels)

    def __len__(self):
        return len(self.times)


def frame_times(start, end, fps):
    """Frame times k / fps covering [start, end]: from the first frame at or after `start`.

    Raises
    ------
    InputError
        If fps is not a positive finite number.
    """
    if not (isinstance(fps, (int, float)) and np.isfinite(fps) and fps > 0):
        raise InputError(f"fps={fps!r} must be a positive number")
    first = int(np.ceil(start * fps - 1e-9))
    last = int(np.ceil(end * fps - 1e-9))
    return np.arange(first, max(last, first + 1)) / fps


def synthesize_track(targets, model, *, fps=25.0, engine="dominance", articulation=0.5, gamma=None, relax=False,
                     constraints=None):
    """Run a trajectory engine over the targets at the frame rate.

    Parameters
    ----------
    targets : Targets
    model : ShapeModel
    fps : float
        Frames per second.
    engine : {'dominance', 'interpolate', 'constrained'}
    articulation : float
        Constrained engine: from 0 (hypo) to 1 (hyper), sets gamma (see
        :func:`imagehead.trajectory.constrained.gamma_for`).
    gamma : float or (n_components,) array_like, optional
        Constrained engine: the acceleration bound itself (overrides
        `articulation`).
    relax : bool
        Constrained engine: raise gamma where the ranges cannot be met.
    constraints : dict of int to list of (time, derivative, value), optional
        Constrained engine: more equality constraints per component, e.g.
        ``{0: [(1.5, 0, 20.0)]}`` holds component 1 at 20 at 1.5 s.

    Returns
    -------
    Track
    """
    times = frame_times(targets.start, targets.end, fps)
    if engine == "constrained":
        from .constrained import constrained, gamma_for

        bound = gamma_for(model.variances, articulation) if gamma is None else gamma
        params, relaxed = constrained(times, targets, gamma=bound, relax=relax, extra=constraints)
        return Track(times=times, params=params, model=model, targets=targets, fps=float(fps), engine=engine,
                     relaxed=relaxed)
    function = get_engine(engine)
    return Track(times=times, params=function(times, targets), model=model, targets=targets, fps=float(fps),
                 engine=engine)
