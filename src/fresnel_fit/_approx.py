"""Approximations better than Schlick's: F82-tint and Gulbrandsen's artist-friendly metals.

F82-tint
--------
Hoffman, N. (2019). "Fresnel Equations Considered Harmful". *Eurographics Workshop on
Material Appearance Modeling*; the form used by the Adobe Standard Material (Kutz et al.
2021, "Novel aspects of the Adobe Standard Material", §2.3) and OpenPBR (2024, "Metal"),
after Lazányi & Szirmay-Kalos (2005):

    F(mu) = Schlick(f0, mu) - a mu (1 - mu)**6

with ``a`` chosen so that ``F(mu_bar) = f82_tint * Schlick(f0, mu_bar)`` at
``mu_bar = 1/7`` (82 degrees, near where metals dip below Schlick):

    a = Schlick(f0, mu_bar) (1 - f82_tint) / (mu_bar (1 - mu_bar)**6).

``f82_tint = 1`` is Schlick. The extra term vanishes at ``mu = 0`` and ``mu = 1``, so
``F(1) = f0`` and ``F(0) = 1`` still hold.

Gulbrandsen
-----------
Gulbrandsen, O. (2014). "Artist Friendly Metallic Fresnel". *Journal of Computer Graphics
Techniques* 3(4), 64-72, eqs. 3-6: a reflectivity ``r`` (= F0) and an edge tint ``g`` map
one-to-one onto a complex index from air,

    n_min = (1 - r) / (1 + r),  n_max = (1 + sqrt(r)) / (1 - sqrt(r))
    n = g n_min + (1 - g) n_max
    k**2 = ((n + 1)**2 r - (n - 1)**2) / (1 - r)

and back, ``r = ((n - 1)**2 + k**2) / ((n + 1)**2 + k**2)`` and
``g = (n_max - n) / (n_max - n_min)``. The numerator of ``k**2`` factors as
``(1 - r)(n_max - n)(n - 1 / n_max)``, so ``k**2 = (n_max - n)(n - 1 / n_max)`` is
evaluated without cancellation (exactly 0 at ``g = 0``). Since ``1 / n_max < n_min``, the
artist range ``g`` in ``[0, 1]`` is a part of the physical indices: an index with
``1 / n_max <= n < n_min`` (a dielectric with ``n < 1``, say) has ``g > 1``. Both maps
accept it, so they are inverses on every ``n > 0``, ``k >= 0``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from ._compile import jit
from ._conductor import conductor_sp
from ._safe import as_float, clamp_cos, safe_div, safe_sqrt
from ._schlick import schlick_weight

__all__ = ["MU_BAR", "f82_tint_from_nk", "gulbrandsen_nk", "gulbrandsen_rg", "schlick_f82"]

#: The cosine at which F82-tint is anchored: cos(81.79 degrees).
MU_BAR = 1.0 / 7.0
#: mu_bar (1 - mu_bar)**6 = 6**6 / 7**7.
_ANCHOR = 6.0**6 / 7.0**7


def _schlick_at(f0: Array, weight: Array) -> Array:
    return f0 + (1 - f0) * weight


@jit
def schlick_f82(cos_theta: ArrayLike, f0: ArrayLike, f82_tint: ArrayLike) -> Array:
    """F82-tint reflectance: Schlick with a dip near grazing set by ``f82_tint``.

    Parameters
    ----------
    cos_theta
        Cosine of the angle of incidence, clamped to ``[0, 1]``.
    f0
        Reflectance at normal incidence, in ``[0, 1]`` (an RGB triple broadcasts).
    f82_tint
        Reflectance at ``cos theta = 1/7`` relative to Schlick's, ``>= 0``; 1 gives
        Schlick. :func:`f82_tint_from_nk` gives the value that matches a complex index.

    Returns
    -------
    Array
        ``Schlick(f0) - a mu (1 - mu)**6`` (module docstring), in the inputs' dtype; NaN
        where ``f0`` is outside ``[0, 1]`` or ``f82_tint < 0``. For tints between the
        physical ones of real metals the result lies in ``[0, 1]``; extreme pairs (a tint
        near 0 with a small ``f0``) can dip below 0, and a tint above 1 (an edge brighter
        than Schlick's) can rise above 1 near grazing, as the published form does (OpenPBR
        limits the tint to ``[0, 1]``).

    Notes
    -----
    Hoffman 2019, "Fresnel Equations Considered Harmful"; Kutz et al. 2021 (Adobe Standard
    Material); OpenPBR 2024. Differentiable in all arguments.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> round(float(ff.schlick_f82(1 / 7, 0.9, 0.8) / ff.schlick(1 / 7, 0.9)), 6)
    0.8
    >>> float(ff.schlick_f82(1.0, 0.9, 0.8)), float(ff.schlick_f82(0.0, 0.9, 0.8))
    (0.9, 1.0)
    """
    c, f0_, tint = as_float(cos_theta, f0, f82_tint)
    mu = clamp_cos(c)
    one_minus = 1 - mu
    weight = schlick_weight(mu)
    a = _schlick_at(f0_, jnp.asarray((1 - MU_BAR) ** 5, c.dtype)) * (1 - tint) / _ANCHOR
    reflectance = _schlick_at(f0_, weight) - a * mu * weight * one_minus
    valid = (f0_ >= 0) & (f0_ <= 1) & (tint >= 0)
    return jnp.where(valid, reflectance, jnp.nan)


@jit
def f82_tint_from_nk(n: ArrayLike, k: ArrayLike = 0.0, *, n_i: ArrayLike = 1.0) -> Array:
    """The F82 tint that makes :func:`schlick_f82` exact at ``cos theta = 1/7``.

    ``f82_tint = R(mu_bar) / Schlick(F0, mu_bar)`` with ``R`` the exact unpolarised
    reflectance of ``n_i | n + ik`` and ``F0`` its value at normal incidence. Use it with
    ``f0 = f0_from_ior(n, k, n_i=n_i)``. Below 1 for metals (they dip below Schlick);
    NaN for ``n <= 0``, ``k < 0`` or ``n_i <= 0``.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> tint = ff.f82_tint_from_nk(3.18, 3.33)  # chromium, ~550 nm
    >>> f0 = ff.f0_from_ior(3.18, 3.33)
    >>> exact = ff.conductor(1 / 7, 3.18, 3.33)
    >>> bool(abs(ff.schlick_f82(1 / 7, f0, tint) - exact) < 1e-6)
    True
    """
    n_, k_, n_i_ = as_float(n, k, n_i)
    mu = jnp.asarray(MU_BAR, n_.dtype)
    r_s, r_p = conductor_sp(jnp.broadcast_to(mu, n_.shape), n_, k_, n_i_)
    k2 = k_ * k_
    f0 = ((n_ - n_i_) ** 2 + k2) / ((n_ + n_i_) ** 2 + k2)
    return 0.5 * (r_s + r_p) / _schlick_at(f0, schlick_weight(mu))


@jit
def gulbrandsen_nk(r: ArrayLike, g: ArrayLike) -> tuple[Array, Array]:
    """Complex index ``(n, k)`` from reflectivity ``r`` and edge tint ``g`` (from air).

    Parameters
    ----------
    r
        Reflectivity, the reflectance at normal incidence, in ``[0, 1)``.
    g
        Edge tint, the artist's range ``[0, 1]``: 0 puts ``n`` at its largest for this
        ``r`` (``k = 0``), 1 at Gulbrandsen's smallest (k large, the colour holds towards
        grazing). Tints above 1 up to where ``k`` reaches 0 again reach indices below the
        family (module docstring).

    Returns
    -------
    n, k
        The index ``n + ik`` with ``f0_from_ior(n, k) == r``; NaN outside the domain
        (``r`` outside ``[0, 1)``, ``g < 0``, or ``g`` so large that ``k**2 < 0``). At
        ``r = 0`` every ``g`` gives ``(1, 0)``.

    Notes
    -----
    Gulbrandsen 2014, "Artist Friendly Metallic Fresnel", JCGT 3(4), eqs. 3-6 (module
    docstring). Gradients are finite on the whole domain: the square roots are guarded at
    ``r = 0`` and ``k = 0``.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> n, k = ff.gulbrandsen_nk(0.9, 0.5)
    >>> round(float(ff.f0_from_ior(n, k)), 6)
    0.9
    """
    r_, g_ = as_float(r, g)
    in_domain = (r_ >= 0) & (r_ < 1) & (g_ >= 0)
    r_ = jnp.where(in_domain, r_, 0.5)  # keep the formulas finite where the answer is NaN
    root = safe_sqrt(r_)
    n_min = (1 - r_) / (1 + r_)
    n_max = (1 + root) / (1 - root)
    n = g_ * n_min + (1 - g_) * n_max
    below_max = g_ * (n_max - n_min)  # n_max - n without cancellation
    k2 = below_max * (n - (1 - root) / (1 + root))  # (n_max - n)(n - 1 / n_max)
    rounding = 8 * float(np.finfo(k2.dtype).eps) * n_max * n_max
    valid = in_domain & (k2 >= -rounding)
    k = safe_sqrt(k2)
    return jnp.where(valid, n, jnp.nan), jnp.where(valid, k, jnp.nan)


@jit
def gulbrandsen_rg(n: ArrayLike, k: ArrayLike) -> tuple[Array, Array]:
    """Reflectivity ``r`` and edge tint ``g`` of a complex index ``n + ik`` (from air).

    The inverse of :func:`gulbrandsen_nk`: ``r`` is the normal-incidence reflectance and
    ``g = (n_max(r) - n) / (n_max(r) - n_min(r))``: in ``[0, 1]`` for Gulbrandsen's family
    (``n >= n_min(r)``, every common metal), above 1 for indices below it (module
    docstring). At the index match ``(1, 0)`` (``r = 0``), where ``g`` is undetermined, it
    is 0. NaN for ``n <= 0`` or ``k < 0``.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> r, g = ff.gulbrandsen_rg(*ff.gulbrandsen_nk(0.8, 0.3))
    >>> round(float(r), 6), round(float(g), 6)
    (0.8, 0.3)
    """
    n_, k_ = as_float(n, k)
    k2 = k_ * k_
    r = ((n_ - 1) ** 2 + k2) / ((n_ + 1) ** 2 + k2)
    root = safe_sqrt(r)
    n_min = (1 - r) / (1 + r)
    n_max = (1 + root) / (1 - root)
    g = safe_div(n_max - n_, n_max - n_min)
    g = g - jax.lax.stop_gradient(jnp.minimum(g, 0))  # g >= 0 exactly; remove rounding
    valid = (n_ > 0) & (k_ >= 0)
    return jnp.where(valid, r, jnp.nan), jnp.where(valid, g, jnp.nan)
