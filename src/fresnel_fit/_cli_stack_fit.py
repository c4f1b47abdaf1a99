"""``fresnel-fit fit FILE... --stack STACK.toml``: the stack file's free parameters fitted to each
file, reflectance (``R``, or ``R_s`` and ``R_p``, with a wavelength per curve) or ellipsometry
(``psi_deg``, ``delta_deg``). Reading, printing and writing only: the fit is
:func:`fresnel_fit.stack.fit_stack`.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
from pathlib import Path
from typing import Any

from ._cli_common import (
    UsageError,
    format_value,
    plot_after_results,
    read_options,
    small_chi2_warning,
)
from ._read import read_measurements
from ._read_ellipsometry import Ellipsometry, is_ellipsometry, read_ellipsometry
from ._results_file import Input, resolved, write_results
from ._table import MeasurementError
from ._write import output_lock
from .stack import Stack
from .stack._fit import StackFit, fit_stack

__all__ = ["run"]

#: Options of ``fit`` that mean nothing with --stack (the stack file says what is fitted).
_REFUSED = {
    "dispersion": "--dispersion",
    "shared": "--shared",
    "resume": "--resume",
    "n_i": "--n-i",
}


def _check(args: argparse.Namespace) -> None:
    for name, option in _REFUSED.items():
        if getattr(args, name, None):
            extra = " (the stack's ambient is the incident medium)" if name == "n_i" else ""
            raise UsageError(f"{option} does not apply to --stack fits{extra}")
    if args.model != "auto":
        raise UsageError("--model does not apply to --stack fits: the stack file is the model")


def _read(args: argparse.Namespace, path: Path) -> Any:
    options = read_options(args)
    if is_ellipsometry(path, args.encoding):
        # a psi/Delta file has one format: a reading option given would be silently dropped
        for name, value in options.items():
            # every reading option's default is empty, false or (radians) None
            given = bool(value) or (name == "radians" and value is False)  # False: --degrees
            if given and name != "encoding":
                option = "--degrees" if value is False else "--" + name.replace("_", "-")
                raise UsageError(
                    f"{path}: {option} does not apply to a psi/Delta file, which is read in "
                    "its one format (columns theta_deg, wavelength_nm, psi_deg, delta_deg, in "
                    "degrees, or a Woollam export: docs/stacks.md)"
                )
        return read_ellipsometry(
            path, delta_convention=args.delta_convention, encoding=args.encoding
        )
    if args.delta_convention:
        raise UsageError(f"{path}: --delta-convention applies to psi/Delta files only")
    return read_measurements(path, **options)


def _options(args: argparse.Namespace) -> dict[str, Any]:
    """What made the fits, as a results file's ``# option`` lines: the stack file (its
    path and the SHA-256 of its bytes) and every option that changes a fitted value."""
    stack = Path(args.stack)
    return {
        "stack": str(stack.resolve()),
        "stack_sha256": hashlib.sha256(stack.read_bytes()).hexdigest(),
        "delta_convention": args.delta_convention,
        "free_scale": args.free_scale,
        "free_theta_offset": args.free_theta_offset,
        "max_steps": args.max_steps,
    }


def _input(path: str) -> Input:
    """The ``# input`` entry of a data file: its name, path, one fit, its bytes' digest."""
    return Input(path, resolved(path), 1, hashlib.sha256(Path(path).read_bytes()).hexdigest())


def _text(path: str, found: StackFit) -> None:
    points = f"{found.num_points} points"
    scored, solved, ruled_out = found.starts
    minima = "minimum" if solved == 1 else "minima"
    tried = f"{scored} starts scored, {solved} {minima} solved, {ruled_out} ruled out"
    print(f"{path}: stack fit of {found.kind} ({points}; {tried})")
    for name, value in found.values.items():
        err = found.stderr[name]
        print(f"  {name} = {format_value(value, err if math.isfinite(err) else None)}")
    if math.isfinite(found.chi2_dof):
        print(f"  chi2/dof = {found.chi2_dof:.3g} (p = {found.p_value:.2g})")
    elif math.isnan(found.p_value):
        print("  chi2/dof: not tested (no sigma in the file)")
    else:  # sigma given, but the stack overflows or gives no number at its fit
        print("  chi2/dof: not finite (the stack's values are not finite numbers at its fit)")
    print(f"  {found.message}" + (f": {found.reason}" if found.reason else ""))


def _row(path: str, found: StackFit) -> dict[str, Any]:
    row: dict[str, Any] = {"file": path, "kind": found.kind}
    for name, value in found.values.items():
        row[name] = value
        row[f"{name}_stderr"] = found.stderr[name]
    summary = found.summary()
    for key in ("chi2_dof", "p_value", "num_points", "converged", "misfit"):
        row[key] = summary[key]
    row["poorly_determined"] = found.poorly_determined
    row["ambiguous"] = found.ambiguous
    row["alternatives"] = "; ".join(
        " ".join(f"{k}={v:.6g}" for k, v in a.items()) for a in found.alternatives
    )
    row["message"], row["reason"] = found.message, found.reason
    return row


def run(args: argparse.Namespace) -> int:
    """Fit every file with the stack; exit 1 if a fit did not converge or is a misfit."""
    _check(args)
    try:
        stack = Stack.from_toml(Path(args.stack))
    except (OSError, ValueError) as error:
        raise UsageError(f"--stack: {error}") from None  # the reader names the file
    try:
        data = [(path, _read(args, Path(path))) for path in args.files]
    except MeasurementError as error:
        raise UsageError(str(error)) from None
    for path, measured in data:
        if args.free_scale and isinstance(measured, Ellipsometry):
            raise UsageError(
                f"{path}: --free-scale: psi and Delta are ratios of r_p to r_s, in which a "
                "detector's scale cancels; --free-theta-offset fits an angle offset"
            )
    for _, measured in data:  # what the readers skipped, converted or doubt, as `fit` says it
        for note in measured.notes:
            print(f"fresnel-fit fit: note: {note}", file=sys.stderr)
        for warning in getattr(measured, "warnings", ()):
            print(f"fresnel-fit fit: warning: {warning}", file=sys.stderr)
    fits = []
    for path, measured in data:
        try:
            found = fit_stack(
                stack,
                measured,
                free_scale=args.free_scale,
                free_theta_offset=args.free_theta_offset,
                max_steps=args.max_steps,
            )
            fits.append((path, found))
        except ValueError as error:  # named by its data file, as the readers' errors are
            text = str(error)
            raise UsageError(text if text.startswith(str(path)) else f"{path}: {text}") from None
    for words in filter(None, (small_chi2_warning(p, f.chi2_dof) for p, f in fits)):
        print(f"fresnel-fit fit: warning: {words}", file=sys.stderr)
    if args.json:
        summaries = [{"file": path, **found.summary()} for path, found in fits]
        print(json.dumps(summaries, indent=2, allow_nan=False))
    else:
        for path, found in fits:
            _text(path, found)
    if args.out is not None:
        with output_lock(args.out, wait=args.wait):
            write_results(
                args.out,
                [_row(p, f) for p, f in fits],
                inputs=args.files,
                options=_options(args),
                curves={p: _input(p) for p, _ in fits},
            )
    if args.plot is not None:
        from .stack._plot import plot_stack_fits

        panels = [(p, f, m) for (p, f), (_, m) in zip(fits, data, strict=True)]
        plot_after_results(args, lambda: plot_stack_fits(args.plot, panels))
    return 0 if all(f.converged and not f.misfit for _, f in fits) else 1
