"""The normal component of the wavevector in every medium of a stack, and its admittances.

With the ambient's real index ``n_0`` and ``sin(theta_0)`` conserved along the stack
(Snell's law), each medium ``j`` of index ``N_j = n_j + i k_j`` carries

    g_j = N_j cos(theta_j) = sqrt(N_j**2 - n_0**2 sin**2(theta_0))

(the normal wavevector in units of ``2 pi / lambda``), the root with ``Im g_j >= 0``: the wave
that decays away from the interface it leaves, in an absorbing medium (``k > 0``) and in an
evanescent one (a lossless medium beyond its critical angle, ``g_j**2 < 0``, where
``g_j = +i sqrt(-g_j**2)``). Where ``g_j**2`` is real and positive ``g_j > 0``. The
admittances are ``Y_s = g`` and ``Y_p = g / N**2`` (the ratio of tangential fields of a
forward wave, up to a constant that cancels).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import Array

from .._safe import safe_div, safe_sqrt
from ._pair import Pair

__all__ = ["Media", "media", "normal_parts", "permittivity"]


class Media(NamedTuple):
    """The media of a stack: index ``n + ik`` of shape ``(M, ...)`` (the medium axis first, the
    ambient first), and the ambient's real index and ``cos(theta_0)`` of shape ``(...)``, which
    fix every medium's ``g`` (:meth:`g`)."""

    n: Array
    k: Array
    n_0: Array
    cos_theta_0: Array

    def g(self, j: int | slice) -> Pair:
        """``g`` of medium ``j`` (or of a slice of media, the medium axis first)."""
        return normal_parts(self.cos_theta_0, self.n_0, self.n[j], self.k[j])

    def select(self, j: slice) -> Media:
        """The media ``j``, under the same ambient (``g`` is conserved through the stack)."""
        return self._replace(n=self.n[j], k=self.k[j])


def media(cos_theta_0: Array, index: Array) -> Media:
    """:class:`Media` for ``index`` of shape ``(M, ...)`` (the ambient first, of real index)
    and ``cos_theta_0`` of shape ``(...)``."""
    n, k = jnp.real(index), jnp.imag(index)
    return Media(n, k, n[0], cos_theta_0)


def normal_parts(cos_theta_0: Array, n_0: Array, n: Array, k: Array) -> Pair:
    """``g`` (module docstring) of the medium ``n + ik`` under an ambient of real index ``n_0``
    at ``cos_theta_0``, all four broadcasting together, as real and imaginary parts.

    ``Re g**2`` is formed from whichever of ``(n - n_0)(n + n_0) - k**2 + n_0**2 cos**2`` and
    ``n**2 - k**2 - n_0**2 sin**2`` cancels less (as ``stable_difference`` chooses for one
    interface), and the root in real arithmetic in its stable form (the larger part from
    ``sqrt((|g**2| + |Re g**2|) / 2)``, the other by division), so that ``Im g >= 0`` holds to
    the bit (``jnp.sqrt`` of ``-1 - 0j`` is ``-1j``). A medium of the ambient's index gets
    ``g = n_0 cos`` exactly, with the derivatives of the root (below): the root's own, infinite
    at ``g = 0``, would be guarded to zero at grazing incidence.
    """
    c, n0 = cos_theta_0, n_0
    c2 = c * c
    s2 = (1 - c) * (1 + c)
    first = (n - n0) * (n + n0) - k * k
    second = (n - k) * (n + k)
    re = jnp.where(jnp.abs(first) <= jnp.abs(second), first + (n0 * n0) * c2, second - n0 * n0 * s2)
    im = 2 * n * k
    modulus = safe_sqrt(re * re + im * im)
    big = safe_sqrt(0.5 * (modulus + jnp.abs(re)))
    small = safe_div(im, 2 * big)
    u = jnp.where(re >= 0, big, small)
    v = jnp.where(re >= 0, small, big)
    # Im g < 0 only for gain (k < 0), outside the domain: the other root, so that the
    # exponentials of the recursion still decay (the result is NaN there anyway).
    flip = v < 0
    u, v = jnp.where(flip, -u, u), jnp.where(flip, -v, v)
    # Where N = n_0 exactly, g = n_0 cos plus the first order of g**2 - n_0**2 cos**2 =
    # (n - n_0)(n + n_0) - k**2 + 2ink: the value n_0 cos exactly and the root's derivatives
    # in n, k, n_0 (1 / cos, i / cos, -sin**2 / cos), those of the angle finite at grazing
    # incidence; there the index derivatives are infinite and contribute zero (the guard).
    # Below cos = sqrt(eps) cos**2 is lost beside sin**2, and the 1 / cos terms, which the
    # recursion's other derivatives cancel, leave only their rounding (eps / cos), more than
    # dropping them loses (of order cos): there the angle counts as grazing.
    matched = (n == n0) & (k == 0)
    grazing = jnp.abs(c) < float(np.sqrt(np.finfo(jnp.result_type(c, n0)).eps))
    over_two_g = safe_div(jnp.ones_like(c), jnp.where(grazing, 0.0, 2 * n0 * c))
    u = jnp.where(matched, n0 * c + first * over_two_g, u)
    v = jnp.where(matched, im * over_two_g, v)
    return Pair(u, v)


def permittivity(n: Array, k: Array) -> Pair:
    """``N**2 = (n + ik)**2``, which turns ``Y_s = g`` into ``Y_p = g / N**2``."""
    return Pair((n - k) * (n + k), 2 * n * k)
