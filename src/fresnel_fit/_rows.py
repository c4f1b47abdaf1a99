"""The rows after the header: each used cell as a value, with the file line of each row.

Blocks of plain numbers are parsed by numpy at once (:mod:`fresnel_fit._plain`); any other
block is read line by line with the checks that word each error (file, line, column, fix).
Both fill the same columns, allocated once for the file's number of lines (an upper bound
on its rows), so that nothing is copied to join blocks and memory grows with the rows read.
A reflectance or sigma cell that is empty, ``nan`` or ``NA`` was not measured, read as NaN;
the reader (:mod:`fresnel_fit._read`) drops or masks such points.

Instruments (a Cary's CSV export) write their metadata after the data, past a blank line:
a line after a blank line whose first used column holds no number (text: ``Collection
Time: ...``) ends the data, and it and the lines after it are skipped (``trailer``), unless
one of them starts as a data row again, whatever its number of cells, which is refused: a
table is never cut short.

Spreadsheets add summary rows under a group (``Mean``, ``Std`` in a sample column the reader
ignores, numbers in the used ones): such a row is skipped and named in a note
(``summaries``), since its numbers are not a measurement. Where such a column's text parts
the rows into groups (two samples' names), the reader warns: it reads every row as one
sample's.
"""

from __future__ import annotations

import functools
import re
import unicodedata
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ._blocks import line_ends
from ._columns import Column, checked_unit, unit_of
from ._plain import block_mark, plain_rows
from ._table import MeasurementError, Numbers, is_text, lines, looks_numeric, quoted, split

__all__ = ["Rows", "group_warnings", "summary_notes"]

#: Quantities whose cells may be left empty (or ``nan``, ``NA``) where nothing was measured: an
#: instrument that measures s and p at different angles, or skips a reading.
MISSABLE = frozenset({"R", "R_s", "R_p", "sigma", "sigma_s", "sigma_p"})


