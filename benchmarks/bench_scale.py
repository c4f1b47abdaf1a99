"""Fitting at scale: heterogeneous batches against scipy, and the evaluation roofline.

In one process, on the same inputs:

* ``fit_nk`` over --curves heterogeneous curves (default 10**5): the library's metals and
  dielectrics at 41 wavelengths (380-780 nm), 91 angles, Gaussian noise sigma = 1e-3, and
  one curve in 20 measured only below 20 degrees (poorly conditioned: n and k trade off);
* ``scipy.optimize.least_squares`` (method "lm", from (n, k) = (1, 1), numpy complex128
  residuals) looped over the first --scipy-curves of them: the per-curve time ratio;
* exact conductor float32 over 10**6 angles against Mitsuba 3's ``fresnel_conductor`` (Dr.Jit
  LLVM; needs the ``bench`` extra, libllvm19 and DRJIT_LIBLLVM_PATH) and Schlick float32
  against a plain jitted array negation (a copy through memory) at 10**6 angles (in cache)
  and 10**7 (from memory): the memory-bound floor;
* with --million, the peak resident memory of fitting 10**6 curves of 91 angles.

    python benchmarks/bench_scale.py [--curves 100000] [--scipy-curves 2000] [--million] [--doc MD]
"""

from __future__ import annotations

import argparse
import importlib
import resource
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

import fresnel_fit as ff
from _harness import add_doc_argument, doc_block, mitsuba_problem, numpy_conductor
from fresnel_fit._bench import best_time

THETA = np.linspace(0.0, 90.0, 91)


