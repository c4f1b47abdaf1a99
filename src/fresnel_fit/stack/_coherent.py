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
ambient, and rescaled at the bottom of each layer by the power of two ``2**-k`` that
brings their largest part into ``[1, 2)``: exact (no rounding), so ``r`` is what it would
be without it (the fields at the top have grown through one layer only: the matrix above
is bounded). The scales (``exp(-i delta)`` and ``2**-k``) enter only the transmission amplitude,

    r = (Y_0 E - H) / (Y_0 E + H),   t = 2 Y_0 exp(i sum(delta)) 2**-sum(k) / (Y_0 E + H)

so ``t`` underflows to 0 through an opaque stack instead of overflowing on the way. The
rescaling carries no derivative (the scale cancels from the quotients exactly, so the
derivative of the quotient is that of the exact formula).

All of it is real arithmetic on the parts (:class:`._pair.Pair`), which XLA:CPU
vectorises, and ``cos``, ``sin`` of the phase come from one range reduction
(:func:`fresnel_fit._elementary.sincos`) and the double-angle formulas.

A zero-thickness layer is the identity matrix exactly: it equals no layer.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .._elementary import expm1, sincos
from .._safe import safe_div
from ._pair import Pair
from ._waves import Media, normal_parts, permittivity

__all__ = ["Amplitudes", "coherent", "k0d_phi", "phase_q"]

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
    """What the loop over the layers carries, each part one complex array: XLA:CPU computes
    every carried array in a loop of its own, and a complex one holds two real parts that
    one evaluation gives (a :class:`Pair` would be computed twice)."""

    e_s: Array
    h_s: Array
    e_p: Array
    h_p: Array
    exponents: Array  # (s) + i (p)
    phase: Array  # sum of delta = k0 d g over the layers below
    # computed ahead, each in a loop of its own (once, not once for each part of the fields
    # that uses them): g of this layer and the next, q of this layer
    g: Array
    g_above: Array
    q: Array


def phase_q(k0d: Array, g: Pair) -> Pair:
    """``q = expm1(2 i delta) / 2`` for ``delta = k0d g``.

    With ``2 i delta = x + i y`` (``x <= 0``), ``m = expm1(x)`` and ``s, c`` the sine and
    cosine of ``y / 2``: ``expm1(2 i delta) = m - 2 s**2 (1 + m) + 2 i s c (1 + m)``, both
    real terms of one sign (no cancellation) and three real transcendentals in all.
    """
    m = expm1(-2 * k0d * g.im)
    s, c = sincos(k0d * g.re)
    exp_x = 1 + m
    return Pair(0.5 * m - s * s * exp_x, s * c * exp_x)


def k0d_phi(k0d: Array, g: Pair, q: Pair) -> Pair:
    """``k0d phi(2 i delta) = k0d expm1(w) / w`` for ``w = 2 i delta = 2 i k0d g``, from
    ``q = expm1(w) / 2`` (:func:`phase_q`)."""
    w = Pair(-2 * k0d * g.im, 2 * k0d * g.re)
    # phi is entire: a series near 0, where the quotient's guard would otherwise zero the
    # derivative of a zero-thickness layer.
    near = jnp.abs(w.re) + jnp.abs(w.im) < _SERIES_BELOW
    series = 1 + w * (0.5 + w * (1 / 6 + w * (1 / 24 + w * (1 / 120))))
    safe_w = Pair(jnp.where(near, 1, w.re), jnp.where(near, 0, w.im))
    quotient = Pair(jnp.where(near, 0, 2 * q.re), jnp.where(near, 0, 2 * q.im)) / safe_w
    phi = Pair(jnp.where(near, series.re, quotient.re), jnp.where(near, series.im, quotient.im))
    return phi * k0d


def _larger(a: Array, b: Array) -> Array:
    """The larger of ``a`` and ``b`` by a select: ``jnp.maximum`` (NaN-propagating) splits
    XLA:CPU's vector loops into scalar code."""
    return jnp.where(a > b, a, b)


def _power_of_two(x: Array) -> Array:
    """``k`` with ``2**k <= x < 2**(k + 1)`` for a normal ``x >= 0``, read from its exponent
    bits; 0 for 0, subnormals, inf and NaN (a vanishing field: never for a passive stack).
    Clipped so that ``2**-k`` is normal too."""
    info = np.finfo(x.dtype)
    bias, bits = info.maxexp - 1, info.nmant
    as_int = jax.lax.bitcast_convert_type(x, jnp.int64 if x.dtype.itemsize == 8 else jnp.int32)
    biased = as_int >> bits
    normal = (biased > 0) & (biased < 2 * bias + 1)
    k = biased - bias
    k = jnp.where(k < 1 - bias, 1 - bias, jnp.where(k > bias - 1, bias - 1, k))
    return jnp.where(normal, k, 0)


def _times_power_of_two(x: Pair, k: Array) -> Pair:
    """``x 2**-k``, exact, for ``|k| < bias``."""
    info = np.finfo(x.re.dtype)
    scale = jax.lax.bitcast_convert_type((info.maxexp - 1 - k) << info.nmant, x.re.dtype)
    return x * scale


