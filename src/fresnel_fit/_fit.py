"""Least-squares fits of F0, a dielectric index, or a complex index to reflectance curves.

Every fit is one jitted, vmapped optimistix solve over a batch of curves (a single curve is
a batch of one). The solver works on internal parameters that keep the physical ones in
their domain without a boundary to stall at:

* ``F0 = sin(z)**2`` covers ``[0, 1]``, and both ends are reached at finite ``z``;
* ``n = exp(z)`` keeps ``n > 0`` on a scale-free axis;
* ``kappa = k**2 >= 0``, kept by projection (the default solver's ``lower_bound``). The
  reflectance depends on k through ``k**2`` near ``k = 0`` (it is even in k), so in ``k``
  itself, or in ``z`` with ``k = z**2`` or ``|z|``, the minimum of dielectric data at
  ``k = 0`` is degenerate and a solver crawls towards it; in ``kappa`` it is a regular
  point, and a projected step lands on it.

Uncertainties are computed in the physical parameters from the Jacobian at the solution,
``C = s**2 (J^T W J)^-1``: with ``sigma`` given, ``W = 1/sigma**2`` and ``s = 1`` (absolute
errors); without, ``W = 1`` and ``s**2`` is the residual variance ``SSE / (m - p)``.

Starts come from a coarse grid of candidates evaluated in one vectorised pass (the best
sum of squares wins), which keeps realistic curves away from the wrong side of a critical
angle or a local minimum, followed by Levenberg-Marquardt from there.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax import Array

from ._conductor import conductor_sp
from ._dielectric import POLARIZATIONS, dielectric_sp
from ._schlick import best_f0, schlick_weight
from ._solver import SmallLevenbergMarquardt, small_inverse
from ._solver import _State as _SmallState

__all__ = ["FitResult", "fit_f0", "fit_ior", "fit_nk"]

FIT_POLARIZATIONS = (*POLARIZATIONS, "sp")
#: Any optimistix least-squares solver (``optx.AbstractLeastSquaresSolver``).
Solver = Any
#: Condition number of the correlation matrix above which a fit is flagged as poorly
#: determined: its parameters trade off against each other (|correlation| > 0.998 for two).
CONDITION_LIMIT = 1e3
#: How many of a curve's angles are used to score the grid of starting points.
GRID_ANGLES = 8
#: A conductor fit skips the boundary (k = 0) phase only when the grid's best start with
#: k > 0 has less than this fraction of the sum of squares of its best with k = 0.
ABSORBING_RATIO = 1e-3
#: The optimistix outcomes a fit can report, by name; anything else is reported as
#: "unknown solver outcome" (the last entry), never as success.
_RESULT_NAMES = (
    *(
        name
        for name in (
            "successful",
            "max_steps_reached",
            "nonlinear_max_steps_reached",
            "nonlinear_divergence",
            "singular",
            "breakdown",
            "stagnation",
            "conlim",
            "nonfinite_input",
            "nonfinite",
        )
        if hasattr(optx.RESULTS, name)
    ),
    "unknown_solver_outcome",
)


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=[
        "values",
        "stderr",
        "covariance",
        "correlation",
        "rms",
        "chi2_dof",
        "condition",
        "num_points",
        "num_steps",
        "converged",
        "poorly_determined",
        "message",
    ],
    meta_fields=["model", "names"],
)
@dataclasses.dataclass(frozen=True)
class FitResult:
    """Result of a batch of fits (a single curve is a batch of shape ``()``).

    Attributes
    ----------
    model
        ``"schlick"``, ``"dielectric"`` or ``"conductor"``.
    names
        Parameter names, in the order of the last axis of ``values``: ``("f0",)``,
        ``("n",)`` or ``("n", "k")``.
    values, stderr
        Fitted parameters and their standard errors, shape ``batch + (p,)``. For ``k`` the
        error is the rise of k for a one-sigma rise of ``k**2`` (in which the reflectance
        is regular): the usual linear error for absorbing media, ``sqrt(sigma_kappa)`` at
        ``k = 0``. Near 0 the uncertainty of k is one-sided; test ``k = 0`` on ``k**2``.
    covariance, correlation
        Shape ``batch + (p, p)``.
    rms
        Root-mean-square residual (unweighted, in reflectance units).
    chi2_dof
        Chi-squared per degree of freedom when ``sigma`` was given, else NaN.
    condition
        Condition number of the correlation matrix (1 for independent parameters).
    num_points, num_steps
        Points used and solver steps taken.
    converged
        The solver met its tolerances and every output is finite.
    poorly_determined
        The data cannot pin the parameters down (``condition > CONDITION_LIMIT``, an error
        bar larger than its value, or no degrees of freedom left): the values must not be
        read as precise.
    message
        Per curve, what happened, in words: ``"converged"`` or the reason it did not.
    """

    model: str
    names: tuple[str, ...]
    values: np.ndarray
    stderr: np.ndarray
    covariance: np.ndarray
    correlation: np.ndarray
    rms: np.ndarray
    chi2_dof: np.ndarray
    condition: np.ndarray
    num_points: np.ndarray
    num_steps: np.ndarray
    converged: np.ndarray
    poorly_determined: np.ndarray
    message: np.ndarray

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return tuple(self.rms.shape)

    def __getitem__(self, name: str) -> np.ndarray:
        """Fitted value of the named parameter: ``result["n"]``."""
        return np.asarray(self.values[..., self._index(name)])

    def error(self, name: str) -> np.ndarray:
        """Standard error of the named parameter."""
        return np.asarray(self.stderr[..., self._index(name)])

    def _index(self, name: str) -> int:
        if name not in self.names:
            raise KeyError(f"no parameter {name!r}; this {self.model} fit has {self.names}")
        return self.names.index(name)

    def records(self) -> list[dict[str, Any]]:
        """One flat dict per curve (row-major over the batch), as the CLI prints them."""
        out = []
        for index in np.ndindex(*self.batch_shape):
            row: dict[str, Any] = {"model": self.model}
            for j, name in enumerate(self.names):
                row[name] = float(self.values[index][j])
                row[f"{name}_stderr"] = float(self.stderr[index][j])
            row.update(
                rms=float(self.rms[index]),
                chi2_dof=_none_if_nan(float(self.chi2_dof[index])),
                condition=float(self.condition[index]),
                num_points=int(self.num_points[index]),
                num_steps=int(self.num_steps[index]),
                converged=bool(self.converged[index]),
                poorly_determined=bool(self.poorly_determined[index]),
                message=str(self.message[index]),
            )
            out.append(row)
        return out


def _none_if_nan(x: float) -> float | None:
    return None if np.isnan(x) else x


# --- models and their parametrisations -----------------------------------------------------
@dataclasses.dataclass(frozen=True)
class _Model:
    name: str
    names: tuple[str, ...]
    to_physical: Callable[[Array], Array]
    to_internal: Callable[[Array], Array]
    # reflectance(cos, params, n_i, f90, polarization) -> (2, m) for "sp" else (m,)
    reflectance: Callable[[Array, Array, Array, Array, str], Array]
    grid: Callable[[Array], Array]  # n_i -> (candidates, p) physical starts
    # reflectance as a function of the solver's internal parameters
    internal_reflectance: Callable[[Array, Array, Array, Array, str], Array]
    lower_bound: tuple[float, ...] | None = None  # on the internal parameters
    # physical values -> dz/dq, the diagonal Jacobian of the internal parameters z with
    # respect to the covariance parameters q; None where it can vanish (F0 = sin(z)**2 at
    # F0 = 0 or 1), and the covariance is then computed from a fresh Jacobian in q.
    internal_scale: Callable[[Array], Array] | None = None


def _pick(r_s: Array, r_p: Array, polarization: str) -> Array:
    if polarization == "sp":  # cos has shape (2, m): row 0 for s, row 1 for p
        return jnp.stack([r_s[0], r_p[1]])
    if polarization == "s":
        return r_s
    if polarization == "p":
        return r_p
    return 0.5 * (r_s + r_p)


def _schlick_reflectance(c: Array, p: Array, n_i: Array, f90: Array, pol: str) -> Array:
    r = p[0] + (f90 - p[0]) * schlick_weight(c)
    return jnp.stack([r, r]) if pol == "sp" else r


def _dielectric_reflectance(c: Array, p: Array, n_i: Array, f90: Array, pol: str) -> Array:
    return _pick(*dielectric_sp(c, p[0], n_i), pol)


def _conductor_reflectance(c: Array, p: Array, n_i: Array, f90: Array, pol: str) -> Array:
    return _pick(*conductor_sp(c, p[0], p[1], n_i), pol)


#: Below this k the derivative with respect to kappa = k**2 is taken at K_FLOOR.
K_FLOOR = 1e-8


@jax.custom_jvp
def _conductor_kappa(c: Array, n: Array, kappa: Array, n_i: Array) -> Array:
    """``(R_s, R_p)`` stacked, as a function of ``kappa = k**2`` (``k = sqrt(max(kappa, 0))``).

    The reflectance is an even function of k (conjugating the index leaves ``|r|``
    unchanged), hence a smooth function of ``kappa`` with a finite, non-zero derivative at
    ``kappa = 0``, where ``dR/dk`` is zero. Autodiff through ``sqrt`` would give ``inf * 0``
    there, so the derivative is ``(dR/dk) / (2k)`` evaluated at ``max(k, K_FLOOR)``, which
    differs from the exact limit by a relative ``O(K_FLOOR**2)``.
    """
    return jnp.stack(conductor_sp(c, n, jnp.sqrt(jnp.maximum(kappa, 0)), n_i))


@_conductor_kappa.defjvp
def _conductor_kappa_jvp(
    primals: tuple[Array, ...], tangents: tuple[Array, ...]
) -> tuple[Array, Array]:
    c, n, kappa, n_i = primals
    dc, dn, dkappa, dn_i = tangents
    k = jnp.maximum(jnp.sqrt(jnp.maximum(kappa, 0)), K_FLOOR)
    # One evaluation gives both: below K_FLOOR the value at k = K_FLOOR differs from the
    # one at k by about dR/dkappa * K_FLOOR**2 = 1e-16, below float64's resolution of R.
    primal, tangent = jax.jvp(
        lambda *a: jnp.stack(conductor_sp(*a)), (c, n, k, n_i), (dc, dn, dkappa / (2 * k), dn_i)
    )
    return primal, tangent


def _conductor_internal(c: Array, z: Array, n_i: Array, f90: Array, pol: str) -> Array:
    r = _conductor_kappa(c, jnp.exp(z[0]), z[1], n_i)
    return _pick(r[0], r[1], pol)


def _via_physical(
    reflectance: Callable[..., Array], to_physical: Callable[[Array], Array]
) -> Callable[..., Array]:
    def internal(c: Array, z: Array, n_i: Array, f90: Array, pol: str) -> Array:
        return reflectance(c, to_physical(z), n_i, f90, pol)

    return internal


def _f0_grid(n_i: Array) -> Array:
    return jnp.linspace(0.005, 0.995, 12)[:, None]


def _n_grid(n_i: Array) -> Array:
    return (n_i * jnp.geomspace(0.05, 20.0, 24))[:, None]


def _nk_grid(n_i: Array) -> Array:
    """The dielectric grid on the boundary ``k = 0``, and a coarser one with ``k > 0``."""
    n_boundary = _n_grid(n_i)
    boundary = jnp.concatenate([n_boundary, jnp.zeros_like(n_boundary)], axis=-1)
    n = n_i * jnp.geomspace(0.05, 10.0, 8)
    k = n_i * jnp.geomspace(0.03, 12.0, 7)
    nn, kk = jnp.meshgrid(n, k, indexing="ij")
    return jnp.concatenate([boundary, jnp.stack([nn.ravel(), kk.ravel()], axis=-1)])


def _f0_physical(z: Array) -> Array:
    return jnp.sin(z) ** 2


def _f0_family(cos: Array, reflectance: Array, weight: Array, n_i: Array) -> Array:
    """Starts ``(n, k)`` that reproduce the reflectance measured closest to the normal.

    Taking that reflectance as F0, each n has one k with ``f0_from_ior(n, k) = F0``:
    ``k**2 = (F0 (n + n_i)**2 - (n - n_i)**2) / (1 - F0)`` (0 where negative). Scoring these
    finds the right basin for metals far better than a coarse (n, k) grid of the same size.
    """
    c = cos.reshape(-1, cos.shape[-1])[0]
    r = reflectance.reshape(-1, reflectance.shape[-1]).mean(axis=0)
    used = weight.reshape(-1, weight.shape[-1])[0] > 0
    f0 = jnp.clip(r[jnp.argmax(jnp.where(used, c, -1.0))], 0.0, 0.999)
    n = n_i * jnp.geomspace(0.03, 10.0, 24)
    k2 = (f0 * (n + n_i) ** 2 - (n - n_i) ** 2) / (1 - f0)
    return jnp.stack([n, jnp.sqrt(jnp.maximum(k2, 0.0))], axis=-1)


MODELS = {
    "schlick": _Model(
        name="schlick",
        names=("f0",),
        to_physical=_f0_physical,
        to_internal=lambda p: jnp.arcsin(jnp.sqrt(jnp.clip(p, 0, 1))),
        reflectance=_schlick_reflectance,
        grid=_f0_grid,
        internal_reflectance=_via_physical(_schlick_reflectance, _f0_physical),
    ),
    "dielectric": _Model(
        name="dielectric",
        names=("n",),
        to_physical=jnp.exp,
        to_internal=jnp.log,
        reflectance=_dielectric_reflectance,
        grid=_n_grid,
        internal_reflectance=_via_physical(_dielectric_reflectance, jnp.exp),
        internal_scale=lambda p: 1 / p,  # z = log n
    ),
    "conductor": _Model(
        name="conductor",
        names=("n", "k"),
        to_physical=lambda z: jnp.stack([jnp.exp(z[0]), jnp.sqrt(jnp.maximum(z[1], 0))]),
        to_internal=lambda p: jnp.stack([jnp.log(p[..., 0]), p[..., 1] ** 2], axis=-1),
        reflectance=_conductor_reflectance,
        grid=_nk_grid,
        internal_reflectance=_conductor_internal,
        lower_bound=(-np.inf, 0.0),
        internal_scale=lambda p: jnp.stack([1 / p[0], jnp.ones_like(p[0])]),  # (log n, kappa)
    ),
}


# --- the batched solve ---------------------------------------------------------------------
def _solve_one(
    model: _Model,
    polarization: str,
    solver: Solver,
    max_steps: int,
    cos: Array,
    reflectance: Array,
    weight: Array,
    n_i: Array,
    f90: Array,
    resume: Array,
    resume_damping: Array,
    resuming: Array,
) -> Array:
    """Fit one curve. ``weight`` is 1/sigma (0 drops a point); shapes as ``reflectance``.

    ``resuming`` curves start from ``resume`` (internal parameters, from an earlier round
    that hit the step cap) with the solver's damping ``resume_damping``; the others from
    the grid or closed-form start.
    """
    p = len(model.names)
    m = jnp.sum(weight > 0)

    def internal_residuals(z: Array, _: Any) -> Array:
        model_r = model.internal_reflectance(cos, z, n_i, f90, polarization)
        return (model_r - reflectance) * weight

    if model.name == "schlick":  # Schlick is linear in F0: start at the weighted LSQ optimum
        start = best_f0(cos, reflectance, f90=f90, weight=weight, axis=None)[None]
    else:
        # Score the grid of starts on at most GRID_ANGLES of the angles: enough to find the
        # basin, at a fraction of the cost of the full curve.
        stride = max(1, -(-cos.shape[-1] // GRID_ANGLES))
        sub = (Ellipsis, slice(None, None, stride))

        def coarse_sse(q: Array) -> Array:
            model_r = model.reflectance(cos[sub], q, n_i, f90, polarization)
            return jnp.sum(((model_r - reflectance[sub]) * weight[sub]) ** 2)

        candidates = model.grid(n_i)
        if model.name == "conductor":
            candidates = jnp.concatenate([candidates, _f0_family(cos, reflectance, weight, n_i)])
        sse = jax.vmap(coarse_sse)(candidates)
        start = candidates[jnp.argmin(jnp.where(jnp.isfinite(sse), sse, jnp.inf))]

    options = {"damping": jnp.where(resuming, resume_damping, 0.0)}
    if model.lower_bound is not None:
        options["lower_bound"] = jnp.asarray(model.lower_bound, dtype=cos.dtype)
    sol: Any = optx.least_squares(
        internal_residuals,
        solver,
        jnp.where(resuming, resume, model.to_internal(start)),
        options=options,
        max_steps=max_steps,
        throw=False,
    )
    z = sol.value
    damping = jnp.asarray(getattr(sol.state, "damping", 0.0), dtype=cos.dtype)
    matches = jnp.stack([sol.result == getattr(optx.RESULTS, n) for n in _RESULT_NAMES[:-1]])
    code = jnp.where(jnp.any(matches), jnp.argmax(matches), len(_RESULT_NAMES) - 1)
    steps = sol.stats["num_steps"]
    values = model.to_physical(z)
    # The covariance is computed in the parameters the residuals are regular in: the
    # physical ones, but kappa = k**2 instead of k (see _kappa_to_k).
    state = sol.state
    if isinstance(state, _SmallState) and model.internal_scale is not None:
        # The default solver ends holding the weighted residuals and J^T J at its answer,
        # in internal parameters z; with q(z) diagonal, J_q = J_z diag(dz/dq).
        scale = model.internal_scale(values)
        normal = state.jtj * scale[:, None] * scale[None, :]
        weighted = state.residual.reshape(reflectance.shape)
    else:
        q = jnp.stack([values[0], z[1]]) if model.name == "conductor" else values

        def q_residuals(q: Array) -> Array:
            internal = (
                jnp.stack([jnp.log(q[0]), q[1]])
                if model.name == "conductor"
                else (model.to_internal(q))
            )
            return internal_residuals(internal, None)

        jac = jax.jacfwd(q_residuals)(q).reshape(-1, p)
        normal = jac.T @ jac
        weighted = internal_residuals(z, None)
    diff = jnp.where(weight > 0, weighted / jnp.where(weight > 0, weight, 1.0), 0.0)
    sse_final = jnp.sum(weighted**2)
    rms = jnp.sqrt(jnp.sum(diff**2) / jnp.maximum(m, 1))
    dof = m - p
    # A parameter with no first-order effect on the residuals is undetermined: its variance
    # is infinite, and the others come from the problem without it.
    diag = jnp.diagonal(normal)
    free = diag > 1e-20 * jnp.max(diag)
    both = free[:, None] & free[None, :]
    reduced = jnp.where(both, normal, jnp.eye(p, dtype=normal.dtype))
    inverse = jnp.where(both, small_inverse(reduced), 0.0)
    inverse = inverse + jnp.diag(jnp.where(free, 0.0, jnp.inf))
    scale = jnp.where(dof > 0, sse_final / jnp.maximum(dof, 1), jnp.nan)
    # One packed row per curve: a single device-to-host transfer (see _unpack).
    scalars = jnp.stack([scale, sse_final, rms, dof, m, steps, code]).astype(values.dtype)
    return jnp.concatenate([values, inverse.ravel(), scalars, z, damping[None]])


_SCALARS = ("scale", "sse", "rms", "dof", "num_points", "num_steps", "code")


def _unpack(packed: np.ndarray, p: int) -> dict[str, np.ndarray]:
    out = {"values": packed[..., :p], "inverse": packed[..., p : p + p * p]}
    out["inverse"] = out["inverse"].reshape((*packed.shape[:-1], p, p))
    for i, name in enumerate(_SCALARS):
        out[name] = packed[..., p + p * p + i]
    for name in ("dof", "num_points", "num_steps", "code"):
        out[name] = out[name].astype(np.int64)
    out["internal"] = packed[..., p + p * p + len(_SCALARS) : -1]
    out["damping"] = packed[..., -1]
    return out


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3))
def _solve_batch(
    model_name: str,
    polarization: str,
    solver: Solver,
    max_steps: int,
    *arrays: Array,
) -> Array:
    """Fit a chunk of curves (arrays: cos, R, weight, n_i, f90, resume, damping, resuming)."""
    one = functools.partial(_solve_one, MODELS[model_name], polarization, solver, max_steps)
    return jax.vmap(one)(*arrays)


def _take(array: np.ndarray, index: Any) -> np.ndarray:
    part: np.ndarray = array[index]
    return part


def _solve_sharded(
    static: tuple[str, str, Solver, int], arrays: tuple[np.ndarray, ...]
) -> np.ndarray:
    """``_solve_batch`` over the devices of the batch mesh, one shard per device.

    The chunk is laid out with :func:`batch_sharding`; each device runs the single-device
    executable on its own shard (dispatched asynchronously, so the devices work at once),
    with its own solver loop: results are bit-for-bit those of one device, and no device
    waits for the slowest curve of another. Under ``jax.distributed`` each process solves
    the shards it holds and the rows are gathered from every process.
    """
    sharding = batch_sharding(arrays[0].shape[0])
    if sharding is None:
        return np.asarray(_solve_batch(*static, *arrays))
    inputs = [
        jax.make_array_from_callback(a.shape, sharding, functools.partial(_take, a)) for a in arrays
    ]
    pieces = [
        _solve_batch(*static, *(shard.data for shard in shards))
        for shards in zip(*(x.addressable_shards for x in inputs), strict=True)
    ]
    rows = pieces[0].shape[-1]
    whole = jax.make_array_from_single_device_arrays((arrays[0].shape[0], rows), sharding, pieces)
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return np.asarray(multihost_utils.process_allgather(whole, tiled=True))
    return np.asarray(whole)


#: Large batches are solved in chunks of this many curves: one compiled shape for any batch
#: size, bounded memory, and arrays that stay in cache.
CHUNK = 512
#: Steps per round, for batches of more than one chunk. Under vmap a chunk runs until its
#: slowest member stops, so curves still going after ROUND_STEPS steps are set aside and
#: resumed together in later chunks.
ROUND_STEPS = 6
#: Chunk size for the curves that need more than ROUND_STEPS steps.
RESUME_CHUNK = 64
_MAX_STEPS_CODES = (
    _RESULT_NAMES.index("max_steps_reached"),
    _RESULT_NAMES.index("nonlinear_max_steps_reached"),
)


@functools.cache
def batch_sharding(size: int) -> jax.sharding.NamedSharding | None:
    """How a chunk of ``size`` curves is laid out over the available JAX devices.

    With more than one device (several GPUs, or ``--xla_force_host_platform_device_count``
    on CPU, or every device of a ``jax.distributed`` job) the batch axis is split over a
    one-dimensional mesh named ``"batch"``; each curve's fit is independent, so the results
    are those of one device. None (no sharding) with a single device.
    """
    devices = jax.devices()
    if len(devices) < 2 or size % len(devices):
        return None
    mesh = jax.sharding.Mesh(np.array(devices), ("batch",))
    spec = jax.sharding.PartitionSpec("batch")  # type: ignore[no-untyped-call]
    return jax.sharding.NamedSharding(mesh, spec)


def _trade_off(inverse: np.ndarray) -> np.ndarray:
    """|correlation| of the first two parameters from ``(J^T J)^-1`` (0 for one)."""
    if inverse.shape[-1] < 2:
        return np.zeros(inverse.shape[:-2])
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.abs(inverse[..., 0, 1]) / np.sqrt(inverse[..., 0, 0] * inverse[..., 1, 1])
    return np.where(np.isfinite(r), r, 1.0)


def _solve_chunked(
    model_name: str,
    polarization: str,
    solver: Solver,
    max_steps: int,
    arrays: tuple[np.ndarray, ...],
) -> np.ndarray:
    """Solve ``flat`` curves in chunks and rounds; returns the packed rows, shape (flat, -)."""
    cos, reflectance, weight, n_i, f90 = arrays
    flat = cos.shape[0]
    p = len(MODELS[model_name].names)
    size = min(flat, CHUNK)
    devices = jax.device_count()
    size = -(-size // devices) * devices  # whole curves per device (padding repeats members)

    resume = np.zeros((flat, p))
    resume_damping = np.zeros(flat)
    resuming = np.zeros(flat, dtype=bool)
    taken = np.zeros(flat, dtype=np.int64)
    result = np.empty((0, 0))

    def run(queue: np.ndarray, size: int, cap: int) -> np.ndarray:
        """Solve ``queue`` in chunks of ``size`` for at most ``cap`` steps; returns the
        curves that stopped at the cap with steps left, to resume."""
        nonlocal result
        again_all = []
        for start in range(0, queue.size, size):
            batch = queue[start : start + size]
            index = np.resize(batch, size)  # pad a short last chunk by repeating members
            static = (model_name, polarization, solver, cap)
            arrays = (cos, reflectance, weight, n_i, f90, resume, resume_damping, resuming)
            packed = np.array(_solve_sharded(static, tuple(a[index] for a in arrays)))
            packed = packed[: batch.size]
            if result.size == 0:
                result = np.empty((flat, packed.shape[1]))
            out = _unpack(packed, p)
            taken[batch] += out["num_steps"]
            capped = np.isin(out["code"], _MAX_STEPS_CODES) & (taken[batch] < max_steps)
            packed[:, p + p * p + _SCALARS.index("num_steps")] = taken[batch]
            result[batch] = packed
            again = batch[capped]
            resume[again] = out["internal"][capped]
            resume_damping[again] = out["damping"][capped]
            resuming[again] = True
            again_all.append(again)
        return np.concatenate(again_all)

    if flat <= CHUNK:
        run(np.arange(flat), size, max_steps)
        return result
    # Under vmap a chunk runs until its slowest member stops, so every curve first gets
    # ROUND_STEPS steps in a full chunk; the few that need more (poorly conditioned data
    # crawl along a valley) then finish together in small chunks, without holding up the
    # rest or padding a full chunk around a handful of curves.
    slow = run(np.arange(flat), size, min(max_steps, ROUND_STEPS))
    if slow.size and max_steps > ROUND_STEPS:
        # Group like with like: curves whose parameters trade off (they crawl) apart from
        # those a few steps from done, so that a chunk's loop ends with its own members.
        slow = slow[np.argsort(_trade_off(_unpack(result[slow], p)["inverse"]), kind="stable")]
        small = -(-min(RESUME_CHUNK, slow.size) // devices) * devices
        run(slow, small, max_steps - ROUND_STEPS)
    return result


_DEFAULT_SOLVER = SmallLevenbergMarquardt(rtol=1e-10, atol=1e-10)


def _fit(
    model_name: str,
    theta_deg: Any,
    reflectance: Any,
    *,
    sigma: Any,
    n_i: Any,
    f90: Any,
    polarization: str,
    solver: Solver | None,
    max_steps: int,
    absolute_sigma: Any = None,
) -> FitResult:
    if polarization not in FIT_POLARIZATIONS:
        raise ValueError(
            f"polarization must be one of {', '.join(map(repr, FIT_POLARIZATIONS))}, "
            f"got {polarization!r}"
        )
    model = MODELS[model_name]
    p = len(model.names)
    theta = np.asarray(theta_deg, dtype=np.float64)
    r = np.asarray(reflectance, dtype=np.float64)
    curve_ndim = 2 if polarization == "sp" else 1
    if theta.ndim < 1:
        raise ValueError("theta_deg: expected at least one angle")
    if polarization == "sp":
        if r.ndim < 2 or r.shape[-2] != 2:
            raise ValueError(
                "R: for polarization='sp' give shape (..., 2, angles) with R[..., 0, :] = R_s "
                f"and R[..., 1, :] = R_p, got shape {r.shape}"
            )
        theta = theta[..., None, :]
    batch = np.broadcast_shapes(r.shape[: r.ndim - curve_ndim], theta.shape[: theta.ndim - 1])
    curve_shape = r.shape[r.ndim - curve_ndim :]
    try:
        theta = np.broadcast_to(theta, (*batch, *curve_shape))
    except ValueError:
        raise ValueError(
            f"theta_deg (shape {np.shape(theta_deg)}) and R (shape {r.shape}) do not match"
        ) from None
    r = np.broadcast_to(r, theta.shape)
    if sigma is None:
        weight = np.ones(theta.shape)
    else:
        s = np.broadcast_to(np.asarray(sigma, dtype=np.float64), theta.shape)
        if np.any(~(s > 0)):
            raise ValueError("sigma: every value must be > 0 (inf drops a point)")
        weight = 1 / s
    n_i_ = np.broadcast_to(np.asarray(n_i, dtype=np.float64), batch)
    f90_ = np.broadcast_to(np.asarray(f90, dtype=np.float64), batch)
    if np.any(~(n_i_ > 0)):
        raise ValueError("n_i: the incident index must be > 0")
    if np.any(~((f90_ >= 0) & (f90_ <= 1))):
        raise ValueError("f90: must lie in [0, 1]")

    # Per-curve data problems mark that curve only; the rest of the batch is fitted.
    used = weight > 0
    finite = np.isfinite(theta) & np.isfinite(r)
    problems = np.full(batch, "", dtype=object)
    axes = tuple(range(len(batch), theta.ndim))
    checks = [
        (~np.all(finite | ~used, axis=axes), "non-finite theta_deg or R"),
        (
            np.any(used & finite & ((theta < 0) | (theta > 90)), axis=axes),
            "theta_deg outside [0, 90]",
        ),
        (np.sum(used, axis=axes) < p, f"fewer points than the {p} parameter(s)"),
    ]
    for bad, why in checks:
        problems[bad & (problems == "")] = why
    bad_curve = problems != ""
    if batch == () and bad_curve:
        raise ValueError(f"cannot fit: {problems[()]}")
    # Replace bad curves by a harmless one so that they cost one step, not max_steps.
    safe_theta = np.where(bad_curve[(...,) + (None,) * len(curve_shape)], 0.0, theta)
    safe_r = np.where(bad_curve[(...,) + (None,) * len(curve_shape)], 0.5, r)
    safe_w = np.where(bad_curve[(...,) + (None,) * len(curve_shape)], 1.0, weight)
    safe_theta = np.where(used, safe_theta, 0.0)
    safe_r = np.where(used, safe_r, 0.0)

    flat = int(np.prod(batch, dtype=np.int64))
    cos = np.cos(np.radians(safe_theta)).reshape(flat, *curve_shape)
    arrays = (
        cos,
        safe_r.reshape(flat, *curve_shape),
        safe_w.reshape(flat, *curve_shape),
        np.ascontiguousarray(n_i_).reshape(flat),
        np.ascontiguousarray(f90_).reshape(flat),
    )
    with jax.enable_x64(True):  # numpy float64 inputs stay float64 inside
        packed = _solve_chunked(
            model_name,
            polarization,
            solver if solver is not None else _DEFAULT_SOLVER,
            int(max_steps),
            arrays,
        ).reshape((*batch, -1))
    out = _unpack(packed, p)
    absolute = np.broadcast_to(
        (sigma is not None) if absolute_sigma is None else np.asarray(absolute_sigma, bool), batch
    )
    return _summarise(model, out, absolute, problems)


def _kappa_to_k(k: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """Map a covariance in ``(n, kappa = k**2)`` to one in ``(n, k)``.

    The standard error of k is the change of k for a one-sigma rise of kappa,
    ``sqrt(k**2 + sigma_kappa) - k``: the delta-method ``sigma_kappa / (2k)`` for well
    absorbing media, and ``sqrt(sigma_kappa)`` at ``k = 0``, where the delta method (and
    any error bar linear in k) would give infinity or zero. Correlations are unchanged.
    """
    var_kappa = covariance[..., 1, 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        sigma_kappa = np.sqrt(var_kappa)
        sigma_k = np.sqrt(k * k + sigma_kappa) - k
        factor = np.where(sigma_kappa > 0, sigma_k / sigma_kappa, 0.0)
        factor = np.where(np.isinf(var_kappa), 1.0, factor)  # undetermined stays infinite
    scale = np.stack([np.ones_like(factor), factor], axis=-1)
    mapped: np.ndarray = covariance * scale[..., :, None] * scale[..., None, :]
    return mapped


def _summarise(
    model: _Model, out: dict[str, np.ndarray], has_sigma: np.ndarray, problems: np.ndarray
) -> FitResult:
    values = out["values"]
    scale = np.where(has_sigma, 1.0, out["scale"])
    with np.errstate(invalid="ignore"):  # inf * 0 for an undetermined parameter of exact data
        covariance = out["inverse"] * scale[..., None, None]
    covariance = np.where(np.isinf(out["inverse"]), np.inf, covariance)
    if model.name == "conductor":
        covariance = _kappa_to_k(values[..., 1], covariance)
    variance = np.diagonal(covariance, axis1=-2, axis2=-1)
    # A parameter the data do not determine to first order gets an infinite error bar
    # (never a zero one); so does every parameter of a fit whose J^T J is singular (NaN).
    singular = np.any(np.isnan(covariance), axis=(-2, -1))
    stderr = np.where(singular[..., None] | ~(variance >= 0), np.inf, np.sqrt(np.abs(variance)))
    with np.errstate(invalid="ignore", divide="ignore"):
        correlation = covariance / (stderr[..., :, None] * stderr[..., None, :])
    # A parameter with a zero error bar (data the model fits exactly, sigma not given) is
    # exactly determined: correlation 1 with itself, 0 with the others, not 0 / 0.
    exact = (stderr == 0)[..., :, None] | (stderr == 0)[..., None, :]
    identity = np.broadcast_to(np.eye(stderr.shape[-1]), correlation.shape)
    correlation = np.where(exact, identity, correlation)
    condition = np.linalg.cond(np.where(np.isfinite(correlation), correlation, 0.0))
    dof = out["dof"]
    chi2_dof = np.where(has_sigma & (dof > 0), out["sse"] / np.maximum(dof, 1), np.nan)
    finite = np.all(np.isfinite(values), axis=-1)
    solver_ok = out["code"] == 0
    bad_data = problems != ""
    converged = solver_ok & finite & ~bad_data
    condition = np.where(np.isfinite(condition), condition, np.inf)
    # Poorly determined: parameters that trade off, or one whose error bar exceeds its value
    # (a parameter sitting exactly on its bound, k = 0, is an answer, not a failure).
    vague = np.any((stderr > np.abs(values)) & (values != 0), axis=-1)
    poorly = (condition > CONDITION_LIMIT) | (dof <= 0) | np.any(np.isinf(stderr), axis=-1)
    poorly = poorly | vague
    solver_text = np.array([name.replace("_", " ") for name in _RESULT_NAMES], dtype=object)
    message = np.where(finite, "converged", "non-finite result").astype(object)
    message = np.where(solver_ok, message, solver_text[out["code"]])
    message = np.where(bad_data, "not fitted: " + problems.astype(str).astype(object), message)
    nan = np.where(bad_data[..., None], np.nan, 1.0)
    return FitResult(
        model=model.name,
        names=model.names,
        values=values * nan,
        stderr=stderr * nan,
        covariance=covariance * nan[..., None],
        correlation=correlation * nan[..., None],
        rms=np.where(bad_data, np.nan, out["rms"]),
        chi2_dof=np.where(bad_data, np.nan, chi2_dof),
        condition=np.where(bad_data, np.nan, condition),
        num_points=np.where(bad_data, 0, out["num_points"]),
        num_steps=np.where(bad_data, 0, out["num_steps"]),
        converged=converged,
        poorly_determined=poorly | bad_data,
        message=message,
    )


# --- public entry points -------------------------------------------------------------------
_COMMON_DOC = """
    Parameters
    ----------
    theta_deg
        Angles of incidence in degrees, shape ``(..., angles)``; a leading batch axis fits
        one curve per row in a single vmapped call.
    R
        Measured reflectance, shape ``(..., angles)``; with ``polarization="sp"``, shape
        ``(..., 2, angles)`` holding ``R_s`` then ``R_p``, fitted jointly.
    sigma
        Standard deviation of each point (broadcast like ``R``). Given: residuals are
        weighted by ``1/sigma`` and the covariance is absolute. Absent: unit weights, and the
        covariance is scaled by the residual variance. ``inf`` drops a point (padding of
        ragged batches).
    solver
        Any optimistix least-squares solver; default
        ``SmallLevenbergMarquardt(rtol=1e-10, atol=1e-10)``, an optimistix solver with
        closed-form normal equations that honours the bound ``k >= 0`` (other solvers see
        ``k = sqrt(max(kappa, 0))``, flat below the bound).
    max_steps
        Solver step limit; a curve that reaches it is reported, not raised.
    absolute_sigma
        Whether ``sigma`` holds absolute standard deviations (default: True when ``sigma``
        is given); a bool or one per curve. False treats it as relative weights and scales
        the covariance by the residual variance.

    Returns
    -------
    FitResult
        Batch shape is that of ``R`` without its curve axes. A curve with bad data (NaN,
        angles outside [0, 90], too few points) is reported in its own ``message`` and
        never fails the batch; a single curve with bad data raises ``ValueError``.

    Notes
    -----
    Computed in float64 whatever the caller's JAX settings, which are left unchanged.
