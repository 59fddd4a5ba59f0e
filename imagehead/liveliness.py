"""A face that is alive while it speaks: blinks, head motion and brows, per frame.

Each signal is a function of time made from the utterance (its phones, and
its audio where there is one) and a seed, so the same inputs give the same
frames. :func:`liveliness` gathers them into a :class:`Life`, which the
renderers apply (the 2D renderer warps the base image by the head's motion,
closes the eyelids and raises the brows; see :mod:`imagehead.render.frames`).

Blinks (:func:`blink_times`, :func:`eye_openness`)
    Spontaneous blinking is a renewal process: about 26 blinks a minute in
    conversation (17 at rest; Bentivoglio et al. 1997, Mov. Disord. 12(6)),
    never two within about half a second, and more often at pauses and
    phrase ends than within words (Nakano & Kitazawa 2010, Exp. Brain Res.
    205; Hömke et al. 2017, PLoS ONE 12(5)). Intervals are drawn from a gamma
    distribution of that mean (shape 2: the refractory dip after a blink);
    a pause long enough to breathe brings the next blink into it when one is
    due within the following second. A blink closes fast and opens slowly:
    closing 70-110 ms, shut 0-40 ms, opening about twice the closing (Evinger
    et al. 1991, Invest. Ophthalmol. 32(2); VanderWerf et al. 2003,
    J. Neurophysiol. 89), 100-400 ms in all.
Head motion (:func:`head_pose`)
    Nods on pitch accents and at phrase ends (Graf et al. 2002, "Visual
    prosody", IEEE FG; Munhall et al. 2004, Psychol. Sci. 15(2): head motion
    follows F0 and intensity), over a slow drift (components at 0.07-0.3 Hz).
    A nod peaks about 100 ms after its accent, 1.5 degrees for a strong
    accent; the drift is under a degree; `amount` scales everything (0 to
    1; 1 keeps the head within about 2% of the picture). Poses are degrees:
    roll (tilt in the picture), pitch (nod, positive down) and yaw.
Brows (:func:`brow_raise`)
    A small raise with pitch accents (Cavé et al. 1996, ICSLP; Granström &
    House 2005): a share of a full raise, 0 to 1, peaking with the accent.

Pitch accents come from the audio (:func:`pitch_accents`: F0 peaks clearly
above the speaker's median, in voiced, loud stretches), or without audio
from the primary-stressed vowels.
"""

import os
from dataclasses import dataclass

import numpy as np

from .speech.phoneset import PAUSE, SILENCE

__all__ = ["Life", "liveliness", "blink_times", "eye_openness", "pitch_track", "pitch_accents", "head_pose",
           "brow_raise", "BLINKS_PER_MINUTE"]

BLINKS_PER_MINUTE = 26.0
"""Mean spontaneous blink rate in conversation (Bentivoglio et al. 1997)."""
MIN_BLINK_GAP_S = 0.5
"""No blink starts within this long after the last one began."""
PAUSE_S = 0.15
"""A silence at least this long is a pause a blink is drawn to."""
NOD_DEGREES = 1.5
"""Nod (head pitch) for a full-strength pitch accent, degrees."""
PHRASE_NOD_DEGREES = 1.0
"""Nod at a phrase's end (before a pause or the utterance's end), degrees."""
DRIFT_DEGREES = (0.8, 0.6, 0.8)
"""Amplitude of the slow drift in roll, pitch and yaw, degrees."""
DRIFT_HZ = (0.07, 0.3)
"""Frequencies the drift's components are drawn from."""


@dataclass(frozen=True)
class Life:
    """Per-frame liveliness of a track.

    Attributes
    ----------
    times : (n,) ndarray
        Frame times, seconds.
    eyes : (n,) ndarray
        Eye openness, 1 open to 0 shut.
    head : (n, 3) ndarray
        Head roll, pitch (nod, positive down) and yaw, degrees.
    brows : (n,) ndarray
        Brow raise, 0 to 1.
    blinks : tuple of (float, float)
        Each blink's start and end, seconds.
    """

    times: np.ndarray
    eyes: np.ndarray
    head: np.ndarray
    brows: np.ndarray
    blinks: tuple

    def __len__(self):
        return len(self.times)

    def still_at(self, index):
        """Whether frame `index` is exactly the still face: eyes open, head and brows at rest."""
        return self.eyes[index] == 1.0 and not self.head[index].any() and self.brows[index] == 0.0


