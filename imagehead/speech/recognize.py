"""Recorded speech without a transcript: recognise the words, then align them.

pocketsphinx's wheel bundles a US English acoustic model, the CMU
dictionary, a general English trigram language model and a phone language
model, so recognition, like alignment, runs offline with nothing but pip.

Three passes over the recording:

1. Word recognition with the language model gives the words, their times
   and each word's posterior probability in the recogniser's lattice
   (pocketsphinx's confidence measure).
2. Where the recogniser is unsure (words below ``min_confidence``), or
   found no word in a stretch the audio's energy marks as speech, the
   words are not trusted: a phone loop (pocketsphinx's allphone search with
   the bundled phone language model) gives the phones heard there instead,
   from the sound alone rather than from the language model's guess. The
   threshold is low (see :data:`MIN_CONFIDENCE`): the words the lattice
   barely supports go, the others stay.
3. The recognised words and those phone stretches (each a pseudo-word
   spelled by its phones) are force-aligned together by
   :func:`~imagehead.speech.align.align_words`, exactly as a transcript
   is, so every phone has the aligner's timing.

What is lost without a transcript: the recogniser gets words wrong (about
half of them on the embedded TTS's synthetic speech, more on unusual
grammar such as the GRID corpus's "set white with p two soon"), and a
wrong word may move, add or drop a closure; stress is unknown in the phone
stretches. A transcript (:func:`~imagehead.speech.align.align`) is the
accurate path.

Recognition is English only: the bundled models are US English, and
another language's speech is recognised as English words.
"""

import re
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, MissingDependencyError
from .align import ALIGNER_SR, align_words, aligner_pcm, check_audio
from .audio import SPEECH_FRAME_S, load_audio, speech_frames, to_mono

__all__ = ["Recognition", "recognize", "recognize_file", "check_language", "MIN_CONFIDENCE", "MIN_GAP_S"]

MIN_CONFIDENCE = 0.01
"""Least posterior probability of a recognised word for it to be kept; below,
its stretch is animated from the phone loop instead.

Low, because the posterior tells right words from wrong ones poorly (on 20
sentences of the embedded TTS, a right word outranks a wrong one 53 % of
the time), and a wrong word's phones still match the sound better than the
phone loop's do (viseme of each 10 ms of speech right: 61 % with every
word kept, 61 % at 0.01, 59 % at 0.1, 55 % with phones everywhere).
"""

MIN_GAP_S = 0.1
"""Shortest stretch of speech energy with no recognised word that the phone loop fills."""

_FRAME_S = 0.01  # pocketsphinx's frame length
_PHONE_LM = "en-us/en-us-phone.lm.bin"
_PHONE_LW = 2.0
# Speech is heard as phones almost throughout (measured: 83-99 % of the
# speech-energy frames of TTS sentences and the GRID clips); noise bursts
# as silence (0 %).
_MIN_HEARD = 0.5
# Segments that are not words: sentence markers, silence, the noise dictionary's
# fillers ([NOISE], [SPEECH]) and their phones (+NSN+, +SPN+).
_NOT_A_WORD = re.compile(r"^(<.*>|\[.*\]|\+.*\+|SIL)$")


@dataclass(frozen=True)
class Recognition:
    """What the recogniser heard in a recording, and the utterance made from it.

    Attributes
    ----------
    utterance : Utterance
        Phones timed by the aligner, carrying the original audio (as
        :func:`~imagehead.speech.align.align` returns them).
    text : str
        Every word the recogniser found, in order, as a transcript would
        spell it (including the ones it was unsure of).
    words : tuple of (str, float, float, float)
        ``(word, start, end, confidence)`` for each recognised word, times
        in seconds; confidence is the word's posterior probability.
    phone_stretches : tuple of (float, float, str)
        ``(start, end, phones)`` for each stretch animated from the phone
        loop instead of words, with the CMU phones heard there
        (``'P L EY S'``).
    min_confidence : float
        The threshold the words were held to.
    """

    utterance: object
    text: str
    words: tuple
    phone_stretches: tuple
    min_confidence: float

    def marked_text(self):
        """Return the recognised words with the stretches heard as phones in brackets.

        ``'the cup [the map bob] will bring'``: the bracketed words were
        unsure, and the phones heard there were animated instead; ``[...]``
        marks speech in which no word was recognised.
        """
        def stretch_of(time):
            return next((k for k, (start, end, _) in enumerate(self.phone_stretches) if start <= time < end), None)

        tokens = [(start, stretch_of(start), word) for word, start, _, _ in self.words]
        held = {k for _, k, _ in tokens}
        tokens += [(start, k, None) for k, (start, _, _) in enumerate(self.phone_stretches) if k not in held]
        out, previous = [], None
        for _, k, word in sorted(tokens, key=lambda token: token[0]):
            if k is None:
                out.append(word)
            elif word is None:
                out.append("[...]")
            elif k == previous:
                out[-1] = f"{out[-1][:-1]} {word}]"
            else:
                out.append(f"[{word}]")
            previous = k
        return " ".join(out)

    def note(self):
        """One line for the user: that no transcript was given, and what was recognised."""
        line = f"no transcript given: recognised {self.marked_text()!r} (pocketsphinx, US English"
        if self.phone_stretches:
            line += "; [unsure]: animated from the phones heard there"
        return line + "); give the transcript (--text) for accurate phones"


