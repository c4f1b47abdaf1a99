"""Ellipsometric angles of a stack, and their conversion to tmm's and pyElli's conventions.

Convention: ``rho = r_p / r_s = tan(psi) exp(i Delta)``, with the amplitudes of
:func:`fresnel_fit.stack_amplitudes` (tmm's: ``r_p = -r_s`` at normal incidence, time
dependence ``exp(-i omega t)``), ``psi`` in ``[0, 90]`` and ``Delta`` in ``(-180, 180]``
degrees. A bare dielectric gives ``Delta = 180`` below Brewster's angle and 0 above it; an
absorbing substrate ``Delta`` in ``(-180, 0)``.

Other programs differ by a sign or a half turn:

* tmm's ``ellips`` returns radians and ``Delta_tmm = angle(-r_p / r_s)``, half a turn from
  ours: :func:`to_tmm`, :func:`from_tmm`.
* pyElli defines ``rho = tan(psi) exp(-i Delta)`` with the same ``r_p`` and returns
  ``Delta_pyElli = -angle(r_p / r_s)`` in ``[-180, 180)`` (or ``[0, 360)``): the opposite
  sign, which is also that of ellipsometers using the Nebraska convention (``exp(+i omega t)``,
  ``Delta`` in ``(0, 180)`` for a metal): :func:`to_pyelli`, :func:`from_pyelli`.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from .._compile import jit
from .._safe import safe_sqrt
from ._models import _amplitudes, _arrays

__all__ = ["ellipsometry", "from_pyelli", "from_tmm", "to_pyelli", "to_tmm"]


def ellipsometry(
    cos_theta_i: ArrayLike, wavelength_nm: ArrayLike, n: ArrayLike, thickness_nm: ArrayLike
) -> tuple[Array, Array]:
    """``(psi, Delta)`` in degrees of a coherent stack (arguments as
    :func:`fresnel_fit.stack_amplitudes`), ``rho = r_p / r_s = tan(psi) exp(i Delta)``.

    Returns
    -------
    tuple of Array
        ``psi`` in ``[0, 90]`` and ``Delta`` in ``(-180, 180]`` (module docstring). Where
        ``r_p = 0`` (Brewster's angle of a lossless stack) ``Delta`` is undefined and 0 is
        returned, with zero gradient; gradients are finite everywhere. A stack of one index
        throughout reflects nothing: ``rho = 0/0``, whose limit depends on how the indices
        approach each other, so both are NaN (what rounding left of r_s and r_p would give
        any psi).

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> psi, delta = ff.ellipsometry(0.5, 633.0, [1.0, 1.5], [])  # glass at 60 degrees
    >>> round(float(psi), 4), float(delta)
    (5.7685, 0.0)
    """
    result: tuple[Array, Array] = _ellipsometry(
        *_arrays(cos_theta_i, wavelength_nm, n, thickness_nm)
    )
    return result


@jit
def _ellipsometry(
    cos_theta_i: Array, wavelength_nm: Array, n: Array, thickness_nm: Array
) -> tuple[Array, Array]:
    a = _amplitudes(cos_theta_i, wavelength_nm, n, thickness_nm)
    ratio = a.r_p * jnp.conj(a.r_s)  # rho |r_s|**2: the phase of rho, no division
    re, im = jnp.real(ratio), jnp.imag(ratio)
    undefined = (re == 0) & (im == 0)
    delta = jnp.where(
        undefined, 0, jnp.arctan2(jnp.where(undefined, 0, im), jnp.where(undefined, 1, re))
    )
    delta = jnp.degrees(delta)
    delta = jnp.where(delta <= -180, delta + 360, delta)  # -180 (a signed zero) is 180
    mod_p = safe_sqrt(jnp.real(a.r_p) ** 2 + jnp.imag(a.r_p) ** 2)
    mod_s = safe_sqrt(jnp.real(a.r_s) ** 2 + jnp.imag(a.r_s) ** 2)
    both_zero = (mod_p == 0) & (mod_s == 0)
    psi = jnp.where(both_zero, 0, jnp.arctan2(mod_p, jnp.where(both_zero, 1, mod_s)))
    # safe_sqrt maps NaN to 0: invalid input (NaN amplitudes) stays NaN here too
    invalid = jnp.isnan(re) | jnp.isnan(im)
    no_interface = jnp.all(n == n[..., :1], axis=-1)
    invalid = invalid | jnp.broadcast_to(no_interface, invalid.shape)
    return jnp.where(invalid, jnp.nan, jnp.degrees(psi)), jnp.where(invalid, jnp.nan, delta)


def _half_open(delta_deg: np.ndarray) -> np.ndarray:
    """Degrees into ``(-180, 180]``."""
    wrapped = np.mod(delta_deg + 180.0, 360.0) - 180.0  # [-180, 180)
    return np.where(wrapped == -180.0, 180.0, wrapped)


def to_tmm(psi_deg: ArrayLike, delta_deg: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Our ``(psi, Delta)`` in degrees as tmm's ``ellips`` returns them: radians, and
    ``Delta_tmm = angle(-rho)`` = ``Delta - 180`` degrees, in ``(-pi, pi]``.

    >>> [round(float(x), 6) for x in to_tmm(45.0, 180.0)]
    [0.785398, 0.0]
    """
    psi, delta = np.asarray(psi_deg, float), np.asarray(delta_deg, float)
    return np.radians(psi), np.radians(_half_open(delta - 180.0))


def from_tmm(psi_rad: ArrayLike, delta_rad: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """tmm's ``(psi, Delta)`` (radians, ``angle(-rho)``) as ours (degrees, ``angle(rho)``)."""
    psi, delta = np.asarray(psi_rad, float), np.asarray(delta_rad, float)
    return np.degrees(psi), _half_open(np.degrees(delta) + 180.0)


def to_pyelli(
    psi_deg: ArrayLike, delta_deg: ArrayLike, delta_range: tuple[int, int] = (-180, 180)
) -> tuple[np.ndarray, np.ndarray]:
    """Our ``(psi, Delta)`` as pyElli's ``Result.psi``, ``Result.delta`` (degrees,
    ``Delta_pyElli = -Delta``), in pyElli's ``[-180, 180)`` or, with ``delta_range=(0, 360)``,
    ``[0, 360)``.

    >>> [float(x) for x in to_pyelli(30.0, -100.0)]
    [30.0, 100.0]
    """
    psi, delta = np.asarray(psi_deg, float), -np.asarray(delta_deg, float)
    if tuple(delta_range) == (0, 360):
        return psi, np.mod(delta, 360.0)
    if tuple(delta_range) != (-180, 180):
        raise ValueError(f"delta_range must be (-180, 180) or (0, 360), got {delta_range!r}")
    return psi, np.mod(delta + 180.0, 360.0) - 180.0


def from_pyelli(psi_deg: ArrayLike, delta_deg: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """pyElli's ``(psi, Delta)`` (either range) as ours."""
    psi, delta = np.asarray(psi_deg, float), np.asarray(delta_deg, float)
    return psi, _half_open(-delta)