class Rows:
    """Rows read so far: ``add`` each block of whole lines in file order, then ``values``."""

    def __init__(
        self,
        path: Path,
        header: list[str],
        delimiter: str,
        used: list[Column],
        numbers: Numbers,
        on_comment: Callable[[int, str], None],
        capacity: int,
    ) -> None:
        self.path, self.header, self.delimiter = path, header, delimiter
        self.used, self.numbers, self.on_comment = used, numbers, on_comment
        self.width = len(header)
        self.units: dict[int, str | None] = {c.index: c.unit for c in used}
        # row j of the store is used[j]'s column: each column is contiguous
        self.store = np.empty((len(used), capacity))
        self.lines = np.empty(capacity, dtype=np.int32 if capacity < 2**31 else np.int64)
        self.count = 0
        self.first = True  # no row read yet: the next may be a units row
        self.after_blank = False  # the last line read was blank
        self.first_used = min(c.index for c in used)  # where a line shows data or text
        self.trailer: list[int] = []  # the lines of text after the data, skipped
        read = {c.index for c in used}
        self.ignored = [i for i in range(self.width) if i not in read]
        self.summaries: list[tuple[int, str]] = []  # (line, label) of summary rows, skipped
        # the text each ignored column holds in the rows read, and on how many rows (a few)
        self.labels: dict[int, dict[str, int]] = {i: {} for i in self.ignored}

    def add(self, number: int, block: bytes) -> None:
        """The rows of a block whose first line is ``number``."""
        if self.trailer or not self._plain(number, block):
            self._line_by_line(number, block)
        else:
            self.after_blank = _ends_blank(block)

    def values(self) -> tuple[dict[int, np.ndarray], np.ndarray]:
        """Each used column's values (by header position), and each row's line."""
        n = self.count
        return {c.index: self.store[j, :n] for j, c in enumerate(self.used)}, self.lines[:n]

    def _plain(self, number: int, block: bytes) -> bool:
        mark = block_mark(block, self.delimiter, self.numbers.decimal)
        # an undetected mark is detected from the first cell *read* that has one: here only
        # if every column is read
        if mark is None or (mark[1] is not None and len(self.used) < self.width):
            return False
        columns = [c.index for c in self.used]
        parsed = plain_rows(block, self.delimiter, mark[0], self.width, columns)
        if parsed is None:
            return False
        values, rows = parsed
        if mark[1] is not None:
            seen = number + line_ends(block[: mark[1]])
            self.numbers.decimal, self.numbers.first = mark[0], f"{self.path}, line {seen}"
        end = self.count + len(rows)
        self.store[:, self.count : end] = values.T
        self.lines[self.count : end] = number + rows
        self.count, self.first = end, False
        return True

    def _line_by_line(self, number: int, block: bytes) -> None:
        for line_number, line in lines(block.decode("utf-8"), number):
            stripped = line.strip()
            if not stripped:
                self.after_blank = True
                continue
            if stripped.startswith("#") and not _not_measured(split(stripped, self.delimiter)[0]):
                self.on_comment(line_number, stripped)  # (a row may start with #N/A)
                continue
            # a tab at either end of a row delimits an empty cell: strip only spaces there
            cells = split(line.strip(" ") if self.delimiter == "\t" else stripped, self.delimiter)
            if not any(cells):  # a row of delimiters only (a spreadsheet's blank row) is blank
                self.after_blank = True
                continue
            if self._trailing(line_number, cells):
                continue
            self.after_blank = False
            label = self._summary_label(cells)
            if label:
                self.summaries.append((line_number, label))
                continue
            self._row(line_number, cells)

    def _trailing(self, number: int, cells: list[str]) -> bool:
        """Whether a line belongs to the text after the data (module docstring)."""
        if not self.trailer and (not self.after_blank or not self.count):
            return False
        data = self._data_like(cells)
        if not self.trailer and data:
            return False
        if data:
            raise MeasurementError(
                f"{self.path}, line {number}: a data row after line {self.trailer[0]}, which "
                "follows a blank line and does not start with a number, so it was taken for "
                "the metadata that ends the data; fix that line or make it a '#' comment"
            )
        self.trailer.append(number)
        return True

    def _data_like(self, cells: list[str]) -> bool:
        """Whether a line starts as a data row: the first column the reader uses holds a
        number (or what begins as one: ``50 deg``), or is empty or not measured, which the
        row's checks then judge. A text column the reader ignores (a sample's name) does not
        make a row metadata, and a row with a bad cell is refused by those checks, never
        skipped."""
        if self.first_used >= len(cells):
            return False
        cell = cells[self.first_used]
        return not is_text(cell) or _not_measured(cell)

    def _summary_label(self, cells: list[str]) -> str | None:
        """``column 'label'`` where an ignored column labels the row a summary (``Mean``)."""
        for i in self.ignored:
            if i < len(cells) and _label_kind(cells[i]) == _SUMMARY:
                return f"{quoted(cells[i])} in column {quoted(self.header[i])}"
        return None

    def _row(self, number: int, cells: list[str]) -> None:
        width = self.width
        if len(cells) > width and not any(cells[width:]):
            cells = cells[:width]
        where = f"{self.path}, line {number}"
        if self.first and len(cells) == width and _units_row(cells):
            _apply_units(where, cells, self.used, self.units)
            self.first = False
            return
        self.first = False
        if len(cells) != width:
            raise MeasurementError(
                f"{where}: expected {width} cells ({','.join(self.header)}), found {len(cells)}"
            )
        for j, column in enumerate(self.used):
            cell = cells[column.index]
            if column.quantity in MISSABLE and _not_measured(cell):
                self.store[j, self.count] = np.nan
            else:
                self.store[j, self.count] = self.numbers(cell, where, column.name)
        self.lines[self.count] = number
        self.count += 1
        for i in self.ignored:
            _count_label(self.labels[i], cells[i])


def _ends_blank(block: bytes) -> bool:
    """Whether a block's last line is blank (its tail holds two line ends or more)."""
    body = block.rstrip(b" \t\r\n")
    return not body or line_ends(block[len(body) :]) > 1


