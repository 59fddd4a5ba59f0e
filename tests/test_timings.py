import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from imagehead import InputError, Utterance, read_timings, write_timings
from imagehead.speech import PHONES

from .conftest import DATA

SUFFIXES = [".segs", ".lab", ".TextGrid", ".csv", ".json"]


def quantized(utterance, suffix):
    """The utterance as a format with limited time resolution must store it."""
    if suffix != ".lab":
        return utterance
    return Utterance(utterance.phones, np.round(utterance.bounds * 1e7) * 1e-7)


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_round_trip_of_synthesized_speech(tmp_path, spoken, suffix):
    path = tmp_path / f"t{suffix}"
    write_timings(spoken, path)
    back = read_timings(path)
    expected = quantized(spoken, suffix)
    assert back.phones == expected.phones
    assert np.array_equal(back.bounds, expected.bounds)
    # ... and a second trip changes nothing at all.
    write_timings(back, tmp_path / f"again{suffix}")
    assert read_timings(tmp_path / f"again{suffix}") == back


phone_names = st.sampled_from(sorted(PHONES))
durations = st.floats(min_value=1e-3, max_value=5.0, allow_nan=False)


@st.composite
def utterances(draw):
    names = draw(st.lists(phone_names, min_size=1, max_size=30))
    # Adjacent silences merge when read, so keep the drawn ones apart.
    names = [n for i, n in enumerate(names) if i == 0 or not (n in ("sil", "sp") and names[i - 1] in ("sil", "sp"))]
    if names[0] == "sp":
        names[0] = "sil"
    steps = draw(st.lists(durations, min_size=len(names), max_size=len(names)))
    start = draw(st.floats(min_value=0.0, max_value=10.0))
    bounds = start + np.concatenate([[0.0], np.cumsum(steps)])
    if start > 0 and names[0] in ("sil", "sp"):
        bounds[0] = 0.0  # a leading gap reads as silence and would merge
    return Utterance(tuple(names), bounds)


@pytest.mark.parametrize("suffix", SUFFIXES)
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(utterance=utterances())
def test_round_trip_property(tmp_path, suffix, utterance):
    path = tmp_path / f"p{suffix}"
    write_timings(utterance, path)
    back = read_timings(path)
    expected = quantized(utterance, suffix)
    if len(back) == len(expected) + 1:
        # A phone starting after 0 is preceded by silence when read back.
        assert expected.bounds[0] > 0
        assert back.phones[0] == "sil" and back.phones[1:] == expected.phones
        assert np.array_equal(back.bounds[1:], expected.bounds)
        return
    assert back.phones == expected.phones
    assert np.allclose(back.bounds, expected.bounds, atol=1e-7 if suffix == ".lab" else 0, rtol=0)


def test_festival_segs_as_festival_writes_them():
    u = read_timings(DATA / "festival_time.segs")
    assert u.phones[:4] == ("sil", "dh", "ax", "t")
    assert u.bounds[1] == pytest.approx(0.22) and u.bounds[2] == pytest.approx(0.2569)


def test_hts_full_context_labels_give_the_centre_phone():
    u = read_timings(DATA / "hts_fullcontext.lab")
    assert u.phones == ("sil", "hh", "ax", "l", "ow", "sil")
    assert u.bounds[1] == pytest.approx(0.205) and u.bounds[-1] == pytest.approx(0.8)


def test_lab_in_seconds_as_audacity_writes_it(tmp_path):
    path = tmp_path / "a.lab"
    path.write_text("0.000000\t0.150000\tsil\n0.150000\t0.300000\tm\n0.300000\t0.420000\taa\n")
    u = read_timings(path)
    assert u.phones == ("sil", "m", "aa") and u.bounds[-1] == pytest.approx(0.42)


def test_textgrid_picks_the_phone_tier_and_reads_gaps_as_silence():
    u = read_timings(DATA / "mfa_two_tiers.TextGrid")
    assert u.phones == ("sil", "m", "ey", "b", "iy")
    assert u.bounds[1] == pytest.approx(0.25) and u.bounds[-1] == pytest.approx(0.9)


def test_textgrid_tier_by_name_and_unknown_tier():
    assert read_timings(DATA / "short_form.TextGrid", tier="segs").phones == ("sil", "aa", "sil")
    with pytest.raises(InputError, match=r"no interval tier named 'nope'; tiers: 'words', 'phones'"):
        read_timings(DATA / "mfa_two_tiers.TextGrid", tier="nope")


def test_textgrid_with_several_tiers_none_named_for_phones(tmp_path):
    text = (DATA / "mfa_two_tiers.TextGrid").read_text().replace('"phones"', '"segs"')
    path = tmp_path / "ambiguous.TextGrid"
    path.write_text(text)
    with pytest.raises(InputError, match="cannot tell which tier.*--tier"):
        read_timings(path)


def test_textgrid_in_utf16_as_praat_saves_non_ascii(tmp_path):
    text = (DATA / "mfa_two_tiers.TextGrid").read_text().replace('"maybe"', '"mäybe"')
    path = tmp_path / "utf16.TextGrid"
    path.write_bytes(text.encode("utf-16"))
    assert read_timings(path).phones == ("sil", "m", "ey", "b", "iy")


