"""Text to speech with Festival, the thesis's engine (thesis section 6, B.3.1).

Festival is a system program (Debian package ``festival``), not a Python
package, so we run it as a subprocess in batch mode with a small Scheme script
that synthesizes the text, saves the waveform and the Segment relation
(``utt.save.segs``), and prints the voice's phone set so the segment labels are
read in the right alphabet.
"""

import shutil
import subprocess
import tempfile
from pathlib import Path

from ..errors import InputError, MissingDependencyError
from .audio import load_audio
from .phoneset import SILENCE
from .timings import read_timings
from .utterance import Utterance

__all__ = ["synthesize", "available"]

# Festival phone sets and the alphabet their labels are read in.
_PHONESETS = {"radio": "arpabet", "cmu": "arpabet", "mrpa": "mrpa"}


def available():
    """Return whether the ``festival`` program is on the PATH."""
    return shutil.which("festival") is not None


def _scheme_string(text):
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def synthesize(text, *, voice=None, timeout=120):
    """Speak `text` with Festival and return the Utterance with its audio.

    Parameters
    ----------
    text : str
        What to say; at least one letter or digit.
    voice : str, optional
        A Festival voice name without the ``voice_`` prefix
        (``'kal_diphone'``); default: Festival's default voice.
    timeout : float
        Seconds to wait for Festival.

    Returns
    -------
    utterance : Utterance
        Phones from Festival's Segment relation, with the waveform at the
        voice's rate.

    Raises
    ------
    MissingDependencyError
        If Festival is not installed.
    InputError
        For empty text or an unknown voice.
    """
    if not isinstance(text, str) or not any(ch.isalnum() for ch in text):
        raise InputError(f"text {text!r} has nothing to speak: give at least one word")
    festival = shutil.which("festival")
    if festival is None:
        raise MissingDependencyError(
            "--tts festival needs the festival program: install the Debian/Ubuntu package "
            "'festival' (apt-get install festival), or use the built-in --tts espeak"
        )
    with tempfile.TemporaryDirectory(prefix="imagehead-festival-") as workdir:
        wav, segs = Path(workdir, "speech.wav"), Path(workdir, "speech.segs")
        select = ""
        if voice is not None:
            if not voice.replace("_", "").isalnum():
                raise InputError(f"Festival voice name {voice!r} may hold only letters, digits and '_'")
            select = (f"(if (member_string '{voice} (voice.list)) (voice_{voice}) "
                      f"(begin (format t \"NOVOICE %l\\n\" (voice.list)) (exit 3)))\n")
        script = (
            select
            + f"(set! utt (Utterance Text {_scheme_string(text)}))\n"
            "(utt.synth utt)\n"
            f"(utt.save.wave utt {_scheme_string(str(wav))} 'riff)\n"
            f"(utt.save.segs utt {_scheme_string(str(segs))})\n"
            "(format t \"PHONESET %s\\n\" (Param.get 'PhoneSet))\n"
        )
        Path(workdir, "say.scm").write_text(script, encoding="utf-8")
        try:
            run = subprocess.run([festival, "-b", str(Path(workdir, "say.scm"))], capture_output=True,
                                 text=True, errors="replace", timeout=timeout)
        except subprocess.TimeoutExpired:
            raise InputError(f"Festival did not finish within {timeout} s for {text!r}") from None
        if "NOVOICE" in run.stdout:
            listed = run.stdout.split("NOVOICE", 1)[1].strip()
            raise InputError(f"Festival has no voice {voice!r}; installed voices: {listed}")
        if run.returncode != 0 or not wav.is_file() or not segs.is_file():
            detail = (run.stderr or run.stdout).strip().splitlines()
            raise InputError(f"Festival failed on {text!r}: {detail[-1] if detail else 'no output'}")
        phoneset = next((line.split()[1] for line in run.stdout.splitlines()
                         if line.startswith("PHONESET ") and len(line.split()) == 2), "radio")
        alphabet = _PHONESETS.get(phoneset)
        if alphabet is None:
            raise InputError(
                f"Festival's voice uses the phone set {phoneset!r}, which imagehead does not map; "
                f"supported: {', '.join(_PHONESETS)}"
            )
        audio, sr = load_audio(wav)
        timed = read_timings(segs, alphabet=alphabet)
    segments = list(timed)
    audio_end = audio.shape[0] / sr
    if segments[-1][2] < audio_end:
        segments.append((SILENCE, segments[-1][2], audio_end))  # merges with a final pau
    return Utterance.from_segments(segments, audio=audio, sr=sr, source=f"Festival ({phoneset} phones)")
