"""Reading measurement files and writing fit results.

Measurement files
-----------------
Text, one header row, then one row per point::

    # gold, 550 nm, from air       <- comments start with '#'; 'n_i=<value>' sets the
    # n_i=1.0                         incident medium (default 1)
    theta_deg,R,sigma
    0,0.8369,0.001
    ...

Text: UTF-8 (with or without a BOM), UTF-16 with a BOM (Excel's "Unicode text"), or any
encoding given (``encoding="latin-1"``); LF, CRLF or CR-only line endings.

Delimiter: tab, semicolon, comma or whitespace, detected from the header (tried in that
order) or given (``delimiter=``). Decimal mark: ``.``, or ``,`` when given (``decimal=","``)
or when a semicolon- or tab-separated file writes its numbers so; one mark per file. Cells
are plain decimals (ASCII digits, one mark, an exponent): ``1_0``, ``٤٥`` and ``４５`` are
refused, not read as numbers. Quoted cells and a delimiter ending every line are accepted.

Header: the first line that names an angle column and a reflectance column. Lines before it
that are neither (instrument metadata) are skipped with a note; ``skip_rows=N`` skips N
lines and takes the next as the header. A row of units right after the header (``deg,%,%``)
gives the columns' units; it must agree with units in the names.

Columns (names case-insensitive, units in the name as ``_unit``, `` (unit)``, `` [unit]``
or ``/unit``; ``columns={"theta_deg": "AOI"}`` maps other names):

- angle: ``theta_deg``, ``theta``, ``angle``, ``aoi``, ``theta (deg)``, ``angle_deg`` in
  degrees in [0, 90]; ``theta_rad`` (or ``radians=True``) in radians, converted;
- reflectance: ``R``/``reflectance`` (unpolarised), or ``R_s``/``Rs`` and ``R_p``/``Rp``;
  fractions within [0, 1] up to ``R_TOLERANCE``; ``R (%)``, ``R_percent`` (or
  ``percent=True``) in percent, converted; one of ``R_s``, ``R_p`` alone is an s- or
  p-polarised file, and ``polarization="s"`` or ``"p"`` reads an ``R`` column as such;
- ``sigma``/``uncertainty``/``error`` with ``R`` (or ``sigma_s`` and ``sigma_p`` with
  ``R_s`` and ``R_p``), > 0, in the units of its reflectance unless its name gives others;
- ``wavelength_nm``, ``wavelength (nm)``, ``lambda_nm`` (> 0), or ``wavelength_um``,
  ``wavelength (µm)``, converted: rows are grouped by wavelength, one curve per wavelength;
- wide files: ``theta_deg,R_450,R_550`` or ``theta_deg,450,550 nm`` (with ``sigma_450``,
  ... optionally): one curve per wavelength column; or one column per angle beside a
  wavelength column, ``wavelength_nm,R_20deg,R_40deg`` or ``wavelength_nm,20°,40°`` (a bare
  number up to 90 is an angle there; ``sigma_20deg``, ... optionally): one curve per
  wavelength, a point per angle column;
- metadata after the data (a blank line, then a line whose first column read holds text,
  as a Cary's CSV export ends): skipped with a note; a data row after it is refused.

Other columns are ignored with a note (``strict=True`` refuses them).

A reflectance cell that is empty, ``nan``, ``NA`` or ``#N/A`` was not measured (an
instrument that measures s and p at different angles): that point is left out, its sigma
cell is ignored, and a note counts such cells; a row of delimiters only is blank. An empty
angle, wavelength, or sigma beside a measured R is refused.

Refused as misread (one line naming the file, the column and the fix): a degrees column
whose every angle lies below 1.6 ("looks like radians: use --radians or name the column
theta_rad"); fractions above 1.02 where every value lies within [0, 100] ("looks like
percent: use --percent"); wavelengths below 10 in a nm column ("looks like µm"). Sigma
larger than the spread of R in a curve is kept, with a warning that its units may be wrong.

Every problem raises :class:`MeasurementError` with one line that names the file, the line
and, where there is one, the column. docs/files.md lists each accepted shape and refusal.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._read import MICRONS_BELOW, R_TOLERANCE, Curve, Measurements, read_measurements
from ._read_ellipsometry import Ellipsometry, EllipsometryCurve, read_ellipsometry
from ._results_file import FLAG_COLUMNS
from ._results_file import write_results as write_results  # written atomically, with a header
from ._table import MeasurementError, Numbers, check_names, decode, lines, split

__all__ = [
    "R_TOLERANCE",
    "Curve",
    "Ellipsometry",
    "EllipsometryCurve",
    "MeasurementError",
    "Measurements",
    "NKData",
    "load_nk_csv",
    "read_ellipsometry",
    "read_measurements",
    "write_results",
]


def _split(
    path: Path, text: str, on_comment: Callable[[int, str], None]
) -> tuple[list[str] | None, int, str, list[tuple[int, list[str]]]]:
    """Header cells, its line, the delimiter its line shows (tab, semicolon, comma, else
    whitespace), and the data rows (line, cells); comments go to on_comment. A delimiter
    ending the header (a spreadsheet's trailing one) ends every row: that empty cell is
    dropped."""
    header: list[str] | None = None
    header_line, delimiter = 0, ","
    rows: list[tuple[int, list[str]]] = []
    for number, line in lines(text):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            on_comment(number, stripped)
            continue
        if header is None:
            bare = re.sub(r'"[^"]*"', "", stripped)  # a quoted name may hold any delimiter
            delimiter = next((d for d in ("\t", ";", ",") if d in bare), "whitespace")
            header, header_line = split(stripped, delimiter), number
            continue
        # a tab at a row's end delimits an empty cell (the line's strip took it)
        cells = split(line.strip(" \r\n") if delimiter == "\t" else stripped, delimiter)
        if header and header[-1] == "" and cells and cells[-1] == "":
            cells = cells[:-1]
        rows.append((number, cells))
    if header and header[-1] == "":
        header = header[:-1]
    return header, header_line, delimiter, rows


#: Wavelengths "in µm" of this many µm or more are nm: no n, k table starts in the far
#: infrared at 100 µm.
NANOMETRES_FROM = 100.0
#: A wavelength column's names (case-insensitive) and units, as the factor to nm.
_WAVELENGTH_NAMES = ("wavelength", "wavelength_nm", "lambda", "wl")
_LENGTH_UNITS = {"nm": 1.0, "um": 1000.0, "µm": 1000.0, "μm": 1000.0, "micron": 1000.0}
_UNIT = re.compile(r"(.+?)\s*(?:[(\[]\s*(.*?)\s*[)\]]|/\s*(\S+))")


def _nk_name(cell: str) -> tuple[str, float]:
    """The column a header cell names (case-insensitive, spaces or dashes as ``_``) and,
    for the wavelength, the factor from its unit (in brackets, after a slash, or a suffix:
    ``Wavelength (µm)``, ``wavelength_um``) to nm."""
    text, unit = cell.strip().casefold(), None
    match = _UNIT.fullmatch(text)
    if match:
        text, unit = match.group(1), match.group(2) or match.group(3)
    text = re.sub(r"[\s\-]+", "_", text)
    for suffix in ("um", "µm", "μm", "micron"):
        if unit is None and text.endswith("_" + suffix):
            text, unit = text[: -len(suffix) - 1], suffix
    if text in _WAVELENGTH_NAMES and (unit or "nm") in _LENGTH_UNITS:
        return "wavelength_nm", _LENGTH_UNITS[unit or "nm"]
    known = unit is None and text in ("n", "k", "n_stderr", "k_stderr", *FIT_RESULT_COLUMNS)
    return text if known else cell.strip(), 1.0  # an unknown name is refused as written


# --- spectral n, k files ----------------------------------------------------------------------
#: Columns of a ``fresnel-fit fit --out`` file besides wavelength_nm, n and k: such a file is
#: read as an n, k spectrum (every row must be a converged fit of one file).
FIT_RESULT_COLUMNS = (
    "file", "n_i", "polarization", "model", "n_stderr", "k_stderr", "rms", "chi2_dof",
    "condition", "num_points", "num_steps", "converged", "poorly_determined", "message",
    "reason", "f0", "f0_stderr", "f90", "f90_stderr", "fixed", "p_value", "misfit",
    "ambiguous", "alternatives", "n_upper_95", "k_upper_95", "scale", "scale_stderr",
    "theta_offset_deg", "theta_offset_deg_stderr", "shared", "nk_correlation", "warnings",
)  # fmt: skip
_META = re.compile(r"^#\s*([A-Za-z_]+)\s*=\s*(.*)$")


@dataclass(frozen=True)
class NKData:
    """A spectral complex index ``n + ik`` read from a file, sorted by wavelength."""

    path: str
    wavelength_nm: np.ndarray
    n: np.ndarray
    k: np.ndarray
    metadata: dict[str, str]  # '# key=value' comment lines
    #: Why the fits these values come from are not a precise answer, one line each (a
    #: results file's flagged rows, a dispersion table's ``# flags=``); empty when clean.
    flags: tuple[str, ...] = ()
    #: What was assumed in reading, one line each (no k column: k = 0).
    notes: tuple[str, ...] = ()


#: Said where a file has no k column: right for glass, wrong for a metal whose k was left out.
NO_K_NOTE = "no k column: k = 0 at every wavelength (a medium that absorbs nothing)"


def load_nk_csv(path: str | os.PathLike[str], *, encoding: str | None = None) -> NKData:
    """Read and validate a ``wavelength_nm,n,k`` CSV file (``k`` optional, default 0):
    UTF-8 or UTF-16 with a byte-order mark, else ``encoding`` (``"latin-1"``).

    Comment lines start with ``#``; ``# key=value`` lines are kept as metadata (the library
    files carry their provenance so). The file written by ``fresnel-fit fit --out`` is
    accepted too: its other columns are ignored, and every row must be a converged
    dielectric or conductor fit of the same input file.

    Raises
    ------
    MeasurementError
        One line naming the file, line and column: empty, binary or non-UTF-8 files, a
        missing header, missing, unknown or duplicate columns, ragged rows, non-numeric or
        non-finite cells, wavelength <= 0, n <= 0, k < 0, a wavelength given twice, a row
        of a fit that did not converge or has no n, a file with no data rows.
    """
    path = Path(path)
    text = decode(path, encoding)
    metadata: dict[str, str] = {}

    def comment(number: int, stripped: str) -> None:
        match = _META.match(stripped)
        if match:
            metadata[match.group(1)] = match.group(2).strip()

    cells_read, header_line, delimiter, rows = _split(path, text, comment)
    if cells_read is None:
        raise MeasurementError(f"{path}: no header row and no data (only comments)")
    # a decimal comma where the cells are not separated by commas (detected from the rows)
    commas = delimiter == "whitespace" and any("," in c for _, cells in rows for c in cells)
    decimal = "," if commas else None if delimiter in (";", "\t") else "."
    hint = "a decimal comma? separate the cells by semicolons or tabs"
    _number = Numbers(path, decimal, delimiter, comma_hint=hint)
    named = [_nk_name(cell) for cell in cells_read]
    header = [name for name, _ in named]
    to_nm = dict(named).get("wavelength_nm", 1.0)
    where = f"{path}, line {header_line}"
    fit_file = "model" in header
    nk_columns = ("wavelength_nm", "n", "k")
    # n_stderr, k_stderr: the bands of a dispersion fit (fit --dispersion --out)
    allowed = (
        (*nk_columns, *FIT_RESULT_COLUMNS) if fit_file else (*nk_columns, "n_stderr", "k_stderr")
    )
    check_names(where, header, allowed, nk_columns)
    for required in ("wavelength_nm", "n"):
        if required not in header:
            raise MeasurementError(f"{where}: missing column {required!r}")
    if not rows:
        raise MeasurementError(f"{path}: no data rows after the header on line {header_line}")
    col = {name: i for i, name in enumerate(header)}
    wavelength, n, k, lines = [], [], [], []
    files: dict[str, int] = {}
    flags = []
    for number, cells in rows:
        at = f"{path}, line {number}"
        if len(cells) != len(header):
            hint = ""
            if delimiter == "," and len(cells) > len(header):
                hint = "; decimal commas? separate the cells by semicolons"
            raise MeasurementError(
                f"{at}: expected {len(header)} cells ({','.join(cells_read)}), "
                f"found {len(cells)}{hint}"
            )
        if fit_file:
            model = cells[col["model"]]
            if model not in ("dielectric", "conductor"):
                raise MeasurementError(f"{at}, column model: a {model!r} fit has no n, k")
            if "converged" in col and cells[col["converged"]] != "True":
                raise MeasurementError(f"{at}, column converged: this fit did not converge")
            if "file" in col:
                files.setdefault(cells[col["file"]], number)
        w = _number(cells[col["wavelength_nm"]], at, "wavelength_nm") * to_nm
        index = _number(cells[col["n"]], at, "n")
        k_cell = cells[col["k"]] if "k" in col else ""
        ext = 0.0 if ("k" not in col or (fit_file and not k_cell)) else _number(k_cell, at, "k")
        if fit_file:
            words = [name.replace("_", " ") for name in FLAG_COLUMNS if _cell(cells, col, name)]
            if words:
                flags.append(f"line {number}: the fit at {w:g} nm is flagged ({', '.join(words)})")
        if not w > 0:
            raise MeasurementError(f"{at}, column wavelength_nm: must be > 0, got {w:g}")
        if not index > 0:
            raise MeasurementError(f"{at}, column n: must be > 0, got {index:g}")
        if not ext >= 0:
            raise MeasurementError(f"{at}, column k: must be >= 0 (index n + ik), got {ext:g}")
        wavelength.append(w)
        n.append(index)
        k.append(ext)
        lines.append(number)
    if len(files) > 1:
        first, second = list(files.items())[:2]
        raise MeasurementError(
            f"{path}, line {second[1]}, column file: fits of {len(files)} input files "
            f"({first[0]}, {second[0]}, ...); an n, k spectrum needs those of one"
        )
    if to_nm == 1.0 and max(wavelength) < MICRONS_BELOW:
        raise MeasurementError(
            f"{path}, column wavelength_nm: every wavelength is below {MICRONS_BELOW:g} nm "
            f"({min(wavelength):g}-{max(wavelength):g}): in µm? name the column wavelength_um"
        )
    if to_nm > 1.0 and min(wavelength) >= NANOMETRES_FROM * to_nm:
        raise MeasurementError(
            f"{path}, column wavelength: every wavelength is {NANOMETRES_FROM:g} µm or more "
            f"({min(wavelength) / to_nm:g}-{max(wavelength) / to_nm:g} µm): in nm? name the "
            "column wavelength_nm"
        )
    order = np.argsort(wavelength, kind="stable")
    w_sorted = np.asarray(wavelength)[order]
    repeated = np.flatnonzero(np.diff(w_sorted) == 0)
    if repeated.size:
        a, b = sorted((lines[order[repeated[0]]], lines[order[repeated[0] + 1]]))
        raise MeasurementError(
            f"{path}, line {b}, column wavelength_nm: {w_sorted[repeated[0]]:g} nm is also on "
            f"line {a}"
        )
    if metadata.get("flags"):  # a dispersion fit's table (fit --dispersion --out)
        model = metadata.get("dispersion", "dispersion")
        flags.append(f"the {model} fit is flagged ({metadata['flags']})")
    return NKData(
        path=str(path),
        wavelength_nm=w_sorted,
        n=np.asarray(n)[order],
        k=np.asarray(k)[order],
        metadata=metadata,
        flags=tuple(flags),
        notes=() if "k" in col else (NO_K_NOTE,),
    )


def _cell(cells: list[str], col: Mapping[str, int], name: str) -> bool:
    """A results row's flag column is set."""
    return name in col and cells[col[name]] == "True"
