import numpy as np
import pytest

from imagehead import InputError, utterance_from_text
from imagehead.speech import espeak

from .conftest import SENTENCE


def test_sentence_is_timed_in_order_contiguous_and_covers_the_audio(spoken):
    u = spoken
    assert u.sr == 22050 and u.audio.ndim == 1
    audio_duration = u.audio.shape[0] / u.sr
    assert abs(u.bounds[-1] - audio_duration) < 0.05
    assert u.bounds[0] == 0.0
    assert np.all(np.diff(u.bounds) > 0)
    assert u.phones[0] == "sil" and u.phones[-1] == "sil"
    # The words are there, in order: "the time ... ten".
    assert u.phones[1:6] == ("dh", "ax", "t", "ay", "m")
    assert u.phones[-3:] == ("eh", "n", "sil")
    # The audio is speech: loud where the vowel of "time" is.
    i = u.phones.index("ay")
    vowel = u.audio[int(u.starts[i] * u.sr):int(u.ends[i] * u.sr)]
    assert np.sqrt(np.mean(vowel ** 2)) > 0.02


def test_synthesis_is_deterministic(spoken):
    again = utterance_from_text(SENTENCE)
    assert again == spoken
    assert again.audio.tobytes() == spoken.audio.tobytes()


def test_phone_starts_sit_on_the_audio():
    # Silence around a pause is quiet; the phones either side are not.
    u = utterance_from_text("hello, world")
    pause = u.phones.index("sp")
    quiet = u.audio[int(u.starts[pause] * u.sr) + 200:int(u.ends[pause] * u.sr) - 200]
    assert np.sqrt(np.mean(quiet ** 2)) < 0.01


def test_other_voices_and_languages():
    german = utterance_from_text("Guten Morgen, schöne Bücher", voice="de")
    assert "ue" in german.phones and "oe" in german.phones  # front rounded vowels
    assert "x" in german.phones  # ich-Laut
    fast = utterance_from_text(SENTENCE, rate=300)
    slow = utterance_from_text(SENTENCE, rate=100)
    assert fast.duration < slow.duration


@pytest.mark.parametrize("text", ["", "   ", "...!?", "—"])
def test_nothing_to_speak(text):
    with pytest.raises(InputError, match="nothing to speak"):
        utterance_from_text(text)


def test_unknown_voice():
    with pytest.raises(InputError, match="espeak-ng has no voice 'xx-nowhere'"):
        utterance_from_text("hello", voice="xx-nowhere")


def test_rate_out_of_range():
    with pytest.raises(InputError, match="rate=20"):
        utterance_from_text("hello", rate=20)


def test_phonemize_gives_pronunciations_for_any_word():
    words = espeak.phonemize("hello zzyzx")
    assert words[0] == ["hh", "ax", "l", "ow"]
    assert words[1][0] == "z" and len(words[1]) >= 5


def test_voices_are_listed():
    identifiers = [identifier for identifier, _ in espeak.list_voices()]
    assert len(identifiers) > 50
    assert any(identifier.lower().endswith("en-us") for identifier in identifiers)
