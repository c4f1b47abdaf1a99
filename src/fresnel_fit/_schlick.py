"""Schlick's approximation to Fresnel reflectance.

Schlick, C. (1994). "An Inexpensive BRDF Model for Physically-based Rendering".
*Computer Graphics Forum* 13(3), 233-246, eq. 24:

    F(theta) = f0 + (f90 - f0) (1 - cos theta)**5

``f0`` is the reflectance at normal incidence and ``f90`` (default 1) at grazing
incidence. It is exact at ``cos theta = 1`` by construction; how far it is from the exact
equations elsewhere is the subject of :func:`fresnel_fit.schlick_error` (a later module).
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from ._compile import jit
from ._safe import as_float, clamp_cos

__all__ = ["schlick"]


def schlick_weight(cos_theta: Array) -> Array:
    """``(1 - cos theta)**5`` with ``cos theta`` clamped to ``[0, 1]``."""
    m = 1 - clamp_cos(cos_theta)
    m2 = m * m
    return m2 * m2 * m


def best_f0(
    cos_theta: ArrayLike,
    reflectance: ArrayLike,
    *,
    f90: ArrayLike = 1.0,
    weight: ArrayLike = 1.0,
    axis: int | None = -1,
) -> Array:
    """The F0 whose Schlick curve fits ``reflectance`` best in weighted least squares.

    Schlick is linear in F0, ``R = f0 (1 - w) + f90 w`` with ``w = (1 - cos)**5``, so the
    optimum is closed-form, ``sum(W b (R - f90 w)) / sum(W b**2)`` with ``b = 1 - w`` and
    ``W = weight**2``, summed along ``axis``; clipped to ``[0, 1]``.
    """
    w = schlick_weight(jnp.asarray(cos_theta))
    basis = 1 - w
    w2 = jnp.asarray(weight) ** 2
    target = jnp.asarray(reflectance) - f90 * w
    f0 = jnp.sum(w2 * basis * target, axis=axis) / jnp.sum(w2 * basis * basis, axis=axis)
    return jnp.clip(f0, 0.0, 1.0)


@jit
def schlick(cos_theta: ArrayLike, f0: ArrayLike, f90: ArrayLike = 1.0) -> Array:
    """Schlick's approximation ``f0 + (f90 - f0)(1 - cos theta)**5``.

    Parameters
    ----------
    cos_theta
        Cosine of the angle between the view (or light) direction and the half vector or
        normal, clamped to ``[0, 1]``.
    f0
        Reflectance at normal incidence, in ``[0, 1]``; any shape that broadcasts (an RGB
        triple on the last axis, for instance).
    f90
        Reflectance at grazing incidence, in ``[0, 1]``, default 1.

    Returns
    -------
    Array
        The approximate reflectance, broadcast over the inputs, in their floating dtype;
        NaN where ``f0`` or ``f90`` lies outside ``[0, 1]``.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> round(float(ff.schlick(0.5, 0.04)), 6)  # 60 degrees, glass-like F0
    0.07
    >>> float(ff.schlick(0.0, 0.04))
    1.0
    """
    c, f0_, f90_ = as_float(cos_theta, f0, f90)
    reflectance = f0_ + (f90_ - f0_) * schlick_weight(c)
    valid = (f0_ >= 0) & (f0_ <= 1) & (f90_ >= 0) & (f90_ <= 1)
    return jnp.where(valid, reflectance, jnp.nan)
