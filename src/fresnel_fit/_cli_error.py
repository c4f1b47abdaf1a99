"""The ``schlick-error`` verb: how far an approximation lies from the exact reflectance."""

from __future__ import annotations

import argparse
import json
import math

from . import materials
from ._cli_common import UsageError
from ._cli_show import TABLE_WAVELENGTH_NM
from ._write import PNG, check_kind, check_output_path

ERROR_JSON_KEYS = (
    "model",
    "n",
    "k",
    "n_i",
    "f0",
    "max_abs_error",
    "max_abs_error_theta_deg",
    "max_rel_error",
    "max_rel_error_theta_deg",
    "rms_error",
    "hemispherical_error",
)


def _finite(value: float | None, option: str, *, positive: bool) -> None:
    if value is None:
        return
    ok = math.isfinite(value) and (value > 0 if positive else value >= 0)
    if not ok:
        raise UsageError(
            f"{option}: must be a finite number {'>' if positive else '>='} 0, got {value:g}"
        )


def _error_material(args: argparse.Namespace) -> str:
    """Set ``args.n``, ``args.k`` from ``--material`` at ``--wavelength-nm``; its label."""
    if args.material is None:
        if args.wavelength_nm is not None:
            raise UsageError("--wavelength-nm goes with --material NAME")
        return ""
    if args.n is not None or args.k != 0.0:
        raise UsageError("give --material or --n/--k, not both")
    try:
        m = materials.load(args.material)
    except KeyError as error:
        raise UsageError(f"--material: {error.args[0]}") from None
    wavelength = TABLE_WAVELENGTH_NM if args.wavelength_nm is None else args.wavelength_nm
    try:
        args.n, args.k = m.at(wavelength)
    except ValueError as error:
        raise UsageError(f"--{error} for {m.name}") from None
    return f"{m.name} at {wavelength:g} nm: "


def run(args: argparse.Namespace) -> int:
    from ._error import schlick_error

    label = _error_material(args)
    if args.atlas is None and args.n is None:
        raise UsageError("--n or --material is required (or --atlas PNG to draw the error atlas)")
    _finite(args.n, "--n", positive=True)
    _finite(args.k, "--k", positive=False)
    _finite(args.n_i, "--n-i", positive=True)
    if args.atlas is not None:
        check_kind(check_output_path(args.atlas, "--atlas"), "--atlas", (PNG,), "a PNG")
        from ._plot import plot_error_atlas

        worst = plot_error_atlas(args.atlas)
        if not args.json:
            print(
                f"wrote {args.atlas}; largest errors: "
                + ", ".join(f"{k} {v:.3f}" for k, v in worst.items())
            )
    if args.n is None:
        return 0
    report = schlick_error(
        args.n, args.k, n_i=args.n_i, model=args.model, polarization=args.polarization
    ).as_dict()
    if args.json:
        out = {key: report[key] for key in ERROR_JSON_KEYS}
        out.update({key: value for key, value in report.items() if key not in out})
        print(
            json.dumps(
                {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in out.items()}
            )
        )
        return 0
    print(
        f"{args.model} against exact ({args.polarization}) for {label}n = {args.n:g} + "
        f"{args.k:g}i from n_i = {args.n_i:g}, 0-90 degrees in 0.05 degree steps"
    )
    print(f"  F0 used                 {report['f0']:.6f}")
    if args.model == "f82":
        print(f"  F82 tint                {report['f82_tint']:.6f}")
    print(
        f"  max absolute error      {report['max_abs_error']:.6f} at "
        f"{report['max_abs_error_theta_deg']:.2f} degrees"
    )
    print(
        f"  max relative error      {report['max_rel_error']:.2%} at "
        f"{report['max_rel_error_theta_deg']:.2f} degrees"
    )
    print(f"  rms error over angle    {report['rms_error']:.6f}")
    print(
        f"  hemispherical error     {report['hemispherical_error']:.6f}"
        " (cosine-weighted mean |error|)"
    )
    print(f"  hemispherical bias      {report['hemispherical_bias']:+.6f} (error of the albedo)")
    return 0
