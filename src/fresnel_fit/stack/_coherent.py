"""Reflection and transmission amplitudes of a coherent stack by a normalised transfer matrix.

Within layer ``j`` (thickness ``d``, normal component ``g``, admittance ``Y``, phase
``delta = 2 pi d g / lambda``) the tangential fields at its top follow from those at its
bottom by the characteristic matrix (Abelès; Born & Wolf, *Principles of Optics*, §1.6.2)

    [E]        [ cos delta          -i sin(delta) / Y ] [E]
    [H]_top  = [ -i Y sin(delta)     cos delta        ] [H]_bottom

whose entries grow as ``exp(|Im delta|)``: a 1 mm absorber overflows any float. Multiplied by
``exp(i delta)``, a complex scale that only shrinks (``Im delta >= 0``, :mod:`._waves`), they
are, with ``q = expm1(2 i delta) / 2``,

    cos(delta) exp(i delta) = 1 + q
    Y sin(delta) exp(i delta) = -i Y q
    sin(delta) exp(i delta) / g = (2 pi d / lambda) phi(2 i delta),  phi(w) = expm1(w) / w

all bounded by 1 in modulus (times ``|Y|`` and ``2 pi d / lambda``), with no exponential
that grows, no cancellation for thin layers (``expm1``), and no division by ``g``, which
vanishes at a layer's critical angle (``phi`` is entire). ``q`` and ``phi`` depend on the
layer and the point, not on the polarisation: both polarisations share them, and differ
only by ``Y`` (``g`` or ``g / N**2``) and ``1 / Y = (1 or N**2) / g``. The fields are carried
from the substrate, where ``(E, H) = (1, Y_sub)`` (the outgoing wave only), up to the
ambient, and rescaled after each layer by the power of two ``2**-k`` that brings their
largest part into ``[1, 2)``: exact (no rounding), so ``r`` is what it would be without
it. The scales (``exp(-i delta)`` and ``2**-k``) enter only the transmission amplitude,

    r = (Y_0 E - H) / (Y_0 E + H),   t = 2 Y_0 exp(i sum(delta)) 2**-sum(k) / (Y_0 E + H)

so ``t`` underflows to 0 through an opaque stack instead of overflowing on the way. The
rescaling carries no derivative (the scale cancels from the quotients exactly, so the
derivative of the quotient is that of the exact formula).

All of it is real arithmetic on the parts (:class:`._pair.Pair`), which XLA:CPU
vectorises, and ``cos``, ``sin`` of the phase come from one range reduction
(:func:`fresnel_fit._sincos.sincos`) and the double-angle formulas.

A zero-thickness layer is the identity matrix exactly: it equals no layer.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from .._safe import safe_div
from .._sincos import sincos
from ._pair import Pair
from ._waves import Media, permittivity

__all__ = ["Amplitudes", "coherent", "phase_factors"]

#: Below this ``|w|`` the series of ``phi(w) = expm1(w) / w`` (to ``w**4``) is exact to
#: ``|w|**5 / 720 < 1e-18``; above it the quotient is exact to rounding (``expm1`` is).
_SERIES_BELOW = 1e-3


class Amplitudes(NamedTuple):
    """Amplitudes of one coherent group, each of shape ``(2, ...)`` (s, then p)."""

    r: Array  # reflected over incident, tangential E (s) or H (p)
    t: Array  # transmitted over incident, same field
    reflectance: Array  # |r|**2
    transmittance: Array  # |t|**2 Re(Y_out) / Re(Y_in), as tmm's coh_tmm defines T


class _Fields(NamedTuple):
    """Tangential fields of one polarisation at an interface, and the power of two taken
    out of them so far."""

    e: Pair
    h: Pair
    exponent: Array  # sum of k, integer-valued (exact)


class _Carry(NamedTuple):
    s: _Fields
    p: _Fields
    phase: Pair  # sum of k0 d g over the layers below: the phase delta, summed


def phase_factors(k0d: Array, g: Pair) -> tuple[Pair, Pair]:
    """``q = expm1(2 i delta) / 2`` and ``k0 d phi(2 i delta)`` for ``delta = k0 d g``.

    With ``2 i delta = x + i y`` (``x <= 0``), ``m = expm1(x)`` and ``s, c`` the sine and
    cosine of ``y / 2``: ``expm1(2 i delta) = m - 2 s**2 (1 + m) + 2 i s c (1 + m)``, both
    real terms of one sign (no cancellation) and three real transcendentals in all.
    """
    x = -2 * k0d * g.im
    m = jnp.expm1(x)
    s, c = sincos(k0d * g.re)
    exp_x = 1 + m
    q = Pair(0.5 * m - s * s * exp_x, s * c * exp_x)
    w = Pair(x, 2 * k0d * g.re)
    # phi is entire: a series near 0, where the quotient's guard would otherwise zero the
    # derivative of a zero-thickness layer.
    near = jnp.abs(w.re) + jnp.abs(w.im) < _SERIES_BELOW
    series = 1 + w * (0.5 + w * (1 / 6 + w * (1 / 24 + w * (1 / 120))))
    safe_w = Pair(jnp.where(near, 1, w.re), jnp.where(near, 0, w.im))
    quotient = Pair(jnp.where(near, 0, 2 * q.re), jnp.where(near, 0, 2 * q.im)) / safe_w
    phi = Pair(jnp.where(near, series.re, quotient.re), jnp.where(near, series.im, quotient.im))
    return q, phi * k0d


def _power_of_two(x: Array) -> Array:
    """``k`` with ``2**k <= x < 2**(k + 1)`` for a normal ``x >= 0``, read from its exponent
    bits; 0 for 0, subnormals, inf and NaN (a vanishing field: never for a passive stack).
    Clipped so that ``2**-k`` is normal too."""
    info = jnp.finfo(x.dtype)
    bias, bits = info.maxexp - 1, info.nmant
    as_int = jax.lax.bitcast_convert_type(x, jnp.int64 if x.dtype.itemsize == 8 else jnp.int32)
    biased = as_int >> bits
    normal = (biased > 0) & (biased < 2 * bias + 1)
    return jnp.where(normal, jnp.clip(biased - bias, 1 - bias, bias - 1), 0)


def _times_power_of_two(x: Pair, k: Array) -> Pair:
    """``x 2**-k``, exact, for ``|k| < bias``."""
    info = jnp.finfo(x.re.dtype)
    scale = jax.lax.bitcast_convert_type((info.maxexp - 1 - k) << info.nmant, x.re.dtype)
    return x * scale


def _step(f: _Fields, q: Pair, over_y: Pair, y_sine: Pair) -> _Fields:
    """One layer for one polarisation: ``E' = (1 + q) E - i (sin / Y) H``,
    ``H' = (1 + q) H - i (Y sin) E`` (the exp(i delta)-scaled matrix), then rescaled."""
    e = f.e + q * f.e + (over_y * f.h).times_minus_i()
    h = f.h + q * f.h + (y_sine * f.e).times_minus_i()
    largest = jnp.maximum(
        jnp.maximum(jnp.abs(e.re), jnp.abs(e.im)), jnp.maximum(jnp.abs(h.re), jnp.abs(h.im))
    )
    k = _power_of_two(jax.lax.stop_gradient(largest))
    return _Fields(
        _times_power_of_two(e, k), _times_power_of_two(h, k), f.exponent + k.astype(e.re.dtype)
    )


