"""One fit of a dispersion model to every wavelength and angle of one or more files.

Strategy (no hand-tuned starts): (1) each wavelength's ``(n, k)`` alone, by the engine's
basin search; (2) the dispersion model fitted to that spectrum, from each of a few starts
(``_starts``), by weighted least squares on ``n`` and ``k``; (3) the best of those refined
on the reflectances themselves, every coefficient shared by every curve (one joint
Levenberg–Marquardt solve of the engine), which gives the covariance. The bands of n(λ)
and k(λ) are the covariance propagated through the Jacobian of (n, k) with respect to
the coefficients.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize
import scipy.special

from .._compile import jit
from ..fit._api import fit
from ..fit._measurements import _padded
from ..fit._model import CONDUCTOR, DIELECTRIC, incidence_cos
from ..fit._one import VAGUE
from ..fit._result import AMBIGUOUS_DELTA, MISFIT_P, FitResult
from ..io import Measurements
from ._base import Dispersion
from ._model import as_model, from_spec
from ._search import branches, library_tables
from ._starts import starts as candidate_starts

__all__ = ["AUTO_CANDIDATES", "AUTO_SIMPLER", "DispersionFit", "fit_dispersion"]

#: A start's internal coordinates stay within +-this: exp of it is a normal float64 (> 0).
LOG_Z_LIMIT = 700.0
#: ``model="auto"``: the candidates, compared by BIC.
AUTO_CANDIDATES = ("cauchy", "sellmeier:2", "drude", "drude-lorentz:2", "tauc-lorentz:1")
#: ``model="auto"``: a candidate's form with one term fewer, also tried where the candidate
#: is poorly determined but describes the data (its terms may be more than they support).
AUTO_SIMPLER = {
    "cauchy": "cauchy:2",
    "sellmeier:2": "sellmeier:1",
    "drude-lorentz:2": "drude-lorentz:1",
}


@dataclasses.dataclass(frozen=True)
class DispersionFit:
    """A dispersion model fitted to reflectance spectra.

    Attributes
    ----------
    model
        The fitted :class:`Dispersion` (``model.name`` its name).
    coefficients, stderr
        ``{name: value}`` of every coefficient (held ones with stderr NaN).
    free
        The names of the fitted coefficients, in the order of ``covariance``.
    covariance
        The joint covariance of the fitted coefficients.
    chi2, chi2_dof, num_points, num_parameters
        Over every point fitted; parameters count the coefficients, each curve's scale and
        the angle offset.
        ``chi2_dof`` is NaN without absolute sigma.
    aic, bic
        Akaike and Bayesian information criteria, ``chi2 + 2 p`` and ``chi2 + p ln N``
        (without absolute sigma ``N ln(SSE / N)`` in place of ``chi2``): lower is better.
    converged, misfit, poorly_determined, reason
        From the joint fit: ``misfit`` where the model does not describe the data of some
        curve (``p < 1e-3``); ``reason`` says in one line why a fit is flagged (and for
        ``"auto"`` why the model was chosen).
    wavelength_nm, n, n_stderr, k, k_stderr
        The model's spectrum at the fitted wavelengths, with 1-sigma bands.
    spectrum
        The per-wavelength fits beside it: ``{"n", "n_stderr", "k", "k_stderr"}`` arrays.
    ambiguous, alternatives
        Other minima that the data cannot tell from this one (delta chi2 < 4, their n or k
        apart by more than 3 of this fit's 1-sigma bands): each ``{coefficient: value, ...,
        "chi2": value}``, and ``ambiguous`` where there is one.
    comparison
        For ``"auto"``: per candidate ``{"dispersion", "chi2_dof", "aic", "bic",
        "converged", "misfit", "poorly_determined"}`` (or ``"error"``).
    result
        The engine's :class:`FitResult` of the joint fit (one row per curve).
    theta_deg, residual
        Per curve (row, in the order of ``wavelength_nm``) the angles and data minus fit,
        ``(curves, angles)`` (``(curves, 2, angles)`` for s and p); NaN where padded.
    theta_offset
        With ``free_theta_offset``: ``(value, stderr)`` of the one angle offset in degrees
        shared by every curve (the model is evaluated at ``theta_deg + offset``); else None.
    """

    model: Dispersion
    coefficients: dict[str, float]
    stderr: dict[str, float]
    free: tuple[str, ...]
    covariance: np.ndarray
    chi2: float
    chi2_dof: float
    num_points: int
    num_parameters: int
    aic: float
    bic: float
    converged: bool
    poorly_determined: bool
    reason: str
    wavelength_nm: np.ndarray
    n: np.ndarray
    n_stderr: np.ndarray
    k: np.ndarray
    k_stderr: np.ndarray
    spectrum: dict[str, np.ndarray]
    result: FitResult
    comparison: tuple[dict[str, Any], ...] = ()
    ambiguous: bool = False
    alternatives: tuple[dict[str, float], ...] = ()
    theta_deg: np.ndarray | None = None
    residual: np.ndarray | None = None
    theta_offset: tuple[float, float] | None = None

    @property
    def misfit(self) -> bool:
        return bool(np.any(self.result.misfit))

    def nk(self, wavelength_nm: Any) -> tuple[np.ndarray, ...]:
        """``(n, n_stderr, k, k_stderr)`` of the fitted model at any wavelengths."""
        return nk_bands(self.model, self.coefficients, self.free, self.covariance, wavelength_nm)

    def summary(self) -> dict[str, Any]:
        """The fit as JSON-ready values (the CLI's ``--json``)."""
        return {
            "dispersion": self.model.name,
            "coefficients": dict(self.coefficients),
            "stderr": {k: _finite_or_none(v) for k, v in self.stderr.items()},
            "chi2_dof": _finite_or_none(self.chi2_dof),
            "aic": float(self.aic),
            "bic": float(self.bic),
            "converged": bool(self.converged),
            "misfit": self.misfit,
            "ambiguous": bool(self.ambiguous),
            "alternatives": [dict(a) for a in self.alternatives],
            "poorly_determined": bool(self.poorly_determined),
            "reason": self.reason,
            "kk_consistent": bool(self.model.kk_consistent),
            "num_points": int(self.num_points),
            "num_parameters": int(self.num_parameters),
            # the data's span: the model is a measurement there, an extrapolation beyond
            "wavelength_range_nm": [
                float(np.min(self.wavelength_nm)),
                float(np.max(self.wavelength_nm)),
            ],
            "comparison": list(self.comparison),
        } | self._offset_summary()

    def _offset_summary(self) -> dict[str, Any]:
        if self.theta_offset is None:
            return {}
        value, err = self.theta_offset
        return {"theta_offset_deg": value, "theta_offset_stderr": _finite_or_none(err)}


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def nk_bands(
    model: Dispersion,
    coefficients: Mapping[str, float],
    free: Sequence[str],
    covariance: np.ndarray,
    wavelength_nm: Any,
) -> tuple[np.ndarray, ...]:
    """(n, n_stderr, k, k_stderr): the covariance propagated through d(n, k)/d(coefficients)."""
    with jax.enable_x64(True):
        w = jnp.asarray(wavelength_nm, jnp.float64)
        held = {name: jnp.asarray(v, jnp.float64) for name, v in coefficients.items()}
        vector = jnp.asarray([coefficients[name] for name in free], jnp.float64)
        values, jac = jax.device_get(_nk_and_jacobian(model, tuple(free))(w, held, vector))
    if not free:
        zero = np.zeros_like(values[0])
        return values[0], zero, values[1], zero
    variance = np.einsum("awi,ij,awj->aw", jac, covariance, jac)
    error = np.sqrt(np.maximum(variance, 0.0))
    return values[0], error[0], values[1], error[1]


@functools.lru_cache(maxsize=32)
def _nk_and_jacobian(model: Dispersion, free: tuple[str, ...]) -> Any:
    """(n, k) at the wavelengths and their Jacobian ``(2, wavelengths, free)`` with respect
    to the free coefficients, jitted once per model."""

    def run(w: jax.Array, held: dict[str, jax.Array], vector: jax.Array) -> Any:
        def nk(vector: jax.Array) -> jax.Array:
            params = held | {name: vector[i] for i, name in enumerate(free)}
            return jnp.stack(model.nk(w, params))

        return nk(vector), jax.jacfwd(nk)(vector)

    return jit(run)


# --- the data -------------------------------------------------------------------------------
def _batch(
    files: list[Measurements], n_i: float | None, sigma: Any
) -> tuple[dict[str, Any], np.ndarray]:
    polarizations = {d.polarization for d in files}
    if len(polarizations) > 1:
        raise ValueError(
            f"measurements: one polarisation layout per dispersion fit, got {sorted(polarizations)}"
        )
    members = [(i, d, c) for d in files for i, c in enumerate(d.curves)]
    for _, d, c in members:
        if c.wavelength_nm is None:
            raise ValueError(
                f"{d.path}: no wavelength column; a dispersion fit needs one per curve"
            )
    batch = _padded(members, n_i, polarizations.pop())
    if sigma is not None:
        s = np.broadcast_to(np.asarray(sigma, float), batch["sigma"].shape)
        batch["sigma"] = np.where(np.isfinite(batch["sigma"]), s, np.inf)
        batch["absolute_sigma"] = np.ones(len(members), bool)
    return batch, np.array([c.wavelength_nm for _, _, c in members], float)


def _check(model: Dispersion, wavelength: np.ndarray, free: Sequence[str], path: str) -> None:
    distinct = np.unique(wavelength)
    if distinct.size < 2:
        raise ValueError(
            f"{path}: a dispersion fit needs two wavelengths or more, found "
            f"{distinct.size}; fit each wavelength alone (without --dispersion)"
        )
    if len(free) > distinct.size:
        raise ValueError(
            f"{path}: the {model.name} model has {len(free)} coefficients to fit, more than "
            f"the {distinct.size} wavelengths; choose a smaller model or hold some (fixed=)"
        )
    model.check_wavelengths(distinct)


# --- the stages -----------------------------------------------------------------------------
def _per_wavelength(model: Dispersion, batch: dict[str, Any], free_scale: bool) -> FitResult:
    """Each curve fitted alone: a conductor's n, k or a dielectric's n."""
    engine = CONDUCTOR if model.absorbing else DIELECTRIC
    return fit(engine, **batch, free_scale=free_scale)


@functools.lru_cache(maxsize=32)
def _spectrum_residual(
    model: Dispersion, free: tuple[str, ...], held: tuple[str, ...]
) -> Callable[..., tuple[jax.Array, jax.Array]]:
    """The weighted (n, k) residual of ``model`` and its Jacobian in the internal
    coordinates of ``free``, compiled once per model and shape (the data are arguments)."""
    parameters = [model.parameters[model.names.index(name)] for name in free]

    def residual(z: jax.Array, data: dict[str, jax.Array]) -> jax.Array:
        params = {name: data["held"][i] for i, name in enumerate(held)}
        params |= {p.name: p.q_of_z(z[i]) for i, p in enumerate(parameters)}
        n_m, k_m = model.nk(data["w"], params)
        parts = [(n_m - data["n"]) * data["weight_n"]]
        if model.absorbing:
            parts.append((k_m - data["k"]) * data["weight_k"])
        return jnp.concatenate(parts)

    def both(z: jax.Array, data: dict[str, jax.Array]) -> tuple[jax.Array, jax.Array]:
        return residual(z, data), jax.jacfwd(residual)(z, data)

    return jit(both)


def _spectrum_fit(
    model: Dispersion,
    free: Sequence[str],
    held: Mapping[str, float],
    wavelength: np.ndarray,
    spectrum: Mapping[str, np.ndarray],
) -> dict[str, float]:
    """The model fitted to the per-wavelength (n, k), from each start: the best."""
    good = np.isfinite(spectrum["n"]) & np.isfinite(spectrum["k"])
    w, n, k = wavelength[good], spectrum["n"][good], spectrum["k"][good]
    floor = 1e-4 * (np.abs(n) + np.abs(k)) + 1e-6
    weight_n = 1 / np.maximum(np.nan_to_num(spectrum["n_stderr"][good], nan=1.0), floor)
    weight_k = 1 / np.maximum(np.nan_to_num(spectrum["k_stderr"][good], nan=1.0), floor)
    parameters = [model.parameters[model.names.index(name)] for name in free]
    with jax.enable_x64(True):
        both = _spectrum_residual(model, tuple(free), tuple(held))
        data = {
            "w": jnp.asarray(w),
            "n": jnp.asarray(n),
            "k": jnp.asarray(k),
            "weight_n": jnp.asarray(weight_n),
            "weight_k": jnp.asarray(weight_k),
            "held": jnp.asarray([float(v) for v in held.values()], jnp.float64).reshape(-1),
        }
        last: dict[str, Any] = {}

        def evaluate(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            key = z.tobytes()
            if last.get("key") != key:
                r, j = both(jnp.asarray(z), data)
                last.update(key=key, value=(np.asarray(r), np.asarray(j)))
            value: tuple[np.ndarray, np.ndarray] = last["value"]
            return value

        lower, upper = zip(*(p.z_bounds() for p in parameters), strict=True)
        best: tuple[float, np.ndarray] | None = None
        for start in candidate_starts(model, w, n, k, held):
            z0 = np.array([float(p.to_z(jnp.asarray(start[p.name]))) for p in parameters])
            z0 = np.clip(z0, np.array(lower) + 1e-9, np.array(upper) - 1e-9)
            try:
                found = scipy.optimize.least_squares(
                    lambda z: evaluate(z)[0],
                    z0,
                    jac=lambda z: evaluate(z)[1],
                    bounds=(lower, upper),
                    max_nfev=400,
                )
            except ValueError:
                continue
            cost = float(found.cost)
            if np.isfinite(cost) and (best is None or cost < best[0]):
                best = (cost, found.x)
        if best is None:
            return {name: float(held.get(name, model.typical()[name])) for name in free}
        # a log coefficient the spectrum drives to 0 (a Cauchy A of a metal) ends at a z
        # whose exp underflows: a start must lie inside the domain, so z stays where exp
        # is a normal float64
        z = [
            np.clip(v, -LOG_Z_LIMIT, LOG_Z_LIMIT) if p.transform == "log" else v
            for v, p in zip(best[1], parameters, strict=True)
        ]
        return {p.name: float(p.q_of_z(jnp.asarray(v))) for v, p in zip(z, parameters, strict=True)}


def _information(sse: float, points: int, parameters: int, absolute: bool) -> tuple[float, float]:
    fit_term = sse if absolute else points * np.log(max(sse, 1e-300) / points)
    return fit_term + 2 * parameters, fit_term + parameters * np.log(points)


def _one(
    model: Dispersion,
    files: list[Measurements],
    n_i: float | None,
    sigma: Any,
    fixed: Mapping[str, float],
    free_scale: bool,
    free_theta_offset: bool,
    max_steps: int,
) -> DispersionFit:
    batch, wavelength = _batch(files, n_i, sigma)
    unknown = [name for name in fixed if name not in model.names]
    if unknown:
        raise ValueError(
            f"fixed: the {model.name} model has no {unknown[0]!r}; it has {model.names}"
        )
    held = model.held()
    held |= {name: float(v) for name, v in fixed.items()}
    free = tuple(name for name in model.names if name not in held)
    _check(model, wavelength, free, files[0].path if len(files) == 1 else f"{len(files)} files")
    per_wavelength = _per_wavelength(model, batch, free_scale)
    spectrum = _spectrum_of(per_wavelength)

    def joint(table: Mapping[str, np.ndarray]) -> tuple[float, FitResult]:
        """The joint fit from the model fitted to ``table``, and its chi-squared."""
        start: dict[str, Any] = _spectrum_fit(model, free, held, wavelength, table)
        if free_scale:
            start["scale"] = 1.0
        if free_theta_offset:  # one goniometer zero: shared by every curve
            start["theta_offset_deg"] = 0.0
        result = fit(
            as_model(model),
            **batch,
            wavelength_nm=wavelength,
            fixed=held,
            shared=free + (("theta_offset_deg",) if free_theta_offset else ()),
            start=start,
            free_scale=free_scale,
            free_theta_offset=free_theta_offset,
            max_steps=max_steps,
        )
        return _sse(model, result, batch, wavelength), result

    minima = [joint(t) for t in [spectrum, *branches(per_wavelength, spectrum)]]
    if all(np.any(result.misfit) for _, result in minima):
        minima += [joint(t) for t in library_tables(model.absorbing, batch, wavelength, len(free))]
    minima.sort(key=lambda m: m[0])
    found = _summarise(model, minima[0][1], batch, wavelength, free, held, spectrum)
    return _with_alternatives(found, minima, batch)


def _spectrum_of(result: FitResult) -> dict[str, np.ndarray]:
    """The per-wavelength fits' (n, k) and their errors (k = 0 for a dielectric's)."""
    zero = np.zeros_like(result["n"])
    k, k_err = (result["k"], result.error("k")) if "k" in result.names else (zero, zero)
    return {"n": result["n"], "n_stderr": result.error("n"), "k": k, "k_stderr": k_err}


def _with_alternatives(
    found: DispersionFit, minima: list[tuple[float, FitResult]], batch: dict[str, Any]
) -> DispersionFit:
    """``found`` (the least chi-squared of ``minima``) with the other minima that the data
    cannot tell from it: within AMBIGUOUS_DELTA (in units of the pooled residual variance
    without absolute sigma), their n or k apart by more than 3 of its 1-sigma bands."""
    dof = max(found.num_points - found.num_parameters, 1)
    unit = 1.0 if np.all(batch["absolute_sigma"]) else found.chi2 / dof
    alternatives: list[dict[str, float]] = []
    for sse, result in minima[1:]:
        values = {name: float(result.values[0, result.names.index(name)]) for name in found.free}
        if sse - found.chi2 < AMBIGUOUS_DELTA * unit and _apart(found, values):
            if all(_apart(found, a, against=values) for a in alternatives):
                alternatives.append(values | {"chi2": float(sse)})
    if not alternatives:
        return found
    w = float(np.median(found.wavelength_nm))
    there = " or ".join(_at(found, a, w) for a in alternatives)
    why = f"ambiguous: these data cannot tell {_at(found, {}, w)} from {there} at {w:g} nm"
    reason = "; ".join(r for r in (found.reason, why) if r)
    return dataclasses.replace(
        found, ambiguous=True, alternatives=tuple(alternatives), reason=reason
    )


def _index(found: DispersionFit, values: Mapping[str, float], w: Any) -> np.ndarray:
    """n + ik of ``found``'s model with ``values`` in place of its coefficients."""
    params = found.coefficients | {k: v for k, v in values.items() if k != "chi2"}
    return np.asarray(found.model(np.atleast_1d(np.asarray(w, float)), params))


def _apart(
    found: DispersionFit, values: Mapping[str, float], against: Mapping[str, float] | None = None
) -> bool:
    """Whether the spectrum of ``values`` lies more than 3 of ``found``'s 1-sigma bands
    from that of ``against`` (default: ``found``'s own) at some wavelength."""
    one = _index(found, values, found.wavelength_nm)
    other = (
        found.n + 1j * found.k if against is None else _index(found, against, found.wavelength_nm)
    )
    n_band = np.maximum(found.n_stderr, 1e-9 * np.abs(found.n))
    k_band = np.maximum(found.k_stderr, 1e-9 * np.abs(found.k) + 1e-12)
    gap = np.maximum(np.abs(one.real - other.real) / n_band, np.abs(one.imag - other.imag) / k_band)
    judged = np.isfinite(gap)
    if not judged.any():  # no band to judge by (NaN error bars): distinct spectra are apart
        return bool(np.any(np.abs(one - other) > 1e-6 * np.abs(other)))
    return bool(gap[judged].max() > 3)


def _at(found: DispersionFit, values: Mapping[str, float], w: float) -> str:
    index = complex(_index(found, values, w)[0])
    return f"n = {index.real:.4g}, k = {index.imag:.3g}"


def _sse(
    model: Dispersion, result: FitResult, batch: dict[str, Any], wavelength: np.ndarray
) -> float:
    """The weighted sum of squared residuals of a joint fit over every point."""
    coefficients = {name: float(result.values[0, result.names.index(name)]) for name in model.names}
    return _weighted_sse(_predicted(model, coefficients, result, batch, wavelength), batch)


def _weighted_sse(predicted: np.ndarray, batch: dict[str, Any]) -> float:
    """Sum of ((R_model - R) / sigma)**2 over the points used (inf if not finite, so that a
    failed fit never wins a comparison)."""
    used = np.isfinite(batch["sigma"])
    r = np.where(used, (predicted - batch["R"]) / np.asarray(batch["sigma"]), 0.0)
    total = float(np.sum(r**2))
    return total if np.isfinite(total) else float("inf")


def _summarise(
    model: Dispersion,
    result: FitResult,
    batch: dict[str, Any],
    wavelength: np.ndarray,
    free: tuple[str, ...],
    held: Mapping[str, float],
    spectrum: dict[str, np.ndarray],
) -> DispersionFit:
    names = result.names
    columns = [names.index(name) for name in free]
    coefficients = {name: float(result.values[0, names.index(name)]) for name in model.names}
    stderr = {name: float(result.stderr[0, names.index(name)]) for name in model.names}
    for name in held:
        stderr[name] = float("nan")
    covariance = np.asarray(result.covariance[0])[np.ix_(columns, columns)]
    predicted = _predicted(model, coefficients, result, batch, wavelength)
    used = np.isfinite(batch["sigma"])
    sse = _weighted_sse(predicted, batch)
    points = int(used.sum())
    scales = len(wavelength) if "scale" in names else 0
    offset = None
    if "theta_offset_deg" in names:
        column = names.index("theta_offset_deg")
        offset = (float(result.values[0, column]), float(result.stderr[0, column]))
    parameters = len(free) + scales + (offset is not None)
    absolute = bool(np.all(batch["absolute_sigma"]))
    aic, bic = _information(sse, points, parameters, absolute)
    dof = max(points - parameters, 1)
    n, n_err, k, k_err = nk_bands(model, coefficients, free, covariance, wavelength)
    return DispersionFit(
        model=model,
        coefficients=coefficients,
        stderr=stderr,
        free=free,
        covariance=covariance,
        chi2=sse,
        chi2_dof=sse / dof if absolute else float("nan"),
        num_points=points,
        num_parameters=parameters,
        aic=float(aic),
        bic=float(bic),
        converged=bool(np.all(result.converged)),
        poorly_determined=bool(np.any(result.poorly_determined)),
        reason=_reason(result, wavelength, _joint_p(sse, dof, absolute), sse / dof),
        wavelength_nm=wavelength,
        n=n,
        n_stderr=n_err,
        k=k,
        k_stderr=k_err,
        spectrum=spectrum,
        result=result,
        theta_deg=np.where(np.isfinite(np.asarray(batch["theta_deg"])), batch["theta_deg"], np.nan),
        residual=np.where(used, np.asarray(batch["R"]) - predicted, np.nan),
        theta_offset=offset,
    )


def _remedy(result: FitResult) -> str:
    """What to try against a misfit: a free scale only where the scale is not free."""
    remedy = "another model, or check sigma"
    if "scale" in result.names and "scale" not in result.fixed:
        return remedy
    return "a free scale (free_scale=True, --free-scale), " + remedy


def _joint_p(sse: float, dof: int, absolute: bool) -> float:
    """The probability of a chi2 above the joint fit's (NaN without absolute sigma)."""
    return float(scipy.special.gammaincc(dof / 2, sse / 2)) if absolute else float("nan")


def _reason(result: FitResult, wavelength: np.ndarray, p: float, chi2_dof: float) -> str:
    """The joint fit's flags in one line: that the model misfits the whole (its chi2), or
    at how many curves it misfits (the worst named), with the fix; then each distinct
    reason of the curves' other flags. The curves' own reasons each carry their numbers,
    so joined they would be one a curve."""
    misfit = np.asarray(result.misfit, bool)
    parts = []
    if p < MISFIT_P:  # NaN compares False
        parts.append(
            f"the model does not describe the data: chi2/dof = {chi2_dof:.3g} over all "
            f"{misfit.size} curves (p = {p:.2g}); try {_remedy(result)}"
        )
    elif misfit.any():
        worst = int(np.argmax(np.where(misfit, np.nan_to_num(result.chi2_dof, nan=0.0), -1.0)))
        parts.append(
            f"the model does not describe the data of {int(misfit.sum())} of {misfit.size} "
            f"curves (the worst at {wavelength[worst]:g} nm: chi2/dof = "
            f"{result.chi2_dof[worst]:.3g}); try {_remedy(result)}"
        )
    for text in np.ravel(result.reason):
        for piece in str(text).split("; "):
            if (piece in VAGUE or piece.startswith("not fitted")) and piece not in parts:
                parts.append(piece)
    return "; ".join(parts)


def _predicted(
    model: Dispersion,
    coefficients: Mapping[str, float],
    result: FitResult,
    batch: dict[str, Any],
    wavelength: np.ndarray,
) -> np.ndarray:
    """The fitted reflectance of every curve, in the layout of ``batch["R"]``."""
    scale = result["scale"] if "scale" in result.names else np.ones(len(wavelength))
    offset = result["theta_offset_deg"][0] if "theta_offset_deg" in result.names else 0.0
    with jax.enable_x64(True):
        params = {name: jnp.asarray(v) for name, v in coefficients.items()}
        cos = incidence_cos(jnp.asarray(batch["theta_deg"]), offset)
        n_i = jnp.asarray(batch["n_i"], jnp.float64)
        program = _reflectance_program(model, batch["polarization"])
        r = program(cos, params, n_i, jnp.asarray(wavelength))
    shape = (-1,) + (1,) * (np.ndim(batch["R"]) - 1)
    out: np.ndarray = np.asarray(r) * np.asarray(scale).reshape(shape)
    return out


@functools.lru_cache(maxsize=32)
def _reflectance_program(model: Dispersion, polarization: str) -> Any:
    """The model's reflectance of every curve (one per wavelength), jitted once per model."""
    engine = as_model(model)

    def one(c: jax.Array, params: Any, n_i: jax.Array, w: jax.Array) -> jax.Array:
        return engine.reflectance(c, params, n_i, polarization, w)

    return jit(jax.vmap(one, in_axes=(0, None, 0, 0)))


# --- the entry point ------------------------------------------------------------------------
def fit_dispersion(
    measurements: Measurements | Sequence[Measurements],
    model: str | Dispersion = "auto",
    *,
    n_i: float | None = None,
    sigma: Any = None,
    fixed: Mapping[str, float] | None = None,
    free_scale: bool = False,
    free_theta_offset: bool = False,
    max_steps: int = 256,
) -> DispersionFit:
    """Fit one dispersion model to every wavelength and angle of one or more files.

    Parameters
    ----------
    measurements
        :func:`fresnel_fit.read_measurements` output, or a list of them (one material:
        every curve shares the coefficients), each curve with its wavelength.
    model
        A :class:`Dispersion`, a name (``"cauchy"``, ``"sellmeier:3"``, ``"drude"``,
        ``"drude-lorentz:3"``, ``"tauc-lorentz:1"``, ...) or ``"auto"``: the candidates of
        ``AUTO_CANDIDATES`` fitted (and, where one is poorly determined without a misfit,
        its form with a term fewer, ``AUTO_SIMPLER``), the one of least BIC kept, and
        ``reason`` says why.
    n_i
        Incident index for every file (default: each file's own).
    sigma
        Standard deviation of every point, replacing the files' (None: theirs).
    fixed
        ``{name: value}``: coefficients held (``wp_eV`` of a Drude–Lorentz model, say).
    free_scale
        Fit a detector scale per curve (each wavelength its own normalisation).
    free_theta_offset
        Fit one angle offset (a goniometer zero) shared by every curve of every file.

    Raises
    ------
    ValueError
        One line: fewer than two wavelengths, more coefficients than wavelengths,
        wavelengths outside the model's range of validity, an unknown name, ``fixed``
        with ``model="auto"``.
    """
    files = [measurements] if isinstance(measurements, Measurements) else list(measurements)
    if not files:
        raise ValueError("measurements: give one file or more")
    options: dict[str, Any] = {"n_i": n_i, "sigma": sigma, "fixed": dict(fixed or {}),
                               "free_scale": free_scale,
                               "free_theta_offset": free_theta_offset,
                               "max_steps": max_steps}  # fmt: skip
    if not (isinstance(model, str) and model.strip().lower() == "auto"):
        chosen = from_spec(model) if isinstance(model, str) else model
        return _one(chosen, files, **options)
    if fixed:  # the candidates' coefficients differ: a held one belongs to one model
        raise ValueError(
            f"fixed: {sorted(fixed)[0]!r} is a coefficient of one model, and model='auto' "
            "compares several; name the model to hold its coefficients"
        )
    return _auto(files, options)


def _auto(files: list[Measurements], options: dict[str, Any]) -> DispersionFit:
    fits: list[tuple[str, DispersionFit]] = []
    table: list[dict[str, Any]] = []
    errors = []

    def attempt(spec: str) -> None:
        try:
            found = _one(from_spec(spec), files, **options)
        except ValueError as error:
            errors.append(str(error))
            table.append({"dispersion": spec, "error": str(error)})
            return
        fits.append((spec, found))
        table.append(
            {"dispersion": spec, "chi2_dof": _finite_or_none(found.chi2_dof), "aic": found.aic,
             "bic": found.bic, "converged": found.converged, "misfit": found.misfit,
             "poorly_determined": found.poorly_determined}
        )  # fmt: skip

    for spec in AUTO_CANDIDATES:
        attempt(spec)
    for spec, found in sorted(fits, key=lambda pair: pair[1].bic):
        if _may_win_simpler(spec, found, fits):
            attempt(AUTO_SIMPLER[spec])
    usable = [(s, f) for s, f in fits if f.converged] or fits
    if not usable:
        raise ValueError(errors[0] if errors else "auto: no candidate model could be fitted")
    spec, best = min(usable, key=lambda pair: pair[1].bic)
    others = ", ".join(f"{s} {f.bic:.1f}" for s, f in usable if s != spec)
    refused = [f"{row['dispersion']}: {row['error']}" for row in table if "error" in row]
    if others:
        why = f"auto: {spec} has the least BIC, {best.bic:.1f} (against {others})"
        # every candidate is accounted for: one left out of the comparison says why
        unconverged = [s for s, f in fits if not f.converged] if len(usable) < len(fits) else []
        if unconverged:
            why += f"; {', '.join(unconverged)} did not converge"
        if refused:
            why += f"; not fitted: {'; '.join(refused)}"
    else:  # no comparison was made: say so, and why the first other was not fitted
        more = f"; and {len(refused) - 1} more" if len(refused) > 1 else ""
        why = f"auto: {spec} is the only candidate fitted" + (
            f" ({refused[0]}{more})" if refused else ""
        )
    reason = "; ".join(r for r in (best.reason, why) if r)
    return dataclasses.replace(best, reason=reason, comparison=tuple(table))


def _may_win_simpler(spec: str, found: DispersionFit, fits: list[tuple[str, Any]]) -> bool:
    """Whether the form of ``spec`` with a term fewer is worth fitting: ``found`` describes
    the data but is poorly determined, and the simpler form could still have the least BIC.
    Its chi-squared is no less (it is nested in ``spec``'s), its penalty less by ln(points)
    a coefficient dropped."""
    if spec not in AUTO_SIMPLER or not found.poorly_determined or found.misfit:
        return False
    least = min((f.bic for _, f in fits if f.converged), default=np.inf)
    dropped = _free_count(spec) - _free_count(AUTO_SIMPLER[spec])
    return bool(found.bic - dropped * np.log(max(found.num_points, 1)) < least)


def _free_count(spec: str) -> int:
    """The coefficients a fit of ``spec`` frees by default (those it does not hold)."""
    model = from_spec(spec)
    return len(model.names) - len(model.held())
