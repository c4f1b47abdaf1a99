"""The fitting engine's entry points: :func:`fit` for any model, its three named forms, and
the pure :func:`solve` for use inside ``jax.jit``, ``jax.vmap`` and ``jax.grad``."""

from __future__ import annotations

import contextlib
import functools
import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import scipy.special

from . import _batch, _profile, _shared
from ._model import CONDUCTOR, DIELECTRIC, NUISANCE, SCHLICK, Model, with_nuisance
from ._one import PROBLEMS, RESULT_NAMES, VAGUE, Curve, Setup, Solution, solve_curve, z_of_params
from ._result import AMBIGUOUS_DELTA, MISFIT_P, FitResult
from ._solver import SmallLevenbergMarquardt

__all__ = ["fit", "fit_f0", "fit_ior", "fit_nk", "solve"]

POLARIZATIONS = ("unpolarized", "s", "p", "sp")
DEFAULT_SOLVER = SmallLevenbergMarquardt(rtol=1e-10, atol=1e-10, deferred_start=True)


# --- the model and what is fitted -----------------------------------------------------------
@functools.lru_cache(maxsize=64)
def _effective(
    model: Model, bounds: tuple[tuple[str, float, float], ...], scale: bool, offset: bool
) -> Model:
    """``model`` with a user's bounds and the nuisance parameters asked for (cached, so that
    the same request reuses its compiled fit)."""
    full = with_nuisance(model, scale=scale, theta_offset=offset)
    parameters = list(full.parameters)
    for name, lower, upper in bounds:
        i = full.names.index(name)
        parameters[i] = parameters[i].bounded(lower, upper)
    return full.with_parameters(parameters)


#: Setups by request, the solver by identity (hashing an optimistix solver, a pytree of
#: its options, at every fit costs more than the rest of this lookup), each entry holding
#: its solver so that the identity cannot be reused while cached.
_SETUPS: dict[tuple[Any, ...], Setup] = {}


def _setup(
    model: Model,
    free: tuple[str, ...],
    polarization: str,
    solver: Any,
    max_steps: int,
    tested: tuple[str, ...] = NUISANCE,
) -> Setup:
    key = (model, free, polarization, id(solver), max_steps, tested)
    setup = _SETUPS.get(key)
    if setup is None or setup.solver is not solver:
        if len(_SETUPS) >= 64:
            _SETUPS.pop(next(iter(_SETUPS)))
        setup = _SETUPS[key] = Setup(
            model=model,
            free=free,
            polarization=polarization,
            solver=solver,
            max_steps=max_steps,
            tested=tested,
        )
    return setup


def _holding(setup: Setup, shared: tuple[str, ...], name: str) -> Setup:
    """``setup`` with ``name`` and the shared parameters held (an exact profile's fits)."""
    free = tuple(f for f in setup.free if f != name and f not in shared)
    return _setup(setup.model, free, setup.polarization, setup.solver, setup.max_steps)


def _model_for(
    model: Model, bounds: Mapping[str, Any] | None, free_scale: bool, free_theta_offset: bool
) -> Model:
    items = []
    nuisance = {"scale": free_scale, "theta_offset_deg": free_theta_offset}
    for name, pair in _mapping(bounds, "bounds", "{name: (lower, upper)}").items():
        if nuisance.get(name) is False:
            option = "free_scale" if name == "scale" else "free_theta_offset"
            raise ValueError(f"bounds[{name!r}]: {name} is fitted only with {option}=True")
        if name not in model.names and name not in nuisance:
            raise ValueError(
                f"bounds: model {model.name!r} has no parameter {name!r}; it has {model.names}"
            )
        try:
            lower, upper = (float(x) for x in pair)
        except (TypeError, ValueError):
            raise ValueError(f"bounds[{name!r}]: give (lower, upper), got {pair!r}") from None
        if not lower < upper:
            raise ValueError(f"bounds[{name!r}]: lower {lower:g} must be below upper {upper:g}")
        items.append((name, lower, upper))
    return _effective(model, tuple(items), bool(free_scale), bool(free_theta_offset))


def _free(model: Model, fixed: Mapping[str, Any]) -> tuple[str, ...]:
    for name in fixed:
        if name not in model.names:
            raise ValueError(
                f"fixed: model {model.name!r} has no parameter {name!r}; it has {model.names}"
            )
    free = tuple(p.name for p in model.parameters if p.name not in fixed and p.default is None)
    if not free:
        raise ValueError(f"every parameter of {model.name!r} is fixed: nothing to fit")
    return free


def _setup_for(
    model: Model,
    fixed: Mapping[str, Any],
    bounds: Mapping[str, Any] | None,
    free_scale: bool,
    free_theta_offset: bool,
    polarization: str,
    solver: Any,
    max_steps: int,
) -> Setup:
    """What a fit of ``model`` with these options is compiled for (one per request)."""
    if not isinstance(model, Model):
        raise TypeError(
            f"model: expected an ff.Model (ff.SCHLICK, ff.DIELECTRIC, ff.CONDUCTOR or "
            f"ff.Model.from_function), got {model!r}"
        )
    effective = _model_for(model, bounds, free_scale, free_theta_offset)
    free = _free(effective, fixed)
    return _setup(effective, free, polarization, solver or DEFAULT_SOLVER, int(max_steps))


# --- the data -------------------------------------------------------------------------------
def _arrays(
    theta_deg: Any, R: Any, sigma: Any, polarization: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, ...]]:
    """theta (batch, m), R and weights (batch + curve), and the batch shape."""
    if polarization not in POLARIZATIONS:
        raise ValueError(
            f"polarization must be one of {', '.join(map(repr, POLARIZATIONS))}, "
            f"got {polarization!r}"
        )
    theta, r = _real(theta_deg, "theta_deg"), _real(R, "R")
    curve_ndim = 2 if polarization == "sp" else 1
    if theta.ndim < 1 or theta.shape[-1] == 0 or r.size == 0 or r.ndim < 1:
        raise ValueError("theta_deg and R: expected at least one angle and one curve")
    if polarization == "sp" and (r.ndim < 2 or r.shape[-2] != 2):
        raise ValueError(
            "R: for polarization='sp' give shape (..., 2, angles) with R[..., 0, :] = R_s and "
            f"R[..., 1, :] = R_p, got shape {r.shape}"
        )
    if theta.ndim == 1 and r.ndim == curve_ndim and r.shape[-1] == theta.shape[0]:
        return theta, r, _weight(sigma, r), ()  # one curve: nothing to broadcast
    try:
        batch = np.broadcast_shapes(r.shape[: r.ndim - curve_ndim], theta.shape[:-1])
        curve = r.shape[r.ndim - curve_ndim :]
        theta = np.broadcast_to(theta, (*batch, theta.shape[-1]))
        r = np.broadcast_to(r, (*batch, *curve))
        if theta.shape[-1] != curve[-1]:
            raise ValueError
    except ValueError:
        raise ValueError(
            f"theta_deg (shape {np.shape(theta_deg)}) and R (shape {np.shape(R)}) do not match"
        ) from None
    return theta, r, _weight(sigma, r), batch


