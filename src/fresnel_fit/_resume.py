"""What ``--resume`` keeps of a results file and what it fits again.

A file is done when the results hold one row per curve it has now (the same wavelengths,
and the curve count its ``# input`` line recorded) and its bytes are those fitted (the
SHA-256 recorded there; a line without one, from an older version, cannot say so);
otherwise its rows are dropped and it is fitted again. Rows of
files not in this run are kept as they are. A results file made with other options is
refused: mixing its rows with this run's would give a table of two kinds.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ._results_file import Input, ResultsFile, ResultsFileError, resolved, wavelength_key

__all__ = ["ResumePlan", "plan_resume"]


@dataclass
class ResumePlan:
    """Rows and ``# input`` entries kept, the inputs to fit, and notes for the user."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    curves: dict[str, Input] = field(default_factory=dict)
    done: set[str] = field(default_factory=set)  # inputs (as named in this run) not refitted
    notes: list[str] = field(default_factory=list)


def _flag(name: str, value: Any) -> str:
    option = "--" + name.replace("_", "-")
    if isinstance(value, bool):
        return option if value else f"no {option}"
    return f"{option} {'(none)' if value is None else value}"


def check_options(results: ResultsFile, options: Mapping[str, Any]) -> None:
    """Refuse (one line) a results file made with other fit options than this run's."""
    for name, value in options.items():
        if name not in results.options:
            if value in (None, False):  # an option newer than the file, at its default
                continue
            raise ResultsFileError(
                f"{results.path}: made without {_flag(name, value)}; rerun without it, or use "
                "a new --out"
            )
        stored = results.options[name]
        if json.dumps(stored, default=str) != json.dumps(value, default=str):
            raise ResultsFileError(
                f"{results.path}, line {results.option_lines[name]}: made with "
                f"{_flag(name, stored)}, this run has {_flag(name, value)}; rerun with "
                f"{_flag(name, stored)}, or use a new --out"
            )


def plan_resume(
    results: ResultsFile | None,
    options: Mapping[str, Any],
    inputs: Sequence[tuple[str, Sequence[float | None], str]],
) -> ResumePlan:
    """Plan a resumed run over ``inputs`` (each: the name given, its curves' wavelengths,
    the SHA-256 of its bytes as read now)."""
    plan = ResumePlan()
    if results is None:
        return plan
    check_options(results, options)
    by_path = {entry.path: entry for entry in results.inputs.values()}
    rows_of: dict[str, list[dict[str, str]]] = {}
    for row in results.rows:
        rows_of.setdefault(row["file"], []).append(row)
    dropped: set[str] = set()
    for name, wavelengths, digest in inputs:
        entry = by_path.get(resolved(name))
        if entry is None:
            clash = results.inputs.get(name)
            if clash is not None:
                raise ResultsFileError(
                    f"{results.path}: {name!r} there is {clash.path}, but this run's {name} is "
                    f"{resolved(name)}; name this one by another path, or use a new --out"
                )
            continue
        have = sorted(wavelength_key(r["wavelength_nm"]) for r in rows_of.get(entry.file, []))
        want = sorted("" if w is None else repr(float(w)) for w in wavelengths)
        # no digest recorded (a file written before digests were): it cannot be told
        # unchanged, so it is fitted again, once
        changed = not entry.sha256 or (bool(digest) and entry.sha256 != digest)
        if have == want and entry.curves == len(wavelengths) and not changed:
            plan.done.add(name)
            continue
        dropped.add(entry.file)
        if have != want or entry.curves != len(wavelengths):
            why = f"{len(have)} of its {len(wavelengths)} curves are in {results.path}"
        elif not entry.sha256:
            why = f"{results.path} records no digest of it (an older version wrote it)"
        else:
            why = f"changed since {results.path} was written"
        plan.notes.append(f"{name}: {why}; fitting it again")
    for row in results.rows:
        if row["file"] not in dropped:
            plan.rows.append(row)
            plan.curves.setdefault(row["file"], results.inputs[row["file"]])
    return plan