def check_language(language):
    """Refuse a language other than English for recognition.

    Parameters
    ----------
    language : str or None
        A language or voice name ('en', 'en-us', 'en-gb-x-rp', 'en-us+m3',
        'english'); None means English.

    Raises
    ------
    InputError
        For any other language.
    """
    if language is None:
        return
    primary = re.split(r"[-_+]", str(language).strip().lower(), maxsplit=1)[0]
    if primary not in ("en", "eng", "english"):
        raise InputError(f"speech recognition is English-only (the bundled model is US English), not "
                         f"{language!r}: for other languages give the transcript with --text (text=)")


def _decoders():
    """Return a fresh word recogniser and phone loop, with the bundled models.

    Fresh for every recording: a decoder carries its noise and cepstral-mean
    estimates from one utterance to the next, so a reused one's words
    depend on what it heard before (measured: the same TTS sentence gave
    'soon' on a first pass, 'then' on a second).
    """
    try:
        from pocketsphinx import Decoder, get_model_path
    except ImportError as exc:
        raise MissingDependencyError(
            "speech recognition needs the 'pocketsphinx' package: pip install pocketsphinx"
        ) from exc
    words = Decoder(samprate=ALIGNER_SR, hmm=get_model_path("en-us/en-us"), lm=get_model_path("en-us/en-us.lm.bin"),
                    dict=get_model_path("en-us/cmudict-en-us.dict"), loglevel="FATAL")
    # The phone loop weighs its language model at 2, not the word search's
    # 6.5: on 20 sentences of the embedded TTS it then finds 26 of 69
    # bilabials, 14 at 6.5 (33 at 1: not taken, to fit no synthetic voice).
    # It needs no dictionary (the same phones come out without one, and
    # loading it is most of the decoder's start-up).
    phones = Decoder(samprate=ALIGNER_SR, hmm=get_model_path("en-us/en-us"), lm=None, dict=None,
                     allphone=get_model_path(_PHONE_LM), lw=_PHONE_LW, loglevel="FATAL")
    return words, phones


def _decode(decoder, pcm):
    """Return ``(name, first frame, last frame, posterior)`` of each segment the decoder finds."""
    decoder.start_utt()
    decoder.process_raw(pcm, full_utt=True)
    decoder.end_utt()
    if decoder.hyp() is None:
        return []
    return [(s.word, s.start_frame, s.end_frame, min(float(s.prob), 1.0)) for s in decoder.seg()]


def _heard_share(phone_segments, speech):
    """Return the share of the speech-energy frames in which the phone loop hears a phone (not silence or noise)."""
    heard = np.zeros(speech.size, dtype=bool)
    for name, first, last, _ in phone_segments:
        if not _NOT_A_WORD.match(name):
            heard[int(first * _FRAME_S / SPEECH_FRAME_S):int((last + 1) * _FRAME_S / SPEECH_FRAME_S)] = True
    return float(heard[speech].mean())


def _gaps(spans, speech, min_gap_s):
    """Return ``(start, end)`` seconds of speech-energy runs, at least `min_gap_s` long, outside `spans`."""
    covered = np.zeros(speech.size, dtype=bool)
    centres = (np.arange(speech.size) + 0.5) * SPEECH_FRAME_S
    for start, end in spans:
        covered |= (centres >= start) & (centres < end)
    loose = np.concatenate([[False], speech & ~covered, [False]])
    edges = np.flatnonzero(np.diff(loose.astype(np.int8)))
    return [(float(a * SPEECH_FRAME_S), float(b * SPEECH_FRAME_S)) for a, b in zip(edges[::2], edges[1::2], strict=True)
            if (b - a) * SPEECH_FRAME_S >= min_gap_s]


