"""Will an approximation look wrong? Perceptual error over angle, and renderer parameters
fitted where they matter.

The exact colour of a reflection at each angle (every wavelength reflected exactly, then
integrated against the illuminant: :mod:`._colour`) is compared with a renderer model's RGB
reflectance by CIEDE2000 (colour-science), as colours reflected from the illuminant's
white (L* = 100 for a perfect reflector), and by the absolute error per channel. Angles from
0 to 90 degrees; the mean is cosine weighted (the hemisphere's projected solid angle,
``cos theta sin theta d theta``), the share of the light reflected towards a viewer that
each angle carries.

Renderer models (``cos`` the cosine of the angle, RGB triples per channel):

* ``"schlick"``: ``F0 + (1 - F0)(1 - cos)**5`` (params ``f0``);
* ``"f82"``: the F82-tint model of Adobe's Standard Material and OpenPBR (params ``f0``,
  ``f82_tint``; :func:`fresnel_fit.schlick_f82`);
* ``"generalized_schlick"``: MaterialX's ``generalized_schlick_bsdf`` without its F82 term,
  ``color0 + (color90 - color0)(1 - cos)**exponent`` (params ``color0``, ``color90``,
  ``exponent``).

Matched parameters are the usual ones: ``F0`` the exact colour at normal incidence (clipped
to [0, 1]), the tint exact at ``cos = 1/7``, ``color90 = 1`` and ``exponent = 5``.
:func:`fit_renderer_params` instead minimises the angle-integrated error, within the
renderers' ranges (colours in [0, 1], the exponent in [0.5, 20]).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import jax
import numpy as np
import scipy.optimize

from ._approx import MU_BAR, schlick_f82
from ._colour import COLOURSPACES, GRID_NM, colour_matrix, colour_science, rgb_reflectance
from ._schlick import schlick

__all__ = [
    "APPEARANCE_MODELS",
    "AppearanceError",
    "RendererParams",
    "appearance_error",
    "fit_renderer_params",
]

APPEARANCE_MODELS = ("schlick", "f82", "generalized_schlick")
METRICS = ("delta_e", "reflectance")
#: The model's parameters, each an RGB triple but the exponent, and their ranges.
PARAMETERS: dict[str, tuple[tuple[str, int, float, float], ...]] = {
    "schlick": (("f0", 3, 0.0, 1.0),),
    "f82": (("f0", 3, 0.0, 1.0), ("f82_tint", 3, 0.0, 1.0)),
    "generalized_schlick": (
        ("color0", 3, 0.0, 1.0),
        ("color90", 3, 0.0, 1.0),
        ("exponent", 1, 0.5, 20.0),
    ),
}
#: The fit's budget of residual evaluations (each Jacobian is one more).
MAX_EVALUATIONS = 600
#: Angles compared: 0 to 90 degrees in half-degree steps.
THETA_DEG = np.linspace(0.0, 90.0, 181)


# --- the exact colour and the models -----------------------------------------------------------
def _exact_rgb(
    theta_deg: np.ndarray,
    wavelength_nm: Any,
    n: Any,
    k: Any,
    stack: Any,
    n_i: float,
    colourspace: str,
    illuminant: str,
) -> np.ndarray:
    """Linear RGB reflectance at each angle, ``(angles, 3)``: of a medium's spectral n, k, or
    of a stack (its media over 380-780 nm)."""
    with jax.enable_x64(True):
        if stack is None:
            rgb = rgb_reflectance(
                wavelength_nm, n, k, theta_deg, n_i=n_i, colourspace=colourspace,
                illuminant=illuminant,
            )  # fmt: skip
            return np.asarray(rgb)
        cos = np.cos(np.radians(theta_deg))[:, None]
        spectrum = np.asarray(stack.reflectance(cos, GRID_NM))  # (angles, wavelengths)
    result: np.ndarray = spectrum @ colour_matrix(colourspace, illuminant).T
    return result


def model_rgb(model: str, params: Mapping[str, Any], cos: np.ndarray) -> np.ndarray:
    """The renderer model's RGB reflectance at each cosine, ``(angles, 3)``."""
    c = np.asarray(cos, float)[:, None]
    with jax.enable_x64(True):
        if model == "schlick":
            out = schlick(c, np.asarray(params["f0"], float))
        elif model == "f82":
            out = schlick_f82(c, np.asarray(params["f0"], float), np.asarray(params["f82_tint"]))
        else:
            c0, c90 = (np.asarray(params[key], float) for key in ("color0", "color90"))
            weight = np.clip(1 - c, 0.0, 1.0) ** float(np.asarray(params["exponent"]).reshape(()))
            return np.asarray(c0 + (c90 - c0) * weight)
        return np.asarray(out)


