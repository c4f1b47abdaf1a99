"""The ``fit`` verb: measurement files to fits, tables, JSON, CSV and plots."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

from ._cli_common import (
    INTERRUPTS,
    UsageError,
    format_value,
    plot_after_results,
    read_options,
    small_chi2_warning,
)
from ._read import SCALE_TOLERANCE
from ._read_ellipsometry import is_ellipsometry
from ._report import advice, complete_record, flags
from ._results_file import (
    Input,
    ResultsFileError,
    check_replaceable,
    read_results,
    resolved,
)
from ._resume import ResumePlan, plan_resume
from ._write import PNG, check_kind, check_output_path, output_lock
from .fit._measurements import (
    AUTO_SHARED,
    CHOICES,
    MODELS,
    fit_measurements,
    predicted_reflectance,
)
from .io import MeasurementError, Measurements, read_measurements, write_results

FIT_MODELS = CHOICES


def _load(args: argparse.Namespace) -> list[Measurements]:
    """Read and check every input before anything is fitted or written."""
    if args.n_i is not None and not (math.isfinite(args.n_i) and args.n_i > 0):
        raise UsageError(f"--n-i: must be a finite number > 0, got {args.n_i:g}")
    inputs = [Path(f) for f in args.files]  # outputs were checked (_check_outputs)
    # a curve needs points for its own parameters; shared ones its file's points determine
    shared = set(_listed(args.shared))
    own = ["n", "k"] if args.model in ("conductor", "auto") else ["n"]
    nuisance = {"scale": args.free_scale, "theta_offset_deg": args.free_theta_offset}
    own += [name for name, on in nuisance.items() if on]
    needed = sum(name not in shared for name in own) or 1
    options = read_options(args)
    if args.free_scale:  # a detector's scale may put R above 1, and the fit frees it
        options["r_tolerance"] = SCALE_TOLERANCE
    loaded = []
    progress = _Progress(len(inputs), "reading")
    for i, path in enumerate(inputs):
        progress.update(i, path.name)
        if is_ellipsometry(path, args.encoding):
            raise UsageError(
                f"{path}: psi and Delta columns (an ellipsometry file): fit a layer stack to "
                "it with --stack STACK.toml (docs/stacks.md)"
            )
        data = read_measurements(path, **options)
        if args.n_i is not None and data.n_i_line is not None and data.n_i != args.n_i:
            raise MeasurementError(
                f"{path}, line {data.n_i_line}: n_i={data.n_i:g} in the file disagrees with "
                f"--n-i {args.n_i:g}"
            )
        # a curve's points must determine its own parameters, unless a dispersion fit
        # determines them from every wavelength at once
        for curve in data.curves if args.dispersion is None else ():
            if curve.theta_deg.size < needed:
                at = "" if curve.wavelength_nm is None else f" at {curve.wavelength_nm:g} nm"
                raise MeasurementError(
                    f"{path}, line {curve.lines[0]}: {curve.theta_deg.size} point(s){at}; "
                    f"the {args.model} model needs at least {needed}"
                )
        loaded.append(data)
    progress.done()
    for data in loaded:  # after every file is read: a refusal stays one line
        for note in data.notes:
            print(f"fresnel-fit fit: note: {note}", file=sys.stderr)
        for warning in data.warnings:
            print(f"fresnel-fit fit: warning: {warning}", file=sys.stderr)
    return loaded


def _small_chi2(record: dict[str, Any]) -> str | None:
    """The warning of a record whose chi2/dof is far below 1 (:func:`small_chi2_warning`)."""
    at = "" if record["wavelength_nm"] is None else f" at {record['wavelength_nm']:g} nm"
    return small_chi2_warning(f"{record['file']}{at}", record.get("chi2_dof"))


def _with_small_chi2(record: dict[str, Any]) -> dict[str, Any]:
    """``record`` with its small-chi2 warning among the file's warnings, if it has one."""
    words = _small_chi2(record)
    return record if words is None else {**record, "warnings": [*record["warnings"], words]}


def _warn_small_chi2(records: list[dict[str, Any]]) -> None:
    """Say each small-chi2 warning (the file's own warnings were said when it was read)."""
    for words in filter(None, map(_small_chi2, records)):
        print(f"fresnel-fit fit: warning: {words}", file=sys.stderr)


