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

In a fit with shared parameters a curve's held solve is its whole group's joint solve (a copy
of the group per curve, every other parameter free): holding the shared values at the fit's
would leave their uncertainty out, and the limit too tight (by a sixth for two curves of one
scale under total reflection).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax import Array

from .._compile import FIT_OPTIONS, Jitted
from . import _shared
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
    joint: tuple[_shared.Plan, np.ndarray] | None = None,
) -> Solution:
    """``best`` with every pending upper limit computed from the exact profile.

    ``holding(name)``: the setup of the same fit with ``name`` (and any shared parameter)
    held. ``joint``: the plan and each curve's group of a fit with shared parameters, whose
    profiles of a curve's own parameter solve its group again (:class:`_JointProfile`)."""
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
        chi2: _Profile | _JointProfile
        if joint is not None and name not in joint[0].shared:
            chi2 = _JointProfile(*joint, curves, best, rows, j)
        else:
            held = holding(name)
            # with nothing else to fit, the fit's own setup evaluates chi2, taking no step
            solving, steps = (setup, 0) if not held.free else (held, held.max_steps)
            chi2 = _Profile(solving, steps, curves, best, rows, j)
        upper[rows, j] = _limits(chi2, best, rows, j)
    return best._replace(upper_95=upper, upper_pending=np.zeros_like(pending))


def _limits(chi2: _Profile | _JointProfile, best: Solution, rows: np.ndarray, j: int) -> np.ndarray:
    """The exact upper limits of parameter ``j`` of curves ``rows`` (NaN where not
    consistent with 0)."""
    unit = np.where(np.isfinite(chi2.unit) & (chi2.unit > 0), chi2.unit, 1.0)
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
        #: chi2's unit: 1 with absolute sigma, else the curve's residual variance
        self.unit = np.where(np.isnan(best.chi2_dof[rows]), best.residual_variance[rows], 1.0)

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


class _JointProfile:
    """:class:`_Profile` of a fit with shared parameters: each curve's group solved again
    with the curve's parameter ``j`` held (a copy of the group per curve, all in one joint
    solve), reported as the curve's chi2 at the fit plus its group's rise, so that the
    targets of :func:`_limits` hold; without sigma the unit is the group's pooled residual
    variance, as the joint fit's error bars'."""

    def __init__(
        self,
        plan: _shared.Plan,
        group: np.ndarray,
        curves: Curve,
        best: Solution,
        rows: np.ndarray,
        j: int,
    ):
        self.plan, self.j, self.curves = plan, j, curves
        self.members = [np.flatnonzero(group == group[r]) for r in rows]
        self.position = np.array(
            [int(np.flatnonzero(m == r)[0]) for m, r in zip(self.members, rows, strict=True)]
        )
        self.values = np.array(best.values, float)
        sse = np.where(np.isfinite(best.sse), best.sse, 0.0)
        group_sse = np.array([sse[m].sum() for m in self.members])
        self.rest = group_sse - sse[rows]  # the other members' chi2 at the fit
        dof = np.array([best.dof[m].sum() for m in self.members]) - len(plan.shared)
        pooled = group_sse / np.maximum(dof, 1)
        self.unit = np.where(np.isnan(best.chi2_dof[rows]), pooled, 1.0)
        own = list(plan.own_index)
        self.own_column = own.index(plan.full.free.index(plan.full.model.names[j]))

    def __call__(self, which: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # as many copies as a power of two (repeating some): few compiled shapes
        copies = max(MIN_ROWS, 1 << (len(self.members) - 1).bit_length())
        pick, held_at = np.resize(which, copies), np.resize(x, copies)
        sizes = np.array([self.members[w].size for w in pick])
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        index = np.concatenate([self.members[w] for w in pick])
        copy = np.repeat(np.arange(copies), sizes)
        held_rows = starts + self.position[pick]
        values = self.values[index]
        values[held_rows, self.j] = held_at
        with jax.enable_x64(True):
            z = np.asarray(z_of_params(self.plan.full, jnp.asarray(values)))
        own, shared = z[:, self.plan.own_index], z[starts][:, self.plan.shared_index]
        hold = np.zeros(own.shape, bool)
        hold[held_rows, self.own_column] = True
        picked = Curve(*(np.asarray(a)[index] for a in self.curves))
        padded, padded_copy, rows = _shared._padded(picked, copy)
        plan = dataclasses.replace(self.plan, groups=_shared.padded_size(copies))
        start = np.zeros((plan.groups, shared.shape[1]))
        start[:copies] = shared
        solved, _ = _shared._joint(plan, padded, padded_copy, own[rows], start, hold[rows])
        sse = np.asarray(solved.sse)[:copies]
        chi2 = np.where(np.isfinite(sse), sse - self.rest[pick], np.inf)
        return chi2[: which.size], _shared._converged(solved)[:copies][: which.size]


@functools.lru_cache(maxsize=32)
def _held_program(setup: Setup) -> Jitted:
    """The least chi2 of each curve over ``setup``'s free parameters, from its given start:
    the engine's bounded solve without its scoring of starts and its summary, which a
    profile does not need (a smaller program, compiled sooner)."""

    def one(curve: Curve) -> tuple[Array, Array]:
        clean, cos, problem, m = _checked(setup, curve)
        sol = bounded_solve(setup, clean, cos, clean.start, m)
        r = residual_fn(setup, clean, cos)(sol.value, None)
        converged = sol.result == optx.RESULTS.successful
        return jnp.where(problem == 0, jnp.sum(r * r), jnp.inf), converged

    return Jitted(jax.vmap(one), FIT_OPTIONS)
