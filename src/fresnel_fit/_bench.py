"""What accuracy costs in time: the benchmark behind ``fresnel-fit bench``.

For each model (Schlick, Schlick with its best-fit F0, F82-tint, exact dielectric, exact
conductor unpolarised, exact conductor s and p) it measures, in one process:

* the maximum absolute error of its float32 evaluator against the exact float64
  reflectance, over 0-90 degrees, for each of six materials at 550 nm;
* its speed in ns per evaluation, jitted, over ``--angles`` angles (default 10**6), in
  float32 and float64, and the cost relative to Schlick;

and the same for its peers on the same inputs: a numpy implementation (float64, complex
arithmetic for the conductor) and, when Mitsuba 3 is installed (the ``bench`` extra),
Mitsuba's ``fresnel``, ``fresnel_conductor`` and ``fresnel_polarized`` on its Dr.Jit LLVM
backend. Then fitting: an F0 fit against an n, k fit of the same curves. It prints one
table, and can write the error-against-time plot (the Pareto front) and the README block.

The exact dielectric applied to a metal drops ``k``: its error there is that of ignoring
absorption, which is the point of the comparison.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import math
import os
import platform
import re
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ._approx import f82_tint_from_nk, schlick_f82
from ._conductor import conductor, conductor_sp, short_form_sp
from ._dielectric import dielectric
from ._error import schlick_error
from ._named import NAMED_550
from ._pbr import f0_from_ior
from ._schlick import schlick

MATERIALS = ("water", "glass", "diamond", "gold", "aluminium", "chromium")
#: The material each model is timed on (the result does not depend on it: no branches).
TIMED_ON = {"dielectric": "glass"}
MODELS = {
    "schlick": "Schlick (F0 from n, k)",
    "schlick_fit": "Schlick, best-fit F0",
    "f82": "F82-tint",
    "dielectric": "exact dielectric (k dropped)",
    "conductor": "exact conductor",
    "conductor_sp": "exact conductor s and p",
}
README_START = "<!-- bench:start -->"
README_END = "<!-- bench:end -->"
ERROR_GRID_DEG = np.linspace(0.0, 90.0, 1801)


# --- numpy peers (textbook formulas, float64 / complex128) ----------------------------------
def numpy_schlick(c: np.ndarray, f0: float) -> np.ndarray:
    result: np.ndarray = f0 + (1 - f0) * (1 - c) ** 5
    return result


def numpy_dielectric(c: np.ndarray, n: float, n_i: float = 1.0) -> np.ndarray:
    eta = n / n_i
    g2 = eta * eta - 1 + c * c
    tir = g2 < 0
    g = np.sqrt(np.where(tir, 0.0, g2))
    r_s = ((c - g) / (c + g)) ** 2
    e2c = eta * eta * c
    r_p = ((e2c - g) / (e2c + g)) ** 2
    result: np.ndarray = np.where(tir, 1.0, 0.5 * (r_s + r_p))
    return result


def numpy_conductor_sp(c: np.ndarray, n: float, k: float, n_i: float = 1.0) -> np.ndarray:
    index = (n + 1j * k) / n_i
    n_cos_t = np.sqrt(index * index - (1 - c * c))
    r_s = (c - n_cos_t) / (c + n_cos_t)
    r_p = (index * index * c - n_cos_t) / (index * index * c + n_cos_t)
    return np.stack([np.abs(r_s) ** 2, np.abs(r_p) ** 2])


def moeller_conductor(c: Any, n: Any, k: Any) -> Any:
    """Mitsuba 3's ``fresnel_conductor`` formula (:func:`short_form_sp`), unpolarised, in jnp.

    Run through XLA beside Mitsuba's own Dr.Jit build of it, it separates the cost of the
    formula from the cost of the compiler.
    """
    r_s, r_p = short_form_sp(c, n, k)
    return 0.5 * (r_s + r_p)


def numpy_conductor(c: np.ndarray, n: float, k: float, n_i: float = 1.0) -> np.ndarray:
    result: np.ndarray = numpy_conductor_sp(c, n, k, n_i).mean(axis=0)
    return result


# --- measurements --------------------------------------------------------------------------
@dataclass
class Row:
    label: str
    errors: dict[str, float]  # material -> max |R - R_exact|
    ns32: float
    ns64: float = math.nan
    group: str = "fresnel-fit"  # or "numpy", "Mitsuba 3"
    key: str = ""

    @property
    def max_error(self) -> float:
        return max(self.errors.values())


@dataclass
class FitRow:
    label: str
    us_per_curve: float
    us_single: float
    errors: dict[str, float]


@dataclass
class Bench:
    angles: int
    repeat: int
    rows: list[Row] = field(default_factory=list)
    fits: list[FitRow] = field(default_factory=list)
    mitsuba: str = ""  # version, or why it was not run
    environment: str = ""


def _blocking(fn: Callable[..., Any], *args: Any) -> Any:
    return fn(*args).block_until_ready()


def best_time(fn: Callable[[], Any], repeat: int) -> float:
    fn()  # warm up (and compile)
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def _parameters(name: str) -> dict[str, float]:
    """Every model's parameters for a material, computed in float64."""
    m = NAMED_550[name]
    with jax.enable_x64(True):
        n, k = jnp.float64(m.n), jnp.float64(m.k)
        return {
            "n": m.n,
            "k": m.k,
            "f0": float(f0_from_ior(n, k)),
            "f0_fit": float(schlick_error(m.n, m.k, model="schlick_fit").f0),
            "tint": float(f82_tint_from_nk(n, k)),
        }


