"""The batch driver: chunks, rounds, devices, and the search of other basins.

A batch of curves is solved in chunks of one compiled shape. Under ``vmap`` a chunk runs
until its slowest member stops, so in large batches every curve first gets ROUND_STEPS
steps; the few still going resume in small chunks with twice the steps each round.

Then the curves whose data may not single out one minimum (a misfit, a poorly determined
fit, a twin that fits nearly as well, few points) are solved again from the best start of
every other basin and from the twin of their solution. The best minimum is reported; the
others within delta chi2 < 4 are its alternatives. Well-determined curves pay nothing.

Nothing a curve gets depends on its batch-mates: each is solved alone under ``vmap``, its
starts are scored on points chosen among its own, and padding repeats members.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ._one import RESULT_NAMES, Curve, Setup, Solution, solve_curve

#: Largest chunk: one compiled shape for any large batch, bounded memory.
CHUNK = 512
#: Steps of the first round of a batch of more than one chunk.
ROUND_STEPS = 5
#: Chunk size of the later rounds.
RESUME_CHUNK = 64
#: A twin within this delta chi2 of the solution is solved from (it may be the better one
#: once both are minimised).
TWIN_GATE = 100.0
#: Curves of fewer points than this are always searched in every basin.
FEW_POINTS = 12
_CAPPED = tuple(RESULT_NAMES.index(n) for n in ("max_steps_reached", "nonlinear_max_steps_reached"))


def _compiler_options() -> dict[str, Any]:
    """XLA:CPU's classic emitter compiles these loops of small kernels in about half the time
    of the fusion emitters, at the same speed; other backends keep their defaults."""
    return {"xla_cpu_use_fusion_emitters": False} if jax.default_backend() == "cpu" else {}


@functools.lru_cache(maxsize=64)
def _program(setup: Setup) -> Any:
    """The jitted fit of a chunk of curves for ``setup``: vmapped, except for a chunk of one
    curve, whose unbatched program is smaller and compiles sooner."""
    one = functools.partial(solve_curve, setup)

    def fn(curves: Curve) -> Solution:
        if curves.R.shape[0] == 1:
            solution = one(Curve(*(a[0] for a in curves)))
            return Solution(*(jnp.expand_dims(a, 0) for a in solution))
        return jax.vmap(one)(curves)

    jitted = jax.jit(fn, compiler_options=_compiler_options())

    def run(curves: Curve) -> Solution:
        nonlocal jitted
        try:
            return jitted(curves)  # type: ignore[no-any-return]
        except Exception as error:  # an XLA that does not know the option refuses it
            if "compile option" not in str(error):
                raise
            jitted = jax.jit(fn)
            return jitted(curves)  # type: ignore[no-any-return]

    return run


@functools.cache
def batch_sharding(size: int) -> jax.sharding.NamedSharding | None:
    """How a chunk of ``size`` curves is laid out over the JAX devices: over a
    one-dimensional mesh named ``"batch"`` with more than one device, else None."""
    devices = jax.devices()
    if len(devices) < 2 or size % len(devices):
        return None
    mesh = jax.sharding.Mesh(np.array(devices), ("batch",))
    spec = jax.sharding.PartitionSpec("batch")  # type: ignore[no-untyped-call]
    return jax.sharding.NamedSharding(mesh, spec)


def _solve_chunk(setup: Setup, curves: Curve) -> Solution:
    """One chunk, shard by shard over the devices: each device runs the single-device
    program on its shard with its own solver loop, so the results are those of one device
    and no device waits for another's slowest curve. Under ``jax.distributed`` each
    process solves the shards it holds and the rows are gathered from every process."""
    program = _program(setup)
    size = curves.R.shape[0]
    sharding = batch_sharding(size)
    if sharding is None:
        return jax.device_get(program(curves))  # type: ignore[no-any-return]
    inputs = jax.tree_util.tree_map(
        lambda a: jax.make_array_from_callback(a.shape, sharding, lambda i: a[i]), curves
    )
    leaves, tree = jax.tree_util.tree_flatten(inputs)
    pieces = []
    for shards in zip(*(leaf.addressable_shards for leaf in leaves), strict=True):
        pieces.append(program(jax.tree_util.tree_unflatten(tree, [s.data for s in shards])))

    def assemble(*parts: Any) -> np.ndarray:
        shape = (size, *parts[0].shape[1:])
        # PartitionSpec("batch") splits the leading axis of an array of any rank
        whole = jax.make_array_from_single_device_arrays(shape, sharding, list(parts))
        if jax.process_count() > 1:
            from jax.experimental import multihost_utils

            return np.asarray(multihost_utils.process_allgather(whole, tiled=True))
        return np.asarray(whole)

    return jax.tree_util.tree_map(assemble, *pieces)  # type: ignore[no-any-return]


def _chunk_size(flat: int, limit: int) -> int:
    """A power of two (so few shapes are compiled), whole curves per device."""
    size = 1
    while size < min(flat, limit):
        size *= 2
    devices = jax.device_count()
    return -(-size // devices) * devices


def solve(setup: Setup, curves: Curve) -> Solution:
    """Solve ``curves`` (numpy, leading axis flat) in chunks and rounds."""
    flat = curves.R.shape[0]
    curves = jax.tree_util.tree_map(np.array, curves)  # writable copies: rounds write in
    result: dict[str, np.ndarray] = {}
    taken = np.zeros(flat, np.int64)

    def run(queue: np.ndarray, size: int, cap: int) -> np.ndarray:
        curves.step_cap[queue] = cap
        again = []
        for begin in range(0, queue.size, size):
            members = queue[begin : begin + size]
            index = np.resize(members, size)  # a short chunk repeats its members
            chunk = Curve(*(a[index] for a in curves))
            solved = _solve_chunk(setup, chunk)
            part = {k: v[: members.size] for k, v in solved._asdict().items()}
            if not result:
                result.update({k: np.zeros((flat, *v.shape[1:]), v.dtype) for k, v in part.items()})
            # a resumed curve keeps the basins its first round scored: its later rounds
            # start from where it stopped, and the search of other basins needs the first
            resumed = taken[members] > 0
            for k in ("basin", "basin_starts", "basin_scores"):
                part[k] = np.where(
                    resumed.reshape(-1, *[1] * (part[k].ndim - 1)), result[k][members], part[k]
                )
            taken[members] += part["num_steps"]
            part["num_steps"] = taken[members]
            for k, v in part.items():
                result[k][members] = v
            capped = np.isin(part["code"], _CAPPED) & (taken[members] < setup.max_steps)
            resume = members[capped]
            curves.start[resume] = part["z"][capped]
            curves.damping[resume] = part["damping"][capped]
            curves.given[resume] = True
            again.append(resume)
        return np.concatenate(again)

    if flat <= CHUNK:
        run(np.arange(flat), _chunk_size(flat, CHUNK), setup.max_steps)
        return Solution(**result)
    queue, done, cap = np.arange(flat), 0, ROUND_STEPS
    size = _chunk_size(flat, CHUNK)
    while queue.size and done < setup.max_steps:
        cap = min(cap, setup.max_steps - done)
        queue = run(queue, size, cap)
        done += cap
        # curves whose parameters trade off crawl: group them apart from the nearly done
        order = np.argsort(_trade_off(result["correlation"][queue]), kind="stable")
        queue = queue[order]
        size = _chunk_size(RESUME_CHUNK, RESUME_CHUNK)
        cap *= 2
    return Solution(**result)


def _trade_off(correlation: np.ndarray) -> np.ndarray:
    if correlation.shape[-1] < 2:
        return np.zeros(correlation.shape[:-2])
    r = np.abs(correlation[..., 0, 1])
    out: np.ndarray = np.where(np.isfinite(r), r, 1.0)
    return out


# --- the search of other basins -------------------------------------------------------------
def at_risk(solution: Solution, misfit: np.ndarray) -> np.ndarray:
    """Curves whose data may not single out the minimum found."""
    risky: np.ndarray = (solution.problem == 0) & (
        misfit
        | (solution.vague != 0)
        | (solution.twin_delta < TWIN_GATE)
        | (solution.num_points < FEW_POINTS)
    )
    return risky


def alternative_starts(solution: Solution, risky: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(curve index, internal start) of every other start to solve: each other basin's best
    scored start and the twin of the solution, for the risky curves."""
    owners, starts = [], []
    for i in np.flatnonzero(risky):
        if np.isfinite(solution.twin_delta[i]):
            owners.append(i)
            starts.append(solution.twin_z[i])
        for b, score in enumerate(solution.basin_scores[i]):
            if b != solution.basin[i] and np.isfinite(score):
                owners.append(i)
                starts.append(solution.basin_starts[i, b])
    width = solution.z.shape[-1]
    return np.array(owners, np.int64), np.array(starts, float).reshape(-1, width)


