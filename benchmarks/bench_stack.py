"""Layer stacks: fresnel-fit's transfer matrices against tmm_faster, tmm_fast and tmm.

A 10-layer stack on glass (a 10 nm absorber, n = 2 + 3i, over nine alternating TiO2-like and
SiO2-like quarter waves at 550 nm, both dispersive by Cauchy's formula), 91 angles (0-90
degrees) x 1000 wavelengths (400-800 nm), R and T for s and p, float64, in one process:

* fresnel-fit: ``ff.stack_reflectance`` and ``ff.stack_transmittance`` for s and p, four
  calls as a user makes them (each its own compiled program), warm (median of --repeat),
  and the first calls' compile time; and ``ff.stack_intensities``, which gives all four
  from the one evaluation each of those four calls makes;
* tmm_faster (C++, OpenMP): ``calc_coherent``, which returns R and T for s and p at once;
* tmm_fast (PyTorch, vectorised over stacks, angles and wavelengths; CPU): ``coh_tmm`` per
  polarisation;
* tmm (pure Python, ``coh_tmm`` per point and polarisation): looped over --tmm-points points
  spread over the grid, its time scaled per point.

Every peer gets the same complex index table. Prints points per second (one point: one angle
and wavelength, both polarisations), the time of the whole grid, the ratio to fresnel-fit,
and the largest |R - R_tmm| and |T - T_tmm| on tmm's points. Figures, never assertions.

    python benchmarks/bench_stack.py [--repeat 5] [--tmm-points 300] [--doc docs/performance.md]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import fresnel_fit as ff
from _harness import add_doc_argument, doc_block

LAYERS = 10
DESIGN_NM = 550.0


def problem(angles: int, wavelengths: int) -> dict[str, np.ndarray]:
    """The grid and the stack: theta (deg), wavelength (nm), n (W, L + 2), d (L,) in nm."""
    wavelength = np.linspace(400.0, 800.0, wavelengths)
    inv2 = (1000.0 / wavelength) ** 2  # Cauchy's 1 / lambda**2, lambda in um
    high, low = 2.25 + 0.035 * inv2, 1.45 + 0.0035 * inv2
    absorber = np.full(wavelength.shape, 2.0 + 3.0j)
    quarter = [high if j % 2 == 0 else low for j in range(LAYERS - 1)]
    n = np.stack([np.ones_like(inv2), absorber, *quarter, np.full(inv2.shape, 1.52)], axis=-1)
    n = n.astype(np.complex128)
    at_design = np.argmin(np.abs(wavelength - DESIGN_NM))
    d = np.array([10.0] + [DESIGN_NM / (4 * q[at_design]) for q in quarter])
    return {"theta": np.linspace(0.0, 90.0, angles), "wavelength": wavelength, "n": n, "d": d}


def timed(call: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    """Median seconds of ``repeat`` calls (after one untimed call) and the last result."""
    out = call()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        out = call()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


# --- the contenders: each returns R_s, R_p, T_s, T_p of shape (W, A) ----------------------
# The library's functions are called as a user calls them, each a top-level program compiled
# with the library's options (inside a program of one's own, that program's options rule).
def _fresnel_fit(cos: Any, wl: Any, n: Any, d: Any) -> Any:
    return [
        f(cos, wl, n, d, polarization=pol)
        for f in (ff.stack_reflectance, ff.stack_transmittance)
        for pol in ("s", "p")
    ]


def _shared(cos: Any, wl: Any, n: Any, d: Any) -> Any:
    # ff.stack_intensities: R and T of both polarisations from one evaluation of the recursion
    return ff.stack_intensities(cos, wl, n, d)


def fresnel_fit_runner(
    p: dict[str, np.ndarray], function: Any = _fresnel_fit
) -> tuple[Callable[[], Any], float]:
    """The warm call and the first call's time (its compilation)."""
    args = (
        jnp.asarray(np.cos(np.radians(p["theta"]))),
        jnp.asarray(p["wavelength"][:, None]),
        jnp.asarray(p["n"][:, None, :]),
        jnp.asarray(p["d"]),
    )

    def run() -> np.ndarray:
        return np.stack([np.asarray(part) for part in jax.block_until_ready(function(*args))])

    start = time.perf_counter()
    run()
    return run, time.perf_counter() - start


def tmm_faster_runner(p: dict[str, np.ndarray]) -> Callable[[], Any] | str:
    try:
        import tmm_faster
    except ImportError as error:
        return f"not installed ({error})"
    d = np.concatenate([[np.inf], p["d"], [np.inf]])

    def run() -> np.ndarray:
        out = tmm_faster.calc_coherent(p["n"], d, p["theta"], p["wavelength"])
        return np.stack([np.asarray(out[k]) for k in ("R_s", "R_p", "T_s", "T_p")])

    return run


