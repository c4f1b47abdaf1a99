"""Text files as lines and cells: encodings, line endings, delimiters and plain decimals.

The measurement reader (:mod:`fresnel_fit._read`) and the n, k reader (:mod:`fresnel_fit.io`)
share these; the file formats themselves are documented in :mod:`fresnel_fit.io`.
"""

from __future__ import annotations

import codecs
import csv
import math
import re
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

__all__ = [
    "DELIMITERS",
    "IncidentIndex",
    "MeasurementError",
    "Numbers",
    "decode",
    "is_text",
    "line_span",
    "lines",
    "looks_numeric",
    "normal_delimiter",
    "quoted",
    "split",
    "trailer_notes",
]

#: Delimiters tried, in this order, when none is given; "whitespace" is any run of blanks.
DELIMITERS = ("\t", ";", ",", "whitespace")
_ALIASES = {
    ",": ",", "comma": ",", ";": ";", "semicolon": ";", "\t": "\t", "\\t": "\t", "tab": "\t",
    " ": "whitespace", "space": "whitespace", "whitespace": "whitespace",
}  # fmt: skip
_NEWLINE = re.compile(r"\r\n|\r|\n")
_NUMBER_START = re.compile(r"[+-]?\.?\d")
#: ``n_i=1.33`` in a file's text, as people write it: ``n_i: 1.33``, ``N_i = 1,33``, and a
#: spreadsheet's cells ``n_i;1,33`` (a delimiter only before a number: "n_i, k" sets nothing).
_N_I = re.compile(r"\bn_i\s*(?:[=:]|[,;\t](?=\s*[+-]?[.,]?\d))\s*(\S*)", re.IGNORECASE)
#: Its value: a plain decimal with either mark (``1,33`` is 1.33, never "1" then "33").
_N_I_VALUE = re.compile(r"[+-]?(?:\d+(?:[.,]\d+)?|[.,]\d+)(?:[eE][+-]?\d+)?")


def quoted(cell: str, limit: int = 40) -> str:
    """A cell quoted for a message, cut short: a file decoded wrongly is one long cell."""
    if len(cell) <= limit:
        return repr(cell)
    return repr(cell[:limit]) + f"... ({len(cell)} characters)"


class MeasurementError(ValueError):
    """A measurement file that cannot be used; the message is one line naming the place."""


def normal_delimiter(delimiter: str | None) -> str | None:
    """``","``, ``";"``, ``"\\t"`` or ``"whitespace"`` for a delimiter or its name."""
    if delimiter is None:
        return None
    try:
        return _ALIASES[delimiter.lower() if delimiter.strip() else delimiter]
    except KeyError:
        raise MeasurementError(
            f"delimiter {delimiter!r}: expected comma, tab, semicolon or whitespace"
        ) from None


def decode(path: Path, encoding: str | None = None) -> str:
    """The text of a file: UTF-8 (BOM or not) or UTF-16 with a BOM, else ``encoding``."""
    try:
        data = path.read_bytes()
    except OSError as error:
        raise MeasurementError(f"{path}: cannot read file ({error.strerror})") from None
    if not data.strip():
        raise MeasurementError(f"{path}: empty file")
    if encoding is None:
        # Excel's "Unicode text" is UTF-16 with a byte-order mark; without one, NUL bytes
        # cannot tell UTF-16 from a binary file.
        utf16 = data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE))
        encoding = "utf-16" if utf16 else "utf-8-sig"
        if not utf16 and b"\x00" in data:
            raise MeasurementError(
                f"{path}: binary file (NUL byte at offset {data.index(0)}); UTF-16 text "
                "without a byte-order mark needs --encoding utf-16-le (or utf-16-be)"
            )
    else:
        try:
            name = codecs.lookup(encoding).name
        except LookupError:
            raise MeasurementError(f"{path}: unknown encoding {encoding!r}") from None
        encoding = "utf-8-sig" if name == "utf-8" else name
    try:
        text = data.decode(encoding)
    except UnicodeDecodeError as error:
        hint = "; if it is Latin-1, give --encoding latin-1" if encoding == "utf-8-sig" else ""
        shown = "UTF-8" if encoding == "utf-8-sig" else encoding
        raise MeasurementError(
            f"{path}: not {shown} text (byte 0x{data[error.start]:02x} at offset "
            f"{error.start}){hint}"
        ) from None
    if "\x00" in text:
        raise MeasurementError(f"{path}: binary file (NUL character in the text)")
    if not text.strip():
        raise MeasurementError(f"{path}: empty file")
    return text.removeprefix("\ufeff")


def lines(text: str, number: int = 1) -> Iterator[tuple[int, str]]:
    """(line number, line) for LF, CRLF and CR-only line endings, without copying the text;
    ``number`` is that of its first line."""
    start = 0
    for match in _NEWLINE.finditer(text):
        yield number, text[start : match.start()]
        start, number = match.end(), number + 1
    if start < len(text):
        yield number, text[start:]


def split(line: str, delimiter: str) -> list[str]:
    """The stripped cells of a line; quoted cells as CSV quotes them."""
    if delimiter == "whitespace":
        return line.split()
    if '"' in line:
        cells = next(csv.reader([line], delimiter=delimiter))
    else:
        cells = line.split(delimiter)
    return [c.strip() for c in cells]


def is_text(cell: str) -> bool:
    """Whether a cell is text: not empty, no number, and not what begins as one (``50 deg``,
    ``0.06l``: a value mistyped). After a blank line below the data, text starts the
    metadata an instrument writes there."""
    stripped = cell.strip()
    return bool(stripped) and not looks_numeric(stripped) and not _NUMBER_START.match(stripped)