def make_curves(count: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    wavelengths = np.linspace(380.0, 780.0, 41)
    index = np.array(
        [ff.materials.load(name).at(w) for name in ff.materials.names() for w in wavelengths]
    )
    truth = index[rng.integers(0, len(index), count)]
    c = np.cos(np.radians(THETA))
    with jax.enable_x64(True):
        clean = np.asarray(ff.conductor(c[None, :], truth[:, :1], truth[:, 1:]))
    data = np.clip(clean + rng.normal(0.0, 1e-3, clean.shape), 0.0, 1.0)
    sigma = np.full(data.shape, 1e-3)
    near_normal = np.arange(count) % 20 == 19
    sigma[np.ix_(near_normal, THETA > 20)] = np.inf  # not measured
    return data, sigma, truth, near_normal


def scipy_lm(data: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    from scipy.optimize import least_squares

    c = np.cos(np.radians(THETA))
    out = []
    for r, s in zip(data, sigma, strict=True):
        used = np.isfinite(s)

        def residual(p, r=r, used=used):
            return (numpy_conductor(c[used], p[0], abs(p[1])) - r[used]) / 1e-3

        out.append(least_squares(residual, np.array([1.0, 1.0]), method="lm").x)
    return np.abs(np.array(out))


def best_alternating(
    first: Callable[[], None], second: Callable[[], None], repeat: int, rounds: int = 5
) -> tuple[float, float]:
    """The best time of each of two runs, timed alternately in ``rounds`` rounds of ``repeat``
    calls, so that a slow spell of the shared machine hits both."""
    (t_first, _), (t_second, _) = timed_alternating(first, second, repeat, rounds)
    return t_first, t_second


def timed_alternating(
    first: Callable[[], None], second: Callable[[], None], repeat: int, rounds: int = 5
) -> tuple[tuple[float, float], tuple[float, float]]:
    """``((best, median), (best, median))`` of each run's call times, timed alternately in
    ``rounds`` rounds of ``repeat`` calls (after one call each to warm up)."""
    times: tuple[list[float], list[float]] = ([], [])
    first(), second()
    for _ in range(rounds):
        for fn, out in ((first, times[0]), (second, times[1])):
            for _ in range(repeat):
                start = time.perf_counter()
                fn()
                out.append(time.perf_counter() - start)
    return (min(times[0]), float(np.median(times[0]))), (min(times[1]), float(np.median(times[1])))


def conductor_against_mitsuba(rng: np.random.Generator) -> None:
    """The exact float32 conductor against Mitsuba 3's Dr.Jit ``fresnel_conductor`` (gold at
    550 nm, 10**6 angles), timed alternately (:func:`best_alternating`)."""
    cos = jnp.asarray(rng.random(1_000_000), jnp.float32)
    gold = ff.materials.load("gold").at(550)
    # On the device before the clock starts, like Mitsuba's index (a numpy scalar would be
    # transferred at every call: about 3 % of the time here).
    n, k = jnp.float32(gold[0]), jnp.float32(gold[1])

    def ours() -> None:  # called as a user calls it: the library's compiled program
        ff.conductor(cos, n, k).block_until_ready()

    print("evaluation, 10^6 angles, float32")
    problem = mitsuba_problem()
    if problem is not None:  # the optional peer
        print(f"  exact conductor       {best_time(ours, 20) / cos.size * 1e9:6.2f} ns/eval")
        print(f"  Mitsuba not run ({problem})")
        return
    dr = importlib.import_module("drjit")
    mi = importlib.import_module("mitsuba")
    mi.set_variant("llvm_ad_rgb")
    c_mi, eta = mi.Float(np.asarray(cos)), mi.Complex2f(float(n), float(k))

    def theirs() -> None:
        out = mi.fresnel_conductor(c_mi, eta)
        dr.eval(out)
        dr.sync_thread()

    (t_ours, m_ours), (t_theirs, m_theirs) = timed_alternating(ours, theirs, 10)
    print(f"  exact conductor       {t_ours / cos.size * 1e9:6.2f} ns/eval")
    print(
        f"  Mitsuba conductor     {t_theirs / cos.size * 1e9:6.2f} ns/eval   "
        f"ratio {t_theirs / t_ours:.2f}x (target >= 1.0)"
    )
    per_eval = 1e9 / cos.size
    print(
        f"  median calls          {m_ours * per_eval:6.2f} and {m_theirs * per_eval:.2f} ns/eval:"
        f" ratio {m_theirs / m_ours:.2f}x (a call of XLA's right after other work often runs"
        " both halves of its loop on one thread)"
    )
    print(
        f"  loops over the angles {angle_loops(ff.conductor, cos, n, k)} (one: nothing between "
        "the input and R goes through memory)"
    )


def angle_loops(fn: Callable[..., jax.Array], *args: jax.Array) -> int:
    """How many of the compiled program's kernels run over the full array of angles: 1 when
    XLA fuses the whole evaluation into one loop. A change to the formula can split it (an
    expensive value with several users is not duplicated into them), and each split adds a
    pass through memory: 30-50 % of the time at 10**6 angles, measured on this machine."""
    text = jax.jit(fn).lower(*args).compile().as_text()
    entry = text[text.index("\nENTRY") :]
    size = args[0].size
    return sum(
        1
        for line in entry.splitlines()
        if " fusion(" in line and f"[{size}]" in line.split("=", 1)[1].split("fusion(")[0]
    )


def schlick_against_copy(rng: np.random.Generator) -> None:
    """Schlick float32 against a jitted negation (a copy through memory), in rounds.

    At 10**6 angles the 4 MB input and output sit in this machine's 8 MB last-level cache,
    so the "copy" is a cache copy and Schlick's arithmetic shows; from 10**7
    (40 MB each way) both stream from memory, which is the bound the target is about. The
    two are timed alternately (:func:`best_alternating`).
    """
    schlick = ff.schlick
    negate = jax.jit(lambda c: -c)
    f0 = jnp.float32(0.04)  # on the device, like the conductor's index (see above)
    for size, label in ((1_000_000, "10^6, in cache"), (10_000_000, "10^7, from memory")):
        cos = jnp.asarray(rng.random(size), jnp.float32)

        def run_schlick(c: jax.Array = cos) -> None:
            schlick(c, f0).block_until_ready()

        def run_copy(c: jax.Array = cos) -> None:
            negate(c).block_until_ready()

        t_schlick, t_copy = best_alternating(run_schlick, run_copy, 4)
        target = "   (target <= 1.3x)" if size > 1_000_000 else ""
        print(
            f"  Schlick {label:18s} {t_schlick / size * 1e9:5.2f} ns/eval, copy "
            f"{t_copy / size * 1e9:5.2f}: Schlick / copy {t_schlick / t_copy:.2f}x{target}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--curves", type=int, default=100_000)
    parser.add_argument("--scipy-curves", type=int, default=2_000)
    parser.add_argument("--million", action="store_true")
    add_doc_argument(parser)
    args = parser.parse_args()
    with doc_block(args.doc, "bench_scale"):
        run(args)


def run(args: argparse.Namespace) -> None:
    rng = np.random.default_rng(0)
    data, sigma, truth, near = make_curves(args.curves, rng)

    ff.fit_nk(THETA, data[:2048], sigma=sigma[:2048])  # compile both chunk shapes
    start = time.perf_counter()
    fit = ff.fit_nk(THETA, data, sigma=sigma)
    ours = (time.perf_counter() - start) / args.curves
    m = min(args.scipy_curves, args.curves)
    start = time.perf_counter()
    theirs_values = scipy_lm(data[:m], sigma[:m])
    theirs = (time.perf_counter() - start) / m

    def wrong(values: np.ndarray, true: np.ndarray) -> np.ndarray:
        """Off by more than 10 % (plus 0.02 absolute, for k = 0) in n or k."""
        return np.any(np.abs(values - true) > 0.1 * np.abs(true) + 0.02, axis=-1)

    good = ~near & (truth[:, 1] > 0.5)  # metals measured over every angle
    print(f"fitting {args.curves:,} heterogeneous curves x 91 angles (1 in 20 near-normal only)")
    print(
        f"  fresnel-fit fit_nk      {ours * 1e6:9.1f} us/curve   "
        f"converged {fit.converged.mean():.2%}"
    )
    print(f"  scipy lm looped ({m:,})  {theirs * 1e6:9.1f} us/curve")
    print(f"  ratio scipy / fresnel-fit  {theirs / ours:6.1f}x   (target >= 100x)")
    print(
        f"  near-normal curves flagged poorly determined: {fit.poorly_determined[near].mean():.1%};"
        f" others flagged: {fit.poorly_determined[good].mean():.2%}"
    )
    print(
        "  well-measured metals wrong by > 10 %: fresnel-fit "
        f"{wrong(fit.values[good], truth[good]).mean():.2%}, scipy lm "
        f"{wrong(theirs_values[good[:m]], truth[:m][good[:m]]).mean():.2%}"
    )

    conductor_against_mitsuba(rng)
    schlick_against_copy(rng)
    if args.million:
        big, big_sigma, _, _ = make_curves(1_000_000, rng)
        start = time.perf_counter()
        result = ff.fit_nk(THETA, big, sigma=big_sigma)
        elapsed = time.perf_counter() - start
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
        print(
            f"10^6 curves x 91 angles: {elapsed:.0f} s ({elapsed:.0f} us/curve), "
            f"converged {result.converged.mean():.2%}, peak resident memory {peak:.1f} GiB"
        )


if __name__ == "__main__":
    main()
