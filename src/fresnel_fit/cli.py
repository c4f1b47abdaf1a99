"""The ``fresnel-fit`` command: its parser, and the verbs' entry points (each verb lives in
a module of its own)."""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import jax

from . import _cli_error, _cli_fit, _cli_show
from ._cli_common import INTERRUPTS, UsageError
from ._cli_error import ERROR_JSON_KEYS
from ._cli_fit import FIT_MODELS
from ._cli_show import TABLE_ANGLES_DEG, TABLE_WAVELENGTH_NM
from ._read_ellipsometry import DELTA_CONVENTIONS
from ._write import OutputError
from .io import MeasurementError

if TYPE_CHECKING:
    from _typeshed import SupportsWrite

__all__ = ["ERROR_JSON_KEYS", "build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    """argparse's parser, but text it cannot write (``--help`` or ``--version`` to a full
    disk) is one line and exit 2, where argparse drops the error and exits 0."""

    def _print_message(self, message: str, file: SupportsWrite[str] | None = None) -> None:
        target = file or sys.stderr
        try:
            target.write(message)
            getattr(target, "flush", lambda: None)()
        except OSError as error:
            if target is sys.stdout:
                _silence_stdout()
            why = error.strerror or str(error)
            with contextlib.suppress(OSError):  # stderr itself may be what failed
                print(f"fresnel-fit: error: cannot write the output ({why})", file=sys.stderr)
            raise SystemExit(2) from None


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="fresnel-fit",
        description="Exact, differentiable Fresnel reflectance and material fitting.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    table = commands.add_parser(
        "table", help="Schlick against exact reflectance for BK7 glass and gold"
    )
    table.add_argument(
        "--theta-deg",
        type=float,
        nargs="+",
        default=list(TABLE_ANGLES_DEG),
        metavar="DEG",
        help="angles of incidence in degrees (default: %(default)s)",
    )
    table.set_defaults(run=_cli_show.table_command)

    fit = commands.add_parser(
        "fit",
        help="fit F0, an IOR or n + ik to reflectance CSV files",
        description="Fit each file (and each wavelength in it) and print the results.",
    )
    fit.add_argument("files", nargs="+", metavar="FILE", help="measurement CSV files")
    fit.add_argument(
        "--model",
        choices=FIT_MODELS,
        default="auto",
        help="schlick (F0), dielectric (n), conductor (n, k), or auto: a dielectric where k "
        "is consistent with 0 and bounded (default: %(default)s)",
    )
    fit.add_argument(
        "--stack",
        metavar="STACK.toml",
        help="fit the parameters a stack file marks free (docs/stacks.md) to reflectance "
        "or ellipsometry files (psi_deg, delta_deg)",
    )
    fit.add_argument(
        "--dispersion",
        metavar="MODEL",
        help="fit one dispersion model over every wavelength: cauchy[:N], sellmeier[:N], drude, "
        "drude-lorentz[:N], tauc-lorentz[:N] or auto (the least BIC)",
    )
    fit.add_argument(
        "--free-scale",
        action="store_true",
        help="also fit a scale on R (a detector normalisation error)",
    )
    fit.add_argument(
        "--free-theta-offset",
        action="store_true",
        help="also fit an offset on the angles (a goniometer zero error), in degrees",
    )
    fit.add_argument(
        "--shared",
        default="",
        metavar="NAMES",
        help="comma-separated fitted parameters that take one value for all the curves of a "
        "file (a global fit), e.g. --free-scale --shared scale",
    )
    fit.add_argument(
        "--fixed",
        default="",
        metavar="NAME=VALUE,...",
        help="parameters held at a value, e.g. --fixed k=0 (with --model) or, with "
        "--dispersion cauchy, --fixed C=0",
    )
    fit.add_argument(
        "--n-i",
        type=float,
        default=None,
        metavar="N",
        help="index of the incident medium (default: the file's '# n_i=' comment, else 1)",
    )
    reading = fit.add_argument_group("reading files (detected where not given)")
    reading.add_argument(
        "--delimiter",
        metavar="D",
        help="comma, tab, semicolon or whitespace (default: detected from the header)",
    )
    reading.add_argument(
        "--decimal",
        choices=(".", ","),
        help="decimal mark (default: '.', or ',' where a ';'- or tab-separated file uses it)",
    )
    reading.add_argument(
        "--encoding", metavar="NAME", help="text encoding, e.g. latin-1 (default: UTF-8/16)"
    )
    reading.add_argument(
        "--columns",
        metavar="NAME=HEADER,...",
        help="map the file's column names: theta_deg=AOI,R=Refl",
    )
    reading.add_argument(
        "--skip-rows", type=int, default=0, metavar="N", help="lines to skip before the header"
    )
    reading.add_argument(
        "--percent", action="store_true", help="reflectances (and sigma) are in percent"
    )
    angles = reading.add_mutually_exclusive_group()
    angles.add_argument("--radians", action="store_true", help="angles are in radians")
    angles.add_argument(
        "--degrees",
        action="store_true",
        help="angles are in degrees, even all below 1.6 (near normal), which looks like radians",
    )
    reading.add_argument(
        "--polarization",
        choices=("s", "p"),
        help="the light was s- or p-polarised (an R column holds R_s or R_p)",
    )
    reading.add_argument(
        "--strict", action="store_true", help="refuse columns of unknown names (default: ignore)"
    )
    reading.add_argument(
        "--delta-convention",
        choices=tuple(DELTA_CONVENTIONS),
        help="psi/Delta files: Delta's sign convention, physics (exp(-iwt), this package's) or "
        "nebraska (exp(+iwt), ellipsometers'); default: nebraska for Woollam exports, else "
        "physics",
    )
    fit.add_argument(
        "--max-steps",
        type=int,
        default=256,
        metavar="N",
        help="solver step limit per fit (default: %(default)s)",
    )
    fit.add_argument("--json", action="store_true", help="print a JSON list, one object per fit")
    fit.add_argument("--plot", metavar="PNG", help="write data, fits and residuals to a PNG")
    fit.add_argument("--out", metavar="CSV", help="write the results to a CSV file (atomically)")
    fit.add_argument(
        "--resume",
        action="store_true",
        help="keep the results already in --out (checked against this run's options and "
        "files) and fit only the files not complete in it",
    )
    fit.add_argument(
        "--wait",
        action="store_true",
        help="if another run is writing --out, wait for it instead of stopping",
    )
    fit.add_argument(
        "--files-per-batch",
        type=int,
        default=256,
        metavar="N",
        help="files fitted per batch; --out is rewritten after each (default: %(default)s)",
    )
    fit.set_defaults(run=_cli_fit.run)

    from ._dielectric import POLARIZATIONS
    from ._error import APPROXIMATIONS

    error = commands.add_parser(
        "schlick-error",
        help="how far Schlick (or F82-tint) is from exact Fresnel for a material",
        description="Compare an approximation with the exact Fresnel equations over 0-90 "
        "degrees, or draw the error atlas.",
    )
    error.add_argument("--n", type=float, metavar="N", help="real part of the index")
    error.add_argument(
        "--material", metavar="NAME", help="a library material (see materials), instead of --n"
    )
    error.add_argument(
        "--wavelength-nm",
        type=float,
        metavar="NM",
        help=f"wavelength of --material's n, k (default: {TABLE_WAVELENGTH_NM:g})",
    )
    error.add_argument(
        "--k", type=float, default=0.0, metavar="K", help="extinction coefficient (default: 0)"
    )
    error.add_argument(
        "--n-i", type=float, default=1.0, metavar="N", help="incident medium (default: 1)"
    )
    error.add_argument(
        "--model",
        choices=APPROXIMATIONS,
        default="schlick",
        help="the approximation judged (default: %(default)s)",
    )
    error.add_argument(
        "--polarization",
        choices=POLARIZATIONS,
        default="unpolarized",
        help="the exact reflectance compared with (default: %(default)s)",
    )
    error.add_argument("--json", action="store_true", help="print one JSON object")
    error.add_argument(
        "--atlas",
        metavar="PNG",
        help="draw Schlick's and F82-tint's errors over dielectrics and the metal (n, k) plane",
    )
    error.set_defaults(run=_cli_error.run)

    listing = commands.add_parser("materials", help="the measured material library")
    listing.add_argument("--json", action="store_true", help="print a JSON list")
    listing.set_defaults(run=_cli_show.materials_command)

    from ._colour import COLOURSPACES

    rgb = commands.add_parser(
        "rgb",
        help="renderer colours (RGB F0, F82 tint) of a spectral n, k",
        description="Integrate exact spectral reflectance into linear RGB F0 and F82 tint, "
        "and report how far Schlick and F82-tint are from the exact colour over angle.",
    )
    source = rgb.add_mutually_exclusive_group(required=True)
    source.add_argument("--material", metavar="NAME", help="a library material (see materials)")
    source.add_argument("--nk-csv", metavar="FILE", help="a wavelength_nm,n,k file")
    rgb.add_argument(
        "--allow-flagged",
        action="store_true",
        help="use rows of a fit --out file whose fit was flagged (refused otherwise)",
    )
    rgb.add_argument(
        "--encoding", metavar="NAME", help="--nk-csv: its text encoding, if not UTF-8 or UTF-16"
    )
    rgb.add_argument("--colourspace", choices=COLOURSPACES, default="sRGB")
    rgb.add_argument("--illuminant", default="D65", help="(default: %(default)s)")
    rgb.add_argument("--json", action="store_true", help="print one JSON object")
    rgb.set_defaults(run=_cli_show.rgb_command)

    from . import _cli_export

    export = commands.add_parser(
        "export",
        help="a material as a MaterialX document, a Mitsuba 3 BSDF or OpenPBR parameters",
        description="Write a spectral n, k as a file a renderer loads (docs/export.md): "
        "MaterialX (conductor_bsdf or generalized_schlick_bsdf), Mitsuba 3 (conductor, "
        "spectral or RGB) or OpenPBR (JSON).",
    )
    _cli_export.add_arguments(export)
    export.set_defaults(run=_export_command)

    scene = commands.add_parser(
        "scene",
        help="plan and evaluate a scene file: the cheapest model each surface needs",
        description="Read a TOML scene, print each surface's model, effects and reasons "
        "(--plan), or evaluate the compiled scene at angles (--eval DEG ...).",
    )
    scene.add_argument("file", metavar="FILE.toml")
    scene.add_argument("--plan", action="store_true", help="print the plan")
    scene.add_argument("--eval", action="store_true", help="evaluate the compiled scene")
    scene.add_argument(
        "--theta-deg",
        type=float,
        nargs="+",
        metavar="DEG",
        help="angles of incidence for --eval, in degrees",
    )
    scene.add_argument("--json", action="store_true", help="print JSON")
    scene.set_defaults(run=_cli_show.scene_command)

    from . import _cli_stack

    stack = commands.add_parser(
        "stack",
        help="R, T, psi and Delta of a layer stack file over angles and wavelengths",
        description="Evaluate a TOML stack file (docs/stacks.md) on the grid of --theta-deg "
        "x --wavelength-nm: reflectance, transmittance and the ellipsometric angles psi, Delta "
        "in degrees. Free parameters are evaluated at their start values.",
    )
    _cli_stack.add_arguments(stack)
    stack.set_defaults(run=_stack_command)

    from . import _bench

    bench = commands.add_parser(
        "bench",
        help="time the library's models on this machine",
        description="Time each of the library's models, jitted, in float32 and float64 on "
        "this machine, beside the scene planner's cost table. The comparison with peers is "
        "benchmarks/accuracy_cost.py in the source tree.",
    )
    _bench.add_arguments(bench)
    bench.set_defaults(run=_bench_command)
    return parser


def _export_command(args: argparse.Namespace) -> int:
    from . import _cli_export

    return _cli_export.run(args)


def _stack_command(args: argparse.Namespace) -> int:
    from . import _cli_stack

    return _cli_stack.run(args)


def _bench_command(args: argparse.Namespace) -> int:
    from . import _bench

    problem = _bench.check_arguments(args)
    if problem is not None:
        raise UsageError(problem)
    return _bench.run_from_args(args)


def _enable_compilation_cache() -> None:
    """Keep compiled fits between runs of the command (never done by the library itself).

    ``FRESNEL_FIT_CACHE_DIR`` chooses the folder; an empty value turns the cache off. Programs
    that compile in under 0.5 s are not kept, unless JAX's own
    ``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS`` says otherwise.
    """
    default = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "fresnel-fit"
    folder = os.environ.get("FRESNEL_FIT_CACHE_DIR", str(default))
    if folder:
        jax.config.update("jax_compilation_cache_dir", folder)  # type: ignore[no-untyped-call]
        if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)  # type: ignore[no-untyped-call]


def _check_environment() -> None:
    """The library's environment variables, read before any work (a bad one is a usage
    error, not a traceback from the first compilation)."""
    from . import _compile

    try:
        _compile.vector_width()
    except ValueError as error:
        raise UsageError(str(error)) from None


def main(argv: Sequence[str] | None = None) -> int:
    _enable_compilation_cache()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        _check_environment()
        with INTERRUPTS.watching():
            status: int = args.run(args)
        sys.stdout.flush()  # a full disk under `> file` fails here, not at exit
    except (UsageError, MeasurementError, OutputError) as error:
        print(f"fresnel-fit {args.command}: error: {error}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (`fresnel-fit materials | head`)
        _silence_stdout()
        return 1
    except OSError as error:  # files are checked and written by the verbs: this is stdout
        _silence_stdout()
        why = error.strerror or str(error)
        print(
            f"fresnel-fit {args.command}: error: cannot write the output ({why})", file=sys.stderr
        )
        return 2
    except KeyboardInterrupt:  # Ctrl-C: every output is replaced whole or not at all
        print(f"fresnel-fit {args.command}: interrupted{_kept(args)}", file=sys.stderr)
        return 130
    return status


def _silence_stdout() -> None:
    """Point stdout at the null device, so that the flush at exit does not fail again."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def _kept(args: argparse.Namespace) -> str:
    """What an interrupted run leaves: outputs replaced whole or untouched."""
    out = getattr(args, "out", None) if args.command == "fit" else None
    if out is not None and os.path.exists(out):
        return f"; {out} is whole, as last written (--resume fits the files it lacks)"
    return "; no output is half-written"


if __name__ == "__main__":
    sys.exit(main())
