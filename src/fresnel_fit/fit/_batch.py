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
from jax import Array

from .._compile import FIT_OPTIONS, SINGLE_OPTIONS, Jitted
from ._one import RESULT_NAMES, Curve, Setup, Solution, solve_curve

#: Largest chunk: one compiled shape for any large batch, bounded memory.
CHUNK = 512
#: Smallest chunk of more than one curve: batches of 2 to 16 curves, and a few curves' other
#: basins, share one compiled shape (a compile costs seconds, the padding under a millisecond).
MIN_CHUNK = 16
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


def _columns(setup: Setup, m: int) -> dict[str, tuple[int, int]]:
    """Where each field of :class:`Curve` lies in a packed row of a curve of ``m`` angles:
    ``(start, stop)`` columns, the fields in order."""
    points = 2 * m if setup.polarization == "sp" else m
    sizes = _vector_sizes(setup, m, points)
    columns, at = {}, 0
    for name in Curve._fields:
        size = sizes.get(name, 1)  # the others are one number a curve
        columns[name] = (at, at + size)
        at += size
    return columns


def _vector_sizes(setup: Setup, m: int, points: int) -> dict[str, int]:
    """The fields of :class:`Curve` that are vectors, and their lengths."""
    return {
        "theta_deg": m,
        "R": points,
        "weight": points,
        "fixed": len(setup.model.names),
        "start": len(setup.free),
    }


def pack(curves: Curve) -> np.ndarray:
    """A flat batch of curves as one float64 array, a row a curve holding the fields of
    :class:`Curve` in order (see :func:`_columns`): a chunk is one transfer, not ten."""
    flat = curves.R.shape[0]
    return np.concatenate([np.asarray(a, np.float64).reshape(flat, -1) for a in curves], axis=1)


def _unpack_curve(setup: Setup, row: Array) -> Curve:
    """:func:`pack`'s row of one curve back to a :class:`Curve`, by static slices."""
    per_angle = 5 if setup.polarization == "sp" else 3  # theta, then R and weight
    scalars = len(Curve._fields) - len(_vector_sizes(setup, 0, 0))
    m = (row.shape[0] - scalars - len(setup.model.names) - len(setup.free)) // per_angle
    shape = (2, m) if setup.polarization == "sp" else (m,)
    part = {name: row[a:b] for name, (a, b) in _columns(setup, m).items()}
    return Curve(
        theta_deg=part["theta_deg"],
        R=part["R"].reshape(shape),
        weight=part["weight"].reshape(shape),
        n_i=part["n_i"][0],
        wavelength_nm=part["wavelength_nm"][0],
        absolute=part["absolute"][0] > 0,
        fixed=part["fixed"],
        start=part["start"],
        given=part["given"][0] > 0,
        damping=part["damping"][0],
        step_cap=part["step_cap"][0],
    )


#: Where each field of a packed :class:`Solution` lies: (columns, shape, dtype).
Layout = list[tuple[slice, tuple[int, ...], Any]]


def pack_solution(solution: Solution, dtype: Any) -> tuple[Array, Layout]:
    """One curve's solution as one vector (one transfer to the host, not one a field), and
    where each field lies in it; integers and flags are exact in float64."""
    layout, at = [], 0
    for a in solution:
        layout.append((slice(at, at + a.size), a.shape, a.dtype))
        at += a.size
    return jnp.concatenate([jnp.ravel(a).astype(dtype) for a in solution]), layout


def unpack_solutions(rows: np.ndarray, layout: Layout) -> Solution:
    """Rows of :func:`pack_solution` (on the host) to a :class:`Solution` of numpy arrays
    with a leading axis of the rows."""
    flat = rows.shape[0]
    fields = []
    for columns, shape, dtype in layout:
        if not shape:  # one number a curve: a column
            part = rows[:, columns.start]
        else:
            part = rows[:, columns]
            part = part if len(shape) == 1 else part.reshape(flat, *shape)
        fields.append(part if part.dtype == dtype else part.astype(dtype))
    return Solution(*fields)


