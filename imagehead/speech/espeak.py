"""Text to speech with espeak-ng, embedded through its C API.

The `espeakng-loader` wheel ships ``libespeak-ng`` and its data, so this path
needs nothing but pip. We call the library through ctypes in synchronous mode
with phoneme events switched on: one ``espeak_Synth`` call hands back the whole
waveform and, in the same callback, an event at the first sample of every
phoneme. That gives phone times to the sample, with no second pass.

The C library keeps global state (one voice, one callback), so every call into
it holds a module lock.
"""

import ctypes
import threading

import numpy as np

from ..errors import InputError, MissingDependencyError
from .phoneset import PAUSE, PHONES, SILENCE, ipa_to_phones
from .utterance import Utterance

__all__ = ["synthesize", "phonemize", "list_voices"]

# speak_lib.h
_AUDIO_OUTPUT_SYNCHRONOUS = 2
_INITIALIZE_PHONEME_EVENTS = 0x0001
_INITIALIZE_PHONEME_IPA = 0x0002
_POS_CHARACTER = 1
_CHARS_UTF8 = 1
_PHONEMES_IPA = 0x02
_EVENT_LIST_TERMINATED = 0
_EVENT_PHONEME = 7
_RATE = 1


class _EventId(ctypes.Union):
    _fields_ = [("number", ctypes.c_int), ("name", ctypes.c_char_p),
                ("string", ctypes.c_char * 8)]


class _Event(ctypes.Structure):
    _fields_ = [("type", ctypes.c_int), ("unique_identifier", ctypes.c_uint),
                ("text_position", ctypes.c_int), ("length", ctypes.c_int),
                ("audio_position", ctypes.c_int), ("sample", ctypes.c_int),
                ("user_data", ctypes.c_void_p), ("id", _EventId)]


class _VoiceInfo(ctypes.Structure):
    _fields_ = [("name", ctypes.c_char_p), ("languages", ctypes.c_char_p),
                ("identifier", ctypes.c_char_p), ("gender", ctypes.c_ubyte),
                ("age", ctypes.c_ubyte), ("variant", ctypes.c_ubyte),
                ("xx1", ctypes.c_ubyte), ("score", ctypes.c_int),
                ("spare", ctypes.c_void_p)]


_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short),
                             ctypes.c_int, ctypes.POINTER(_Event))

_lock = threading.RLock()
_state = {}


def _library():
    """Load and initialise libespeak-ng once per process; return (lib, sr)."""
    if "lib" in _state:
        return _state["lib"], _state["sr"]
    try:
        import espeakng_loader
    except ImportError as exc:  # a dependency, so only a broken install gets here
        raise MissingDependencyError(
            "espeak-ng is unavailable: install the 'espeakng-loader' package"
        ) from exc
    lib = ctypes.CDLL(espeakng_loader.get_library_path())
    lib.espeak_Initialize.restype = ctypes.c_int
    lib.espeak_Initialize.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
    lib.espeak_SetSynthCallback.argtypes = [_CALLBACK]
    lib.espeak_SetVoiceByName.argtypes = [ctypes.c_char_p]
    lib.espeak_SetParameter.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int]
    lib.espeak_Synth.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_uint, ctypes.c_int,
                                 ctypes.c_uint, ctypes.c_uint, ctypes.c_void_p, ctypes.c_void_p]
    lib.espeak_TextToPhonemes.restype = ctypes.c_char_p
    lib.espeak_TextToPhonemes.argtypes = [ctypes.POINTER(ctypes.c_void_p), ctypes.c_int, ctypes.c_int]
    lib.espeak_ListVoices.restype = ctypes.POINTER(ctypes.POINTER(_VoiceInfo))
    lib.espeak_ListVoices.argtypes = [ctypes.c_void_p]
    sr = lib.espeak_Initialize(
        _AUDIO_OUTPUT_SYNCHRONOUS, 0, espeakng_loader.get_data_path().encode(),
        _INITIALIZE_PHONEME_EVENTS | _INITIALIZE_PHONEME_IPA,
    )
    if sr <= 0:
        raise MissingDependencyError(f"espeak-ng failed to initialise (returned {sr})")
    # The callback object must outlive every synthesis call.
    _state["sink"] = None
    _state["callback"] = _CALLBACK(_on_synth)
    lib.espeak_SetSynthCallback(_state["callback"])
    _state["lib"], _state["sr"] = lib, sr
    _state["voice"] = None
    return lib, sr


def _on_synth(wav, n_samples, events):
    sink = _state["sink"]
    if n_samples > 0:
        sink["chunks"].append(np.ctypeslib.as_array(wav, (n_samples,)).copy())
    i = 0
    while events[i].type != _EVENT_LIST_TERMINATED:
        event = events[i]
        if event.type == _EVENT_PHONEME:
            # IPA names longer than the 8-byte field arrive truncated; a
            # partial UTF-8 sequence at the end is dropped by 'ignore'.
            sink["events"].append((event.sample, bytes(event.id.string).decode("utf-8", "ignore")))
        i += 1
    return 0


