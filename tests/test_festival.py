import numpy as np
import pytest

from imagehead import InputError, MissingDependencyError, utterance_from_text
from imagehead.cli import main

from .conftest import SENTENCE, needs_festival


@needs_festival
def test_festival_times_its_own_speech():
    u = utterance_from_text(SENTENCE, tts="festival")
    assert u.sr == 16000 and u.audio.ndim == 1
    assert u.phones[0] == "sil" and u.phones[-1] == "sil"
    assert u.phones[1:6] == ("dh", "ax", "t", "ay", "m")
    assert abs(u.bounds[-1] - u.audio.shape[0] / u.sr) < 0.05
    # Festival's segment times are in the audio: "ay" is voiced and loud.
    i = u.phones.index("ay")
    vowel = u.audio[int(u.starts[i] * u.sr):int(u.ends[i] * u.sr)]
    assert np.sqrt(np.mean(vowel ** 2)) > 0.02


@needs_festival
def test_festival_unknown_voice():
    with pytest.raises(InputError, match="Festival has no voice 'no_such_voice'; installed voices"):
        utterance_from_text("hello", tts="festival", voice="no_such_voice")


def test_missing_festival_names_the_package(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))  # an empty PATH: no festival
    with pytest.raises(MissingDependencyError, match="install the Debian/Ubuntu package 'festival'"):
        utterance_from_text("hello", tts="festival")


def test_missing_festival_on_the_command_line(monkeypatch, tmp_path, capsys):
    from click.testing import CliRunner

    monkeypatch.setenv("PATH", str(tmp_path))
    result = CliRunner().invoke(main, ["phones", "hello", "--tts", "festival", "-o", str(tmp_path / "h.json")])
    assert result.exit_code == 2
    assert "apt-get install festival" in result.output
    assert not (tmp_path / "h.json").exists()
