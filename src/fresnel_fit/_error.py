"""How wrong an approximation is against the exact Fresnel equations, over angle.

:func:`schlick_error` evaluates an approximation and the exact model on a grid of angles,
for every material of a batch in one compiled call, and reports the maximum absolute and
relative errors with the angles where they occur, the rms error over the grid and the
cosine-weighted hemispherical mean error. Errors are computed in float64 whatever the
caller's JAX settings (which are left unchanged); the report holds numpy arrays.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ._approx import f82_tint_from_nk, schlick_f82
from ._compile import jit
from ._conductor import conductor_sp
from ._dielectric import POLARIZATIONS, select_polarization
from ._pbr import f0_from_ior
from ._schlick import best_f0, schlick_weight

__all__ = ["APPROXIMATIONS", "ErrorReport", "schlick_error"]

#: The approximations :func:`schlick_error` knows by name.
APPROXIMATIONS = ("schlick", "schlick_fit", "f82", "dielectric")
#: Default angle grid: 0 to 90 degrees in steps of 0.05 degrees.
DEFAULT_THETA_DEG = np.linspace(0.0, 90.0, 1801)
#: Materials per compiled chunk (bounds memory for whole (n, k) planes).
_CHUNK = 2048

#: User models: ``fn(cos_theta, n, k, n_i) -> R``, traceable by JAX.
Approximation = Callable[[Array, Array, Array, Array], Array]


#: The per-material results of the compiled report, in the order it packs them.
_FIELDS = (
    "f0",
    "f82_tint",
    "max_abs_error",
    "max_abs_error_theta_deg",
    "max_rel_error",
    "max_rel_error_theta_deg",
    "rms_error",
    "hemispherical_error",
    "hemispherical_bias",
)


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=["n", "k", "n_i", *_FIELDS],
    meta_fields=["model", "polarization"],
)
@dataclasses.dataclass(frozen=True)
class ErrorReport:
    """Error of an approximation against the exact model, per material (batch shape).

    Attributes
    ----------
    model, polarization
        What was judged, against the exact ``polarization`` reflectance.
    n, k, n_i
        The materials (broadcast to the batch shape).
    f0
        The F0 the approximation used: from the index for ``"schlick"`` and ``"f82"``, the
        least-squares best over the angle grid for ``"schlick_fit"``, the model's value at
        normal incidence otherwise.
    f82_tint
        The tint used by ``"f82"`` (from :func:`f82_tint_from_nk`); NaN for other models.
    max_abs_error, max_abs_error_theta_deg
        ``max |R_approx - R_exact|`` over the grid and the angle (degrees) where it occurs.
    max_rel_error, max_rel_error_theta_deg
        ``max |R_approx - R_exact| / R_exact`` and its angle; ``inf`` where the exact
        reflectance is 0 and the approximation is not (p light at Brewster's angle).
    rms_error
        Root-mean-square of ``R_approx - R_exact`` over the grid points.
    hemispherical_error
        Cosine-weighted mean of ``|R_approx - R_exact|`` over the grid's range of angles,
        ``int |dR| cos sin dtheta / int cos sin dtheta`` (trapezoidal): the error in light
        reflected from a uniformly lit hemisphere (all of it for the default 0-90 grid).
    hemispherical_bias
        The same weighting of the signed error: the error of the directional-hemispherical
        albedo (positive where the approximation reflects too much).
    """

    model: str
    polarization: str
    n: np.ndarray
    k: np.ndarray
    n_i: np.ndarray
    f0: np.ndarray
    f82_tint: np.ndarray
    max_abs_error: np.ndarray
    max_abs_error_theta_deg: np.ndarray
    max_rel_error: np.ndarray
    max_rel_error_theta_deg: np.ndarray
    rms_error: np.ndarray
    hemispherical_error: np.ndarray
    hemispherical_bias: np.ndarray

    def as_dict(self) -> dict[str, Any]:
        """Every field, with arrays of shape ``()`` as Python floats (for JSON)."""
        out: dict[str, Any] = {"model": self.model, "polarization": self.polarization}
        for field in dataclasses.fields(self):
            if field.name in out:
                continue
            value = np.asarray(getattr(self, field.name))
            out[field.name] = float(value) if value.ndim == 0 else value.tolist()
        return out


def _exact(c: Array, n: Array, k: Array, n_i: Array, polarization: str) -> Array:
    return select_polarization(*conductor_sp(c, n, k, n_i), polarization)


def _report_one(
    model: str | Approximation,
    polarization: str,
    theta: Array,
    cos: Array,
    hemi_weight: Array,
    material: Array,
) -> Array:
    n, k, n_i = material[0], material[1], material[2]
    exact = _exact(cos, n, k, n_i, polarization)
    f0 = f0_from_ior(n, k, n_i=n_i)
    weight = schlick_weight(cos)
    tint = jnp.asarray(jnp.nan, cos.dtype)
    if model == "schlick":
        approx = f0 + (1 - f0) * weight
    elif model == "schlick_fit":  # linear least squares in F0, clipped to [0, 1]
        f0 = best_f0(cos, exact)
        approx = f0 + (1 - f0) * weight
    elif model == "f82":
        tint = f82_tint_from_nk(n, k, n_i=n_i)
        approx = schlick_f82(cos, f0, tint)
    elif model == "dielectric":  # the exact model without absorption
        approx = _exact(cos, n, jnp.zeros_like(k), n_i, polarization)
    else:
        assert callable(model)
        approx = jnp.broadcast_to(model(cos, n, k, n_i), cos.shape).astype(cos.dtype)
        f0 = approx[jnp.argmax(cos)]
    diff = approx - exact
    abs_err = jnp.abs(diff)
    zero = exact == 0
    rel = jnp.where(
        zero, jnp.where(abs_err == 0, 0.0, jnp.inf), abs_err / jnp.where(zero, 1, exact)
    )
    i_abs = jnp.argmax(abs_err)
    i_rel = jnp.argmax(rel)
    return jnp.stack(
        [
            f0,
            tint,
            abs_err[i_abs],
            theta[i_abs],
            rel[i_rel],
            theta[i_rel],
            jnp.sqrt(jnp.mean(diff * diff)),
            jnp.sum(hemi_weight * abs_err),
            jnp.sum(hemi_weight * diff),
        ]
    )


@jit(static_argnums=(0, 1))
def _report_batch(
    model: str | Approximation, polarization: str, theta_deg: Array, materials: Array
) -> Array:
    theta = jnp.radians(theta_deg)
    cos = jnp.cos(theta)
    # Trapezoidal weights of int f cos sin dtheta over the grid, normalised to sum to 1.
    density = cos * jnp.sin(theta)
    step = jnp.diff(theta)
    trapezoid = jnp.zeros_like(theta).at[:-1].add(0.5 * step).at[1:].add(0.5 * step)
    hemi = density * trapezoid
    hemi = hemi / jnp.sum(hemi)
    one = functools.partial(_report_one, model, polarization, theta_deg, cos, hemi)
    result: Array = jax.lax.map(one, materials, batch_size=_CHUNK)
    return result


def schlick_error(
    n: Any,
    k: Any = 0.0,
    *,
    n_i: Any = 1.0,
    model: str | Approximation = "schlick",
    polarization: str = "unpolarized",
    theta_deg: Any = None,
) -> ErrorReport:
    """Error of an approximation to Fresnel reflectance against the exact equations.

    Parameters
    ----------
    n, k
        Complex index ``n + ik`` of the material (``n > 0``, ``k >= 0``); any shapes that
        broadcast together with ``n_i``: a spectrum or a whole ``(n, k)`` plane is one
        call.
    n_i
        Index of the incident medium (``> 0``).
    model
        ``"schlick"`` (F0 from the index), ``"schlick_fit"`` (the F0 that minimises the
        squared error over the angle grid), ``"f82"`` (:func:`schlick_f82` with
        :func:`f82_tint_from_nk`), ``"dielectric"`` (the exact model with ``k`` dropped),
        or a callable ``fn(cos_theta, n, k, n_i) -> R`` that JAX can trace.
    polarization
        The exact reflectance judged against: ``"unpolarized"``, ``"s"`` or ``"p"``.
    theta_deg
        Angles in degrees within ``[0, 90]``, at least two, increasing; default 0 to 90
        in 0.05 degree steps.

    Returns
    -------
    ErrorReport
        Fields of the batch shape (module docstring).

    Raises
    ------
    ValueError
        Naming the parameter: ``n <= 0``, ``k < 0``, ``n_i <= 0``, non-finite values, an
        unknown model or polarization, or a bad angle grid.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> glass = ff.schlick_error(1.5)
    >>> round(float(glass.max_abs_error), 4), round(float(glass.max_abs_error_theta_deg))
    (0.0357, 85)
    """
    if isinstance(model, str) and model not in APPROXIMATIONS:
        raise ValueError(
            f"model must be one of {', '.join(map(repr, APPROXIMATIONS))} or a callable, "
            f"got {model!r}"
        )
    if polarization not in POLARIZATIONS:
        raise ValueError(
            f"polarization must be one of {', '.join(map(repr, POLARIZATIONS))}, "
            f"got {polarization!r}"
        )
    theta = DEFAULT_THETA_DEG if theta_deg is None else np.asarray(theta_deg, np.float64)
    if theta.ndim != 1 or theta.size < 2:
        raise ValueError(f"theta_deg: expected a 1-d grid of at least 2 angles, got {theta.shape}")
    if not (np.all(np.isfinite(theta)) and np.all((theta >= 0) & (theta <= 90))):
        raise ValueError("theta_deg: every angle must lie in [0, 90] degrees")
    if np.any(np.diff(theta) <= 0):
        raise ValueError("theta_deg: angles must be strictly increasing")
    arrays = np.broadcast_arrays(*(np.asarray(x, np.float64) for x in (n, k, n_i)))
    for name, value in zip(("n", "k", "n_i"), arrays, strict=True):
        ok = value >= 0 if name == "k" else value > 0
        if not np.all(np.isfinite(value)) or not np.all(ok):
            need = "finite and >= 0" if name == "k" else "finite and > 0"
            raise ValueError(f"{name}: every value must be {need}")
    shape = arrays[0].shape
    materials = np.stack([a.reshape(-1) for a in arrays], axis=-1)
    with jax.enable_x64(True):
        out = np.asarray(_report_batch(model, polarization, theta, materials))
    fields = {name: out[:, i].reshape(shape) for i, name in enumerate(_FIELDS)}
    for name in ("max_abs_error_theta_deg", "max_rel_error_theta_deg"):  # grid values, exactly
        fields[name] = theta[np.searchsorted(theta, fields[name] - 1e-9)].reshape(shape)
    name = model if isinstance(model, str) else getattr(model, "__name__", "callable")
    return ErrorReport(
        model=name, polarization=polarization, n=arrays[0], k=arrays[1], n_i=arrays[2], **fields
    )
