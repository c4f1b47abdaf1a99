"""Complex numbers as a pair of real arrays, for the stack's inner loops.

XLA:CPU compiles real arithmetic on arrays to vector instructions, and complex arithmetic
less well (complex transcendentals one element at a time); a :class:`Pair` is a pytree of
two real arrays with the complex operations the recursion needs, so loops can carry it and
every product is two real multiplies and adds per part.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

__all__ = ["Pair"]


class Pair(NamedTuple):
    """``re + i im``, both real arrays of one shape (or broadcasting together)."""

    re: Array
    im: Array

    @classmethod
    def of(cls, z: Array) -> Pair:
        return cls(jnp.real(z), jnp.imag(z))

    def complex(self) -> Array:
        return jax.lax.complex(self.re, self.im)

    def __add__(self, other: Pair | Array | float) -> Pair:  # type: ignore[override]
        if isinstance(other, Pair):
            return Pair(self.re + other.re, self.im + other.im)
        return Pair(self.re + other, self.im)

    def __radd__(self, other: Array | float) -> Pair:
        return self + other

    def __sub__(self, other: Pair) -> Pair:
        return Pair(self.re - other.re, self.im - other.im)

    def __mul__(self, other: Pair | Array | float) -> Pair:  # type: ignore[override]
        if isinstance(other, Pair):
            return Pair(
                self.re * other.re - self.im * other.im, self.re * other.im + self.im * other.re
            )
        return Pair(self.re * other, self.im * other)

    def __rmul__(self, other: Array | float) -> Pair:  # type: ignore[override]
        return self * other

    def times_minus_i(self) -> Pair:
        """``-i z``, exactly."""
        return Pair(self.im, -self.re)

    def __truediv__(self, other: Pair) -> Pair:
        """``z / w`` as ``z conj(w) / |w|**2``, for moduli of ``w`` well inside the float range
        (a stack's admittances, permittivities and phases)."""
        scale = 1 / other.abs2()
        return Pair(
            (self.re * other.re + self.im * other.im) * scale,
            (self.im * other.re - self.re * other.im) * scale,
        )

    def abs2(self) -> Array:
        """``|z|**2``."""
        return self.re * self.re + self.im * self.im
