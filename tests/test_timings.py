import json
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from imagehead import InputError, Utterance, read_timings, write_timings
from imagehead.speech import MAX_DURATION_S, PHONES

from .conftest import DATA

SUFFIXES = [".segs", ".lab", ".TextGrid", ".csv", ".json"]


def quantized(utterance, suffix):
    """The utterance as the format stores it: seconds to 1 ns, .lab in 100 ns units.

    Each time is the double nearest the rounded decimal (what reading the
    decimal gives), computed independently of the writer: '%.9f' rounds
    correctly, and an integer count divided by 10**7 is correctly rounded.
    """
    if suffix == ".lab":
        bounds = [round(b * 10**7) / 10**7 for b in utterance.bounds.tolist()]
    else:
        bounds = [float(f"{b:.9f}") for b in utterance.bounds.tolist()]
    return Utterance(utterance.phones, bounds)


# A time as a file may hold it: digits with at most 9 decimals (1 ns), or an
# integer count of 100 ns for .lab; never 17-digit noise, exponents or -0.0.
TIME_TOKEN = re.compile(r"\d+(\.\d{1,9})?")


def time_tokens(text, suffix):
    """The time fields of a written timing file, as strings."""
    if suffix == ".json":
        return [str(v) for p in json.loads(text, parse_float=str, parse_int=str)["phones"]
                for v in (p["start"], p["end"])]
    if suffix == ".TextGrid":
        return re.findall(r"x(?:min|max) = (\S+)", text)
    if suffix == ".csv":
        return [f for row in text.splitlines()[1:] for f in row.split(",")[1:]]
    if suffix == ".segs":
        return [row.split()[0] for row in text.splitlines()[1:]]
    return [f for row in text.splitlines() for f in row.split()[:2]]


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
    assert all(TIME_TOKEN.fullmatch(t) for t in time_tokens(path.read_text(), suffix)), path.read_text()
    back = read_timings(path)
    # The file holds each time to its resolution, exactly (no drift beyond it).
    expected = quantized(utterance, suffix)
    if len(back) == len(expected) + 1:
        # A phone starting after 0 is preceded by silence when read back.
        assert expected.bounds[0] > 0
        assert back.phones[0] == "sil" and back.phones[1:] == expected.phones
        assert np.array_equal(back.bounds[1:], expected.bounds)
        return
    assert back.phones == expected.phones
    assert np.array_equal(back.bounds, expected.bounds)
    # Times already at the format's resolution come back unchanged.
    write_timings(back, tmp_path / f"again{suffix}")
    assert read_timings(tmp_path / f"again{suffix}") == back


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_times_are_written_as_the_shortest_exact_decimal(tmp_path, suffix):
    # 0.1 + 0.2 is 0.30000000000000004; 8000000 HTK units times 1e-7 is 0.7999999999999999.
    u = Utterance(("sil", "aa", "m", "sil"), [0.0, 0.1 + 0.2, 0.57, 8000000 * 1e-7, 1.25])
    path = tmp_path / f"n{suffix}"
    write_timings(u, path)
    text = path.read_text()
    assert "0000001" not in text and "9999999" not in text and "-0" not in text
    expected = ["0", "3000000", "5700000", "8000000", "12500000"] if suffix == ".lab" else \
        ["0.0", "0.3", "0.57", "0.8", "1.25"]
    tokens = time_tokens(text, suffix)
    assert set(tokens) == set(expected[1:] if suffix == ".segs" else expected)  # .segs has ends only
    assert read_timings(path).bounds.tolist() == [0.0, 0.3, 0.57, 0.8, 1.25]


def test_lab_units_read_as_the_nearest_second():
    # The file ends at 8000000 units, 0.8 s; reading must give that double, not
    # 8000000 * 1e-7 = 0.7999999999999999, which a writer would then print.
    assert read_timings(DATA / "hts_fullcontext.lab").bounds[-1] == 0.8


@pytest.mark.parametrize(("suffix", "bounds", "message"), [
    (".csv", [0.0, 0.1, 0.1 + 4e-10], r"phone 1 \('aa'.*shorter than the format's 1 ns resolution"),
    (".lab", [0.0, 0.1, 0.10000002], r"phone 1 \('aa'.*shorter than the format's 100 ns resolution"),
    (".json", [0.0, 1.0, MAX_DURATION_S + 1], "86400 s"),
])
def test_writer_refuses_what_the_file_cannot_hold(tmp_path, suffix, bounds, message):
    path = tmp_path / f"w{suffix}"
    with pytest.raises(InputError, match=message):
        write_timings(Utterance(("sil", "aa"), bounds), path)
    assert not path.exists()


