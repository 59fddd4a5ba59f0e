"""Viseme targets: one per phone, at its centre, carrying its dominance.

Silence is the rest pose. The utterance starts and ends with a rest target at
its first and last instant, and a pause holds one rest target per 100 ms of
its length, so a long pause pulls the face back to rest while a short gap
between words barely shows (thesis 5.2: silence is itself a target).
"""

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..speech.phoneset import PHONES

__all__ = ["Targets", "make_targets", "default_dominance", "default_range", "SILENCE_TARGET_SPACING"]

SILENCE_TARGET_SPACING = 0.1
"""Seconds of silence per rest target."""

# Relative dominance by class, the documented starting point the issue names
# (after a production coarticulation engine): bilabial 1.0, labiodental 0.95,
# w 0.85, postalveolar 0.75, r/y 0.65, uw 0.6, other vowels 0.5, s 0.2, velars
# and h 0.1, silence 0.05. Classes that list leaves out are placed by their
# visibility: dental 0.5 (the tongue tip shows), other alveolars 0.3.
_ALPHA_BY_PHONE = {"w": 0.85, "r": 0.65, "y": 0.65, "uw": 0.6, "ue": 0.6, "s": 0.2, "z": 0.2, "ts": 0.2,
                   "hh": 0.1, "q": 0.1}
_ALPHA_BY_PLACE = {"bilabial": 1.0, "labiodental": 0.95, "postalveolar": 0.75, "dental": 0.5,
                   "alveolar": 0.3, "palatal": 0.65, "velar": 0.1, "uvular": 0.1, "glottal": 0.1,
                   "retroflex": 0.75, "labiovelar": 0.85}
# Reach r (seconds) of each side of the dominance function: D(r) = alpha / e,
# so theta = r ** -c (eq. 5.1). Bilabials anticipate about 60 ms.
_REACH = {"bilabial": (0.060, 0.045), "labiodental": (0.060, 0.045), "consonant": (0.050, 0.050),
          "vowel": (0.070, 0.070), "silence": (0.080, 0.080)}
DEFAULT_C = 2.0


REACH_PER_DURATION = 0.3
"""A phone's dominance reaches at most this share of its own duration (bilabials and silence excepted)."""


def default_dominance(phone, duration=None):
    """Return the default dominance parameters of a phone (thesis eq. 5.1).

    Parameters
    ----------
    phone : str
    duration : float, optional
        The phone's duration in seconds. A phone's influence is limited to
        :data:`REACH_PER_DURATION` times its duration, so fast speech
        coarticulates over less time and a long vowel does not reach into
        the centre of a short consonant beside it; bilabials keep their full
        anticipation and silence its reach.

    Returns
    -------
    params : dict
        ``alpha``, ``theta_back`` (before the target), ``theta_fwd`` (after
        it), ``c``; theta in s^-c.
    """
    info = PHONES[phone]
    if info.kind == "silence":
        alpha, key = 0.05, "silence"
    elif info.kind == "vowel":
        alpha, key = _ALPHA_BY_PHONE.get(phone, 0.5), "vowel"
    else:
        alpha = _ALPHA_BY_PHONE.get(phone, _ALPHA_BY_PLACE[info.place])
        key = info.place if info.place in _REACH else "consonant"
    back, fwd = _REACH[key]
    if duration is not None and key not in ("bilabial", "silence"):
        limit = REACH_PER_DURATION * duration
        back, fwd = min(back, limit), min(fwd, limit)
    return {"alpha": alpha, "theta_back": back ** -DEFAULT_C, "theta_fwd": fwd ** -DEFAULT_C, "c": DEFAULT_C}


@dataclass(frozen=True, eq=False)
class Targets:
    """Viseme targets in time, the input of every trajectory engine.

    Attributes
    ----------
    times : (n_targets,) float ndarray
        Strictly increasing, seconds.
    params : (n_targets, n_components) float ndarray
        Each target's shape parameters.
    labels : tuple of str
        Each target's viseme label.
    phones : tuple of str
        The phone each target stands for (silence for rest targets).
    alpha, theta_back, theta_fwd, c : (n_targets, n_components) float ndarray
        Dominance parameters per target and component (eq. 5.1).
    start, end : float
        The utterance's time span.
    lower, upper : (n_targets, n_components) float ndarray
        Each target's range (eq. 5.6), used by the constrained engine.
    """

    times: np.ndarray
    params: np.ndarray
    labels: tuple
    phones: tuple
    alpha: np.ndarray
    theta_back: np.ndarray
    theta_fwd: np.ndarray
    c: np.ndarray
    start: float
    end: float
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None

    def __len__(self):
        return len(self.times)