def _pauses(utterance):
    """(start, end) of every silence at least :data:`PAUSE_S` long, and the phrase ends (speech before a pause)."""
    pauses = [(s, e) for p, s, e in utterance if p in (SILENCE, PAUSE) and e - s >= PAUSE_S]
    speech = [(s, e) for p, s, e in utterance if p not in (SILENCE, PAUSE)]
    ends = [e for _, e in speech if any(abs(e - a) < 1e-9 for a, _ in pauses) or e == speech[-1][1]] if speech else []
    return pauses, sorted(set(ends))


def blink_times(duration, pauses, *, seed=0, rate=BLINKS_PER_MINUTE):
    """Draw the blinks of an utterance: ``[(start, closing, shut, opening)]`` in seconds.

    Parameters
    ----------
    duration : float
        Seconds.
    pauses : list of (float, float)
        Silences a blink is drawn to.
    seed : int
    rate : float
        Mean blinks a minute.
    """
    rng = np.random.default_rng([seed, 17])
    mean = 60.0 / rate
    out = []
    t = rng.uniform(0.3, mean)  # the first one somewhere in the first interval
    while t < duration - 0.1:
        # A pause within the next second takes the blink, a short way into it.
        due = [s for s, e in pauses if t - 1.0 <= s <= t + 1.0 and s + 0.05 < duration]
        if due and (not out or due[0] + 0.05 - out[-1][0] >= MIN_BLINK_GAP_S):
            t = due[0] + rng.uniform(0.0, 0.1)
        closing = rng.uniform(0.07, 0.11)
        shut = rng.uniform(0.0, 0.04)
        opening = closing * rng.uniform(1.7, 2.3)
        if not out or t - out[-1][0] >= MIN_BLINK_GAP_S:
            out.append((float(t), float(closing), float(shut), float(opening)))
        t += max(MIN_BLINK_GAP_S, rng.gamma(2.0, mean / 2.0))
    return out


def eye_openness(times, blinks):
    """Eye openness at `times` (1 open, 0 shut) for blinks from :func:`blink_times`.

    Closing and opening follow a cosine ease, so the lids start and stop
    smoothly; the closing phase is the shorter.
    """
    times = np.asarray(times, dtype=np.float64)
    open_ = np.ones(len(times))
    for start, closing, shut, opening in blinks:
        u = (times - start) / closing
        closing_part = (u >= 0) & (u < 1)
        open_[closing_part] = np.minimum(open_[closing_part], 0.5 * (1 + np.cos(np.pi * u[closing_part])))
        held = (times >= start + closing) & (times < start + closing + shut)
        open_[held] = 0.0
        v = (times - start - closing - shut) / opening
        opening_part = (v >= 0) & (v < 1)
        open_[opening_part] = np.minimum(open_[opening_part], 0.5 * (1 - np.cos(np.pi * v[opening_part])))
    return open_


_PITCH_BLOCK = 1000
"""Windows whose pitch is found at once (about 14 MB of FFTs at 22 kHz)."""
_FFT_THREADS = min(2, os.cpu_count() or 1)


