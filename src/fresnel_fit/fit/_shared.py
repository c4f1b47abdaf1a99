"""Parameters shared across curves: one value for all the curves of a group (a global fit).

A shared parameter (one ``scale`` for every wavelength of a file; later one film
thickness) couples the curves of its group, which are then solved together:

1. each curve alone, the shared parameters held at their start: the engine's scoring and
   search of basins find each curve's own minimum;
2. all curves and their groups' shared values at once, by Levenberg-Marquardt on the
   block-sparse normal equations. Each curve's own parameters are eliminated through the
   Schur complement (as bundle adjustment does), so a step costs a few small solves per
   curve and one per group: linear in the number of curves;
3. each curve alone again, the shared values held at the joint solution, from its joint
   local values: the engine's checks and basin search catch a curve that the joint step
   carried into a worse minimum, and step 2 is repeated from there.

The uncertainties are the joint problem's. For a curve with normal blocks ``A`` (own),
``B`` (own x shared), ``C`` (shared) in a group whose Schur complement is
``S = sum(C - B^T A^-1 B)``, the inverse of the whole normal matrix restricted to the
curve's parameters equals the inverse of ``[[A, B], [B^T, B^T A^-1 B + S]]``: that matrix
goes through the one-curve summary, so error bars, correlations, flags and upper limits
all include the uncertainty of the shared values. Without absolute sigma the unit is the
group's pooled residual variance. Each curve's chi-squared counts only its own parameters.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .._compile import FIT_OPTIONS, Jitted
from ._one import (
    POINTS_PER_PARAMETER,
    VAGUE_BOUND,
    VAGUE_FEW,
    VAGUE_NO_DOF,
    Curve,
    Setup,
    Solution,
    _checked,
    _summary,
    box,
    on_bound,
    q_of_z,
    residual_fn,
    weighted_q,
)
from ._solver import pushed_out, residual_and_normal

#: Joint Levenberg-Marquardt: steps, start damping, and the relative decrease of a group's
#: chi-squared below which it has converged.
JOINT_STEPS = 200
JOINT_DAMPING = 1e-3
JOINT_RTOL = 1e-12
#: ... or the step below which it has: ``max|delta| <= atol + rtol max|z|`` over the group's
#: own and shared parameters, the one-curve solver's test and tolerances (it ends the slow
#: approach to a minimum where chi2 is not smooth in z, as k -> 0 under total reflection).
JOINT_STEP_TOL = 1e-10
#: Damping above which no step lowers chi-squared: the group sits at its minimum to rounding.
DAMPING_CAP = 1e12
#: Rounds of steps 2 and 3 at most; and the relative improvement of a curve, alone, over
#: its joint solution that sends it round again.
ROUNDS = 3
BETTER = 1e-6


@dataclasses.dataclass(frozen=True)
class Plan:
    """Where each fitted parameter sits: among a curve's own or its group's shared ones."""

    full: Setup  # every free parameter
    local: Setup  # the curves' own: shared ones held
    shared: tuple[str, ...]
    groups: int  # padded number of groups

    @property
    def own_index(self) -> np.ndarray:
        return np.array([i for i, n in enumerate(self.full.free) if n not in self.shared], int)

    @property
    def shared_index(self) -> np.ndarray:
        return np.array([i for i, n in enumerate(self.full.free) if n in self.shared], int)

    @property
    def shared_columns(self) -> np.ndarray:
        """The shared parameters' columns among the model's parameters."""
        return np.array([self.full.model.names.index(n) for n in self.shared], int)


def _assemble(plan: Plan, own: Array, shared: Array) -> Array:
    """A curve's internal z in the order of ``plan.full.free``, from its own and its
    group's shared parts (by stacking: no scatter)."""
    own_i, shared_i = list(plan.own_index), list(plan.shared_index)
    columns = [
        own[..., own_i.index(j)] if j in own_i else shared[..., shared_i.index(j)]
        for j in range(len(plan.full.free))
    ]
    return jnp.stack(columns, axis=-1)