class _Progress:
    """A one-line progress bar on stderr, shown only when stdout is a terminal."""

    def __init__(self, total: int, verb: str) -> None:
        self.total, self.verb = total, verb
        self.on = total > 1 and sys.stdout.isatty()

    def update(self, done: int, name: str) -> None:
        if self.on:
            width = 30
            filled = width * done // self.total
            bar = "#" * filled + "-" * (width - filled)
            print(
                f"\r{self.verb} [{bar}] {done}/{self.total} {name[:30]:30}",
                end="",
                file=sys.stderr,
                flush=True,
            )

    def done(self) -> None:
        if self.on:
            print("\r" + " " * 80 + "\r", end="", file=sys.stderr, flush=True)


def _parameter_text(record: dict[str, Any]) -> str:
    """``name = value ± error`` per fitted parameter; ``k < limit (95 %)`` where k is
    consistent with 0."""
    parts = []
    for name in (*MODELS[record["model"]].names, "scale", "theta_offset_deg"):
        if name not in record or name in record.get("fixed", ()) or name == "f90":
            continue
        upper = record.get(f"{name}_upper_95")
        if upper is not None:
            parts.append(f"{name} < {upper:.3g} (95 %)")
        else:
            parts.append(f"{name} = {format_value(record[name], record.get(name + '_stderr'))}")
    return ", ".join(parts)


def _print_table(records: list[dict[str, Any]], curves: list[Any]) -> None:
    """The table of fits, then a line for each fit that is flagged (or has a note); each
    record's curve gives the angles that the advice of a poorly determined fit reads."""
    print(
        f"{'file':28} {'lambda_nm':>9}  {'model':10} {'parameters':44} {'chi2/dof':>9}  conv  "
        "steps  flags"
    )
    for r in records:
        wl = "-" if r["wavelength_nm"] is None else f"{r['wavelength_nm']:g}"
        conv = "yes" if r["converged"] else "NO"
        chi2 = "-" if r["chi2_dof"] is None else f"{r['chi2_dof']:.3g}"
        flagged = ", ".join(w for w in flags(r) if w != "not converged") or "-"
        print(
            f"{Path(r['file']).name:28} {wl:>9}  {r['model']:10} {_parameter_text(r):44} "
            f"{chi2:>9}  {conv:4}  {r['num_steps']:5d}  {flagged}"
        )
    if any(r["chi2_dof"] is None for r in records):
        print(
            "note: without sigma, chi-squared cannot be tested; "
            "errors are scaled by the residual variance"
        )
    for r, curve in zip(records, curves, strict=True):
        where = Path(r["file"]).name + (
            "" if r["wavelength_nm"] is None else f" at {r['wavelength_nm']:g} nm"
        )
        if not r["converged"]:
            print(f"error: {where}: fit did not converge ({r['message']})")
        if r["misfit"]:
            print(f"warning: {where}: misfit: {r['reason']}")
        elif r["ambiguous"]:
            print(f"warning: {where}: {r['reason']}")
        elif r["poorly_determined"]:
            tip = advice(r, curve.theta_deg)
            print(
                f"warning: {where}: poorly determined ({r['reason']}); do not read the values "
                "as precise" + (f" — {tip}" if tip else "")
            )
        elif r["reason"]:
            print(f"note: {where}: {r['reason']}")


#: Options of `fit` that change no fitted value: all others are recorded in --out's header.
NOT_FIT_OPTIONS = frozenset(
    {"command", "run", "files", "out", "plot", "json", "resume", "wait", "files_per_batch"}
)


