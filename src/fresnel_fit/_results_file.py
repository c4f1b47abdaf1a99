"""The results file of ``fresnel-fit fit --out``: CSV rows under ``#`` header lines that
record how they were made, so that ``--resume`` can check them.

::

    # fresnel-fit results 1
    # option model="auto"                       <- one per fit option, the value as JSON
    # input {"file": "a.csv", "path": "/data/a.csv", "curves": 3, "sha256": "9f86d0..."}
    file,wavelength_nm,n_i,polarization,model,n,n_stderr,...
    a.csv,450.0,1.0,unpolarized,conductor,1.49,0.002,...

``file`` is the input as it was named; its ``# input`` line gives the resolved absolute path
(so a file named relatively, then absolutely, is one file), its number of curves (so a
file with fewer rows than curves is known to be incomplete) and the SHA-256 of its bytes as
fitted (so a file changed since is fitted again). Readers that skip ``#`` lines
(``ff.load_nk_csv``, ``pandas.read_csv(..., comment="#")``) read the rows as plain CSV.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._table import MeasurementError, decode
from ._write import OutputError, atomic_write_bytes

__all__ = [
    "Input",
    "ResultsFile",
    "ResultsFileError",
    "check_replaceable",
    "check_spectrum_rows",
    "read_results",
    "write_results",
]

SIGNATURE = "# fresnel-fit results 1"
_OPTION = "# option "
_INPUT = "# input "
_BOOLEAN = ("converged", "misfit", "ambiguous", "poorly_determined")
_INTEGER = ("num_points", "num_steps")
#: The flag columns of a row: one set says its fit is not a precise answer.
FLAG_COLUMNS = ("poorly_determined", "ambiguous", "misfit")
_NUMBER_SUFFIXES = ("_stderr", "_upper_95")
_NUMBERS = ("wavelength_nm", "n_i", "rms", "chi2_dof", "p_value", "condition")


class ResultsFileError(ValueError):
    """A results file that cannot be resumed; one line naming the file, line and fix."""


@dataclass(frozen=True)
class Input:
    """One input file of a results file: as named in the rows, resolved, its curve count,
    and the SHA-256 of its bytes as fitted ("" in files written before it was recorded)."""

    file: str
    path: str
    curves: int
    sha256: str = ""


@dataclass(frozen=True)
class ResultsFile:
    """A results file read back: header, rows (cells as text) and the line of each."""

    path: Path
    options: dict[str, Any]
    option_lines: dict[str, int]
    inputs: dict[str, Input]  # by ``file``
    fields: list[str]
    rows: list[dict[str, str]]
    lines: list[int]


def resolved(path: str | os.PathLike[str]) -> str:
    """The absolute path with links resolved: one name for one file."""
    return os.path.realpath(os.fspath(path))


def write_results(
    path: str | os.PathLike[str],
    results: Any,
    *,
    inputs: Iterable[str | os.PathLike[str]] = (),
    options: Mapping[str, Any] | None = None,
    curves: Mapping[str, int | Input] | None = None,
    metadata: Mapping[str, str] | None = None,
) -> None:
    """Write fit results as CSV, atomically: a temporary file in the same folder, renamed.

    Parameters
    ----------
    path
        Destination. It is never half-written: readers see the old file or the new one.
    results
        A :class:`~fresnel_fit.FitResult`, or a sequence of flat mappings (one per fit, as
        ``FitResult.records()`` or the CLI's ``--json`` give). Columns are the union of keys,
        in order of first appearance.
    inputs
        Measurement files of this run: writing over one of them is refused.
    options, curves
        The fit options and each input's number of curves (by its ``file`` value; or an
        :class:`Input`, which keeps a resolved path), written as ``#`` header lines for
        ``--resume`` to check.
    metadata
        ``# key=value`` lines (``ff.load_nk_csv`` reads them back as ``metadata``), such as
        a dispersion table's ``flags``.

    Raises
    ------
    OutputError
        The file cannot be written (disk full, read-only, no permission): it is unchanged.
    """
    target = Path(path)
    for source in inputs:
        if target.exists() and os.path.samefile(target, source):
            raise OutputError(f"{target}: refusing to write results over the input file")
    check_replaceable(target)
    records: Sequence[Mapping[str, Any]]
    records = results.records() if hasattr(results, "records") else list(results)
    text = format_results(records, options=options, curves=curves, metadata=metadata)
    try:
        data = text.encode("utf-8")
    except UnicodeEncodeError as error:
        shown = text[error.start : error.end].encode("utf-8", "surrogateescape")
        raise OutputError(
            f"{target}: a file name holds bytes that are not UTF-8 ({shown!r}); rename the file"
        ) from None
    atomic_write_bytes(target, data)


def check_replaceable(target: Path) -> None:
    """Refuse to replace a file that holds something other than results: a measurement
    (of another run) or any other data would be lost. Results of an earlier run (with or
    without their header), and an empty file, may be replaced."""
    try:
        with open(target, "rb") as f:
            start = f.read(len(SIGNATURE) + 3)
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError):
        return  # nothing there, or check_output_path's to refuse
    except OSError:
        return  # unreadable: writing it is refused or succeeds on its own terms
    start = start.removeprefix(b"\xef\xbb\xbf")
    if start and not start.startswith((SIGNATURE.encode(), b"file,")):  # a header, or a bare one
        raise OutputError(
            f"{target}: exists and is not a fresnel-fit results file (it does not start with "
            f"{SIGNATURE!r}), so writing would lose it; give another name or remove it first"
        )


def format_results(
    records: Sequence[Mapping[str, Any]],
    *,
    options: Mapping[str, Any] | None = None,
    curves: Mapping[str, int | Input] | None = None,
    metadata: Mapping[str, str] | None = None,
) -> str:
    """The text of a results file (see the module docstring)."""
    out = io.StringIO()
    out.write(SIGNATURE + "\n")
    for key, text in (metadata or {}).items():
        if "\n" in text or "\r" in text:
            raise ValueError(f"metadata {key!r}: one line, got {text!r}")
        out.write(f"# {key}={text}\n")
    for name, value in (options or {}).items():
        out.write(f"{_OPTION}{name}={json.dumps(value, default=str)}\n")
    for file, count in (curves or {}).items():
        item = count if isinstance(count, Input) else Input(file, resolved(file), count)
        entry: dict[str, Any] = {"file": item.file, "path": item.path, "curves": item.curves}
        if item.sha256:
            entry["sha256"] = item.sha256
        out.write(_INPUT + json.dumps(entry) + "\n")
    fields: dict[str, None] = {}
    for record in records:
        fields.update(dict.fromkeys(record))
    writer = csv.DictWriter(out, fieldnames=list(fields), lineterminator="\n")
    writer.writeheader()
    for record in records:
        writer.writerow({k: _cell(v) for k, v in record.items()})
    return out.getvalue()


def _cell(value: Any) -> Any:
    """A value as its cell: floats (numpy's too) as the shortest repr that reads back
    exactly, never as ``np.float64(0.25)``; numpy integers and booleans as Python's."""
    if value is None:
        return ""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return repr(float(value))
    return value


def read_results(path: str | os.PathLike[str]) -> ResultsFile:
    """Read a results file back and check that every row is whole and well-formed.

    Raises
    ------
    ResultsFileError
        One line naming the file and line: not a results file (or one written without the
        header), a header line that cannot be read, a row cut short (the last line without
        its end of line, or too few cells), a blank or garbled value, the same curve twice.
    """
    target = Path(path)
    try:
        text = target.read_bytes().decode("utf-8")
    except OSError as error:
        raise ResultsFileError(f"{target}: cannot read it ({error.strerror})") from None
    except UnicodeDecodeError as error:
        raise ResultsFileError(
            f"{target}: not UTF-8 text (offset {error.start}); it is damaged: write a new --out"
        ) from None
    lines = text.split("\n")
    if not lines[0].startswith(SIGNATURE):
        has_file = lines[0].split(",")[0] == "file"
        why = (
            "written without the options header that --resume checks"
            if has_file
            else "not a fresnel-fit results file (no 'file' column)"
        )
        raise ResultsFileError(f"{target}: {why}; rerun without --resume, or use a new --out")
    if lines[-1] != "":
        raise ResultsFileError(
            f"{target}, line {len(lines)}: cut short (no end of line): delete that line to "
            "refit its file, or rerun without --resume"
        )
    options: dict[str, Any] = {}
    option_lines: dict[str, int] = {}
    inputs: dict[str, Input] = {}
    number = 1
    for number, line in enumerate(lines[1:], start=2):
        if not line.startswith("#"):
            break
        _header_line(target, number, line, options, option_lines, inputs)
    else:
        raise ResultsFileError(f"{target}: no column header after the '#' lines")
    body = lines[number - 1 : -1]
    reader = csv.reader(body)
    try:
        fields = next(reader)
        rows, row_lines = _rows(target, number, fields, reader, inputs)
    except csv.Error as error:
        raise ResultsFileError(f"{target}, line {number + reader.line_num - 1}: {error}") from None
    return ResultsFile(target, options, option_lines, inputs, fields, rows, row_lines)


def _header_line(
    target: Path,
    number: int,
    line: str,
    options: dict[str, Any],
    option_lines: dict[str, int],
    inputs: dict[str, Input],
) -> None:
    where = f"{target}, line {number}"
    try:
        if line.startswith(_OPTION):
            name, _, value = line[len(_OPTION) :].partition("=")
            options[name] = json.loads(value)
            option_lines[name] = number
        elif line.startswith(_INPUT):
            entry = json.loads(line[len(_INPUT) :])
            item = Input(
                str(entry["file"]),
                str(entry["path"]),
                int(entry["curves"]),
                str(entry.get("sha256", "")),
            )
            if item.file in inputs and inputs[item.file].path != item.path:
                raise ResultsFileError(
                    f"{where}: input {item.file!r} is listed twice, as {inputs[item.file].path} "
                    f"and {item.path}; write a new --out"
                )
            inputs[item.file] = item
    except (ValueError, KeyError, TypeError) as error:
        if isinstance(error, ResultsFileError):
            raise
        raise ResultsFileError(
            f"{where}: damaged header line ({error}); write a new --out"
        ) from None


def _rows(
    target: Path, header_line: int, fields: list[str], reader: Any, inputs: dict[str, Input]
) -> tuple[list[dict[str, str]], list[int]]:
    if "file" not in fields or "model" not in fields:
        raise ResultsFileError(
            f"{target}, line {header_line}: no 'file' and 'model' columns; write a new --out"
        )
    rows: list[dict[str, str]] = []
    row_lines: list[int] = []
    seen: dict[tuple[str, str], int] = {}
    for cells in reader:
        number = header_line + reader.line_num - 1
        where = f"{target}, line {number}"
        if len(cells) != len(fields):
            raise ResultsFileError(
                f"{where}: expected {len(fields)} cells, found {len(cells)} (the row is cut "
                "short or damaged): delete the line to refit its file"
            )
        row = dict(zip(fields, cells, strict=True))
        _check_row(where, row, inputs)
        key = (inputs[row["file"]].path, wavelength_key(row["wavelength_nm"]))
        if key in seen:
            at = "" if not key[1] else f" at {row['wavelength_nm']} nm"
            raise ResultsFileError(
                f"{where}: repeats line {seen[key]} ({row['file']}{at}): delete one of them"
            )
        seen[key] = number
        rows.append(row)
        row_lines.append(number)
    return rows, row_lines


def wavelength_key(cell: str) -> str:
    return "" if not cell else repr(float(cell))


def _check_row(where: str, row: dict[str, str], inputs: dict[str, Input]) -> None:
    from .fit._measurements import MODELS  # late: the fitting code imports this package's io

    fix = "delete the line to refit its file"
    if row["file"] not in inputs:
        raise ResultsFileError(
            f"{where}, column file: {row['file']!r} has no '# input' line; {fix}"
        )
    model = MODELS.get(row["model"])
    if model is None:
        raise ResultsFileError(f"{where}, column model: unknown model {row['model']!r}; {fix}")
    for name, cell in row.items():
        required = name in model.names
        if required or name in _NUMBERS or name.endswith(_NUMBER_SUFFIXES):
            if cell == "" and not required:
                continue
            try:
                value = float(cell)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                shown = repr(cell) if cell else "an empty cell"
                raise ResultsFileError(f"{where}, column {name}: {shown} is not a number; {fix}")
            domain = _domain(model, name)
            if domain is not None and not domain[0](value):
                raise ResultsFileError(
                    f"{where}, column {name}: {cell} {domain[1]}: not a fit's value; {fix}"
                )
        elif name in _BOOLEAN and cell not in ("True", "False"):
            raise ResultsFileError(f"{where}, column {name}: {cell!r} is not True or False; {fix}")
        elif name in _INTEGER and not cell.isdigit():
            raise ResultsFileError(f"{where}, column {name}: {cell!r} is not a count; {fix}")


@functools.lru_cache(maxsize=256)
def _domain(model: Any, name: str) -> tuple[Callable[[float], bool], str] | None:
    """A column's allowed values and the words of its refusal: a parameter's domain (the
    model's, or a nuisance parameter's), an error bar's, or a positive quantity's. Cached:
    it is asked for every cell of a file."""
    from .fit._model import SCALE, THETA_OFFSET  # late, as MODELS in _check_row

    parameters = {p.name: p for p in (*model.parameters, SCALE, THETA_OFFSET)}
    if name in parameters:
        p = parameters[name]
        return (lambda v: bool(p.contains(v)[()])), f"lies outside {p.domain}"
    if name.endswith(_NUMBER_SUFFIXES) or name in ("rms", "chi2_dof"):
        return (lambda v: v >= 0), "is negative"
    if name in ("wavelength_nm", "n_i"):
        return (lambda v: v > 0), "is not above 0"
    return None


def check_spectrum_rows(
    path: str | os.PathLike[str], *, allow_flagged: bool = False, encoding: str | None = None
) -> None:
    """Refuse (one line) a results file whose rows cannot make an n, k spectrum: a row
    without a wavelength (a single-wavelength measurement), or, unless ``allow_flagged``,
    a row whose fit was flagged or a dispersion table whose fit was. Other files, and
    damage, are left to the reader.
    """
    try:
        text = decode(Path(path), encoding)
    except MeasurementError:  # the reader says why, in its words
        return
    lines = text.splitlines()
    for number, line in enumerate(lines, start=1):
        # a dispersion fit's table (fit --dispersion --out): its flags in a header line
        if line.startswith("# flags=") and line[len("# flags=") :].strip() and not allow_flagged:
            raise ResultsFileError(
                f"{path}, line {number}: the fit these n, k come from is flagged "
                f"({line[len('# flags=') :].strip()}): they are not a precise answer; refit "
                "it, or add --allow-flagged"
            )
    numbered = [
        (number, line)
        for number, line in enumerate(lines, start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    try:
        table = list(csv.reader(line for _, line in numbered))
    except csv.Error:
        return
    if not table or "model" not in table[0] or "wavelength_nm" not in table[0]:
        return
    fields = table[0]
    for (number, _), cells in zip(numbered[1:], table[1:], strict=True):
        row = dict(zip(fields, cells, strict=False))
        where = f"{path}, line {number}"
        if not row.get("wavelength_nm", "").strip():
            raise ResultsFileError(
                f"{where}, column wavelength_nm: a fit without a wavelength (a single-"
                "wavelength measurement); colour needs n, k at several wavelengths: fit a "
                "file with a wavelength_nm column"
            )
        words = [name.replace("_", " ") for name in FLAG_COLUMNS if row.get(name) == "True"]
        if row.get("warnings", "").strip():  # the file was read with doubts
            words.append(f"read with warnings: {row['warnings'].strip()}")
        if words and not allow_flagged:
            raise ResultsFileError(
                f"{where}: the fit at {row['wavelength_nm']} nm is flagged ({', '.join(words)}): "
                "its n, k are not a precise answer; refit it, or add --allow-flagged"
            )
