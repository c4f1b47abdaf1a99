"""Reflection and transmission amplitudes of a coherent stack by a normalised transfer matrix.

Within layer ``j`` (thickness ``d``, normal component ``g``, admittance ``Y``, phase
``delta = 2 pi d g / lambda``) the tangential fields at its top follow from those at its
bottom by the characteristic matrix (Abelès; Born & Wolf, *Principles of Optics*, §1.6.2)

    [E]        [ cos delta          -i sin(delta) / Y ] [E]
    [H]_top  = [ -i Y sin(delta)     cos delta        ] [H]_bottom

whose entries grow as ``exp(|Im delta|)``: a 1 mm absorber overflows any float. Multiplied by
``exp(i delta)``, a complex scale that only shrinks (``Im delta >= 0``, :mod:`._waves`), they
are

    cos(delta) exp(i delta) = 1 + expm1(2 i delta) / 2
    sin(delta) exp(i delta) = expm1(2 i delta) / (2 i)
    sin(delta) exp(i delta) / g = (2 pi d / lambda) phi(2 i delta),  phi(w) = expm1(w) / w

all bounded by 1 in modulus (times ``2 pi d / lambda`` for the last), with no exponential
that grows, no cancellation for thin layers (``expm1``), and no division by ``g``, which
vanishes at a layer's critical angle (``phi`` is entire). The fields are carried from the
substrate, where ``(E, H) = (1, Y_sub)`` (the outgoing wave only), up to the ambient, and
rescaled after each layer by the largest of their parts; the scales (``exp(-i delta)`` and
the rescaling) are summed as a logarithm and enter only the transmission amplitude,

    r = (Y_0 E - H) / (Y_0 E + H),   t = 2 Y_0 exp(sum(i delta - log nu)) / (Y_0 E + H)

so ``t`` underflows to 0 through an opaque stack instead of overflowing on the way. ``r``
does not depend on the scales. The rescaling carries no derivative (the scale cancels from
the quotients exactly, so the derivative of the quotient is that of the exact formula).

A zero-thickness layer is the identity matrix exactly: it equals no layer.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from .._safe import safe_div

__all__ = ["Amplitudes", "coherent"]

#: Below this ``|w|`` the series of ``phi(w) = expm1(w) / w`` (to ``w**4``) is exact to
#: ``|w|**5 / 720 < 1e-18``; above it the quotient is exact to rounding (``expm1`` is).
_SERIES_BELOW = 1e-3


class Amplitudes(NamedTuple):
    """Amplitudes of one coherent group, each of shape ``(2, ...)`` (s, then p)."""

    r: Array  # reflected over incident, tangential E (s) or H (p)
    t: Array  # transmitted over incident, same field
    transmittance: Array  # |t|**2 Re(Y_out) / Re(Y_in), as tmm's coh_tmm defines T


def expm1_complex(w: Array) -> Array:
    """``exp(w) - 1`` without cancellation for small ``w``: ``expm1(x) cos(y) - 2 sin(y/2)**2
    + i exp(x) sin(y)``, both real terms of one sign where ``x <= 0`` and ``|y| < pi``."""
    x, y = jnp.real(w), jnp.imag(w)
    half = jnp.sin(0.5 * y)
    return (jnp.expm1(x) * jnp.cos(y) - 2 * half * half) + 1j * (jnp.exp(x) * jnp.sin(y))


def phi(w: Array, em1: Array) -> Array:
    """``expm1(w) / w`` (``em1`` = ``expm1(w)``), entire: a series near 0, where the quotient's
    guard would otherwise zero the derivative of a zero-thickness layer."""
    near = jnp.abs(jnp.real(w)) + jnp.abs(jnp.imag(w)) < _SERIES_BELOW
    safe_w = jnp.where(near, 1, w)
    series = 1 + w * (1 / 2 + w * (1 / 6 + w * (1 / 24 + w / 120)))
    return jnp.where(near, series, jnp.where(near, 1, em1) / safe_w)


def _layer(
    carry: tuple[Array, Array, Array], layer: tuple[Array, Array, Array, Array]
) -> tuple[tuple[Array, Array, Array], None]:
    """One layer of the recursion: fields from its bottom to its top, rescaled."""
    e, h, log_scale = carry
    k0d, g, y, eps = layer  # 2 pi d / lambda, g, (Y_s, Y_p), (1, N**2)
    w = 2j * k0d * g
    em1 = expm1_complex(w)
    diagonal = 1 + 0.5 * em1  # cos(delta) exp(i delta)
    sine = em1 / 2j  # sin(delta) exp(i delta)
    over_y = (k0d * phi(w, em1)) * eps  # sin(delta) exp(i delta) / Y
    e_top = diagonal * e - 1j * over_y * h
    h_top = diagonal * h - 1j * (y * sine) * e
    parts = jnp.stack([jnp.real(e_top), jnp.imag(e_top), jnp.real(h_top), jnp.imag(h_top)])
    nu = jax.lax.stop_gradient(jnp.max(jnp.abs(parts), axis=0))
    nu = jnp.where(nu > 0, nu, 1)  # a vanishing field (never for a passive stack)
    return (e_top / nu, h_top / nu, log_scale + (1j * k0d * g - jnp.log(nu))), None


def coherent(k0: Array, g: Array, y: Array, index: Array, thickness: Array) -> Amplitudes:
    """Amplitudes for incidence from medium 0 onto medium ``M - 1`` through the layers between.

    ``g`` and ``index`` of shape ``(..., M)``, ``y`` of shape ``(2, ..., M)`` (:mod:`._waves`),
    ``thickness`` ``(..., M - 2)`` in the unit of ``2 pi / k0``.
    """
    y_in, y_out = y[..., 0], y[..., -1]
    e = jnp.ones_like(y_out)
    carry = (e, y_out, jnp.zeros_like(y_out))
    eps = jnp.stack([jnp.ones_like(index), index * index])  # Y_s / g = 1, g / Y_p = N**2
    k0d = k0[..., None] * thickness
    layers = (
        jnp.moveaxis(k0d, -1, 0),
        jnp.moveaxis(g[..., 1:-1], -1, 0),
        jnp.moveaxis(y[..., 1:-1], -1, 0),
        jnp.moveaxis(eps[..., 1:-1], -1, 0),
    )
    (e, h, log_scale), _ = jax.lax.scan(_layer, carry, layers, reverse=True)
    y_e = y_in * e
    den = y_e + h
    # den = 0 only where Y_0 = 0 (grazing incidence) and H = 0 (a substrate of the ambient's
    # index, also at grazing): the index-matched limit, r = 0 and t = 1.
    zero = den == 0
    safe = jnp.where(zero, 1, den)
    r = jnp.where(zero, 0, (y_e - h) / safe)
    t_over_y = 2 * jnp.exp(log_scale) / safe  # t / Y_0
    t = jnp.where(zero, 1, y_in * t_over_y)
    # |t|**2 / Re(Y_0) = |Y_0|**2 / Re(Y_0) |t / Y_0|**2, and |Y_0|**2 / Re(Y_0) = Y_0 for the
    # real admittance of a lossless ambient: no division by Y_0, which vanishes at grazing
    # incidence (T = 0 there, with its exact derivative). A complex Y_0 (an absorbing medium
    # inside a partly incoherent stack) carries no power where Re(Y_0) = 0.
    y_re = jnp.real(y_in)
    gain = jnp.where(jnp.imag(y_in) == 0, y_re, safe_div(jnp.abs(y_in) ** 2, y_re))
    big_t = gain * jnp.real(y_out) * (jnp.real(t_over_y) ** 2 + jnp.imag(t_over_y) ** 2)
    return Amplitudes(r=r, t=t, transmittance=jnp.where(zero, 1, big_t))