def _fit_options(args: argparse.Namespace) -> dict[str, Any]:
    return {k: v for k, v in vars(args).items() if k not in NOT_FIT_OPTIONS}


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse, before any work, outputs that cannot be written and names that cannot be."""
    targets = {}
    inputs = [(name, "an input file") for name in args.files]
    if args.stack is not None:
        inputs.append((args.stack, "the stack file"))
    for option in ("out", "plot"):
        value = getattr(args, option)
        if value is None:
            continue
        targets[option] = check_output_path(value, f"--{option}")
        for name, what in inputs:
            if _same_file(value, name):
                raise UsageError(f"--{option} {value}: refusing to write over {what}")
        if option == "out" and not args.resume:  # --resume reads it, and says what it is
            check_replaceable(targets[option])
        if option == "plot":
            check_kind(targets[option], "--plot", (PNG,), "a PNG")
    if len(targets) == 2 and resolved(targets["out"]) == resolved(targets["plot"]):
        raise UsageError(
            f"--out and --plot both name {args.out}: the plot would replace the results; "
            "give each its own file"
        )
    seen: dict[str, str] = {}
    for name in args.files:
        try:
            name.encode("utf-8")
        except UnicodeEncodeError:
            shown = os.fsencode(name)
            raise UsageError(
                f"{shown!r}: the file name is not UTF-8, and results name their file; rename it"
            ) from None
        other = seen.setdefault(resolved(name), name)
        if other != name or args.files.count(name) > 1:
            raise UsageError(f"{name}: given twice (also as {other}); give each file once")


def _same_file(a: str, b: str) -> bool:
    """One file by two names (a link, a hard link, another spelling of its path)."""
    if resolved(a) == resolved(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist: not the same file
        return False


def _resume_plan(args: argparse.Namespace, data: list[Measurements]) -> ResumePlan:
    """Under the output's lock: what --out holds already, checked against this run."""
    out = Path(args.out)
    for stale in out.parent.glob(f".{out.name}.*.tmp"):  # left by a killed run; none is live
        stale.unlink(missing_ok=True)
    if not args.resume or not out.exists():
        return ResumePlan()
    try:
        plan = plan_resume(
            read_results(out),
            _fit_options(args),
            [(d.path, [c.wavelength_nm for c in d.curves], d.digest) for d in data],
        )
    except ResultsFileError as error:
        raise UsageError(f"--resume: {error}") from None
    for note in plan.notes:
        print(f"fresnel-fit fit: note: {note}", file=sys.stderr)
    return plan


def _listed(text: str | None) -> tuple[str, ...]:
    """The names of a comma-separated option (``--shared scale,n``)."""
    return tuple(n.strip() for n in (text or "").split(",") if n.strip())


def _shared_names(args: argparse.Namespace) -> tuple[str, ...]:
    """--shared as parameter names, checked against what the fit frees."""
    names = _listed(args.shared)
    if names and args.model == "auto":
        raise UsageError(f"--shared with --model auto: {AUTO_SHARED}")
    nuisance = {"scale": "--free-scale", "theta_offset_deg": "--free-theta-offset"}
    for name in names:
        option = nuisance.get(name)
        if option and not getattr(args, option[2:].replace("-", "_")):
            raise UsageError(f"--shared {name}: {name} is not fitted; add {option}")
        model = MODELS[args.model]
        fitted = [p.name for p in model.parameters if p.default is None] + list(nuisance)
        if name not in fitted:
            held = [p.name for p in model.parameters if p.default is not None]
            raise UsageError(
                f"--shared {name}: the {args.model} model fits {', '.join(fitted)}"
                + (f" ({', '.join(held)} held)" if held else "")
            )
    return names


def _fit_keywords(args: argparse.Namespace) -> dict[str, Any]:
    """The options of ``fit`` that per-wavelength and dispersion fits both take."""
    return {
        "n_i": args.n_i,
        "free_scale": args.free_scale,
        "free_theta_offset": args.free_theta_offset,
        "fixed": _fixed(args),
        "max_steps": args.max_steps,
    }


def _fixed(args: argparse.Namespace) -> dict[str, float]:
    """--fixed as ``{name: value}``; with --model auto (two models' names) refused."""
    held: dict[str, float] = {}
    for item in _listed(args.fixed):
        name, equals, text = item.partition("=")
        try:
            value = float(text) if equals and name.strip() else math.nan
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise UsageError(f"--fixed {item!r}: give NAME=VALUE, e.g. --fixed k=0")
        held[name.strip()] = value
    if not held or args.dispersion is not None:  # a dispersion fit checks its coefficients
        return held
    if args.model == "auto":
        raise UsageError("--fixed with --model auto: name the model whose parameters it holds")
    model = MODELS[args.model]
    for name, value in held.items():
        if name not in model.names:
            raise UsageError(
                f"--fixed {name}: the {args.model} model's parameters are {', '.join(model.names)}"
            )
        if not model.parameter(name).contains(value):
            raise UsageError(
                f"--fixed {name}={value:g}: outside the {args.model} model's domain of {name}, "
                f"{model.parameter(name).domain}"
            )
    # as the fit chooses them: a parameter with a default (Schlick's f90) is held unless given
    free = [p.name for p in model.parameters if p.name not in held and p.default is None]
    if not free:
        raise UsageError(
            f"--fixed holds every parameter of the {args.model} model: nothing is left to fit"
        )
    return held


