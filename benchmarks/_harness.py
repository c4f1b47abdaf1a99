"""What the benchmarks share: peers, the accuracy-cost measurement, and the docs writer.

* numpy peers: the textbook formulas in float64 (complex128 for the conductor);
* the accuracy-cost benchmark (``accuracy_cost.py``): for each model (Schlick, Schlick with
  its best-fit F0, F82-tint, exact dielectric, exact conductor unpolarised, exact conductor
  s and p) the maximum absolute error of its float32 evaluator against the exact float64
  reflectance over 0-90 degrees, for six library materials at 550 nm, and its speed in
  ns per evaluation (the evaluators and timing of ``fresnel-fit bench``); the same for the
  numpy peers, Mitsuba's formula jitted by XLA and, when Mitsuba 3 is installed (the
  ``bench`` extra), Mitsuba's ``fresnel``, ``fresnel_conductor`` and ``fresnel_polarized``
  on its Dr.Jit LLVM backend; then an F0 fit against an n, k fit of the same curves;
* :class:`DocBlock`: a script's printed figures, also written into its block of a Markdown
  file (``make bench`` writes ``docs/performance.md``).

The exact dielectric applied to a metal drops ``k``: its error there is that of ignoring
absorption, which is the point of the comparison.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import io
import math
import os
import re
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import fresnel_fit as ff
from fresnel_fit import _bench, _compile
from fresnel_fit._conductor import conductor_sp, short_form_sp

#: Library materials of the accuracy columns (at 550 nm), with their column headings.
MATERIALS = {
    "water": "water",
    "bk7": "BK7",
    "diamond": "diamond",
    "gold": "gold",
    "aluminium": "alum.",
    "chromium": "chrom.",
}
#: Row labels of the library's models (their keys are those of ``fresnel-fit bench``).
MODELS = {**_bench.MODELS, "dielectric": "exact dielectric (k dropped)"}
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


def numpy_conductor(c: np.ndarray, n: float, k: float, n_i: float = 1.0) -> np.ndarray:
    result: np.ndarray = numpy_conductor_sp(c, n, k, n_i).mean(axis=0)
    return result


def moeller_conductor(c: Any, n: Any, k: Any) -> Any:
    """Mitsuba 3's ``fresnel_conductor`` formula (``short_form_sp``), unpolarised, in jnp.

    Run through XLA beside Mitsuba's own Dr.Jit build of it, it separates the cost of the
    formula from the cost of the compiler.
    """
    r_s, r_p = short_form_sp(c, n, k)
    return 0.5 * (r_s + r_p)


# --- the accuracy-cost measurement -----------------------------------------------------------
@dataclass
class Row:
    label: str
    errors: dict[str, float]  # material -> max |R - R_exact|
    ns32: float
    ns64: float = math.nan
    group: str = "fresnel-fit"  # or "XLA", "numpy", "Mitsuba 3"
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


def material_parameters() -> dict[str, dict[str, float]]:
    """Every model's parameters for each of :data:`MATERIALS` at 550 nm."""
    return {
        name: _bench.parameters(*ff.materials.load(name).at(_bench.WAVELENGTH_NM))
        for name in MATERIALS
    }


def exact(p: dict[str, float], cos: np.ndarray, sp: bool) -> np.ndarray:
    """The float64 exact reflectance of the material ``p`` (unpolarised, or s and p)."""
    with jax.enable_x64(True):
        r_s, r_p = conductor_sp(
            jnp.asarray(cos, jnp.float64), jnp.float64(p["n"]), jnp.float64(p["k"]), 1.0
        )
        return np.asarray(jnp.stack([r_s, r_p]) if sp else 0.5 * (r_s + r_p))


def _error(values: Any, p: dict[str, float], cos: np.ndarray, sp: bool) -> float:
    return float(np.max(np.abs(np.asarray(values, np.float64) - exact(p, cos, sp))))


