"""The concatenate engine (issue 14): unit selection, alignment and blending of captured motion (thesis 5.4)."""

import numpy as np
import pytest
from click.testing import CliRunner

import imagehead
from imagehead.capture import read_capture
from imagehead.capture.corpus import CorpusEntry, MotionCorpus, add_to_corpus, load_corpus
from imagehead.cli import main
from imagehead.trajectory import TargetRules
from imagehead.trajectory.concatenate import join_weight, select_units

from .conftest import GRID

RAW = TargetRules(trim=False)


@pytest.fixture(scope="module")
def speaker(captured):
    out, result = captured
    assert result.exit_code == 0, result.output
    return imagehead.load_visemes(out)


@pytest.fixture(scope="module")
def corpus(speaker):
    model = imagehead.shape_model(speaker)
    return load_corpus(speaker.root / "motion", speaker, model), model


def entry(corpus, name):
    motion, _ = corpus
    return next(e for e in motion.entries if e.name == name)


def test_an_utterance_of_the_corpus_is_its_own_motion(speaker, corpus):
    """Same phones, same timing: one fragment, no joins, the captured trajectory itself at every frame."""
    phones = imagehead.read_timings(speaker.root / "motion" / "swwp2s.lab")
    track = imagehead.animate(phones, speaker, engine="concatenate", rules=RAW)
    assert track.info["units"] == [{"phones": " ".join(entry(corpus, "swwp2s").phones), "from": "swwp2s"}]
    assert track.info["captured"] == pytest.approx(1.0)
    own = entry(corpus, "swwp2s")
    at = np.searchsorted(own.times, track.times)
    assert np.allclose(own.times[at], track.times)
    np.testing.assert_allclose(track.params, own.params[at], atol=1e-6)


def test_a_join_is_as_smooth_as_the_motion_either_side(speaker, corpus):
    """'place white' from one clip, 'white with p two soon' from the other: the blend adds no jump."""
    first, second = entry(corpus, "pwij3p"), entry(corpus, "swwp2s")
    # pwij3p up to the end of 'white' (its 't'), then swwp2s from its 't' of 'white' on.
    a = first.phones.index("t")
    b = second.phones.index("t", second.phones.index("ay"))
    phones = list(first.phones[:a + 1]) + list(second.phones[b + 1:])
    durations = list(np.diff(first.bounds)[:a + 1]) + list(np.diff(second.bounds)[b + 1:])
    bounds = np.concatenate([[0.0], np.cumsum(durations)])
    utterance = imagehead.Utterance(phones=tuple(phones), bounds=bounds)
    track = imagehead.animate(utterance, speaker, engine="concatenate", rules=RAW)
    sources = [u["from"] for u in track.info["units"]]
    assert sources[0] == "pwij3p" and "swwp2s" in sources and track.info["captured"] == pytest.approx(1.0)
    steps = np.abs(np.diff(track.params, axis=0)).max(axis=1)
    own = max(np.abs(np.diff(e.params, axis=0)).max() for e in (first, second))
    assert steps.max() <= own


def test_phones_the_corpus_lacks_fall_back_to_dominance(speaker):
    utterance = imagehead.utterance_from_text("five fat vans")  # the GRID clips have no f or v
    track = imagehead.animate(utterance, speaker, engine="concatenate")
    assert {"f", "v"} <= set(track.info["fallback_phones"])
    assert 0.0 < track.info["captured"] < 1.0
    assert np.isfinite(track.params).all()
    note = track.notes()[-1]
    assert "from captured motion" in note and "the dominance engine fills them" in note


def fake_corpus(*utterances):
    entries = []
    for name, phones in utterances:
        n = len(phones)
        entries.append(CorpusEntry(name=name, phones=tuple(phones), bounds=np.linspace(0, 0.1 * n, n + 1),
                                   times=np.linspace(0, 0.1 * n, 4 * n), params=np.zeros((4 * n, 2))))
    return MotionCorpus(root=None, entries=tuple(entries))


def test_selection_takes_the_longest_unit_first():
    """Table 5.2: the longest phone sequence the corpus holds, then on from its last phone."""
    corpus = fake_corpus(("short", "b c".split()), ("long", "a b c d".split()), ("other", "d e".split()))
    target = "a b c d e".split()
    units = select_units(target, np.linspace(0, 0.5, 6), corpus)
    assert [(i, j, corpus.entries[s[0]].name) for i, j, s in units] == [(0, 3, "long"), (3, 4, "other")]
    # A phone nowhere in the corpus is a fallback unit of its own.
    units = select_units("b c x".split(), np.linspace(0, 0.3, 4), corpus)
    assert [(i, j, s is None) for i, j, s in units] == [(0, 1, False), (2, 2, True)]


