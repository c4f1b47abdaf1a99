"""The verbs that show what the library holds and computes: ``table``, ``materials``,
``rgb`` and ``scene``."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import jax
import numpy as np

from . import materials
from ._cli_common import UsageError
from ._colour import colour_science, gap_note
from ._conductor import conductor
from ._pbr import f0_from_ior
from ._results_file import ResultsFileError, check_spectrum_rows
from ._schlick import schlick
from .io import load_nk_csv

#: Library materials shown by `fresnel-fit table`, at TABLE_WAVELENGTH_NM.
TABLE_MATERIALS = ("bk7", "gold")
TABLE_WAVELENGTH_NM = 550.0
TABLE_ANGLES_DEG = (0.0, 15.0, 30.0, 45.0, 60.0, 70.0, 80.0, 85.0, 89.0)


def table_command(args: argparse.Namespace) -> int:
    theta = np.asarray(args.theta_deg, dtype=np.float64)
    if np.any(~np.isfinite(theta)) or np.any((theta < 0) | (theta > 90)):
        raise UsageError("--theta-deg: angles must lie in [0, 90] degrees")
    cos_theta = np.cos(np.radians(theta))
    with jax.enable_x64(True):
        for name in TABLE_MATERIALS:
            material = materials.load(name)
            n, k = material.at(TABLE_WAVELENGTH_NM)
            f0 = float(f0_from_ior(n, k))
            approx = np.asarray(schlick(cos_theta, f0))
            exact = np.asarray(conductor(cos_theta, n, k))
            print(
                f"{material.name}: n = {n:g} + {k:g}i at {TABLE_WAVELENGTH_NM:g} nm "
                f"({material.reference}); F0 = {f0:.6f}"
            )
            print(f"  {'theta_deg':>9}  {'exact':>9}  {'schlick':>9}  {'schlick-exact':>13}")
            for t, e, s in zip(theta, exact, approx, strict=True):
                print(f"  {t:9.2f}  {e:9.6f}  {s:9.6f}  {s - e:+13.6f}")
            print()
    return 0


def materials_command(args: argparse.Namespace) -> int:
    rows: list[dict[str, Any]] = []
    for name in materials.names():
        m = materials.load(name)
        rows.append(
            {
                "name": m.name,
                "kind": m.kind,
                "aliases": list(m.aliases),
                "wavelength_nm": [float(m.wavelength_nm[0]), float(m.wavelength_nm[-1])],
                "reference": m.reference,
                "database": m.database,
            }
        )
    if args.json:
        print(json.dumps(rows))
        return 0
    for row in rows:
        low, high = row["wavelength_nm"]
        aliases = ", ".join(row["aliases"])
        print(f"{row['name']:13} {row['kind']:10} {low:g}-{high:g} nm  ({aliases})")
        print(f"{'':13} {row['reference']}")
        print(f"{'':13} {row['database']}")
    return 0


def _hex(rgb_linear: np.ndarray) -> str:
    colour = colour_science()

    encoded = np.asarray(colour.cctf_encoding(np.clip(rgb_linear, 0, 1), function="sRGB"))
    return "#" + "".join(f"{round(float(x) * 255):02x}" for x in encoded)


def rgb_command(args: argparse.Namespace) -> int:
    from ._colour import renderer_error, rgb_f0, rgb_f82_tint

    notes: list[str] = []
    if args.encoding is not None and args.nk_csv is None:
        raise UsageError("--encoding applies to --nk-csv files only")
    if args.material is not None:
        try:
            m = materials.load(args.material)
        except KeyError as error:
            raise UsageError(f"--material: {error.args[0]}") from None
        label, wavelength, n, k = m.name, m.wavelength_nm, m.n, m.k
    else:
        try:
            check_spectrum_rows(
                args.nk_csv, allow_flagged=args.allow_flagged, encoding=args.encoding
            )
        except ResultsFileError as error:
            raise UsageError(f"--nk-csv {error}") from None
        data = load_nk_csv(args.nk_csv, encoding=args.encoding)
        if data.wavelength_nm.size < 2:
            raise UsageError(
                f"--nk-csv {args.nk_csv}: n, k at one wavelength "
                f"({data.wavelength_nm[0]:g} nm); colour needs a spectrum over 380-780 nm"
            )
        label, wavelength, n, k = (
            data.metadata.get("name", args.nk_csv),
            data.wavelength_nm,
            data.n,
            data.k,
        )
        low, high = wavelength[0], wavelength[-1]
        gap = gap_note(args.nk_csv, wavelength)
        if low > 380 or high < 780:  # said once the colour is computed: a refusal is one line
            notes.append(
                f"{args.nk_csv} covers {low:g}-{high:g} nm; n and k are "
                "interpolated linearly and held constant beyond, over 380-780 nm"
            )
        elif gap is not None:
            notes.append(gap)
        notes += [f"{args.nk_csv}: {note}" for note in data.notes]
    options = {"colourspace": args.colourspace, "illuminant": args.illuminant}
    try:
        with jax.enable_x64(True):
            f0 = np.asarray(rgb_f0(wavelength, n, k, **options))
            tint = np.asarray(rgb_f82_tint(wavelength, n, k, **options))
            f0_srgb = np.asarray(rgb_f0(wavelength, n, k, illuminant=args.illuminant))
        errors = renderer_error(wavelength, n, k, **options)
    except ValueError as error:  # the illuminant's name (argparse checks the colourspace's)
        text = str(error)
        message = f"--{text}" if text.startswith("illuminant") else f"{label}: {text}"
        raise UsageError(message) from None
    if not np.all(np.isfinite(f0) & np.isfinite(tint)):
        raise UsageError(
            f"{label}: the spectrum gives no colour (F0 is not a number): an index the "
            "formulas cannot evaluate (n <= 0, k < 0, or too large to square); check n and k"
        )
    for note in notes:
        print(f"fresnel-fit rgb: note: {note}", file=sys.stderr)
    out = {
        "material": label,
        "colourspace": args.colourspace,
        "illuminant": args.illuminant,
        "f0_rgb": [float(x) for x in f0],
        "f82_tint_rgb": [float(x) for x in tint],
        "f0_hex": _hex(f0_srgb),
        **errors,
        # what the colour rests on, for scripts that read no stderr
        "spectrum_nm": [float(wavelength[0]), float(wavelength[-1])],
        "notes": notes,
    }
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{label} in linear {args.colourspace} under {args.illuminant}")
    print(f"  F0        ({', '.join(f'{x:.4f}' for x in f0)})   sRGB-encoded {out['f0_hex']}")
    print(f"  F82 tint  ({', '.join(f'{x:.4f}' for x in tint)})")
    if np.any(f0 > 1):
        print("  F0 lies outside the colourspace's gamut (a channel > 1); renderers clip it")
    for model, title in (("schlick", "Schlick (F0)"), ("f82", "F82-tint (F0, tint)")):
        print(
            f"  {title:20} max RGB error {errors[f'max_rgb_error_{model}']:.4f} at "
            f"{errors[f'max_rgb_error_{model}_theta_deg']:g} deg, max CIEDE2000 "
            f"{errors[f'max_delta_e_{model}']:.2f} at "
            f"{errors[f'max_delta_e_{model}_theta_deg']:g} deg"
        )
    return 0


def scene_command(args: argparse.Namespace) -> int:
    from .scene import Scene, SceneError

    if args.plan == args.eval:
        raise UsageError("give exactly one of --plan or --eval")
    if args.eval and not args.theta_deg:
        raise UsageError("--eval needs --theta-deg DEG ...")
    try:
        scene = Scene.load(args.file)
    except SceneError as error:
        raise UsageError(str(error)) from None
    plans = scene.plan()
    if args.plan:
        if args.json:
            print(json.dumps([p.as_dict() for p in plans], indent=2))
            return 0
        for p in plans:
            worst = "n/a" if p.max_error is None else f"{p.max_error:.3g}"
            if p.tolerance_delta_e is not None:
                de = "n/a" if p.max_delta_e is None else f"{p.max_delta_e:.3g}"
                worst += f", max CIEDE2000 {de}"
            effects = ", ".join(p.effects) or "none"
            tolerances = ", ".join(
                f"{key} {value:g}"
                for key, value in (
                    ("tolerance", p.tolerance),
                    ("tolerance_delta_e", p.tolerance_delta_e),
                )
                if value is not None
            )
            head = f"{p.surface}: model {p.model}, effects: {effects}, max error {worst}"
            print(f"{head} ({tolerances})")
            for reason in p.reasons:
                print(f"  - {reason}")
        return 0
    theta = np.asarray(args.theta_deg, dtype=np.float64)
    if np.any(~np.isfinite(theta)) or np.any((theta < 0) | (theta > 90)):
        raise UsageError("--theta-deg: angles must lie in [0, 90] degrees")
    outside = [
        f"{s.name} ({s.theta_deg[0]:g}-{s.theta_deg[1]:g})"
        for s in scene.surfaces
        if np.any((theta < s.theta_deg[0]) | (theta > s.theta_deg[1]))
    ]
    if outside:
        print(
            "fresnel-fit scene: note: angles outside the planned range of "
            + ", ".join(outside)
            + "; the tolerance is not promised there",
            file=sys.stderr,
        )
    with jax.enable_x64(True):
        values = scene.compile()(np.cos(np.radians(theta)))
    surfaces = {
        p.surface: _labelled(np.asarray(values[p.surface]), "polarization" in p.effects)
        for p in plans
    }
    if args.json:
        print(json.dumps({"theta_deg": theta.tolist(), "surfaces": surfaces}))
        return 0
    for name, parts in surfaces.items():
        print(f"{name}:")
        for i, t in enumerate(theta):
            shown = "  ".join(f"{key} {value[i]}" for key, value in parts.items())
            print(f"  {t:6.2f} deg  {shown}")
    return 0


def _labelled(values: np.ndarray, polarized: bool) -> dict[str, Any]:
    """A surface's values by angle, as ``{"R": ...}`` or, polarised, ``{"s": ..., "p": ...}``
    (the evaluator stacks s and p on the axis after the angles)."""
    if polarized:
        return {"s": values[:, 0].tolist(), "p": values[:, 1].tolist()}
    return {"R": values.tolist()}