class _Program:
    """The jitted fit of packed curves for ``setup``, returning packed solutions: a row in
    and a row out per curve, one transfer each way (see :func:`pack`, :meth:`unpack`).
    Vmapped, except for a chunk of one curve, whose unbatched program is smaller and
    compiles sooner."""

    def __init__(self, setup: Setup) -> None:
        self.setup = setup
        #: (columns, shape, dtype) of each Solution field, recorded when traced
        self.layout: Layout = []
        self._jitted = Jitted(self._fn, FIT_OPTIONS)
        self._single = Jitted(self._fn, SINGLE_OPTIONS)

    def _one(self, row: Array) -> Array:
        solution = solve_curve(self.setup, _unpack_curve(self.setup, row))
        packed, self.layout = pack_solution(solution, row.dtype)
        return packed

    def _fn(self, rows: Array) -> Array:
        if rows.shape[0] == 1:
            return self._one(rows[0])[None]
        return jax.vmap(self._one)(rows)

    def __call__(self, rows: Any) -> Array:
        program = self._single if rows.shape[0] == 1 else self._jitted
        return program(rows)  # type: ignore[no-any-return]

    def unpack(self, rows: np.ndarray) -> Solution:
        """Packed solutions (on the host) to a :class:`Solution` of numpy arrays."""
        return unpack_solutions(rows, self.layout)


@functools.lru_cache(maxsize=64)
def _program(setup: Setup) -> _Program:
    return _Program(setup)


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


def _solve_chunk(setup: Setup, rows: np.ndarray) -> Solution:
    """One chunk of packed curves, shard by shard over the devices: each device runs the
    single-device program on its shard with its own solver loop, so the results are those
    of one device and no device waits for another's slowest curve. Under
    ``jax.distributed`` each process solves the shards it holds and the rows are gathered
    from every process."""
    program = _program(setup)
    size = rows.shape[0]
    sharding = batch_sharding(size)
    if sharding is None:
        return program.unpack(np.asarray(program(rows)))
    inputs = jax.make_array_from_callback(rows.shape, sharding, lambda i: rows[i])
    pieces = [program(shard.data) for shard in inputs.addressable_shards]
    # PartitionSpec("batch") splits the leading axis
    whole = jax.make_array_from_single_device_arrays((size, pieces[0].shape[1]), sharding, pieces)
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return program.unpack(np.asarray(multihost_utils.process_allgather(whole, tiled=True)))
    return program.unpack(np.asarray(whole))


@functools.cache
def _device_count() -> int:
    """``jax.device_count()``, fixed once JAX has started, looked up once."""
    return jax.device_count()


def _chunk_size(flat: int, limit: int) -> int:
    """A power of two from ``MIN_CHUNK`` (so few shapes are compiled), whole curves per
    device."""
    size = min(MIN_CHUNK, limit)
    while size < min(flat, limit):
        size *= 2
    devices = _device_count()
    return -(-size // devices) * devices


def solve(setup: Setup, curves: Curve) -> Solution:
    """Solve ``curves`` (numpy, leading axis flat) in chunks and rounds."""
    flat = curves.R.shape[0]
    rows = pack(curves)  # rounds write each resumed curve's state into its row
    if flat == 1 and _device_count() == 1:  # one curve: its row is the chunk
        program = _program(setup)
        return program.unpack(np.array(program(rows)))
    if flat <= CHUNK:  # one chunk, all its steps at once: nothing to resume
        index = np.resize(np.arange(flat), _chunk_size(flat, CHUNK))  # padding repeats
        solved = _solve_chunk(setup, rows[index])
        return solved if index.size == flat else Solution(*(a[:flat] for a in solved))
    columns = _columns(setup, curves.theta_deg.shape[-1])
    start, given, damping, step_cap = (
        slice(*columns[name]) for name in ("start", "given", "damping", "step_cap")
    )
    result: dict[str, np.ndarray] = {}
    taken = np.zeros(flat, np.int64)

    def run(queue: np.ndarray, size: int, cap: int) -> np.ndarray:
        rows[queue, step_cap] = cap
        again = []
        for begin in range(0, queue.size, size):
            members = queue[begin : begin + size]
            index = np.resize(members, size)  # a short chunk repeats its members
            solved = _solve_chunk(setup, rows[index])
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
            rows[resume, start] = part["z"][capped]
            rows[resume, damping] = part["damping"][capped, None]
            rows[resume, given] = 1.0
            again.append(resume)
        return np.concatenate(again)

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
