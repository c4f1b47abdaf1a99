"""``sin``, ``cos`` and ``expm1`` in plain arithmetic, which XLA:CPU compiles to vector code.

XLA:CPU evaluates ``jnp.sin`` and ``jnp.cos`` of ``float64`` by a call per element, and the
clamps inside its ``exp`` and ``expm1`` (NaN-propagating minimum and maximum) split a fused
loop into scalar code; the range reductions and polynomials below are selects, roundings
and products only. The methods are Cephes' (S. L. Moshier, *Methods and Programs for
Mathematical Functions*, 1989).

**sin, cos** (``sin.c``, ``sinf.c``):

    x = q pi/2 + r,   q = round(2 x / pi),   |r| <= pi/4,

with ``q pi/2`` subtracted in three parts (Cody and Waite), the first with few enough
significant bits that ``q`` times it is exact, and ``sin r``, ``cos r`` from minimax
polynomials in ``r**2`` on ``[-pi/4, pi/4]``; the quadrant ``q mod 4`` picks the signs and
which of the two is which. Accurate to a few units in the last place while ``q`` times the
first part is exact: ``|x| < 2**27`` for ``float64``, ``|x| < 2**15`` for ``float32``; beyond,
the reduction loses bits, and ``r`` is clamped to ``[-pi/2, pi/2]`` so that both results
stay bounded (by ``1 + 1e-9``), with no meaning left.
Derivatives are ``cos`` and ``-sin`` of the same evaluation (not the polynomials' own).

**expm1** (``expm1.c``, ``exp.c``): ``x = n log 2 + r`` with ``n = round(x / log 2)``,
``|r| <= log(2) / 2`` (``n log 2`` subtracted in two parts), ``expm1(r)`` from Cephes'
rational function ``2 r P(r**2) / (Q(r**2) - r P(r**2))`` (for ``|r| <= 1/2``), and

    expm1(x) = 2**n expm1(r) + (2**n - 1),

whose second term is exact and, for ``n < 0``, at least twice the first in modulus (no
cancellation: a few units in the last place). For ``x <= 0`` (the domain used here; NaN stays NaN),
``-1`` exactly below ``-700`` (``float64``) or ``-80`` (``float32``). Derivative ``exp(x)``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

__all__ = ["expm1", "sincos"]

#: ``sin(r) = r + r**3 P(r**2)`` and ``cos(r) = 1 - r**2 / 2 + r**4 C(r**2)``, highest first.
_SIN = (
    1.58962301576546568060e-10,
    -2.50507477628578072866e-8,
    2.75573136213857245213e-6,
    -1.98412698295895385996e-4,
    8.33333333332211858878e-3,
    -1.66666666666666307295e-1,
)
_COS = (
    -1.13585365213876817300e-11,
    2.08757008419747316778e-9,
    -2.75573141792967388112e-7,
    2.48015872888517045348e-5,
    -1.38888888888730564116e-3,
    4.16666666666665929218e-2,
)
#: pi/2 in three parts, the first of 26 (float64) or 8 (float32) significant bits.
_HALF_PI_PARTS = {
    8: (
        2 * 7.85398125648498535156e-1,
        2 * 3.77489470793079817668e-8,
        2 * 2.69515142907905952645e-15,
    ),
    4: (2 * 0.78515625, 2 * 2.4187564849853515625e-4, 2 * 3.77489497744594108e-8),
}


_R_BOUND = math.pi / 2  # |r| <= pi/4 in the exact range; the polynomials stay bounded to pi/2


def _poly(coefficients: tuple[float, ...], z: Array) -> Array:
    out = jnp.full_like(z, coefficients[0])
    for c in coefficients[1:]:
        out = out * z + c
    return out


def _sincos(x: Array) -> tuple[Array, Array]:
    parts = _HALF_PI_PARTS[8 if x.dtype.itemsize >= 8 else 4]
    q = jnp.round(x * (2 / jnp.pi))
    r = ((x - q * parts[0]) - q * parts[1]) - q * parts[2]
    # beyond the exact range r can be anything: clamped, so that both stay bounded
    r = jnp.where(r > _R_BOUND, _R_BOUND, jnp.where(r < -_R_BOUND, -_R_BOUND, r))
    z = r * r
    sin_r = r + r * z * _poly(_SIN, z)
    cos_r = 1 - 0.5 * z + z * z * _poly(_COS, z)
    quadrant = q - 4 * jnp.floor(q * 0.25)  # q mod 4, exact in floating point
    swap = (quadrant == 1) | (quadrant == 3)
    s = jnp.where(swap, cos_r, sin_r)
    c = jnp.where(swap, sin_r, cos_r)
    s = jnp.where(quadrant >= 2, -s, s)
    c = jnp.where((quadrant == 1) | (quadrant == 2), -c, c)
    return s, c


@jax.custom_jvp
def sincos(x: Array) -> tuple[Array, Array]:
    """``(sin(x), cos(x))`` for a real floating ``x`` (module docstring for the accuracy)."""
    return _sincos(x)


@sincos.defjvp
def _sincos_jvp(
    primals: tuple[Array], tangents: tuple[Array]
) -> tuple[tuple[Array, Array], tuple[Array, Array]]:
    (x,), (dx,) = primals, tangents
    s, c = _sincos(x)
    return (s, c), (c * dx, -s * dx)


#: ``expm1(r) = 2 r P(r**2) / (Q(r**2) - r P(r**2))`` on ``[-1/2, 1/2]``, highest first.
_EXPM1_P = (1.2617719307481059087798e-4, 3.0299440770744196129956e-2, 9.9999999999999999991025e-1)
_EXPM1_Q = (
    3.0019850513866445504159e-6,
    2.5244834034968410419224e-3,
    2.2726554820815502876593e-1,
    2.0000000000000000000897e0,
)
#: log 2 in two parts, the first with few enough bits that ``n`` times it is exact.
_LOG2_PARTS = {
    8: (6.93145751953125e-1, 1.42860682030941723212e-6),
    4: (0.693359375, -2.12194440e-4),
}
#: Below this ``x``, ``exp(x)`` is below half a unit in the last place of 1: ``expm1 = -1``.
_EXPM1_FLOOR = {8: -700.0, 4: -80.0}


def _expm1(x: Array) -> Array:
    size = 8 if x.dtype.itemsize >= 8 else 4
    x = jnp.where(x < _EXPM1_FLOOR[size], _EXPM1_FLOOR[size], x)
    n = jnp.round(x * (1 / math.log(2)))
    r = (x - n * _LOG2_PARTS[size][0]) - n * _LOG2_PARTS[size][1]
    z = r * r
    rp = r * _poly(_EXPM1_P, z)
    em1_r = 2 * rp / (_poly(_EXPM1_Q, z) - rp)
    info = np.finfo(x.dtype)
    int_type = jnp.int64 if size == 8 else jnp.int32
    bits = (n.astype(int_type) + (info.maxexp - 1)) << info.nmant
    two_n = jax.lax.bitcast_convert_type(bits, x.dtype)
    return two_n * em1_r + (two_n - 1)


@jax.custom_jvp
def expm1(x: Array) -> Array:
    """``exp(x) - 1`` for a real floating ``x <= 0`` (module docstring for the accuracy)."""
    return _expm1(x)


@expm1.defjvp
def _expm1_jvp(primals: tuple[Array], tangents: tuple[Array]) -> tuple[Array, Array]:
    (x,), (dx,) = primals, tangents
    m = _expm1(x)
    return m, (1 + m) * dx