def _residual_fn(plan: Plan, clean: Curve, cos: Array) -> Callable[[Array, Any], Any]:
    """:func:`_one.residual_fn` of the joint problem, with the empty aux that
    ``residual_and_normal`` passes along."""
    residuals = residual_fn(plan.full, clean, cos)
    return lambda z, _: (residuals(z, None), None)


def _boxes(plan: Plan, clean: Curve, group: Array) -> tuple[tuple[Array, Array], ...]:
    """The solver's box (``_one.box``) of each curve's own parameters, ``(N, own)``, and of
    each group's shared ones, ``(G, shared)``: the box that every member's allows."""
    lower, upper = jax.vmap(functools.partial(box, plan.full))(clean)
    o, s = plan.own_index, plan.shared_index
    shared = (
        jax.ops.segment_max(lower[:, s], group, num_segments=plan.groups),
        jax.ops.segment_min(upper[:, s], group, num_segments=plan.groups),
    )
    return (lower[:, o], upper[:, o]), shared


# --- step 2: the joint solve ----------------------------------------------------------------
class Joint(NamedTuple):
    own: Array  # (N, own) internal z of each curve's own parameters
    shared: Array  # (G, shared) internal z of each group's shared parameters
    blocks: tuple[Array, ...]  # each curve's normal blocks at (own, shared): see _blocks
    stale: Array  # () the blocks and sse are not yet those of (own, shared)
    damping: Array  # (G,)
    growth: Array  # (G,) the factor of the damping's next increase (Nielsen's nu)
    sse: Array  # (G,) the group's chi-squared at (own, shared)
    done: Array  # (G,) converged or stalled
    steps: Array  # ()


def _blocks(plan: Plan, packed: Array) -> tuple[Array, ...]:
    """A curve's normal matrix in z split into own (o) and shared (s) blocks:
    ``A_oo, B_os, C_ss, g_o, g_s, r^T r``."""
    o, s = plan.own_index, plan.shared_index
    normal, gradient = packed[..., :-1, :-1], packed[..., :-1, -1]
    a = normal[..., o[:, None], o[None, :]]
    b = normal[..., o[:, None], s[None, :]]
    c = normal[..., s[:, None], s[None, :]]
    return a, b, c, gradient[..., o], gradient[..., s], packed[..., -1, -1]


def _damped(a: Array, damping: Array) -> Array:
    """``a + damping diag(a)`` (Marquardt's scaling), 1 on a zero diagonal so that a
    parameter without effect (or a curve without points) takes no step."""
    d = jnp.diagonal(a, axis1=-2, axis2=-1)
    extra = damping[..., None] * d + (d <= 0)
    damped: Array = a + extra[..., None] * jnp.eye(a.shape[-1], dtype=a.dtype)
    return damped


def _step(
    plan: Plan, blocks: tuple[Array, ...], group: Array, damping: Array
) -> tuple[Array, Array]:
    """The damped Gauss-Newton step of every curve's own and every group's shared
    parameters, the own ones eliminated by the Schur complement."""
    a, b, c, g_own, g_shared, _ = blocks
    total = functools.partial(jax.ops.segment_sum, segment_ids=group, num_segments=plan.groups)
    a_inv = jnp.linalg.inv(_damped(a, damping[group]))
    a_inv_b = a_inv @ b  # (N, own, shared)
    a_inv_g = jnp.einsum("nij,nj->ni", a_inv, g_own)
    bt = jnp.swapaxes(b, -1, -2)
    schur = _damped(total(c), damping) - total(bt @ a_inv_b)
    rhs = total(g_shared) - total(jnp.einsum("nij,nj->ni", bt, a_inv_g))
    d_shared = -jnp.linalg.solve(schur, rhs[..., None])[..., 0]
    d_own = -(a_inv_g + jnp.einsum("nij,nj->ni", a_inv_b, d_shared[group]))
    return d_own, d_shared