def tmm_fast_runner(p: dict[str, np.ndarray]) -> Callable[[], Any] | str:
    try:
        import tmm_fast
        import torch
    except ImportError as error:
        return f"not installed ({error})"
    n = torch.as_tensor(p["n"].T[None])  # (stacks, layers, wavelengths)
    d = torch.as_tensor(np.concatenate([[np.inf], p["d"], [np.inf]])[None] * 1e-9)
    theta = torch.as_tensor(np.radians(p["theta"]))
    wl = torch.as_tensor(p["wavelength"] * 1e-9)

    def run() -> np.ndarray:
        parts = []
        for key in ("R", "T"):
            for pol in ("s", "p"):
                out = tmm_fast.coh_tmm(pol, n, d, theta, wl, device="cpu")
                parts.append(out[key][0].T.numpy())  # (angles, wavelengths) -> (W, A)
        return np.stack(parts)

    return run


def tmm_points(p: dict[str, np.ndarray], count: int) -> tuple[np.ndarray, np.ndarray]:
    """``count`` (wavelength, angle) indices spread over the grid (a fixed seed)."""
    rng = np.random.default_rng(20261219)
    return rng.integers(0, p["wavelength"].size, count), rng.integers(0, p["theta"].size, count)


def tmm_values(p: dict[str, np.ndarray], w: np.ndarray, a: np.ndarray) -> np.ndarray:
    import tmm

    d = [np.inf, *p["d"].tolist(), np.inf]
    out = np.empty((4, w.size))
    for i, (wi, ai) in enumerate(zip(w, a, strict=True)):
        theta = np.radians(p["theta"][ai])
        for j, pol in enumerate(("s", "p")):
            found = tmm.coh_tmm(pol, p["n"][wi].tolist(), d, theta, p["wavelength"][wi])
            out[j, i], out[2 + j, i] = found["R"], found["T"]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--angles", type=int, default=91)
    parser.add_argument("--wavelengths", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--tmm-points", type=int, default=300)
    add_doc_argument(parser)
    args = parser.parse_args()
    with jax.enable_x64(True), doc_block(args.doc, "bench_stack"):
        run(args)


def run(args: argparse.Namespace) -> None:
    p = problem(args.angles, args.wavelengths)
    points = args.angles * args.wavelengths
    print(
        f"layer stack: {LAYERS} layers on glass, {args.angles} angles x {args.wavelengths} "
        f"wavelengths = {points:,} points, R and T for s and p, float64; median of "
        f"{args.repeat}; {os.cpu_count()} cores"
    )
    fresnel_fit, compile_s = fresnel_fit_runner(p)
    rows: list[tuple[str, float | str, np.ndarray | None]] = []
    seconds, values = timed(fresnel_fit, args.repeat)
    rows.append(("fresnel-fit (4 public calls)", seconds, values))
    shared, _ = fresnel_fit_runner(p, _shared)
    seconds, values = timed(shared, args.repeat)
    rows.append(("fresnel-fit (stack_intensities)", seconds, values))
    for label, make in (
        ("tmm_faster (C++, OpenMP)", tmm_faster_runner),
        ("tmm_fast (PyTorch, CPU)", tmm_fast_runner),
    ):
        runner = make(p)
        if isinstance(runner, str):
            rows.append((label, runner, None))
            continue
        seconds, values = timed(runner, args.repeat)
        rows.append((label, seconds, values))
    w, a = tmm_points(p, args.tmm_points)
    start = time.perf_counter()
    reference = tmm_values(p, w, a)
    per_point = (time.perf_counter() - start) / args.tmm_points
    rows.append((f"tmm (pure Python; {args.tmm_points} points, scaled)", per_point * points, None))

    base = rows[0][1]
    assert isinstance(base, float)
    header = (
        f"{'implementation':44} {'points/s':>11} {'grid s':>9} {'x fresnel-fit':>13} "
        f"{'max |dR| vs tmm':>15} {'max |dT|':>9}"
    )
    print(header)
    print("-" * len(header))
    for label, seconds, values in rows:
        if isinstance(seconds, str):
            print(f"{label:44} {'peer: not run, ' + seconds}")
            continue
        if values is None:
            dr = dt = "-"
        else:
            at = values[:, w, a]
            dr = f"{np.max(np.abs(at[:2] - reference[:2])):.1e}"
            dt = f"{np.max(np.abs(at[2:] - reference[2:])):.1e}"
        print(
            f"{label:44} {points / seconds:11.3g} {seconds:9.4f} {seconds / base:12.2f}x "
            f"{dr:>15} {dt:>9}"
        )
    print(f"fresnel-fit compile time: {compile_s:.2f} s (once per shape and number of layers)")
    print("x fresnel-fit: the implementation's time over fresnel-fit's (above 1: slower)")


if __name__ == "__main__":
    main()