def list_voices():
    """Return the voices espeak-ng knows.

    Returns
    -------
    voices : list of (str, str)
        ``(identifier, name)`` pairs; the identifier (``'gmw/en-US'``) or the
        language code (``'en-us'``) is what ``voice=`` accepts.
    """
    with _lock:
        lib, _ = _library()
        array = lib.espeak_ListVoices(None)
        voices = []
        i = 0
        while array[i]:
            info = array[i].contents
            voices.append((info.identifier.decode(), info.name.decode()))
            i += 1
    return voices


def _set_voice(lib, voice):
    if _state["voice"] == voice:
        return
    if lib.espeak_SetVoiceByName(voice.encode()) != 0:
        raise InputError(
            f"espeak-ng has no voice {voice!r}; try 'en-us', 'en', 'de', 'fr', 'es' "
            "(imagehead.speech.espeak.list_voices() lists them all)"
        )
    _state["voice"] = voice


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
        espeak-ng's rate (22050 Hz).

    Raises
    ------
    InputError
        For empty text, an unknown voice or a rate out of range.
    """
    _check_text(text)
    if not 80 <= int(rate) <= 450:
        raise InputError(f"rate={rate} words per minute is outside 80-450")
    source = f"espeak-ng voice {voice}"
    with _lock:
        lib, sr = _library()
        _set_voice(lib, voice)
        lib.espeak_SetParameter(_RATE, int(rate), 0)
        _state["sink"] = sink = {"chunks": [], "events": []}
        data = text.encode("utf-8") + b"\0"
        buffer = ctypes.create_string_buffer(data)
        status = lib.espeak_Synth(buffer, len(data), 0, _POS_CHARACTER, 0, _CHARS_UTF8, None, None)
        _state["sink"] = None
    if status != 0:
        raise InputError(f"espeak-ng could not synthesize {text!r} (error {status})")
    if not sink["chunks"]:
        raise InputError(f"espeak-ng produced no audio for {text!r}")
    audio = np.concatenate(sink["chunks"]).astype(np.float32) / 32768.0
    return Utterance.from_segments(
        _events_to_segments(sink["events"], len(audio), sr, source),
        audio=audio, sr=sr, source=source,
    )


def _events_to_segments(events, n_samples, sr, source):
    """Turn (sample, ipa) phoneme events into (phone, start, end) segments.

    An event's phone lasts until the next event. espeak-ng reports pauses as
    empty names; a name that holds several of our phones (``'ˈaɪɚ'``) is
    split, vowels taking twice a consonant's share.
    """
    segments = []
    starts = [s for s, _ in events] + [n_samples]
    if not events or events[0][0] > 0:
        segments.append((SILENCE, 0.0, (events[0][0] if events else n_samples) / sr))
    for (start, name), end in zip(events, starts[1:], strict=True):
        end = min(max(end, start), n_samples)
        if end <= start:
            continue  # a word-boundary marker or a pause of no length
        phones = ipa_to_phones(name, source=source)
        weights = np.array([2.0 if PHONES[p].kind == "vowel" else 1.0 for p in phones])
        edges = start + (end - start) * np.concatenate([[0.0], np.cumsum(weights) / weights.sum()])
        for phone, a, b in zip(phones, edges[:-1], edges[1:], strict=True):
            segments.append((phone, a / sr, b / sr))
    if segments[-1][0] in (PAUSE, SILENCE):
        segments[-1] = (SILENCE, segments[-1][1], segments[-1][2])
    else:
        # espeak-ng always ends with a pause event; guard anyway so the
        # utterance ends at rest.
        last_end = segments[-1][2]
        if last_end < n_samples / sr:
            segments.append((SILENCE, last_end, n_samples / sr))
    return segments


def phonemize(text, *, voice="en-us"):
    """Return espeak-ng's pronunciation of `text`, word by word, as our phones.

    Parameters
    ----------
    text : str
        One or more words.
    voice : str
        espeak-ng voice or language.

    Returns
    -------
    words : list of list of str
        One list of phone names per word espeak-ng found.
    """
    _check_text(text)
    with _lock:
        lib, _ = _library()
        _set_voice(lib, voice)
        buffer = ctypes.create_string_buffer(text.encode("utf-8"))
        pointer = ctypes.c_void_p(ctypes.addressof(buffer))
        clauses = []
        separator = ord("|") << 8  # bits 8-23: a character between phonemes
        while pointer.value:
            out = lib.espeak_TextToPhonemes(ctypes.byref(pointer), _CHARS_UTF8,
                                            _PHONEMES_IPA | separator)
            if out:
                clauses.append(out.decode("utf-8"))
    words = []
    source = f"espeak-ng phonemizer ({voice})"
    for clause in clauses:
        for word in clause.split():
            phones = [p for ph in word.split("|") if ph for p in ipa_to_phones(ph, source=source)]
            phones = [p for p in phones if p != PAUSE]
            if phones:
                words.append(phones)
    return words