def _holding(blocks: tuple[Array, ...], held: Array) -> tuple[Array, ...]:
    """The normal blocks with the ``held`` own parameters taken out (``k**2`` at 0 for a
    transparent curve, pushed outwards: :func:`_solver.pushed_out`, as the one-curve solver
    holds them): their rows and columns zero but a unit diagonal, and no gradient, so their
    step is 0. Solved for and clipped, they would give the others a step computed for a
    move the box forbids, and the joint solve would crawl."""
    a, b, c, g_own, g_shared, sse = blocks
    either = held[..., :, None] | held[..., None, :]
    eye = jnp.eye(a.shape[-1], dtype=a.dtype)
    a = jnp.where(either, eye * held[..., :, None], a)
    b = jnp.where(held[..., :, None], 0.0, b)
    return a, b, c, jnp.where(held, 0.0, g_own), g_shared, sse


def _predicted(blocks: tuple[Array, ...], d_own: Array, d_shared: Array) -> Array:
    """Each curve's decrease of chi-squared that the linearised residuals predict for the
    step ``(d_own, d_shared)``: ``-(2 g^T d + d^T J^T J d)``."""
    a, b, c, g_own, g_shared, _ = blocks
    gd = jnp.sum(g_own * d_own, -1) + jnp.sum(g_shared * d_shared, -1)
    quadratic = (
        jnp.einsum("ni,nij,nj->n", d_own, a, d_own)
        + 2 * jnp.einsum("ni,nij,nj->n", d_own, b, d_shared)
        + jnp.einsum("ni,nij,nj->n", d_shared, c, d_shared)
    )
    predicted: Array = -(2 * gd + quadratic)
    return predicted


def _damping(state: Joint, better: Array, actual: Array, predicted: Array) -> tuple[Array, Array]:
    """Nielsen's update of the damping (H. B. Nielsen, IMM-REP-1999-05): after a step
    taken, by ``max(1/3, 1 - (2 gain - 1)**3)`` with ``gain = actual / predicted``
    decrease (down quickly where the linear model predicted the decrease well); after a step
    refused, up by a factor that doubles with each refusal in a row."""
    # a prediction of no decrease (a zero step, rounding) is a gain of 0, not 0 / 0
    valid = predicted > 0
    gain = jnp.where(valid, actual / jnp.where(valid, predicted, 1.0), 0.0)
    shrink = jnp.maximum(1 / 3, 1 - (2 * jnp.clip(gain, 0, 1) - 1) ** 3)
    damping = jnp.where(
        better, jnp.maximum(state.damping * shrink, 1e-15), state.damping * state.growth
    )
    return damping, jnp.where(better, 2.0, state.growth * 2)


def _small_step(state: Joint, own: Array, shared: Array, group: Array, groups: int) -> Array:
    """Each group's step is small (JOINT_STEP_TOL), in the max-norms over its parameters."""
    largest = functools.partial(jax.ops.segment_max, segment_ids=group, num_segments=groups)
    step = jnp.maximum(
        largest(jnp.max(jnp.abs(own - state.own), axis=-1, initial=0.0)),
        jnp.max(jnp.abs(shared - state.shared), axis=-1, initial=0.0),
    )
    size = jnp.maximum(
        largest(jnp.max(jnp.abs(state.own), axis=-1, initial=0.0)),
        jnp.max(jnp.abs(state.shared), axis=-1, initial=0.0),
    )
    small: Array = step <= JOINT_STEP_TOL + JOINT_STEP_TOL * size
    return small