def _mapping(value: Any, name: str, form: str = "{name: value}") -> dict[str, Any]:
    """``value`` (None or a mapping) as a dict, refused in one line otherwise."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise TypeError(f"{name}: expected {form}, got {value!r:.60}")
    return dict(value)


def _real(value: Any, name: str) -> np.ndarray:
    """``value`` as float64, refused in one line where it is not real numbers (a complex
    amplitude would lose its imaginary part silently)."""
    if isinstance(value, jax.core.Tracer):
        raise TypeError(f"{name}: traced by JAX; inside jax.jit, vmap or grad fit with ff.solve")
    if value is None:  # np.asarray(None, float) is a NaN that would pass as a curve
        raise ValueError(f"{name}: expected numbers, got None")
    if np.iscomplexobj(value):
        raise ValueError(f"{name}: complex values; give real numbers (R is |r|**2)")
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected numbers, got {value!r:.60}") from None


def _weight(sigma: Any, r: np.ndarray) -> np.ndarray:
    """``1 / sigma`` in the shape of ``r`` (ones without sigma)."""
    if sigma is None:
        return np.ones(r.shape)
    s = _real(sigma, "sigma")
    if s.ndim == 0:  # one number: checked and divided as one
        if not s > 0:
            raise ValueError("sigma: every value must be > 0 (inf drops a point)")
        return np.full(r.shape, 1 / s)
    if not np.all(s > 0):
        raise ValueError("sigma: every value must be > 0 (inf drops a point)")
    try:
        return np.broadcast_to(1 / s, r.shape)
    except ValueError:
        raise ValueError(f"sigma: shape {s.shape} does not match R, shape {r.shape}") from None


def _per_curve(value: Any, batch: tuple[int, ...], name: str) -> np.ndarray:
    """``value`` as one float64 a curve, flat (shape ``(curves,)``)."""
    array = _real(value, name)
    if array.size == 1:
        return np.full(math.prod(batch), array.reshape(()))
    try:
        return np.broadcast_to(array, batch).reshape(-1).copy()
    except ValueError:
        raise ValueError(
            f"{name}: shape {np.shape(value)} does not match the batch, shape {batch}"
        ) from None


def _curves(
    setup: Setup,
    theta: np.ndarray,
    r: np.ndarray,
    weight: np.ndarray,
    batch: tuple[int, ...],
    n_i: Any,
    absolute: Any,
    fixed: Mapping[str, Any],
    start: Mapping[str, Any] | None,
    wavelength_nm: Any = None,
) -> Curve:
    """The flat numpy :class:`Curve` batch of a fit's inputs."""
    model = setup.model
    flat = math.prod(batch)
    n_i_ = _per_curve(n_i, batch, "n_i")
    if not _every(np.isfinite(n_i_) & (n_i_ > 0)):
        raise ValueError("n_i: the incident index must be a finite number > 0")
    if model.spectral and wavelength_nm is None:
        raise ValueError(f"wavelength_nm: the spectral model {model.name!r} needs one per curve")
    wavelength = _per_curve(
        np.nan if wavelength_nm is None else wavelength_nm, batch, "wavelength_nm"
    )
    if model.spectral and not _every(np.isfinite(wavelength) & (wavelength > 0)):
        raise ValueError("wavelength_nm: every wavelength must be a finite number > 0")
    values = np.zeros((flat, len(model.names)))
    for i, p in enumerate(model.parameters):
        if p.name in fixed:
            v = values[:, i] = _per_curve(fixed[p.name], batch, f"fixed[{p.name!r}]")
            if not _every(p.contains(v)):
                raise ValueError(f"fixed[{p.name!r}]: must lie in {p.domain}")
        elif p.default is not None:
            values[:, i] = p.default
    given = np.zeros(flat, bool)
    z = np.zeros((flat, len(setup.free)))
    if start:
        missing = [name for name in setup.free if name not in start]
        unknown = [name for name in start if name not in model.names]
        if unknown or missing:
            raise ValueError(
                f"start: give a value for each fitted parameter {setup.free}, got {tuple(start)}"
            )
        full = values.copy()
        for i, p in enumerate(model.parameters):
            if p.name in start:
                v = full[:, i] = _per_curve(start[p.name], batch, f"start[{p.name!r}]")
                if not _every(p.contains(v)):
                    raise ValueError(f"start[{p.name!r}]: must lie in {p.domain}")
        with jax.enable_x64(True):
            z = np.asarray(z_of_params(setup, jnp.asarray(full)))
        given[:] = True
    m = theta.shape[-1]
    return Curve(
        theta_deg=theta.reshape(flat, m),
        R=r.reshape(flat, *r.shape[len(batch) :]),
        weight=weight.reshape(flat, *r.shape[len(batch) :]),
        n_i=n_i_,
        wavelength_nm=wavelength,
        absolute=_per_curve(absolute, batch, "absolute_sigma").astype(bool),
        fixed=values,
        start=z,
        given=given,
        damping=np.zeros(flat),
        step_cap=np.full(flat, float(setup.max_steps)),
    )


@contextlib.contextmanager
def _model_traced(model: Model) -> Iterator[None]:
    """A model's reflectance is traced by JAX: numpy calls or Python branches on its
    arguments fail there, with JAX's many-line error; say it in one line."""
    try:
        yield
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError) as error:
        first = str(error).splitlines()[0]
        raise TypeError(
            f"model {model.name!r}: its reflectance must be a JAX function of its arguments "
            f"(jax.numpy, no numpy or Python branches on them): {first}"
        ) from None


