"""The ``fresnel-fit`` command."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import jax
import numpy as np

from ._conductor import conductor
from ._pbr import f0_from_ior
from ._schlick import schlick

# Demonstration materials for `fresnel-fit table`: (name, n, k, source).
TABLE_MATERIALS = (
    ("glass", 1.5, 0.0, "crown glass, n = 1.5"),
    (
        "gold",
        0.338,
        2.549,
        "Au at 550 nm, Yakubovsky et al., Opt. Express 25, 25574 (2017), refractiveindex.info",
    ),
)
TABLE_ANGLES_DEG = (0.0, 15.0, 30.0, 45.0, 60.0, 70.0, 80.0, 85.0, 89.0)


class UsageError(Exception):
    """Bad input: reported as one line on stderr with exit status 2."""


def _table(args: argparse.Namespace) -> int:
    theta = np.asarray(args.theta_deg, dtype=np.float64)
    if np.any(~np.isfinite(theta)) or np.any((theta < 0) | (theta > 90)):
        raise UsageError("--theta-deg: angles must lie in [0, 90] degrees")
    cos_theta = np.cos(np.radians(theta))
    with jax.enable_x64(True):
        for name, n, k, source in TABLE_MATERIALS:
            f0 = float(f0_from_ior(n, k))
            approx = np.asarray(schlick(cos_theta, f0))
            exact = np.asarray(conductor(cos_theta, n, k))
            print(f"{name}: n = {n} + {k}i ({source}); F0 = {f0:.6f}")
            print(f"  {'theta_deg':>9}  {'exact':>9}  {'schlick':>9}  {'schlick-exact':>13}")
            for t, e, s in zip(theta, exact, approx, strict=True):
                print(f"  {t:9.2f}  {e:9.6f}  {s:9.6f}  {s - e:+13.6f}")
            print()
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fresnel-fit",
        description="Exact, differentiable Fresnel reflectance and material fitting.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    table = commands.add_parser(
        "table", help="Schlick against exact reflectance for glass and gold"
    )
    table.add_argument(
        "--theta-deg",
        type=float,
        nargs="+",
        default=list(TABLE_ANGLES_DEG),
        metavar="DEG",
        help="angles of incidence in degrees (default: %(default)s)",
    )
    table.set_defaults(run=_table)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status: int = args.run(args)
    except UsageError as error:
        print(f"fresnel-fit {args.command}: error: {error}", file=sys.stderr)
        return 2
    return status


if __name__ == "__main__":
    sys.exit(main())