def _layer(carry: _Carry, layer: tuple[Array, Pair, Pair]) -> tuple[_Carry, None]:
    """One layer of the recursion, both polarisations from one evaluation of its phase."""
    k0d, g, eps = layer  # 2 pi d / lambda, g, N**2
    q, k0d_phi = phase_factors(k0d, g)
    sine = q.times_minus_i()  # sin(delta) exp(i delta) = q / i
    s = _step(carry.s, q, k0d_phi, g * sine)  # Y_s = g
    p = _step(carry.p, q, k0d_phi * eps, (g / eps) * sine)  # Y_p = g / N**2
    return _Carry(s, p, carry.phase + g * k0d), None


def _ends(f: _Fields, y_in: Pair, y_out: Pair, phase: Pair) -> Amplitudes:
    """``r``, ``t``, ``R`` and ``T`` of one polarisation from the fields at the top."""
    dtype = f.e.re.dtype
    y_e = y_in * f.e
    num, den = y_e - f.h, y_e + f.h
    # den = 0 only where Y_0 = 0 (grazing incidence) and H = 0 (a substrate of the ambient's
    # index, also at grazing): the index-matched limit, r = 0 and t = 1.
    zero = (den.re == 0) & (den.im == 0)
    safe = Pair(jnp.where(zero, 1, den.re), jnp.where(zero, 0, den.im))
    r = (num / safe).complex()
    big_r = num.abs2() / safe.abs2()
    # t / Y_0 = 2 exp(i sum(delta)) 2**-sum(k) / den: its modulus from one real exp
    log_modulus = -phase.im - f.exponent * jnp.log(jnp.asarray(2, dtype))
    s, c = sincos(phase.re)
    t_over_y = (Pair(c, s) * (2 * jnp.exp(log_modulus))) / safe
    t_abs2 = 4 * jnp.exp(2 * log_modulus) / safe.abs2()
    # |t|**2 / Re(Y_0) = |Y_0|**2 / Re(Y_0) |t / Y_0|**2, and |Y_0|**2 / Re(Y_0) = Y_0 for the
    # real admittance of a lossless ambient: no division by Y_0, which vanishes at grazing
    # incidence (T = 0 there, with its exact derivative). A complex Y_0 (an absorbing medium
    # inside a partly incoherent stack) carries no power where Re(Y_0) = 0.
    gain = jnp.where(y_in.im == 0, y_in.re, safe_div(y_in.abs2(), y_in.re))
    return Amplitudes(
        r=jnp.where(zero, 0, r),
        t=jnp.where(zero, 1, (y_in * t_over_y).complex()),
        reflectance=jnp.where(zero, 0, big_r),
        transmittance=jnp.where(zero, 1, gain * y_out.re * t_abs2),
    )


