import numpy as np
import pytest

from imagehead import InputError, Utterance


def test_bounds_tile_the_time_line():
    u = Utterance(("sil", "hh", "ay", "sil"), [0.0, 0.1, 0.2, 0.45, 0.6])
    assert np.array_equal(u.starts, [0.0, 0.1, 0.2, 0.45])
    assert np.array_equal(u.ends, [0.1, 0.2, 0.45, 0.6])
    assert np.allclose(u.centres, [0.05, 0.15, 0.325, 0.525])
    assert list(u)[2] == ("ay", 0.2, 0.45)
    assert u.duration == 0.6 and len(u) == 4
    with pytest.raises(ValueError):
        u.bounds[0] = 1.0  # read-only: the record cannot drift out of order


@pytest.mark.parametrize(("phones", "bounds", "message"), [
    ((), [0.0], "has no phones"),
    (("sil",), [0.0, 0.1, 0.2], r"bounds has shape \(3,\)"),
    (("sil", "AH0"), [0.0, 0.1, 0.2], "'AH0' is not a phone"),
    (("sil", "aa"), [0.0, np.nan, 0.2], "must be finite"),
    (("sil", "aa"), [-0.1, 0.1, 0.2], "non-negative"),
    (("sil", "aa"), [0.0, 0.3, 0.2], r"phone 1 \('aa'\).*positive duration"),
    (("sil", "aa"), [0.0, 0.1, 0.1], "positive duration"),
])
def test_malformed_utterances(phones, bounds, message):
    with pytest.raises(InputError, match=message):
        Utterance(phones, bounds)


def test_audio_needs_a_rate():
    with pytest.raises(InputError, match="positive sample rate"):
        Utterance(("sil",), [0.0, 1.0], audio=np.zeros(100))


def test_from_segments_fills_gaps_with_silence_and_merges_silences():
    u = Utterance.from_segments([("hh", 0.2, 0.3), ("ay", 0.3, 0.5), ("sp", 0.5, 0.6),
                                 ("sil", 0.6, 0.7), ("b", 0.9, 1.0)])
    assert u.phones == ("sil", "hh", "ay", "sil", "b")
    assert np.allclose(u.bounds, [0.0, 0.2, 0.3, 0.5, 0.9, 1.0])


@pytest.mark.parametrize(("segments", "message"), [
    ([("aa", 0.0, 0.5), ("b", 0.4, 0.6)], r"segment 2 \('b'\) starts at 0.4 s, before .*overlapping"),
    ([("aa", 0.5, 0.6), ("b", 0.0, 0.1)], "out of order"),
    ([("aa", -0.5, 0.6)], "negative time"),
    ([("aa", 0.0, float("nan"))], "not a number"),
    ([("aa", 0.2, 0.2)], "not after its start"),
    ([], "no phones"),
])
def test_from_segments_rejects_bad_times(segments, message):
    with pytest.raises(InputError, match=message):
        Utterance.from_segments(segments)


def test_equality_covers_phones_times_and_audio():
    a = Utterance(("sil", "aa"), [0, 1, 2], audio=np.ones(10), sr=5)
    assert a == Utterance(("sil", "aa"), [0, 1, 2], audio=np.ones(10), sr=5)
    assert a != Utterance(("sil", "aa"), [0, 1, 2])
    assert a != Utterance(("sil", "aa"), [0, 1, 2.5], audio=np.ones(10), sr=5)
