import difflib

import numpy as np
import pytest
import soundfile

from imagehead import InputError, utterance_from_audio, utterance_from_text
from imagehead.speech import audio as audio_io


def boundary_errors(reference, aligned):
    """Signed end-time differences of the phones both utterances agree on."""
    matcher = difflib.SequenceMatcher(a=reference.phones, b=aligned.phones, autojunk=False)
    errors = [reference.ends[block.a + k] - aligned.ends[block.b + k]
              for block in matcher.get_matching_blocks() for k in range(block.size)]
    return np.array(errors[:-1])  # the last match is the final silence's end, the file's end


@pytest.mark.parametrize("text", [
    "the time is now quarter to ten",
    "she sells sea shells by the sea shore",
    "a quick brown fox jumps over the lazy dog",
])
def test_alignment_recovers_espeaks_own_phone_times(text):
    spoken = utterance_from_text(text)
    aligned = utterance_from_audio(spoken.audio, text, sr=spoken.sr)
    errors = np.abs(boundary_errors(spoken, aligned))
    assert len(errors) >= 0.7 * len(spoken.phones)  # the two agree on most phones
    assert np.mean(errors < 0.030) > 0.7, errors.round(3)
    assert np.median(errors) < 0.020
    assert aligned.audio is spoken.audio or np.array_equal(aligned.audio, spoken.audio)


def test_any_rate_and_channel_layout(tmp_path, spoken):
    stereo = np.stack([spoken.audio, 0.5 * spoken.audio], axis=1)
    stereo = audio_io.resample(stereo, spoken.sr, 44100)
    path = tmp_path / "stereo.flac"
    soundfile.write(path, stereo, 44100)
    aligned = utterance_from_audio(path, "the time is now quarter to ten")
    assert aligned.sr == 44100 and aligned.audio.shape[1] == 2  # the original, not the aligner's copy
    mono = utterance_from_audio(spoken.audio, "the time is now quarter to ten", sr=spoken.sr)
    assert aligned.phones == mono.phones
    assert np.max(np.abs(aligned.bounds[:-1] - mono.bounds[:-1])) <= 0.021


def test_audio_that_soundfile_cannot_read_goes_through_ffmpeg(tmp_path, spoken):
    import subprocess

    import imageio_ffmpeg

    wav, m4a = tmp_path / "s.wav", tmp_path / "s.m4a"
    soundfile.write(wav, spoken.audio, spoken.sr)
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-i", str(wav),
                    "-c:a", "aac", str(m4a)], check=True)
    samples, sr = audio_io.load_audio(m4a)
    assert sr == spoken.sr and abs(samples.shape[0] - spoken.audio.shape[0]) < 0.1 * sr
    aligned = utterance_from_audio(m4a, "the time is now quarter to ten")
    assert "ay" in aligned.phones


def test_words_missing_from_the_dictionary_align():
    text = "the zzyzx imagehead flurbed"
    spoken = utterance_from_text(text)
    aligned = utterance_from_audio(spoken.audio, text, sr=spoken.sr)
    speech = [p for p in aligned.phones if p not in ("sil", "sp")]
    assert speech[:3] == ["dh", "ah", "z"] and len(speech) >= 15


def test_real_recording_from_grid(grid_dir):
    u = utterance_from_audio(grid_dir / "swwp2s.wav", "Set white with P two soon.")
    assert u.phones[0] == "sil" and u.phones[-1] == "sil"
    # Against the corpus's own word alignment (units of 1/25000 s): speech
    # from 0.49 s ("set") to 2.21 s (end of "soon").
    words = [line.split() for line in (grid_dir / "swwp2s.align").read_text().splitlines()]
    onset, offset = int(words[1][0]) / 25000, int(words[-1][0]) / 25000
    assert abs(u.ends[0] - onset) < 0.1
    assert abs(u.starts[-1] - offset) < 0.1
    assert u.phones[1:4] == ("s", "eh", "t")


def test_silent_audio(tmp_path):
    path = tmp_path / "silence.wav"
    soundfile.write(path, np.zeros(16000, np.float32), 16000)
    with pytest.raises(InputError, match="is silent"):
        utterance_from_audio(path, "hello")


@pytest.mark.parametrize("content", [b"", b"RIFF\x00\x00\x00\x00WAVEfmt garbage", b"hello, I am text\n" * 50,
                                     bytes(range(256)) * 40])
def test_files_that_are_not_audio(tmp_path, content):
    path = tmp_path / "speech.wav"
    path.write_bytes(content)
    with pytest.raises(InputError, match="speech.wav"):
        utterance_from_audio(path, "hello")


def test_missing_audio_file(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        utterance_from_audio(tmp_path / "nope.wav", "hello")


def test_transcript_that_cannot_align(spoken):
    short = spoken.audio[: spoken.sr // 4]
    with pytest.raises(InputError, match="cannot align the transcript"):
        utterance_from_audio(short, "the time is now quarter to ten and many more words after that",
                             sr=spoken.sr)


@pytest.mark.parametrize("text", ["", "?!", "  ,  "])
def test_transcript_without_words(spoken, text):
    with pytest.raises(InputError, match="no words"):
        utterance_from_audio(spoken.audio, text, sr=spoken.sr)


def test_array_audio_needs_its_rate(spoken):
    with pytest.raises(InputError, match="sample rate"):
        utterance_from_audio(spoken.audio, "hello")