def line_span(numbers: Sequence[int]) -> str:
    """``line 3`` or ``lines 3-7``: the first and last of lines skipped together."""
    first, last = numbers[0], numbers[-1]
    return f"line {first}" if first == last else f"lines {first}-{last}"


def trailer_notes(path: Path, skipped: list[int]) -> tuple[str, ...]:
    """The note on the lines skipped after the data (instrument metadata), if any."""
    if not skipped:
        return ()
    return (
        f"{path}: {line_span(skipped)} after the data skipped (text after a blank line: metadata)",
    )


def looks_numeric(cell: str) -> bool:
    """Whether a cell reads as a number with either decimal mark (for detection only)."""
    try:
        float(cell.replace(",", "."))
    except ValueError:
        return False
    return True


class IncidentIndex:
    """The incident medium's index that a file's text sets (``n_i=1.33``; 1 where none
    does), and the line that set it. Every line that sets it must agree: two values would
    leave the file's medium unknown, and the last silently winning is a wrong n."""

    def __init__(self, path: Path) -> None:
        self.path, self.value = path, 1.0
        self.line: int | None = None

    def __call__(self, number: int, text: str) -> None:
        """Read a comment, or a line of metadata before the header, for ``n_i``."""
        match = _N_I.search(text)
        if not match:
            return
        words = re.split(r"[,;\t|]", text[: match.start()].lstrip("#/;%!* \t"))[-1]
        if words.strip():  # "# the last run used n_i=1.33": a mention, not this file's setting
            mention = match.group(0).rstrip(",;")
            raise MeasurementError(
                f"{self.path}, line {number}: {mention!r} among a comment's words may or may "
                "not be this file's incident medium; put it on a line of its own (# n_i=1.33) "
                "or reword the comment"
            )
        value = self._value(number, match.group(1))
        if self.line is not None and value != self.value:
            raise MeasurementError(
                f"{self.path}, line {number}: n_i={value:g} contradicts n_i={self.value:g} on "
                f"line {self.line}; keep the one that is right"
            )
        self.value, self.line = value, number

    def _value(self, number: int, token: str) -> float:
        found = _N_I_VALUE.match(token)
        rest = token[found.end() :] if found else token
        if found is None or (rest and (rest[0].isalnum() or rest[0] in "._")):
            raise MeasurementError(
                f"{self.path}, line {number}: n_i={quoted(token)} is not a number; write it "
                "as n_i=1.33"
            )
        value = float(found.group().replace(",", "."))
        if not (math.isfinite(value) and value > 0):
            raise MeasurementError(
                f"{self.path}, line {number}: n_i must be a finite number > 0, got {token!r}"
            )
        return value


class Numbers:
    """Cells to floats: plain decimals only, with one decimal mark for the whole file.

    ``float()`` alone would read ``1_0`` as 10 and Arabic-Indic or full-width digits as
    ASCII ones; a cell must be ASCII without ``_`` before it is converted. Without a given
    mark, a semicolon- or tab-separated file uses the mark of its first cell that has one.
    """

    def __init__(
        self,
        path: Path,
        decimal: str | None,
        delimiter: str,
        comma_hint: str = "a decimal comma? give --decimal ,",
    ) -> None:
        if decimal not in (None, ".", ","):
            raise MeasurementError(f"{path}: decimal mark {decimal!r}: expected '.' or ','")
        # a comma-separated file's decimal commas arrive whole only quoted ("0,04"): split
        # unquoted, a row has more cells than its header and is refused as ragged
        detect = decimal is None and delimiter in (";", "\t")
        self.decimal = None if detect else (decimal or ".")
        self.given = decimal is not None
        self.first: str | None = None  # where the detected mark was first seen
        self.comma_hint = comma_hint  # what a cell with a comma that is no number needs

    def __call__(self, text: str, where: str, column: str) -> float:
        if self.decimal is None and ("," in text or "." in text):
            self.decimal, self.first = ("," if "," in text else "."), where
        plain = text
        if self.decimal == ",":
            if "." in text:
                first = "" if self.first is None else f" (as on {self.first.split(', ')[-1]})"
                raise MeasurementError(
                    f"{where}, column {column}: {quoted(text)} has a decimal point, but the file's "
                    f"numbers use a decimal comma{first}; use one mark throughout"
                )
            plain = text.replace(",", ".")
        if not plain.isascii() or "_" in plain:
            raise MeasurementError(
                f"{where}, column {column}: {quoted(text)} is not a plain decimal number "
                "(ASCII digits 0-9, one decimal mark, an exponent)"
            )
        try:
            value = float(plain)
        except ValueError:
            shown = quoted(text) if text.strip() else "an empty cell"
            hint = f" ({self.comma_hint})" if "," in text else ""
            raise MeasurementError(
                f"{where}, column {column}: {shown} is not a number{hint}"
            ) from None
        if not math.isfinite(value):
            raise MeasurementError(f"{where}, column {column}: non-finite value {quoted(text)}")
        return value


def check_names(
    where: str, header: list[str], allowed: Iterable[str], expected: Sequence[str]
) -> None:
    """Every header cell a known, unrepeated column name (not a number: a missing header)."""
    allowed = set(allowed)
    for position, name in enumerate(header, start=1):
        if looks_numeric(name):
            raise MeasurementError(
                f"{where}: missing header row (column {position} is the number {quoted(name)}; "
                f"expected names such as {','.join(expected[:3])})"
            )
        if name not in allowed:
            raise MeasurementError(
                f"{where}, column {position} ({quoted(name)}): unknown column; expected "
                f"{', '.join(expected)}"
            )
        if header.count(name) > 1:
            raise MeasurementError(f"{where}: column {quoted(name)} appears more than once")
