"""What every command shares: the error that means bad input, the reading options of files,
how a value and its error are printed, and the order of a fit's outputs. The verbs'
modules import these, never the CLI."""

from __future__ import annotations

import argparse
import contextlib
import math
import signal
import threading
from collections.abc import Callable, Iterator
from typing import Any

from ._write import OutputError

__all__ = [
    "UsageError",
    "format_value",
    "plot_after_results",
    "read_options",
    "small_chi2_warning",
]

#: chi2/dof below this, with sigma given, says sigma is far larger than the scatter.
CHI2_DOF_SMALL = 0.01


def small_chi2_warning(where: str, chi2_dof: float | None) -> str | None:
    """The warning of a fit whose chi2/dof is far below 1 (sigma in the wrong units or far
    too large, and the error bars with it), or None; None or NaN (no sigma) is none."""
    if chi2_dof is None or not chi2_dof < CHI2_DOF_SMALL:
        return None
    return (
        f"{where}: chi2/dof = {chi2_dof:.2g} < {CHI2_DOF_SMALL:g}; sigma may be in the wrong "
        "units (percent?) or far too large"
    )


class Interrupts:
    """Ctrl-C during a run. The handler raises KeyboardInterrupt as Python's does, and also
    remembers it: one that arrives inside a garbage-collector callback (JAX runs some) is
    swallowed there, and :meth:`check`, called between units of work, raises it again."""

    def __init__(self) -> None:
        self.seen = False

    def handler(self, signum: int, frame: Any) -> None:
        self.seen = True
        raise KeyboardInterrupt

    def check(self) -> None:
        if self.seen:
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def watching(self) -> Iterator[None]:
        """SIGINT handled here for the block (the main thread only, where signals land)."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        self.seen = False
        previous = signal.signal(signal.SIGINT, self.handler)
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, previous)


INTERRUPTS = Interrupts()


class UsageError(Exception):
    """Bad input: reported as one line on stderr with exit status 2."""


def plot_after_results(args: argparse.Namespace, draw: Callable[[], None]) -> None:
    """Draw ``--plot`` once ``--out`` is written: a plot that cannot be written says that
    the results file was (its own error speaks only of the plot)."""
    try:
        draw()
    except OutputError as error:
        if args.out is None:
            raise
        raise OutputError(f"{error}; the results were written to {args.out}") from None


def read_options(args: argparse.Namespace) -> dict[str, Any]:
    """The reading options of `fit` as keywords of read_measurements."""
    columns: dict[str, str] = {}
    for pair in (args.columns or "").split(","):
        if not pair.strip():
            continue
        ours, sep, theirs = pair.partition("=")
        if not sep or not ours.strip() or not theirs.strip():
            raise UsageError(f"--columns: expected NAME=HEADER pairs (theta_deg=AOI), got {pair!r}")
        columns[ours.strip()] = theirs.strip()
    if args.skip_rows < 0:
        raise UsageError(f"--skip-rows: must be at least 0, got {args.skip_rows}")
    return {
        "delimiter": args.delimiter,
        "decimal": args.decimal,
        "encoding": args.encoding,
        "columns": columns,
        "skip_rows": args.skip_rows,
        "percent": args.percent,
        "radians": True if args.radians else (False if args.degrees else None),
        "polarization": args.polarization,
        "strict": args.strict,
    }


def format_value(value: float, err: float | None) -> str:
    if err is None or not math.isfinite(err):
        return f"{value:.6g} ± undetermined"
    digits = max(0, min(12, 1 - math.floor(math.log10(err)))) if err > 0 else 12
    return f"{value:.{digits}f} ± {err:.2g}"