def _matched(model: str, exact_at: Any) -> dict[str, np.ndarray]:
    """The usual parameters from the exact colour at an angle (``exact_at(theta_deg)``)."""
    f0 = np.clip(exact_at(0.0), 0.0, 1.0)
    if model == "schlick":
        return {"f0": f0}
    if model == "f82":
        theta_bar = math.degrees(math.acos(MU_BAR))
        with jax.enable_x64(True):
            tint = exact_at(theta_bar) / np.asarray(schlick(MU_BAR, f0))
        return {"f0": f0, "f82_tint": np.maximum(tint, 0.0)}
    return {"color0": f0, "color90": np.ones(3), "exponent": np.array(5.0)}


# --- the error -----------------------------------------------------------------------------
def _lab(rgb: np.ndarray, colourspace: str) -> np.ndarray:
    colour = colour_science()

    space = colour.RGB_COLOURSPACES[colourspace]
    xyz = colour.RGB_to_XYZ(rgb, space, illuminant=space.whitepoint)
    return np.asarray(colour.XYZ_to_Lab(xyz, space.whitepoint))


def _delta_e(approx: np.ndarray, exact_lab: np.ndarray, colourspace: str) -> np.ndarray:
    colour = colour_science()

    return np.asarray(colour.delta_E(_lab(approx, colourspace), exact_lab, method="CIE 2000"))


def _weights(theta_deg: np.ndarray) -> np.ndarray:
    """Trapezoid weights of ``cos sin d theta`` over the angles, summing to 1."""
    t = np.radians(theta_deg)
    density = np.cos(t) * np.sin(t)
    w = np.zeros_like(t)
    step = np.diff(t)
    w[:-1] += 0.5 * step * density[:-1]
    w[1:] += 0.5 * step * density[1:]
    total = w.sum()
    return w / total if total > 0 else np.full(t.shape, 1.0 / t.size)