def pitch_track(audio, sr, *, hop=0.01, window=0.04, fmin=70.0, fmax=400.0, threshold=0.15, floor_db=None):
    """F0 (Hz, NaN where unvoiced) and RMS energy every `hop` seconds, by YIN (de Cheveigné & Kawahara 2002).

    Written here because no library among imagehead's dependencies tracks
    pitch (librosa's pyin would bring numba and audioread for this one use),
    and YIN is short: the cumulative-mean-normalised difference function of
    each window, its first dip under `threshold` (followed to the dip's
    bottom), refined by a parabola.

    Parameters
    ----------
    floor_db : float, optional
        Windows quieter than the loudest by more than this get no pitch
        (NaN), and cost nothing: what a caller that reads only the loud ones
        need not pay for.

    Returns
    -------
    times, f0, energy : (m,) ndarrays
    """
    x = np.asarray(audio, dtype=np.float64)
    if x.ndim > 1:
        x = x.mean(axis=1)
    size, step = int(round(window * sr)), int(round(hop * sr))
    lo, hi = int(sr / fmax), min(int(sr / fmin), size - 1)
    starts = np.arange(0, max(len(x) - size, 0) + 1, step)
    f0 = np.full(len(starts), np.nan)
    if len(x) < size:  # one window, shorter than a window: its energy, no pitch
        return (starts + size / 2) / sr, f0, np.array([np.sqrt(np.mean(x ** 2)) if len(x) else 0.0])
    # scipy's FFT, imported here (50 ms, only when there is audio): four times numpy's on these
    # windows, and its threads share a block's windows out over the cores.
    import scipy.fft

    windows = np.lib.stride_tricks.sliding_window_view(x, size)[::step]
    squares = np.concatenate([[0.0], np.cumsum(x * x)])
    energy = np.sqrt(np.maximum(squares[starts + size] - squares[starts], 0.0) / size)
    wanted = np.flatnonzero(energy > 0)
    if floor_db is not None and len(wanted):
        wanted = wanted[energy[wanted] >= energy.max() * 10 ** (-floor_db / 20)]
    taus = np.arange(1, hi + 1)
    # The autocorrelation up to lag hi only: an FFT of size + hi points keeps those lags clear of the
    # circular wrap (a full 2 * size would compute lags never read).
    n_fft = scipy.fft.next_fast_len(size + hi + 1, real=True)
    # A block of windows at once (the FFTs batched), a bounded block so that an hour of audio needs no
    # more memory than a minute.
    for first in range(0, len(wanted), _PITCH_BLOCK):
        rows = wanted[first:first + _PITCH_BLOCK]
        block = windows[rows]
        # The autocorrelation in single precision (twice as fast; its error, a ten-millionth of the
        # window's energy, is far below the dips YIN looks for).
        spectrum = scipy.fft.rfft(block.astype(np.float32), n_fft, axis=1, workers=_FFT_THREADS)
        auto = scipy.fft.irfft(spectrum.real ** 2 + spectrum.imag ** 2, n_fft, axis=1,
                               workers=_FFT_THREADS).astype(np.float64)
        power = np.cumsum(block ** 2, axis=1)
        # d(tau) = sum x_j^2 + sum x_{j+tau}^2 - 2 r(tau), over the window's overlap.
        d = power[:, size - 1 - taus] + (power[:, size - 1:size] - power[:, taus - 1]) - 2 * auto[:, taus]
        normalised = d * taus / np.maximum(np.cumsum(d, axis=1), 1e-12)
        below = normalised[:, lo - 1:] < threshold
        voiced = np.flatnonzero(below.any(axis=1))
        if not len(voiced):
            continue
        curve = normalised[voiced]
        k = np.argmax(below[voiced], axis=1) + lo - 1
        # From the first dip under the threshold, down to the bottom of that dip.
        line = np.arange(len(voiced))
        while True:
            going = (k + 1 < curve.shape[1])
            going[going] &= curve[line[going], k[going] + 1] < curve[line[going], k[going]]
            if not going.any():
                break
            k = k + going
        inner = (k > 0) & (k < curve.shape[1] - 1)
        y0, y1, y2 = (curve[line, np.clip(k + j, 0, curve.shape[1] - 1)] for j in (-1, 0, 1))
        bend = y0 - 2 * y1 + y2
        shift = np.where(inner & (bend != 0), 0.5 * (y0 - y2) / np.where(bend != 0, bend, 1.0), 0.0)
        f0[rows[voiced]] = sr / (k + 1 + shift)
    return (starts + size / 2) / sr, f0, energy


