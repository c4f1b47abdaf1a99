"""``fresnel-fit stack``: a stack file evaluated over a grid of angles and wavelengths.

R, T (or their s and p parts) and psi, Delta in degrees on the grid wavelengths x angles, every
array nested by wavelength, then angle. Free parameters of the file are evaluated at their
start values. Parsing, evaluation and printing only: the physics is :class:`fresnel_fit.Stack`.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
from pathlib import Path
from typing import Any

import jax
import numpy as np
from jax import Array

from ._cli_common import UsageError
from ._compile import jit
from ._results_file import resolved
from ._write import PNG, atomic_write_bytes, check_kind, check_output_path, output_lock
from .stack import Stack, ellipsometry
from .stack._models import _intensities

__all__ = ["MAX_TABLE_ROWS", "add_arguments", "parse_grid", "run"]

#: Rows of the text table at most; a larger grid prints a summary (every point: --out).
MAX_TABLE_ROWS = 40
POLARIZATIONS = ("unpolarized", "s", "p", "sp")
GRID_HELP = (
    "a list (0,30,60), a range START:STOP:STEP (STOP included where it falls on the grid: "
    "0:90:10 is 0, 10, ..., 90), or both (0,45:60:5)"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="STACK.toml", help="a stack file (docs/stacks.md)")
    parser.add_argument(
        "--theta-deg",
        default="0",
        metavar="GRID",
        help=f"angles of incidence in degrees, in [0, 90]: {GRID_HELP} (default: %(default)s)",
    )
    parser.add_argument(
        "--wavelength-nm",
        required=True,
        metavar="GRID",
        help="vacuum wavelengths in nm (> 0), written as --theta-deg",
    )
    parser.add_argument(
        "--polarization",
        choices=POLARIZATIONS,
        default="unpolarized",
        help="R and T of s, p or unpolarised light, or sp: R_s, R_p, T_s, T_p "
        "(default: %(default)s)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", metavar="PNG", help="draw R and T against angle (or as maps)")
    parser.add_argument(
        "--out",
        metavar="CSV",
        help="write every point as CSV (wavelength_nm,theta_deg,R,T,psi_deg,delta_deg), atomically",
    )


def parse_grid(text: str, option: str) -> np.ndarray:
    """The values of ``--theta-deg`` or ``--wavelength-nm``: numbers and ``START:STOP:STEP``
    ranges separated by commas, in the order given.

    >>> parse_grid("0:90:30,45", "--theta-deg").tolist()
    [0.0, 30.0, 60.0, 90.0, 45.0]
    >>> parse_grid("400:500:30", "--wavelength-nm").tolist()
    [400.0, 430.0, 460.0, 490.0]
    """
    values: list[float] = []
    for item in text.split(","):
        parts = item.strip().split(":")
        try:
            numbers = [float(p) for p in parts]
        except ValueError:
            raise UsageError(f"{option}: {item.strip()!r} is not a number; {GRID_HELP}") from None
        if not all(math.isfinite(x) for x in numbers):
            raise UsageError(f"{option}: {item.strip()!r} is not finite; give finite numbers")
        if len(numbers) == 1:
            values += numbers
        elif len(numbers) == 3:
            values += _range(item.strip(), numbers[0], numbers[1], numbers[2], option)
        else:
            raise UsageError(
                f"{option}: {item.strip()!r} is neither a number nor a range; {GRID_HELP}"
            )
    return np.asarray(values, dtype=np.float64)


#: Ranges hold this many points at most (a step far too small is a typing error).
MAX_RANGE = 1_000_000


def _range(item: str, start: float, stop: float, step: float, option: str) -> list[float]:
    if step <= 0 or stop < start:
        raise UsageError(f"{option}: range {item!r} needs STOP >= START and STEP > 0, e.g. 0:90:10")
    # the tolerance takes a STOP that lies on the grid up to rounding (0.3 = 0 + 3 * 0.1)
    count = math.floor((stop - start) / step + 1e-9) + 1
    if count > MAX_RANGE:
        raise UsageError(f"{option}: range {item!r} has {count:,} points; take a larger step")
    return [start + i * step for i in range(count)]


def _grids(args: argparse.Namespace) -> tuple[np.ndarray, np.ndarray]:
    theta = parse_grid(args.theta_deg, "--theta-deg")
    wavelength = parse_grid(args.wavelength_nm, "--wavelength-nm")
    if np.any((theta < 0) | (theta > 90)):
        worst = theta[(theta < 0) | (theta > 90)][0]
        raise UsageError(f"--theta-deg: {worst:g} is outside [0, 90] degrees; give angles there")
    if np.any(wavelength <= 0):
        worst = wavelength[wavelength <= 0][0]
        raise UsageError(f"--wavelength-nm: {worst:g} is not > 0; give wavelengths in nm")
    return theta, wavelength


#: The first bytes of the table --out writes (see _csv_text): such a file may be replaced.
TABLE_START = b"wavelength_nm,theta_deg,"
#: What each output option's existing file must begin with to be replaced, and its name.
_KINDS = {"out": (TABLE_START, "a stack table of fresnel-fit"), "plot": (PNG, "a PNG")}


def _check_outputs(args: argparse.Namespace) -> None:
    targets = {}
    for option in ("out", "plot"):
        value = getattr(args, option)
        if value is None:
            continue
        targets[option] = check_output_path(value, f"--{option}")
        if Path(args.file).exists() and resolved(value) == resolved(args.file):
            raise UsageError(f"--{option} {value}: refusing to write over the stack file")
        start, what = _KINDS[option]
        check_kind(targets[option], f"--{option}", (start,), what)
    if len(targets) == 2 and resolved(targets["out"]) == resolved(targets["plot"]):
        raise UsageError(f"--out and --plot both name {args.out}; give each its own file")


#: Grids are evaluated as lists of points padded to a power of two, at least these many: a new
#: length compiles anew, so grids of similar sizes (and runs, through the compilation cache)
#: share one program.
MIN_POINTS = 64
MIN_WAVELENGTHS = 16


def _padded(size: int, least: int) -> int:
    return max(least, 1 << (size - 1).bit_length())


@jit(static_argnames="incoherent")
def _points(
    cos: Array, wavelength_nm: Array, n: Array, thickness_nm: Array, incoherent: Any
) -> dict[str, Array]:
    """Every quantity of the command at a list of points, in one program: R and T of both
    polarisations from one evaluation (four public calls would each evaluate the stack)."""
    big_r, big_t = _intensities(cos, wavelength_nm, n, thickness_nm, incoherent)
    out = {"R_s": big_r[0], "R_p": big_r[1], "T_s": big_t[0], "T_p": big_t[1]}
    if incoherent is None:
        out["psi_deg"], out["delta_deg"] = ellipsometry(cos, wavelength_nm, n, thickness_nm)
    return out


def _evaluate(
    stack: Stack, theta: np.ndarray, wavelength: np.ndarray, polarization: str, origin: str
) -> dict[str, np.ndarray | None]:
    """``R``, ``T`` (or ``R_s`` ... ``T_p``), ``psi_deg``, ``delta_deg`` of shape
    ``(wavelengths, angles)``; psi and Delta None for a stack with incoherent layers."""
    size = theta.size * wavelength.size
    # padding repeats a given wavelength and takes normal incidence: values it cannot upset
    wl = np.resize(wavelength, _padded(wavelength.size, MIN_WAVELENGTHS))
    which = np.zeros(_padded(size, MIN_POINTS), dtype=np.intp)
    which[:size] = np.repeat(np.arange(wavelength.size), theta.size)
    cos = np.ones(which.size)
    cos[:size] = np.tile(np.cos(np.radians(theta)), wavelength.size)
    with jax.enable_x64(True):
        try:
            n = np.asarray(stack.indices(wl))
        except ValueError as error:  # a library material's range
            raise UsageError(f"--wavelength-nm: {origin}: {error}") from None
        try:
            stack.check_indices(wl, n, origin)
        except ValueError as error:
            raise UsageError(str(error)) from None
        found = _points(cos, wl[which], n[which], stack.thickness_nm(), stack.incoherent)
    grid = {k: np.asarray(v)[:size].reshape(wavelength.size, theta.size) for k, v in found.items()}
    out: dict[str, np.ndarray | None] = {}
    for quantity in ("R", "T"):
        s_, p_ = grid[f"{quantity}_s"], grid[f"{quantity}_p"]
        if polarization == "sp":
            out[f"{quantity}_s"], out[f"{quantity}_p"] = s_, p_
        else:
            out[quantity] = {"s": s_, "p": p_, "unpolarized": 0.5 * (s_ + p_)}[polarization]
    out["psi_deg"], out["delta_deg"] = grid.get("psi_deg"), grid.get("delta_deg")
    for name, value in out.items():
        if value is not None and not np.all(np.isfinite(value)):
            raise UsageError(
                f"{origin}: {name} is not a number on this grid (an index with n <= 0 or "
                "k < 0, or an absorbing ambient); check the file's media"
            )
    return out


def _where(values: np.ndarray, index: int, theta: np.ndarray, wavelength: np.ndarray) -> str:
    w, a = np.unravel_index(index, values.shape)
    return f"{values.flat[index]:.6g} at {wavelength[w]:g} nm, {theta[a]:g} deg"


def _print_text(
    args: argparse.Namespace,
    stack: Stack,
    theta: np.ndarray,
    wavelength: np.ndarray,
    values: dict[str, np.ndarray | None],
) -> None:
    shown = {k: v for k, v in values.items() if v is not None}
    layers = ", ".join(stack.labels[1:-1]) or "no layers"
    print(f"{args.file}: {layers}; {args.polarization} light")
    rows = theta.size * wavelength.size
    if rows > MAX_TABLE_ROWS:
        print(
            f"{wavelength.size} wavelengths x {theta.size} angles = {rows} points "
            f"(more than {MAX_TABLE_ROWS}: a summary; --out CSV writes every point)"
        )
        for name, value in shown.items():
            low, high = (
                _where(value, int(np.argmin(value)), theta, wavelength),
                _where(value, int(np.argmax(value)), theta, wavelength),
            )
            print(f"  {name:9}  min {low};  max {high}")
        return
    print(f"  {'wavelength_nm':>13} {'theta_deg':>9} " + " ".join(f"{k:>10}" for k in shown))
    for w, wl in enumerate(wavelength):
        for a, t in enumerate(theta):
            cells = " ".join(_cell_text(k, v[w, a]) for k, v in shown.items())
            print(f"  {wl:13g} {t:9g} {cells}")


def _cell_text(name: str, value: float) -> str:
    """A value as the table shows it: Delta in (-180, 180] as rounded (-179.99999 is shown
    180.0000, not -180.0000), and no -0 (the sign of a value that rounds to zero)."""
    digits = 4 if name.endswith("_deg") else 6
    shown = round(float(value), digits)
    if name == "delta_deg" and shown <= -180.0:
        shown += 360.0
    return f"{shown + 0.0:10.{digits}f}"  # + 0.0 turns -0.0 into 0.0


def _csv_text(
    theta: np.ndarray, wavelength: np.ndarray, values: dict[str, np.ndarray | None]
) -> str:
    shown = {k: v for k, v in values.items() if v is not None}
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["wavelength_nm", "theta_deg", *shown])
    for w, wl in enumerate(wavelength):
        for a, t in enumerate(theta):
            writer.writerow(
                [repr(float(wl)), repr(float(t))] + [repr(float(v[w, a])) for v in shown.values()]
            )
    return out.getvalue()


def _json(
    args: argparse.Namespace,
    theta: np.ndarray,
    wavelength: np.ndarray,
    values: dict[str, np.ndarray | None],
) -> str:
    record: dict[str, Any] = {
        "stack": args.file,
        "theta_deg": theta.tolist(),
        "wavelength_nm": wavelength.tolist(),
    }
    record.update({k: None if v is None else v.tolist() for k, v in values.items()})
    return json.dumps(record, allow_nan=False)


def run(args: argparse.Namespace) -> int:
    theta, wavelength = _grids(args)
    _check_outputs(args)
    try:
        stack = Stack.from_toml(Path(args.file))
    except ValueError as error:
        raise UsageError(str(error)) from None
    values = _evaluate(stack, theta, wavelength, args.polarization, args.file)
    if values["psi_deg"] is None:
        print(
            f"fresnel-fit stack: note: {args.file} has incoherent layers, for which psi and "
            "Delta are not defined: R and T only",
            file=sys.stderr,
        )
    if args.out is not None:
        # held over the write: a second run writing the same file is refused, not interleaved
        with output_lock(args.out):
            atomic_write_bytes(args.out, _csv_text(theta, wavelength, values).encode("utf-8"))
    if args.plot is not None:
        from .stack._plot import plot_stack

        drawn = {k: v for k, v in values.items() if k[0] in "RT" and v is not None}
        plot_stack(args.plot, theta, wavelength, drawn, title=f"{args.file}: {args.polarization}")
    if args.json:
        print(_json(args, theta, wavelength, values))
    else:
        _print_text(args, stack, theta, wavelength, values)
    return 0