"""


def _document(fn: Callable[..., FitResult]) -> Callable[..., FitResult]:
    fn.__doc__ = (fn.__doc__ or "") + _COMMON_DOC
    return fn


@_document
def fit_f0(
    theta_deg: Any,
    R: Any,
    *,
    sigma: Any = None,
    f90: Any = 1.0,
    polarization: str = "unpolarized",
    solver: Solver | None = None,
    max_steps: int = 256,
    absolute_sigma: Any = None,
) -> FitResult:
    """Fit Schlick's F0 (with a fixed ``f90``, default 1) to reflectance over angle.

    ``polarization`` only selects the layout of ``R`` (Schlick has no s/p split).

    Examples
    --------
    >>> import numpy as np, fresnel_fit as ff
    >>> theta = np.linspace(0, 85, 18)
    >>> R = 0.04 + 0.96 * (1 - np.cos(np.radians(theta))) ** 5
    >>> round(float(ff.fit_f0(theta, R)["f0"]), 10)
    0.04
    """
    return _fit(
        "schlick",
        theta_deg,
        R,
        sigma=sigma,
        n_i=1.0,
        f90=f90,
        polarization=polarization,
        solver=solver,
        max_steps=max_steps,
        absolute_sigma=absolute_sigma,
    )


@_document
def fit_ior(
    theta_deg: Any,
    R: Any,
    *,
    n_i: Any = 1.0,
    sigma: Any = None,
    polarization: str = "unpolarized",
    solver: Solver | None = None,
    max_steps: int = 256,
    absolute_sigma: Any = None,
) -> FitResult:
    """Fit the real index ``n`` of a dielectric seen from a medium of index ``n_i``.

    ``polarization`` is ``"unpolarized"``, ``"s"``, ``"p"`` or ``"sp"`` (joint s and p).

    Examples
    --------
    >>> import numpy as np, fresnel_fit as ff
    >>> theta = np.linspace(0, 85, 18)
    >>> R = ff.dielectric(np.cos(np.radians(theta)), 1.5)
    >>> round(float(ff.fit_ior(theta, R)["n"]), 6)
    1.5
    """
    return _fit(
        "dielectric",
        theta_deg,
        R,
        sigma=sigma,
        n_i=n_i,
        f90=1.0,
        polarization=polarization,
        solver=solver,
        max_steps=max_steps,
        absolute_sigma=absolute_sigma,
    )


@_document
def fit_nk(
    theta_deg: Any,
    R: Any,
    *,
    n_i: Any = 1.0,
    sigma: Any = None,
    polarization: str = "unpolarized",
    solver: Solver | None = None,
    max_steps: int = 256,
    absolute_sigma: Any = None,
) -> FitResult:
    """Fit the complex index ``n + ik`` (``k >= 0``) of an absorbing medium.

    ``polarization`` is ``"unpolarized"``, ``"s"``, ``"p"`` or ``"sp"`` (joint s and p).
    Angles that are all near normal incidence cannot separate ``n`` from ``k`` (both
    enter mainly through F0): such fits come back ``poorly_determined``.

    Examples
    --------
    >>> import numpy as np, fresnel_fit as ff
    >>> theta = np.linspace(0, 85, 18)
    >>> R = ff.conductor(np.cos(np.radians(theta)), 0.34, 2.55)
    >>> fit = ff.fit_nk(theta, R)
    >>> round(float(fit["n"]), 6), round(float(fit["k"]), 6)
    (0.34, 2.55)
    """
    return _fit(
        "conductor",
        theta_deg,
        R,
        sigma=sigma,
        n_i=n_i,
        f90=1.0,
        polarization=polarization,
        solver=solver,
        max_steps=max_steps,
        absolute_sigma=absolute_sigma,
    )