@functools.lru_cache(maxsize=64)
def _check_output(setup: Setup, m: int) -> None:
    """The model's reflectance at ``m`` angles has the shape a fit compares with the data
    (or one that broadcasts to it) and is real: checked once per model and length, as a
    wrong one fails deep inside the solver."""
    model = setup.model
    number = jax.ShapeDtypeStruct((), np.float64)  # type: ignore[no-untyped-call]
    params = {name: number for name in model.names if name not in NUISANCE}
    cos = jax.ShapeDtypeStruct((m,), np.float64)  # type: ignore[no-untyped-call]
    arguments = [cos, params, number]

    def reflectance(cos: Any, params: Any, n_i: Any, *wavelength: Any) -> Any:
        return model.reflectance(cos, params, n_i, setup.polarization, *wavelength)

    out = jax.eval_shape(reflectance, *arguments, *([number] if model.spectral else []))
    expected = (2, m) if setup.polarization == "sp" else (m,)
    shape, dtype = getattr(out, "shape", None), getattr(out, "dtype", None)
    try:
        fits = shape is not None and np.broadcast_shapes(shape, expected) == expected
    except ValueError:
        fits = False
    if not fits or not np.issubdtype(dtype, np.floating):
        raise ValueError(
            f"model {model.name!r}: its reflectance at {m} angles ({setup.polarization}) has "
            f"shape {shape} and dtype {dtype}; a fit needs shape {expected} of real numbers "
            "(|r|**2, not r)"
        )


def _every(mask: np.ndarray) -> bool:
    """``mask.all()``, without numpy's reduction machinery for one curve's value."""
    return bool(mask[0]) if mask.size == 1 else bool(mask.all())


# --- fits -----------------------------------------------------------------------------------
def fit(
    model: Model,
    theta_deg: Any,
    R: Any,
    *,
    sigma: Any = None,
    n_i: Any = 1.0,
    polarization: str = "unpolarized",
    fixed: Mapping[str, Any] | None = None,
    bounds: Mapping[str, Any] | None = None,
    start: Mapping[str, Any] | None = None,
    free_scale: bool = False,
    free_theta_offset: bool = False,
    shared: Sequence[str] = (),
    groups: Any = None,
    wavelength_nm: Any = None,
    max_steps: int = 256,
    absolute_sigma: Any = None,
    solver: Any = None,
) -> FitResult:
    """Fit ``model`` to reflectance over angle: one curve, or a batch along leading axes.

    Parameters
    ----------
    model
        A :class:`Model`: ``ff.SCHLICK``, ``ff.DIELECTRIC``, ``ff.CONDUCTOR`` or one's own
        (:meth:`Model.from_function`).
    theta_deg
        Angles of incidence in degrees, shape ``(..., angles)``.
    R
        Measured reflectance, shape ``(..., angles)``; with ``polarization="sp"``,
        ``(..., 2, angles)`` holding R_s then R_p, fitted jointly.
    sigma
        Standard deviation of each point (broadcast like ``R``); ``inf`` drops a point.
        Given, the residuals are weighted by ``1/sigma``, the covariance is absolute and
        chi-squared is tested; absent, the covariance is scaled by the residual variance.
    n_i
        Index of the incident medium (a number, or one per curve).
    fixed
        ``{name: value}``: parameters held (a number, or one per curve), reported with no
        error bar.
    bounds
        ``{name: (lower, upper)}``: a narrower domain than the model's.
    start
        ``{name: value}`` for every fitted parameter: start there instead of the scored
        grid (other basins are still searched where the data are ambiguous).
    free_scale, free_theta_offset
        Also fit ``scale`` (the measured R is ``scale * R``: a detector normalisation)
        and ``theta_offset_deg`` (the model is evaluated at ``theta_deg + offset``: a
        goniometer zero), reported like any parameter.
    shared
        Names of fitted parameters that take one value for all curves of a group (a global
        fit: ``("scale",)`` for one detector normalisation over every wavelength), solved
        jointly with each curve's own parameters; their error bars and every curve's include
        the uncertainty of the shared values. A string is one name.
    groups
        With ``shared``: a label per curve (batch shape); curves of one label share. Default:
        the whole batch is one group.
    wavelength_nm
        Each curve's wavelength (batch shape), which a spectral model (``model.spectral``)
        is evaluated at.
    max_steps
        Solver step limit; a curve that reaches it is reported, not raised.
    absolute_sigma
        Whether ``sigma`` holds absolute standard deviations (default: True when given);
        a bool or one per curve.
    solver
        Any optimistix least-squares solver; default :class:`SmallLevenbergMarquardt`.

    Returns
    -------
    FitResult
        Batch shape that of ``R`` without its curve axes. A curve with bad data (NaN,
        angles outside [0, 90], too few points) is reported in its own ``message`` and never
        fails the batch; a single curve with bad data raises ``ValueError``.

    Notes
    -----
    Computed in float64 whatever the caller's JAX settings, which are left unchanged.
    """
    fixed = _mapping(fixed, "fixed")
    if groups is not None and not shared:
        raise ValueError("groups: labels curves for shared=; give shared=(names...) too")
    setup = _setup_for(
        model, fixed, bounds, free_scale, free_theta_offset, polarization, solver, max_steps
    )
    theta, r, weight, batch = _arrays(theta_deg, R, sigma, polarization)
    absolute = (sigma is not None) if absolute_sigma is None else absolute_sigma
    if int(max_steps) < 1:
        raise ValueError(f"max_steps: must be at least 1, got {max_steps}")
    start = _mapping(start, "start")
    curves = _curves(setup, theta, r, weight, batch, n_i, absolute, fixed, start, wavelength_nm)
    shared = (shared,) if isinstance(shared, str) else tuple(shared)  # "scale": one name
    with jax.enable_x64(True), _model_traced(setup.model):
        _check_output(setup, theta.shape[-1])
        if shared:
            plan, group = _shared_plan(setup, shared, groups, batch, fixed)
            best, pool, owner, best_row = _search_shared(plan, curves, group)
            setup = plan.full  # alternatives may differ in shared values too
        else:
            best, pool, owner, best_row, p, misfit = _searched(setup, curves)
        holding = functools.partial(_holding, setup, shared)
        limited = _profile.resolve(setup, curves, best, holding, (plan, group) if shared else None)
        best, pool = limited, (limited if pool is best else pool)
    if batch == () and best.problem[0] != 0:
        raise ValueError(f"cannot fit: {PROBLEMS[int(best.problem[0])]}")
    group_misfit = np.full(best.sse.shape, "", dtype=object)
    if shared:
        p = p_value(best)
        group_misfit = _joint_misfit(best, group, len(plan.shared))
        misfit = _misfit(best, p) | (group_misfit != "")
    return _result(
        setup, tuple(fixed), best, pool, owner, best_row, batch, shared, p, misfit, group_misfit
    )


