import pytest
from hypothesis import given
from hypothesis import strategies as st

from imagehead import InputError
from imagehead.speech import PHONES, ipa_to_phones, is_silence, normalize_phone, phone_info


@pytest.mark.parametrize(("symbol", "expected"), [
    ("AH0", "ah"), ("ER1", "er"), ("iy2", "iy"), ("DH", "dh"),      # CMU with stress
    ("pau", "sil"), ("h#", "sil"), ("SIL", "sil"), ("sp", "sp"),     # Festival, TIMIT, HTK
    ("axr", "er"), ("hv", "hh"), ("en", "n"), ("ax", "ax"),          # Festival radio extras
])
def test_arpabet_symbols(symbol, expected):
    assert normalize_phone(symbol) == expected


def test_mrpa_reads_british_festival_vowels_differently_from_arpabet():
    # 'uh' is the vowel of 'hut' in mrpa but of 'hood' in ARPAbet.
    assert normalize_phone("uh", alphabet="mrpa") == "ah"
    assert normalize_phone("uh", alphabet="arpabet") == "uh"
    assert normalize_phone("@@", alphabet="mrpa") == "er"
    assert normalize_phone("#", alphabet="mrpa") == "sil"


def test_unknown_symbol_names_symbol_and_source():
    with pytest.raises(InputError, match=r"unknown phone symbol 'qq7'.*in take1\.lab, line 3"):
        normalize_phone("qq7", source="take1.lab, line 3")


@pytest.mark.parametrize(("ipa", "expected"), [
    ("ˈaɪ", ["ay"]), ("ˈɔːɹ", ["ao", "r"]), ("ɾ", ["dx"]), ("ɚ", ["er"]),
    ("ˈaɪɚ", ["ay", "er"]), ("tʃ", ["ch"]), ("ɡ", ["g"]), ("ˌyː", ["ue"]),
    ("ç", ["x"]), ("ɑ̃", ["aa"]), ("n̩", ["n"]), ("", ["sp"]), ("ts", ["ts"]),
])
def test_ipa(ipa, expected):
    assert ipa_to_phones(ipa) == expected


def test_unknown_ipa_names_the_character():
    with pytest.raises(InputError, match=r"unknown IPA segment '☃' \(U\+2603\).*espeak"):
        ipa_to_phones("a☃", source="espeak")


def test_every_phone_has_the_classes_of_its_kind():
    for phone in PHONES.values():
        assert phone.kind in {"vowel", "consonant", "silence"}
        if phone.kind == "vowel":
            assert phone.height and phone.backness and phone.rounded is not None
            assert phone.place is None
        elif phone.kind == "consonant":
            assert phone.place and phone.manner and phone.voiced is not None
            assert phone.height is None
    # The thesis's own examples (tables 2.3, 2.4).
    assert (phone_info("p").place, phone_info("p").manner) == ("bilabial", "stop")
    assert phone_info("m").manner == "nasal"
    assert phone_info("f").place == "labiodental"
    assert phone_info("ch").manner == "affricate"
    assert phone_info("uw").rounded and not phone_info("iy").rounded
    assert is_silence("sil") and is_silence("sp") and not is_silence("aa")


def test_phone_info_rejects_names_outside_the_set():
    with pytest.raises(InputError, match="'AH0' is not a phone of imagehead's set"):
        phone_info("AH0")


@given(st.text(max_size=6), st.sampled_from(["arpabet", "mrpa", "ipa"]))
def test_normalize_returns_a_phone_or_raises_input_error(symbol, alphabet):
    try:
        name = normalize_phone(symbol, alphabet=alphabet)
    except InputError:
        return
    assert name in PHONES


@given(st.text(max_size=10))
def test_ipa_returns_phones_or_raises_input_error(text):
    try:
        phones = ipa_to_phones(text)
    except InputError:
        return
    assert phones and all(p in PHONES for p in phones)
