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

:func:`conductor` evaluates the same quantities in a homogeneous form that needs no
division for the root. With ``M = |g**2|``, ``w = M + |Re g**2|``, ``W = t sqrt(2w)`` and
``U2 = 2t (w if Re g**2 >= 0 else B)`` (so that ``u = U2 / (2 t sqrt(2w))``), and using
``r_p = r_s (c g - sin**2) / (c g + sin**2)`` (Moeller's identity) with
``(c g - sin**2)(c g + sin**2) = eta**2 c**2 - sin**2``,

    D_s = W (c**2 + M) + c U2               = t sqrt(2w) |c + g|**2
    D_q = W (c**2 M + sin**4) + c sin**2 U2 = t sqrt(2w) |c g + sin**2|**2
    R_s = |1 - eta**2|**2 W**2 / D_s**2
    R_p = R_s |eta**2 c**2 - sin**2|**2 W**2 / D_q**2

``D_s`` and ``D_q`` are sums of terms >= 0 (no cancellation) and only ``u`` is needed. The
unpolarised mean needs neither ``|eta**2 c**2 - sin**2|`` nor ``D_q**2``: by the
parallelogram law ``|c g - sin**2|**2 + |c g + sin**2|**2 = 2 (c**2 M + sin**4)``, so
``R_s + R_p = 2 R_s W A / D_q`` with ``A = c**2 M + sin**4``, and

    R = |1 - eta**2|**2 W**2 (W A) / (D_s**2 D_q)

a quotient of products of sums of terms >= 0: two square roots and one division an angle,
the count of the renderers' short form (:func:`short_form_sp`), and fewer operations than
the mean of the two quotients above. The scale ``t`` cancels; it keeps the products of four
factors in range (its bounds are in ``_terms``).

Edge cases: R = 0 at every angle when ``n == n_i`` and ``k == 0``; R = 1 at grazing
incidence otherwise; at ``k = 0`` and ``n < n_i``, R = 1 exactly at and beyond the critical
angle, with zero derivative in ``cos``, ``n`` and ``n_i`` there (``dR/dk`` is the exact
one-sided derivative: absorption lowers R linearly in ``k`` under total internal
reflection); NaN for ``n <= 0``, ``k < 0`` or ``n_i <= 0``. Gradients are finite at every
point; where the exact derivative is unbounded (``k -> 0`` exactly at the critical angle,
where R depends on ``sqrt(k)``) the guarded root contributes zero.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from ._compile import jit
from ._dielectric import (
    Polarization,
    select_polarization,
    stable_difference,
    stable_difference_of_c2,
)
from ._safe import (
    as_float,
    clamp_cos,
    clamp_unit,
    constant_where,
    pin,
    safe_div,
    safe_sqrt,
    unit_ratio,
)

__all__ = ["conductor"]


def conductor_sp(cos_theta_i: Array, n: Array, k: Array, n_i: Array) -> tuple[Array, Array]:
    """Exact ``(R_s, R_p)`` for ``n + ik``; inputs already float arrays of one dtype.

    Jitted, so that it is traced once per shape however many transformations (a fit's
    grid, Jacobian and steps) use it.
    """
    result: tuple[Array, Array] = _conductor_sp(cos_theta_i, n, k, n_i)
    return result


def conductor_unpolarized(cos_theta_i: Array, n: Array, k: Array, n_i: Array) -> Array:
    """Exact unpolarised R for ``n + ik`` (inputs as for :func:`conductor_sp`): one division,
    by the parallelogram law (module docstring)."""
    result: Array = _conductor_unpolarized(cos_theta_i, n, k, n_i)
    return result


#: |1 - eta**2|**2 below this many times the dtype's smallest normal number is outside the
#: homogeneous form's range (|1 - eta**2| < 1e-16 in float32, 1e-151 in float64, with
#: n == n_i to the last bit), 0 included unless the index is matched exactly: NaN there.
_N_MIN = 2.0**20


class _Terms(NamedTuple):
    """The real quantities of the homogeneous form (module docstring), for one evaluation."""

    pinned: Array  # R known exactly: 1 at grazing incidence and under TIR (0 where matched)
    matched: Array  # n + ik == n_i exactly (R = 0 at every angle)
    valid: Array  # n > 0, k >= 0, n_i > 0
    n_num: Array  # |1 - eta**2|**2
    w2: Array  # W**2
    q_w2: Array  # |eta**2 c**2 - sin**2|**2 W**2
    w_a: Array  # W A (+ 1 where matched)
    den_s: Array  # D_s
    den_q: Array  # D_q


def _relative_index(n: Array, k: Array, n_i: Array) -> tuple[Array, Array, Array]:
    """``(Re(1 - eta**2), Re(eta**2), Im(eta**2))`` for ``eta = (n + ik) / n_i``.

    ``1 - eta**2`` is formed from ``n_i - n``, exact to rounding near index matching. One
    division by ``n_i**2``, the rest multiplications: in a fit each division of these
    per-curve scalars (and of their tangents) is a kernel of its own.
    """
    inv_n_i2 = 1 / (n_i * n_i)
    d = ((n_i - n) * (n_i + n) + k * k) * inv_n_i2
    return d, (n - k) * (n + k) * inv_n_i2, 2 * n * k * inv_n_i2


def _terms(cos_theta_i: Array, n: Array, k: Array, n_i: Array) -> _Terms:
    c = clamp_cos(cos_theta_i)
    d, a_eta, b_eta = _relative_index(n, k, n_i)
    c2 = c * c
    g2_re = stable_difference_of_c2(c2, d, a_eta)  # Re(g**2); Im(g**2) = b_eta
    n_num = d * d + b_eta * b_eta  # |1 - eta**2|**2
    # Matched exactly, not where |1 - eta**2|**2 underflows to 0: with n = n_i and k = 1e-300
    # (float64) R is about 1 below cos ~ 1e-150, not the 0 of a matched index.
    matched = (n == n_i) & (k == 0)
    # Within a few decades of underflow the products below leave the dtype's range: NaN
    # there, never a wrong number.
    in_range = matched | (n_num >= _N_MIN * float(np.finfo(c.dtype).tiny))
    # The scale t of (W, U) cancels from R (so it carries no gradient). It keeps the products
    # of four factors below in range: in float32 from |1 - eta**2| ~ 1e-16 (index matching)
    # to ~1e12 (radio-frequency metals) and down to |eta| ~ 3e-10 (a medium of much lower
    # index, where at normal incidence the products go as |eta**2|**4 before scaling).
    root_n = jnp.sqrt(jnp.where(matched, 1, n_num))
    eta2_abs = jnp.sqrt(a_eta * a_eta + b_eta * b_eta)
    t2 = jax.lax.stop_gradient(1 / (root_n * (1 + root_n) ** 2 * jnp.minimum(eta2_abs, 1)))
    two_t2, two_t = 2 * t2, 2 * jnp.sqrt(t2)
    eps = float(np.finfo(c.dtype).eps)
    floor = jnp.where((b_eta == 0) & (a_eta <= 1), eps * eps, 0)  # see w2 below
    # Total internal reflection: a lossless medium of lower index at and beyond the critical
    # angle (Re g**2 <= 0 as computed). R = 1 there whatever cos, n and n_i, so they carry no
    # derivative there (the formula's is rounding alone). k keeps its exact one-sided
    # derivative (R = 1 - O(k)): it enters through Im eta**2 only, the derivatives of
    # 1 - eta**2 and Re eta**2 in k being 0 at k = 0.
    total = (b_eta == 0) & (d > 0) & (g2_re <= 0)
    c, c2, g2_re, a_eta, n_num = (constant_where(total, x) for x in (c, c2, g2_re, a_eta, n_num))
    # sin**2 = 1 - c**2 rounds by at most half an ulp of 1, less than one ulp of cos moves
    # it, so R stays within its inputs' rounding ((1 - c)(1 + c) costs two more operations).
    s2 = 1 - c2
    modulus = safe_sqrt(g2_re * g2_re + b_eta * b_eta)  # |g|**2
    # W**2 = 2 t**2 w and U2 = 2 t U, with Re g = U / sqrt(2 w). w = 0 only where g = 0: at
    # the critical angle of a lossless medium of lower index and at index-matched grazing
    # incidence, where U = 0 and R (pinned) does not depend on W. For lossless media with
    # eta <= 1 the floor eps**2 is added to W**2, so that the products below neither vanish
    # nor underflow at g = 0 (their smallest there, in float32: ~1e-35) and the
    # derivatives, divided by them, stay finite. Elsewhere W**2 >= 3e-8 in float32 (at the
    # angle next to the critical one, where R is ill-conditioned), so the floor moves it by
    # at most 5e-7 of itself and Re g by half that. The product by 2 t**2 becomes a
    # multiply-add; a select between the two roots would sit on the loop's critical path.
    w = modulus + jnp.abs(g2_re)  # 2 max(Re g, Im g)**2
    w2 = two_t2 * w + floor
    u2 = jnp.where(g2_re >= 0, w * two_t, b_eta * two_t)
    big_w = jnp.sqrt(w2)
    # D_s = t sqrt(2w) |c + g|**2 and D_q = t sqrt(2w) |c g + sin**2|**2: sums of terms
    # >= 0, so without cancellation. D_s vanishes only at index-matched grazing incidence;
    # wherever the index is matched (numerator 0, R = 0) 1 is added to both, so that they
    # are >= 1 (W underflows there too). An addition of 0 elsewhere, fused into the
    # multiply-add (a select of 1 would compile to a branch in the loop).
    one = matched.astype(c.dtype)
    # c U2 = 0 exactly where R is 1 exactly (0 where matched): at grazing incidence, and
    # under total internal reflection, where U2 = 0 (Im eta**2 = 0 beyond the critical
    # angle, g = 0 at it); U2 > 0 everywhere else, and where c U2 underflows R is 1 to
    # rounding. Formed once, it is both the pin's test and a term of both denominators: as
    # many operations as c * sin**2 and two multiply-adds, so the pin costs none (R_s
    # alone, one: a multiply and an add for a multiply-add).
    c_u2 = c * u2
    den_s = (big_w * (c2 + modulus) + one) + c_u2
    w_a = big_w * (c2 * modulus + s2 * s2) + one  # t sqrt(2w) A, A = c**2 M + sin**4
    den_q = w_a + s2 * c_u2
    q = (c2 * a_eta - s2) ** 2 + (c2 * b_eta) ** 2  # |eta**2 c**2 - sin**2|**2
    return _Terms(
        pinned=c_u2 <= 0,
        matched=matched,
        valid=(n > 0) & (k >= 0) & (n_i > 0) & in_range,
        n_num=n_num,
        w2=w2,
        q_w2=q * w2,
        w_a=w_a,
        den_s=den_s,
        den_q=den_q,
    )


def _ratio(t: _Terms, num: Array, den: Array) -> Array:
    """``num / den`` clipped to ``[0, 1]``; 1 at grazing incidence and under total internal
    reflection; NaN for invalid input."""
    unmatched = (~t.matched).astype(den.dtype)  # R = 0, not 1, at index-matched grazing
    return jnp.where(t.valid, unit_ratio(num, den, t.pinned, unmatched), jnp.nan)


@jit
def _conductor_sp(cos_theta_i: Array, n: Array, k: Array, n_i: Array) -> tuple[Array, Array]:
    t = _terms(cos_theta_i, n, k, n_i)
    den_s2 = t.den_s * t.den_s
    n_w2 = t.n_num * t.w2
    return (
        _ratio(t, n_w2, den_s2),
        _ratio(t, n_w2 * t.q_w2, den_s2 * (t.den_q * t.den_q)),
    )


@jit
def _conductor_unpolarized(cos_theta_i: Array, n: Array, k: Array, n_i: Array) -> Array:
    t = _terms(cos_theta_i, n, k, n_i)
    num = (t.n_num * t.w2) * t.w_a
    return _ratio(t, num, (t.den_s * t.den_s) * t.den_q)


def conductor_sp_divided(cos_theta_i: Array, n: Array, k: Array, n_i: Array) -> tuple[Array, Array]:
    """``(R_s, R_p)`` as :func:`conductor_sp`, with ``g`` itself formed (its smaller part by a
    division) and each reflectance a quotient of squared moduli.

    The same accuracy as the homogeneous form (both are checked against the 60-digit
    reference). The one-curve fit uses it: there it compiles to faster kernels, while
    batches and plain evaluation are faster with the homogeneous form (see ``_fit.py``).
    """
    result: tuple[Array, Array] = _conductor_sp_divided(cos_theta_i, n, k, n_i)
    return result


@jit
def _conductor_sp_divided(
    cos_theta_i: Array, n: Array, k: Array, n_i: Array
) -> tuple[Array, Array]:
    c = clamp_cos(cos_theta_i)
    d, a_eta, b_eta = _relative_index(n, k, n_i)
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


@jit(static_argnames="polarization")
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
        ``n <= 0``, ``k < 0`` or ``n_i <= 0``, and beyond the range of the form evaluated:
        where the index is matched to within ``|1 - (n + ik)**2 / n_i**2| < 1e-16`` in
        float32 (``1e-151`` in float64) but not exactly (``n == n_i`` with ``k > 0``,
        however small, included), and where ``|n + ik| / n_i`` is below ``3e-10`` in
        float32 (``1e-77`` in float64).

    Notes
    -----
    Born & Wolf, *Principles of Optics*, §14.2 (reflection by a conducting medium), in the
    cancellation-free real form described in the module docstring (its homogeneous
    variant: two square roots and, unpolarised, one division an angle).

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> round(float(ff.conductor(1.0, 0.2, 3.0)), 6)  # = f0_from_ior(0.2, 3.0)
    0.923372
    >>> round(float(ff.conductor(0.5, 1.5, 0.0)), 6) == round(float(ff.dielectric(0.5, 1.5)), 6)
    True
    """
    c, n_, k_, n_i_ = as_float(cos_theta_i, n, k, n_i)
    if polarization == "unpolarized":
        return conductor_unpolarized(c, n_, k_, n_i_)
    r_s, r_p = conductor_sp(c, n_, k_, n_i_)
    return select_polarization(r_s, r_p, polarization)
