"""Reading ellipsometry files: psi and Delta over angle and wavelength.

Text, comments starting with ``#`` (``# n_i=<value>`` sets the ambient's index), one header
row, then one row per point::

    theta_deg,wavelength_nm,psi_deg,delta_deg,sigma_psi,sigma_delta
    70,400,33.1,-112.4,0.02,0.05

Columns (case-insensitive, in any order): ``theta_deg``, ``wavelength_nm``, ``psi_deg`` and
``delta_deg`` (degrees; ``rho = r_p / r_s = tan(psi) exp(i Delta)``, the convention of
:func:`fresnel_fit.ellipsometry`, Delta in any 360-degree range), optional ``sigma_psi`` and
``sigma_delta`` (degrees, > 0). Instruments' names are read too (``AOI``, ``Angle (deg)``,
``Wavelength (nm)``, ``Psi``, ``Delta``, ``psi_err``: :data:`_ALIASES`), with a unit in
brackets, after a slash or as a suffix: radians and µm are converted. Delimiter: comma,
semicolon, tab or whitespace, from the header. Rows are grouped by wavelength, one curve per
wavelength, each with its angles in the file's order. Every problem raises
:class:`MeasurementError` naming the file, the line and the column.

J. A. Woollam's exports (WVASE and CompleteEASE ``.dat``, :mod:`fresnel_fit._read_woollam`)
are read too, found by their ``VASEmethod[`` line.

Delta conventions: this package's (``"physics"``: ``exp(-i omega t)``, ``n + ik``, as tmm) and
the ellipsometers' (``"nebraska"``: ``exp(+i omega t)``, as pyElli, WVASE and CompleteEASE),
which differ in Delta's sign. Text files are read as ``"physics"`` unless told, Woollam's as
``"nebraska"``; Delta is converted to this package's as it is read.
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import NamedTuple

import numpy as np

from ._read import MICRONS_BELOW, RADIANS_BELOW
from ._read_woollam import is_woollam, woollam_columns
from ._table import (
    IncidentIndex,
    MeasurementError,
    Numbers,
    check_names,
    decode,
    is_text,
    line_span,
    lines,
    split,
    trailer_notes,
)

__all__ = [
    "DELTA_CONVENTIONS",
    "ELLIPSOMETRY_COLUMNS",
    "Ellipsometry",
    "EllipsometryCurve",
    "read_ellipsometry",
]

REQUIRED = ("theta_deg", "wavelength_nm", "psi_deg", "delta_deg")
OPTIONAL = ("sigma_psi", "sigma_delta")
ELLIPSOMETRY_COLUMNS = REQUIRED + OPTIONAL
#: Delta's conventions, by the sign that takes each to this package's.
DELTA_CONVENTIONS = {"physics": 1.0, "nebraska": -1.0}
#: Names instruments write for each column (case-insensitive, spaces or dashes as ``_``),
#: with a unit in brackets, after a slash or as a suffix (``Psi (deg)``, ``AOI/deg``).
_ALIASES = {
    "theta_deg": ("theta", "angle", "aoi", "angle_of_incidence", "incidence_angle"),
    "wavelength_nm": ("wavelength", "lambda", "wl"),
    "psi_deg": ("psi",),
    "delta_deg": ("delta",),
    "sigma_psi": ("sigma_psi", "psi_sigma", "psi_error", "psi_err", "error_psi", "dpsi"),
    "sigma_delta": ("sigma_delta", "delta_sigma", "delta_error", "delta_err", "error_delta",
                    "ddelta"),
}  # fmt: skip
#: Each unit a column may be written in, as the factor to this format's.
_ANGLE_UNITS = {"deg": 1.0, "degree": 1.0, "degrees": 1.0, "°": 1.0, "rad": 180.0 / np.pi}
_LENGTH_UNITS = {"nm": 1.0, "um": 1000.0, "µm": 1000.0, "μm": 1000.0, "micron": 1000.0}
_UNIT = re.compile(r"(.+?)\s*(?:[(\[]\s*(.*?)\s*[)\]]|/\s*(\S+))")


@dataclasses.dataclass(frozen=True)
class EllipsometryCurve:
    """One wavelength's points: angles, psi and Delta in degrees, their sigmas (None: not
    given) and the file line of each point."""

    wavelength_nm: float
    theta_deg: np.ndarray
    psi_deg: np.ndarray
    delta_deg: np.ndarray
    sigma_psi: np.ndarray | None
    sigma_delta: np.ndarray | None
    lines: np.ndarray


@dataclasses.dataclass(frozen=True)
class Ellipsometry:
    """The curves of one ellipsometry file, by increasing wavelength, Delta in this
    package's convention; ``delta_convention`` is the file's, ``notes`` what was skipped
    or converted."""

    path: str
    n_i: float
    n_i_line: int | None
    curves: tuple[EllipsometryCurve, ...]
    delta_convention: str = "physics"
    notes: tuple[str, ...] = ()

    @property
    def wavelength_nm(self) -> np.ndarray:
        return np.array([c.wavelength_nm for c in self.curves])


def is_ellipsometry(path: str | os.PathLike[str], encoding: str | None = None) -> bool:
    """Whether a file is a Woollam export or its header names a psi or a Delta column (so
    that ``fit`` reads it here, and a refusal names what this format needs, not a
    reflectance's)."""
    try:
        text = decode(Path(path), encoding)
    except MeasurementError:
        return False
    if is_woollam(text):
        return True
    return _header_line(text) is not None


#: Lines of text (an instrument's preamble) before the header, at most.
_PREAMBLE = 30


def _names_psi_or_delta(stripped: str, both: bool = False) -> bool:
    """Whether a line is a header naming a psi or a Delta column (both, if ``both``): a
    metadata line with a number ("Delta wavelength,1 nm") is none."""
    names = [c.strip().casefold() for c in split(stripped, _delimiter(stripped))]
    if any(name and not is_text(name) for name in names):
        return False
    found = [any(name.startswith(word) for name in names) for word in ("psi", "delta")]
    return all(found) if both else any(found)


def _header_line(text: str) -> int | None:
    """The line of the header naming a psi or a Delta column, after comments and at most
    _PREAMBLE lines of text (an instrument's preamble) and before any data; None if none."""
    seen = 0
    for number, line in lines(text):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        # the first line is the header if it names either (a file missing the other is told
        # so); past a preamble's line ("Delta T,5 K") a header must name both
        if _names_psi_or_delta(stripped, both=seen > 0):
            return number
        seen += 1
        if seen > _PREAMBLE or not is_text(split(stripped, _delimiter(stripped))[0]):
            return None  # data, or no preamble this long
    return None


def _delimiter(header: str) -> str:
    for delimiter in ("\t", ";", ","):
        if delimiter in header:
            return delimiter
    return "whitespace"


def read_ellipsometry(
    path: str | os.PathLike[str],
    *,
    delta_convention: str | None = None,
    encoding: str | None = None,
) -> Ellipsometry:
    """Read and check an ellipsometry file (module docstring).

    Parameters
    ----------
    path
        A text file of columns, or a Woollam export.
    delta_convention
        The file's: ``"physics"`` (this package's, ``exp(-i omega t)``) or ``"nebraska"``
        (ellipsometers', ``exp(+i omega t)``: Delta of the other sign); default: Woollam
        exports ``"nebraska"``, other files ``"physics"``.
    encoding
        The text's, where it is not UTF-8 or UTF-16 with a byte-order mark.

    Raises
    ------
    MeasurementError
        One line naming the file, line and column: a missing or unknown column, a ragged
        row, a cell that is not a finite number, theta outside [0, 90), psi outside
        [0, 90], |Delta| above 360, a wavelength <= 0, a sigma <= 0, the same angle and
        wavelength twice, no data rows; columns that look like radians (every angle below
        1.6 degrees; every psi below 1.6 and |Delta| below pi) or wavelengths in µm (below
        10 nm).
    """
    if delta_convention is not None and delta_convention not in DELTA_CONVENTIONS:
        raise MeasurementError(
            f"delta_convention: expected one of {', '.join(DELTA_CONVENTIONS)}, "
            f"got {delta_convention!r}"
        )
    path = Path(path)
    text = decode(path, encoding)
    if is_woollam(text):
        table = _Table(*woollam_columns(path, text), fixes=_WOOLLAM_FIXES)
        return _checked(path, table, delta_convention or "nebraska")
    return _checked(path, _columns(path, text), delta_convention or "physics")


class _Table(NamedTuple):
    """A file's columns (in degrees and nm, Delta as written), the line of each point, notes
    on what was skipped, n_i and its line, and how to fix columns in other units."""

    columns: dict[str, np.ndarray]
    lines: np.ndarray
    notes: tuple[str, ...] = ()
    n_i: float = 1.0
    n_i_line: int | None = None
    fixes: Mapping[str, str] = MappingProxyType({})


#: How to read columns written in other units: name them so.
_COLUMN_FIXES = {
    "theta_rad": "name the column theta_rad",
    "wavelength_um": "name the column wavelength_um",
    "psi_rad": "name the columns psi_rad and delta_rad",
}
#: A Woollam export has no column names to change: what to do instead.
_WOOLLAM_FIXES = {
    "theta_rad": "export the angles in degrees",
    "wavelength_um": "the unit line should then say um",
    "psi_rad": "export psi and Delta in degrees",
}


def _checked(path: Path, table: _Table, convention: str) -> Ellipsometry:
    """The file's columns checked, Delta in this package's convention, as curves."""
    columns, line_numbers, notes = table.columns, table.lines, table.notes
    _check_values(path, columns, line_numbers)
    _check_units(path, columns, line_numbers, table.fixes)
    if convention != "physics":
        columns = {**columns, "delta_deg": DELTA_CONVENTIONS[convention] * columns["delta_deg"]}
        notes += (
            f"{path}: Delta in the {convention} convention (exp(+i omega t), ellipsometers'), "
            "negated to this package's",
        )
    return Ellipsometry(
        path=str(path),
        n_i=table.n_i,
        n_i_line=table.n_i_line,
        curves=_curves(columns, line_numbers),
        delta_convention=convention,
        notes=notes,
    )


def _columns(path: Path, text: str) -> _Table:
    """The columns of a text file of named columns."""
    n_i, n_i_line, header, header_line, rows, trailer, preamble = _split(path, text)
    delimiter = _delimiter(header)
    where = f"{path}, line {header_line}"
    cells = split(header, delimiter)
    while len(cells) > 1 and not cells[-1]:  # a delimiter ending the header
        cells.pop()
    names, factors = _header_names(cells)
    _check_header(where, names)
    if not rows:
        raise MeasurementError(f"{path}: no data rows after the header on line {header_line}")
    number = Numbers(path, None, delimiter, _COMMA_HINT)
    table = np.empty((len(rows), len(names)))
    line_numbers = np.array([line for line, _ in rows])
    for row, (line, raw) in enumerate(rows):
        cells = split(raw, delimiter)
        at = f"{path}, line {line}"
        if len(cells) > len(names) and not any(cells[len(names) :]):
            cells = cells[: len(names)]  # a delimiter ending the row, as spreadsheets write
        if len(cells) != len(names):
            raise MeasurementError(
                f"{at}: expected {len(names)} cells ({','.join(names)}), found {len(cells)}"
            )
        for col, (name, cell) in enumerate(zip(names, cells, strict=True)):
            table[row, col] = number(cell, at, name)
    columns = {name: table[:, i] * factors.get(name, 1.0) for i, name in enumerate(names)}
    notes = trailer_notes(path, trailer)
    if preamble:
        skipped = f"{line_span(preamble)} before the header on line {header_line} skipped (text)"
        notes = (f"{path}: {skipped}", *notes)
    if n_i_line is not None and n_i != 1.0:  # a medium other than air: say where it came from
        notes = (*notes, f"{path}, line {n_i_line}: n_i={n_i:g} read from it")
    return _Table(columns, line_numbers, notes, n_i, n_i_line)


#: What a cell with a decimal comma needs here (the reading flags are the reflectance files').
_COMMA_HINT = "a decimal comma? separate the columns with semicolons or tabs"


def _split(
    path: Path, text: str
) -> tuple[float, int | None, str, int, list[tuple[int, str]], list[int], list[int]]:
    """n_i and its line, the header and its line, the data rows, the lines of text after
    the data (past a blank line, as the reflectance reader skips them) and before the
    header (an instrument's preamble)."""
    n_i = IncidentIndex(path)
    first = _header_line(text)  # lines of text before it are a preamble
    preamble: list[int] = []
    header: str | None = None
    header_line = 0
    rows: list[tuple[int, str]] = []
    trailer: list[int] = []
    after_blank = False
    for line, raw in lines(text):
        stripped = raw.strip()
        if not stripped:
            after_blank = True
            continue
        if stripped.startswith("#"):
            n_i(line, stripped)
            continue
        if header is None and first is not None and line < first:
            n_i(line, stripped)  # a preamble's setting is read as a comment's
            preamble.append(line)
            continue
        if header is None:
            header, header_line = stripped, line
            continue
        text_line = is_text(split(stripped, _delimiter(header))[0])
        if trailer and not text_line:
            raise MeasurementError(
                f"{path}, line {line}: a data row after line {trailer[0]}, which follows a "
                "blank line and does not start with a number, so it was taken for the metadata "
                "that ends the data; fix that line or make it a '#' comment"
            )
        if trailer or (text_line and after_blank and rows):
            trailer.append(line)
            continue
        rows.append((line, stripped))
        after_blank = False
    if header is None:
        raise MeasurementError(f"{path}: no header row and no data (only comments)")
    return n_i.value, n_i.line, header, header_line, rows, trailer, preamble


def _column(cell: str) -> tuple[str, float] | None:
    """The column a header cell names and the factor to its unit here, or None."""
    text, unit = cell.strip().casefold(), None
    match = _UNIT.fullmatch(text)
    if match:
        text, unit = match.group(1), match.group(2) or match.group(3)
    text = re.sub(r"[\s\-]+", "_", text)
    if text in ELLIPSOMETRY_COLUMNS and unit is None:
        return text, 1.0
    for suffix in (*_ANGLE_UNITS, *_LENGTH_UNITS):
        if unit is None and text.endswith("_" + suffix):
            text, unit = text[: -len(suffix) - 1], suffix
    for name, aliases in _ALIASES.items():
        if text in aliases or text == name:
            units = _LENGTH_UNITS if name == "wavelength_nm" else _ANGLE_UNITS
            default = "nm" if name == "wavelength_nm" else "deg"
            factor = units.get(unit or default)
            return None if factor is None else (name, factor)
    return None


def _header_names(cells: list[str]) -> tuple[list[str], dict[str, float]]:
    """The header's columns by this format's names, and each one's factor to its unit:
    a name not known, or a unit that does not fit its column, stays as written (and is
    refused by :func:`_check_header`)."""
    names, factors = [], {}
    for cell in cells:
        found = _column(cell)
        if found is None:
            names.append(cell.casefold())
            continue
        names.append(found[0])
        factors[found[0]] = found[1]
    return names, factors


def _check_header(where: str, names: list[str]) -> None:
    check_names(where, names, ELLIPSOMETRY_COLUMNS, ELLIPSOMETRY_COLUMNS)
    for name in REQUIRED:
        if name not in names:
            raise MeasurementError(f"{where}: missing column {name!r}")
    if ("sigma_psi" in names) != ("sigma_delta" in names):
        raise MeasurementError(f"{where}: give both sigma_psi and sigma_delta, or neither")


#: Each column's allowed values: a test on the array and the words of its refusal.
_DOMAINS: dict[str, tuple[Callable[[np.ndarray], np.ndarray], str]] = {
    "theta_deg": (lambda v: (v >= 0) & (v < 90), "must lie in [0, 90)"),
    "wavelength_nm": (lambda v: v > 0, "must be > 0"),
    "psi_deg": (lambda v: (v >= 0) & (v <= 90), "must lie in [0, 90] degrees"),
    "delta_deg": (lambda v: np.abs(v) <= 360, "must lie within [-360, 360] degrees"),
    "sigma_psi": (lambda v: v > 0, "must be > 0 (a point not measured is a row left out)"),
    "sigma_delta": (lambda v: v > 0, "must be > 0 (a point not measured is a row left out)"),
}


def _check_values(path: Path, columns: dict[str, np.ndarray], line_numbers: np.ndarray) -> None:
    for name, values in columns.items():
        test, words = _DOMAINS[name]
        bad = ~np.isfinite(values) | ~test(np.where(np.isfinite(values), values, 1.0))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise MeasurementError(
                f"{path}, line {line_numbers[i]}, column {name}: {words}, got {values[i]:g}"
            )
    keys = np.stack([columns["wavelength_nm"], columns["theta_deg"]], axis=-1)
    _, first, counts = np.unique(keys, axis=0, return_index=True, return_counts=True)
    if np.any(counts > 1):
        twice = keys[first[np.flatnonzero(counts > 1)[0]]]
        same = np.flatnonzero(np.all(keys == twice, axis=-1))
        raise MeasurementError(
            f"{path}, line {line_numbers[same[1]]}: theta {twice[1]:g} deg at {twice[0]:g} nm "
            f"is also on line {line_numbers[same[0]]}"
        )


def _check_units(
    path: Path, columns: dict[str, np.ndarray], line_numbers: np.ndarray, fixes: Mapping[str, str]
) -> None:
    """Refuse what looks written in other units than the columns name, as the reflectance
    reader does: a fit of such a file would give a plausible number for another sample.
    ``fixes``: the fix for each, where it is not to name the column so."""
    fix = {**_COLUMN_FIXES, **fixes}
    theta = columns["theta_deg"]
    if 0 < theta.max() < RADIANS_BELOW:
        raise MeasurementError(
            f"{path}, column theta_deg: every angle lies within [0, {theta.max():g}] degrees; "
            f"looks like radians: {fix['theta_rad']}"
        )
    small = np.flatnonzero(columns["wavelength_nm"] < MICRONS_BELOW)
    if small.size:
        i = int(small[0])
        raise MeasurementError(
            f"{path}, line {line_numbers[i]}, column wavelength_nm: wavelength "
            f"{columns['wavelength_nm'][i]:g} nm is below {MICRONS_BELOW:g} nm; looks like µm: "
            f"{fix['wavelength_um']}"
        )
    psi, delta = columns["psi_deg"], np.abs(columns["delta_deg"])
    if psi.max() < RADIANS_BELOW and delta.max() <= np.pi + 5e-5:
        raise MeasurementError(
            f"{path}, columns psi_deg and delta_deg: every psi lies within [0, {psi.max():g}] "
            f"and every |Delta| within {delta.max():g} degrees; looks like radians: "
            f"{fix['psi_rad']}"
        )


def _curves(
    columns: dict[str, np.ndarray], line_numbers: np.ndarray
) -> tuple[EllipsometryCurve, ...]:
    wavelengths = columns["wavelength_nm"]
    order = np.argsort(wavelengths, kind="stable")  # file order within each wavelength
    starts = np.flatnonzero(np.diff(wavelengths[order], prepend=np.nan) != 0)
    curves = []
    for rows in np.split(order, starts[1:]):
        w = wavelengths[rows[0]]
        sigma = "sigma_psi" in columns
        curves.append(
            EllipsometryCurve(
                wavelength_nm=float(w),
                theta_deg=columns["theta_deg"][rows],
                psi_deg=columns["psi_deg"][rows],
                delta_deg=columns["delta_deg"][rows],
                sigma_psi=columns["sigma_psi"][rows] if sigma else None,
                sigma_delta=columns["sigma_delta"][rows] if sigma else None,
                lines=line_numbers[rows],
            )
        )
    return tuple(curves)
