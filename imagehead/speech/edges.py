"""Speech edges: cut phones that a timing stretches into the silence around the speech.

A forced aligner has to put every frame somewhere; at the end of an
utterance (and before a pause) it often stretches the last vowel into the
silence after it, and the face then hangs open after the voice has
stopped. The audio says where the speech is: its energy
(:func:`imagehead.speech.audio.speech_frames`).
"""

import numpy as np

from .audio import SPEECH_FRAME_S, speech_frames
from .phoneset import PHONES
from .utterance import Utterance

__all__ = ["trim_to_speech", "quiet_allowance", "MIN_PHONE_S"]

MIN_PHONE_S = 0.03
"""A trimmed phone keeps at least this many seconds."""

# How long a phone may go on without speech energy. Vowels and sonorants are
# voiced all through, so a quiet stretch of them is misalignment (one energy
# frame of slack). A voiceless stop is silent during its closure, which
# lasts up to about 100-150 ms before the burst, and weak fricatives
# (f, th, h) can fall below the energy threshold: they keep that much.
_QUIET_VOICED_S = SPEECH_FRAME_S
_QUIET_OBSTRUENT_S = 0.12


def quiet_allowance(phone):
    """Return how many seconds `phone` may run on without speech energy."""
    info = PHONES[phone]
    if info.kind == "consonant" and info.manner in ("stop", "fricative", "affricate"):
        return _QUIET_OBSTRUENT_S
    return _QUIET_VOICED_S


def trim_to_speech(utterance):
    """Cut the phones at the edges of each stretch of speech back to the audio's speech energy.

    For every run of spoken phones between silences, the first phone may
    start no earlier than the run's first speech frame minus the phone's
    :func:`quiet_allowance`, and the last may end no later than the run's
    last speech frame plus its allowance; what is cut becomes silence. A
    phone keeps at least :data:`MIN_PHONE_S`. Phones inside a run are not
    moved: the aligner's boundaries there are its best evidence.

    Parameters
    ----------
    utterance : Utterance

    Returns
    -------
    Utterance
        The same object when there is no audio, no speech energy, or
        nothing to cut; else a new one with the same audio.
    """
    if utterance.audio is None:
        return utterance
    speech = speech_frames(utterance.audio, utterance.sr)
    if not speech.any():
        return utterance
    starts = np.arange(speech.size) * SPEECH_FRAME_S
    energy_starts, energy_ends = starts[speech], starts[speech] + SPEECH_FRAME_S
    bounds = utterance.bounds.copy()
    phones = list(utterance.phones)
    silent = [PHONES[p].kind == "silence" for p in phones]
    changed = False
    k = 0
    while k < len(phones):
        if silent[k]:
            k += 1
            continue
        first = k
        while k < len(phones) and not silent[k]:
            k += 1
        last = k - 1
        a, b = bounds[first], bounds[last + 1]
        inside = (energy_ends > a) & (energy_starts < b)
        if not inside.any():
            continue  # no energy under the run at all: nothing to go by
        onset, offset = energy_starts[inside][0], energy_ends[inside][-1]
        earliest = onset - quiet_allowance(phones[first])
        if first > 0 and a < earliest:
            bounds[first] = max(a, min(earliest, bounds[first + 1] - MIN_PHONE_S))
            changed |= bounds[first] > a
        latest = offset + quiet_allowance(phones[last])
        if last < len(phones) - 1 and b > latest:
            bounds[last + 1] = min(b, max(latest, bounds[last] + MIN_PHONE_S))
            changed |= bounds[last + 1] < b
    if not changed:
        return utterance
    # Each cut moved the boundary shared with the silence beside the run
    # (first > 0 and last < n - 1 above), so that silence takes the time.
    words = None
    if utterance.words is not None:
        # A word keeps the phones it had: its times follow their trimmed boundaries.
        old = utterance.bounds
        words = tuple((w, float(bounds[int(np.searchsorted(old, a))]), float(bounds[int(np.searchsorted(old, b))]))
                      for w, a, b in utterance.words)
        words = tuple(word for word in words if word[2] > word[1])
    return Utterance(tuple(phones), bounds, audio=utterance.audio, sr=utterance.sr, source=utterance.source,
                     stress=utterance.stress, words=words)
