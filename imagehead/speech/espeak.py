"""Text to speech with espeak-ng, embedded through its C API.

The `espeakng-loader` wheel ships ``libespeak-ng`` and its data, so this path
needs nothing but pip. We call the library through ctypes
(:mod:`imagehead.speech._espeak_lib`) in synchronous mode with phoneme events
switched on: one ``espeak_Synth`` call hands back the whole waveform and, in
the same callback, an event at the first sample of every phoneme. That gives
phone times to the sample, with no second pass.

Each synthesis runs in a fresh worker process, because espeak-ng's output
depends on what it spoke before in the same process (see ``_espeak_lib``).
Phonemizing (text to phones, no audio) runs in this process.

Stress
------
espeak-ng writes stress into the IPA name of the stressed vowel itself, in
its phoneme events and its phonemizer alike: "the purple father bought a
banana" comes as ``ð ə p ˈɜː p əl f ˈɑː ð ɚ b ˈɔː t ɐ b ɐ n ˈæ n ə`` and
"about" as ``ɐ b ˌaʊ t``. It marks every stressed syllable, so a vowel with
no mark is unstressed: the reduced syllables and the function words
("the", "a", "to") have none, content words of one syllable have ˈ. The
stress is the one espeak-ng speaks, after its sentence rules: a word said
alone is stressed ("the" on its own is ``ð ˈə``), and some words lose or
lower their stress in a phrase ("by the sea": ``b aɪ``; "to go to":
``ɡ ˌoʊ``).
"""

import dataclasses
import json
import re
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np

from ..errors import InputError, MissingDependencyError
from ._espeak_lib import Espeak, EspeakError
from .phoneset import PAUSE, PHONES, SILENCE, ipa_to_phones_with_stress
from .utterance import Utterance

__all__ = ["synthesize", "phonemize", "list_voices"]

_WORKER = Path(__file__).with_name("_espeak_lib.py")
_lock = threading.Lock()
_in_process = {}


def _library():
    """Return the in-process espeak-ng, for phonemizing and listing voices."""
    if "espeak" not in _in_process:
        try:
            _in_process["espeak"] = Espeak()
        except ImportError as exc:  # a dependency, so only a broken install gets here
            raise MissingDependencyError(
                "espeak-ng is unavailable: install the 'espeakng-loader' package"
            ) from exc
        except EspeakError as exc:
            raise MissingDependencyError(str(exc)) from None
    return _in_process["espeak"]


def _no_voice(voice):
    return InputError(
        f"espeak-ng has no voice {voice!r}; try 'en-us', 'en', 'de', 'fr', 'es' "
        "(imagehead.speech.espeak.list_voices() lists them all)"
    )


def list_voices():
    """Return the voices espeak-ng knows.

    Returns
    -------
    voices : list of (str, str)
        ``(identifier, name)`` pairs; the identifier (``'gmw/en-US'``) or the
        language code (``'en-us'``) is what ``voice=`` accepts.
    """
    with _lock:
        return _library().list_voices()


def _check_text(text):
    if not isinstance(text, str) or not any(ch.isalnum() for ch in text):
        raise InputError(f"text {text!r} has nothing to speak: give at least one word")


def synthesize(text, *, voice="en-us", rate=175):
    """Speak `text` with espeak-ng and return the Utterance with its audio.

    Parameters
    ----------
    text : str
        What to say. Must contain at least one letter or digit.
    voice : str
        An espeak-ng voice or language (``'en-us'``, ``'en'``, ``'de'``...).
    rate : int
        Speaking rate in words per minute (80-450).

    Returns
    -------
    utterance : Utterance
        Phones timed to the sample from espeak-ng's phoneme events, starting
        and ending with silence, with the waveform (mono float32) at
        espeak-ng's rate (22050 Hz). The same arguments give the same
        samples, byte for byte. Every vowel's stress is known: 1 or 2 where
        espeak-ng marks it, else 0 (see the module's notes on stress).

    Raises
    ------
    InputError
        For empty text, an unknown voice or a rate out of range.
    """
    _check_text(text)
    if not 80 <= int(rate) <= 450:
        raise InputError(f"rate={rate} words per minute is outside 80-450")
    request = json.dumps({"text": text, "voice": voice, "rate": int(rate)})
    run = subprocess.run([sys.executable, str(_WORKER)], input=request.encode(), capture_output=True)
    header, _, pcm = run.stdout.partition(b"\n")
    try:
        reply = json.loads(header)
    except ValueError:
        detail = run.stderr.decode("utf-8", "replace").strip().splitlines()
        raise MissingDependencyError(
            f"the espeak-ng worker failed (exit {run.returncode}): {detail[-1] if detail else 'no output'}"
        ) from None
    if "error" in reply:
        if reply["error"] == "voice":
            raise _no_voice(voice)
        raise InputError(f"{reply['message']}: {text!r}")
    if len(pcm) != reply["n_bytes"] or not pcm:
        raise InputError(f"espeak-ng produced no audio for {text!r}")
    sr = reply["sr"]
    audio = np.frombuffer(pcm, dtype=np.int16).astype(np.float32) / 32768.0
    source = f"espeak-ng voice {voice}"
    utterance = Utterance.from_segments(
        _events_to_segments([tuple(e) for e in reply["events"]], len(audio), sr, source),
        audio=audio, sr=sr, source=source,
    )
    return dataclasses.replace(utterance, words=spoken_words(text, utterance, voice=voice))


