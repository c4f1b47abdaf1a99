"""Dispersion fitting speed: one Drude–Lorentz fit of a whole spectrum against scipy.

A 41-wavelength x 91-angle file (300-1000 nm, 0-90 degrees, unpolarised, Gaussian noise
sigma = 1e-3) of a three-oscillator Drude–Lorentz metal built on Rakić's gold (his Drude term,
``wp_eV`` = 9.03 held, ``eps_inf`` = 1, his oscillators at 2.97 and 4.30 eV and one at 2.4 eV,
all three where the data see them: his oscillators at 0.42 and 0.83 eV lie far below the
data's 1.24-4.13 eV, where only their sum is determined), in one process:

* the reflectance stage of ``ff.fit_dispersion`` alone: the engine's one joint solve of the
  11 shared coefficients over the 3731 points (``ff.fit(as_model(DrudeLorentz(3)), ...,
  shared=every coefficient, wavelength_nm=...)``), compile time and warm time (median of
  --repeat), from a start 10 % off every coefficient;
* ``scipy.optimize.least_squares`` (method "trf", its default, and "lm") on the same
  residual from the same start: the residual and its Jacobian jitted JAX float64 (the
  strongest peer: scipy's own work is then the step computation), and "trf" with scipy's
  finite-difference Jacobian of the same jitted residual (what a residual function alone
  gives scipy), warm;
* the whole ``ff.fit_dispersion`` warm (per-wavelength fits, the spectrum stage from its
  automatic starts, the joint solve), and the error of each fit's n(λ), k(λ).

Figures, never assertions.

    python benchmarks/bench_dispersion.py [--repeat 20] [--doc docs/performance.md]
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize

import fresnel_fit as ff
from _harness import add_doc_argument, doc_block
from fresnel_fit.io import Curve, Measurements

d = ff.dispersion
MODEL = d.DrudeLorentz(3)
GOLD = d.RAKIC["gold"]
TRUTH = {name: GOLD[name] for name in ("eps_inf", "wp_eV", "f0", "gamma0_eV")} | {
    "f1": 0.03, "omega1_eV": 2.4, "gamma1_eV": 0.5,
    "f2": GOLD["f3"], "omega2_eV": GOLD["omega3_eV"], "gamma2_eV": GOLD["gamma3_eV"],
    "f3": GOLD["f4"], "omega3_eV": GOLD["omega4_eV"], "gamma3_eV": GOLD["gamma4_eV"],
}  # fmt: skip
THETA = np.linspace(0.0, 90.0, 91)
WAVELENGTHS = np.linspace(300.0, 1000.0, 41)
SIGMA = 1e-3


def data() -> tuple[np.ndarray, np.ndarray]:
    """(R, sigma) of shape (41, 91): the truth's reflectance plus noise."""
    with jax.enable_x64(True):
        engine = d.as_model(MODEL)
        cos = jnp.cos(jnp.deg2rad(jnp.asarray(THETA)))
        params = {k: jnp.asarray(v) for k, v in TRUTH.items()}
        clean = np.stack(
            [
                np.asarray(engine.reflectance(cos, params, 1.0, "unpolarized", w))
                for w in WAVELENGTHS
            ]
        )
    rng = np.random.default_rng(20261218)
    return clean + rng.normal(0.0, SIGMA, clean.shape), np.full(clean.shape, SIGMA)