@functools.lru_cache(maxsize=16)
def _joint_program(plan: Plan) -> Any:
    """The jitted joint solve of a padded batch of curves (every curve and group at once)."""
    o, s = plan.own_index, plan.shared_index

    def per_curve(curve: Curve) -> tuple[Curve, Array]:
        clean, cos, _, _ = _checked(plan.full, curve, len(plan.own_index))
        return clean, cos

    def normal(clean: Curve, cos: Array, z: Array) -> Array:
        return residual_and_normal(_residual_fn(plan, clean, cos), z, None)[1]

    def sse(clean: Curve, cos: Array, z: Array) -> Array:
        r, _ = _residual_fn(plan, clean, cos)(z, None)
        return jnp.sum(r * r)

    def run(
        curves: Curve, group: Array, own: Array, shared: Array, max_steps: Array, hold: Array
    ) -> tuple[Joint, Array]:
        """The joint solution and each curve's chi-squared there; ``hold`` (N, own) marks
        own parameters held at their start (an exact profile's)."""
        clean, cos = jax.vmap(per_curve)(curves)
        own_box, shared_box = _boxes(plan, clean, group)
        total = functools.partial(jax.ops.segment_sum, segment_ids=group, num_segments=plan.groups)

        def blocks_at(own: Array, shared: Array) -> tuple[Array, ...]:
            z = _assemble(plan, own, shared[group])
            return _blocks(plan, jax.vmap(normal)(clean, cos, z))

        def group_sse(own: Array, shared: Array) -> Array:
            z = _assemble(plan, own, shared[group])
            return total(jax.vmap(sse)(clean, cos, z))

        def refreshed(state: Joint) -> Joint:
            """The normal blocks and chi-squared at the current point, where a step was
            taken (or at the start): a refused step costs one evaluation of the residuals,
            not of the Jacobian, and the Jacobian is compiled once, inside the loop."""
            blocks = blocks_at(state.own, state.shared)
            sse = total(blocks[-1])
            done = state.done | ~jnp.isfinite(sse)
            return state._replace(blocks=blocks, sse=sse, stale=jnp.asarray(False), done=done)

        def body(state: Joint) -> Joint:
            state = jax.lax.cond(state.stale, refreshed, lambda state: state, state)
            held = pushed_out(state.own, *own_box, state.blocks[3]) | hold
            d_own, d_shared = _step(plan, _holding(state.blocks, held), group, state.damping)
            own = jnp.clip(state.own + d_own, *own_box)
            shared = jnp.clip(state.shared + d_shared, *shared_box)
            new = group_sse(own, shared)
            better = jnp.isfinite(new) & (new < state.sse) & ~state.done
            taken = (own - state.own, (shared - state.shared)[group])
            predicted = total(_predicted(state.blocks, *taken))
            damping, growth = _damping(state, better, state.sse - new, predicted)
            small = (state.sse - new <= JOINT_RTOL * state.sse) | _small_step(
                state, own, shared, group, plan.groups
            )
            return state._replace(
                own=jnp.where(better[group][:, None], own, state.own),
                shared=jnp.where(better[:, None], shared, state.shared),
                stale=jnp.any(better),
                damping=damping,
                growth=growth,
                sse=jnp.where(better, new, state.sse),
                done=state.done | (better & small) | (damping > DAMPING_CAP),
                steps=state.steps + 1,
            )

        def going(state: Joint) -> Array:
            return jnp.any(~state.done) & (state.steps < max_steps)

        empty = jax.ops.segment_sum(jnp.ones_like(group), group, num_segments=plan.groups) == 0
        f, n = own.dtype, own.shape[0]
        sizes = (len(o), len(s))
        state = Joint(
            own=own,
            shared=shared,
            blocks=tuple(
                jnp.zeros((n, *shape), f)
                for shape in ((sizes[0],) * 2, sizes, (sizes[1],) * 2, sizes[:1], sizes[1:], ())
            ),
            stale=jnp.asarray(True),
            damping=jnp.full(plan.groups, JOINT_DAMPING, f),
            growth=jnp.full(plan.groups, 2.0, f),
            sse=jnp.full(plan.groups, jnp.inf, f),
            done=empty,
            steps=jnp.zeros((), jnp.int32),
        )
        state = jax.lax.while_loop(going, body, state)
        z = _assemble(plan, state.own, state.shared[group])
        return state, jax.vmap(sse)(clean, cos, z)

    return Jitted(run, FIT_OPTIONS)