def _step(f: _Fields, q: Pair, over_y: Pair, y_sine: Pair) -> _Fields:
    """One layer for one polarisation: the fields at its bottom rescaled, then
    ``E' = (1 + q) E - i (sin / Y) H`` and ``H' = (1 + q) H - i (Y sin) E`` (the matrix
    scaled by ``exp(i delta)``). Rescaling before the layer, not after, lets each part of
    ``E'`` and ``H'`` be computed without the others."""
    largest = _larger(
        _larger(jnp.abs(f.e.re), jnp.abs(f.e.im)), _larger(jnp.abs(f.h.re), jnp.abs(f.h.im))
    )
    k = _power_of_two(jax.lax.stop_gradient(largest))
    e, h = _times_power_of_two(f.e, k), _times_power_of_two(f.h, k)
    e_top = e + q * e + (over_y * h).times_minus_i()
    h_top = h + q * h + (y_sine * e).times_minus_i()
    return _Fields(e_top, h_top, f.exponent + k.astype(e.re.dtype))


_Layer = tuple[Array, Array, Array]  # k0 d, n, k


def _layer(carry: _Carry, layers: tuple[_Layer, _Layer, _Layer], m: Media) -> tuple[_Carry, None]:
    """One layer of the recursion, both polarisations from one evaluation of its phase;
    ``layers``: ``(k0 d, n, k)`` of this layer and of the two above (whose ``q`` and ``g`` this
    step computes)."""
    (k0d, n, k), (above_k0d, _, _), (_, two_up_n, two_up_k) = layers
    g, q = Pair.of(carry.g), Pair.of(carry.q)
    eps = permittivity(n, k)  # N**2
    over_g = k0d_phi(k0d, g, q)  # sin(delta) exp(i delta) / g
    sine = q.times_minus_i()  # sin(delta) exp(i delta) = q / i
    s = _step(_fields(carry, "s"), q, over_g, g * sine)  # Y_s = g
    p = _step(_fields(carry, "p"), q, over_g * eps, (g / eps) * sine)  # Y_p = g / N**2
    out = _Carry(
        e_s=s.e.complex(),
        h_s=s.h.complex(),
        e_p=p.e.complex(),
        h_p=p.h.complex(),
        exponents=jax.lax.complex(s.exponent, p.exponent),
        phase=carry.phase + (g * k0d).complex(),
        g=carry.g_above,
        g_above=normal_parts(m.cos_theta_0, m.n_0, two_up_n, two_up_k).complex(),
        q=phase_q(above_k0d, Pair.of(carry.g_above)).complex(),
    )
    return jax.tree.map(lambda x: jnp.broadcast_to(x, carry.e_s.shape), out), None


def _fields(carry: _Carry, polarization: str) -> _Fields:
    if polarization == "s":
        return _Fields(Pair.of(carry.e_s), Pair.of(carry.h_s), jnp.real(carry.exponents))
    return _Fields(Pair.of(carry.e_p), Pair.of(carry.h_p), jnp.imag(carry.exponents))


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
    ``thickness`` ``(M - 2, ...)`` in the unit of ``2 pi / k0`` (of shape ``(...)``); the
    ``...`` broadcast together.
    """
    eps_in, eps_out = permittivity(media.n[0], media.k[0]), permittivity(media.n[-1], media.k[-1])
    g_in, g_out = media.g(0), media.g(-1)
    batch = jnp.broadcast_shapes(k0.shape, thickness.shape[1:], g_out.re.shape, media.n.shape[1:])
    y_s = Pair(jnp.broadcast_to(g_out.re, batch), jnp.broadcast_to(g_out.im, batch))
    y_p = y_s / eps_out
    # from the substrate up: the outgoing wave (E, H) = (1, Y_sub)
    ones, zeros = jnp.ones_like(y_s.re), jnp.zeros_like(y_s.re)
    layers = (k0 * thickness, media.n[1:-1], media.k[1:-1])
    g = normal_parts(media.cos_theta_0, media.n_0, layers[1][-2:], layers[2][-2:])
    first_g = jnp.broadcast_to(g.complex()[-1:].sum(axis=0), batch)  # (none without layers)
    second_g = jnp.broadcast_to(g.complex()[-2:-1].sum(axis=0), batch)
    first_q = phase_q(layers[0][-1:].sum(axis=0), Pair.of(first_g))
    carry = _Carry(
        e_s=jax.lax.complex(ones, zeros),
        h_s=y_s.complex(),
        e_p=jax.lax.complex(ones, zeros),
        h_p=y_p.complex(),
        exponents=jax.lax.complex(zeros, zeros),
        phase=jax.lax.complex(zeros, zeros),
        g=first_g,
        g_above=second_g,
        q=jnp.broadcast_to(first_q.complex(), batch),
    )

    # each step gets its layer and the two above (copies of the top one past the top)
    def shifted(x: Array, by: int) -> Array:
        return jnp.concatenate([jnp.repeat(x[:1], by, axis=0), x[:-by]])[: x.shape[0]]

    above = jax.tree.map(lambda x: shifted(x, 1), layers)
    two_up = jax.tree.map(lambda x: shifted(x, 2), layers)
    out, _ = jax.lax.scan(
        lambda c, x: _layer(c, x, media), carry, (layers, above, two_up), reverse=True
    )
    ends = [
        _ends(_fields(out, "s"), g_in, y_s, Pair.of(out.phase)),
        _ends(_fields(out, "p"), g_in / eps_in, y_p, Pair.of(out.phase)),
    ]
    return Amplitudes(*(jnp.stack(parts) for parts in zip(*ends, strict=True)))
