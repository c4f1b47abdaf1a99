"""Reading measurement files: the header, the rows, and the values that would be misread
(radians as degrees, percent as fractions, µm as nm), refused.

The file format is documented in :mod:`fresnel_fit.io`, which re-exports these names.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ._blocks import Lines, open_source
from ._columns import (
    KNOWN_NAMES,
    Column,
    Layout,
    check_ignored,
    header_columns,
    layout_of,
    names,
    parse_name,
)
from ._rows import Rows, group_warnings, summary_notes
from ._table import (
    DELIMITERS,
    IncidentIndex,
    MeasurementError,
    Numbers,
    line_span,
    looks_numeric,
    normal_delimiter,
    split,
    trailer_notes,
)

__all__ = ["R_TOLERANCE", "Curve", "MeasurementError", "Measurements", "read_measurements"]

#: How far a measured reflectance may lie outside [0, 1] (noise) before it is rejected.
R_TOLERANCE = 0.02
#: How far above 1 a reflectance may lie where the fit frees a detector's scale.
SCALE_TOLERANCE = 0.25
#: The largest angle of a degrees column all of whose angles lie within [0, pi/2] that is
#: still read as degrees: below it the column looks like radians.
RADIANS_BELOW = 1.6
#: Wavelengths in a nm column below this look like µm (EUV starts above 10 nm).
MICRONS_BELOW = 10.0
#: Wavelengths in a µm column above this look like nm (the far infrared ends near 100 µm).
NANOMETRES_ABOVE_UM = 100.0


@dataclass(frozen=True)
class Curve:
    """One reflectance curve: ``R`` is ``(angles,)``, or ``(2, angles)`` for s and p.

    Where a file measured only one of s and p at an angle (an empty cell), the other's ``R``
    and ``sigma`` are NaN; :func:`fresnel_fit.fit_measurements` drops those points."""

    theta_deg: np.ndarray
    R: np.ndarray
    sigma: np.ndarray | None
    wavelength_nm: float | None
    lines: np.ndarray  # file line of each point, for messages


@dataclass(frozen=True)
class Measurements:
    """The curves of one measurement file.

    ``notes`` say what was skipped or ignored; ``warnings`` what may be misread but was
    not refused (sigma larger than the spread of R). Each is one line naming the file.
    """

    path: str
    polarization: str  # "unpolarized", "s", "p" or "sp" (R holds R_s and R_p)
    n_i: float
    n_i_line: int | None  # the comment line that set n_i, if any
    curves: tuple[Curve, ...]
    notes: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    digest: str = ""  # SHA-256 of the file's bytes as read ("" where not read from a file)


# --- the header ------------------------------------------------------------------------
def _is_header(cells: list[str], mapped: Mapping[str, str]) -> bool:
    """Two or more cells, one of them angles (or wavelengths beside columns of one angle
    or wavelength each) and one reflectances."""
    named = [n for n in names(cells, mapped) if n is not None]
    quantities = {n.quantity for n in named}
    # columns of one angle each, as layout_of takes them: named so, or a bare number up to
    # 90 (a metadata line "Wavelength,633" is no header)
    per_angle = any(
        n.kind == "angle" or (n.kind is None and n.at is not None and n.at <= 90) for n in named
    )
    angles = "theta" in quantities or ("wavelength" in quantities and per_angle)
    return len(cells) >= 2 and angles and bool(quantities & {"R", "R_s", "R_p"})


def _names_some(cells: list[str], mapped: Mapping[str, str]) -> bool:
    """Whether cells name an angle or a reflectance column: a header missing the other, or
    naming it so that this reader does not know it."""
    quantities = {n.quantity for n in names(cells, mapped) if n is not None}
    return len(cells) >= 2 and bool(quantities & {"theta", "R", "R_s", "R_p"})


def _numeric(line: str, delimiter: str | None) -> bool:
    return any(
        all(looks_numeric(c) for c in split(line, d))
        for d in ([delimiter] if delimiter else DELIMITERS)
    )


def _most_cells(line: str) -> str:
    return max(DELIMITERS, key=lambda d: (len(split(line, d)), -DELIMITERS.index(d)))


def _trimmed(cells: list[str]) -> list[str]:
    """Without trailing empty cells (a delimiter ending every line, as spreadsheets write)."""
    end = len(cells)
    while end > 1 and not cells[end - 1]:
        end -= 1
    return cells[:end]


@dataclass(frozen=True)
class _Header:
    line: int
    cells: list[str]
    delimiter: str
    skipped: tuple[int, ...]  # lines before it that are not data (instrument metadata)


def _header_cells(
    stripped: str,
    given: _Given,
    header: Callable[[list[str], Mapping[str, str]], bool] | None = None,
) -> tuple[list[str], str] | None:
    """A line's cells and delimiter where it is a header (``header``, default
    :func:`_is_header`, tried with each delimiter)."""
    for d in [given.delimiter] if given.delimiter else DELIMITERS:
        cells = _trimmed(split(stripped, d))
        if (header or _is_header)(cells, given.mapped):
            return cells, d
    return None


def _find_header(
    path: Path,
    numbered: Iterable[tuple[int, str]],
    given: _Given,
    on_text: Callable[[int, str], None],
) -> _Header:
    """The first line that names angles and reflectances, before any line of numbers;
    after ``skip_rows`` lines, the first line that is not a comment. ``on_text`` reads each
    comment and skipped line for settings (``n_i=1.33``)."""
    first: tuple[int, str] | None = None
    partial: tuple[int, str] | None = None  # names angles or reflectances, not both
    skipped: list[int] = []
    for number, line in numbered:
        stripped = line.strip()
        if number <= given.skip_rows or not stripped:
            continue
        if stripped.startswith("#"):
            on_text(number, stripped)
            continue
        found = None if number <= given.metadata else _header_cells(stripped, given)
        if found is not None:
            return _Header(number, *found, tuple(skipped))
        first = first or (number, stripped)
        if given.skip_rows or _numeric(stripped, given.delimiter):
            break
        if partial is None and _header_cells(stripped, given, _names_some) is not None:
            partial = (number, stripped)
        on_text(number, stripped)
        skipped.append(number)
    if first is None:
        raise MeasurementError(f"{path}: no header row and no data (only comments)")
    # the refusal is of the line that looks most like a header ("AOI,%R" after "Sample1,")
    number, stripped = partial or first
    d = given.delimiter or _most_cells(stripped)
    cells = _trimmed(split(stripped, d))
    for position, cell in enumerate(cells, start=1):
        if looks_numeric(cell):
            raise MeasurementError(
                f"{path}, line {number}: missing header row (column {position} is the number "
                f"{cell!r}; expected names such as theta_deg,R,R_s)"
            )
    return _Header(number, cells, d, ())


# --- reading ---------------------------------------------------------------------------
def read_measurements(
    path: str | Path,
    *,
    delimiter: str | None = None,
    decimal: str | None = None,
    encoding: str | None = None,
    columns: Mapping[str, str] | None = None,
    skip_rows: int = 0,
    percent: bool = False,
    radians: bool | None = None,
    polarization: str | None = None,
    strict: bool = False,
    r_tolerance: float = R_TOLERANCE,
) -> Measurements:
    """Read and validate an angle-resolved reflectance file (see :mod:`fresnel_fit.io`).

    Parameters
    ----------
    path
        The file.
    delimiter
        ``","``, ``";"``, ``"\\t"`` or ``"whitespace"`` (or their names); detected if None.
    decimal
        ``"."`` or ``","``; if None, a decimal comma is detected in semicolon- and
        tab-separated files.
    encoding
        The text encoding; if None, UTF-8 (with or without a BOM) or UTF-16 with a BOM.
    columns
        Column names of this reader (``theta_deg``, ``R``, ``R_percent``, ...) to the names
        the file's header gives them: ``{"theta_deg": "AOI", "R": "Refl"}``.
    skip_rows
        Lines to skip before the header; if 0, lines before the header that name no angle
        and reflectance columns, and are not numbers, are skipped with a note.
    percent, radians
        Reflectances (and their sigmas) are in percent; angles are in radians (True), or in
        degrees even where every angle lies below 1.6 (False: near-normal data, which None,
        the default, refuses as looking like radians); whatever the names say.
    polarization
        ``"s"`` or ``"p"``: the light was so polarised (an ``R`` column holds R_s or R_p;
        of ``R_s`` and ``R_p`` only that one is read). None: from the columns.
    strict
        Refuse columns of unknown names rather than ignore them with a note.
    r_tolerance
        How far a reflectance may lie outside ``[0, 1]``: noise (default), or a detector's
        scale that the fit will free (``fit --free-scale`` reads R up to 1.25).

    Returns
    -------
    Measurements
        ``polarization`` is ``"unpolarized"`` for an ``R`` column, ``"sp"`` for ``R_s`` and
        ``R_p``, ``"s"`` or ``"p"`` for one of them; ``curves`` holds one :class:`Curve` per
        wavelength (one in all when there is no wavelength), in order of first appearance.

    Raises
    ------
    MeasurementError
        One line naming the file, the line and the column, and the fix where there is one.
    """
    path = Path(path)
    if skip_rows < 0:
        raise MeasurementError(f"{path}: skip_rows must be >= 0, got {skip_rows}")
    given = _Given(
        normal_delimiter(delimiter), decimal, encoding, _mapping(path, columns or {}), skip_rows
    )
    options = {"percent": percent, "radians": radians, "r_tolerance": r_tolerance}
    try:
        return _read(path, given, polarization, strict, options)
    except MeasurementError:
        later = None if skip_rows else _later_header(path, given)
        if later is None:
            raise
    # a metadata line named like a header ("Angle,45") stood before the header
    return _read(path, given._replace(metadata=later - 1), polarization, strict, options)


class _Given(NamedTuple):
    """How the file is laid out, as far as the caller said."""

    delimiter: str | None
    decimal: str | None
    encoding: str | None
    mapped: Mapping[str, str]
    skip_rows: int
    metadata: int = 0  # lines up to this one that are not blank or comments are metadata


def _read(
    path: Path, given: _Given, polarization: str | None, strict: bool, options: dict[str, Any]
) -> Measurements:
    source = open_source(path, given.encoding)
    n_i = IncidentIndex(path)
    numbered = Lines(source.blocks())
    header = _find_header(path, numbered, given, n_i)
    found, ignored = header_columns(path, header.line, header.cells, given.mapped, strict)
    unmatched = _unmatched(header.cells, given.mapped)
    try:
        check_ignored(f"{path}, line {header.line}", ignored, found, polarization)
        layout = layout_of(f"{path}, line {header.line}", found, polarization)
    except MeasurementError as error:  # a column missing because its mapping matched nothing
        if not unmatched:
            raise
        raise MeasurementError(f"{error}; {unmatched}") from None
    used = _used(layout)
    numbers = Numbers(path, given.decimal, header.delimiter)
    rows = Rows(path, header.cells, header.delimiter, used, numbers, n_i, source.lines)
    for number, block in numbered.rest():
        rows.add(number, block)
    if not rows.count:
        raise MeasurementError(f"{path}: no data rows after the header on line {header.line}")
    values, row_lines = rows.values()
    curves = _curves(path, layout, _Cells(values, rows.units, row_lines), options)
    notes = _notes(path, header, ignored, layout) + trailer_notes(path, rows.trailer)
    if unmatched:
        notes += (f"{path}, line {header.line}: {unmatched}",)
    if n_i.line is not None and (n_i.value != 1.0 or n_i.line in header.skipped):
        # a medium other than air changes every fitted index: say where it came from
        notes += (f"{path}, line {n_i.line}: n_i={n_i.value:g} read from it",)
    notes += summary_notes(path, rows.summaries)
    notes += _empty_cells(path, layout, values)
    warnings = group_warnings(path, header.cells, rows.labels)
    warnings += [w for c in curves for w in _sigma_warnings(path, layout, c)]
    return Measurements(
        path=str(path),
        polarization=layout.polarization,
        n_i=n_i.value,
        n_i_line=n_i.line,
        curves=curves,
        notes=notes,
        warnings=tuple(warnings),
        digest=source.digest,
    )


#: How far below the line taken for the header another header may stand, past lines of text.
_HEADER_REACH = 10


def _later_header(path: Path, given: _Given) -> int | None:
    """The line of a second header in the lines of text after the first (of a file that the
    first could not read): the first was metadata. None where there is none."""
    first: int | None = None
    for number, line in Lines(open_source(path, given.encoding).blocks()):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        if first is not None and (
            number > first + _HEADER_REACH or _numeric(stripped, given.delimiter)
        ):
            return None
        if _header_cells(stripped, given) is not None:
            if first is not None:
                return number
            first = number
    return None


def _mapping(path: Path, columns: Mapping[str, str]) -> dict[str, str]:
    """``columns=`` as casefolded header names to the names this reader knows."""
    mapped: dict[str, str] = {}
    for ours, theirs in columns.items():
        if parse_name(ours) is None:
            raise MeasurementError(
                f"{path}: columns: {ours!r} is not a column name of this reader; expected "
                f"{KNOWN_NAMES}"
            )
        mapped[theirs.strip().casefold()] = ours
    return mapped


def _unmatched(cells: list[str], mapped: Mapping[str, str]) -> str:
    """What ``columns=`` maps that this header does not have, in words ("" when all match):
    a misspelt header name would otherwise map nothing, unsaid."""
    present = {c.strip().casefold() for c in cells}
    absent = [f"{ours}={theirs}" for theirs, ours in mapped.items() if theirs not in present]
    if not absent:
        return ""
    return (
        f"columns {', '.join(absent)}: no such header cell here (the header: "
        f"{', '.join(map(repr, cells))})"
    )


def _used(layout: Layout) -> list[Column]:
    used = [c for c in (layout.theta, layout.wavelength) if c is not None]
    for r, sigma, _ in layout.curves:
        used += [*r, *(sigma or ())]
    return used


# --- values: units, ranges, misreads ---------------------------------------------------
def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def _angles(
    path: Path, column: Column, v: np.ndarray, unit: str, lines: np.ndarray, doubt: bool
) -> np.ndarray:
    """Degrees in [0, 90]; a degrees column whose every angle is below 1.6 is refused, unless
    the caller said it is degrees (``doubt`` False)."""
    name = column.name
    if unit == "rad":
        bad = (v < 0) | (v > math.pi / 2 + 5e-5)  # pi/2 as written to 4 decimals is 90 degrees
        if bad.any():
            i = _first(bad)
            raise MeasurementError(
                f"{path}, line {lines[i]}, column {name}: {v[i]:g} rad is outside [0, pi/2]"
            )
        degrees: np.ndarray = np.minimum(np.degrees(v), 90.0)
        return degrees
    bad = (v < 0) | (v > 90)
    if bad.any():
        i = _first(bad)
        raise MeasurementError(
            f"{path}, line {lines[i]}, column {name}: {v[i]:g} is outside [0, 90] degrees"
        )
    top = float(v.max())
    if doubt and 0 < top < RADIANS_BELOW:
        raise MeasurementError(
            f"{path}, column {name}: every angle lies within [0, {top:g}] degrees; looks like "
            "radians: use --radians or name the column theta_rad (or --degrees, for angles "
            "this near normal)"
        )
    return v


def _reflectance(
    path: Path, column: Column, v: np.ndarray, unit: str, lines: np.ndarray, tol: float
) -> np.ndarray:
    """Fractions within [0, 1] up to ``tol``; fractions up to 100 look like percent. NaN
    (not measured) passes every check."""
    name = column.name
    low = R_TOLERANCE  # a scale only multiplies R: below 0 is noise's, whatever ``tol``
    if unit == "percent":
        r: np.ndarray = v / 100.0
        bad = (r < -low) | (r > 1 + tol)
        if bad.any():
            i = _first(bad)
            raise MeasurementError(
                f"{path}, line {lines[i]}, column {name}: reflectance {v[i]:g} % is outside "
                f"[0, 100] % (beyond the noise tolerance {100 * tol:g} %)"
            )
        return r
    bad = (v < -low) | (v > 1 + tol)
    if not bad.any():
        return v
    high = v > 1 + tol
    if high.any() and np.all(((v >= -low) & (v <= 100 * (1 + tol))) | np.isnan(v)):
        i = _first(high)
        scaled = float(np.nanmax(v)) <= 1 + SCALE_TOLERANCE  # a detector's scale, or percent
        # a name this reader knows with its unit, whatever --columns mapped
        wide = column.wavelength_nm is not None or column.theta_deg is not None
        raise MeasurementError(
            f"{path}, line {lines[i]}, column {name}: reflectance {v[i]:g} is outside [0, 1] "
            "and every value lies within [0, 100]; looks like percent: use --percent "
            f"(or name the column '{column.name if wide else column.quantity} (%)')"
            + ("; or, for a detector's scale, --free-scale" if scaled else "")
        )
    i = _first(bad)
    raise MeasurementError(
        f"{path}, line {lines[i]}, column {name}: reflectance {v[i]:g} is outside [0, 1] "
        f"(beyond the noise tolerance {low if v[i] < 0 else tol:g})"
    )


def _sigma(
    path: Path,
    column: Column,
    v: np.ndarray,
    unit: str,
    lines: np.ndarray,
    of: tuple[Column, np.ndarray],
) -> np.ndarray:
    """Sigmas > 0 wherever ``of`` (the reflectance column and its values) was measured;
    NaN where it was not, whatever the cell says."""
    measured = ~np.isnan(of[1])
    empty = measured & np.isnan(v)
    if empty.any():
        i = _first(empty)
        raise MeasurementError(
            f"{path}, line {lines[i]}, column {column.name}: no sigma (an empty or nan cell) "
            f"where {of[0].name} has a value; give its sigma, or leave both empty"
        )
    bad = measured & ~(v > 0)
    if bad.any():
        i = _first(bad)
        raise MeasurementError(
            f"{path}, line {lines[i]}, column {column.name}: sigma must be > 0, got {v[i]:g}"
        )
    v = np.where(measured, v, np.nan)
    return v / 100.0 if unit == "percent" else v


def _wavelengths(
    path: Path, column: Column, v: np.ndarray, unit: str, lines: np.ndarray
) -> np.ndarray:
    """Nanometres > 0; a nm column with wavelengths below 10 nm looks like µm."""
    name = column.name
    bad = ~(v > 0)
    if bad.any():
        i = _first(bad)
        raise MeasurementError(f"{path}, line {lines[i]}, column {name}: must be > 0, got {v[i]:g}")
    if unit == "um":
        large = v > NANOMETRES_ABOVE_UM
        if large.any():
            i = _first(large)
            raise MeasurementError(
                f"{path}, line {lines[i]}, column {name}: wavelength {v[i]:g} µm is above "
                f"{NANOMETRES_ABOVE_UM:g} µm; looks like nm: name the column wavelength_nm"
            )
        microns: np.ndarray = v * 1000.0
        return microns
    small = v < MICRONS_BELOW
    if small.any():
        i = _first(small)
        raise MeasurementError(
            f"{path}, line {lines[i]}, column {name}: wavelength {v[i]:g} nm is below "
            f"{MICRONS_BELOW:g} nm; looks like µm: name the column wavelength_um (photon "
            "energies in eV are not read here: give wavelengths, 1239.84 / E nm)"
        )
    return v


def _wide_wavelength(path: Path, column: Column) -> float:
    w = column.wavelength_nm
    assert w is not None
    if not MICRONS_BELOW <= w:
        raise MeasurementError(
            f"{path}, column {column.name}: wavelength {w:g} nm is below {MICRONS_BELOW:g} nm; "
            f"looks like µm: name the column in nm (R_{1000 * w:g}) or R_{w:g}um"
        )
    return w


class _Cells(NamedTuple):
    """The rows read: each used column's values and unit (by header position), each row's
    line."""

    values: dict[int, np.ndarray]
    units: dict[int, str | None]
    lines: np.ndarray


def _curves(
    path: Path, layout: Layout, cells: _Cells, options: dict[str, Any]
) -> tuple[Curve, ...]:
    if layout.theta is None:
        return _angle_curves(path, layout, cells, options)
    values, units, lines = cells
    t = layout.theta
    unit = "rad" if options["radians"] else units[t.index] or "deg"
    theta = _angles(path, t, values[t.index], unit, lines, doubt=options["radians"] is None)
    wavelength = None
    if layout.wavelength is not None:
        wc = layout.wavelength
        wavelength = _wavelengths(path, wc, values[wc.index], units[wc.index] or "nm", lines)
    parts = []
    for r_columns, sigma_columns, wide in layout.curves:
        r_units = [
            "percent" if options["percent"] else units[c.index] or "fraction" for c in r_columns
        ]
        r = [
            _reflectance(path, c, values[c.index], u, lines, options["r_tolerance"])
            for c, u in zip(r_columns, r_units, strict=True)
        ]
        sigma = None
        if sigma_columns is not None:
            sigma = [
                _sigma(path, c, values[c.index], units[c.index] or u, lines, (rc, rv))
                for c, u, rc, rv in zip(sigma_columns, r_units, r_columns, r, strict=True)
            ]
        w = None if wide is None else _wide_wavelength(path, r_columns[0])
        parts.append((r_columns, r, sigma, w))
    groups = _groups(wavelength)
    stack = np.stack if layout.polarization == "sp" else (lambda a: a[0])
    curves = []
    for r_columns, r, sigma, w in parts:
        for at, rows in [(w, slice(None))] if groups is None else groups:
            # a row none of whose reflectances was measured is no point of this curve
            kept = np.flatnonzero(~np.all(np.isnan([a[rows] for a in r]), axis=0))
            if kept.size == 0:
                raise MeasurementError(_no_values(path, r_columns, at, lines[rows]))
            curves.append(
                Curve(
                    theta_deg=theta[rows][kept],
                    R=stack([a[rows][kept] for a in r]),
                    sigma=None if sigma is None else stack([a[rows][kept] for a in sigma]),
                    wavelength_nm=at,
                    lines=lines[rows][kept],
                )
            )
    return tuple(curves)


def _angle_curves(
    path: Path, layout: Layout, cells: _Cells, options: dict[str, Any]
) -> tuple[Curve, ...]:
    """A curve per wavelength of a file of one column per angle: each row's reflectance
    at every angle column, rows of one wavelength joined in file order."""
    values, units, lines = cells
    wc = layout.wavelength
    assert wc is not None
    wavelength = _wavelengths(path, wc, values[wc.index], units[wc.index] or "nm", lines)
    theta = _header_angles(path, [r[0] for r, _, _ in layout.curves], options["radians"])
    r_columns, sigma_columns = [], []
    for (column,), sigma, _ in layout.curves:
        unit = "percent" if options["percent"] else units[column.index] or "fraction"
        r = _reflectance(path, column, values[column.index], unit, lines, options["r_tolerance"])
        r_columns.append(r)
        if sigma is not None:
            (s,) = sigma
            sigma_columns.append(
                _sigma(path, s, values[s.index], units[s.index] or unit, lines, (column, r))
            )
    r_table = np.stack(r_columns, axis=1)  # (rows, angles)
    sigma_table = np.stack(sigma_columns, axis=1) if sigma_columns else None
    curves = []
    for at, rows in _groups(wavelength) or []:
        r = r_table[rows].ravel()  # row by row, each row's angles in column order
        kept = np.flatnonzero(~np.isnan(r))
        if kept.size == 0:
            raise MeasurementError(
                f"{path}, line {lines[rows][0]}: no reflectance at {at:g} nm (every angle's cell "
                "is empty or nan)"
            )
        per_row = r_table.shape[1]
        curves.append(
            Curve(
                theta_deg=np.tile(theta, r_table[rows].shape[0])[kept],
                R=r[kept],
                sigma=None if sigma_table is None else sigma_table[rows].ravel()[kept],
                wavelength_nm=at,
                lines=np.repeat(lines[rows], per_row)[kept],
            )
        )
    return tuple(curves)


def _header_angles(path: Path, columns: list[Column], radians: bool | None) -> np.ndarray:
    """The angles the columns' names give, in degrees within [0, 90] (radians given,
    converted); names whose every angle lies below 1.6 look like radians and are refused,
    as a degrees column of such angles is."""
    angles = np.array([c.theta_deg for c in columns], dtype=float)
    bare = np.array([c.bare for c in columns])  # --radians: how to read a bare number
    if radians:
        angles = np.where(bare, np.degrees(angles), angles)
    for column, angle in zip(columns, angles, strict=True):
        if not 0 <= angle <= 90:
            raise MeasurementError(
                f"{path}, column {column.name}: angle {angle:g} is outside [0, 90] degrees"
            )
    if radians is None and 0 < angles.max() < RADIANS_BELOW:
        raise MeasurementError(
            f"{path}, columns {columns[0].name}...{columns[-1].name}: every angle lies within "
            f"[0, {angles.max():g}] degrees; looks like radians: use --radians (for names that "
            "are numbers) or name them R_<angle>rad"
        )
    return angles


def _no_values(path: Path, columns: tuple[Column, ...], at: float | None, lines: np.ndarray) -> str:
    """The refusal of a curve none of whose reflectance cells has a value."""
    names = " and ".join(c.name for c in columns)
    if columns[0].wavelength_nm is not None:  # a wide file's column
        return f"{path}, column {names}: no value (every cell is empty or nan); fill or remove it"
    if at is None:
        return f"{path}, column {names}: no value (every cell is empty or nan)"
    if len(lines) == 1:
        span = f"line {lines[0]}"
    elif lines[-1] - lines[0] == len(lines) - 1:  # contiguous rows (no blank line between)
        span = f"lines {lines[0]}-{lines[-1]}"
    else:  # a wavelength's rows interleaved with others'
        span = "lines " + ", ".join(map(str, lines[:4])) + (", ..." if len(lines) > 4 else "")
    return f"{path}, {span}: no reflectance at {at:g} nm (every {names} cell is empty or nan)"


def _groups(
    wavelength: np.ndarray | None,
) -> list[tuple[float, slice | np.ndarray]] | None:
    """The rows of each wavelength in file order, wavelengths in order of first appearance:
    slices where each wavelength's rows are contiguous (as instruments write them), else
    indices from a stable sort (which keeps file order within a wavelength)."""
    if wavelength is None:
        return None
    n = wavelength.size
    starts = np.flatnonzero(np.concatenate([[True], wavelength[1:] != wavelength[:-1]]))
    heads = wavelength[starts]
    if np.unique(heads).size == heads.size:
        bounds = zip(
            heads.tolist(), starts.tolist(), np.append(starts[1:], n).tolist(), strict=True
        )
        return [(w, slice(a, b)) for w, a, b in bounds]
    order = np.argsort(wavelength, kind="stable")
    ordered = wavelength[order]
    starts = np.flatnonzero(np.concatenate([[True], ordered[1:] != ordered[:-1]]))
    stops = np.append(starts[1:], n)
    # with a stable sort, a wavelength's first row in the sort is its first in the file
    groups: list[tuple[float, slice | np.ndarray]] = []
    for g in np.argsort(order[starts]).tolist():
        groups.append((float(ordered[starts[g]]), order[starts[g] : stops[g]]))
    return groups


def _notes(path: Path, header: _Header, ignored: list[str], layout: Layout) -> tuple[str, ...]:
    notes = []
    if header.skipped:
        notes.append(
            f"{path}: {line_span(header.skipped)} before the header on line {header.line} "
            "skipped (not data; "
            "--skip-rows N says how many lines to skip)"
        )
    if ignored:
        notes.append(
            f"{path}, line {header.line}: column(s) {', '.join(map(repr, ignored))} ignored "
            "(not a measurement column; --strict refuses them, --columns maps them)"
        )
    if layout.unused:
        notes.append(
            f"{path}: column(s) {', '.join(map(repr, layout.unused))} not read "
            f"(--polarization {layout.polarization})"
        )
    return tuple(notes)


def _empty_cells(path: Path, layout: Layout, values: dict[int, np.ndarray]) -> tuple[str, ...]:
    """One note counting the reflectance cells left empty (or ``nan``, ``NA``): not measured."""
    counts = [
        (c.name, int(np.isnan(values[c.index]).sum())) for r, _, _ in layout.curves for c in r
    ]
    counts = [(name, n) for name, n in counts if n]
    if not counts:
        return ()
    shown = ", ".join(f"{n} in {name}" for name, n in counts[:4])
    more = f" and {len(counts) - 4} other columns" if len(counts) > 4 else ""
    return (
        f"{path}: reflectance cells with no value ({shown}{more}): not measured, those "
        "points are not fitted",
    )


def _sigma_warnings(path: Path, layout: Layout, curve: Curve) -> list[str]:
    """Sigma larger than the spread of R itself: likely in other units than R."""
    if curve.sigma is None or curve.theta_deg.size < 3:
        return []
    measured = ~np.isnan(curve.R)
    r, sigma = curve.R[measured], curve.sigma[measured]
    spread = float(r.max() - r.min())  # np.ptp, without its overhead per curve
    if float(sigma.max()) <= spread:  # the median is no larger: no warning
        return []
    typical = float(np.median(sigma))
    if typical <= spread:
        return []
    at = "" if curve.wavelength_nm is None else f" at {curve.wavelength_nm:g} nm"
    return [
        f"{path}{at}: sigma (median {typical:.3g}) is larger than the spread of R itself "
        f"({spread:.3g}); sigma may be in the wrong units (percent? give the column as "
        "'sigma (%)')"
    ]