# --- the summary ----------------------------------------------------------------------------
@functools.lru_cache(maxsize=16)
def _summary_program(plan: Plan) -> Any:
    """Per curve, the one-curve summary of the joint problem (module docstring)."""
    own = len(plan.own_index)

    def per_curve(curve: Curve, z: Array) -> tuple[Curve, Array, Array, Array, Array, Array]:
        clean, cos, problem, m = _checked(plan.full, curve, own)
        q = q_of_z(plan.full, z)

        weighted = weighted_q(plan.full, clean, cos)
        r, packed, _ = residual_and_normal(lambda q, _: (weighted(q), None), q, None)
        return clean, cos, r, packed, m, problem

    def run(curves: Curve, group: Array, z: Array) -> tuple[dict[str, Array], Array, Array]:
        """The summary's fields, the problem code and the number of points of each curve."""
        clean, cos, r, packed, m, problem = jax.vmap(per_curve)(curves, z)
        a, b, c, _, _, sse = _blocks(plan, packed)
        total = functools.partial(jax.ops.segment_sum, segment_ids=group, num_segments=plan.groups)
        a_inv = jnp.linalg.inv(_damped(a, jnp.zeros(a.shape[0], a.dtype)))
        bt_a_inv_b = jnp.swapaxes(b, -1, -2) @ a_inv @ b
        schur = total(c - bt_a_inv_b)
        # unit of a curve's covariance: 1 with absolute sigma, else the group's pooled
        # residual variance, which the summary gets by scaling the normal matrix (not r^T r)
        dof = total(jnp.where(m > 0, m - own, 0)) - len(plan.shared)  # padding has m = 0
        pooled = total(sse) / jnp.maximum(dof, 1)
        own_variance = sse / jnp.maximum(m - own, 1)
        factor = jnp.where(clean.absolute > 0, 1.0, own_variance / pooled[group])
        factor = jnp.where(jnp.isfinite(factor) & (factor > 0), factor, 1.0)
        s = plan.shared_index
        effective = packed.at[:, s[:, None], s[None, :]].set(bt_a_inv_b + schur[group])
        scaled = effective * factor[:, None, None]
        scaled = scaled.at[:, -1, -1].set(packed[:, -1, -1])

        def one(
            z: Array, r: Array, packed: Array, clean: Curve, cos: Array, m: Array
        ) -> dict[str, Array]:
            return _summary(plan.full, z, (r, packed), clean, cos, m, charged=own)

        fields = jax.vmap(one)(z, r, scaled, clean, cos, m)
        # A curve pays only for its own parameters; its group's points pay for the shared
        # ones too, so the group's few points and its degrees of freedom flag every member.
        charged = total(jnp.where(m > 0, own, 0)) + len(plan.shared)
        few = total(m) < POINTS_PER_PARAMETER * charged
        group_bits = (
            (few.astype(jnp.int32) << VAGUE_FEW)
            | ((dof <= 0).astype(jnp.int32) << VAGUE_NO_DOF)
            | (_shared_on_bound(plan, clean, group, z).astype(jnp.int32) << VAGUE_BOUND)
        )
        fields["vague"] = fields["vague"] | group_bits[group]
        return fields, problem, m

    return Jitted(run, FIT_OPTIONS)


def _shared_on_bound(plan: Plan, clean: Curve, group: Array, z: Array) -> Array:
    """Per group, whether a shared value rests on a bound of the group's box, which may be
    one member's alone (an offset's, from its largest angle): every member is flagged."""
    lower, upper = _boxes(plan, clean, group)[1]
    value = jax.ops.segment_max(z[:, plan.shared_index], group, num_segments=plan.groups)
    one_sided = plan.full.one_sided[plan.shared_index]
    return jnp.any(on_bound(value, lower, upper, one_sided), axis=-1)


