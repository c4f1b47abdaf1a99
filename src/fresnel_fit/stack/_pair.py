"""Complex numbers as a pair of real arrays, for the stack's inner loops.

XLA:CPU compiles real arithmetic on arrays to vector instructions, and complex arithmetic
less well (complex transcendentals one element at a time); a :class:`Pair` is a pytree of
two real arrays with the complex operations the recursion needs, so loops can carry it and
every product is two real multiplies and adds per part.
"""

from __future__ import annotations

from typing import NamedTuple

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
        return self.re + 1j * self.im  # type: ignore[no-any-return]

    def __add__(self, other: object) -> Pair:  # type: ignore[override]
        if isinstance(other, Pair):
            return Pair(self.re + other.re, self.im + other.im)
        return Pair(self.re + other, self.im)  # type: ignore[operator]

    __radd__ = __add__  # type: ignore[assignment]

    def __sub__(self, other: Pair) -> Pair:
        return Pair(self.re - other.re, self.im - other.im)

    def __neg__(self) -> Pair:
        return Pair(-self.re, -self.im)

    def __mul__(self, other: object) -> Pair:  # type: ignore[override]
        if isinstance(other, Pair):
            return Pair(
                self.re * other.re - self.im * other.im, self.re * other.im + self.im * other.re
            )
        return Pair(self.re * other, self.im * other)  # type: ignore[operator]

    __rmul__ = __mul__  # type: ignore[assignment]

    def times_minus_i(self) -> Pair:
        """``-i z``, exactly."""
        return Pair(self.im, -self.re)

    def __truediv__(self, other: Pair) -> Pair:
        """``z / w`` by ``z conj(w) / |w|**2``: for the moduli of a stack's quantities (no
        overflow of ``|w|**2`` between ``1e-150`` and ``1e150`` in float64)."""
        scale = 1 / other.abs2()
        return Pair(
            (self.re * other.re + self.im * other.im) * scale,
            (self.im * other.re - self.re * other.im) * scale,
        )

    def abs2(self) -> Array:
        """``|z|**2``."""
        return self.re * self.re + self.im * self.im  # type: ignore[no-any-return]
