"""ctypes binding to libespeak-ng (from the espeakng-loader wheel).

Standalone on purpose: it imports nothing from imagehead, so that
:mod:`imagehead.speech.espeak` can run it as a fresh worker process for each
synthesis (``python _espeak_lib.py`` with a JSON request on stdin). espeak-ng
keeps synthesis state between calls inside one process (pitch flutter phase
and the like): the same text spoken twice in one process gives waveforms that
differ by a few samples per voiced phone, while the first synthesis in a fresh
process is byte-identical every time. Determinism is a promise of imagehead,
so every synthesis gets a fresh process (about 40 ms).

The worker writes one JSON line (rate, phoneme events) and then the waveform
as raw little-endian int16 on stdout.
"""

import ctypes
import json
import sys

# speak_lib.h
AUDIO_OUTPUT_SYNCHRONOUS = 2
INITIALIZE_PHONEME_EVENTS = 0x0001
INITIALIZE_PHONEME_IPA = 0x0002
POS_CHARACTER = 1
CHARS_UTF8 = 1
PHONEMES_IPA = 0x02
EVENT_LIST_TERMINATED = 0
EVENT_PHONEME = 7
PARAMETER_RATE = 1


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


class EspeakError(Exception):
    """A call into libespeak-ng failed; ``kind`` says how."""

    def __init__(self, kind, message):
        super().__init__(message)
        self.kind = kind


class Espeak:
    """One initialised libespeak-ng (the library is a process-wide singleton)."""

    def __init__(self):
        import espeakng_loader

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
        self.sr = lib.espeak_Initialize(
            AUDIO_OUTPUT_SYNCHRONOUS, 0, espeakng_loader.get_data_path().encode(),
            INITIALIZE_PHONEME_EVENTS | INITIALIZE_PHONEME_IPA,
        )
        if self.sr <= 0:
            raise EspeakError("init", f"espeak-ng failed to initialise (returned {self.sr})")
        self._lib = lib
        self._voice = None
        self._sink = None
        # The callback object must outlive every synthesis call.
        self._callback = _CALLBACK(self._on_synth)
        lib.espeak_SetSynthCallback(self._callback)

    def _on_synth(self, wav, n_samples, events):
        if n_samples > 0:
            self._sink["pcm"].append(ctypes.string_at(wav, 2 * n_samples))
        i = 0
        while events[i].type != EVENT_LIST_TERMINATED:
            event = events[i]
            if event.type == EVENT_PHONEME:
                # IPA names longer than the 8-byte field arrive truncated; a
                # partial UTF-8 sequence at the end is dropped by 'ignore'.
                name = bytes(event.id.string).split(b"\0", 1)[0].decode("utf-8", "ignore")
                self._sink["events"].append((event.sample, name))
            i += 1
        return 0

    def set_voice(self, voice):
        if self._voice != voice:
            if self._lib.espeak_SetVoiceByName(voice.encode()) != 0:
                raise EspeakError("voice", voice)
            self._voice = voice

    def synthesize(self, text, voice, rate):
        """Return (sr, pcm bytes, [(sample, ipa), ...]) for `text`."""
        self.set_voice(voice)
        self._lib.espeak_SetParameter(PARAMETER_RATE, int(rate), 0)
        self._sink = {"pcm": [], "events": []}
        data = text.encode("utf-8") + b"\0"
        buffer = ctypes.create_string_buffer(data)
        status = self._lib.espeak_Synth(buffer, len(data), 0, POS_CHARACTER, 0, CHARS_UTF8, None, None)
        sink, self._sink = self._sink, None
        if status != 0:
            raise EspeakError("synth", f"espeak-ng could not synthesize the text (error {status})")
        return self.sr, b"".join(sink["pcm"]), sink["events"]

    def phonemize(self, text, voice):
        """Return espeak-ng's IPA for `text`: clauses of words of '|'-separated phonemes."""
        self.set_voice(voice)
        buffer = ctypes.create_string_buffer(text.encode("utf-8"))
        pointer = ctypes.c_void_p(ctypes.addressof(buffer))
        separator = ord("|") << 8  # bits 8-23: a character put between phonemes
        clauses = []
        while pointer.value:
            out = self._lib.espeak_TextToPhonemes(ctypes.byref(pointer), CHARS_UTF8, PHONEMES_IPA | separator)
            if out:
                clauses.append(out.decode("utf-8"))
        return clauses

    def list_voices(self):
        """Return [(identifier, name), ...] of the installed voices."""
        array = self._lib.espeak_ListVoices(None)
        voices = []
        i = 0
        while array[i]:
            info = array[i].contents
            voices.append((info.identifier.decode(), info.name.decode()))
            i += 1
        return voices


def _worker():
    request = json.loads(sys.stdin.read())
    try:
        sr, pcm, events = Espeak().synthesize(request["text"], request["voice"], request["rate"])
    except EspeakError as exc:
        sys.stdout.write(json.dumps({"error": exc.kind, "message": str(exc)}) + "\n")
        return
    header = json.dumps({"sr": sr, "events": events, "n_bytes": len(pcm)})
    sys.stdout.buffer.write(header.encode() + b"\n" + pcm)


if __name__ == "__main__":
    _worker()