def _phone_runs(phone_segments, start, end):
    """Return the phone loop's phones heard in ``[start, end)`` s, one list per run between its silences."""
    runs = [[]]
    for name, first, last, _ in phone_segments:
        if start <= (first + last + 1) * _FRAME_S / 2 < end:
            if _NOT_A_WORD.match(name):
                runs.append([])
            else:
                runs[-1].append(name)
    return [run for run in runs if run]


def _plan(found, speech, min_confidence):
    """Order what the aligner is given: ``(start, end, word)``, word None for a stretch to hear as phones.

    Each run of unsure words becomes one stretch, and so does each stretch
    of speech energy no word covers; sure words stay words.
    """
    items, run = [], []
    for word, start, end, prob in found:
        if prob < min_confidence:
            run.append((start, end))
            continue
        if run:
            items.append((run[0][0], run[-1][1], None))
            run = []
        items.append((start, end, word))
    if run:
        items.append((run[0][0], run[-1][1], None))
    items += [(start, end, None) for start, end in _gaps([item[:2] for item in items], speech, MIN_GAP_S)]
    return sorted(items, key=lambda item: item[0])


def recognize(audio, sr, *, language=None, source="audio", min_confidence=MIN_CONFIDENCE):
    """Recognise the words of English speech and return them with their aligned phones.

    Parameters
    ----------
    audio : (n_samples,) or (n_samples, n_channels) float ndarray
        The recording, any rate and channel layout (mixed to mono and
        resampled to 16 kHz for the recogniser only).
    sr : int
        Its sample rate in Hz.
    language : str, optional
        The speech's language, if known: anything but English is refused
        (see :func:`check_language`).
    source : str
        Name for messages.
    min_confidence : float
        Words below this posterior probability are replaced by the phone
        loop's phones (0: keep every word; above 1: phones everywhere).

    Returns
    -------
    Recognition
        The words, the phone-loop stretches, and the utterance.

    Raises
    ------
    InputError
        For a language other than English, silent audio, or audio that is
        not speech: nothing stands out of its noise floor (steady noise or
        a tone), or the phone loop hears phones in less than half of what
        does (bursts of noise), or nothing is recognised. A tone or music
        with pauses can still be heard as words: the recogniser knows no
        sound but speech.
    """
    check_language(language)
    audio = check_audio(audio, source=source)
    mono = to_mono(audio)
    speech = speech_frames(mono, sr)
    nothing = InputError(f"no speech found in {source}: is it a recording of speech? (noise and music cannot be "
                         "recognised)")
    if not speech.any():
        raise nothing
    pcm = aligner_pcm(mono, sr)
    word_decoder, phone_decoder = _decoders()
    phone_segments = _decode(phone_decoder, pcm)
    if _heard_share(phone_segments, speech) < _MIN_HEARD:
        raise nothing
    found = [(re.sub(r"\(\d+\)$", "", name), first * _FRAME_S, (last + 1) * _FRAME_S, prob)  # 'the(2)': a variant
             for name, first, last, prob in _decode(word_decoder, pcm) if not _NOT_A_WORD.match(name)]
    words, pronunciations, stretches = [], {}, []
    for start, end, word in _plan(found, speech, min_confidence):
        if word is not None:
            words.append(word)
            continue
        runs = _phone_runs(phone_segments, start, end)
        for phones in runs:
            name = "__" + "_".join(phones).lower()  # no dictionary word starts with '__'
            pronunciations[name] = phones
            words.append(name)
        if runs:
            stretches.append((round(start, 2), round(end, 2), " ".join(" ".join(run) for run in runs)))
    if not words:
        raise nothing
    text = " ".join(word for word, *_ in found)
    try:
        utterance = align_words(audio, sr, words, pronunciations=pronunciations, source=source, force=True)
    except InputError:
        raise InputError(f"cannot align what was recognised in {source} ({text!r}): is it speech? Give the "
                         "transcript with --text (text=)") from None
    return Recognition(utterance=utterance, text=text,
                       words=tuple((word, round(a, 2), round(b, 2), prob) for word, a, b, prob in found),
                       phone_stretches=tuple(stretches), min_confidence=min_confidence)


def recognize_file(path, *, language=None, min_confidence=MIN_CONFIDENCE):
    """Recognise the speech in an audio file; see :func:`recognize`."""
    audio, sr = load_audio(path)
    return recognize(audio, sr, language=language, source=repr(str(path)), min_confidence=min_confidence)