def pitch_accents(utterance, *, min_gap=0.3, semitones=1.5):
    """Return the times and strengths (0-1) of the utterance's pitch accents.

    From the audio: peaks of F0 (smoothed over 50 ms) at least `semitones`
    above the speaker's median F0, in voiced frames within 20 dB of the
    loudest, at least `min_gap` apart; strength grows with the excursion (a
    full accent at 5.5 semitones). Without audio: the centres of
    primary-stressed vowels (stress 1), strength 0.7, or none when stress is
    unknown.

    Returns
    -------
    list of (float, float)
    """
    if utterance.audio is None or utterance.sr is None:
        stress = utterance.stress or ()
        found = [(0.5 * (s + e), 0.7) for (p, s, e), mark in zip(utterance, stress, strict=False) if mark == 1]
        return _spaced(found, min_gap)
    times, f0, energy = pitch_track(utterance.audio, utterance.sr, floor_db=20)
    loud = energy >= energy.max() * 10 ** (-20 / 20) if energy.size and energy.max() > 0 else np.zeros(0, bool)
    voiced = np.isfinite(f0) & loud
    if voiced.sum() < 5:
        return []
    st = np.full(len(f0), np.nan)
    st[voiced] = 12 * np.log2(f0[voiced] / np.median(f0[voiced]))
    smooth = np.convolve(np.where(voiced, st, 0.0), np.ones(5) / 5, mode="same")
    weight = np.convolve(voiced.astype(float), np.ones(5) / 5, mode="same")
    smooth = np.where(voiced, smooth / np.maximum(weight, 1e-9), -np.inf)
    peaks = [n for n in range(1, len(smooth) - 1)
             if smooth[n] >= semitones and smooth[n] >= smooth[n - 1] and smooth[n] > smooth[n + 1]]
    found = [(float(times[n]), float(min(1.0, 0.5 + (smooth[n] - semitones) / 8.0))) for n in peaks]
    return _spaced(sorted(found, key=lambda a: -a[1]), min_gap)


def _spaced(accents, min_gap):
    """Keep the strongest accents (in the order given) that are `min_gap` apart; return them in time order."""
    kept = []
    for t, strength in accents:
        if all(abs(t - k) >= min_gap for k, _ in kept):
            kept.append((t, strength))
    return sorted(kept)


def _bump(times, centre, width):
    return np.exp(-0.5 * ((times - centre) / width) ** 2)


def head_pose(times, accents, phrase_ends, *, seed=0, amount=1.0):
    """Head roll, pitch (nod, positive down) and yaw at `times`, degrees: nods on accents and phrase ends, drift.

    Returns
    -------
    (n, 3) ndarray
    """
    times = np.asarray(times, dtype=np.float64)
    pose = np.zeros((len(times), 3))
    if amount <= 0:
        return pose
    rng = np.random.default_rng([seed, 29])
    for axis, scale in enumerate(DRIFT_DEGREES):
        for _ in range(2):
            frequency = rng.uniform(*DRIFT_HZ)
            phase = rng.uniform(0, 2 * np.pi)
            pose[:, axis] += 0.5 * scale * np.sin(2 * np.pi * frequency * times + phase)
        pose[:, axis] -= pose[0, axis] if len(times) else 0.0
    for t, strength in accents:
        pose[:, 1] += NOD_DEGREES * strength * _bump(times, t + 0.1, 0.12)
    for t in phrase_ends:
        pose[:, 1] += PHRASE_NOD_DEGREES * _bump(times, t, 0.2)
    # Start from the still pose, easing in over the first quarter second: the first frame is the picture
    # as drawn, however early the first accent.
    start = times[0] if len(times) else 0.0
    ease = np.clip((times - start) / 0.25, 0.0, 1.0)
    return amount * pose * (ease * ease * (3 - 2 * ease))[:, None]


def brow_raise(times, accents, *, share=0.6):
    """Brow raise (0-1) at `times`: `share` of a full raise for a full accent, with the accent."""
    times = np.asarray(times, dtype=np.float64)
    raise_ = np.zeros(len(times))
    for t, strength in accents:
        raise_ = np.maximum(raise_, share * strength * _bump(times, t, 0.15))
    return raise_


def liveliness(utterance, times, *, seed=0, head_motion=1.0, blinks=True, brows=True):
    """Return the blinks, head motion and brows of an utterance at frame `times`.

    Parameters
    ----------
    utterance : Utterance
    times : (n,) ndarray
    seed : int
        The same seed gives the same blinks and drift.
    head_motion : float
        0 to 1: how much the head moves (0: still).
    blinks, brows : bool

    Returns
    -------
    Life
    """
    times = np.asarray(times, dtype=np.float64)
    pauses, ends = _pauses(utterance)
    accents = pitch_accents(utterance) if (head_motion > 0 or brows) else []
    drawn = blink_times(utterance.bounds[-1], pauses, seed=seed) if blinks else []
    return Life(times=times, eyes=eye_openness(times, drawn), head=head_pose(times, accents, ends, seed=seed,
                                                                            amount=head_motion),
                brows=brow_raise(times, accents) if brows else np.zeros(len(times)),
                blinks=tuple((s, s + c + h + o) for s, c, h, o in drawn))
