"""Stack fits (ψ/Δ): ``ff.fit_stack`` against pyElli's forward model driven by scipy.

The shipped example: ``data/synthetic/oxide_film_psi_delta_noisy.csv`` (psi and Delta at 65,
70 and 75 degrees x 201 wavelengths, 400-800 nm = 603 points, sigma 0.02 degrees in psi and
0.05 in Delta) fitted with ``data/stacks/oxide_film_fit.toml`` (a Cauchy film, A, B and its
thickness free over 0-1000 nm, on amorphous silicon by one Tauc-Lorentz oscillator, held;
the truth in ``data/synthetic/stack_truth.csv``), in one process:

* fresnel-fit: ``ff.fit_stack(stack, data)`` (a grid of thickness starts scored, up to four
  of its local minima solved by the engine's Levenberg-Marquardt on a thinned copy of the
  file, and those whose bound there does not rule them out on every point): the first call (this
  script makes it first, so it includes compilation) and warm (median of --repeat); whether
  every parameter lies within 4 sigma of the truth; and where the warm time goes (its
  private stages, timed apart: the grid's score on the thinned copy of the file, each
  minimum's solve there and its steps, the best's solve on every point, the forward model of
  the 603 points, the media's indices at the file's wavelengths);
* pyElli (``Solver2x2``) on the same structure: its ``Cauchy`` (``n0 = A``, ``n1 = 1e4 B``:
  its wavelength in nm and a factor 100) and its ``TaucLorentz`` plus ``EpsilonInf``; its psi
  and Delta of the truth against fresnel-fit's (``Delta_pyElli = -Delta``), and with the
  substrate given as a table of fresnel-fit's n + ik; one forward evaluation of the 603 points
  (``Structure.evaluate`` once per angle);
* ``scipy.optimize.least_squares`` on pyElli's forward model with finite differences,
  method "trf" (the stack file's bounds) and "lm", ``x_scale="jac"``, residuals (psi, Delta
  modulo 360) / sigma, from the file's start (A 1.5, B 0, d 100 nm) and from one near the
  truth (d 300 nm): where each lands, its time per fit (median of --peer-repeat), and how many
  forward evaluations it made (its Jacobians' included).

Goal: a warm fit <= 10 ms and >= 50x pyElli driven by scipy from the near start. Figures,
never assertions.

    python benchmarks/bench_stack_fit.py [--repeat 5] [--peer-repeat 3] [--doc docs/performance.md]
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import time
from collections.abc import Callable
from importlib.metadata import version
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize

import fresnel_fit as ff
from _harness import add_doc_argument, doc_block

ROOT = Path(__file__).resolve().parent.parent
STACK = ROOT / "data" / "stacks" / "oxide_film_fit.toml"
DATA = ROOT / "data" / "synthetic" / "oxide_film_psi_delta_noisy.csv"
TRUTH_FILE = ROOT / "data" / "synthetic" / "stack_truth.csv"
NAMES = ("oxide.A", "oxide.B", "oxide.thickness_nm")  # the order of pyElli's x
NEAR_NM = 300.0
GOAL_MS, GOAL_RATIO = 10.0, 50.0


def timed(call: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    """Median seconds of ``repeat`` calls and the last result."""
    times, out = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        out = call()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def truth() -> dict[str, float]:
    with TRUTH_FILE.open(encoding="utf-8") as handle:
        rows = [r for r in csv.DictReader(handle) if r["file"] == DATA.name]
    return {r["parameter"]: float(r["value"]) for r in rows}


def by_angle(data: Any) -> list[dict[str, Any]]:
    """The file's points per angle (pyElli evaluates one angle at a time): wavelengths, psi
    and Delta in pyElli's convention, and their sigmas."""
    points = [
        (c.wavelength_nm, t, psi, delta, s_psi, s_delta)
        for c in data.curves
        for t, psi, delta, s_psi, s_delta in zip(
            c.theta_deg, c.psi_deg, c.delta_deg, c.sigma_psi, c.sigma_delta, strict=True
        )
    ]
    table = np.array(points, float)
    groups = []
    for angle in np.unique(table[:, 1]):
        rows = table[table[:, 1] == angle]
        psi, delta = ff.stack.to_pyelli(rows[:, 2], rows[:, 3])
        groups.append(
            {
                "theta": float(angle),
                "wl": rows[:, 0],
                "psi": psi,
                "delta": delta,
                "s_psi": rows[:, 4],
                "s_delta": rows[:, 5],
            }
        )
    return groups