def p_value(solution: Solution) -> np.ndarray:
    """The probability of a chi2 above the fit's, with ``dof`` degrees of freedom (NaN
    without absolute sigma)."""
    dof = np.maximum(solution.dof, 1)
    chi2 = np.where(np.isnan(solution.chi2_dof), np.nan, solution.sse)
    return np.where(solution.dof > 0, scipy.special.gammaincc(dof / 2, chi2 / 2), np.nan)


def _joint_misfit(solution: Solution, group: np.ndarray, shared: int) -> np.ndarray:
    """Per curve, the evidence that its group misfits as a whole ("" where it does not):
    chi2 over every point of the group, whose degrees of freedom pay for the shared
    parameters once. A small systematic error (a detector's scale of 0.995) can pass each
    curve's test and fail the group's by far."""
    fitted = solution.problem == 0
    count = int(group.max()) + 1 if group.size else 0
    total = functools.partial(np.bincount, group, minlength=count)
    sse = total(weights=np.where(fitted, solution.sse, 0.0))
    dof = total(weights=np.where(fitted, solution.dof, 0)) - shared
    tested = total(weights=fitted & np.isnan(solution.chi2_dof)) == 0  # sigma throughout
    curves = total(weights=fitted)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = scipy.special.gammaincc(np.maximum(dof, 1) / 2, sse / 2)
    failed = tested & (dof > 0) & (curves > 1) & (p < MISFIT_P)
    words = [
        f"the joint chi2/dof = {sse[g] / dof[g]:.3g} of its {int(curves[g])} curves "
        f"(p = {p[g]:.2g})"
        if failed[g]
        else ""
        for g in range(count)
    ]
    evidence: np.ndarray = np.array(words, dtype=object)[group] if count else np.array([], object)
    return np.where(fitted, evidence, "")


def _misfit(solution: Solution, p: np.ndarray) -> np.ndarray:
    """chi-squared improbably large, residual signs in improbably long runs (a test that
    needs no sigma), or a free scale or angle offset improbably good: each at MISFIT_P."""
    runs_p = scipy.special.ndtr(solution.runs_z)
    nuisance = _nuisance_misfit(solution)
    misfit: np.ndarray = (p < MISFIT_P) | (runs_p < MISFIT_P) | nuisance  # NaN compares False
    return misfit


#: chi2(1)'s value with tail MISFIT_P: the F(1, d) test's critical value exceeds it at any d.
CHI2_1_CRITICAL = float(scipy.special.chdtri(1, MISFIT_P))


def _nuisance_misfit(solution: Solution) -> np.ndarray:
    """Per curve, whether a score test has p < MISFIT_P. The p-values are computed only
    where a statistic exceeds the least critical value: most fits of a batch, and a clean
    single fit, are decided by this comparison alone."""
    gain = np.asarray(solution.nuisance_gain, float)
    sse = np.asarray(solution.sse, float)[..., None]
    dof = np.asarray(solution.dof, float)[..., None]
    # NaN (untested) compares False and warns of nothing
    possible = (gain > CHI2_1_CRITICAL) | (gain * (dof - 1) > CHI2_1_CRITICAL * (sse - gain))
    if not possible.any():
        return np.zeros(gain.shape[:-1], bool)
    flags: np.ndarray = np.any(nuisance_p(solution) < MISFIT_P, axis=-1)
    return flags


#: An rms residual below this (in R) is a fit exact to rounding, not a measurement's noise.
EXACT_RMS = 1e-9


def nuisance_p(solution: Solution) -> np.ndarray:
    """Per curve, the p-values (last axis: NUISANCE's order) of the score tests that a free
    detector scale and a free angle offset would not fit better (``_one._nuisance_gains``):
    chi-squared with one degree of freedom with absolute sigma, else the F test of the gain
    against the rest of the sum of squares. NaN where not tested (already free, too few
    points)."""
    gain = np.asarray(solution.nuisance_gain, float)
    sse = np.asarray(solution.sse, float)[..., None]
    dof = np.asarray(solution.dof, float)[..., None]
    absolute = ~np.isnan(np.asarray(solution.chi2_dof, float))[..., None]
    # without sigma, residuals at rounding level (exact data) are not noise to test against
    resolved = np.asarray(solution.rms, float)[..., None] > EXACT_RMS
    tested = np.isfinite(gain)
    chi2 = np.broadcast_to(absolute, gain.shape) & tested
    f = ~absolute & (dof >= 2) & resolved & tested
    p = np.full(gain.shape, np.nan)
    p[chi2] = scipy.special.erfc(np.sqrt(np.maximum(gain[chi2], 0.0) / 2))  # chi2(1)'s tail
    d = np.broadcast_to(dof - 1, gain.shape)[f]
    rest = np.maximum(np.broadcast_to(sse, gain.shape)[f] - gain[f], 0.0) / d
    with np.errstate(invalid="ignore", divide="ignore"):
        p[f] = scipy.special.fdtrc(1, d, gain[f] / rest)
    return p


def _search(setup: Setup, curves: Curve) -> tuple[Solution, Solution, np.ndarray, np.ndarray]:
    """Solve every curve, then the risky ones again from their other basins."""
    return _searched(setup, curves)[:4]