def test_mrpa_alphabet(tmp_path):
    path = tmp_path / "british.segs"
    path.write_text("#\n0.1 100 #\n0.2 100 h\n0.3 100 uh\n0.4 100 t\n0.5 100 #\n")
    assert read_timings(path, alphabet="mrpa").phones == ("sil", "hh", "ah", "t", "sil")


def test_festival_alphabet_writes_pau(tmp_path, spoken):
    path = tmp_path / "f.segs"
    write_timings(spoken, path, alphabet="festival")
    assert "pau" in path.read_text() and " sil" not in path.read_text()


@pytest.mark.parametrize(("name", "content", "message"), [
    ("overlap.lab", "0 5000000 sil\n4000000 6000000 aa\n", r"segment 2 \('aa'\).*overlapping"),
    ("negative.csv", "phone,start,end\nsil,-0.5,0.1\n", "negative time"),
    ("unordered.json", '{"phones":[{"phone":"aa","start":0.5,"end":0.6},{"phone":"b","start":0.1,"end":0.2}]}',
     "out of order"),
    ("nan.csv", "phone,start,end\nsil,0,nan\n", "not a finite number"),
    ("inf.segs", "#\ninf 100 sil\n", "not a finite number"),
    ("zero.lab", "0 0 sil\n", "not after its start"),
    ("unknown.lab", "0 100000 sil\n100000 200000 zork\n", r"unknown phone symbol 'zork' in .*unknown.lab, line 2"),
    ("latin1.lab", b"0 100000 sil\n100000 200000 \xe9\n", r"not UTF-8 text \(bad byte 0xe9"),
    ("empty.json", "[]", "no phones found"),
    ("short.lab", "0 100000\n", "expected 'start end label'"),
    ("header.csv", "label,from,to\nsil,0,1\n", "must name columns phone,start,end"),
    ("bad.TextGrid", 'File type = "ooTextFile"\nObject class = "TextGrid"\nxmin = 0\nitem [1]:\n', "TextGrid"),
    ("text.json", '{"phones": [{"phone": 3, "start": 0, "end": 1}]}', "'phone' must be a string"),
    ("bool.json", '[{"phone": "aa", "start": true, "end": 1}]', "'start' must be a finite number"),
])
def test_malformed_files(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(InputError, match=message):
        read_timings(path)


def test_missing_file_and_unknown_suffix(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        read_timings(tmp_path / "nope.lab")
    with pytest.raises(InputError, match=r"suffix must be one of \.segs, \.lab, \.TextGrid, \.csv, \.json"):
        read_timings(tmp_path / "phones.txt")
    with pytest.raises(InputError, match="--tier only applies to TextGrid"):
        read_timings(DATA / "hts_fullcontext.lab", tier="phones")


@pytest.mark.parametrize("suffix", SUFFIXES)
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.one_of(st.binary(max_size=300), st.text(max_size=300).map(str.encode)))
def test_arbitrary_bytes_give_an_utterance_or_input_error(tmp_path, suffix, data):
    path = tmp_path / f"fuzz{suffix}"
    path.write_bytes(data)
    try:
        u = read_timings(path)
    except InputError:
        return
    assert isinstance(u, Utterance)


line = st.tuples(st.sampled_from(["0", "1", "-1", "2.5", "1e9", "nan", "inf", "x", "10000000", ""]),
                 st.sampled_from(["0", "5", "2.5", "-3", "1e400", "nan", "12e-1", "100000"]),
                 st.sampled_from(["sil", "aa", "AH0", "pau", "", "x^y-b+z=q", "zork", "sp", "#"]))


@pytest.mark.parametrize("fmt", ["lab", "csv", "segs", "json", "TextGrid"])
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=st.lists(line, max_size=8))
def test_near_valid_files_give_an_utterance_or_input_error(tmp_path, fmt, rows):
    """Files that look right but carry bad numbers, labels or orders."""
    if fmt == "lab":
        text = "".join(f"{a} {b} {c}\n" for a, b, c in rows)
    elif fmt == "csv":
        text = "phone,start,end\n" + "".join(f"{c},{a},{b}\n" for a, b, c in rows)
    elif fmt == "segs":
        text = "#\n" + "".join(f"{b} 100 {c}\n" for _, b, c in rows)
    elif fmt == "json":
        text = '{"phones": [' + ",".join(f'{{"phone": "{c}", "start": {a or 0}, "end": {b}}}'
                                         for a, b, c in rows) + "]}"
    else:
        intervals = "".join(f'intervals [{i}]:\nxmin = {a}\nxmax = {b}\ntext = "{c}"\n'
                            for i, (a, b, c) in enumerate(rows, start=1))
        text = ('File type = "ooTextFile"\nObject class = "TextGrid"\nxmin = 0\nxmax = 9\ntiers? <exists>\n'
                f'size = 1\nitem []:\nitem [1]:\nclass = "IntervalTier"\nname = "phones"\nxmin = 0\nxmax = 9\n'
                f"intervals: size = {len(rows)}\n{intervals}")
    path = tmp_path / f"near.{fmt}"
    path.write_text(text)
    try:
        u = read_timings(path)
    except InputError:
        return
    assert np.all(np.diff(u.bounds) > 0)