@dataclasses.dataclass(frozen=True)
class AppearanceError:
    """How far a renderer model's colour is from the exact one, over angle.

    Attributes
    ----------
    model, params
        The model and the parameters compared (``{name: RGB triple or number}``).
    max_delta_e, max_delta_e_theta_deg, mean_delta_e
        The largest CIEDE2000 difference, where it occurs, and its cosine-weighted mean.
    max_abs_error, max_abs_error_theta_deg
        Per channel (R, G, B) the largest |model - exact| in linear RGB, and where.
    theta_deg, delta_e, exact_rgb, model_rgb
        Every angle compared, with the difference and both colours there.
    """

    model: str
    params: dict[str, np.ndarray]
    max_delta_e: float
    max_delta_e_theta_deg: float
    mean_delta_e: float
    max_abs_error: np.ndarray
    max_abs_error_theta_deg: np.ndarray
    theta_deg: np.ndarray
    delta_e: np.ndarray
    exact_rgb: np.ndarray
    model_rgb: np.ndarray

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures (no per-angle arrays)."""
        return {
            "model": self.model,
            "params": {k: np.asarray(v).tolist() for k, v in self.params.items()},
            "max_delta_e": self.max_delta_e,
            "max_delta_e_theta_deg": self.max_delta_e_theta_deg,
            "mean_delta_e": self.mean_delta_e,
            "max_abs_error": self.max_abs_error.tolist(),
            "max_abs_error_theta_deg": self.max_abs_error_theta_deg.tolist(),
        }


def _error(
    model: str,
    params: Mapping[str, Any],
    theta: np.ndarray,
    exact: np.ndarray,
    exact_lab: np.ndarray,
    colourspace: str,
) -> AppearanceError:
    approx = model_rgb(model, params, np.cos(np.radians(theta)))
    delta_e = _delta_e(approx, exact_lab, colourspace)
    error = np.abs(approx - exact)
    worst = np.argmax(error, axis=0)
    return AppearanceError(
        model=model,
        params={k: np.asarray(v, float) for k, v in params.items()},
        max_delta_e=float(delta_e.max()),
        max_delta_e_theta_deg=float(theta[int(np.argmax(delta_e))]),
        mean_delta_e=float(np.sum(_weights(theta) * delta_e)),
        max_abs_error=error[worst, np.arange(3)],
        max_abs_error_theta_deg=theta[worst],
        theta_deg=theta,
        delta_e=delta_e,
        exact_rgb=exact,
        model_rgb=approx,
    )


class _Target:
    """The exact colours one comparison is made against, computed once."""

    def __init__(
        self,
        wavelength_nm: Any,
        n: Any,
        k: Any,
        stack: Any,
        n_i: float,
        colourspace: str,
        illuminant: str,
        theta_deg: Any,
    ) -> None:
        if colourspace not in COLOURSPACES:
            raise ValueError(
                f"colourspace must be one of {', '.join(COLOURSPACES)}, got {colourspace!r}"
            )
        given = [x is not None for x in (wavelength_nm, n)]
        if stack is not None and any(given):
            raise ValueError("give either wavelength_nm, n and k, or stack=, not both")
        if stack is None and not all(given):
            raise ValueError("give wavelength_nm and n (and k) of the medium, or stack=")
        self.theta = THETA_DEG if theta_deg is None else np.asarray(theta_deg, float).reshape(-1)
        if not np.all((self.theta >= 0) & (self.theta <= 90)):
            raise ValueError("theta_deg: every angle must lie in [0, 90]")
        k = 0.0 if k is None else k
        self.colourspace = colourspace
        args = (wavelength_nm, n, k, stack, n_i, colourspace, illuminant)
        self.exact = _exact_rgb(self.theta, *args)
        self.exact_lab = _lab(self.exact, colourspace)
        self.at = lambda theta_deg: _exact_rgb(np.array([theta_deg]), *args)[0]

    def error(self, model: str, params: Mapping[str, Any]) -> AppearanceError:
        return _error(model, params, self.theta, self.exact, self.exact_lab, self.colourspace)


def _check_model(model: str) -> None:
    if model not in APPEARANCE_MODELS:
        raise ValueError(f"model must be one of {', '.join(APPEARANCE_MODELS)}, got {model!r}")


def appearance_error(
    wavelength_nm: Any = None,
    n: Any = None,
    k: Any = None,
    *,
    model: str = "f82",
    params: Mapping[str, Any] | None = None,
    stack: Any = None,
    n_i: float = 1.0,
    colourspace: str = "sRGB",
    illuminant: str = "D65",
    theta_deg: Any = None,
) -> AppearanceError:
    """The colour difference (CIEDE2000) and per-channel error of a renderer model against
    the exact reflection of a medium's spectral ``n + ik`` (or of a coated surface,
    ``stack=``), over angle (module docstring).

    Parameters
    ----------
    wavelength_nm, n, k
        The medium's spectrum (``k`` default 0), interpolated onto 380-780 nm.
    model
        ``"schlick"``, ``"f82"`` or ``"generalized_schlick"``.
    params
        The model's parameters (``{"f0": rgb, "f82_tint": rgb}``, ...); default the matched
        ones (module docstring).
    stack
        A :class:`fresnel_fit.Stack` instead of ``n, k``: its reflectance over 380-780 nm.
    n_i, colourspace, illuminant
        The incident index, ``"sRGB"`` or ``"ACEScg"``, and a colour-science illuminant.
    theta_deg
        The angles compared (default 0-90 in half-degree steps).

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> gold = ff.materials.load("gold")
    >>> err = ff.appearance_error(gold.wavelength_nm, gold.n, gold.k, model="schlick")
    >>> err.max_delta_e > ff.appearance_error(gold.wavelength_nm, gold.n, gold.k).max_delta_e
    True
    """
    _check_model(model)
    target = _Target(wavelength_nm, n, k, stack, n_i, colourspace, illuminant, theta_deg)
    chosen = _matched(model, target.at) if params is None else _checked_params(model, params)
    return target.error(model, chosen)


def _checked_params(model: str, params: Mapping[str, Any]) -> dict[str, np.ndarray]:
    expected = [name for name, *_ in PARAMETERS[model]]
    if sorted(params) != sorted(expected):
        raise ValueError(
            f"params: the {model} model takes {', '.join(expected)}, got {sorted(params)}"
        )
    out = {}
    for name, size, _, _ in PARAMETERS[model]:
        value = np.asarray(params[name], float).reshape(-1)
        if value.size != size or not np.all(np.isfinite(value)):
            raise ValueError(
                f"params[{name!r}]: expected {size} finite number(s), got {params[name]!r}"
            )
        out[name] = value if size > 1 else value.reshape(())
    return out


# --- fitted parameters ----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class RendererParams:
    """A renderer model's parameters fitted to a medium's exact colour over angle.

    Attributes
    ----------
    model, metric
        What was fitted, and what it minimised: the cosine-weighted mean of the squared
        CIEDE2000 (``"delta_e"``) or of the squared per-channel error (``"reflectance"``).
    params
        The fitted parameters (``{name: RGB triple or number}``), within the renderers'
        ranges.
    error, matched
        :class:`AppearanceError` of the fitted and of the matched parameters.
    converged
        Whether the optimiser reported convergence.
    """

    model: str
    metric: str
    params: dict[str, np.ndarray]
    error: AppearanceError
    matched: AppearanceError
    converged: bool

    def summary(self) -> dict[str, Any]:
        return {
            "model": self.model,
            "metric": self.metric,
            "params": {k: np.asarray(v).tolist() for k, v in self.params.items()},
            "fitted": self.error.summary(),
            "matched": self.matched.summary(),
            "converged": self.converged,
        }


def _pack(model: str, params: Mapping[str, Any]) -> np.ndarray:
    return np.concatenate(
        [np.asarray(params[name], float).reshape(-1) for name, *_ in PARAMETERS[model]]
    )


def _unpack(model: str, x: np.ndarray) -> dict[str, np.ndarray]:
    out, at = {}, 0
    for name, size, _, _ in PARAMETERS[model]:
        out[name] = x[at : at + size] if size > 1 else x[at].reshape(())
        at += size
    return out


def fit_renderer_params(
    wavelength_nm: Any = None,
    n: Any = None,
    k: Any = None,
    *,
    model: str = "f82",
    metric: str = "delta_e",
    stack: Any = None,
    n_i: float = 1.0,
    colourspace: str = "sRGB",
    illuminant: str = "D65",
    theta_deg: Any = None,
) -> RendererParams:
    """A renderer model's parameters minimising its angle-integrated error against the exact
    colour (arguments as :func:`appearance_error`), from the matched ones.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> cu = ff.materials.load("copper")
    >>> fit = ff.fit_renderer_params(cu.wavelength_nm, cu.n, cu.k, model="f82")
    >>> fit.error.mean_delta_e <= fit.matched.mean_delta_e
    True
    """
    _check_model(model)
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {', '.join(METRICS)}, got {metric!r}")
    target = _Target(wavelength_nm, n, k, stack, n_i, colourspace, illuminant, theta_deg)
    matched = target.error(model, _matched(model, target.at))
    lower = np.concatenate([np.full(s, lo) for _, s, lo, _ in PARAMETERS[model]])
    upper = np.concatenate([np.full(s, hi) for _, s, _, hi in PARAMETERS[model]])
    root_w = np.sqrt(_weights(target.theta))
    cos = np.cos(np.radians(target.theta))

    def residuals(rows: np.ndarray) -> np.ndarray:
        """The weighted residuals of each row of parameters, ``(rows, residuals)``: one
        colour-difference call for all of them (a Jacobian's columns at once)."""
        approx = np.stack([model_rgb(model, _unpack(model, x), cos) for x in rows])
        if metric == "delta_e":
            exact = np.broadcast_to(target.exact_lab, approx.shape)
            out: np.ndarray = root_w * _delta_e(approx, exact, target.colourspace)
        else:
            out = (root_w[:, None] * (approx - target.exact)).reshape(len(rows), -1)
        return out

    def jacobian(x: np.ndarray) -> np.ndarray:
        """Forward differences, stepping inwards at an upper bound (a colour above 1 is
        outside the models' domain)."""
        step = 1e-6 * np.maximum(np.abs(x), 1.0)
        step = np.where(x + step > upper, -step, step)
        both = residuals(np.vstack([x[None, :], x + np.diag(step)]))
        columns: np.ndarray = ((both[1:] - both[0]) / step[:, None]).T
        return columns

    start = np.clip(_pack(model, matched.params), lower, upper)
    # The mean colour difference is flat near its minimum, where the solver crawls: a step
    # that lowers the cost (the mean squared ΔE00) by under 1e-4 of itself moves the rms
    # ΔE00 by under 5e-5 of itself, invisible (a just-noticeable difference is about 1), so
    # the fit stops there (ftol) rather than at max_nfev.
    found = scipy.optimize.least_squares(
        lambda x: residuals(x[None, :])[0], start, jac=jacobian, bounds=(lower, upper),
        x_scale="jac", ftol=1e-4, xtol=1e-6, max_nfev=MAX_EVALUATIONS,
    )  # fmt: skip
    fitted = target.error(model, _unpack(model, found.x))
    return RendererParams(
        model=model,
        metric=metric,
        params=fitted.params,
        error=fitted,
        matched=matched,
        converged=bool(found.status > 0),
    )