def _searched(
    setup: Setup, curves: Curve
) -> tuple[Solution, Solution, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_search`, and the p-value and misfit flag of each curve's best."""
    solution = _batch.solve(setup, curves)
    p = p_value(solution)
    misfit = _misfit(solution, p)
    risky = _batch.at_risk(solution, misfit)
    owners, starts = _batch.alternative_starts(solution, risky)
    if owners.size == 0:
        flat = solution.sse.shape[0]
        return solution, solution, np.arange(flat), np.arange(flat), p, misfit
    extra = _batch.solve(setup, _batch.restart(curves, owners, starts, setup.max_steps))
    best, pool, owner, best_row = _batch.pick(solution, owners, extra)
    p = p_value(best)
    return best, pool, owner, best_row, p, _misfit(best, p)


def _shared_plan(
    setup: Setup,
    shared: tuple[str, ...],
    groups: Any,
    batch: tuple[int, ...],
    fixed: Mapping[str, Any],
) -> tuple[_shared.Plan, np.ndarray]:
    """The plan of a fit with ``shared`` parameters, and each curve's group (0, 1, ...)."""
    for name in shared:
        if name in setup.free:
            continue
        if name in fixed:
            raise ValueError(f"shared: {name!r} is also fixed; a parameter is one or the other")
        if name in NUISANCE:
            option = "free_scale" if name == "scale" else "free_theta_offset"
            raise ValueError(f"shared: {name!r} is not fitted; add {option}=True")
        raise ValueError(f"shared: {name!r} is not a fitted parameter; they are {setup.free}")
    labels = np.zeros(batch, int) if groups is None else np.asarray(groups)
    try:
        labels = np.broadcast_to(labels, batch)
    except ValueError:
        raise ValueError(
            f"groups: shape {np.shape(groups)} does not match the batch, shape {batch}"
        ) from None
    _, group = np.unique(labels.reshape(-1), return_inverse=True)
    count = int(group.max()) + 1 if group.size else 1
    # from the cache of setups: compiled programs are cached by the setup's identity
    own = tuple(n for n in setup.free if n not in shared)
    local = _setup(setup.model, own, setup.polarization, setup.solver, setup.max_steps)
    plan = _shared.Plan(
        full=setup,
        local=local,
        shared=tuple(n for n in setup.free if n in shared),
        groups=_shared.padded_size(count),
    )
    return plan, group.reshape(-1)


def _search_shared(
    plan: _shared.Plan, curves: Curve, group: np.ndarray
) -> tuple[Solution, Solution, np.ndarray, np.ndarray]:
    """:func:`_search` for a fit with shared parameters. A shared parameter with one start
    (a scale, an offset) starts there; one with a grid of starts at the median over its
    group of the curves' own fits, and at each basin's best of them where they lie in
    several (:func:`_members_starts`). Where a group then misfits, the one-start parameters
    start again at the median of the curves' own fits (a scale far from 1). Each group
    keeps its start of least chi-squared."""
    parameters = [plan.full.free_parameters[j] for j in plan.shared_index]
    start = np.zeros((plan.groups, len(parameters)))
    given = curves.given.any()
    own: tuple[Solution, Solution, np.ndarray] | None = None
    for col, p in enumerate(parameters):
        if given:  # the caller's start, each group's first curve's
            where = plan.full.free.index(p.name)
            for g in range(plan.groups):
                members = np.flatnonzero(group == g)
                if members.size:
                    start[g, col] = curves.start[members[0], where]
            continue
        if len(p.starts) == 1:
            start[:, col] = np.asarray(p.to_z(jnp.asarray(p.starts[0])))
            continue
        if own is None:
            own = _search(plan.full, curves)[:3]
        start[:, col] = _medians(plan, own[0], group, p.name)
    starts = [start]
    if own is not None:
        starts += _members_starts(plan, (own[1], own[2]), curves, group, start)
    solved = _solve_starts(plan, curves, group, starts)
    single = [c for c, p in enumerate(parameters) if len(p.starts) == 1]
    if single and not given and _any_misfit(_shared.best_of_starts(solved, group)[0]):
        if own is None:
            own = _search(plan.full, curves)[:3]
        again = start.copy()
        for col in single:
            again[:, col] = _medians(plan, own[0], group, parameters[col].name)
        solved += _solve_starts(plan, curves, group, [again])
    best, pool, owner, best_row, converged = _shared.best_of_starts(solved, group)
    not_converged = RESULT_NAMES.index("max_steps_reached")
    best = best._replace(code=np.where(converged, best.code, not_converged))
    return best, pool, owner, best_row


def _any_misfit(solution: Solution) -> bool:
    return bool(_misfit(solution, p_value(solution)).any())


def _medians(plan: _shared.Plan, own_fit: Solution, group: np.ndarray, name: str) -> np.ndarray:
    """Each group's median, in internal z, of its curves' own fits of parameter ``name``."""
    z = own_fit.z[:, plan.full.free.index(name)]
    out = np.zeros(plan.groups)
    for g in range(plan.groups):
        values = z[(group == g) & (own_fit.problem == 0)]
        out[g] = np.median(values) if values.size else 0.0
    return out


def _solve_starts(
    plan: _shared.Plan, curves: Curve, group: np.ndarray, starts: list[np.ndarray]
) -> list[tuple[Solution, Solution, np.ndarray, np.ndarray, np.ndarray]]:
    """The joint fit from ``starts``: one fit each where curves have own parameters to
    search, else one joint solve of every start (:func:`_shared.solve_shared`)."""
    if plan.own_index.size:
        return [_shared.solve_shared(plan, curves, group, [z], _search) for z in starts]
    return [_shared.solve_shared(plan, curves, group, starts, _search)]


def _members_starts(
    plan: _shared.Plan,
    own: tuple[Solution, np.ndarray],
    curves: Curve,
    group: np.ndarray,
    median: np.ndarray,
) -> list[np.ndarray]:
    """Further starts of the shared parameters, from the minima the curves reach alone
    (``own``: the pool of every minimum solved and each one's curve).

    Where those minima lie in several of the model's basins (the curves alone ambiguous, or
    in different basins), the median of a group's fits mixes them: the best minimum of each
    basin is then a start, a group's j-th basin in the j-th start (its median where it has
    fewer). Where every minimum lies in one basin the median is the only start."""
    pool, owner = own
    setup = plan.full
    if setup.model.basin is None:
        return []
    columns = [setup.free.index(setup.free_parameters[j].name) for j in plan.shared_index]
    params = {name: pool.values[:, i] for i, name in enumerate(setup.model.names)}
    with jax.enable_x64(True):
        basin = np.asarray(setup.model.basin(params, np.asarray(curves.n_i)[owner]))
    usable = (pool.problem == 0) & (pool.code == 0) & np.isfinite(pool.sse)
    candidates = []
    for g in range(plan.groups):
        rows = np.flatnonzero(usable & (group[owner] == g))
        rows = rows[np.argsort(pool.sse[rows], kind="stable")]
        _, first = np.unique(basin[rows], return_index=True)  # each basin's best row
        candidates.append(pool.z[rows[np.sort(first)]][:, columns])
    if max((len(c) for c in candidates), default=0) < 2:
        return []
    starts = []
    for j in range(max(len(c) for c in candidates)):
        start = median.copy()
        for g, found in enumerate(candidates):
            if j < len(found):
                start[g] = found[j]
        starts.append(start)
    return starts


def _result(
    setup: Setup,
    fixed: tuple[str, ...],
    best: Solution,
    pool: Solution,
    owner: np.ndarray,
    best_row: np.ndarray,
    batch: tuple[int, ...],
    shared: tuple[str, ...],
    p: np.ndarray,
    misfit: np.ndarray,
    joint: np.ndarray,
) -> FitResult:
    """The :class:`FitResult` of the best solutions, ``p`` and ``misfit`` their p-values and
    misfit flags, ``joint`` the evidence of each one's group misfitting ("" for none)."""
    if batch == ():
        return _result_one(setup, fixed, best, pool, owner, best_row, shared, p, misfit, joint)
    flat = best.sse.shape[0]
    problem = best.problem
    fitted = problem == 0
    converged = fitted & (best.code == 0) & np.all(np.isfinite(best.values), axis=-1)
    converged &= np.isfinite(best.sse)
    misfit = fitted & misfit
    alternatives = np.empty(flat, dtype=object)
    alternatives[:] = [[] for _ in range(flat)]
    if pool is not best:
        searched = np.bincount(owner, minlength=flat) > 1
        for i in np.flatnonzero(searched):
            alternatives[i] = _alternatives(setup, pool, owner, best_row[i], i)
    ambiguous = fitted & np.array([len(a) > 0 for a in alternatives], bool)
    poorly = ~fitted | (best.vague != 0)
    # the words of a clean fit are common to all: only the others are written one by one
    message = np.full(flat, "converged", dtype=object)
    reason = np.full(flat, "", dtype=object)
    clean = converged & ~misfit & ~ambiguous & ~poorly
    worded = np.flatnonzero(~clean)
    nuisance = nuisance_p(best) if worded.size else np.empty((0, len(NUISANCE)))  # for words
    for i in worded:
        message[i], reason[i] = _words(
            setup, best, (p[i], nuisance[i]), i, misfit[i], alternatives[i], joint[i]
        )

    def shaped(a: np.ndarray) -> np.ndarray:
        return a.reshape((*batch, *a.shape[1:]))

    return FitResult._of(
        model=setup.model.name,
        names=setup.model.names,
        fixed=fixed,
        values=shaped(np.where(fitted[:, None], best.values, np.nan)),
        stderr=shaped(np.where(fitted[:, None], best.stderr, np.nan)),
        covariance=shaped(best.covariance),
        correlation=shaped(best.correlation),
        rms=shaped(np.where(fitted, best.rms, np.nan)),
        chi2_dof=shaped(np.where(fitted, best.chi2_dof, np.nan)),
        p_value=shaped(np.where(fitted, p, np.nan)),
        misfit=shaped(misfit),
        condition=shaped(best.condition),
        num_points=shaped(best.num_points.astype(np.int64)),
        num_steps=shaped(best.num_steps.astype(np.int64)),
        converged=shaped(converged),
        poorly_determined=shaped(poorly),
        ambiguous=shaped(ambiguous),
        alternatives=shaped(alternatives),
        upper_95=shaped(np.where(fitted[:, None], best.upper_95, np.nan)),
        message=shaped(message),
        reason=shaped(reason),
        shared=shared,
    )


def _result_one(
    setup: Setup,
    fixed: tuple[str, ...],
    best: Solution,
    pool: Solution,
    owner: np.ndarray,
    best_row: np.ndarray,
    shared: tuple[str, ...],
    p: np.ndarray,
    misfit: np.ndarray,
    joint: np.ndarray,
) -> FitResult:
    """:func:`_result` of one fitted curve (a curve with a data problem raises before), its
    fields read from the one row as numbers and 0-d arrays."""
    values = best.values[0]
    converged = int(best.code[0]) == 0 and bool(np.isfinite([*values, best.sse[0]]).all())
    flagged = bool(misfit[0])
    alternatives = []
    if pool is not best and owner.size > 1:
        alternatives = _alternatives(setup, pool, owner, best_row[0], 0)
    poorly = int(best.vague[0]) != 0
    message, reason = "converged", ""
    if not converged or flagged or alternatives or poorly:
        tests = (p[0], nuisance_p(best)[0])
        message, reason = _words(setup, best, tests, 0, flagged, alternatives, joint[0])
    return FitResult._of(
        model=setup.model.name,
        names=setup.model.names,
        fixed=fixed,
        values=values,
        stderr=best.stderr[0],
        covariance=best.covariance[0],
        correlation=best.correlation[0],
        rms=best.rms[0, ...],
        chi2_dof=best.chi2_dof[0, ...],
        p_value=p[0, ...],
        misfit=np.array(flagged),
        condition=best.condition[0, ...],
        num_points=np.array(int(best.num_points[0])),
        num_steps=np.array(int(best.num_steps[0])),
        converged=np.array(converged),
        poorly_determined=np.array(poorly),
        ambiguous=np.array(bool(alternatives)),
        alternatives=alternatives,
        upper_95=best.upper_95[0],
        message=np.array(message, dtype=object),
        reason=np.array(reason, dtype=object),
        shared=shared,
    )


def _alternatives(
    setup: Setup, pool: Solution, owner: np.ndarray, best: Any, i: Any
) -> list[dict[str, float]]:
    """The other minima of curve ``i`` within AMBIGUOUS_DELTA of its best, distinct from it
    and from each other, best first."""
    unit = 1.0 if not np.isnan(pool.chi2_dof[best]) else pool.residual_variance[best]
    if not np.isfinite(unit) or unit <= 0:
        unit = max(float(pool.sse[best]) / max(int(pool.dof[best]), 1), 1e-300)
    rows = [j for j in np.flatnonzero(owner == i) if j != best]
    rows = [j for j in rows if pool.code[j] == 0 and np.isfinite(pool.sse[j])]
    rows.sort(key=lambda j: float(pool.sse[j]))
    free = [setup.model.names.index(name) for name in setup.free]
    found: list[Any] = []
    out = []
    for j in rows:
        delta = (pool.sse[j] - pool.sse[best]) / unit
        if delta >= AMBIGUOUS_DELTA:
            break
        if any(_same(pool, j, other, free) for other in (best, *found)):
            continue
        found.append(j)
        entry = {
            name: float(pool.values[j][k]) for k, name in enumerate(setup.model.names) if k in free
        }
        entry["chi2"] = float(pool.sse[j] / unit)
        out.append(entry)
    return out


def _same(pool: Solution, a: Any, b: Any, free: list[int]) -> bool:
    """Whether two solutions are one minimum: every free parameter within half an error bar
    (of the better) or 1e-4 relative of each other."""
    va, vb = pool.values[a][free], pool.values[b][free]
    tolerance = np.maximum(1e-4 * np.maximum(np.abs(va), np.abs(vb)), 1e-9)
    err = pool.stderr[b][free]
    tolerance = np.maximum(tolerance, np.where(np.isfinite(err), 0.5 * err, 0.0))
    return bool(np.all(np.abs(va - vb) <= tolerance))


def _words(
    setup: Setup,
    best: Solution,
    tests: tuple[float, np.ndarray],
    i: Any,
    misfit: bool,
    alternatives: list[dict[str, float]],
    joint: str = "",
) -> tuple[str, str]:
    """The message and the reason of curve ``i``: ``tests`` its chi2 p-value and the score
    tests' (:func:`nuisance_p`), ``joint`` its group's misfit."""
    p, nuisance = tests
    if best.problem[i] != 0:
        text = "not fitted: " + PROBLEMS[int(best.problem[i])]
        return text, text
    code = int(best.code[i])
    reasons = [text for bit, text in enumerate(VAGUE) if int(best.vague[i]) >> bit & 1]
    if not np.isfinite(best.sse[i]):
        message = "non-finite residuals"
        reasons.insert(
            0,
            "the model's reflectance is NaN or infinite at some of these points near the "
            "values reported: check it over its parameters' domains and these angles",
        )
    elif code != 0 or not np.all(np.isfinite(best.values[i])):
        message = RESULT_NAMES[code].replace("_", " ") if code != 0 else "non-finite result"
        reasons.insert(0, f"not converged ({message}): the values are where the solver stopped")
    else:
        message = "converged"
    if misfit:
        evidence = []
        if np.nan_to_num(p, nan=1.0) < MISFIT_P:
            evidence.append(f"chi2/dof = {best.chi2_dof[i]:.3g} (p = {p:.2g})")
        if scipy.special.ndtr(best.runs_z[i]) < MISFIT_P:
            evidence.append(
                f"the residuals run in long stretches of one sign (z = {best.runs_z[i]:.2g})"
            )
        if joint:
            evidence.append(joint)
        evidence.extend(_nuisance_evidence(best, i, nuisance))
        remedy = ", ".join([*_nuisance_remedies(setup, nuisance), "another model, or check sigma"])
        reasons.insert(
            0, " and ".join(evidence) + f": the model does not describe these data; try {remedy}"
        )
    if alternatives:
        names = [name for name in setup.free if name not in NUISANCE]
        free = [setup.model.names.index(name) for name in names]
        here = ", ".join(
            f"{name} = {best.values[i][k]:.4g}" for name, k in zip(names, free, strict=True)
        )
        there = " or ".join(
            ", ".join(f"{name} = {a[name]:.4g}" for name in names) for a in alternatives
        )
        reasons.append(f"ambiguous: these data cannot tell {here} from {there}")
    return message, "; ".join(reasons)


#: What each nuisance parameter is called in a reason, and how to free it.
_NUISANCE_WORDS = {
    "scale": ("a free scale", "free_scale=True, --free-scale"),
    "theta_offset_deg": ("a free angle offset", "free_theta_offset=True, --free-theta-offset"),
}


def _nuisance_evidence(best: Solution, i: Any, p: np.ndarray) -> list[str]:
    """The score tests of curve ``i`` that failed, in words (both in one phrase: a metal's
    n and k leave a scale's residue and an offset's alike)."""
    failed = [j for j in range(len(NUISANCE)) if p[j] < MISFIT_P]
    if not failed:
        return []
    gain = best.nuisance_gain[i]
    if np.isnan(best.chi2_dof[i]):
        drops = [f"{gain[j] / best.sse[i]:.0%}" for j in failed]
        drop = "the sum of squares by " + " or ".join(drops)
    else:
        drop = "chi2 by " + " or ".join(f"{gain[j]:.3g}" for j in failed)
    what = " or ".join(_NUISANCE_WORDS[NUISANCE[j]][0] for j in failed)
    tests = "score test" if len(failed) == 1 else "score tests"
    ps = " and ".join(f"{p[j]:.2g}" for j in failed)
    alike = len(failed) > 1 and abs(gain[failed[0]] - gain[failed[1]]) < AMBIGUOUS_DELTA
    which = ": these data cannot tell which" if alike else ""
    return [f"{what} would lower {drop} ({tests}, p = {ps}{which})"]


def _nuisance_remedies(setup: Setup, p: np.ndarray) -> list[str]:
    """The nuisance parameters not yet free, the one the data point to (smallest p) first.
    One whose test found no gain at all (p = 1: its column is spanned, or its only move
    leaves its box) is left out: refitting with it free would change nothing."""
    order = np.argsort(np.nan_to_num(p, nan=1.0), kind="stable")
    return [
        _nuisance_remedy(setup, NUISANCE[j])
        for j in order
        if NUISANCE[j] not in setup.free and not p[j] >= 1.0
    ]


def _nuisance_remedy(setup: Setup, name: str) -> str:
    """How to free nuisance parameter ``name``: asked for and held (``fixed=``), it is
    freed by releasing it, not by the flag the user already gave."""
    what, how = _NUISANCE_WORDS[name]
    if name in setup.model.names:
        how = f"{name} is held: leave it out of fixed= or --fixed"
    return f"{what} ({how})"


# --- the named fits -------------------------------------------------------------------------
def fit_f0(theta_deg: Any, R: Any, *, f90: Any = 1.0, **options: Any) -> FitResult:
    """Fit Schlick's F0 (``f90`` held, default 1); keywords as :func:`fit`.

    ``polarization`` only selects the layout of ``R`` (Schlick has no s/p split).

    Examples
    --------
    >>> import numpy as np, fresnel_fit as ff
    >>> theta = np.linspace(0, 85, 18)
    >>> R = 0.04 + 0.96 * (1 - np.cos(np.radians(theta))) ** 5
    >>> round(float(ff.fit_f0(theta, R)["f0"]), 10)
    0.04
    """
    f90_ = np.asarray(f90, dtype=np.float64)
    if not np.all((f90_ >= 0) & (f90_ <= 1)):
        raise ValueError("f90: must lie in [0, 1]")
    fixed = {"f90": f90, **dict(options.pop("fixed", None) or {})}
    return fit(SCHLICK, theta_deg, R, fixed=fixed, **options)


def fit_ior(theta_deg: Any, R: Any, **options: Any) -> FitResult:
    """Fit the real index ``n`` of a dielectric seen from a medium of index ``n_i``;
    keywords as :func:`fit`.

    Examples
    --------
    >>> import numpy as np, fresnel_fit as ff
    >>> theta = np.linspace(0, 85, 18)
    >>> R = ff.dielectric(np.cos(np.radians(theta)), 1.5)
    >>> round(float(ff.fit_ior(theta, R)["n"]), 6)
    1.5
    """
    return fit(DIELECTRIC, theta_deg, R, **options)


def fit_nk(theta_deg: Any, R: Any, **options: Any) -> FitResult:
    """Fit the complex index ``n + ik`` (``k >= 0``) of an absorbing medium; keywords as
    :func:`fit`. Near-normal angles alone cannot separate ``n`` from ``k``: such fits come
    back poorly determined. For ``k`` consistent with 0, read ``upper_limit("k")``.

    Examples
    --------
    >>> import numpy as np, fresnel_fit as ff
    >>> theta = np.linspace(0, 85, 18)
    >>> R = ff.conductor(np.cos(np.radians(theta)), 0.34, 2.55)
    >>> fit = ff.fit_nk(theta, R)
    >>> round(float(fit["n"]), 6), round(float(fit["k"]), 6)
    (0.34, 2.55)
    """
    return fit(CONDUCTOR, theta_deg, R, **options)


# --- the pure solve -------------------------------------------------------------------------
def solve(
    model: Model,
    theta_deg: Any,
    R: Any,
    *,
    sigma: Any = None,
    n_i: Any = 1.0,
    polarization: str = "unpolarized",
    fixed: Mapping[str, Any] | None = None,
    free_scale: bool = False,
    free_theta_offset: bool = False,
    wavelength_nm: Any = None,
    max_steps: int = 256,
    solver: Any = None,
) -> Solution:
    """Fit one curve as a pure JAX function: usable under ``jax.jit`` and ``jax.vmap``, and
    differentiable with ``jax.grad`` / ``jax.jacobian`` with respect to ``R``, ``sigma``
    and ``n_i`` through optimistix's implicit adjoint.

    Every basin's best start and the twin of the first solution are solved (under ``vmap``),
    and the solution of least chi-squared is returned: a :class:`Solution` of arrays
    (``values``, ``stderr``, ``sse``, ``chi2_dof``, ...; :func:`fit`'s result adds the
    p-value); its ``upper_95`` is NaN where ``upper_pending`` (the limit's parabola failed
    its check, past a critical angle), where :func:`fit` takes the exact profile instead.
    Precision follows the inputs (call it with x64 enabled for float64). Data are not
    checked: give finite values, angles in [0, 90] and ``sigma > 0``.
    """
    if polarization not in POLARIZATIONS:
        raise ValueError(f"polarization must be one of {POLARIZATIONS}, got {polarization!r}")
    fixed = _mapping(fixed, "fixed")
    setup = _setup_for(
        model, fixed, None, free_scale, free_theta_offset, polarization, solver, max_steps
    )
    r = jnp.asarray(R)
    dtype = jnp.result_type(r.dtype, jnp.float32)
    theta = jnp.asarray(theta_deg, dtype)
    weight = (
        jnp.ones_like(r, dtype)
        if sigma is None
        else jnp.broadcast_to(1 / jnp.asarray(sigma, dtype), r.shape)
    )
    values = [
        jnp.asarray(fixed[p.name] if p.name in fixed else (p.default or 0.0), dtype)
        for p in setup.model.parameters
    ]
    curve = Curve(
        theta_deg=theta,
        R=r.astype(dtype),
        weight=weight,
        n_i=jnp.asarray(n_i, dtype),
        wavelength_nm=jnp.asarray(jnp.nan if wavelength_nm is None else wavelength_nm, dtype),
        absolute=jnp.asarray(sigma is not None),
        fixed=jnp.stack(values),
        start=jnp.zeros(len(setup.free), dtype),
        given=jnp.asarray(False),
        damping=jnp.zeros((), dtype),
        step_cap=jnp.asarray(jnp.inf, dtype),
    )
    first = solve_curve(setup, curve)
    starts = jnp.concatenate([first.twin_z[None], first.basin_starts])

    def again(z: jax.Array) -> Solution:
        return solve_curve(setup, curve._replace(start=z, given=jnp.asarray(True)))

    others = jax.vmap(again)(starts)
    pool = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b]), first, others)
    bad = (pool.code != 0) | ~jnp.isfinite(pool.sse)
    best = jnp.argmin(jnp.where(bad, jnp.inf, pool.sse))
    return Solution(*(a[best] for a in pool))