def test_selection_prefers_the_closer_timing_then_the_closer_context():
    bounds = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    slow = CorpusEntry("slow", ("x", "b", "c", "y"), np.array([0.0, 0.1, 0.5, 0.9, 1.0]),
                       np.linspace(0, 1, 11), np.zeros((11, 1)))
    timed = CorpusEntry("timed", ("x", "b", "c", "y"), bounds, np.linspace(0, 0.4, 11), np.zeros((11, 1)))
    context = CorpusEntry("context", ("a", "b", "c", "d"), bounds, np.linspace(0, 0.4, 11), np.zeros((11, 1)))
    corpus = MotionCorpus(root=None, entries=(slow, context, timed))
    (unit,) = [u for u in select_units("a b c d".split(), bounds, corpus) if u[1] - u[0] == 3]
    assert corpus.entries[unit[2][0]].name == "context"  # the whole sequence
    units = select_units("z b c z".split(), bounds, corpus)
    middle = next(u for u in units if (u[0], u[1]) == (1, 2))
    assert corpus.entries[middle[2][0]].name in ("timed", "context")  # the slow one's timing is far off


def test_the_join_weight_is_eq_5_21():
    t = np.linspace(0.0, 1.0, 101)
    g = join_weight(t, 0.5, 0.1)
    assert g[t < 0.4].min() == 1.0 and g[t > 0.6].max() == 0.0
    assert np.all(np.diff(g) <= 0) and join_weight(0.5, 0.5, 0.1) == pytest.approx(0.5)


def test_the_corpus_grows_by_adding_an_utterance(speaker, tmp_path):
    folder = tmp_path / "corpus"
    source = speaker.root / "motion"
    add_to_corpus(folder, "one", read_capture(source / "swwp2s.csv"), imagehead.read_timings(source / "swwp2s.lab"))
    model = imagehead.shape_model(speaker)
    assert [e.name for e in load_corpus(folder, speaker, model).entries] == ["one"]
    add_to_corpus(folder, "two", read_capture(source / "pwij3p.csv"), imagehead.read_timings(source / "pwij3p.lab"))
    assert [e.name for e in load_corpus(folder, speaker, model).entries] == ["one", "two"]
    with pytest.raises(imagehead.InputError, match="already has"):
        add_to_corpus(folder, "one", read_capture(source / "swwp2s.csv"), imagehead.read_timings(source / "swwp2s.lab"))


def test_the_command_line_renders_from_a_corpus_and_refuses_a_set_without_one(speaker, tmp_path):
    out = tmp_path / "c.mp4"
    result = CliRunner().invoke(main, ["say", "place white with j two soon", "--visemes", str(speaker.root),
                                       "--engine", "concatenate", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "from captured motion" in result.output and out.stat().st_size > 0
    result = CliRunner().invoke(main, ["say", "hello", "--engine", "concatenate", "--corpus",
                                       str(speaker.root / "motion"), "-o", str(tmp_path / "d.json")])
    assert result.exit_code == 0, result.output  # another face driven by this speaker's motion
    result = CliRunner().invoke(main, ["say", "hello", "--engine", "concatenate", "-o", str(tmp_path / "e.json")])
    assert result.exit_code == 2 and "no motion/ folder" in result.output and "--corpus" in result.output
    assert not (tmp_path / "e.json").exists()


def test_a_sentence_of_corpus_words_is_made_of_whole_words(speaker):
    """Limited domain (table 6.2): every word is in the corpus, so units are whole words and phrases."""
    utterance = imagehead.utterance_from_text("place white with p two soon")
    assert [w for w, _, _ in utterance.words] == "place white with p two soon".split()
    track = imagehead.animate(utterance, speaker, engine="concatenate")
    assert track.info["domain"] == "words" and track.info["captured"] == pytest.approx(1.0)
    units = [u["phones"].split() for u in track.info["units"]]
    assert [w for unit in units for w in unit if w != "sil"] == "place white with p two soon".split()
    assert len(units) == 2  # "place white" from one clip, "with p two soon" from the other
    assert [u["from"] for u in track.info["units"]] == ["pwij3p", "swwp2s"]
    # A word outside the corpus: back to phone units.
    other = imagehead.animate(imagehead.utterance_from_text("place white with a box"), speaker, engine="concatenate")
    assert other.info["domain"] == "phones"


def test_utterances_know_their_words(tmp_path):
    from imagehead.capture.corpus import read_words, write_words

    spoken = imagehead.utterance_from_text("Bob bought a map.")
    assert [w for w, _, _ in spoken.words] == ["bob", "bought", "a", "map"]
    assert all(a in spoken.bounds and b in spoken.bounds for _, a, b in spoken.words)
    aligned = imagehead.utterance_from_audio(GRID / "swwp2s.wav", "set white with p two soon")
    assert [w for w, _, _ in aligned.words] == "set white with p two soon".split()
    starts = [a for _, a, _ in aligned.words]
    assert starts == sorted(starts) and all(a in aligned.bounds for a in starts)
    path = tmp_path / "x.words"
    write_words(aligned.words, path)
    assert read_words(path) == aligned.words
    path.write_text("0.1 0.2\n")
    with pytest.raises(imagehead.InputError, match=r"x.words:1: a words line is START END WORD"):
        read_words(path)
