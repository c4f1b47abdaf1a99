"""Accuracy figures: hard-case errors of the models, and fit recovery and calibration.

Prints the figures that the tests assert bounds on, so that they can be quoted:

    python benchmarks/accuracy.py [--doc MD]
"""

import argparse
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)  # a script: the float64 references need it

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import fresnel_fit as ff  # noqa: E402
from _harness import add_doc_argument, doc_block  # noqa: E402
from helpers import hard_cases, reference_with_tolerance  # noqa: E402

THETA = np.arange(0.0, 90.0, 1.0)
COS = np.cos(np.radians(THETA))
METALS = [(0.338, 2.549), (0.059, 3.32), (0.958, 6.69), (3.18, 3.33), (1.49, 1.91)]
DIELECTRICS = np.array([1.333, 1.5168, 2.417])


def hard_case_report() -> None:
    print("hard cases against the 60-digit reference (s, p and unpolarised at each point)")
    for model in ("dielectric", "conductor"):
        for dtype, tol in (("float64", 1e-12), ("float32", 1e-6)):
            cases = hard_cases(dtype, model == "conductor")
            a = [jnp.asarray(x, dtype=dtype) for x in (cases.cos, cases.n, cases.k, cases.n_i)]
            worst, ratio = 0.0, 0.0
            for pol in ("unpolarized", "s", "p"):
                ref, t = reference_with_tolerance(dtype, model == "conductor", pol, tol)
                if model == "dielectric":
                    got = ff.dielectric(a[0], a[1], n_i=a[3], polarization=pol)
                else:
                    got = ff.conductor(a[0], a[1], a[2], n_i=a[3], polarization=pol)
                err = np.abs(np.asarray(got, dtype=np.float64) - ref)
                worst = max(worst, err[t <= tol].max())
                ratio = max(ratio, (err / t).max())
            print(
                f"  {model:10} {dtype}: {len(cases):5d} points, max |error| where "
                f"well-conditioned {worst:.2e}, max error/tolerance {ratio:.2f}"
            )


def curve(n, k, n_i=1.0, pol="unpolarized"):
    return np.asarray(ff.conductor(COS, n, k, n_i=n_i, polarization=pol))


def fit_report() -> None:
    truth = np.array(METALS)
    worst = 0.0
    for pol in ("unpolarized", "s", "p"):
        fit = ff.fit_nk(THETA, np.stack([curve(n, k, pol=pol) for n, k in truth]), polarization=pol)
        worst = max(worst, np.max(np.abs(fit.values / truth - 1)))
    sp = np.stack([np.stack([curve(n, k, pol="s"), curve(n, k, pol="p")]) for n, k in truth])
    fit = ff.fit_nk(THETA, sp, polarization="sp")
    worst = max(worst, np.max(np.abs(fit.values / truth - 1)))
    print(f"noise-free n, k (5 metals; s, p, unpolarised, sp): max relative error {worst:.2e}")
    front = ff.fit_ior(THETA, np.stack([curve(x, 0.0) for x in DIELECTRICS]))
    back = ff.fit_ior(
        THETA, np.stack([curve(1.0, 0.0, n_i=x) for x in DIELECTRICS]), n_i=DIELECTRICS
    )
    err = max(np.max(np.abs(front["n"] / DIELECTRICS - 1)), np.max(np.abs(back["n"] - 1)))
    print(f"noise-free dielectric n (both sides): max relative error {err:.2e}")
    f0 = np.array([0.0, 0.02, 0.04, 0.5, 0.95, 1.0])
    fit = ff.fit_f0(THETA, f0[:, None] + (1 - f0[:, None]) * (1 - COS) ** 5)
    print(f"noise-free F0: max absolute error {np.max(np.abs(fit['f0'] - f0)):.2e}")
    for weighted in (True, False):
        rng = np.random.default_rng(7)  # as in tests/test_fit.py
        r = curve(0.338, 2.549) + rng.normal(0, 1e-3, (300, THETA.size))
        fit = ff.fit_nk(THETA, r, sigma=1e-3 if weighted else None)
        z = np.abs(fit.values - [0.338, 2.549]) / fit.stderr
        r = curve(1.5168, 0.0) + rng.normal(0, 1e-3, (300, THETA.size))
        glass = ff.fit_ior(THETA, r, sigma=1e-3 if weighted else None)
        zg = np.abs(glass["n"] - 1.5168) / glass.error("n")
        label = "weighted  " if weighted else "unweighted"
        print(
            f"coverage, 300 replicates, {label}: gold n, k within 1 sigma "
            f"{np.mean(z < 1, axis=0).round(3)}, 2 sigma {np.mean(z < 2, axis=0).round(3)}; "
            f"glass n {np.mean(zg < 1):.3f}, {np.mean(zg < 2):.3f}"
        )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_doc_argument(parser)
    with doc_block(parser.parse_args().doc, "accuracy"):
        hard_case_report()
        fit_report()
