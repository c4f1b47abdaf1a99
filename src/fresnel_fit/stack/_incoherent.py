"""Stacks with incoherent (thick) layers: coherent groups combined by intensities.

A layer marked incoherent (a substrate's backside, a 1 mm slab, any layer much thicker than
the coherence length) splits the stack into coherent groups between consecutive incoherent
media (the ambient and the substrate are incoherent). Each group has intensity reflectances
and transmittances forward (``R_f``, ``T_f``) and backward (``R_b``, ``T_b``, light arriving
from below), as :mod:`._coherent` gives them, and each incoherent layer a single-pass
transmission ``P = exp(-2 Im delta) = exp(-4 pi d Im g / lambda)``. This is the generalised
transfer-matrix method of Byrnes (tmm's ``inc_tmm``; S. J. Byrnes, arXiv:1603.02720, §4;
Katsidis & Siapkas, Appl. Opt. 41, 3978 (2002)), summed from the substrate up as the series
of multiple reflections instead of a product of matrices with entries ``1 / P``:

    R_j = R_f + T_f P**2 R_{j+1} T_b / (1 - R_b P**2 R_{j+1})
    T_j = T_f P T_{j+1} / (1 - R_b P**2 R_{j+1})

with ``R_j``, ``T_j`` what the structure below the top of group ``j`` reflects and
transmits. Every term is in ``[0, 1]``, so an opaque layer (``P`` underflowing to 0) gives
the reflectance of what is above it and ``T = 0``, with no clamp of ``P`` (tmm clamps it at
``1e-30``).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import jax.numpy as jnp
from jax import Array

from ._coherent import coherent
from ._waves import Media

__all__ = ["incoherent_intensities"]


def _group(k0: Array, m: Media, thickness: Array, top: int, bottom: int) -> tuple[Array, ...]:
    """``(R_f, T_f, R_b, T_b)`` of the coherent group between media ``top`` and ``bottom``."""
    group = m.select(slice(top, bottom + 1))
    layers = thickness[top : bottom - 1]
    down = coherent(k0, group, layers)
    up = coherent(k0, group.select(slice(None, None, -1)), layers[::-1])
    return down.reflectance, down.transmittance, up.reflectance, up.transmittance


def incoherent_intensities(
    k0: Array, m: Media, thickness: Array, incoherent: Sequence[bool]
) -> tuple[Array, Array]:
    """``(R, T)``, each ``(2, ...)`` (s, p), for the layers flagged in ``incoherent``;
    ``m`` and ``thickness`` with the medium and layer axes first (:func:`._coherent.coherent`)."""
    media = [0, *(j + 1 for j, flag in enumerate(incoherent) if flag), m.n.shape[0] - 1]
    groups = list(itertools.pairwise(media))
    big_r, big_t, _, _ = _group(k0, m, thickness, *groups[-1])  # above the substrate
    for top, bottom in reversed(groups[:-1]):
        r_f, t_f, r_b, t_b = _group(k0, m, thickness, top, bottom)
        # the incoherent medium ``bottom`` lies between this group and the structure below
        p = jnp.exp(-2 * k0 * thickness[bottom - 1] * m.g(bottom).im)
        p2 = p * p
        den = 1 - r_b * p2 * big_r
        # den = 0 only for a lossless layer trapped between two total reflectors (R_b = R = 1,
        # P = 1), which no light reaches (T_f = 0): nothing to add.
        den = jnp.where(den > 0, den, 1)
        big_r, big_t = r_f + t_f * p2 * big_r * t_b / den, t_f * p * big_t / den
    return big_r, big_t