def _evaluators() -> dict[
    str, tuple[Callable[..., Any], Callable[[dict[str, float]], tuple[float, ...]]]
]:
    """model -> (jitted evaluator of (cos, *params), params of a material)."""
    return {
        "schlick": (jax.jit(lambda c, f0: schlick(c, f0)), lambda p: (p["f0"],)),
        "schlick_fit": (jax.jit(lambda c, f0: schlick(c, f0)), lambda p: (p["f0_fit"],)),
        "f82": (
            jax.jit(lambda c, f0, t: schlick_f82(c, f0, t)),
            lambda p: (p["f0"], p["tint"]),
        ),
        "dielectric": (jax.jit(lambda c, n: dielectric(c, n)), lambda p: (p["n"],)),
        "conductor": (jax.jit(lambda c, n, k: conductor(c, n, k)), lambda p: (p["n"], p["k"])),
        "conductor_sp": (
            jax.jit(lambda c, n, k: jnp.stack(conductor_sp(c, n, k, jnp.ones((), c.dtype)))),
            lambda p: (p["n"], p["k"]),
        ),
    }


def _exact(name: str, cos: np.ndarray, sp: bool) -> np.ndarray:
    m = NAMED_550[name]
    with jax.enable_x64(True):
        r_s, r_p = conductor_sp(
            jnp.asarray(cos, jnp.float64), jnp.float64(m.n), jnp.float64(m.k), jnp.float64(1.0)
        )
        return np.asarray(jnp.stack([r_s, r_p]) if sp else 0.5 * (r_s + r_p))


def _error(values: Any, name: str, cos: np.ndarray, sp: bool) -> float:
    return float(np.max(np.abs(np.asarray(values, np.float64) - _exact(name, cos, sp))))