#: The spellings of a value not measured, besides an empty cell (casefolded).
NOT_MEASURED = frozenset({"nan", "-nan", "na", "n/a", "#n/a"})


def _not_measured(cell: str) -> bool:
    text = cell.strip()
    return not text or text.casefold() in NOT_MEASURED


#: The labels of a spreadsheet's summary rows, letters only and casefolded (``Std. dev.``).
SUMMARY_WORDS = frozenset(
    {"mean", "average", "avg", "median", "std", "stdev", "stddev", "standarddeviation", "sd"}
    | {"sem", "stderr", "standarderror", "var", "variance", "rms", "cv", "min", "max"}
    | {"minimum", "maximum", "range", "sum", "total", "count"}
    | {"meanvalue", "averagevalue", "medianvalue", "maxvalue", "minvalue", "stddeviation"}
    | {"standarddev", "stdevs", "stdevp", "stdeva", "relativestddev", "rsd"}
    # German, French and Spanish spreadsheets' words for the same rows
    | {"mittelwert", "mittel", "durchschnitt", "standardabweichung", "stabw", "summe"}
    | {"anzahl", "moyenne", "ecarttype", "somme", "promedio", "desviacionestandar"}
)


_NONE, _LABEL, _SUMMARY = range(3)


@functools.lru_cache(maxsize=1024)
def _label_kind(cell: str) -> int:
    """What an ignored column's cell says of its row: nothing (empty, a number), a label (a
    sample's name), or a summary row's label; cached, as a column repeats its labels."""
    if not is_text(cell):
        return _NONE
    plain = unicodedata.normalize("NFKD", cell.casefold())  # écart-type: ecart-type
    return _SUMMARY if re.sub(r"[^a-z]", "", plain) in SUMMARY_WORDS else _LABEL


#: The labels of a column counted, at most: enough to see groups of rows.
_LABELS = 16


def _count_label(counts: dict[str, int], cell: str) -> None:
    if cell in counts:
        counts[cell] += 1
    elif len(counts) < _LABELS and _label_kind(cell) == _LABEL:
        counts[cell] = 1


def group_warnings(path: Path, header: list[str], labels: dict[int, dict[str, int]]) -> list[str]:
    """A warning for each ignored column whose text parts the rows into groups (a sample
    column naming two samples): the reader reads every row as one sample's."""
    warnings = []
    for i, counts in labels.items():
        groups = [name for name, rows in counts.items() if rows > 1]  # not a row's comment
        if len(groups) < 2:
            continue
        names = ", ".join(quoted(name) for name in groups[:3])
        more = ", ..." if len(groups) > 3 else ""
        warnings.append(
            f"{path}: column {quoted(header[i])} labels groups of rows ({names}{more}), "
            "all read as one sample's; if they are different samples, give each its own file"
        )
    return warnings


def summary_notes(path: Path, summaries: list[tuple[int, str]]) -> tuple[str, ...]:
    """The note on the summary rows skipped, if any (at most three named)."""
    if not summaries:
        return ()
    named = "; ".join(f"line {line}: {label}" for line, label in summaries[:3])
    more = f"; and {len(summaries) - 3} more" if len(summaries) > 3 else ""
    return (f"{path}: summary rows skipped, not measurements ({named}{more})",)


def _units_row(cells: list[str]) -> bool:
    """A row of units right after the header: no numbers, and some known unit."""
    return not any(looks_numeric(c) for c in cells if c) and any(
        unit_of(c) is not None for c in cells if c
    )


def _apply_units(
    where: str, cells: list[str], used: list[Column], units: dict[int, str | None]
) -> None:
    """The units row: each used column's unit, refused where the name says another."""
    for column in used:
        unit = checked_unit(where, column.name, column.quantity, cells[column.index])
        if unit is None:
            continue
        named = units[column.index]
        if named is not None and named != unit:
            raise MeasurementError(
                f"{where}, column {column.name}: the units row says {cells[column.index]!r}, "
                f"the name says {named}; make them agree"
            )
        units[column.index] = unit