# --- pyElli ---------------------------------------------------------------------------------
def pyelli_structure(elli: Any, a: float, b: float, d: float, substrate: Any) -> Any:
    """Air, the Cauchy film (ours: n = A + B / lambda**2, lambda in um; pyElli's: n0 +
    100 n1 / lambda**2, lambda in nm, so n1 = 1e4 B), the substrate."""
    film = elli.IsotropicMaterial(elli.Cauchy(n0=a, n1=1e4 * b, n2=0.0))
    air = elli.IsotropicMaterial(elli.ConstantRefractiveIndex(n=1.0))
    return elli.Structure(air, [elli.Layer(film, d)], substrate)


def tauc_lorentz(elli: Any, stack: ff.Stack) -> Any:
    """pyElli's Tauc-Lorentz (Jellison-Modine, no eps_inf of its own) plus EpsilonInf, from
    the stack file's coefficients."""
    c = {k: float(v) for k, v in ff.stack.Medium.of(stack.substrate).coefficients.items()}
    dispersion = elli.TaucLorentz(Eg=c["Eg_eV"]).add(A=c["A1_eV"], E=c["E01_eV"], C=c["C1_eV"])
    return elli.IsotropicMaterial(dispersion + elli.EpsilonInf(eps=c["eps_inf"]))


def pyelli_angles(elli: Any, structure: Any, groups: list[dict[str, Any]]) -> list[Any]:
    return [structure.evaluate(g["wl"], g["theta"], solver=elli.Solver2x2) for g in groups]


def agreement(
    elli: Any, stack: ff.Stack, groups: list[dict[str, Any]], x: dict[str, float], substrate: Any
) -> tuple[float, float]:
    """max |psi - psi_pyElli| and |Delta - Delta_pyElli| (modulo 360) at ``x``, degrees."""
    structure = pyelli_structure(elli, *(x[n] for n in NAMES), substrate)
    dpsi = ddelta = 0.0
    with jax.enable_x64(True):
        for g, r in zip(groups, pyelli_angles(elli, structure, groups), strict=True):
            cos = jnp.cos(jnp.deg2rad(jnp.full(g["wl"].shape, g["theta"])))
            values = {k: jnp.asarray(v) for k, v in x.items()}
            psi, delta = (np.asarray(v) for v in stack.ellipsometry(cos, g["wl"], values=values))
            psi_pe, delta_pe = ff.stack.from_pyelli(r.psi, r.delta)
            dpsi = max(dpsi, float(np.max(np.abs(psi - psi_pe))))
            wrapped = np.mod(delta - delta_pe + 180.0, 360.0) - 180.0
            ddelta = max(ddelta, float(np.max(np.abs(wrapped))))
    return dpsi, ddelta


def scipy_fits(
    elli: Any, substrate: Any, groups: list[dict[str, Any]], stack: ff.Stack, repeat: int
) -> list[dict[str, Any]]:
    """least_squares on pyElli's forward model, each method from both starts."""
    count = [0]

    def residual(x: np.ndarray) -> np.ndarray:
        count[0] += 1
        structure = pyelli_structure(elli, *x, substrate)
        parts = []
        for g, r in zip(groups, pyelli_angles(elli, structure, groups), strict=True):
            d = r.delta - g["delta"]
            parts += [
                (r.psi - g["psi"]) / g["s_psi"],
                (d - 360.0 * np.round(d / 360.0)) / g["s_delta"],
            ]
        return np.concatenate(parts)

    free = stack.free
    naive = np.array([free[n].start for n in NAMES])
    near = naive.copy()
    near[NAMES.index("oxide.thickness_nm")] = NEAR_NM
    bounds = ([free[n].min for n in NAMES], [free[n].max for n in NAMES])
    rows = []
    for method in ("trf", "lm"):
        for label, x0, times in (("file's start", naive, 1), ("near the truth", near, repeat)):
            extra = {"bounds": bounds} if method == "trf" else {}

            def fit(x0: np.ndarray = x0, method: str = method, extra: Any = extra) -> Any:
                count[0] = 0
                return scipy.optimize.least_squares(
                    residual, x0, method=method, x_scale="jac", **extra
                )

            seconds, out = timed(fit, times)
            values = dict(zip(NAMES, (float(v) for v in out.x), strict=True))
            rows.append(
                {
                    "label": f"pyElli + scipy {method}",
                    "start": label,
                    "seconds": seconds,
                    "values": values,
                    "chi2": 2 * float(out.cost),
                    "evals": count[0],
                }
            )
    return rows