# --- the driver -----------------------------------------------------------------------------
def padded_size(size: int) -> int:
    """The next of 1, 2, 3, 4, 6, 8, 12, ... (powers of two and 1.5 times them): few shapes
    compiled, and at most a third of the work spent on padding."""
    power = 1 << max(size - 1, 0).bit_length()
    return 3 * power // 4 if power >= 4 and 3 * power // 4 >= size else power


def _hold(plan: Plan, curves: Curve, group: np.ndarray, shared_z: np.ndarray) -> Curve:
    """The curves with their group's shared values held (physical, in ``fixed``)."""
    setup = plan.full
    shared_p = [setup.free_parameters[j] for j in plan.shared_index]
    fixed = np.array(curves.fixed, copy=True)
    for col, (column, p) in enumerate(zip(plan.shared_columns, shared_p, strict=True)):
        with jax.enable_x64(True):
            q = np.asarray(p.q_of_z(jnp.asarray(shared_z[group, col])))
        fixed[:, column] = np.sqrt(np.maximum(q, 0)) if p.transform == "square" else q
    return curves._replace(fixed=fixed)


def solve_shared(
    plan: Plan,
    curves: Curve,
    group: np.ndarray,
    starts: list[np.ndarray],
    search: Callable[[Setup, Curve], tuple[Solution, Solution, np.ndarray, np.ndarray]],
) -> tuple[Solution, Solution, np.ndarray, np.ndarray, np.ndarray]:
    """The joint fit of ``curves`` (flat numpy batch), curve ``i`` in group ``group[i]``,
    shared parameters starting at ``starts[0]`` (internal z, ``(groups, shared)``).

    ``search`` is the engine's one-at-a-time fit with basin search. Returns its best, pool,
    owner and best-row arrays for the final round, the summary fields replaced by the joint
    problem's, and whether each group's joint solve converged. Where every parameter is
    shared there is no curve to search: the joint solve runs from every one of ``starts``
    instead (:func:`_solve_every_start`).
    """
    padded, padded_group, index = _padded(curves, group)
    padded_starts = []
    for start in starts:
        z = np.zeros((plan.groups, start.shape[1]))
        z[: start.shape[0]] = start
        padded_starts.append(z)
    if not plan.own_index.size:
        return _solve_every_start(plan, padded, padded_group, index, group, padded_starts)
    shared_z = padded_starts[0]
    flat = curves.R.shape[0]
    curves = curves._replace(start=np.asarray(curves.start)[:, plan.own_index])
    best, pool, owner, best_row = search(plan.local, _hold(plan, curves, group, shared_z))
    converged = np.zeros(plan.groups, bool)
    for _ in range(ROUNDS):
        joint, joint_sse = _joint(plan, padded, padded_group, best.z[index], shared_z)
        shared_z, converged = np.asarray(joint.shared), _converged(joint)
        held = _hold(plan, curves, group, shared_z)
        held = held._replace(start=np.asarray(joint.own)[:flat], given=np.ones(flat, bool))
        best, pool, owner, best_row = search(plan.local, held)
        if not np.any(best.sse < np.asarray(joint_sse)[:flat] * (1 - BETTER)):
            break
    z = np.asarray(_assemble(plan, best.z, shared_z[group]))
    fields, _, _ = _final(plan, padded, padded_group, index, z, group)
    return best._replace(**fields), pool, owner, best_row, converged[group]