def _dispersion_fit(args: argparse.Namespace, data: list[Measurements]) -> int:
    """``fit --dispersion``: one dispersion model over every wavelength of the files."""
    from .dispersion import fit_dispersion

    try:
        found = fit_dispersion(data, args.dispersion, **_fit_keywords(args))
    except ValueError as error:
        raise UsageError(str(error)) from None
    summary = {"file": ", ".join(d.path for d in data), **found.summary()}
    summary["warnings"] = [w for d in data for w in d.warnings]  # as every fit's record
    if args.json:
        print(json.dumps(summary, indent=2, allow_nan=False))
    else:
        print(f"{summary['file']}: {found.model.name} dispersion")
        for name, value in found.coefficients.items():
            err = found.stderr[name]
            if name not in found.free:
                print(f"  {name} = {value:.6g} (held)")
            else:
                print(f"  {name} = {format_value(value, err if math.isfinite(err) else None)}")
        if found.theta_offset is not None:
            value, err = found.theta_offset
            shown = format_value(value, err if math.isfinite(err) else None)
            print(f"  theta_offset_deg = {shown} (one for every curve)")
        chi2 = "n/a" if summary["chi2_dof"] is None else f"{summary['chi2_dof']:.3g}"
        print(f"  chi2/dof = {chi2}, AIC = {found.aic:.1f}, BIC = {found.bic:.1f}")
        if found.reason:
            print(f"  {found.reason}")
    if args.out is not None:
        rows = [
            {
                "wavelength_nm": float(w),
                "n": float(n),
                "n_stderr": float(ne),
                "k": float(k),
                "k_stderr": float(ke),
            }
            for w, n, ne, k, ke in zip(
                found.wavelength_nm, found.n, found.n_stderr, found.k, found.k_stderr, strict=True
            )
        ]
        unique = {row["wavelength_nm"]: row for row in rows}
        metadata = {"dispersion": found.model.name}
        words = flags(summary)
        if words:  # readers of the table refuse it unless flagged fits are allowed
            metadata["flags"] = ", ".join(words)
        write_results(
            args.out,
            [unique[w] for w in sorted(unique)],
            inputs=args.files,
            metadata=metadata,
            options=_fit_options(args),  # what made the table, and from which bytes
            curves={d.path: _input(d) for d in data},
        )
    if args.plot is not None:
        from .dispersion._plot import plot_dispersion

        title = f"{summary['file']}: {found.model.name}"
        plot_after_results(args, lambda: plot_dispersion(args.plot, found, title=title))
    # as for per-wavelength fits: a fit that did not converge, or a misfit, fails the run
    return 0 if found.converged and not found.misfit else 1


def run(args: argparse.Namespace) -> int:
    if args.resume and args.out is None:
        raise UsageError("--resume needs --out CSV (the results to resume)")
    if args.wait and args.out is None:
        raise UsageError("--wait needs --out CSV (the results it waits to write)")
    if args.files_per_batch < 1:
        raise UsageError(f"--files-per-batch: must be at least 1, got {args.files_per_batch}")
    if args.max_steps < 1:
        raise UsageError(f"--max-steps: must be at least 1, got {args.max_steps}")
    if args.stack is None and args.dispersion is None:  # those refuse --shared themselves
        _shared_names(args)
    _check_outputs(args)
    if args.stack is not None:
        from . import _cli_stack_fit

        return _cli_stack_fit.run(args)
    if args.delta_convention:
        raise UsageError("--delta-convention applies to psi/Delta files, fitted with --stack")
    try:
        data = _load(args)
    except MeasurementError as error:
        raise UsageError(str(error)) from None
    if args.dispersion is not None:
        if args.resume:
            raise UsageError("--resume: a dispersion fit is one fit of every file; rerun it")
        if args.shared:
            raise UsageError(
                "--shared does not apply to --dispersion fits: every coefficient is shared "
                "by every curve"
            )
        if args.model != "auto":
            raise UsageError(
                f"--model {args.model} does not apply to --dispersion fits: the dispersion "
                "model is the model"
            )
        if args.out is None:
            return _dispersion_fit(args, data)
        with output_lock(args.out, wait=args.wait):
            return _dispersion_fit(args, data)
    if args.out is None:
        return _fit_files(args, data, ResumePlan())
    # Held from reading --out to its last write: a second run would otherwise rewrite the
    # file from what it read before this one's rows were there.
    with output_lock(args.out, wait=args.wait):
        return _fit_files(args, data, _resume_plan(args, data))