# --- fresnel-fit's stages -------------------------------------------------------------------
def stages(stack: ff.Stack, data: Any, x: dict[str, float], repeat: int) -> list[str]:
    """fit_stack's warm stages timed apart, through its private programs (fresnel_fit.stack.
    _fit): one line each. Each minimum is solved on the thinned copy of the file; those its
    bound does not rule out, on every point from there."""
    from fresnel_fit.stack import _fit as sf

    found = sf._from_ellipsometry(data)
    model = sf.stack_model(stack, found.kind)
    shortest = sf._check(stack, found, len(model.names))
    axes = sf._thickness_axes(stack, model, found, shortest)
    thinned = sf._thinned(found, sf._fringes(axes, found))
    setup = sf._setup(model, model.names, found.polarization, sf.DEFAULT_SOLVER, 256)
    lines: list[tuple[str, float, str]] = []

    def solve(curve: Any, z: Any, label: str) -> Any:
        seconds, out = timed(lambda: program(curve._replace(start=z)), repeat)
        steps = int(out.num_steps)
        lines.append(
            (f"{label}: {steps} steps", seconds, f"  ({seconds / steps * 1e3:.2f} ms a step)")
        )
        return out

    with jax.enable_x64(True):
        wavelengths = np.unique(found.wavelength_nm)
        seconds, _ = timed(lambda: sf._indices(stack, wavelengths), repeat)
        lines.append(
            ("media's indices at the file's wavelengths (compiled once; once a fit)", seconds, "")
        )
        candidates, shape = sf._grid(model, axes)
        cap = jnp.asarray(256.0)
        curve = sf._curve(found, jnp.zeros(len(model.names)))._replace(step_cap=cap)
        rough = sf._curve(thinned, jnp.zeros(len(model.names)))._replace(step_cap=cap)
        points, thin = found.theta_deg.size, thinned.theta_deg.size
        score = sf._score_program(setup)
        grid = jnp.asarray(candidates)
        seconds, sse = timed(lambda: np.asarray(score(rough, grid)), repeat)
        lines.append((f"score the grid of {len(candidates)} starts on {thin} points", seconds, ""))
        residual = sf._residual_program(setup)
        truth_values = jnp.asarray([x[n] for n in model.names])
        seconds, _ = timed(lambda: np.asarray(residual(curve, truth_values)), max(repeat, 20))
        lines.append((f"forward model, {points} points (the fit's residual program)", seconds, ""))
        program = sf._solve_program(setup)
        column = list(model.names).index("oxide.thickness_nm")
        thinned_out = []
        for row in candidates[sf._local_minima(sse, shape)]:
            z = sf.z_of_params(setup, jnp.asarray(row))
            label = f"solve from d = {row[column]:.1f} nm on {thin} points"
            thinned_out.append(solve(rough, z, label))
        best = min(thinned_out, key=lambda out: float(out.sse))
        d = float(best.values[column])
        solve(curve, jnp.asarray(best.z), f"solve from there (d = {d:.1f} nm) on {points} points")
    total = sum(seconds for _, seconds, _ in lines) - lines[2][1]
    lines.append(("sum: the indices, the grid, the solves", total, ""))
    return [f"{label:62} {seconds * 1e3:8.2f} ms{note}" for label, seconds, note in lines]


# --- the run --------------------------------------------------------------------------------
def found_truth(
    values: dict[str, float], stderr: dict[str, float] | None, x: dict[str, float]
) -> str:
    if stderr is not None:
        ok = all(abs(values[n] - x[n]) <= 4 * stderr[n] for n in NAMES)
        return "yes (4 sigma)" if ok else "no (4 sigma)"
    ok = abs(values["oxide.thickness_nm"] - x["oxide.thickness_nm"]) <= 0.5
    return "yes (0.5 nm)" if ok else "no (0.5 nm)"


