"""``fresnel-fit bench``: how long each of the library's models takes on this machine.

Each model is jitted and evaluated over ``angles`` random cosines in float32 and float64;
the best of ``repeat`` calls counts (the speed of the kernel, not of a call that waits for
a thread). The table shows ns per evaluation, the cost relative to Schlick, and the scene
planner's cost table (:data:`fresnel_fit.scene.MODEL_COST_NS`) beside it, with a note when
this machine orders the models differently.

The comparison with peers (numpy, Mitsuba 3), the accuracy columns and the tables in
``docs/performance.md`` are made by ``benchmarks/accuracy_cost.py``, which times these same
evaluators.
"""

from __future__ import annotations

import argparse
import functools
import os
import platform
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from . import materials
from ._approx import f82_tint_from_nk, schlick_f82
from ._compile import jit
from ._conductor import conductor, conductor_sp
from ._dielectric import dielectric
from ._error import schlick_error
from ._pbr import f0_from_ior
from ._schlick import schlick
from .scene import MODEL_COST_NS

#: The models timed, in the order of the table.
MODELS = {
    "schlick": "Schlick (F0 from n, k)",
    "schlick_fit": "Schlick, best-fit F0",
    "f82": "F82-tint",
    "dielectric": "exact dielectric",
    "conductor": "exact conductor",
    "conductor_sp": "exact conductor s and p",
}
#: The library material each model is timed on, at 550 nm. The evaluations have no branches
#: on values, so the time does not depend on the material; the dielectric gets a dielectric.
TIMED_ON = {"dielectric": "bk7"}
TIMED_ON_DEFAULT = "gold"
WAVELENGTH_NM = 550.0

Evaluator = Callable[..., jax.Array]


def best_time(fn: Callable[[], Any], repeat: int) -> float:
    """The shortest of ``repeat`` calls of ``fn``, in seconds, after one untimed call."""
    fn()  # compile and warm up
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def parameters(n: float, k: float) -> dict[str, float]:
    """Every timed model's parameters for the index ``n + ik``, computed in float64."""
    with jax.enable_x64(True):
        n64, k64 = jnp.float64(n), jnp.float64(k)
        return {
            "n": n,
            "k": k,
            "f0": float(f0_from_ior(n64, k64)),
            "f0_fit": float(schlick_error(n, k, model="schlick_fit").f0),
            "tint": float(f82_tint_from_nk(n64, k64)),
        }


@functools.cache
def evaluators() -> dict[str, tuple[Evaluator, Callable[[dict[str, float]], tuple[float, ...]]]]:
    """model -> (jitted evaluator of ``(cos, *params)``, the params it takes from
    :func:`parameters`)."""
    return {
        "schlick": (jit(lambda c, f0: schlick(c, f0)), lambda p: (p["f0"],)),
        "schlick_fit": (jit(lambda c, f0: schlick(c, f0)), lambda p: (p["f0_fit"],)),
        "f82": (
            jit(lambda c, f0, t: schlick_f82(c, f0, t)),
            lambda p: (p["f0"], p["tint"]),
        ),
        "dielectric": (jit(lambda c, n: dielectric(c, n)), lambda p: (p["n"],)),
        "conductor": (jit(lambda c, n, k: conductor(c, n, k)), lambda p: (p["n"], p["k"])),
        "conductor_sp": (
            jit(lambda c, n, k: jnp.stack(conductor_sp(c, n, k, jnp.ones((), c.dtype)))),
            lambda p: (p["n"], p["k"]),
        ),
    }


@functools.cache
def timed_parameters(key: str) -> dict[str, float]:
    """The parameters of the material ``key`` is timed on (:data:`TIMED_ON`)."""
    n, k = materials.load(TIMED_ON.get(key, TIMED_ON_DEFAULT)).at(WAVELENGTH_NM)
    return parameters(n, k)


def time_model(key: str, cos: np.ndarray, repeat: int, dtype: Any) -> float:
    """ns per evaluation of model ``key`` over the cosines ``cos``, in ``dtype``.

    Inputs are on the device before the clock starts (a Python or numpy scalar would be
    transferred at every call).
    """
    fn, args_of = evaluators()[key]
    with jax.enable_x64(dtype == jnp.float64):
        c = jnp.asarray(cos, dtype)
        args = [jnp.asarray(a, dtype) for a in args_of(timed_parameters(key))]
        seconds = best_time(lambda: fn(c, *args).block_until_ready(), repeat)
    return seconds / cos.size * 1e9


def environment() -> str:
    """One line naming JAX, numpy and the machine."""
    return (
        f"jax {jax.__version__} ({jax.devices()[0].platform}), numpy {np.__version__}, "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    )


def planner_order_note(ns32: dict[str, float]) -> str:
    """Whether ``ns32`` (model -> float32 ns/eval) orders the planner's models as its cost
    table does."""
    planned = sorted(MODEL_COST_NS, key=MODEL_COST_NS.__getitem__)
    here = sorted(planned, key=ns32.__getitem__)
    if here == planned:
        return "the scene planner's cost order (fresnel_fit.scene.MODEL_COST_NS) holds here"
    return (
        "on this machine the models order as " + ", ".join(here) + "; the scene planner "
        "(fresnel_fit.scene.MODEL_COST_NS) tries " + ", ".join(planned)
    )


def format_timings(ns: dict[str, tuple[float, float]], angles: int, repeat: int) -> str:
    """The table of :func:`run_from_args`: model -> (float32, float64) ns per evaluation."""
    header = f"{'model':30} {'ns f32':>7} {'ns f64':>7} {'vs Schlick':>10} {'planner':>8}"
    lines = [
        f"ns per evaluation over {angles:,} angles, jitted, best of {repeat}",
        environment(),
        "",
        header,
        "-" * len(header),
    ]
    base = ns["schlick"][0]
    for key, (ns32, ns64) in ns.items():
        planned = f"{MODEL_COST_NS[key]:8.2f}" if key in MODEL_COST_NS else f"{'-':>8}"
        lines.append(f"{MODELS[key]:30} {ns32:7.2f} {ns64:7.2f} {ns32 / base:9.1f}x {planned}")
    lines += ["", planner_order_note({key: value[0] for key, value in ns.items()})]
    return "\n".join(lines)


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
        help="timed calls per model and dtype, the best is kept (default: %(default)s)",
    )


def check_arguments(args: argparse.Namespace) -> str | None:
    """A one-line problem with the arguments, or None."""
    if args.angles < 1000:
        return f"--angles: at least 1000, got {args.angles}"
    if args.repeat < 1:
        return f"--repeat: at least 1, got {args.repeat}"
    return None


def run_from_args(args: argparse.Namespace) -> int:
    cos = np.random.default_rng(0).random(args.angles)
    timings = {
        key: (
            time_model(key, cos, args.repeat, jnp.float32),
            time_model(key, cos, args.repeat, jnp.float64),
        )
        for key in MODELS
    }
    print(format_timings(timings, args.angles, args.repeat))
    return 0