def _fit_files(args: argparse.Namespace, data: list[Measurements], plan: ResumePlan) -> int:
    todo = [d for d in data if d.path not in plan.done]
    if args.resume:
        print(
            f"fresnel-fit fit: resuming {args.out}: {len(data) - len(todo)} of {len(data)} "
            "files already fitted",
            file=sys.stderr,
        )
    # Fit in groups of files; after each group the results file is rewritten atomically
    # with every row so far, so an interruption loses at most the group in progress.
    rows: list[dict[str, Any]] = list(plan.rows)
    curves: dict[str, Any] = dict(plan.curves)
    options = _fit_options(args)
    records: list[dict[str, Any]] = []
    progress = _Progress(len(todo), "fitting")
    for start in range(0, len(todo), args.files_per_batch):
        INTERRUPTS.check()  # a Ctrl-C swallowed during the last group stops the run here
        progress.update(start, todo[start].path)
        chunk = todo[start : start + args.files_per_batch]
        group = fit_measurements(
            chunk, args.model, shared=_shared_names(args), **_fit_keywords(args)
        )
        group = [_with_small_chi2(complete_record(r, args.model)) for r in group]
        records += group
        if args.out is not None:
            rows += [_csv_row(r) for r in group]
            curves.update({d.path: _input(d) for d in chunk})
            write_results(args.out, rows, inputs=args.files, options=options, curves=curves)
    progress.done()
    INTERRUPTS.check()
    _warn_small_chi2(records)
    if args.json:
        print(json.dumps(records, indent=2, allow_nan=False, default=_json_default))
    curves_fitted = [c for d in todo for c in d.curves]
    if not args.json and records:
        _print_table(records, curves_fitted)
    if args.plot is not None and records:
        plot_after_results(args, lambda: _plot(args.plot, records, curves_fitted))
    # a fit that did not converge, or whose model does not describe its data, fails the run
    return 0 if all(r["converged"] and not r["misfit"] for r in records) else 1


def _input(data: Measurements) -> Input:
    """The ``# input`` entry of a file fitted: its name, path, curves and bytes' digest."""
    return Input(data.path, resolved(data.path), len(data.curves), data.digest)


def _csv_row(record: dict[str, Any]) -> dict[str, Any]:
    """A record as one CSV row, its lists in cells without commas: ``fixed`` and ``shared``
    as names separated by spaces, ``alternatives`` as ``n=0.749 chi2=3.1; ...``, the
    file's ``warnings`` separated by `` | ``."""
    row = dict(record)
    row["fixed"] = " ".join(record.get("fixed", ()))
    row["shared"] = " ".join(record.get("shared", ()))
    row["warnings"] = " | ".join(record.get("warnings", ()))
    row["alternatives"] = "; ".join(
        " ".join(f"{k}={v:.6g}" for k, v in a.items() if v is not None)
        for a in record.get("alternatives", ())
    )
    return row


def _plot(path: str, records: list[dict[str, Any]], curves: list[Any]) -> None:
    from ._plot import MAX_PANELS, plot_fits

    panels: dict[str, dict[str, Any]] = {}
    for r, c in zip(records, curves, strict=True):
        panel = panels.setdefault(r["file"], {"title": Path(r["file"]).name, "curves": []})
        at = "" if r["wavelength_nm"] is None else f"{r['wavelength_nm']:g} nm: "
        panel["curves"].append(
            {
                "label": at + _parameter_text(r),
                "wavelength_nm": r["wavelength_nm"],
                "theta_deg": c.theta_deg,
                "R": c.R,
                "sigma": c.sigma,
                "flags": flags(r),
                "model_R": predicted_reflectance(r),
            }
        )
    if len(panels) > MAX_PANELS:
        print(
            f"fresnel-fit fit: note: --plot shows the first {MAX_PANELS} of {len(panels)} "
            "files; plot fewer files at a time to see the others",
            file=sys.stderr,
        )
    plot_fits(path, list(panels.values()))


def _json_default(value: Any) -> Any:
    raise TypeError(f"not JSON serialisable: {value!r}")