def coherent(k0: Array, media: Media, thickness: Array) -> Amplitudes:
    """Amplitudes for incidence from medium 0 onto medium ``M - 1`` through the layers between.

    ``media`` of shape ``(M, ...)`` (the medium axis first, :class:`._waves.Media`),
    ``thickness`` ``(M - 2, ...)`` in the unit of ``2 pi / k0`` (of shape ``(...)``).
    """
    eps = permittivity(media.n, media.k)
    g = media.g
    y_s = Pair(g.re[-1], g.im[-1])
    y_p = y_s / Pair(eps.re[-1], eps.im[-1])
    ones = jnp.ones_like(y_s.re)
    zeros = jnp.zeros_like(ones)
    carry = _Carry(
        s=_Fields(Pair(ones, zeros), y_s, zeros),
        p=_Fields(Pair(ones, zeros), y_p, zeros),
        phase=Pair(zeros, zeros),
    )
    layers = (
        k0 * thickness,
        Pair(g.re[1:-1], g.im[1:-1]),
        Pair(eps.re[1:-1], eps.im[1:-1]),
    )
    out, _ = jax.lax.scan(_layer, carry, layers, reverse=True)
    g_in = Pair(g.re[0], g.im[0])
    ends = [
        _ends(out.s, g_in, y_s, out.phase),
        _ends(out.p, g_in / Pair(eps.re[0], eps.im[0]), y_p, out.phase),
    ]
    return Amplitudes(*(jnp.stack(parts) for parts in zip(*ends, strict=True)))