def _solve_every_start(
    plan: Plan,
    padded: Curve,
    padded_group: np.ndarray,
    index: np.ndarray,
    group: np.ndarray,
    starts: list[np.ndarray],
) -> tuple[Solution, Solution, np.ndarray, np.ndarray, np.ndarray]:
    """The joint fit of a plan whose every parameter is shared, from each of ``starts``:
    each group keeps its least chi-squared, and the other minima reached become each
    member's pool (the group's chi-squared in place of the curve's, so that alternatives
    are told apart by what the joint fit minimises)."""
    flat = group.size
    joints = [_joint(plan, padded, padded_group, np.zeros((index.size, 0)), z)[0] for z in starts]
    # a group's chi-squared from each start: inf where its solve did not converge
    sse = np.stack([np.where(_converged(j), np.asarray(j.sse), np.inf) for j in joints])
    pick = (np.argmin(sse, axis=0), np.arange(plan.groups))  # each group's best start
    converged = np.stack([_converged(j) for j in joints])[pick]
    reached = np.stack([np.asarray(j.shared) for j in joints])
    rows = np.arange(flat)

    def solution_at(k: int | None) -> Solution:
        """The joint summary at start ``k``'s minimum (each group's best: None)."""
        shared = reached[pick] if k is None else reached[k]
        fields, problem, m = _final(plan, padded, padded_group, index, shared[group], group)
        steps = max(int(j.steps) for j in joints) if k is None else int(joints[k].steps)
        return _solution(fields, problem, m, shared[group], steps)

    best = solution_at(None)
    others = [k for k in range(len(joints)) if np.any(pick[0][group] != k)]
    if not others:
        return best, best, rows, rows, converged[group]
    dof = np.maximum(_group_dof(plan, best.num_points, group), 1)
    pool_parts = [_with_group_sse(best, group, sse[pick], dof)]
    pool_parts += [_with_group_sse(solution_at(k), group, sse[k], dof) for k in others]
    pool = Solution(*(np.concatenate(parts) for parts in zip(*pool_parts, strict=True)))
    owner = np.tile(rows, len(pool_parts))
    return best, pool, owner, rows, converged[group]


def best_of_starts(
    solved: list[tuple[Solution, Solution, np.ndarray, np.ndarray, np.ndarray]],
    group: np.ndarray,
) -> tuple[Solution, Solution, np.ndarray, np.ndarray, np.ndarray]:
    """Of a partly shared fit solved from several starts (each :func:`solve_shared`'s
    output): each group's least chi-squared. The other starts' minima join each member's
    pool, their chi-squared shifted so that a curve's delta chi2 to one is its group's
    (what the joint fit minimises); a start whose group did not converge joins as inf."""
    if len(solved) == 1:
        return solved[0]
    bests = [s[0] for s in solved]
    rows = np.arange(group.size)
    totals = np.stack([_group_chi2(s[0], s[4], group) for s in solved])  # (starts, groups)
    chosen = np.argmin(totals, axis=0)[group]  # each curve's group's best start
    best = Solution(*(np.stack(field)[chosen, rows] for field in zip(*bests, strict=True)))
    curve_sse = np.stack([b.sse for b in bests])
    with np.errstate(invalid="ignore"):  # inf - inf: a group no start brought to a minimum
        shift = totals[:, group] - totals[chosen, group] - (curve_sse - curve_sse[chosen, rows])
    shift = np.where(np.isfinite(shift), shift, np.inf)  # (starts, flat)
    shift[chosen, rows] = 0.0  # a curve's pool from its group's best start, as solved
    pools = [s[1]._replace(sse=s[1].sse + shift[k][s[2]]) for k, s in enumerate(solved)]
    offsets = np.cumsum([0] + [p.sse.shape[0] for p in pools])
    pool = Solution(*(np.concatenate(field) for field in zip(*pools, strict=True)))
    owner = np.concatenate([s[2] for s in solved])
    best_row = offsets[chosen] + np.stack([s[3] for s in solved])[chosen, rows]
    converged = np.stack([s[4] for s in solved])[chosen, rows]
    return best, pool, owner, best_row, converged


