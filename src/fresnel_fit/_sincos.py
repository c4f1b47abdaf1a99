"""``sin(x)`` and ``cos(x)`` of one argument from one range reduction, in plain arithmetic.

XLA:CPU evaluates ``jnp.sin`` and ``jnp.cos`` of ``float64`` by a call per element, where
the polynomials below compile to vector instructions. The method is Cephes' (S. L. Moshier,
*Methods and Programs for Mathematical Functions*, 1989; ``sin.c``, ``sinf.c``):

    x = q pi/2 + r,   q = round(2 x / pi),   |r| <= pi/4,

with ``q pi/2`` subtracted in three parts (Cody and Waite), the first with few enough
significant bits that ``q`` times it is exact, and ``sin r``, ``cos r`` from minimax
polynomials in ``r**2`` on ``[-pi/4, pi/4]``; the quadrant ``q mod 4`` picks the signs and
which of the two is which. Accurate to a few units in the last place while ``q`` times the
first part is exact: ``|x| < 2**27`` for ``float64``, ``|x| < 2**15`` for ``float32``; beyond,
the reduction loses bits, and both results still lie within ``[-1, 1]`` up to rounding.
Derivatives are ``cos`` and ``-sin`` of the same evaluation (not the polynomials' own).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

__all__ = ["sincos"]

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


def _poly(coefficients: tuple[float, ...], z: Array) -> Array:
    out = jnp.full_like(z, coefficients[0])
    for c in coefficients[1:]:
        out = out * z + c
    return out


def _sincos(x: Array) -> tuple[Array, Array]:
    parts = _HALF_PI_PARTS[8 if x.dtype.itemsize >= 8 else 4]
    q = jnp.round(x * (2 / jnp.pi))
    r = ((x - q * parts[0]) - q * parts[1]) - q * parts[2]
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