def restart(curves: Curve, owners: np.ndarray, starts: np.ndarray, max_steps: int) -> Curve:
    """The curves ``owners``, to be solved from ``starts``."""
    picked = Curve(*(np.asarray(a)[owners] for a in curves))
    return picked._replace(
        start=starts,
        given=np.ones(owners.size, bool),
        damping=np.zeros(owners.size),
        step_cap=np.full(owners.size, float(max_steps)),
    )


def pick(
    solution: Solution, owners: np.ndarray, extra: Solution
) -> tuple[Solution, Solution, np.ndarray, np.ndarray]:
    """Pool each curve's solution with its extra ones and pick the best (converged and
    finite first, then by chi2). Returns the best per curve, the pool, each pool row's
    curve and the pool row of each curve's best."""
    flat = solution.sse.shape[0]
    pool = Solution(*(np.concatenate([a, b]) for a, b in zip(solution, extra, strict=True)))
    owner = np.concatenate([np.arange(flat), owners])
    bad = (pool.code != 0) | ~np.isfinite(pool.sse)
    sse = np.where(np.isfinite(pool.sse), pool.sse, np.inf)
    order = np.lexsort((sse, bad, owner))
    first = np.ones(order.size, bool)
    first[1:] = owner[order][1:] != owner[order][:-1]
    best_row = order[first]  # owners are 0..flat-1, each at least once, in order
    best = Solution(*(a[best_row] for a in pool))
    steps = np.bincount(owner, weights=pool.num_steps, minlength=flat).astype(np.int64)
    best = best._replace(num_steps=steps)
    return best, pool, owner, best_row