def run(args: argparse.Namespace) -> None:
    stack = ff.Stack.from_toml(STACK)
    data = ff.read_ellipsometry(DATA)
    start = time.perf_counter()
    ours = ff.fit_stack(stack, data)
    first_s = time.perf_counter() - start
    warm_s, ours = timed(lambda: ff.fit_stack(stack, data), args.repeat)
    x = truth()

    try:
        import elli
    except ImportError as error:  # the bench extra's peer
        print(f"fresnel-fit fit_stack: warm {warm_s * 1e3:.1f} ms, first call {first_s:.1f} s")
        print(f"peer: pyElli not run, not installed ({error})")
        return

    groups = by_angle(data)
    points = sum(g["wl"].size for g in groups)
    print(
        f"stack fit: {DATA.name} ({len(groups)} angles x {data.wavelength_nm.size} wavelengths "
        f"= {points} points, psi and Delta) with {STACK.name}; free {', '.join(NAMES)}; "
        f"{os.cpu_count()} cores, {jax.devices()[0].platform}"
    )
    substrate = tauc_lorentz(elli, stack)
    with jax.enable_x64(True):
        n_ours = np.asarray(stack.indices(jnp.asarray(groups[0]["wl"])))[:, -1]
    table = elli.IsotropicMaterial(elli.Table(lbda=groups[0]["wl"], n=n_ours))
    n_pe = substrate.get_refractive_index(groups[0]["wl"])
    n_pe = n_pe[:, 0, 0] if np.ndim(n_pe) == 3 else n_pe
    print(
        f"pyElli {version('pyElli')} Solver2x2 at the truth, against fresnel-fit "
        f"(Delta_pyElli = -Delta):"
    )
    for label, medium in (("its TaucLorentz + EpsilonInf", substrate), ("tabulated n+ik", table)):
        dpsi, ddelta = agreement(elli, stack, groups, x, medium)
        print(f"  substrate {label:30} max |d psi| {dpsi:.1e} deg, max |d Delta| {ddelta:.1e} deg")
    print(
        f"  (substrate index, pyElli's Tauc-Lorentz against ours: max |d n| "
        f"{np.max(np.abs(n_pe - n_ours)):.1e})"
    )
    structure = pyelli_structure(elli, *(x[n] for n in NAMES), substrate)
    forward_s, _ = timed(lambda: pyelli_angles(elli, structure, groups), max(args.repeat, 10))
    tabulated = pyelli_structure(elli, *(x[n] for n in NAMES), table)
    table_s, _ = timed(lambda: pyelli_angles(elli, tabulated, groups), max(args.repeat, 10))
    print(
        f"pyElli forward model, {points} points ({len(groups)} evaluate calls): "
        f"{forward_s * 1e3:.1f} ms (tabulated substrate: {table_s * 1e3:.1f} ms)"
    )
    peers = scipy_fits(elli, substrate, groups, stack, args.peer_repeat)

    print()
    header = (
        f"{'fit':28} {'start':15} {'ms a fit':>9} {'x ff':>7} {'evals':>6} "
        f"{'d nm':>9} {'A':>8} {'B':>9} {'chi2':>11}  truth?"
    )
    print(header)
    print("-" * len(header))
    v = ours.values
    print(
        f"{'fresnel-fit fit_stack':28} {'grid + bound':15} {warm_s * 1e3:9.1f} {1.0:7.2f} "
        f"{'-':>6} {v['oxide.thickness_nm']:9.3f} {v['oxide.A']:8.5f} {v['oxide.B']:9.6f} "
        f"{ours.chi2:11.1f}  {found_truth(v, ours.stderr, x)}"
    )
    for p in peers:
        v = p["values"]
        print(
            f"{p['label']:28} {p['start']:15} {p['seconds'] * 1e3:9.1f} "
            f"{p['seconds'] / warm_s:7.2f} {p['evals']:6d} {v['oxide.thickness_nm']:9.3f} "
            f"{v['oxide.A']:8.5f} {v['oxide.B']:9.6f} {p['chi2']:11.4g}  "
            f"{found_truth(v, None, x)}"
        )
    print(
        f"truth: d {x['oxide.thickness_nm']:g} nm, A {x['oxide.A']:g}, B {x['oxide.B']:g}; "
        f"fresnel-fit's error bars: d {ours.stderr['oxide.thickness_nm']:.2g} nm, "
        f"A {ours.stderr['oxide.A']:.2g}, B {ours.stderr['oxide.B']:.2g}; "
        f"its {ours.message}; grid starts scored {ours.starts[0]}, minima solved on every point "
        f"{ours.starts[1]}, ruled out by their bound {ours.starts[2]}"
    )
    print(
        f"fresnel-fit first call (compilation included): {first_s:.1f} s; warm: median of "
        f"{args.repeat}; pyElli + scipy near the truth: median of {args.peer_repeat}"
    )
    print(
        "x ff: the fit's time over fresnel-fit's warm fit (above 1: slower); evals: forward "
        f"evaluations of the {points} points, finite-difference Jacobians included"
    )
    near = next(p for p in peers if p["label"].endswith("trf") and p["start"] == "near the truth")
    ratio = near["seconds"] / warm_s
    print(
        f"goal: warm <= {GOAL_MS:g} ms: {'met' if warm_s * 1e3 <= GOAL_MS else 'missed'} "
        f"({warm_s * 1e3:.1f} ms, {warm_s * 1e3 / GOAL_MS:.0f}x the goal)"
    )
    print(
        f"goal: >= {GOAL_RATIO:g}x pyElli + scipy trf near the truth: "
        f"{'met' if ratio >= GOAL_RATIO else 'missed'} ({ratio:.2f}x)"
    )
    print()
    print("where fresnel-fit's warm time goes (its stages timed apart):")
    for line in stages(stack, data, x, args.repeat):
        print(f"  {line}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed warm fit_stack calls")
    parser.add_argument(
        "--peer-repeat", type=int, default=3, help="timed scipy fits from the near start"
    )
    add_doc_argument(parser)
    args = parser.parse_args()
    with doc_block(args.doc, "bench_stack_fit"):
        run(args)


if __name__ == "__main__":
    main()
