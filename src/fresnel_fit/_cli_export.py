"""``fresnel-fit export``: a material as a MaterialX document, a Mitsuba 3 BSDF or an OpenPBR
parameter set. Reading and writing only: the export is :func:`fresnel_fit.export`.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ._cli_common import UsageError
from ._colour import COLOURSPACES, GRID_NM, gap_note
from ._export import BSDFS, FORMATS, MAX_RGB_ERROR, Spectrum, check_options, export, spectrum_of
from ._results_file import ResultsFileError, check_spectrum_rows
from ._write import atomic_write_bytes, check_kind, check_output_path, output_lock
from .io import load_nk_csv

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--material", metavar="NAME", help="a library material (see materials)")
    source.add_argument("--nk-csv", metavar="FILE", help="a wavelength_nm,n,k file")
    source.add_argument(
        "--dispersion-json", metavar="FILE", help="the JSON of `fit --dispersion ... --json`"
    )
    parser.add_argument(
        "--encoding", metavar="NAME", help="--nk-csv: its text encoding, if not UTF-8 or UTF-16"
    )
    # checked by the command, not by argparse, so that a wrong value is one line
    parser.add_argument("--format", required=True, metavar="|".join(FORMATS))
    parser.add_argument(
        "--bsdf",
        default="conductor",
        metavar="|".join(BSDFS),
        help="mtlx: the BSDF node (default: %(default)s)",
    )
    parser.add_argument(
        "--rgb", action="store_true", help="mitsuba: RGB eta and k (its RGB variants)"
    )
    parser.add_argument(
        "--colourspace", default="sRGB", metavar="|".join(COLOURSPACES), help="(default: sRGB)"
    )
    parser.add_argument("--illuminant", default="D65", help="(default: %(default)s)")
    parser.add_argument(
        "--allow-flagged",
        action="store_true",
        help="use a fit that was flagged (refused otherwise)",
    )
    parser.add_argument(
        "--max-rgb-error",
        type=float,
        default=MAX_RGB_ERROR,
        metavar="E",
        help="refuse an RGB export further than E from the exact colour (default: %(default)s)",
    )
    parser.add_argument("--out", metavar="FILE", help="write the file here (default: stdout)")


def _read_json(path: str) -> Any:
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as error:
        raise UsageError(f"--dispersion-json {path}: cannot read it ({error.strerror})") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise UsageError(f"--dispersion-json {path}: not JSON ({error})") from None


def _source(args: argparse.Namespace) -> tuple[str, Spectrum, tuple[str, ...]]:
    """The file the spectrum came from ("" for a library material), the spectrum (a
    dispersion fit is named after its file) and what reading it assumed."""
    name = None
    notes: tuple[str, ...] = ()
    if args.encoding is not None and args.nk_csv is None:
        raise UsageError("--encoding applies to --nk-csv files only")
    if args.material is not None:
        where, source_file, source = "--material", "", args.material
    elif args.nk_csv is not None:
        try:
            check_spectrum_rows(
                args.nk_csv, allow_flagged=args.allow_flagged, encoding=args.encoding
            )
        except ResultsFileError as error:
            raise UsageError(f"--nk-csv {error}") from None
        where, source_file = f"--nk-csv {args.nk_csv}", args.nk_csv
        source = load_nk_csv(args.nk_csv, encoding=args.encoding)
        notes = tuple(f"{args.nk_csv}: {note}" for note in source.notes)
    else:
        where, source_file = f"--dispersion-json {args.dispersion_json}", args.dispersion_json
        source, name = _read_json(source_file), Path(source_file).stem
        if not isinstance(source, dict):
            raise UsageError(f"{where}: expected one JSON object (a dispersion fit)")
    try:
        spectrum = spectrum_of(source, name=name, allow_flagged=args.allow_flagged)
    except ValueError as error:
        raise UsageError(f"{where}: {error}") from None
    return source_file, spectrum, notes


def _check_out(args: argparse.Namespace, source_file: str) -> Path | None:
    if args.out is None:
        return None
    target = check_output_path(args.out, "--out")
    if source_file and target.exists() and os.path.samefile(target, source_file):
        raise UsageError(f"--out {target}: refusing to write over the input file")
    check_kind(target, "--out", _STARTS[args.format], f"a {args.format} file")
    return target


#: How each format's files begin: an existing file that begins otherwise is not replaced.
_STARTS = {
    "mtlx": (b'<?xml version="1.0"?>\n<materialx',),
    "mitsuba": (b"<bsdf ",),
    "openpbr": (b'{\n  "material"',),
}


#: Below this k over the visible a medium transmits what it does not reflect.
TRANSPARENT_K = 1e-3


def _transparent(spectrum: Spectrum) -> bool:
    visible = (spectrum.wavelength_nm >= GRID_NM[0]) & (spectrum.wavelength_nm <= GRID_NM[-1])
    k = spectrum.k[visible] if visible.any() else spectrum.k
    return bool(np.all(k < TRANSPARENT_K))


def run(args: argparse.Namespace) -> int:
    """Check everything, then write the file (or print it): a refusal writes nothing."""
    try:
        check_options(args.format, args.bsdf, args.rgb, args.colourspace, args.illuminant)
    except ValueError as error:
        raise UsageError(f"--{error!s}") from None
    source_file, spectrum, notes = _source(args)
    target = _check_out(args, source_file)
    try:
        made = export(
            (spectrum.wavelength_nm, spectrum.n, spectrum.k),
            format=args.format,
            bsdf=args.bsdf,
            rgb=args.rgb,
            colourspace=args.colourspace,
            illuminant=args.illuminant,
            name=spectrum.name,
            max_rgb_error=args.max_rgb_error,
        )
    except ValueError as error:
        raise UsageError(str(error).replace("max_rgb_error", "--max-rgb-error")) from None
    if made.max_rgb_error is not None:
        worst = ", ".join(f"{c} {e:.2g}" for c, e in zip("RGB", made.max_rgb_error, strict=True))
        print(
            f"fresnel-fit export: note: largest |R - exact colour| over 0-90 deg: {worst}",
            file=sys.stderr,
        )
    gap = gap_note(args.nk_csv, spectrum.wavelength_nm) if args.nk_csv is not None else None
    for note in notes if gap is None else (gap, *notes):
        print(f"fresnel-fit export: note: {note}", file=sys.stderr)
    if _transparent(spectrum) and args.format in ("mitsuba", "mtlx"):
        print(
            f"fresnel-fit export: note: {spectrum.name} is transparent (k < {TRANSPARENT_K:g} "
            f"over 380-780 nm): this {args.format} BSDF reflects as it does but transmits "
            "nothing, so it renders as black glass; --format openpbr writes a transmitting "
            "dielectric",
            file=sys.stderr,
        )
    if target is None:
        sys.stdout.write(made.text)
        return 0
    with output_lock(target):
        atomic_write_bytes(target, made.text.encode("utf-8"))
    return 0