# Range half-widths (eq. 5.6) in standard deviations of each component: tight
# where the viseme must be met for the sound to be right (lips closed for
# p/b/m, lip on teeth for f/v), wide for vowels, whose shape varies most.
_RANGE_BY_PLACE = {"bilabial": 0.05, "labiodental": 0.15}
_RANGE = {"consonant": 0.6, "vowel": 1.0, "silence": 0.2}


def default_range(phone):
    """Return a phone's default range half-width, in standard deviations of each component."""
    info = PHONES[phone]
    if info.kind == "consonant" and info.place in _RANGE_BY_PLACE:
        return _RANGE_BY_PLACE[info.place]
    return _RANGE[info.kind]


def _per_component(value, k, where):
    array = np.asarray(value, dtype=np.float64)
    if array.ndim == 0:
        return np.full(k, float(array))
    if array.shape != (k,):
        raise InputError(f"{where}: dominance lists must have one value per shape component ({k}), "
                         f"got {array.shape[0]}")
    return array


def make_targets(utterance, visemes, model):
    """Place one target per phone at its centre, and rest targets for silence.

    Parameters
    ----------
    utterance : Utterance
    visemes : VisemeSet
    model : ShapeModel
        Fitted to `visemes` (its geometries are projected into it).

    Returns
    -------
    Targets

    Raises
    ------
    InputError
        If phones map to visemes the set lacks (named in the message).
    """
    missing = {}
    for phone in utterance.phones:
        label = visemes.phone_map[phone]
        if label not in visemes.labels:
            missing.setdefault(label, set()).add(phone)
    if missing:
        detail = "; ".join(f"{label!r} (for {', '.join(sorted(phones))})" for label, phones in missing.items())
        raise InputError(f"the viseme set {str(visemes.root)!r} lacks visemes this utterance needs: {detail}")
    viseme_params = model.project(visemes.points)
    k = model.n_components
    times, labels, phones, durations = [], [], [], []
    silent = {"sil", "sp"}
    for phone, start, end in utterance:
        if phone in silent:
            n = max(1, int(round((end - start) / SILENCE_TARGET_SPACING)))
            times.extend(start + (np.arange(n) + 0.5) * (end - start) / n)
            labels.extend([visemes.rest] * n)
            phones.extend([phone] * n)
            durations.extend([(end - start) / n] * n)
        else:
            times.append(0.5 * (start + end))
            labels.append(visemes.phone_map[phone])
            phones.append(phone)
            durations.append(end - start)
    start, end = float(utterance.bounds[0]), float(utterance.bounds[-1])
    times = [start, *times, end]
    labels = [visemes.rest, *labels, visemes.rest]
    phones = ["sil", *phones, "sil"]
    durations = [SILENCE_TARGET_SPACING, *durations, SILENCE_TARGET_SPACING]
    dominance = {key: [] for key in ("alpha", "theta_back", "theta_fwd", "c")}
    for phone, label, duration in zip(phones, labels, durations, strict=True):
        values = {**default_dominance(phone, duration), **visemes.dominance.get(label, {})}
        for key in dominance:
            dominance[key].append(_per_component(values[key], k, f"viseme {label!r}"))
    params = viseme_params[[visemes.labels.index(label) for label in labels]]
    sigma = np.sqrt(model.variances)
    width = np.array([_per_component(visemes.ranges.get(label, default_range(phone)), k, f"viseme {label!r}")
                      for phone, label in zip(phones, labels, strict=True)]) * sigma
    return Targets(times=np.array(times), params=params, labels=tuple(labels), phones=tuple(phones),
                   **{key: np.array(values) for key, values in dominance.items()}, start=start, end=end,
                   lower=params - width, upper=params + width)
