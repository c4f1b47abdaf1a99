"""Exact profile-likelihood upper limits, where the summary's parabola fails its check.

The summary's upper limit of a ``"square"`` parameter (``k``) is a parabola in ``k**2``;
past a critical angle R falls linearly in k and that parabola can be many times too narrow,
which the summary detects and marks pending (``_one._upper_limits``). For those curves
alone (but the poorly determined, which keep no limit), chi2 with the parameter held is
minimised over the others (a batch solve from the fit's own values) at 0, then on a bracket
grown by BRACKET_GROWTH and bisected in log k, to where it rises UPPER_DELTA above its
least value. The limit reported is the bracket's upper end. A held solve that stopped short
of its minimum overstates chi2, so only converged solves may close the bracket (one that
did not counts as within the target) and the limit never understates the profile; a curve
whose solve at 0 did not converge keeps no limit. Curves that are not pending pay nothing.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax import Array

from .._compile import FIT_OPTIONS, Jitted
from ._one import (
    CONSISTENT_DELTA,
    UPPER_DELTA,
    Curve,
    Setup,
    Solution,
    _checked,
    bounded_solve,
    residual_fn,
    z_of_params,
)

#: Factor by which an open bracket grows, and the relative width at which bisection stops.
BRACKET_GROWTH = 4.0
BRACKET_RTOL = 1e-3
#: Bracket steps at most (growths from 1e-12 reach 4**60 times that).
MAX_STEPS = 80
#: Where an open bracket starts when the fit's value is 0 and its error bar is no guide.
SMALLEST = 1e-12
#: Rows of the held solves at least (fewer are padded): few compiled shapes.
MIN_ROWS = 8


def resolve(
    setup: Setup,
    curves: Curve,
    best: Solution,
    holding: Callable[[str], Setup],
) -> Solution:
    """``best`` with every pending upper limit computed from the exact profile.

    ``holding(name)``: the setup of the same fit with ``name`` (and any shared parameter,
    which stays at its fitted value) held."""
    # A poorly determined fit keeps no limit (NaN): it is flagged, and in its flat valley
    # (near-normal data, which cannot tell n from k) each held solve would crawl.
    determined = (best.problem == 0) & (best.vague == 0)
    pending = np.asarray(best.upper_pending, bool) & determined[:, None]
    if not pending.any():
        return best._replace(upper_pending=np.zeros_like(best.upper_pending))
    upper = np.array(best.upper_95, float)
    for j in map(int, np.flatnonzero(pending.any(axis=0))):
        name = setup.model.names[j]
        rows = np.flatnonzero(pending[:, j])
        held = holding(name)
        # with nothing else to fit, the fit's own setup evaluates chi2, taking no step
        solving, steps = (setup, 0) if not held.free else (held, held.max_steps)
        upper[rows, j] = _limits(_Profile(solving, steps, curves, best, rows, j), best, rows, j)
    return best._replace(upper_95=upper, upper_pending=np.zeros_like(pending))


def _limits(chi2: _Profile, best: Solution, rows: np.ndarray, j: int) -> np.ndarray:
    """The exact upper limits of parameter ``j`` of curves ``rows`` (NaN where not
    consistent with 0)."""
    unit = np.where(np.isnan(best.chi2_dof[rows]), best.residual_variance[rows], 1.0)
    unit = np.where(np.isfinite(unit) & (unit > 0), unit, 1.0)
    at_zero, settled = chi2(np.arange(rows.size), np.zeros(rows.size))
    lowest = np.fmin(best.sse[rows], at_zero)
    consistent = settled & ((at_zero - lowest) / unit < CONSISTENT_DELTA)
    target = lowest + UPPER_DELTA * unit
    value = np.where(np.isfinite(best.values[rows, j]), best.values[rows, j], 0.0)
    lo = np.where(at_zero <= target, 0.0, value)  # chi2 at lo is within the target
    hi = np.full(rows.size, np.inf)
    first = np.maximum(np.nan_to_num(best.stderr[rows, j], posinf=0.0), SMALLEST)  # lo = 0
    going = consistent.copy()
    for _ in range(MAX_STEPS):
        open_ = np.isinf(hi)
        going &= open_ | (hi > lo * (1 + BRACKET_RTOL))
        if not going.any():
            break
        closed_hi = np.where(open_, 1.0, hi)  # no inf in the branch np.where discards
        x = np.where(
            open_,
            np.where(lo > 0, BRACKET_GROWTH * lo, first),
            np.where(lo > 0, np.sqrt(lo * closed_hi), closed_hi / BRACKET_GROWTH),
        )
        which = np.flatnonzero(going)
        value, settled = chi2(which, x[which])
        above = settled & (value > target[which])  # an unsettled chi2 may overstate
        hi[which] = np.where(above, x[which], hi[which])
        lo[which] = np.where(above, lo[which], x[which])
    # a bracket that never closed (chi2 flat out to 4**60 times the start) has no limit
    return np.where(consistent & np.isfinite(hi) & ~going, hi, np.nan)


class _Profile:
    """chi2 of curves ``rows`` with parameter ``j`` held at given values, minimised over
    the others from the fit's values (inf where that solve fails), and whether each solve
    converged."""

    def __init__(
        self, held: Setup, steps: int, curves: Curve, best: Solution, rows: np.ndarray, j: int
    ):
        self.held, self.steps, self.j = held, steps, j
        self.curves = Curve(*(np.asarray(a)[rows] for a in curves))
        # every parameter the held setup does not fit is held at its fitted value
        self.values = np.array(best.values[rows], float)

    def __call__(self, which: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # every call solves as many curves as the first, a power of two (repeating some),
        # so that one compiled shape serves every round of the bracket and many batches
        size = max(MIN_ROWS, 1 << (self.values.shape[0] - 1).bit_length())
        values = np.resize(self.values[which], (size, self.values.shape[1]))
        values[:, self.j] = np.resize(x, size)
        picked = Curve(*(a[np.resize(which, size)] for a in self.curves))
        with jax.enable_x64(True):  # the values' float64, as the fit's
            z = np.asarray(z_of_params(self.held, jnp.asarray(values)))
            trial = picked._replace(
                fixed=values,
                start=z,
                given=np.ones(size, bool),
                damping=np.zeros(size),
                step_cap=np.full(size, float(self.steps)),
            )
            sse, converged = map(np.asarray, _held_program(self.held)(trial))
        chi2 = np.where(np.isfinite(sse), sse, np.inf)[: which.size]
        # with nothing to fit (no steps) chi2 is exact
        return chi2, (converged | (self.steps == 0))[: which.size]


@functools.lru_cache(maxsize=32)
def _held_program(setup: Setup) -> Jitted:
    """The least chi2 of each curve over ``setup``'s free parameters, from its given start:
    the engine's bounded solve without its scoring of starts and its summary, which a
    profile does not need (a smaller program, compiled sooner)."""

    def one(curve: Curve) -> tuple[Array, Array]:
        clean, cos, problem, _ = _checked(setup, curve)
        sol = bounded_solve(setup, clean, cos, clean.start)
        r = residual_fn(setup, clean, cos)(sol.value, None)
        converged = sol.result == optx.RESULTS.successful
        return jnp.where(problem == 0, jnp.sum(r * r), jnp.inf), converged

    return Jitted(jax.vmap(one), FIT_OPTIONS)
