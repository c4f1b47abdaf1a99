"""One complex index per colour channel: the ``ior`` and ``extinction`` of an RGB conductor.

Per channel, the index ``n + ik`` whose exact reflectance from air equals the channel's
spectrally integrated reflectance (``rgb_reflectance``) at normal incidence and at
``cos theta = 1/7`` (81.79 degrees, F82-tint's anchor): the two values that F82-tint metals
(OpenPBR, MaterialX's generalized Schlick) are given, so an RGB conductor and those agree
where they are pinned, and the conductor's exact curve supplies the angles between.

Along Gulbrandsen's family of indices with a given ``F0 = r`` (``gulbrandsen_nk(r, g)``),
the reflectance at ``mu_bar`` increases with the edge tint ``g``: from a dielectric's at
``g = 0`` (``k = 0``) to 1 as ``g`` reaches the largest tint with ``k >= 0``, where
``n < 1`` and ``mu_bar`` lies beyond the critical angle. A bisection in ``g`` therefore
finds the index; a target beyond either end gets that end. A channel outside the
colourspace's gamut (``F0 >= 1``: gold's red in sRGB) has no conductor with its F0: it
keeps its 82 degree value, and takes the F0 below 1 whose index (found as above) is
closest over angle to the channel's reflectance clipped to 1, the most an RGB renderer
shows (the largest deviation over 0-90 degrees, minimised on a grid of F0 and again on a
finer one around the best).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ._approx import MU_BAR, gulbrandsen_nk
from ._colour import rgb_reflectance
from ._compile import jit
from ._conductor import conductor

__all__ = ["THETA_BAR_DEG", "THETA_DEG", "channel_index", "edge_reflectance"]

#: The angle of F82-tint's anchor, ``arccos(1/7)``, in degrees.
THETA_BAR_DEG = float(np.degrees(np.arccos(MU_BAR)))
#: The angles over which an out-of-gamut channel's index is compared (0.5 degree steps).
THETA_DEG = np.linspace(0.0, 90.0, 181)
#: Points of each grid of F0 searched for an out-of-gamut channel.
_GRID = 200
#: Halvings of a bracket of width <= 2 (``g``) or 1 (``r``): below float64 resolution.
_STEPS = 64


def edge_reflectance(r: Array, g: Array) -> Array:
    """Exact reflectance at ``mu_bar`` of Gulbrandsen's index ``(r, g)``, from air."""
    n, k = gulbrandsen_nk(r, g)
    reflectance: Array = conductor(jnp.asarray(MU_BAR, n.dtype), n, k)
    return reflectance


def _largest_tint(r: Array) -> Array:
    """The ``g`` at which ``k`` returns to 0 (``n = 1 / n_max``); 1 at ``r = 0``, where
    every ``g`` gives the index of air."""
    positive = r > 0
    r_ = jnp.where(positive, r, 0.5)
    root = jnp.sqrt(r_)
    n_max = (1 + root) / (1 - root)
    n_min = (1 - r_) / (1 + r_)
    return jnp.where(positive, (n_max - 1 / n_max) / (n_max - n_min), 1.0)


def _bisect(increasing: Any, target: Array, lo: Array, hi: Array) -> Array:
    """The lower end of the final bracket of ``increasing(x) = target`` in ``[lo, hi]``:
    a point where the family is defined (``k**2 >= 0``) even when ``hi`` is not."""

    def step(_: int, bracket: tuple[Array, Array]) -> tuple[Array, Array]:
        low, high = bracket
        mid = 0.5 * (low + high)
        below = increasing(mid) < target
        return jnp.where(below, mid, low), jnp.where(below, high, mid)

    low: Array = jax.lax.fori_loop(0, _STEPS, step, (lo, hi))[0]
    return low


def _index_with_f0(r: Array, target: Array) -> tuple[Array, Array]:
    """The index of the family with F0 ``r`` whose reflectance at ``mu_bar`` is ``target``."""
    g = _bisect(lambda g: edge_reflectance(r, g), target, jnp.zeros_like(r), _largest_tint(r))
    index: tuple[Array, Array] = gulbrandsen_nk(r, g)
    return index


def _best_f0(target: Array, curve: Array, r: Array) -> Array:
    """Per channel, of the F0 values in its column of ``r`` (``(m, 3)``), the one whose index
    is closest to ``curve`` (``(angles, 3)``) in the largest deviation over angle."""
    n, k = _index_with_f0(r, target)
    cos = jnp.cos(jnp.radians(jnp.asarray(THETA_DEG, n.dtype)))
    deviation = jnp.max(jnp.abs(conductor(cos[:, None, None], n, k) - curve[:, None, :]), axis=0)
    return r[jnp.argmin(deviation, axis=0), jnp.arange(3)]


def _out_of_gamut_f0(target: Array, curve: Array) -> Array:
    step = 1.0 / (_GRID + 1)
    coarse = jnp.broadcast_to(jnp.linspace(step, 1 - step, _GRID)[:, None], (_GRID, 3))
    best = _best_f0(target, curve, coarse)
    fine = jnp.clip(best + jnp.linspace(-step, step, _GRID)[:, None], step / _GRID, 1 - step)
    return _best_f0(target, curve, fine)


@jit
def _solve(curve: Array, edge: Array) -> tuple[Array, Array]:
    """``(n, k)`` per channel from its reflectance over ``THETA_DEG`` and at ``mu_bar``."""
    f0 = curve[0]
    target = jnp.clip(edge, 0.0, 1.0)
    inside = f0 < 1
    r_out = _out_of_gamut_f0(target, jnp.clip(curve, 0.0, 1.0))
    return _index_with_f0(jnp.where(inside, jnp.maximum(f0, 0.0), r_out), target)


def channel_index(
    wavelength_nm: Any,
    n: Any,
    k: Any,
    *,
    colourspace: str = "sRGB",
    illuminant: str = "D65",
) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel ``(n, k)``, shape ``(3,)`` each, of a spectral index (module docstring).

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> from fresnel_fit._channel_index import channel_index
    >>> iron = ff.materials.load("iron")
    >>> n, k = channel_index(iron.wavelength_nm, iron.n, iron.k)
    >>> [round(float(x), 2) for x in n], [round(float(x), 2) for x in k]
    ([2.92, 2.92, 2.55], [3.08, 2.94, 2.75])
    """
    options = {"colourspace": colourspace, "illuminant": illuminant}
    with jax.enable_x64(True):
        n64 = jnp.asarray(n, jnp.float64)
        k64 = jnp.asarray(k, jnp.float64)
        curve = rgb_reflectance(wavelength_nm, n64, k64, THETA_DEG, **options)
        edge = rgb_reflectance(wavelength_nm, n64, k64, THETA_BAR_DEG, **options)
        n_c, k_c = _solve(curve, edge)
        return np.asarray(n_c, np.float64), np.asarray(k_c, np.float64)
