"""Evaluation speed of the core models: fresnel-fit (jitted JAX) against plain numpy.

Each model is evaluated over 10**6 angles of incidence, in float32 and float64, and, in the
same process on the same inputs, by a plain numpy implementation of the same formula (the
textbook one; numpy float64, and complex128 for the conductor). Prints ns/eval and the ratio
numpy / fresnel-fit (> 1: fresnel-fit is faster).

    python benchmarks/bench_models.py [--size 1000000] [--repeat 20] [--doc MD]
"""

from __future__ import annotations

import argparse
import os
import platform

import jax

jax.config.update("jax_enable_x64", True)  # a script: float64 runs need it

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import fresnel_fit as ff  # noqa: E402
from _harness import (  # noqa: E402
    add_doc_argument,
    doc_block,
    numpy_conductor,
    numpy_dielectric,
    numpy_schlick,
)
from fresnel_fit._bench import best_time  # noqa: E402

N, K = ff.materials.load("gold").at(550.0)
N_GLASS = 1.5


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=20)
    add_doc_argument(parser)
    args = parser.parse_args()
    with doc_block(args.doc, "bench_models"):
        run(args)


def run(args: argparse.Namespace) -> None:

    rng = np.random.default_rng(0)
    cos64 = rng.random(args.size)
    f0 = float(ff.f0_from_ior(N_GLASS))
    models = {
        "schlick": (
            lambda c: ff.schlick(c, f0),
            lambda c: numpy_schlick(c, f0),
        ),
        "dielectric": (
            lambda c: ff.dielectric(c, N_GLASS),
            lambda c: numpy_dielectric(c, N_GLASS),
        ),
        "dielectric (TIR, glass->air)": (
            lambda c: ff.dielectric(c, 1.0, n_i=N_GLASS),
            lambda c: numpy_dielectric(c, 1.0, N_GLASS),
        ),
        "conductor": (
            lambda c: ff.conductor(c, N, K),
            lambda c: numpy_conductor(c, N, K),
        ),
        "conductor s": (
            lambda c: ff.conductor(c, N, K, polarization="s"),
            None,
        ),
    }
    print(f"fresnel-fit model benchmark: {args.size:,} angles, best of {args.repeat}")
    print(
        f"jax {jax.__version__} on {jax.devices()[0].platform}, numpy {np.__version__}, "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    )
    header = (
        f"{'model':30} {'ff f32':>9} {'ff f64':>9} {'numpy f64':>10} {'np/ff32':>8} {'np/ff64':>8}"
    )
    print(header)
    print("-" * len(header))
    for name, (ours, theirs) in models.items():
        row = []
        for dtype in (jnp.float32, jnp.float64):
            c = jnp.asarray(cos64, dtype=dtype)
            row.append(best_time(lambda c=c, f=ours: f(c).block_until_ready(), args.repeat))
        if theirs is not None:
            ref = best_time(lambda f=theirs: f(cos64), max(3, args.repeat // 4))
            check = np.max(np.abs(np.asarray(ours(jnp.asarray(cos64))) - theirs(cos64)))
            assert check < 1e-12, f"{name}: numpy and fresnel-fit disagree by {check}"
        else:
            ref = float("nan")
        ns = [t / args.size * 1e9 for t in (*row, ref)]
        print(
            f"{name:30} {ns[0]:9.2f} {ns[1]:9.2f} {ns[2]:10.2f} "
            f"{ns[2] / ns[0]:7.1f}x {ns[2] / ns[1]:7.1f}x"
        )
    print("ns/eval; np/ff = numpy time / fresnel-fit time (higher is better for fresnel-fit)")


if __name__ == "__main__":
    main()