ABSURD = {
    ".segs": "#\n0.5 100 sil\n{t} 100 aa\n",
    ".lab": "0 5000000 sil\n5000000 {t} aa\n",
    ".csv": "phone,start,end\nsil,0,0.5\naa,0.5,{t}\n",
    ".json": '{{"phones": [{{"phone": "sil", "start": 0, "end": 0.5}}, {{"phone": "aa", "start": 0.5, "end": {t}}}]}}',
    ".TextGrid": ('File type = "ooTextFile"\nObject class = "TextGrid"\nxmin = 0\nxmax = {t}\ntiers? <exists>\n'
                  'size = 1\nitem []:\nitem [1]:\nclass = "IntervalTier"\nname = "phones"\nxmin = 0\n'
                  'xmax = {t}\nintervals: size = 2\nintervals [1]:\nxmin = 0\nxmax = 0.5\ntext = "sil"\n'
                  'intervals [2]:\nxmin = 0.5\nxmax = {t}\ntext = "aa"\n'),
}
WHERE = {".segs": "line 3", ".lab": "line 2", ".csv": "line 3", ".json": "phone 2", ".TextGrid": "interval 2"}


@pytest.mark.parametrize("suffix", SUFFIXES)
@pytest.mark.parametrize("seconds", [1e12, 1e300, MAX_DURATION_S * 1.0001])
def test_absurd_times_are_refused_naming_file_line_and_value(tmp_path, suffix, seconds):
    assert MAX_DURATION_S == 24 * 3600
    value = str(round(seconds * 10**7)) if suffix == ".lab" else repr(seconds)
    path = tmp_path / f"absurd{suffix}"
    path.write_text(ABSURD[suffix].format(t=value))
    shown = f"{seconds:g}".replace("+", r"\+")
    with pytest.raises(InputError, match=rf"absurd{re.escape(suffix)}, {WHERE[suffix]}: end time {shown} s "
                                         r"is beyond 86400 s \(24 hours\).*in seconds"):
        read_timings(path)
    # Just inside the limit reads.
    path.write_text(ABSURD[suffix].format(t=str(86400 * 10**7) if suffix == ".lab" else "86400"))
    assert read_timings(path).bounds[-1] == MAX_DURATION_S


@pytest.mark.parametrize("suffix", SUFFIXES)
@pytest.mark.parametrize("value", ["inf", "nan", "1e400", "-inf"])
def test_times_that_are_not_finite_are_refused(tmp_path, suffix, value):
    if suffix == ".json":
        value = {"inf": "Infinity", "nan": "NaN", "-inf": "-Infinity"}.get(value, value)
    path = tmp_path / f"inf{suffix}"
    path.write_text(ABSURD[suffix].format(t=value))
    with pytest.raises(InputError, match=rf"inf{re.escape(suffix)}"):
        read_timings(path)


def test_an_absurd_time_is_refused_before_the_labels_are_read(tmp_path):
    path = tmp_path / "order.lab"
    path.write_text("0 5000000 zork\n5000000 10000000000000000000 aa\n")
    with pytest.raises(InputError, match="line 2: end time 1e\\+12 s"):
        read_timings(path)


@pytest.mark.parametrize(("content", "message"), [
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    ('{"phones": ' + "[" * 100_000 + "]" * 100_000 + "}", "nested too deeply"),
    ('{"phones": 5}', r"'phones' must be a list of phone objects, got a number \(5\)"),
    ('{"phones": "sil"}', "'phones' must be a list of phone objects, got a string"),
    ('{"phones": null}', "'phones' must be a list of phone objects, got null"),
    ("5", "the JSON must be a list of phone objects, got a number"),
    ('{"phone": "sil"}', "has no 'phones' field"),
    ('{"phones": [{"phone": "sil", "start": 0, "end": 1}, 5]}', r"phone 2 must be an object.*got a number \(5\)"),
    ('{"phones": [[0, 1, "sil"]]}', "phone 1 must be an object.*got a list"),
    ('{"phones": [{"phone": "sil", "start": 0}]}', "phone 1 has no 'end' field"),
    ('{"phones": [{"start": 0, "end": 1}]}', "phone 1 has no 'phone' field"),
    ('{"phones": [{"phone": "sil", "start": "0", "end": 1}]}', r"phone 1: 'start' must be a finite number.*\"0\""),
    ('{"phones": [{"phone": "sil", "start": 0, "end": {"s": 1}}]}', "phone 1: 'end' must be a finite number"),
    ('{"phones": [{"phone": ["sil"], "start": 0, "end": 1}]}', "phone 1: 'phone' must be a string, got a list"),
    ('{"phones": [{"phone": "sil", "start": 0, "end": 1' + "0" * 400 + "}]}", "'end' must be a finite number"),
])
def test_malformed_json_names_the_entry_and_the_field(tmp_path, content, message):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(InputError, match=message) as caught:
        read_timings(path)
    assert str(caught.value).startswith(str(path))
    assert "\n" not in str(caught.value)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5)
    | st.sampled_from(["sil", "aa", "phone", "start", "end", "phones"]),
    lambda children: st.lists(children, max_size=4)
    | st.dictionaries(st.sampled_from(["phone", "start", "end", "phones", "x"]), children, max_size=4),
    max_leaves=20,
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(value=json_values, depth=st.sampled_from([0, 0, 1, 3, 5000, 200_000]))
def test_any_json_gives_an_utterance_or_input_error(tmp_path, value, depth):
    path = tmp_path / "any.json"
    path.write_text("[" * depth + json.dumps(value) + "]" * depth)
    try:
        u = read_timings(path)
    except InputError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    assert isinstance(u, Utterance) and u.bounds[-1] <= MAX_DURATION_S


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
