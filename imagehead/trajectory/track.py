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
    """

    times: np.ndarray
    params: np.ndarray
    model: object
    targets: object
    fps: float
    engine: str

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
        if self.engine == "dominance":
            return dominance_weights(self.times, self.targets).mean(axis=2)
        return interpolate_weights(self.times, self.targets)

    def viseme_weights(self, labels):
        """Return the frames' weights summed per viseme label: ``(n_frames, len(labels))``."""
        column = {label: i for i, label in enumerate(labels)}
        owner = np.array([column[label] for label in self.targets.labels])
        out = np.zeros((len(self), len(labels)))
        np.add.at(out.T, owner, self.target_weights().T)
        return out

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


def synthesize_track(targets, model, *, fps=25.0, engine="dominance"):
    """Run a trajectory engine over the targets at the frame rate.

    Parameters
    ----------
    targets : Targets
    model : ShapeModel
    fps : float
        Frames per second.
    engine : {'dominance', 'interpolate'}

    Returns
    -------
    Track
    """
    function = get_engine(engine)
    times = frame_times(targets.start, targets.end, fps)
    return Track(times=times, params=function(times, targets), model=model, targets=targets, fps=float(fps),
                 engine=engine)