def _group_chi2(solution: Solution, converged: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Each group's chi-squared: the sum of its curves', inf where any did not converge."""
    count = int(group.max()) + 1
    failed = np.bincount(group, weights=~converged, minlength=count) > 0
    total = np.bincount(group, weights=solution.sse, minlength=count)
    return np.where(failed | np.isnan(total), np.inf, total)


def _group_dof(plan: Plan, m: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Each group's degrees of freedom: its points less its shared parameters."""
    return np.bincount(group, weights=m, minlength=plan.groups) - len(plan.shared)


def _with_group_sse(
    solution: Solution, group: np.ndarray, sse: np.ndarray, dof: np.ndarray
) -> Solution:
    """``solution`` with each curve's chi-squared, degrees of freedom and residual variance
    those of its group (the quantities alternatives are compared by)."""
    return solution._replace(sse=sse[group], dof=dof[group], residual_variance=(sse / dof)[group])


def _padded(curves: Curve, group: np.ndarray) -> tuple[Curve, np.ndarray, np.ndarray]:
    """The batch padded to a power of two by copies without weight (which add nothing to
    any sum), their groups, and each padded row's curve."""
    flat = curves.R.shape[0]
    index = np.resize(np.arange(flat), padded_size(flat))
    real = np.arange(index.size) < flat
    padded = Curve(*(np.asarray(a)[index] for a in curves))
    mask = real.reshape(-1, *[1] * (padded.weight.ndim - 1))
    padded = padded._replace(weight=np.where(mask, padded.weight, 0.0))
    return padded, np.where(real, group[index], 0), index


def _joint(
    plan: Plan,
    padded: Curve,
    group: np.ndarray,
    own: np.ndarray,
    shared: np.ndarray,
    hold: np.ndarray | None = None,
) -> tuple[Joint, np.ndarray]:
    hold = np.zeros(own.shape, bool) if hold is None else hold
    with jax.enable_x64(True):
        program = _joint_program(plan)
        out: tuple[Joint, np.ndarray] = jax.device_get(
            program(padded, group, own, shared, plan.full.max_steps, hold)
        )
        return out


def _converged(joint: Joint) -> np.ndarray:
    """Groups that stopped at a minimum: not at the step limit, nor at a start whose
    chi-squared is not finite (from which no step can be judged)."""
    done: np.ndarray = np.asarray(joint.done) & np.isfinite(np.asarray(joint.sse))
    return done


def _final(
    plan: Plan,
    padded: Curve,
    padded_group: np.ndarray,
    index: np.ndarray,
    z: np.ndarray,
    group: np.ndarray,
) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """The joint summary's fields of each curve at ``z`` (its problem code and points)."""
    flat = group.size
    with jax.enable_x64(True):
        fields, problem, m = jax.device_get(
            _summary_program(plan)(padded, padded_group, jnp.asarray(z)[index])
        )
    fields = {k: np.array(v)[:flat] for k, v in fields.items()}
    # a shared value's error bar is its group's: every curve's copy is one curve's, not
    # each its own rounding of the same number
    first = np.unique(group, return_index=True)[1][np.unique(group, return_inverse=True)[1]]
    fields["stderr"][:, plan.shared_columns] = fields["stderr"][first][:, plan.shared_columns]
    return fields, np.asarray(problem)[:flat], np.asarray(m)[:flat]


def _solution(
    fields: dict[str, np.ndarray], problem: np.ndarray, m: np.ndarray, z: np.ndarray, steps: int
) -> Solution:
    """A :class:`Solution` of a fit whose every parameter is shared: no basins, no twin."""
    flat = z.shape[0]
    return Solution(
        **fields,
        num_points=m,
        num_steps=np.full(flat, steps),
        code=np.zeros(flat, np.int64),
        problem=problem,
        z=z,
        damping=np.zeros(flat),
        basin=np.full(flat, -1),
        basin_starts=z[:, None, :],
        basin_scores=np.full((flat, 1), np.inf),
        twin_z=z,
        twin_delta=np.full(flat, np.inf),
    )
