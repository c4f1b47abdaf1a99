"""One curve: check its data, score the starts, solve, and summarise the solution.

Everything here is a pure function of one curve's arrays (a :class:`Curve`) and a static
:class:`Setup`; the batch driver vmaps it, and :func:`fresnel_fit.solve` jits it.

Uncertainties come from the Jacobian at the solution, ``C = s**2 (J^T W J)^-1``, taken in
the coordinates the residuals are regular in (the physical parameters, but ``k**2`` for
``k``): with absolute ``sigma``, ``W = 1/sigma**2`` and ``s = 1``; without, ``W = 1`` and
``s**2`` is the residual variance ``SSE / (m - p)``.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax import Array

from ._model import NUISANCE, SCALE, THETA_OFFSET, Model, Parameter, incidence_cos
from ._solver import diagonal, gram, residual_and_normal, residual_and_tangents, small_inverse

#: Where ``k**2`` is the coordinate, the derivative is taken at ``k >= K_FLOOR`` (see
#: :func:`_sqrt_floor`): it differs from the exact limit by a relative ``O(K_FLOOR**2)``.
K_FLOOR = 1e-8
#: Starts are scored on at most this many of a curve's points, chosen by rank among the
#: points used, so that padding never changes which points are scored.
SCORE_POINTS = 8
#: Condition number of the correlation matrix above which parameters trade off
#: (|correlation| > 0.998 for two): the fit is poorly determined.
CONDITION_LIMIT = 1e3
#: Fewer points than this many per free parameter leave too few degrees of freedom for the
#: error bars to mean much (the t-distribution's tails, a misjudged residual variance).
POINTS_PER_PARAMETER = 4
#: A one-sigma move of a parameter (the others moving with it as the covariance says) must
#: raise chi-squared by 1 within this factor, the gradient's linear part taken off: beyond
#: it chi-squared is not quadratic over the error bars (a curved valley, a kink), and they
#: do not state the uncertainty (docs/fitting.md has the figures).
QUADRATIC_FACTOR = 1.35

#: The optimistix outcomes a fit can report; anything else is "unknown solver outcome".
RESULT_NAMES = (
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

#: Data problems by code (0: none); a curve with one is not fitted.
PROBLEMS = (
    "",
    "non-finite theta_deg or R",
    "theta_deg outside [0, 90]",
    "fewer points than free parameters",
)
#: Why a fit is poorly determined, by bit.
VAGUE = (
    "parameters trade off (correlation condition number above 1e3)",
    "an error bar is larger than its value",
    f"fewer than {POINTS_PER_PARAMETER} points per free parameter",
    "a parameter has no effect on these data",
    "no degrees of freedom left",
    "an error bar is wider than its parameter's bounds",
    "a parameter rests on a bound (the data pull it further)",
    "chi-squared is not quadratic over the error bars (a curved valley)",
)
#: The bits of the two that count points (a joint fit sets them for a whole group).
VAGUE_FEW = VAGUE.index(f"fewer than {POINTS_PER_PARAMETER} points per free parameter")
VAGUE_NO_DOF = VAGUE.index("no degrees of freedom left")
#: The bits of the two that its bounds set (:func:`_bounded`).
VAGUE_WIDE = VAGUE.index("an error bar is wider than its parameter's bounds")
VAGUE_BOUND = VAGUE.index("a parameter rests on a bound (the data pull it further)")
VAGUE_CURVED = len(VAGUE) - 1


@dataclasses.dataclass(frozen=True, eq=False)
class Setup:
    """What a compiled fit is specialised for: the key of its compiled program, by identity
    (the fit's entry points make one per request, see ``_api._setup``)."""

    model: Model
    free: tuple[str, ...]  # the fitted parameters, in the model's order
    polarization: str
    solver: Any
    max_steps: int
    #: The nuisance parameters whose score tests the summary makes where they are not free
    #: (``_nuisance_gains``); a fit that tests its misfits otherwise names none.
    tested: tuple[str, ...] = NUISANCE

    @property
    def free_parameters(self) -> tuple[Parameter, ...]:
        return tuple(p for p in self.model.parameters if p.name in self.free)

    @property
    def square(self) -> np.ndarray:
        return np.array([p.transform == "square" for p in self.free_parameters])

    @property
    def one_sided(self) -> np.ndarray:
        return np.array([p.one_sided for p in self.free_parameters])


class Curve(NamedTuple):
    """One curve's inputs (the leading axis of each under vmap); jax arrays in a program,
    numpy arrays in the batch driver."""

    theta_deg: Any  # (m,)
    R: Any  # (m,) or (2, m) for "sp"
    weight: Any  # like R: 1/sigma, 0 drops a point
    n_i: Any  # ()
    wavelength_nm: Any  # () given to a spectral model (NaN where none is given), or (m,)
    absolute: Any  # () sigma is absolute
    fixed: Any  # (parameters,) values of the parameters not fitted (others unused)
    start: Any  # (free,) internal z to start from where `given`
    given: Any  # () start from `start`, not from the scored grid
    damping: Any  # () the damping an earlier round ended with (0: fresh)
    step_cap: Any  # () steps this round may take


class Solution(NamedTuple):
    """One curve's fit (per-parameter fields cover every model parameter; NaN errors for the
    fixed ones)."""

    values: Any  # (P,)
    stderr: Any  # (P,)
    covariance: Any  # (P, P)
    correlation: Any  # (P, P)
    sse: Any  # weighted sum of squared residuals: chi2 with absolute sigma
    dof: Any
    chi2_dof: Any  # NaN without absolute sigma
    residual_variance: Any  # sse / dof: the unit of a delta chi2 without sigma
    rms: Any  # unweighted, in reflectance
    condition: Any
    vague: Any  # bits of VAGUE
    num_points: Any
    num_steps: Any
    code: Any  # index into RESULT_NAMES
    problem: Any  # index into PROBLEMS
    z: Any  # (free,) internal parameters reached
    damping: Any
    basin: Any  # the basin of the start
    basin_starts: Any  # (basins, free) each basin's best scored start, internal z
    basin_scores: Any  # (basins,) their scores (inf for an empty basin)
    runs_z: Any  # the residual signs' runs statistic (see _runs_z): << 0 for a misfit
    nuisance_gain: Any  # (2,) sse a free scale, a free angle offset would remove (NaN: free)
    upper_95: Any  # (P,) one-sided 95 % upper limit where consistent with the bound, else NaN
    upper_pending: Any  # (P,) the limit's parabola failed its check: NaN above, see _profile
    twin_z: Any  # (free,) the model's twin of the solution, internal z (the solution: none)
    twin_delta: Any  # delta chi2 of the twin over the solution (inf: none)


# --- parameters -----------------------------------------------------------------------------
@jax.custom_jvp
def _sqrt_floor(kappa: Array) -> Array:
    """``max(sqrt(kappa), K_FLOOR)`` whose derivative is ``1 / (2 max(sqrt(kappa), K_FLOOR))``
    even below the floor, unlike that of the clamp itself (zero there)."""
    return jnp.maximum(jnp.sqrt(jnp.maximum(kappa, 0.0)), K_FLOOR)


@_sqrt_floor.defjvp
def _sqrt_floor_jvp(primals: tuple[Array], tangents: tuple[Array]) -> tuple[Array, Array]:
    k = _sqrt_floor(primals[0])
    return k, tangents[0] / (2 * k)


def _params(setup: Setup, q: Array, fixed: Array, floor: bool) -> dict[str, Array]:
    """Physical parameters by name from the free ones in covariance coordinates ``q``."""
    params, j = {}, 0
    for i, p in enumerate(setup.model.parameters):
        if p.name not in setup.free:
            params[p.name] = fixed[i]
            continue
        value = q[j]
        if p.transform == "square":
            value = _sqrt_floor(value) if floor else jnp.sqrt(jnp.maximum(value, 0.0))
        params[p.name] = value
        j += 1
    return params


def _predict(setup: Setup, params: Mapping[str, Array], curve: Curve, cos: Array) -> Array:
    """The model's R at the curve's angles, nuisance parameters applied."""
    if THETA_OFFSET.name in params:
        cos = incidence_cos(curve.theta_deg, params[THETA_OFFSET.name])
    model_params = {k: v for k, v in params.items() if k not in NUISANCE}
    r = _evaluate(
        setup.model, setup.model.reflectance, cos, model_params, curve, setup.polarization
    )
    if SCALE.name in params:
        r = params[SCALE.name] * r
    return r


def _evaluate(
    model: Model, fn: Any, cos: Array, params: Mapping[str, Array], curve: Curve, polarization: str
) -> Array:
    """``fn`` (the model's reflectance or score) of the curve; a spectral model also gets
    the curve's wavelength."""
    if model.spectral:
        return fn(cos, params, curve.n_i, polarization, curve.wavelength_nm)  # type: ignore[no-any-return]
    return fn(cos, params, curve.n_i, polarization)  # type: ignore[no-any-return]


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _predict_q(setup: Setup, q: Array, curve: Curve, cos: Array) -> Array:
    """:func:`_predict` of covariance coordinates. R is even in a ``"square"`` parameter
    (``k``), so smooth in ``k**2``, but autodiff through ``sqrt`` gives ``inf * 0`` at 0: the
    derivative is taken at ``k >= K_FLOOR`` instead (a relative ``O(K_FLOOR**2)`` change)."""
    return _predict(setup, _params(setup, q, curve.fixed, floor=False), curve, cos)


@_predict_q.defjvp
def _predict_q_jvp(
    setup: Setup, primals: tuple[Any, ...], tangents: tuple[Any, ...]
) -> tuple[Array, Array]:
    def floored(q: Array, curve: Curve, cos: Array) -> Array:
        return _predict(setup, _params(setup, q, curve.fixed, floor=True), curve, cos)

    # One evaluation gives both: below K_FLOOR the floored value differs from the exact one
    # by about dR/dkappa * K_FLOOR**2, below float64's resolution of R.
    value, tangent = jax.jvp(floored, primals, tangents)
    return value, tangent


def q_of_z(setup: Setup, z: Array) -> Array:
    return jnp.stack([p.q_of_z(z[j]) for j, p in enumerate(setup.free_parameters)])


def z_of_params(setup: Setup, values: Array) -> Array:
    """Internal coordinates of physical values, shape ``(..., P)`` -> ``(..., free)``."""
    index = [setup.model.names.index(name) for name in setup.free]
    return jnp.stack(
        [p.to_z(values[..., i]) for p, i in zip(setup.free_parameters, index, strict=True)],
        axis=-1,
    )


# --- the data -------------------------------------------------------------------------------
def _checked(
    setup: Setup, curve: Curve, charged: int | None = None
) -> tuple[Curve, Array, Array, Array]:
    """The curve with unusable points dropped and bad data made harmless, its cosines, the
    problem code and the number of points fitted. A curve with a problem gets zero weights:
    its residuals and gradient vanish and its solve stops at the first step.

    ``charged``: how many free parameters the curve must determine by itself (default all;
    in a joint fit only its own, since its group's points determine the shared ones)."""
    used = curve.weight > 0
    theta = jnp.broadcast_to(curve.theta_deg, curve.R.shape)
    finite = jnp.isfinite(theta) & jnp.isfinite(curve.R)
    outside = used & finite & ((theta < 0) | (theta > 90))
    count = jnp.sum(used)
    needed = len(setup.free) if charged is None else charged
    problem = jnp.where(
        jnp.any(used & ~finite),
        1,
        jnp.where(jnp.any(outside), 2, jnp.where(count < needed, 3, 0)),
    )
    ok = used & (problem == 0)
    weight = jnp.where(ok, curve.weight, 0.0)
    r = jnp.where(ok, curve.R, 0.0)
    theta_deg = jnp.where(jnp.isfinite(curve.theta_deg), curve.theta_deg, 0.0)
    theta_deg = jnp.clip(theta_deg, 0.0, 90.0)
    cos = jnp.cos(jnp.deg2rad(theta_deg))
    clean = curve._replace(theta_deg=theta_deg, R=r, weight=weight)
    return clean, cos, problem, jnp.where(problem == 0, count, 0)


def _score_index(weight: Array) -> tuple[Array, Array]:
    """Up to SCORE_POINTS angle indices spread by rank over the points used, and which of
    them count (a curve with fewer points repeats some): a function of the used points
    alone, not of where padding sits."""
    used = weight.reshape(-1, weight.shape[-1]).max(axis=0) > 0
    rank = jnp.cumsum(used)
    count = rank[-1]
    j = jnp.arange(SCORE_POINTS)
    target = (j * count) // SCORE_POINTS + 1  # the target-th used point (1-based)
    # every rank against every target in one kernel (the default scan is a loop of kernels)
    index = jnp.searchsorted(rank, target, method="compare_all")
    index = jnp.clip(index, 0, used.size - 1)
    counts = jnp.concatenate([jnp.ones(1, bool), index[1:] != index[:-1]]) & (count > 0)
    return index, counts


# --- starts ---------------------------------------------------------------------------------
def _candidates(setup: Setup, curve: Curve) -> Array:
    """Starting points, physical, shape ``(candidates, P)``: the model's grid (index starts
    times n_i), its data-driven starts, and fixed parameters at their values."""
    model = setup.model
    grid = model.grid()
    scale = np.array([p.index for p in model.parameters], float)
    candidates = jnp.asarray(grid) * jnp.where(scale > 0, curve.n_i, 1.0)
    if model.extra_starts is not None:
        extra = model.extra_starts(curve.theta_deg, curve.R, curve.weight, curve.n_i)
        candidates = jnp.concatenate([candidates, extra.astype(candidates.dtype)])
    free = np.array([name in setup.free for name in model.names])
    return jnp.where(free, candidates, curve.fixed)


def _score(setup: Setup, curve: Curve, cos: Array, candidates: Array) -> tuple[Array, Array]:
    """Weighted sum of squares of each candidate on the scored points, in float32 (choosing
    a basin needs no more); with a free scale, each at its best scale (closed form, as R is
    linear in it), which is returned too (else 1)."""
    low = jnp.float32
    index, counts = _score_index(curve.weight)
    c = cos[index].astype(low)
    r = curve.R[..., index].astype(low)
    w = (curve.weight[..., index] * counts).astype(low)
    fn = setup.model.score or setup.model.reflectance
    names = setup.model.names
    # every candidate at every point in one array, candidates on the minor axis
    params = {
        name: candidates[:, i].astype(low) for i, name in enumerate(names) if name not in NUISANCE
    }
    # (points, candidates), or (2, points, candidates) for "sp"
    wavelength = curve.wavelength_nm.astype(low)
    if wavelength.ndim:  # one per point (a stack's curve of every wavelength): those scored
        wavelength = wavelength[index][:, None]
    low_curve = curve._replace(n_i=curve.n_i.astype(low), wavelength_nm=wavelength)
    model_r = _evaluate(setup.model, fn, c[:, None], params, low_curve, setup.polarization)
    target, weight = r[..., None], w[..., None]
    best_scale = jnp.ones(candidates.shape[0], low)
    if SCALE.name in setup.free:
        axes = tuple(range(model_r.ndim - 1))
        num = jnp.sum(weight**2 * model_r * target, axis=axes)
        den = jnp.sum(weight**2 * model_r * model_r, axis=axes)
        fitted = (den > 0) & (num > 0)  # the scale's domain is > 0
        best_scale = jnp.where(fitted, num / jnp.where(fitted, den, 1.0), 1.0)
        model_r = model_r * best_scale
    misfit = (setup.model.residual(model_r, target) * weight) ** 2
    sse = jnp.sum(misfit.reshape(-1, misfit.shape[-1]), axis=0)
    return jnp.where(jnp.isfinite(sse), sse, jnp.inf), best_scale


def _basin_starts(setup: Setup, curve: Curve, cos: Array) -> tuple[Array, Array, Array]:
    """Each basin's best start (internal z), its score, and the best basin."""
    candidates = _candidates(setup, curve)
    sse, best_scale = _score(setup, curve, cos, candidates)
    model = setup.model
    if SCALE.name in setup.free:  # each start at the scale it was scored at
        column = model.names.index(SCALE.name)
        candidates = candidates.at[:, column].set(best_scale.astype(candidates.dtype))
    if model.basin is None:
        basin = jnp.zeros(candidates.shape[0], jnp.int32)
    else:
        named = {name: candidates[:, i] for i, name in enumerate(model.names)}
        basin = model.basin(named, curve.n_i)
    # every basin's scores at once, (basins, candidates); the first candidate of the lowest
    # score as argmin picks it, from two plain reductions (argmin's paired one is slower)
    masked = jnp.where(basin[None, :] == np.arange(model.n_basins)[:, None], sse, jnp.inf)
    score = jnp.min(masked, axis=1)
    order = np.arange(sse.shape[0])
    best = jnp.min(jnp.where(masked == score[:, None], order, order.size), axis=1)
    start_values = candidates[jnp.minimum(best, order.size - 1)]
    return z_of_params(setup, start_values), score, jnp.argmin(score)


# --- the solve and its summary --------------------------------------------------------------
def box(setup: Setup, curve: Curve) -> tuple[Array, Array]:
    """The solver's box on the curve's internal z: each free parameter's domain, and for an
    angle offset at most 90 degrees less the largest measured angle. Past grazing no light
    reflects: a model held at 90 there would let the offset lock onto that point."""
    lower, upper = (
        jnp.asarray(bound, float)
        for bound in zip(*(p.z_bounds() for p in setup.free_parameters), strict=True)
    )
    if THETA_OFFSET.name in setup.free:
        j = setup.free.index(THETA_OFFSET.name)
        upper = upper.at[j].min(90.0 - _largest_measured(curve))
    return lower, upper


def _largest_measured(curve: Curve) -> Array:
    """The largest angle of incidence with a measured point (-inf for none)."""
    measured = (curve.weight > 0).reshape(-1, curve.theta_deg.shape[-1]).any(axis=0)
    return jnp.max(jnp.where(measured, curve.theta_deg, -jnp.inf))


def residual_fn(setup: Setup, clean: Curve, cos: Array) -> Callable[[Array, Any], Array]:
    """The weighted residuals of a checked curve at internal coordinates z."""

    def residuals(z: Array, _: Any) -> Array:
        model_r = _predict_q(setup, q_of_z(setup, z), clean, cos)
        weighted: Array = (setup.model.residual(model_r, clean.R) * clean.weight).reshape(-1)
        return weighted

    return residuals


def bounded_solve(setup: Setup, clean: Curve, cos: Array, z0: Array, m: Array) -> Any:
    """optimistix's least-squares solve of a checked curve of ``m`` points from ``z0``
    within its box, with the curve's damping and step cap (a round resumes where the last
    one stopped)."""
    lower, upper = box(setup, clean)
    options = {
        "damping": clean.damping,
        "step_cap": clean.step_cap,
        "dof": (m - len(setup.free)).astype(cos.dtype),
        "lower_bound": lower.astype(cos.dtype),
        "upper_bound": upper.astype(cos.dtype),
    }
    deferred = getattr(setup.solver, "deferred_start", False)
    return optx.least_squares(
        residual_fn(setup, clean, cos),
        setup.solver,
        z0,
        options=options,
        max_steps=setup.max_steps + 1 if deferred else setup.max_steps,
        throw=False,
    )


def solve_curve(setup: Setup, curve: Curve) -> Solution:
    """Fit one curve from its best scored start (or ``curve.start`` where ``given``)."""
    clean, cos, problem, m = _checked(setup, curve)
    basin_starts, basin_scores, best = _basin_starts(setup, clean, cos)
    z0 = jnp.where(clean.given, clean.start, basin_starts[best])
    residuals = residual_fn(setup, clean, cos)
    sol = bounded_solve(setup, clean, cos, z0, m)
    code = jnp.asarray(len(RESULT_NAMES) - 1)
    for i, name in enumerate(RESULT_NAMES[:-1]):
        code = jnp.where(sol.result == getattr(optx.RESULTS, name), i, code)
    steps = getattr(sol.state, "steps", sol.stats["num_steps"])
    damping = jnp.asarray(getattr(sol.state, "damping", 0.0), cos.dtype)
    summary = _summary(setup, sol.value, _normal_at(setup, sol, clean, cos), clean, cos, m)
    twin_z, twin_delta = _twin(setup, sol.value, summary, clean, cos, residuals)
    return Solution(
        twin_z=twin_z,
        twin_delta=twin_delta,
        **summary,
        num_points=m,
        num_steps=jnp.asarray(steps).astype(jnp.int32),
        code=code,
        problem=problem,
        z=sol.value,
        damping=damping,
        basin=jnp.where(clean.given, -1, best),
        basin_starts=basin_starts,
        basin_scores=basin_scores,
    )


def _twin(
    setup: Setup, z: Array, summary: dict[str, Array], curve: Curve, cos: Array, residuals: Any
) -> tuple[Array, Array]:
    """The model's twin of the solution (internal z) and how much worse it fits, in units
    of sigma**2 (or of the residual variance without absolute sigma): inf without a twin."""
    twin = setup.model.twin
    if twin is None:
        return z, jnp.full((), jnp.inf, z.dtype)
    names = setup.model.names
    values = summary["values"]
    mapped = twin({name: values[i] for i, name in enumerate(names)}, curve.n_i)
    twin_values = jnp.stack([mapped[name] for name in names])
    twin_z = z_of_params(setup, twin_values)
    r = residuals(twin_z, None)
    unit = jnp.where(curve.absolute > 0, 1.0, summary["residual_variance"])
    delta = (jnp.sum(r * r) - summary["sse"]) / unit
    return twin_z, jnp.where(jnp.isfinite(delta), delta, jnp.inf)


def _normal_at(setup: Setup, sol: Any, curve: Curve, cos: Array) -> tuple[Array, Array]:
    """The weighted residuals and ``[[J^T J, J^T r], [r^T J, r^T r]]`` at the solution, in
    covariance coordinates q. The default solver ends holding them in z; where q(z) is
    diagonal with a derivative that cannot vanish (all but ``"sin2"``), ``J_q = J_z dz/dq``
    and no second Jacobian is compiled."""
    z = sol.value
    q = q_of_z(setup, z)
    state = sol.state
    if hasattr(state, "normal") and all(p.transform != "sin2" for p in setup.free_parameters):
        scale = jnp.stack(
            [
                1 / q[j] if p.transform == "log" else jnp.ones((), q.dtype)
                for j, p in enumerate(setup.free_parameters)
            ]
            + [jnp.ones((), q.dtype)]
        )
        return state.residual, state.normal * scale[:, None] * scale[None, :]

    weighted = weighted_q(setup, curve, cos)
    r, packed, _ = residual_and_normal(lambda q, _: (weighted(q), None), q, None)
    return r, packed


def weighted_q(setup: Setup, curve: Curve, cos: Array) -> Callable[[Array], Array]:
    """The weighted residuals of a checked curve at covariance coordinates q (those of
    :func:`residual_fn` at ``z(q)``)."""

    def weighted(q: Array) -> Array:
        r = setup.model.residual(_predict_q(setup, q, curve, cos), curve.R)
        out: Array = (r * curve.weight).reshape(-1)
        return out

    return weighted


def _sse_fn(setup: Setup, curve: Curve, cos: Array) -> Callable[[Array], Array]:
    """The weighted sum of squared residuals of the curve at covariance coordinates q."""
    weighted = weighted_q(setup, curve, cos)
    return lambda q: jnp.sum(weighted(q) ** 2)


def _summary(
    setup: Setup,
    z: Array,
    at: tuple[Array, Array],
    curve: Curve,
    cos: Array,
    m: Array,
    charged: int | None = None,
) -> dict[str, Array]:
    """Covariance, error bars and goodness of fit at ``z``, from the weighted residuals and
    normal matrix there (:func:`_normal_at`) of the checked curve at cosines ``cos``.
    ``charged``: how many of the free parameters this curve's degrees of freedom pay for
    (all; fewer where some are shared by curves: a joint fit, whose error bars are the
    joint problem's, is not checked for a curved valley of the curve's own)."""
    q = q_of_z(setup, z)
    sse_at = _sse_fn(setup, curve, cos)
    f = len(setup.free)
    charged = f if charged is None else charged
    r, packed = at
    normal, gradient, sse = packed[:-1, :-1], packed[:-1, -1], packed[-1, -1]
    dof = m - charged
    residual_variance = jnp.where(dof > 0, sse / jnp.maximum(dof, 1), jnp.nan)
    absolute = curve.absolute > 0
    # A parameter with no first-order effect is undetermined: infinite variance, and the
    # others come from the problem without it.
    diag = diagonal(normal)
    effect = diag > 1e-20 * jnp.max(diag)
    both = effect[:, None] & effect[None, :]
    eye = np.eye(f)
    inverse = jnp.where(both, small_inverse(jnp.where(both, normal, eye)), 0.0)
    inverse = inverse + jnp.diag(jnp.where(effect, 0.0, jnp.inf))
    covariance = inverse * jnp.where(absolute, 1.0, residual_variance)
    covariance = jnp.where(jnp.isinf(inverse), jnp.inf, covariance)
    values_free = jnp.stack(list(_params(setup, q, curve.fixed, floor=False).values()))
    values_free = values_free[np.array([n in setup.free for n in setup.model.names])]
    covariance_q = covariance
    covariance = _square_to_value(setup, values_free, covariance)
    variance = diagonal(covariance)
    singular = jnp.any(jnp.isnan(covariance))
    stderr = jnp.where(singular | ~(variance >= 0), jnp.inf, jnp.sqrt(jnp.abs(variance)))
    correlation = covariance / (stderr[:, None] * stderr[None, :])
    # A parameter with a zero error bar (data fitted exactly, sigma not given) is exactly
    # determined: correlation 1 with itself, 0 with the others, not 0 / 0; and every
    # parameter's correlation with itself is 1, not its rounding.
    exact = (stderr == 0)[:, None] | (stderr == 0)[None, :]
    correlation = jnp.where(exact, eye, correlation)
    correlation = jnp.where((eye > 0) & jnp.isfinite(stderr)[:, None], 1.0, correlation)
    condition = _condition(jnp.where(jnp.isfinite(correlation), correlation, 0.0))
    vague = _vague(setup, values_free, stderr, effect, condition, m, dof, charged)
    vague = vague | _bounded(setup, z, stderr, curve)
    unit = jnp.where(absolute, 1.0, residual_variance)  # of a delta chi2
    diff = jnp.where(
        curve.weight > 0,
        r.reshape(curve.R.shape) / jnp.where(curve.weight > 0, curve.weight, 1.0),
        0.0,
    )
    chi2_dof = jnp.where(absolute & (dof > 0), sse / jnp.maximum(dof, 1), jnp.nan)
    values = _params(setup, q, curve.fixed, floor=False)
    full = _embed(setup, stderr, covariance, correlation)
    upper, pending = _upper_limits(setup, q, normal, gradient, unit, sse, sse_at)
    if charged == f:
        # a k consistent with 0 reports its profile's upper limit, not an error bar
        limited = jnp.any(jnp.isfinite(upper) | pending)
        covariances = (covariance, covariance_q)
        moves = _sigma_moves(setup, q, values_free, covariances, box(setup, curve))
        curved = ~limited & _curved(q, moves, gradient, sse, sse_at, unit)
        vague = vague | (curved.astype(jnp.int32) << VAGUE_CURVED)
    upper_95 = _embed(setup, upper, covariance, correlation)[0]
    upper_pending = _embed(setup, pending.astype(upper.dtype), covariance, correlation)[0] > 0
    return dict(
        values=jnp.stack([values[name] for name in setup.model.names]),
        stderr=full[0],
        covariance=full[1],
        correlation=full[2],
        sse=sse,
        dof=dof,
        chi2_dof=chi2_dof,
        residual_variance=residual_variance,
        rms=jnp.sqrt(jnp.sum(diff**2) / jnp.maximum(m, 1)),
        condition=jnp.where(jnp.isfinite(condition), condition, jnp.inf),
        vague=vague,
        upper_95=upper_95,
        upper_pending=upper_pending,
        runs_z=_runs_z(r.reshape(curve.R.shape), curve.weight > 0),
        nuisance_gain=_nuisance_gains(setup, z, curve, cos),
    )


def _runs_z(residual: Array, used: Array) -> Array:
    """The Wald-Wolfowitz runs statistic of the residuals' signs along each row, as a
    z-score (Wald & Wolfowitz 1940, Ann. Math. Stat. 11, 147). A model that describes the
    data leaves residuals whose signs change at random (z ~ N(0, 1)); one that does not
    leaves long runs of one sign (z << 0), whatever sigma is, so this tests a fit where
    chi-squared cannot (sigma unknown or wrong). 0 where too few points to test."""
    rows = residual.reshape(-1, residual.shape[-1])
    kept = used.reshape(-1, used.shape[-1])
    positive = rows > 0
    index = jnp.where(kept, jnp.arange(rows.shape[-1]), -1)
    previous = jax.lax.cummax(index, axis=1)  # the last used point up to and at j
    previous = jnp.concatenate([jnp.full((rows.shape[0], 1), -1), previous[:, :-1]], axis=1)
    before = jnp.take_along_axis(positive, jnp.maximum(previous, 0), axis=1)
    changes = jnp.sum(kept & (previous >= 0) & (before != positive))
    n_plus = jnp.sum(kept & positive)
    n = jnp.sum(kept)
    n_minus = n - n_plus
    runs = changes + kept.shape[0]  # each row's first used point starts a run
    mean = 2.0 * n_plus * n_minus / jnp.maximum(n, 1) + kept.shape[0]
    variance = (mean - 1) * (mean - 2) / jnp.maximum(n - 1, 1)
    ok = (n >= 10) & (variance > 0)
    return jnp.where(ok, (runs - mean) / jnp.sqrt(jnp.where(ok, variance, 1.0)), 0.0)


def _nuisance_gains(setup: Setup, z: Array, curve: Curve, cos: Array) -> Array:
    """How much a free detector scale and a free angle offset would each lower the weighted
    sum of squares (to first order: Rao's score test), NaN for one already free.

    Adding a column ``a`` to the Jacobian ``J`` at the solution lowers the linearised sum of
    squares by ``(a^T P r)**2 / (a^T P a)``, ``P`` the projection off ``J``'s columns; with
    absolute sigma that gain is chi-squared with one degree of freedom where the model is
    right. A metal's n and k absorb most of a 3 % scale, leaving chi2 unremarkable, while
    the part of the scale they cannot mimic still shows here. Parameters on a bound are held
    (their moves would leave the box), and a column the parameters can mimic exactly (``a^T
    P a`` at rounding level) gains nothing. ``P`` is made by elimination that skips columns
    the earlier ones span (:func:`_eliminated`): the coefficients of a dispersion model all
    move one n at one curve, a singular J whose inverse would be noise."""
    q = q_of_z(setup, z)
    f = q.shape[0]
    base = len(NUISANCE)
    if all(name in setup.free or name not in setup.tested for name in NUISANCE):
        return jnp.full(base, jnp.nan, q.dtype)

    # Without a held or fitted offset the tested one moves the cosines along d cos / d theta
    # = -sin theta a degree: no trigonometry in the passes through the model.
    slope = -jnp.sqrt(jnp.maximum(1.0 - cos * cos, 0.0)) * (np.pi / 180)

    def weighted(y: Array, _: Any) -> tuple[Array, Array]:
        params = _params(setup, y[:f], curve.fixed, floor=True)
        offset = params.pop(THETA_OFFSET.name, None)
        if offset is None:
            seen = cos + y[f] * slope
        else:
            seen = incidence_cos(curve.theta_deg, offset + y[f])
        predicted = _predict(setup, params, curve, seen)
        return (setup.model.residual(predicted, curve.R) * curve.weight).reshape(-1), predicted

    y = jnp.concatenate([q, jnp.zeros(1, q.dtype)])
    r, columns, predicted = residual_and_tangents(weighted, y, None)
    # a relative scale moves the prediction along itself: its column needs the residual's
    # derivative there, not another pass through the model
    _, along = jax.jvp(lambda p: setup.model.residual(p, curve.R), (predicted,), (predicted,))
    scale = (along * curve.weight).reshape(-1)
    packed = gram([*columns[:f], scale, columns[f], r])  # NUISANCE's order: scale, offset
    lower, upper = box(setup, curve)
    held = on_bound(z, lower, upper, np.zeros(f, bool))
    projected = _eliminated(packed, held)  # [a_j^T P a_j, a_j^T P r] for each nuisance a_j
    # the offset's best move, -explained / rest, cannot be positive once a measured angle
    # is at grazing (the box of a free offset): such a gain is none
    held_offset = _params(setup, q, curve.fixed, floor=True).get(THETA_OFFSET.name, 0.0)
    at_grazing = _largest_measured(curve) + held_offset >= 90.0
    gains = []
    for j, name in enumerate(NUISANCE):
        explained, rest = projected[j, -1], projected[j, j]
        testable = rest > 1e-12 * packed[f + j, f + j]
        if name == THETA_OFFSET.name:
            testable = testable & ~(at_grazing & (explained < 0))
        gain = explained**2 / jnp.where(testable, rest, 1.0)
        gain = jnp.where(testable, gain, 0.0)
        gains.append(gain if name in setup.tested and name not in setup.free else gain * jnp.nan)
    return jnp.stack(gains)


#: A column whose part off the earlier columns is below this fraction of its length squared
#: lies in their span (to rounding), and adds nothing to the projection.
SPANNED = 1e-10


def _eliminated(packed: Array, held: Array) -> Array:
    """The Gram matrix of the last columns of ``packed`` (the normal matrix of ``[J, A]``
    with ``J``'s ``f = len(held)`` columns first) projected off ``J``'s span: Gauss
    elimination of the first ``f`` pivots, skipping a held column and one the earlier
    ones span, so a rank-deficient ``J`` projects as its span does."""
    m = packed
    for i in range(held.shape[0]):
        pivot = m[i, i]
        usable = (pivot > SPANNED * packed[i, i]) & (packed[i, i] > 0) & ~held[i]
        factor = jnp.where(usable, m[:, i] / jnp.where(usable, pivot, 1.0), 0.0)
        m = m - factor[:, None] * m[i][None, :]
    f = held.shape[0]
    return m[f:, f:]


#: Delta chi2 of a one-sided 95 % upper limit (the 90 % two-sided quantile of chi2 with one
#: degree of freedom), and the delta chi2 within which a bound is consistent with the data.
UPPER_DELTA = 2.7055
CONSISTENT_DELTA = 4.0


def _upper_limits(
    setup: Setup,
    q: Array,
    normal: Array,
    gradient: Array,
    unit: Array,
    sse: Array,
    sse_at: Callable[[Array], Array],
) -> tuple[Array, Array]:
    """For each one-sided parameter (``k >= 0``) consistent with 0, the 95 % upper limit from
    its profile likelihood, else NaN; and where that parabola failed its check (pending).

    In ``kappa = k**2`` the reflectance is regular, so chi2 profiled over the other
    parameters is close to the parabola ``chi2_u + (kappa - kappa_hat)**2 / s**2``, whose
    vertex ``kappa_hat`` (the Newton step from the solution, which may lie below 0) and
    width ``s**2 = unit (J^T J)^-1`` come from the solution. With ``kappa_b = max(kappa_hat,
    0)`` the best allowed value, the limit is where chi2 rises UPPER_DELTA above chi2 at
    ``kappa_b``: ``kappa_u = kappa_hat + sqrt(UPPER_DELTA s**2 + (kappa_b - kappa_hat)**2)``.
    k is consistent with 0 where fixing it there raises chi2 by less than CONSISTENT_DELTA.

    Past a critical angle R is not regular in ``k**2`` (total internal reflection falls
    linearly in k), and the parabola can be far too narrow. So chi2 itself is evaluated at
    ``kappa = 0`` and at ``kappa_u``, on the parabola's line of the other parameters and
    with them held; where it disagrees with the parabola's prediction the limit is NaN and
    pending: the batch driver computes the exact profile there (:mod:`._profile`).
    """
    limits, pending = [], []
    inverse = small_inverse(normal)
    newton = q - inverse @ gradient
    nan = jnp.full((), jnp.nan, q.dtype)
    for j, one_sided in enumerate(setup.one_sided):
        if not one_sided:
            limits.append(nan)
            pending.append(jnp.zeros((), bool))
            continue
        var = inverse[j, j] * unit
        hat = newton[j]
        best = jnp.maximum(hat, 0.0)
        usable = (var > 0) & jnp.isfinite(var)
        width = jnp.where(usable, var, 1.0)
        at_zero = (hat * hat - (best - hat) ** 2) / width
        kappa_u = hat + jnp.sqrt(UPPER_DELTA * width + (best - hat) ** 2)
        # chi2's rise from the solution to kappa = 0 and to kappa_u on the parabola's line of
        # the other parameters, and with them held (which the normal matrix predicts too):
        # where the Jacobian in kappa is that of a kink, the line's moves of the others can
        # rise by as much as predicted while kappa itself does nothing
        line = inverse[:, j] / jnp.where(usable, inverse[j, j], 1.0)
        parabola = ((q[j] - hat) ** 2 - (best - hat) ** 2) / width
        step = jnp.zeros_like(q).at[j].set(1.0)
        points = jnp.stack(
            [
                q - line * q[j],
                q + line * (kappa_u - q[j]),
                q - step * q[j],
                q + step * (kappa_u - q[j]),
            ]
        )
        rises = (jax.vmap(sse_at)(points) - sse) / unit  # one evaluation compiled
        held = jnp.stack([-q[j], kappa_u - q[j]])
        held_rise = (2 * held * gradient[j] + held * held * normal[j, j]) / unit
        consistent = at_zero < CONSISTENT_DELTA
        agrees = (
            (consistent == (rises[0] < CONSISTENT_DELTA))
            & (~consistent | _close(rises[1], UPPER_DELTA - parabola))
            & (~consistent | (_close(rises[2], held_rise[0]) & _close(rises[3], held_rise[1])))
        )
        agrees = agrees | ~usable  # no parabola to check
        limit = jnp.sqrt(jnp.maximum(kappa_u, 0.0))
        limits.append(jnp.where(usable & consistent & agrees, limit, nan))
        pending.append(~agrees)
    return jnp.stack(limits), jnp.stack(pending)


def _sigma_moves(
    setup: Setup,
    q: Array,
    values: Array,
    covariances: tuple[Array, Array],
    z_box: tuple[Array, Array],
) -> tuple[Array, Array]:
    """Both ends of each free parameter's error bar, the others moved with it as the
    covariance says (its column over the error bar), in covariance coordinates q: shape
    ``(2 * free, free)``; and which ends are usable (a finite error bar resolved above
    rounding, inside the domain and the solver's box).

    An end is taken as reported, from the values' covariance, where it keeps every
    ``"square"`` parameter at or above 0 (the error bar a user reads); else from the
    covariance in q, whose ``k**2`` error bar is what a ``k`` near 0 reports
    (:func:`_square_to_value`)."""
    square = setup.square
    ends, usable = [], []
    for centre, covariance in zip((values, q), covariances, strict=True):
        variance = diagonal(covariance)
        ok = (variance > 0) & jnp.isfinite(variance) & jnp.all(jnp.isfinite(covariance), 0)
        # error bars within a millionth of their values are resolved by rounding only
        ok = ok & (jnp.sqrt(jnp.where(ok, variance, 0.0)) > 1e-6 * jnp.abs(centre))
        columns = jnp.where(ok, covariance / jnp.sqrt(jnp.where(ok, variance, 1.0)), 0.0)
        ends.append(centre[None, :] + jnp.concatenate([columns.T, -columns.T]))
        usable.append(jnp.concatenate([ok, ok]))
    reported, in_q = ends
    as_read = jnp.all(~square | (reported >= 0), axis=1, keepdims=True)
    points = jnp.where(as_read, jnp.where(square, reported * reported, reported), in_q)
    inside = jnp.where(as_read[:, 0], usable[0], usable[1])
    for j, p in enumerate(setup.free_parameters):
        value = points[:, j]
        if p.transform == "square":  # q is k**2, which may not go below 0
            inside = inside & (value >= 0)
            value = jnp.sqrt(jnp.maximum(value, 0.0))
        z = p.to_z(value)
        inside = inside & (value >= p.lower) & (value <= p.upper) & jnp.isfinite(z)
        inside = inside & (z >= z_box[0][j]) & (z <= z_box[1][j])
    return points, inside


def _curved(
    q: Array,
    moves: tuple[Array, Array],
    gradient: Array,
    sse: Array,
    sse_at: Callable[[Array], Array],
    unit: Array,
) -> Array:
    """Whether chi-squared at the ends of the error bars (:func:`_sigma_moves`) rises by
    other than 1 (beyond QUADRATIC_FACTOR), once the gradient's linear part is taken off (a
    solution on a bound, k = 0, is no minimum in that direction). Error bars claim that
    rise; where chi-squared is not quadratic over them (a valley that bends, as the
    few-angle or one-polarisation data of a metal give) they misstate where the data
    leave the parameters."""
    points, usable = moves
    linear = 2 * (points - q[None, :]) @ gradient
    rise = (jax.vmap(sse_at)(points) - sse - linear) / unit  # one evaluation compiled
    outside = ~((rise >= 1 / QUADRATIC_FACTOR) & (rise <= QUADRATIC_FACTOR))
    bent: Array = jnp.any(usable & outside)
    return bent


def _close(actual: Array, predicted: Array) -> Array:
    """A delta chi2 near its prediction: within half a unit and a quarter of itself (the
    parabola's curvature from the other parameters' nonlinearity stays well inside)."""
    return jnp.abs(actual - predicted) <= 0.5 + 0.25 * jnp.abs(predicted)


def _square_to_value(setup: Setup, values: Array, covariance: Array) -> Array:
    """A covariance in ``k**2`` to one in ``k``, for each ``"square"`` parameter.

    The standard error of k is the change of k for a one-sigma rise of ``kappa = k**2``,
    ``sqrt(k**2 + sigma_kappa) - k``: the delta method's ``sigma_kappa / (2k)`` for a well
    absorbing medium and ``sqrt(sigma_kappa)`` at ``k = 0``, where any error bar linear in k
    would be infinite or zero. Correlations are unchanged.
    """
    factors = []
    for j, square in enumerate(setup.square):
        if not square:
            factors.append(jnp.ones((), covariance.dtype))
            continue
        var = covariance[j, j]
        usable = (var > 0) & jnp.isfinite(var)
        sigma = jnp.sqrt(jnp.where(usable, var, 1.0))
        k = values[j]
        # a variance that is inf, NaN or below 0 (an inverse that rounding broke) stays as
        # it is, so that its error bar is none (inf), never the 0 a zeroed factor would give
        otherwise = jnp.where(var == 0, 0.0, 1.0)
        factors.append(jnp.where(usable, 1 / (jnp.sqrt(k * k + sigma) + k), otherwise))
    scale = jnp.stack(factors)
    return covariance * scale[:, None] * scale[None, :]


def _condition(a: Array) -> Array:
    """Condition number of a small symmetric matrix (inf when singular): the 2-norm's in
    closed form for p <= 2, the 1-norm's above (within a factor p of it, without an
    eigenvalue solver to compile)."""
    p = a.shape[0]
    if p == 1:
        return jnp.where(a[0, 0] != 0, 1.0, jnp.inf)
    if p == 2:  # eigenvalues mid +- radius
        mid = 0.5 * (a[0, 0] + a[1, 1])
        radius = jnp.hypot(0.5 * (a[0, 0] - a[1, 1]), a[0, 1])
        big, small = jnp.abs(mid) + radius, jnp.abs(jnp.abs(mid) - radius)
        return jnp.where(small > 0, big / jnp.where(small > 0, small, 1), jnp.inf)
    norm = jnp.max(jnp.sum(jnp.abs(a), axis=0)) * jnp.max(
        jnp.sum(jnp.abs(small_inverse(a)), axis=0)
    )
    return jnp.where(jnp.isfinite(norm), norm, jnp.inf)


def _vague(
    setup: Setup,
    values: Array,
    stderr: Array,
    effect: Array,
    condition: Array,
    m: Array,
    dof: Array,
    charged: int,
) -> Array:
    """The VAGUE bits of a fit. An error bar larger than its value counts for parameters
    whose domain starts at 0 (an index, F0, a scale); not for ``k``, which near 0 gets an
    upper limit instead, nor for an offset around 0. An infinite error bar of a parameter
    that has an effect (``effect``) comes of an inverse that collinear columns made singular
    or rounding made negative: parameters that trade off, not one without effect."""
    positive = np.array(
        [p.transform in ("log", "sin2") and p.lower >= 0 for p in setup.free_parameters]
    )
    bits = [
        (condition > CONDITION_LIMIT) | jnp.any(jnp.isinf(stderr) & effect),
        jnp.any(positive & (stderr > jnp.abs(values)) & (values != 0)),
        m < POINTS_PER_PARAMETER * charged,
        jnp.any(~effect),
        dof <= 0,
    ]
    return sum((b.astype(jnp.int32) << i for i, b in enumerate(bits)), jnp.int32(0))


def _bounded(setup: Setup, z: Array, stderr: Array, curve: Curve) -> Array:
    """The VAGUE bits of a fit that its bounds limit. An error bar wider than the box says
    the data do not confine the parameter at all; a parameter on a bound of its box sits
    where the data pull it past, so its curvature error bar describes no minimum (``k`` at
    0 is the exception: its upper limit reports that)."""
    width = np.array([p.upper - p.lower for p in setup.free_parameters])
    wide = jnp.any(jnp.isfinite(stderr) & (stderr > width))
    resting = jnp.any(on_bound(z, *box(setup, curve), setup.one_sided))
    return (wide.astype(jnp.int32) << VAGUE_WIDE) | (resting.astype(jnp.int32) << VAGUE_BOUND)


def on_bound(z: Array, lower: Array, upper: Array, one_sided: np.ndarray) -> Array:
    """Which internal coordinates rest on a bound of their box, but a one-sided one at 0
    (``k = 0``, whose upper limit reports it)."""
    at: Array = ((z <= lower) & ~one_sided) | (z >= upper)
    return at


def _embed(
    setup: Setup, stderr: Array, covariance: Array, correlation: Array
) -> tuple[Array, Array, Array]:
    """Free-parameter summaries placed among all the model's parameters (NaN where fixed),
    by stacking: a scatter would be a kernel of its own."""
    names = setup.model.names
    where = [setup.free.index(name) if name in setup.free else -1 for name in names]
    nan = jnp.full((), jnp.nan, stderr.dtype)

    def vector(v: Array) -> Array:
        return jnp.stack([v[j] if j >= 0 else nan for j in where])

    def matrix(a: Array) -> Array:
        return jnp.stack(
            [vector(a[j]) if j >= 0 else jnp.full(len(names), jnp.nan, a.dtype) for j in where]
        )

    return vector(stderr), matrix(covariance), matrix(correlation)