def spoken_words(text, utterance, *, voice="en-us"):
    """Return the words of `text` timed on an utterance espeak-ng spoke: its words laid on its phones.

    espeak-ng times phones, not words, so each word's phones (:func:`phonemize`)
    are matched in order against the spoken phones, silences skipped. None
    where the two disagree (espeak-ng joined words, "on the", or spelled a
    number out as several): no word times rather than wrong ones.
    """
    written = re.findall(r"[^\W_]+(?:'[^\W_]+)*", text.lower())
    try:
        said = phonemize(text, voice=voice)
    except InputError:
        return None
    if len(said) != len(written):
        return None
    # The counts can agree by chance (two words joined, a number spelt out as two): every written
    # word must be one word to espeak-ng on its own too.
    try:
        if any(len(phonemize(word, voice=voice)) != 1 for word in written):
            return None
    except InputError:
        return None
    spoken = [(k, p) for k, p in enumerate(utterance.phones) if p not in (SILENCE, PAUSE)]
    words, at = [], 0
    for word, phones in zip(written, said, strict=True):
        chunk = spoken[at:at + len(phones)]
        if [p for _, p in chunk] != phones:
            return None
        words.append((word, float(utterance.bounds[chunk[0][0]]), float(utterance.bounds[chunk[-1][0] + 1])))
        at += len(phones)
    return tuple(words) if at == len(spoken) else None


def _events_to_segments(events, n_samples, sr, source):
    """Turn (sample, ipa) phoneme events into (phone, start, end, stress) segments.

    An event's phone lasts until the next event. espeak-ng reports pauses as
    empty names; a name that holds several of our phones (``'ˈaɪɚ'``) is
    split, vowels taking twice a consonant's share. The stress mark in a
    name goes to its first vowel (see :func:`ipa_to_phones_with_stress`).
    """
    segments = []
    starts = [s for s, _ in events] + [n_samples]
    if not events or events[0][0] > 0:
        segments.append((SILENCE, 0.0, (events[0][0] if events else n_samples) / sr))
    for (start, name), end in zip(events, starts[1:], strict=True):
        end = min(max(end, start), n_samples)
        if end <= start:
            continue  # a word-boundary marker or a pause of no length
        phones = ipa_to_phones_with_stress(name, source=source)
        weights = np.array([2.0 if PHONES[p].kind == "vowel" else 1.0 for p, _ in phones])
        edges = start + (end - start) * np.concatenate([[0.0], np.cumsum(weights) / weights.sum()])
        for (phone, stress), a, b in zip(phones, edges[:-1], edges[1:], strict=True):
            segments.append((phone, a / sr, b / sr, stress))
    if segments[-1][0] in (PAUSE, SILENCE):
        segments[-1] = (SILENCE, segments[-1][1], segments[-1][2], None)
    else:
        # espeak-ng always ends with a pause event; guard anyway so the
        # utterance ends at rest.
        last_end = segments[-1][2]
        if last_end < n_samples / sr:
            segments.append((SILENCE, last_end, n_samples / sr))
    return segments


def phonemize(text, *, voice="en-us", stress=False):
    """Return espeak-ng's pronunciation of `text`, word by word, as our phones.

    Parameters
    ----------
    text : str
        One or more words.
    voice : str
        espeak-ng voice or language.
    stress : bool
        Return each phone with its stress (see the module's notes on
        stress): 0, 1 or 2 for vowels, None for consonants.

    Returns
    -------
    words : list of list of str, or list of list of (str, int or None)
        One list per word espeak-ng found: phone names, or ``(phone,
        stress)`` pairs when `stress` is true. espeak-ng's words need not be
        the text's: it joins some short words ("on the" is one) and spells
        out numbers.

    Examples
    --------
    >>> phonemize("banana", stress=True)
    [[('b', None), ('ah', 0), ('n', None), ('ae', 1), ('n', None), ('ax', 0)]]
    """
    _check_text(text)
    with _lock:
        espeak = _library()
        try:
            clauses = espeak.phonemize(text, voice)
        except EspeakError:
            raise _no_voice(voice) from None
    words = []
    source = f"espeak-ng phonemizer ({voice})"
    for clause in clauses:
        for word in clause.split():
            phones = [pair for ph in word.split("|") if ph for pair in ipa_to_phones_with_stress(ph, source=source)]
            phones = [(p, level) for p, level in phones if p != PAUSE]
            if phones:
                words.append(phones if stress else [p for p, _ in phones])
    return words