def measure_models(bench: Bench, params: dict[str, dict[str, float]]) -> None:
    rng = np.random.default_rng(0)
    cos_timed = rng.random(bench.angles)
    cos_grid = np.cos(np.radians(ERROR_GRID_DEG))
    for key, (fn, args_of) in _evaluators().items():
        errors = {}
        for name in MATERIALS:
            single = [np.float32(a) for a in args_of(params[name])]
            errors[name] = _error(
                fn(jnp.asarray(cos_grid, jnp.float32), *single),
                name,
                cos_grid,
                key == "conductor_sp",
            )
        timed = params[TIMED_ON.get(key, "gold")]
        ns = []
        for dtype in (jnp.float32, jnp.float64):
            with jax.enable_x64(dtype == jnp.float64):
                c = jnp.asarray(cos_timed, dtype)
                args: list[Any] = [jnp.asarray(a, dtype) for a in args_of(timed)]
                seconds = best_time(functools.partial(_blocking, fn, c, *args), bench.repeat)
            ns.append(seconds / bench.angles * 1e9)
        bench.rows.append(Row(MODELS[key], errors, ns[0], ns[1], key=key))

    fn = jax.jit(moeller_conductor)
    errors = {
        name: _error(
            fn(
                jnp.asarray(cos_grid, jnp.float32),
                np.float32(params[name]["n"]),
                np.float32(params[name]["k"]),
            ),
            name,
            cos_grid,
            False,
        )
        for name in MATERIALS
    }
    c32 = jnp.asarray(cos_timed, jnp.float32)
    gold = (jnp.float32(params["gold"]["n"]), jnp.float32(params["gold"]["k"]))  # on device
    seconds = best_time(lambda: fn(c32, *gold).block_until_ready(), bench.repeat)
    bench.rows.append(
        Row(
            "Mitsuba's formula, jitted by XLA",
            errors,
            seconds / bench.angles * 1e9,
            math.nan,
            "XLA",
            "moeller",
        )
    )

    peers: dict[str, Callable[..., np.ndarray]] = {
        "schlick": lambda c, p: numpy_schlick(c, p["f0"]),
        "dielectric": lambda c, p: numpy_dielectric(c, p["n"]),
        "conductor": lambda c, p: numpy_conductor(c, p["n"], p["k"]),
        "conductor_sp": lambda c, p: numpy_conductor_sp(c, p["n"], p["k"]),
    }
    for key, fn in peers.items():
        errors = {
            name: _error(fn(cos_grid, params[name]), name, cos_grid, key == "conductor_sp")
            for name in MATERIALS
        }
        timed = params[TIMED_ON.get(key, "gold")]
        seconds = best_time(functools.partial(fn, cos_timed, timed), max(3, bench.repeat // 4))
        bench.rows.append(
            Row(
                f"numpy {MODELS[key]}", errors, math.nan, seconds / bench.angles * 1e9, "numpy", key
            )
        )
    _measure_mitsuba(bench, params, cos_timed, cos_grid)


def _measure_mitsuba(
    bench: Bench, params: dict[str, dict[str, float]], cos_timed: np.ndarray, cos_grid: np.ndarray
) -> None:
    try:
        dr: Any = importlib.import_module("drjit")
        mi: Any = importlib.import_module("mitsuba")
        mi.set_variant("llvm_ad_rgb")
    except Exception as error:  # not installed, or no LLVM: say so in the table
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        bench.mitsuba = f"not run ({reason[:120]})"
        return
    bench.mitsuba = f"Mitsuba {mi.__version__}, Dr.Jit {dr.__version__}, LLVM backend"

    def run(key: str, c: Any, p: dict[str, float]) -> Any:
        if key == "dielectric":
            return mi.fresnel(c, mi.Float(p["n"]))[0]
        eta = mi.Complex2f(p["n"], p["k"])
        if key == "conductor":
            return mi.fresnel_conductor(c, eta)
        a_s, a_p, *_ = mi.fresnel_polarized(c, eta)
        return (dr.squared_norm(a_s), dr.squared_norm(a_p))

    def evaluate(key: str, c: Any, p: dict[str, float]) -> Any:
        out = run(key, c, p)
        dr.eval(out)
        dr.sync_thread()
        return out

    c_grid = mi.Float(cos_grid.astype(np.float32))
    c_timed = mi.Float(cos_timed.astype(np.float32))
    for key in ("dielectric", "conductor", "conductor_sp"):
        errors = {}
        for name in MATERIALS:
            p = params[name]
            if key == "dielectric":
                p = {**p, "k": 0.0}
            out = evaluate(key, c_grid, p)
            values = (
                np.stack([np.asarray(o) for o in out])
                if isinstance(out, tuple)
                else np.asarray(out)
            )
            errors[name] = _error(values, name, cos_grid, key == "conductor_sp")
        timed = params[TIMED_ON.get(key, "gold")]
        seconds = best_time(functools.partial(evaluate, key, c_timed, timed), bench.repeat)
        label = {
            "dielectric": "fresnel",
            "conductor": "fresnel_conductor",
            "conductor_sp": "fresnel_polarized",
        }[key]
        bench.rows.append(
            Row(
                f"Mitsuba {label}", errors, seconds / bench.angles * 1e9, math.nan, "Mitsuba 3", key
            )
        )


def measure_fits(bench: Bench, curves: int = 1024) -> None:
    from ._fit import fit_f0, fit_nk

    theta = np.linspace(0.0, 90.0, 91)
    cos = np.cos(np.radians(theta))
    rng = np.random.default_rng(1)
    names = [MATERIALS[i % len(MATERIALS)] for i in range(curves)]
    clean = np.stack([_exact(name, cos, False) for name in names])
    data = np.clip(clean + rng.normal(0, 1e-3, clean.shape), 0, 1)
    grid = np.cos(np.radians(ERROR_GRID_DEG))

    def schlick_model(v: np.ndarray) -> Any:
        return schlick(grid, v[0])

    def conductor_model(v: np.ndarray) -> Any:
        return conductor(grid, v[0], v[1])

    for label, fit, model in (
        ("fit_f0 -> Schlick", fit_f0, schlick_model),
        ("fit_nk -> exact conductor", fit_nk, conductor_model),
    ):
        fit(theta, data, sigma=1e-3)  # compile both shapes before timing
        fit(theta, data[0], sigma=1e-3)
        start = time.perf_counter()
        result = fit(theta, data, sigma=1e-3)
        per_curve = (time.perf_counter() - start) / curves * 1e6
        single = best_time(functools.partial(fit, theta, data[0], sigma=1e-3), bench.repeat) * 1e6
        errors: dict[str, float] = {}
        with jax.enable_x64(True):
            for i, name in enumerate(MATERIALS):  # the first curve of each material
                errors[name] = _error(model(result.values[i]), name, grid, False)
        bench.fits.append(FitRow(label, per_curve, single, errors))


def run_bench(angles: int = 1_000_000, repeat: int = 20, fits: bool = True) -> Bench:
    bench = Bench(angles=angles, repeat=repeat)
    bench.environment = (
        f"jax {jax.__version__} ({jax.devices()[0].platform}), numpy {np.__version__}, "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    )
    params = {name: _parameters(name) for name in MATERIALS}
    measure_models(bench, params)
    if fits:
        measure_fits(bench)
    return bench


# --- reporting ------------------------------------------------------------------------------
def _e(x: float) -> str:
    return f"{x:8.1e}"


def _ns(x: float) -> str:
    return f"{'-':>7}" if math.isnan(x) else f"{x:7.2f}"


def format_table(bench: Bench) -> str:
    short = {
        "water": "water",
        "glass": "glass",
        "diamond": "diamond",
        "gold": "gold",
        "aluminium": "alum.",
        "chromium": "chrom.",
    }
    lines = [
        f"accuracy against cost: max |R - R_exact| over 0-90 degrees (float32 evaluators, "
        f"exact float64 reference), ns/eval over {bench.angles:,} angles (best of {bench.repeat})",
        bench.environment,
        f"peer: {bench.mitsuba or 'Mitsuba not run'}",
        "",
    ]
    header = (
        f"{'model':36}"
        + "".join(f"{short[m]:>9}" for m in MATERIALS)
        + f" {'ns f32':>7} {'ns f64':>7} {'vs Schlick':>10}"
    )
    lines += [header, "-" * len(header)]
    schlick32 = next(r.ns32 for r in bench.rows if r.key == "schlick" and r.group == "fresnel-fit")
    for row in bench.rows:
        ns = row.ns32 if not math.isnan(row.ns32) else row.ns64
        label = row.label if row.group == "fresnel-fit" else f"  {row.label}"
        lines.append(
            f"{label[:36]:36}"
            + "".join(f"{_e(row.errors[m]):>9}" for m in MATERIALS)
            + f" {_ns(row.ns32)} {_ns(row.ns64)} {ns / schlick32:9.1f}x"
        )
    ours = {r.key: r for r in bench.rows if r.group == "fresnel-fit"}
    lines.append("")
    for row in bench.rows:
        if row.group == "Mitsuba 3" and row.key in ours:
            lines.append(
                f"throughput {MODELS[row.key]} float32: fresnel-fit / Mitsuba = "
                f"{row.ns32 / ours[row.key].ns32:.2f}x  (Mitsuba {row.ns32:.2f} ns, "
                f"fresnel-fit {ours[row.key].ns32:.2f} ns)"
            )
    moeller = [r for r in bench.rows if r.key == "moeller"]
    mitsuba = [r for r in bench.rows if r.group == "Mitsuba 3" and r.key == "conductor"]
    if moeller and mitsuba:
        lines.append(
            f"the same formula as Mitsuba's fresnel_conductor, compiled by XLA: "
            f"{moeller[0].ns32:.2f} ns, {moeller[0].ns32 / mitsuba[0].ns32:.2f}x Mitsuba's time"
        )
    if bench.fits:
        lines += [
            "",
            f"{'fitting (91 angles, sigma 1e-3)':36}"
            + "".join(f"{short[m]:>9}" for m in MATERIALS)
            + f" {'us/curve':>9} {'single':>8} {'vs F0':>6}",
        ]
        base = bench.fits[0].us_per_curve
        for fit in bench.fits:
            lines.append(
                f"{fit.label:36}"
                + "".join(f"{_e(fit.errors[m]):>9}" for m in MATERIALS)
                + f" {fit.us_per_curve:9.1f} {fit.us_single:8.0f} {fit.us_per_curve / base:5.1f}x"
            )
        lines.append("(us/curve: one batched call over 1,024 curves; single: one curve, warm)")
    return "\n".join(lines)


def plot_pareto(bench: Bench, path: str | os.PathLike[str]) -> None:
    """Max error over the six materials against ns/eval (float32 where there is one)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ._plot import save_atomic

    floor = 1e-9
    fig, ax = plt.subplots(figsize=(8, 5.5), constrained_layout=True)
    style = {
        "fresnel-fit": ("o", "C0"),
        "XLA": ("D", "C3"),
        "numpy": ("s", "C1"),
        "Mitsuba 3": ("^", "C2"),
    }
    points = []
    for row in bench.rows:
        ns = row.ns32 if not math.isnan(row.ns32) else row.ns64
        err = max(row.max_error, floor)
        marker, colour = style[row.group]
        ax.plot(ns, err, marker, color=colour, ms=7)
        ax.annotate(row.label, (ns, err), xytext=(5, 3), textcoords="offset points", fontsize=7)
        points.append((ns, err))
    front: list[tuple[float, float]] = []
    for ns, err in sorted(points):
        if not front or err < front[-1][1]:
            front.append((ns, err))
    ax.step(
        *zip(*front, strict=True), where="post", color="0.5", lw=1, ls="--", label="Pareto front"
    )
    for group, (marker, colour) in style.items():
        ax.plot([], [], marker, color=colour, label=group)
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="ns per evaluation (float32; numpy float64)",
        ylabel=f"max |R - R_exact| over 6 materials (floor {floor:g})",
    )
    ax.set_title(f"What accuracy costs: {bench.angles:,} angles")
    ax.legend(fontsize="small")
    save_atomic(fig, path)


def update_readme(path: str | os.PathLike[str], table: str, png: str | None) -> None:
    """Replace the block between the bench markers in ``path`` (atomically)."""
    target = Path(path)
    text = target.read_text(encoding="utf-8")
    if README_START not in text or README_END not in text:
        raise ValueError(f"{path}: no {README_START} ... {README_END} block to replace")
    block = f"{README_START}\n```\n{table}\n```\n"
    if png:
        block += f"\n![accuracy against cost]({os.path.relpath(png, target.parent)})\n"
    block += README_END
    new = re.sub(
        re.escape(README_START) + ".*?" + re.escape(README_END), lambda _: block, text, flags=re.S
    )
    handle = tempfile.NamedTemporaryFile(
        "w", dir=target.parent, prefix=f".{target.name}.", delete=False, encoding="utf-8"
    )
    with handle:
        handle.write(new)
    os.replace(handle.name, target)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--angles",
        type=int,
        default=1_000_000,
        metavar="N",
        help="angles per timed evaluation (default: %(default)s)",
    )
    parser.add_argument(
        "--repeat",
        type=int,
        default=20,
        metavar="N",
        help="timed repeats, the best is kept (default: %(default)s)",
    )
    parser.add_argument("--no-fits", action="store_true", help="skip the fitting rows")
    parser.add_argument("--png", metavar="PNG", help="write the error-against-time plot")
    parser.add_argument(
        "--readme",
        metavar="MD",
        help=f"replace the {README_START} block of this file with the table",
    )


def check_arguments(args: argparse.Namespace) -> str | None:
    """A one-line problem with the arguments, or None."""
    if args.angles < 1000:
        return f"--angles: at least 1000, got {args.angles}"
    if args.repeat < 1:
        return f"--repeat: at least 1, got {args.repeat}"
    for option in ("png", "readme"):
        target = getattr(args, option)
        if target is not None and not Path(target).resolve().parent.is_dir():
            return f"--{option} {target}: folder {Path(target).parent} does not exist"
    if args.readme is not None:
        if not Path(args.readme).is_file():
            return f"--readme {args.readme}: no such file"
        text = Path(args.readme).read_text(encoding="utf-8", errors="replace")
        if README_START not in text or README_END not in text:
            return f"--readme {args.readme}: no {README_START} ... {README_END} block to replace"
    return None


def run_from_args(args: argparse.Namespace) -> int:
    bench = run_bench(args.angles, args.repeat, fits=not args.no_fits)
    table = format_table(bench)
    print(table)
    if args.png:
        plot_pareto(bench, args.png)
        print(f"wrote {args.png}")
    if args.readme:
        update_readme(args.readme, table, args.png)
        print(f"updated {args.readme}")
    return 0
