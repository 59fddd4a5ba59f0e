"""Praat TextGrid text files (long and short forms), read and written.

Written by hand rather than through praatio because praatio's reader rejects
times in exponent notation (``xmax = 1e-05``), which Praat itself and
praatio's own writer produce, and reports malformed files through a mix of
its own and built-in exceptions. Both text forms are one token stream that
differs only in the labels between values (``xmin =``, ``intervals [3]:``),
so we read the values alone: quoted strings, numbers and ``<exists>``
flags, in file order, as Praat's own reader does.
"""

import re

from ..errors import InputError

__all__ = ["parse_textgrid", "format_textgrid"]

_TOKEN = re.compile(
    r'"(?P<string>(?:[^"]|"")*)"'
    r"|(?P<flag><exists>|<absent>)"
    r"|(?P<number>[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)(?![\w.])"
    r"|(?P<skip>\[[^\]\n]*\]|![^\n]*|[A-Za-z_?][\w?]*|[=:\s]+)"
)


def _tokens(text, path):
    position = 0
    for match in _TOKEN.finditer(text):
        if match.start() != position:
            raise InputError(f"{path}: not a TextGrid text file (unexpected {text[position:match.start()][:20]!r})")
        position = match.end()
        if match.group("string") is not None:
            yield match.group("string").replace('""', '"')
        elif match.group("flag") is not None:
            yield match.group("flag")
        elif match.group("number") is not None:
            yield float(match.group("number"))
    if position != len(text):
        raise InputError(f"{path}: not a TextGrid text file (unexpected {text[position:position + 20]!r})")


class _Reader:
    def __init__(self, tokens, path):
        self._tokens, self._path = tokens, path

    def take(self, kind, what):
        try:
            token = next(self._tokens)
        except StopIteration:
            raise InputError(f"{self._path}: TextGrid ends early, while reading {what}") from None
        if not isinstance(token, kind) or (kind is str and token in ("<exists>", "<absent>")):
            raise InputError(f"{self._path}: TextGrid has {token!r} where {what} should be")
        return token

    def flag(self):
        token = self.take(object, "<exists> or <absent>")
        if token not in ("<exists>", "<absent>"):
            raise InputError(f"{self._path}: TextGrid has {token!r} where <exists> should be")
        return token == "<exists>"

    def count(self, what):
        value = self.take(float, what)
        if value < 0 or value != int(value) or value > 10_000_000:
            raise InputError(f"{self._path}: TextGrid {what} is {value!r}, not a count")
        return int(value)


def parse_textgrid(text, path):
    """Parse TextGrid text into ``[(name, class, [(start, end, label), ...]), ...]``.

    Point tiers (``TextTier``) come back with ``start == end``.

    Raises
    ------
    InputError
        If the text is not a TextGrid.
    """
    read = _Reader(_tokens(text, path), path)
    file_type = read.take(str, "the file type")
    if file_type not in ("ooTextFile", "ooTextFile short") or read.take(str, "the object class") != "TextGrid":
        raise InputError(f"{path}: not a Praat TextGrid (it must begin with File type = \"ooTextFile\", "
                         "Object class = \"TextGrid\")")
    read.take(float, "xmin")
    read.take(float, "xmax")
    tiers = []
    if not read.flag():
        return tiers
    for _ in range(read.count("the number of tiers")):
        kind = read.take(str, "a tier class")
        name = read.take(str, "a tier name")
        read.take(float, "the tier's xmin")
        read.take(float, "the tier's xmax")
        entries = []
        if kind == "IntervalTier":
            for _ in range(read.count(f"the number of intervals of tier {name!r}")):
                start = read.take(float, f"an interval start in tier {name!r}")
                end = read.take(float, f"an interval end in tier {name!r}")
                entries.append((start, end, read.take(str, f"an interval label in tier {name!r}")))
        elif kind == "TextTier":
            for _ in range(read.count(f"the number of points of tier {name!r}")):
                time = read.take(float, f"a point time in tier {name!r}")
                entries.append((time, time, read.take(str, f"a point label in tier {name!r}")))
        else:
            raise InputError(f"{path}: tier {name!r} has unknown class {kind!r}")
        tiers.append((name, kind, entries))
    return tiers


def _quote(text):
    return '"' + text.replace('"', '""') + '"'


def format_textgrid(tiers, xmin, xmax):
    """Format interval tiers ``[(name, [(start, end, label), ...]), ...]`` as a long-form TextGrid.

    Each tier's intervals must tile [xmin, xmax]. Times are given as the
    decimal strings to write (the caller picks their precision), or as
    floats, written with ``repr`` so that they read back exactly.
    """
    def number(value):
        return value if isinstance(value, str) else repr(float(value))

    lines = ['File type = "ooTextFile"', 'Object class = "TextGrid"', "",
             f"xmin = {number(xmin)}", f"xmax = {number(xmax)}", "tiers? <exists>",
             f"size = {len(tiers)}", "item []:"]
    for i, (name, intervals) in enumerate(tiers, start=1):
        lines += [f"    item [{i}]:", '        class = "IntervalTier"', f"        name = {_quote(name)}",
                  f"        xmin = {number(xmin)}", f"        xmax = {number(xmax)}",
                  f"        intervals: size = {len(intervals)}"]
        for j, (start, end, label) in enumerate(intervals, start=1):
            lines += [f"        intervals [{j}]:", f"            xmin = {number(start)}",
                      f"            xmax = {number(end)}", f"            text = {_quote(label)}"]
    return "\n".join(lines) + "\n"
