"""Exact Fresnel reflectance between two real (lossless) media, with total internal reflection.

Conventions
-----------
Light arrives from the medium of index ``n_i`` (default 1, vacuum or air) onto the medium
of index ``n``; ``cos_theta_i`` is the cosine of the angle of incidence, measured from the
normal on the incident side and clamped to ``[0, 1]``. With the relative index
``eta = n / n_i`` and ``g = eta cos(theta_t) = sqrt(eta**2 - 1 + cos_theta_i**2)``, the
amplitude coefficients (Born & Wolf, *Principles of Optics*, 7th ed., §1.5.2) are

    r_s = (c - g) / (c + g) = (1 - eta**2) / (c + g)**2
    r_p = (eta**2 c - g) / (eta**2 c + g) = (eta**2 - 1)(eta**2 c**2 - sin**2) / (eta**2 c + g)**2

The second form of each follows from ``(c - g)(c + g) = 1 - eta**2`` and is what this
module evaluates: it has no cancellation near index matching, and ``1 - eta**2`` is formed
as ``(n_i - n)(n_i + n) / n_i**2`` so that it is exact to rounding when ``n`` is close to
``n_i``; ``sin**2 = (1 - c)(1 + c)``, and ``g**2`` is taken from whichever of its two forms
cancels less (:func:`stable_difference`). The factor ``eta**2 c**2 - sin**2`` vanishes at
Brewster's angle, and only there.

Edge cases, all handled with masks (no Python branches on values):

* ``n == n_i``: R = 0 at every angle, grazing included.
* ``cos_theta_i == 0`` with ``n != n_i``: R = 1.
* ``n < n_i`` at or beyond the critical angle (``g**2 <= 0``): R = 1 exactly, with zero
  gradient with respect to every input (the function is constant there).
* ``n <= 0`` or ``n_i <= 0``: NaN (outside the physical domain, never a plausible number).
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from ._compile import jit
from ._safe import as_float, clamp_cos, clamp_unit, pin, safe_sqrt, unit_ratio

Polarization = Literal["unpolarized", "s", "p"]
POLARIZATIONS: tuple[str, ...] = ("unpolarized", "s", "p")

__all__ = ["critical_angle", "dielectric", "refract"]


def select_polarization(r_s: Array, r_p: Array, polarization: str) -> Array:
    """Return ``r_s``, ``r_p`` or their mean, after checking the name."""
    if polarization == "s":
        return r_s
    if polarization == "p":
        return r_p
    if polarization == "unpolarized":
        return 0.5 * (r_s + r_p)
    raise ValueError(
        f"polarization must be one of {', '.join(map(repr, POLARIZATIONS))}, got {polarization!r}"
    )


def stable_difference(c2: Array, one_minus_eta2: Array, eta2: Array, s2: Array) -> Array:
    """``g**2 = cos**2 - (1 - eta**2) = eta**2 - sin**2``, from the form that suits the material.

    The first form is exact to rounding near index matching (``1 - eta**2`` is formed from
    ``n_i - n``, while ``eta**2``, close to 1, has lost those digits); the second for media
    of much lower index, where ``1 - eta**2`` is close to 1 and ``cos**2 - (1 - eta**2)``
    would lose the digits of ``eta**2`` near normal incidence. The choice is per material,
    ``|1 - eta**2| <= |eta**2|``: between those extremes both forms are exact to rounding
    except where ``g**2`` itself cancels (the critical angle), which neither avoids. Against
    the 60-digit reference the errors are those of a per-angle choice (the hard cases' and
    4,000 random points' largest errors unchanged), and an angle costs one subtraction.
    Works for real ``eta**2`` and for the real part of a complex one.
    """
    first = _first_form(one_minus_eta2, eta2)
    return jnp.where(first, c2 - one_minus_eta2, eta2 - s2)


def stable_difference_of_c2(c2: Array, one_minus_eta2: Array, eta2: Array) -> Array:
    """:func:`stable_difference` for ``sin**2 = 1 - cos**2`` (as rounded), without a choice
    per angle: ``(c2 - h) + low`` with per-material ``(h, low) = (1 - eta**2, 0)`` or
    ``(1, eta**2)``, which gives either form to the bit (``c2 - 1`` is ``-(1 - c2)``
    exactly). Two operations an angle and no branch: a per-material choice between two
    expressions would compile to a branch inside the conductor's loop.
    """
    first = _first_form(one_minus_eta2, eta2)
    return (c2 - jnp.where(first, one_minus_eta2, 1)) + jnp.where(first, 0, eta2)


def _first_form(one_minus_eta2: Array, eta2: Array) -> Array:
    """Whether ``cos**2 - (1 - eta**2)`` is the form of ``g**2`` for this material."""
    return jnp.abs(one_minus_eta2) <= jnp.abs(eta2)


def dielectric_sp(
    cos_theta_i: Array, n: Array, n_i: Array, *, tir: bool = True
) -> tuple[Array, Array]:
    """Exact ``(R_s, R_p)`` for real indices; inputs already float arrays of one dtype.

    ``tir=False`` leaves out the total-internal-reflection branch, for callers that know it
    cannot occur (``n >= n_i``, or a critical angle beyond every angle they evaluate).
    Jitted, so that it is traced once per shape (see ``conductor_sp``).
    """
    result: tuple[Array, Array] = _dielectric_sp(cos_theta_i, n, n_i, tir=tir)
    return result


class _RealTerms(NamedTuple):
    """The quantities both real-index forms start from, for one evaluation."""

    c: Array  # cos theta_i, clamped
    c2: Array  # cos**2
    s2: Array  # sin**2, without cancellation
    one_minus_eta2: Array  # 1 - eta**2, exact near index matching
    eta2: Array  # eta**2
    g: Array  # eta cos theta_t (0 under TIR)
    total: Array | None  # total internal reflection (None: not possible, tir=False)
    skip: Array  # R known without the denominators: under TIR, or at index matching
    grazing: Array  # cos = 0 and not index-matched (R = 1)
    valid: Array  # n > 0, n_i > 0


def _real_terms(cos_theta_i: Array, n: Array, n_i: Array, tir: bool) -> _RealTerms:
    c = clamp_cos(cos_theta_i)
    inv_n_i2 = 1 / (n_i * n_i)  # one division (see _conductor_sp)
    one_minus_eta2 = (n_i - n) * (n_i + n) * inv_n_i2  # exact near index matching
    eta2 = n * n * inv_n_i2
    c2, s2 = c * c, (1 - c) * (1 + c)  # cos**2, sin**2 without cancellation
    g2 = stable_difference(c2, one_minus_eta2, eta2, s2)  # (eta cos theta_t)**2
    total = (g2 <= 0) & (one_minus_eta2 > 0) if tir else None  # only possible for n < n_i
    # Where R is known without them (R = 1 under TIR, R = 0 at index matching) the
    # denominators are set to 1: near grazing incidence they are tiny, and the quotient (or
    # its gradient, num / den**2) would overflow or underflow to inf or 0 / 0 in float32.
    matched = one_minus_eta2 == 0
    return _RealTerms(
        c=c,
        c2=c2,
        s2=s2,
        one_minus_eta2=one_minus_eta2,
        eta2=eta2,
        g=safe_sqrt(g2),
        total=total,
        skip=matched if total is None else total | matched,
        grazing=(c == 0) & ~matched,
        valid=(n > 0) & (n_i > 0),
    )


@jit(static_argnames="tir")
def _dielectric_sp(
    cos_theta_i: Array, n: Array, n_i: Array, *, tir: bool = True
) -> tuple[Array, Array]:
    t = _real_terms(cos_theta_i, n, n_i, tir)
    c, g = t.c, t.g
    den_s = jnp.where(t.skip, 1, (c + g) ** 2)
    den_p = jnp.where(t.skip, 1, (t.eta2 * c + g) ** 2)
    r_s = t.one_minus_eta2 / den_s
    r_p = t.one_minus_eta2 * (t.c2 * t.eta2 - t.s2) / den_p

    def finish(r: Array) -> Array:
        reflectance = pin(t.grazing, 1, clamp_unit(r * r))  # 1 - 2**-52 would break R = 1
        if t.total is not None:
            reflectance = jnp.where(t.total, 1, reflectance)
        return jnp.where(t.valid, reflectance, jnp.nan)

    return finish(r_s), finish(r_p)


def dielectric_unpolarized(cos_theta_i: Array, n: Array, n_i: Array) -> Array:
    """Exact unpolarised R for real indices (inputs as for :func:`dielectric_sp`), one
    quotient instead of two: with ``R_s = (1 - eta**2)**2 / (c + g)**4`` and the parallelogram
    law ``(c g - sin**2)**2 + (c g + sin**2)**2 = 2 (c**2 g**2 + sin**4)``,

        R = (1 - eta**2)**2 (c**2 g**2 + sin**4) / ((c + g)**4 (c g + sin**2)**2)

    a quotient of products of sums of terms >= 0 (below the critical angle g >= 0).
    """
    result: Array = _dielectric_unpolarized(cos_theta_i, n, n_i)
    return result


@jit
def _dielectric_unpolarized(cos_theta_i: Array, n: Array, n_i: Array) -> Array:
    t = _real_terms(cos_theta_i, n, n_i, tir=True)
    c, g, s2 = t.c, t.g, t.s2
    c_g = c + g
    den_s = jnp.where(t.skip, 1, c_g * c_g)
    den_q = jnp.where(t.skip, 1, c * g + s2)
    num = (t.one_minus_eta2 * t.one_minus_eta2) * (t.c2 * (g * g) + s2 * s2)
    reflectance = unit_ratio(num, (den_s * den_s) * (den_q * den_q), t.grazing, jnp.ones_like(c))
    assert t.total is not None  # tir=True
    return jnp.where(t.valid, jnp.where(t.total, 1, reflectance), jnp.nan)


@jit(static_argnames="polarization")
def dielectric(
    cos_theta_i: ArrayLike,
    n: ArrayLike,
    *,
    n_i: ArrayLike = 1.0,
    polarization: Polarization = "unpolarized",
) -> Array:
    """Exact Fresnel reflectance of an interface between two real media.

    Parameters
    ----------
    cos_theta_i
        Cosine of the angle of incidence, clamped to ``[0, 1]`` (as a shader has
        ``dot(N, L)``).
    n
        Refractive index of the medium the light arrives at (> 0).
    n_i
        Refractive index of the incident medium (> 0), default 1. ``n_i > n`` (glass to
        air, water to air) gives total internal reflection beyond the critical angle.
    polarization
        ``"unpolarized"`` (mean of s and p), ``"s"`` (TE) or ``"p"`` (TM).

    Returns
    -------
    Array
        Reflectance in ``[0, 1]``, broadcast over the inputs, in their floating dtype.
        R = 0 at every angle when ``n == n_i``; R = 1 at grazing incidence otherwise and
        at or beyond the critical angle; NaN for ``n <= 0`` or ``n_i <= 0``.

    Notes
    -----
    Evaluated in the cancellation-free form given in the module docstring (Born & Wolf,
    *Principles of Optics*, §1.5.2). Gradients are finite everywhere, including exactly at
    the critical angle (zero on the TIR side) and at index-matched grazing incidence.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> round(float(ff.dielectric(1.0, 1.5)), 6)  # glass at normal incidence
    0.04
    >>> round(float(ff.dielectric(0.5, 1.5, polarization="s")), 6)  # 60 degrees, s
    0.176571
    >>> float(ff.dielectric(0.5, 1.0, n_i=1.5))  # glass to air beyond 41.8 degrees
    1.0
    """
    c, n_, n_i_ = as_float(cos_theta_i, n, n_i)
    if polarization == "unpolarized":
        return dielectric_unpolarized(c, n_, n_i_)
    r_s, r_p = dielectric_sp(c, n_, n_i_)
    return select_polarization(r_s, r_p, polarization)


@jit
def critical_angle(n_i: ArrayLike, n: ArrayLike) -> Array:
    """Critical angle for total internal reflection, in radians.

    Parameters
    ----------
    n_i
        Index of the incident medium (> 0).
    n
        Index of the medium beyond the interface (> 0).

    Returns
    -------
    Array
        ``arcsin(n / n_i)`` where ``n < n_i``. Where ``n >= n_i`` there is no critical angle
        and the result is NaN, so that ``theta > critical_angle(n_i, n)`` is False: total
        internal reflection never occurs. NaN also for ``n <= 0`` or ``n_i <= 0``. The
        gradient is finite everywhere (zero where the result is NaN).

    Examples
    --------
    >>> import math, fresnel_fit as ff
    >>> round(math.degrees(float(ff.critical_angle(1.5, 1.0))), 4)  # glass to air
    41.8103
    >>> bool(jnp.isnan(ff.critical_angle(1.0, 1.5)))  # air to glass: none
    True
    """
    n_i_, n_ = as_float(n_i, n)
    exists = (n_ < n_i_) & (n_ > 0) & (n_i_ > 0)
    ratio = jnp.where(exists, n_ / jnp.where(exists, n_i_, 1), 0.5)
    return jnp.where(exists, jnp.arcsin(ratio), jnp.nan)


@jit
def refract(incident: ArrayLike, normal: ArrayLike, eta: ArrayLike) -> Array:
    """Refracted direction with GLSL ``refract`` semantics.

    Parameters
    ----------
    incident
        Unit incident direction ``I`` (pointing *towards* the surface), shape ``(..., d)``.
    normal
        Unit surface normal ``N`` on the incident side (``dot(N, I) <= 0``), shape
        ``(..., d)``.
    eta
        Ratio of indices ``n_i / n`` (incident over transmitted), shape broadcastable to
        ``incident.shape[:-1]``.

    Returns
    -------
    Array
        ``eta I - (eta dot(N, I) + sqrt(k)) N`` with ``k = 1 - eta**2 (1 - dot(N, I)**2)``,
        a unit vector obeying Snell's law; the zero vector where ``k < 0`` (total internal
        reflection). At ``k == 0`` (exactly critical) the gradient of ``sqrt(k)`` is taken as
        zero rather than infinite.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> ff.refract(jnp.array([0.0, 0.0, -1.0]), jnp.array([0.0, 0.0, 1.0]), 1 / 1.5).tolist()
    [0.0, 0.0, -1.0]
    """
    incident_, normal_, eta_ = as_float(incident, normal, eta)
    eta_ = eta_[..., None]
    n_dot_i = jnp.sum(normal_ * incident_, axis=-1, keepdims=True)
    k = 1 - eta_ * eta_ * (1 - n_dot_i * n_dot_i)
    refracted = eta_ * incident_ - (eta_ * n_dot_i + safe_sqrt(k)) * normal_
    return jnp.where(k < 0, 0, refracted)
