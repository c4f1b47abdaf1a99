"""Reading J. A. Woollam's ASCII exports of psi and Delta (WVASE and CompleteEASE ``.dat``).

Layout: free text (a sample name), a ``VASEmethod[...]`` line, an ``Original[...]`` line,
a line naming the spectral unit (``nm``, ``eV``, ``um``, ``A``, ``1/cm``), then one point a
row, tab- or blank-separated. WVASE writes ``wavelength angle psi delta sigma_psi
sigma_delta``; CompleteEASE writes the same after a tag, ``E`` for psi and Delta, and other
rows for other quantities (``dPolE`` depolarisation, ``mm12`` Mueller elements, ``uR``
intensities), which are counted and skipped. The sigmas may be left off (four numbers a row).
Delta is in the instrument's Nebraska convention (``exp(+i omega t)``), which
:func:`fresnel_fit.read_ellipsometry` converts.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ._table import MeasurementError, Numbers, lines

__all__ = ["MARKER", "is_woollam", "woollam_columns"]

#: The line that marks a Woollam export, within its first MARKER_LINES lines.
MARKER = "VASEmethod["
MARKER_LINES = 20
#: The spectral units a file may name: lengths as nm per unit, energies and wavenumbers as
#: the product of nm and the unit.
_LENGTHS = {"nm": 1.0, "um": 1e3, "µm": 1e3, "μm": 1e3, "micron": 1e3, "microns": 1e3,
            "a": 0.1, "å": 0.1, "angstrom": 0.1, "angstroms": 0.1}  # fmt: skip
_INVERSE = {"ev": 1239.8419843320026, "1/cm": 1e7, "cm-1": 1e7}
_COLUMNS = ("wavelength_nm", "theta_deg", "psi_deg", "delta_deg", "sigma_psi", "sigma_delta")
#: A row's tag: a word, not a number (``nan`` and ``inf`` are cells to refuse, not tags).
_TAG = re.compile(r"[A-Za-z]\S*")
_NUMBER_WORDS = frozenset({"nan", "inf", "infinity"})
#: What a cell with a decimal comma needs here.
_COMMA_HINT = "Woollam exports use a decimal point"


def is_woollam(text: str) -> bool:
    """Whether a file's text is a Woollam export (its ``VASEmethod[`` line near the top)."""
    head = []
    for _, line in lines(text):
        if line.strip():
            head.append(line.strip())
        if len(head) == MARKER_LINES:
            break
    return any(line.startswith(MARKER) for line in head)


def woollam_columns(
    path: Path, text: str
) -> tuple[dict[str, np.ndarray], np.ndarray, tuple[str, ...]]:
    """The psi/Delta columns of a Woollam export (in nm and degrees, Delta as written), the
    line of each point, and notes on the rows skipped."""
    numbered = [(n, line.strip()) for n, line in lines(text) if line.strip()]
    marker = next(i for i, (_, line) in enumerate(numbered) if line.startswith(MARKER))
    at_unit, unit = _unit(path, numbered, marker)
    rows, skipped = _rows(path, numbered[at_unit + 1 :])
    if not rows:
        found = f" (only {_counted(skipped)})" if skipped else ""
        intensities = [tag for tag in skipped if tag[-1:] in "RT" and len(tag) <= 2]
        fix = (
            f"; its {', '.join(intensities)} rows (intensities) are not read: write them as "
            "columns theta_deg,wavelength_nm,R (docs/files.md)"
            if intensities
            else ""
        )
        raise MeasurementError(
            f"{path}: no psi/Delta rows after the unit on line {numbered[at_unit][0]}{found}{fix}"
        )
    table = np.array([values for _, values in rows])
    columns = {name: table[:, i] for i, name in enumerate(_COLUMNS[: table.shape[1]])}
    spectral = columns["wavelength_nm"]
    if np.any(spectral <= 0):  # refused in the file's unit, before it is converted
        i = int(np.flatnonzero(spectral <= 0)[0])
        raise MeasurementError(
            f"{path}, line {rows[i][0]}, column wavelength: {spectral[i]:g} {unit} must be > 0"
        )
    columns["wavelength_nm"] = _in_nm(unit, spectral)
    notes = (f"{path}: skipped {_counted(skipped)} (not psi and Delta)",) if skipped else ()
    return columns, np.array([line for line, _ in rows]), notes


def _unit(path: Path, numbered: list[tuple[int, str]], marker: int) -> tuple[int, str]:
    """The index of the unit line (the first after the marker that is not ``Original[``
    or another bracketed header) and its unit, one of :func:`_in_nm`'s."""
    for i in range(marker + 1, len(numbered)):
        line_number, line = numbered[i]
        if re.fullmatch(r"[^\[\]]+\[.*\]", line):  # Original[...], and other headers of its kind
            continue
        words = line.split()
        unit = words[0].casefold()
        if len(words) > 1 and words[1].casefold() == "trig":
            raise MeasurementError(
                f"{path}, line {line_number}: the Tan(Psi)/Cos(Delta) form ({line!r}) is not "
                "read; export Psi and Delta instead"
            )
        if len(words) == 1 and (unit in _LENGTHS or unit in _INVERSE):
            return i, words[0]  # as written, for messages
        raise MeasurementError(
            f"{path}, line {line_number}: expected the spectral unit (nm, eV, um, A or 1/cm) "
            f"after the {MARKER}...] header, got {line!r}"
        )
    raise MeasurementError(f"{path}: no spectral unit line after the {MARKER}...] header")


def _in_nm(unit: str, values: np.ndarray) -> np.ndarray:
    unit = unit.casefold()
    if unit in _LENGTHS:
        return np.asarray(values * _LENGTHS[unit])
    return np.asarray(_INVERSE[unit] / values)  # an energy or a wavenumber


def _rows(
    path: Path, numbered: list[tuple[int, str]]
) -> tuple[list[tuple[int, list[float]]], dict[str, int]]:
    """The psi/Delta rows (line, numbers) and the count of other rows by tag. Every psi/Delta
    row has as many numbers as the first (4, or 6 with the sigmas)."""
    number = Numbers(path, ".", "whitespace", _COMMA_HINT)
    rows: list[tuple[int, list[float]]] = []
    skipped: dict[str, int] = {}
    for line_number, line in numbered:
        cells = line.split()
        if _TAG.fullmatch(cells[0]) and cells[0].casefold().lstrip("+-") not in _NUMBER_WORDS:
            if cells[0] != "E":
                skipped[cells[0]] = skipped.get(cells[0], 0) + 1
                continue
            cells = cells[1:]
        where = f"{path}, line {line_number}"
        width = len(rows[0][1]) if rows else len(cells)
        if len(cells) not in (4, 6) or len(cells) != width:
            expected = f"{width}" if rows else "4 or 6"
            raise MeasurementError(
                f"{where}: expected {expected} numbers (wavelength, angle, psi, Delta"
                f"{', their sigmas' if width == 6 else ''}), found {len(cells)}"
            )
        named = zip(cells, _COLUMNS, strict=False)  # the first 4 or 6 names
        rows.append((line_number, [number(cell, where, name) for cell, name in named]))
    return rows, skipped


def _counted(skipped: dict[str, int]) -> str:
    return ", ".join(f"{n} {tag} row{'s' if n > 1 else ''}" for tag, n in skipped.items())