def measure_models(
    bench: Bench, params: dict[str, dict[str, float]], *, mitsuba: bool = True
) -> None:
    """The library's rows, Mitsuba's formula through XLA, the numpy peers and (with
    ``mitsuba``) Mitsuba's own."""
    cos_timed = np.random.default_rng(0).random(bench.angles)
    cos_grid = np.cos(np.radians(ERROR_GRID_DEG))
    grid32 = jnp.asarray(cos_grid, jnp.float32)
    for key, (fn, args_of) in _bench.evaluators().items():
        sp = key == "conductor_sp"
        errors = {
            name: _error(fn(grid32, *(np.float32(a) for a in args_of(p))), p, cos_grid, sp)
            for name, p in params.items()
        }
        ns32, ns64 = (
            _bench.time_model(key, cos_timed, bench.repeat, dtype)
            for dtype in (jnp.float32, jnp.float64)
        )
        bench.rows.append(Row(MODELS[key], errors, ns32, ns64, key=key))

    fn = _compile.jit(moeller_conductor)  # compiled as the library's own programs are
    errors = {
        name: _error(fn(grid32, np.float32(p["n"]), np.float32(p["k"])), p, cos_grid, False)
        for name, p in params.items()
    }
    c32 = jnp.asarray(cos_timed, jnp.float32)
    gold = _bench.timed_parameters("conductor")
    n, k = jnp.float32(gold["n"]), jnp.float32(gold["k"])  # on the device
    seconds = _bench.best_time(lambda: fn(c32, n, k).block_until_ready(), bench.repeat)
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
    for key, peer in peers.items():
        sp = key == "conductor_sp"
        errors = {name: _error(peer(cos_grid, p), p, cos_grid, sp) for name, p in params.items()}
        timed = _bench.timed_parameters(key)
        seconds = _bench.best_time(
            functools.partial(peer, cos_timed, timed), max(3, bench.repeat // 4)
        )
        bench.rows.append(
            Row(
                f"numpy {MODELS[key]}", errors, math.nan, seconds / bench.angles * 1e9, "numpy", key
            )
        )
    if mitsuba:
        _measure_mitsuba(bench, params, cos_timed, cos_grid)


_MITSUBA_PROBE = """
import drjit as dr, mitsuba as mi
mi.set_variant("llvm_ad_rgb")
c, eta = mi.Float([0.0, 0.5, 1.0] * 1000), mi.Complex2f(0.4, 2.5)
dr.eval(mi.fresnel(c, mi.Float(1.5))[0], mi.fresnel_conductor(c, eta))
dr.eval(mi.fresnel_polarized(c, eta)[0])
"""


def mitsuba_problem() -> str | None:
    """Why Mitsuba 3 cannot run here (one line), or None.

    Tried in a child process first: besides not being installed or finding no LLVM, Dr.Jit
    aborts the whole process when the LLVM it finds cannot compile its kernels.
    """
    child = subprocess.run(
        [sys.executable, "-c", _MITSUBA_PROBE], capture_output=True, text=True, check=False
    )
    if child.returncode == 0:
        return None
    lines = [line.strip() for line in child.stderr.splitlines() if line.strip()]
    last = lines[-1] if lines else f"exit status {child.returncode}"  # a Python exception
    return next((line for line in lines if line.startswith("LLVM ERROR")), last)[:120]


def _measure_mitsuba(
    bench: Bench, params: dict[str, dict[str, float]], cos_timed: np.ndarray, cos_grid: np.ndarray
) -> None:
    problem = mitsuba_problem()
    if problem is not None:  # say so in the table
        bench.mitsuba = f"not run ({problem})"
        return
    dr: Any = importlib.import_module("drjit")
    mi: Any = importlib.import_module("mitsuba")
    mi.set_variant("llvm_ad_rgb")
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
    labels = {
        "dielectric": "fresnel",
        "conductor": "fresnel_conductor",
        "conductor_sp": "fresnel_polarized",
    }
    for key, label in labels.items():
        errors = {}
        for name, p in params.items():
            out = evaluate(key, c_grid, {**p, "k": 0.0} if key == "dielectric" else p)
            values = (
                np.stack([np.asarray(o) for o in out])
                if isinstance(out, tuple)
                else np.asarray(out)
            )
            errors[name] = _error(values, p, cos_grid, key == "conductor_sp")
        timed = _bench.timed_parameters(key)
        seconds = _bench.best_time(functools.partial(evaluate, key, c_timed, timed), bench.repeat)
        bench.rows.append(
            Row(
                f"Mitsuba {label}", errors, seconds / bench.angles * 1e9, math.nan, "Mitsuba 3", key
            )
        )


def measure_fits(bench: Bench, params: dict[str, dict[str, float]], curves: int = 1024) -> None:
    """An F0 fit and an n, k fit of the same noisy curves: time per curve and model error."""
    theta = np.linspace(0.0, 90.0, 91)
    cos = np.cos(np.radians(theta))
    names = list(params)
    clean = np.stack([exact(params[names[i % len(names)]], cos, False) for i in range(curves)])
    rng = np.random.default_rng(1)
    data = np.clip(clean + rng.normal(0, 1e-3, clean.shape), 0, 1)
    grid = np.cos(np.radians(ERROR_GRID_DEG))

    def schlick_model(v: np.ndarray) -> Any:
        return ff.schlick(grid, v[0])

    def conductor_model(v: np.ndarray) -> Any:
        return ff.conductor(grid, v[0], v[1])

    for label, fit, model in (
        ("fit_f0 -> Schlick", ff.fit_f0, schlick_model),
        ("fit_nk -> exact conductor", ff.fit_nk, conductor_model),
    ):
        fit(theta, data, sigma=1e-3)  # compile both shapes before timing
        fit(theta, data[0], sigma=1e-3)
        batch = functools.partial(fit, theta, data, sigma=1e-3)
        one = functools.partial(fit, theta, data[0], sigma=1e-3)
        per_curve = _bench.best_time(batch, 1) / curves * 1e6
        single = _bench.best_time(one, bench.repeat) * 1e6
        result = batch()
        with jax.enable_x64(True):
            errors = {  # the first curve of each material
                name: _error(model(result.values[i]), params[name], grid, False)
                for i, name in enumerate(names)
            }
        bench.fits.append(FitRow(label, per_curve, single, errors))


def run_bench(angles: int = 1_000_000, repeat: int = 20, fits: bool = True) -> Bench:
    bench = Bench(angles=angles, repeat=repeat, environment=_bench.environment())
    params = material_parameters()
    measure_models(bench, params)
    if fits:
        measure_fits(bench, params)
    return bench


def _e(x: float) -> str:
    return f"{x:8.1e}"


def _ns(x: float) -> str:
    return f"{'-':>7}" if math.isnan(x) else f"{x:7.2f}"


def format_table(bench: Bench) -> str:
    lines = [
        f"accuracy against cost: max |R - R_exact| over 0-90 degrees (float32 evaluators, "
        f"exact float64 reference), ns/eval over {bench.angles:,} angles (best of {bench.repeat})",
        bench.environment,
        f"peer: {bench.mitsuba or 'Mitsuba not run'}",
        "",
    ]
    header = (
        f"{'model':36}"
        + "".join(f"{short:>9}" for short in MATERIALS.values())
        + f" {'ns f32':>7} {'ns f64':>7} {'vs Schlick':>10}"
    )
    lines += [header, "-" * len(header)]
    ours = {r.key: r for r in bench.rows if r.group == "fresnel-fit"}
    schlick32 = ours["schlick"].ns32
    for row in bench.rows:
        ns = row.ns32 if not math.isnan(row.ns32) else row.ns64
        label = row.label if row.group == "fresnel-fit" else f"  {row.label}"
        lines.append(
            f"{label[:36]:36}"
            + "".join(f"{_e(row.errors[m]):>9}" for m in MATERIALS)
            + f" {_ns(row.ns32)} {_ns(row.ns64)} {ns / schlick32:9.1f}x"
        )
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
    lines.append(_bench.planner_order_note({key: row.ns32 for key, row in ours.items()}))
    if bench.fits:
        lines += [
            "",
            f"{'fitting (91 angles, sigma 1e-3)':36}"
            + "".join(f"{short:>9}" for short in MATERIALS.values())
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

    from fresnel_fit._plot import save_atomic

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


# --- docs blocks -----------------------------------------------------------------------------
def markers(name: str) -> tuple[str, str]:
    """The comment lines around block ``name`` in a Markdown file."""
    return f"<!-- bench:{name}:start -->", f"<!-- bench:{name}:end -->"


def block_problem(path: str | os.PathLike[str], name: str) -> str | None:
    """Why block ``name`` of ``path`` cannot be written, or None."""
    start, end = markers(name)
    if not Path(path).is_file():
        return f"{path}: no such file"
    text = Path(path).read_text(encoding="utf-8", errors="replace")
    if start not in text or end not in text:
        return f"{path}: no {start} ... {end} block to replace"
    return None


def write_block(
    path: str | os.PathLike[str], name: str, body: str, image: str | None = None
) -> None:
    """Replace block ``name`` of ``path`` with ``body`` as a code block (and ``image``, a
    path, as a picture after it), through a temporary file and a rename."""
    problem = block_problem(path, name)
    if problem:
        raise ValueError(problem)
    target = Path(path)
    start, end = markers(name)
    block = f"{start}\n```\n{body.rstrip()}\n```\n"
    if image:
        alt = name.replace("_", " ")
        block += f"\n![{alt}]({os.path.relpath(image, target.parent)})\n"
    block += end
    text = target.read_text(encoding="utf-8")
    new = re.sub(re.escape(start) + ".*?" + re.escape(end), lambda _: block, text, flags=re.S)
    handle = tempfile.NamedTemporaryFile(
        "w", dir=target.parent, prefix=f".{target.name}.", delete=False, encoding="utf-8"
    )
    with handle:
        handle.write(new)
    os.replace(handle.name, target)


class _Tee(io.TextIOBase):
    def __init__(self, *streams: Any) -> None:
        self.streams = streams

    def write(self, text: str) -> int:
        for stream in self.streams:
            stream.write(text)
        return len(text)

    def flush(self) -> None:
        for stream in self.streams:
            stream.flush()


@contextlib.contextmanager
def doc_block(path: str | None, name: str, image: str | None = None) -> Iterator[None]:
    """Print as usual; with a ``path``, also write what was printed into its block ``name``.

    The block is checked before the benchmark runs (it takes minutes) and written only if
    the benchmark finishes.
    """
    if path is None:
        yield
        return
    problem = block_problem(path, name)
    if problem:
        sys.exit(f"--doc {problem}")
    captured = io.StringIO()
    with contextlib.redirect_stdout(_Tee(sys.stdout, captured)):
        yield
    write_block(path, name, captured.getvalue(), image)
    print(f"wrote its block in {path}")


def add_doc_argument(parser: Any) -> None:
    parser.add_argument(
        "--doc",
        metavar="MD",
        help="also write the figures into this script's block of a Markdown file "
        "(make bench: docs/performance.md)",
    )