def timed(call, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        out = call()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def nk_error(coefficients: dict[str, float]) -> tuple[float, float]:
    fitted = MODEL(WAVELENGTHS, TRUTH | coefficients)
    truth = MODEL(WAVELENGTHS, TRUTH)
    return (float(np.max(np.abs(fitted.real / truth.real - 1))),
            float(np.max(np.abs(fitted.imag / truth.imag - 1))))  # fmt: skip


def measure(repeat: int) -> None:
    r, sigma = data()
    free = tuple(name for name in MODEL.names if name != "wp_eV")
    start = {name: TRUTH[name] * (1.1 if i % 2 else 0.9) for i, name in enumerate(free)}
    theta = np.broadcast_to(THETA, r.shape)
    engine = d.as_model(MODEL)

    def engine_fit():
        return ff.fit(engine, theta, r, sigma=sigma, wavelength_nm=WAVELENGTHS,
                      fixed={"wp_eV": TRUTH["wp_eV"]}, shared=free, start=start)  # fmt: skip

    t0 = time.perf_counter()
    engine_fit()
    compile_s = time.perf_counter() - t0
    engine_fit()
    engine_s, result = timed(engine_fit, repeat)
    found = {name: float(result[name][0]) for name in free}

    def engine_r(values):
        with jax.enable_x64(True):
            cos = jnp.cos(jnp.deg2rad(jnp.asarray(THETA)))
            params = {k: jnp.asarray(v) for k, v in (TRUTH | values).items()}
            return np.stack([np.asarray(engine.reflectance(cos, params, 1.0, "unpolarized", w))
                             for w in WAVELENGTHS])  # fmt: skip

    # the same residual for scipy: (R_model - R) / sigma over every point, jitted float64
    parameters = [MODEL.parameters[MODEL.names.index(name)] for name in free]
    with jax.enable_x64(True):
        cos = jnp.cos(jnp.deg2rad(jnp.asarray(THETA)))
        w = jnp.asarray(WAVELENGTHS)
        target, weight = jnp.asarray(r), 1 / jnp.asarray(sigma)

        def residual(z):
            params = {"wp_eV": jnp.asarray(TRUTH["wp_eV"])}
            params |= {p.name: p.q_of_z(z[i]) for i, p in enumerate(parameters)}
            model_r = jax.vmap(lambda wl: engine.reflectance(cos, params, 1.0, "unpolarized", wl))(
                w
            )
            return ((model_r - target) * weight).ravel()

        fun, jac = jax.jit(residual), jax.jit(jax.jacfwd(residual))
        z0 = np.array([float(p.to_z(jnp.asarray(start[p.name]))) for p in parameters])
        fun(jnp.asarray(z0)).block_until_ready()
        jac(jnp.asarray(z0)).block_until_ready()
        peers = {}
        for method, jacobian in (("trf", "jax"), ("lm", "jax"), ("trf", "2-point")):

            def scipy_fit(method=method, jacobian=jacobian):
                analytic = jacobian == "jax"
                return scipy.optimize.least_squares(
                    lambda z: np.asarray(fun(jnp.asarray(z))),
                    z0,
                    jac=(lambda z: np.asarray(jac(jnp.asarray(z)))) if analytic else "2-point",
                    method=method,
                    x_scale="jac",
                )

            seconds, out = timed(scipy_fit, max(3, repeat // 4))
            values = {p.name: float(p.q_of_z(jnp.asarray(out.x[i])))
                      for i, p in enumerate(parameters)}  # fmt: skip
            label = f"{method}, {'JAX' if jacobian == 'jax' else 'finite-difference'} Jacobian"
            peers[label] = (seconds, values, 2 * float(out.cost), int(out.nfev))

    measurements = Measurements(
        "bench.csv", "unpolarized", 1.0, None,
        tuple(Curve(THETA, r[i], sigma[i], float(wl), ()) for i, wl in enumerate(WAVELENGTHS)),
    )  # fmt: skip
    fixed = {"wp_eV": TRUTH["wp_eV"]}
    ff.fit_dispersion(measurements, MODEL, fixed=fixed)
    whole_s, whole = timed(lambda: ff.fit_dispersion(measurements, MODEL, fixed=fixed), 3)

    chi2 = float(np.sum(((engine_r(found) - r) / sigma) ** 2))
    print(f"Drude-Lorentz(3) dispersion fit: {WAVELENGTHS.size} wavelengths x {THETA.size} "
          f"angles = {r.size} points, {len(free)} shared coefficients, "
          f"sigma = {SIGMA:g}")  # fmt: skip
    print(f"{'fit':<52} {'warm ms':>9} {'x engine':>9} {'chi2':>8} {'n err':>8} {'k err':>8}")
    n_err, k_err = nk_error(found)
    print(f"{'ff.fit (joint solve; compile ' + f'{compile_s:.1f} s)':<52} {engine_s * 1e3:9.2f} "
          f"{1.0:9.1f} {chi2:8.1f} {n_err:8.1e} {k_err:8.1e}")  # fmt: skip
    for method, (seconds, values, cost, nfev) in peers.items():
        n_err, k_err = nk_error(values)
        label = f"scipy {method} ({nfev} evals)"
        print(f"{label:<52} {seconds * 1e3:9.2f} {seconds / engine_s:9.1f} {cost:8.1f} "
              f"{n_err:8.1e} {k_err:8.1e}")  # fmt: skip
    n_err, k_err = nk_error({k: whole.coefficients[k] for k in free})
    print(f"{'ff.fit_dispersion (all three stages)':<52} {whole_s * 1e3:9.2f} "
          f"{whole_s / engine_s:9.1f} {whole.chi2:8.1f} {n_err:8.1e} {k_err:8.1e}")  # fmt: skip
    print(
        f"(n err, k err: the largest relative error of n(λ), k(λ) against the truth; "
        f"{jax.devices()[0].device_kind} x{len(jax.devices())})"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20, help="timed engine fits")
    add_doc_argument(parser)
    args = parser.parse_args()
    with doc_block(args.doc, "bench_dispersion"):
        measure(args.repeat)


if __name__ == "__main__":
    main()
