"""Index <-> F0 conversions and the PBR metallic workflow.

The metallic workflow is the convention of the Disney principled BRDF (Burley 2012,
"Physically-Based Shading at Disney", §5.3), Unreal Engine 4 (Karis 2013, "Real Shading in
Unreal Engine 4") and Godot: a dielectric has a grey F0 of about 0.04 and a white-free
diffuse lobe coloured by ``base_color``; a metal has F0 = ``base_color`` and no diffuse
lobe; ``metallic`` blends the two linearly.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from ._compile import jit
from ._safe import as_float, safe_sqrt
from ._schlick import schlick

__all__ = [
    "diffuse_color",
    "energy_split",
    "f0_from_ior",
    "ior_from_f0",
    "metallic_f0",
]


def _in_unit(*xs: Array) -> Array:
    ok = jnp.asarray(True)
    for x in xs:
        ok = ok & (x >= 0) & (x <= 1)
    return ok


@jit
def f0_from_ior(n: ArrayLike, k: ArrayLike = 0.0, *, n_i: ArrayLike = 1.0) -> Array:
    """Reflectance at normal incidence of an interface ``n_i | n + ik``.

    ``F0 = ((n - n_i)**2 + k**2) / ((n + n_i)**2 + k**2)`` (Born & Wolf, §14.2, eq. 17 at
    normal incidence). NaN for ``n <= 0``, ``k < 0`` or ``n_i <= 0``.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> round(float(ff.f0_from_ior(1.5)), 6)
    0.04
    >>> round(float(ff.f0_from_ior(1.5, n_i=1.33)), 6)  # glass under water
    0.003608
    """
    n_, k_, n_i_ = as_float(n, k, n_i)
    k2 = k_ * k_
    f0 = ((n_ - n_i_) ** 2 + k2) / ((n_ + n_i_) ** 2 + k2)
    return jnp.where((n_ > 0) & (k_ >= 0) & (n_i_ > 0), f0, jnp.nan)


@jit
def ior_from_f0(f0: ArrayLike, *, n_i: ArrayLike = 1.0) -> Array:
    """Dielectric index that gives reflectance ``f0`` at normal incidence.

    ``n = n_i (1 + sqrt(f0)) / (1 - sqrt(f0))``, the inverse of :func:`f0_from_ior` at
    ``k = 0`` on the root ``n >= n_i`` (the other root is ``n_i**2 / n``).
    ``f0 = 1`` gives ``inf`` (a perfect mirror has no finite dielectric index); ``f0``
    outside ``[0, 1]`` or ``n_i <= 0`` gives NaN. The gradient is zero, not infinite, at
    ``f0 = 0`` and ``f0 = 1``.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> round(float(ff.ior_from_f0(0.04)), 6)
    1.5
    """
    f0_, n_i_ = as_float(f0, n_i)
    root = safe_sqrt(f0_)
    mirror = f0_ == 1
    n = n_i_ * (1 + root) / jnp.where(mirror, 1, 1 - root)
    n = jnp.where(mirror, jnp.inf, n)
    return jnp.where(_in_unit(f0_) & (n_i_ > 0), n, jnp.nan)


@jit
def metallic_f0(
    base_color: ArrayLike, metallic: ArrayLike, dielectric_f0: ArrayLike = 0.04
) -> Array:
    """F0 of the metallic workflow: ``lerp(dielectric_f0, base_color, metallic)``.

    Evaluated as ``(1 - metallic) dielectric_f0 + metallic base_color`` so that
    ``metallic = 1`` returns ``base_color`` exactly. Broadcasts like numpy: for RGB colours of
    shape ``(..., 3)`` give ``metallic`` shape ``(..., 1)``. NaN where an input lies outside
    ``[0, 1]``.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> [round(x, 6) for x in ff.metallic_f0(jnp.array([1.0, 0.5, 0.0]), 0.5).tolist()]
    [0.52, 0.27, 0.02]
    """
    base, m, d0 = as_float(base_color, metallic, dielectric_f0)
    f0 = (1 - m) * d0 + m * base
    return jnp.where(_in_unit(base, m, d0), f0, jnp.nan)


@jit
def diffuse_color(base_color: ArrayLike, metallic: ArrayLike) -> Array:
    """Diffuse albedo of the metallic workflow: ``base_color (1 - metallic)``.

    NaN where an input lies outside ``[0, 1]``.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> round(float(ff.diffuse_color(0.8, 0.25)), 6)
    0.6
    """
    base, m = as_float(base_color, metallic)
    return jnp.where(_in_unit(base, m), base * (1 - m), jnp.nan)


@jit
def energy_split(cos_theta: ArrayLike, f0: ArrayLike, metallic: ArrayLike) -> tuple[Array, Array]:
    """Specular and diffuse weights ``(kS, kD)`` of the metallic workflow.

    ``kS = schlick(cos_theta, f0)`` and ``kD = (1 - kS)(1 - metallic)``: light not reflected
    specularly enters the surface, and metals absorb it. ``kS + kD <= 1`` for inputs in
    ``[0, 1]``; NaN where ``f0`` or ``metallic`` lies outside ``[0, 1]``.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> k_s, k_d = ff.energy_split(1.0, 0.04, 0.0)
    >>> round(float(k_s), 6), round(float(k_d), 6)
    (0.04, 0.96)
    """
    c, f0_, m = as_float(cos_theta, f0, metallic)
    k_s = schlick(c, f0_)
    k_d = (1 - k_s) * (1 - m)
    k_d = jnp.where(_in_unit(m), k_d, jnp.nan)
    return k_s, k_d
