"""Exact Fresnel reflectance of an absorbing medium with complex index ``n + ik``.

Conventions
-----------
The complex index is ``n + ik`` with ``k >= 0`` (absorbing; time dependence
``exp(-i omega t)``). Databases that store ``n - ik`` must be converted on load. Light
arrives from a lossless medium of real index ``n_i``. With ``eta**2 = (n + ik)**2 / n_i**2
= A + iB`` and ``g = sqrt(eta**2 - 1 + c**2) = u + iv`` (the root with ``v >= 0``, a wave
that decays into the metal), the amplitude coefficients are those of the dielectric case,

    r_s = (1 - eta**2) / (c + g)**2
    r_p = (eta**2 - 1)(eta**2 c**2 - sin**2) / (eta**2 c + g)**2

and the reflectances their squared moduli. Everything is evaluated in real arithmetic:

    |1 - eta**2|**2 = D**2 + B**2,  D = ((n_i - n)(n_i + n) + k**2) / n_i**2
    |c + g|**2      = (c + u)**2 + v**2
    |eta**2 c + g|**2 = (A c + u)**2 + (B c + v)**2

so there is no complex dtype, no cancellation near index matching, and the complex
square root is taken in its stable form (the larger of ``u``, ``v`` from
``sqrt((|g**2| + |Re g**2|) / 2)``, the other by division). At ``k = 0`` this *is* the
dielectric formula: below the critical angle ``g`` is real, beyond it purely imaginary and
``|r_s| = |r_p| = 1``, so total internal reflection needs no separate branch.

Edge cases: R = 0 at every angle when ``n == n_i`` and ``k == 0``; R = 1 at grazing
incidence otherwise; NaN for ``n <= 0``, ``k < 0`` or ``n_i <= 0``. Gradients are finite
at every point; where the exact derivative is unbounded (``k -> 0`` exactly at the critical
angle, where R depends on ``sqrt(k)``) the guarded root contributes zero.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from ._dielectric import Polarization, select_polarization, stable_difference
from ._safe import as_float, clamp_cos, clamp_unit, pin, safe_div, safe_sqrt

__all__ = ["conductor"]


def conductor_sp(cos_theta_i: Array, n: Array, k: Array, n_i: Array) -> tuple[Array, Array]:
    """Exact ``(R_s, R_p)`` for ``n + ik``; inputs already float arrays of one dtype.

    Jitted, so that it is traced once per shape however many transformations (a fit's
    grid, Jacobian and steps) use it.
    """
    result: tuple[Array, Array] = _conductor_sp(cos_theta_i, n, k, n_i)
    return result


@jax.jit
def _conductor_sp(cos_theta_i: Array, n: Array, k: Array, n_i: Array) -> tuple[Array, Array]:
    c = clamp_cos(cos_theta_i)
    # One division by n_i**2, the rest multiplications: in a fit the divisions of these
    # per-curve scalars (and of their tangents) each became a kernel of their own.
    inv_n_i2 = 1 / (n_i * n_i)
    d = ((n_i - n) * (n_i + n) + k * k) * inv_n_i2  # Re(1 - eta**2)
    a_eta = (n - k) * (n + k) * inv_n_i2  # Re(eta**2)
    b_eta = 2 * n * k * inv_n_i2  # Im(eta**2)
    c2, s2 = c * c, (1 - c) * (1 + c)
    g2_re = stable_difference(c2, d, a_eta, s2)  # Re(g**2); Im(g**2) = b_eta
    # Stable principal square root of g**2 = g2_re + i b_eta (b_eta >= 0 so Im g >= 0).
    modulus = safe_sqrt(g2_re * g2_re + b_eta * b_eta)
    big = safe_sqrt(0.5 * (modulus + jnp.abs(g2_re)))
    small = safe_div(b_eta, 2 * big)
    g_re = jnp.where(g2_re >= 0, big, small)
    g_im = jnp.where(g2_re >= 0, small, big)

    one_minus_eta2_sq = d * d + b_eta * b_eta
    den_s = (c + g_re) ** 2 + g_im**2
    den_p = (a_eta * c + g_re) ** 2 + (b_eta * c + g_im) ** 2
    q_sq = (c2 * a_eta - s2) ** 2 + (c2 * b_eta) ** 2  # |eta**2 c**2 - sin**2|**2
    # The denominators vanish only at index-matched grazing incidence. Wherever the index
    # is matched (numerator exactly 0, so R = 0) they are set to 1: near grazing incidence
    # the gradient num / den**2 would otherwise underflow to 0 / 0 in float32.
    matched = one_minus_eta2_sq == 0
    den_s = jnp.where(matched, 1, den_s)
    den_p = jnp.where(matched, 1, den_p)
    r_s = one_minus_eta2_sq / den_s / den_s
    r_p = (one_minus_eta2_sq / den_p) * (q_sq / den_p)
    valid = (n > 0) & (k >= 0) & (n_i > 0)
    grazing = (c == 0) & ~matched

    def finish(r: Array) -> Array:
        return jnp.where(valid, pin(grazing, 1, clamp_unit(r)), jnp.nan)

    return finish(r_s), finish(r_p)


def short_form_sp(c: Array, eta: Array, kappa: Array) -> tuple[Array, Array]:
    """``(R_s, R_p)`` by the renderers' short form, for a relative index ``eta + i kappa``.

    Pharr, Jakob & Humphreys, *Physically Based Rendering*, 3rd ed., sec. 8.2.1
    (``FrConductor``), as in Mitsuba 3's ``fresnel_conductor`` (after Moeller, *Optics*,
    1988): two square roots and two divisions, no clamp of ``c`` and no guards. It loses
    relative accuracy near index matching (``1 - R_s`` of two nearly equal terms), so it is
    not :func:`conductor`; fits score their starting points with it, and the benchmark runs
    it through XLA to separate Mitsuba's formula from Mitsuba's compiler.
    """
    c2 = c * c
    s2 = 1 - c2
    t0 = (eta - kappa) * (eta + kappa) - s2
    a2_plus_b2 = jnp.sqrt(jnp.maximum(t0 * t0 + 4 * (eta * kappa) ** 2, 0))
    a = jnp.sqrt(jnp.maximum(0.5 * (a2_plus_b2 + t0), 0))
    t1, t2 = a2_plus_b2 + c2, 2 * c * a
    r_s = (t1 - t2) / (t1 + t2)
    t3, t4 = a2_plus_b2 * c2 + s2 * s2, t2 * s2
    r_p = r_s * (t3 - t4) / (t3 + t4)
    return r_s, r_p


@functools.partial(jax.jit, static_argnames="polarization")
def conductor(
    cos_theta_i: ArrayLike,
    n: ArrayLike,
    k: ArrayLike,
    *,
    n_i: ArrayLike = 1.0,
    polarization: Polarization = "unpolarized",
) -> Array:
    """Exact Fresnel reflectance of a medium with complex index ``n + ik``.

    Parameters
    ----------
    cos_theta_i
        Cosine of the angle of incidence, clamped to ``[0, 1]``.
    n
        Real part of the complex index (> 0).
    k
        Extinction coefficient (>= 0; the index is ``n + ik``).
    n_i
        Real index of the incident medium (> 0), default 1.
    polarization
        ``"unpolarized"`` (mean of s and p), ``"s"`` or ``"p"``.

    Returns
    -------
    Array
        Reflectance in ``[0, 1]``, broadcast over the inputs, in their floating dtype. At
        ``k = 0`` it equals :func:`dielectric`, total internal reflection included. NaN for
        ``n <= 0``, ``k < 0`` or ``n_i <= 0``.

    Notes
    -----
    Born & Wolf, *Principles of Optics*, §14.2 (reflection by a conducting medium), in the
    cancellation-free real form described in the module docstring.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> round(float(ff.conductor(1.0, 0.2, 3.0)), 6)  # = f0_from_ior(0.2, 3.0)
    0.923372
    >>> round(float(ff.conductor(0.5, 1.5, 0.0)), 6) == round(float(ff.dielectric(0.5, 1.5)), 6)
    True
    """
    c, n_, k_, n_i_ = as_float(cos_theta_i, n, k, n_i)
    r_s, r_p = conductor_sp(c, n_, k_, n_i_)
    return select_polarization(r_s, r_p, polarization)
