"""Reflectance, transmittance and amplitudes of a layer stack (the public functions).

Conventions
-----------
A stack is an ambient (index 0, lossless: real ``n_0 > 0``), ``L`` layers and a substrate
(index ``L + 1``), all semi-infinite but the layers; light arrives from the ambient at
``cos_theta_i`` (clamped to ``[0, 1]``). Complex indices are ``n + ik`` with ``k >= 0``
(absorbing), for a time dependence ``exp(-i omega t)``, as in the rest of the package and in
tmm and pyElli. Thicknesses and wavelengths are in nm.

Amplitudes are those of tmm's ``coh_tmm`` (Byrnes, arXiv:1603.02720), so values compare
directly:

    r_s = E_r / E_i (tangential E),   r_p = H_r / H_i (tangential H),

which for one interface are ``r_s = (g_0 - g_1) / (g_0 + g_1)`` and
``r_p = (N_1 cos theta_0 - N_0 cos theta_1) / (N_1 cos theta_0 + N_0 cos theta_1)``, with
``g = N cos theta``: at normal incidence ``r_p = -r_s`` (so that ``rho = r_p / r_s = -1``
and ``Delta = 180`` for a bare dielectric below Brewster's angle, the ellipsometric
convention). ``t_s = E_t / E_i`` and ``t_p`` the ratio of the electric field amplitudes (tmm's
``t``; the ratio of magnetic fields is ``t_p N_1 / N_0``). ``T`` is the power into the
substrate over the incident power, ``|t|**2 Re(Y_sub) / Y_0`` with the admittances
``Y_s = g`` and ``Y_p = g / N**2``, so that ``R + T = 1`` for a lossless stack and
``A = 1 - R - T >= 0`` is what the layers absorb.

Edge cases: grazing incidence (``cos = 0``) gives ``r = -1``, ``R = 1``, ``T = 0`` (0 and 1
where every medium has the ambient's index); total internal reflection (a substrate of
lower index, lossless, beyond its critical angle) ``T = 0`` and ``R = 1`` to rounding
(frustrated by thin layers of higher index, as in the Kretschmann geometry). ``R`` and ``T``
are clamped to ``[0, 1]`` with a straight-through gradient (rounding excursions only). NaN
where the ambient absorbs or has ``n_0 <= 0``, where a medium has ``n <= 0`` or ``k < 0``, or
where a thickness is negative.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from .._compile import jit
from .._dielectric import Polarization, select_polarization
from .._safe import clamp_cos, clamp_unit
from ._coherent import coherent
from ._incoherent import incoherent_intensities
from ._waves import Media, media

__all__ = [
    "StackAmplitudes",
    "StackIntensities",
    "stack_amplitudes",
    "stack_intensities",
    "stack_reflectance",
    "stack_transmittance",
]


class StackAmplitudes(NamedTuple):
    """Complex amplitude coefficients of a stack (module docstring for their conventions)."""

    r_s: Array
    r_p: Array
    t_s: Array
    t_p: Array


class StackIntensities(NamedTuple):
    """Reflectance and transmittance of both polarisations, from one evaluation."""

    R_s: Array
    R_p: Array
    T_s: Array
    T_p: Array


class _Prepared(NamedTuple):
    k0: Array  # 2 pi / lambda, per nm (...)
    media: Media  # indices and normal components, the medium axis first (M, ...)
    thickness: Array  # the layer axis first (L, ...)
    valid: Array


def _with_axes(x: Array, ndim: int) -> Array:
    """``x`` with leading axes of length 1 up to ``ndim`` axes, not broadcast: what depends
    on fewer axes than the batch is computed, and stored, once."""
    return x.reshape((1,) * (ndim - x.ndim) + x.shape)


def _axis_first(x: Array, ndim: int) -> Array:
    """``x`` of shape ``(..., K)`` as ``(K, ...)`` with ``ndim`` axes after ``K``."""
    return jnp.moveaxis(_with_axes(x, ndim + 1), -1, 0)


def _prepare(
    cos_theta_i: ArrayLike, wavelength_nm: ArrayLike, n: ArrayLike, thickness_nm: ArrayLike
) -> _Prepared:
    n_ = jnp.asarray(n)
    dtype = jnp.result_type(float, cos_theta_i, wavelength_nm, thickness_nm, jnp.real(n_))
    complex_dtype = jnp.result_type(dtype, 1j)
    index = n_.astype(complex_dtype)
    c = clamp_cos(jnp.asarray(cos_theta_i, dtype))
    wl = jnp.asarray(wavelength_nm, dtype)
    d = jnp.asarray(thickness_nm, dtype)
    if index.ndim < 1 or d.ndim < 1 or index.shape[-1] != d.shape[-1] + 2:
        raise ValueError(
            f"n has shape {index.shape} and thickness_nm {d.shape}: n needs the last axis "
            "L + 2 (ambient, L layers, substrate) for thickness_nm's L (give a trailing axis "
            "of length 0 for no layers)"
        )
    batch = jnp.broadcast_shapes(c.shape, wl.shape, index.shape[:-1], d.shape[:-1])
    valid = (
        (jnp.imag(index[..., 0]) == 0)
        & (jnp.real(index[..., 0]) > 0)
        & jnp.all(jnp.real(index) > 0, axis=-1)
        & jnp.all(jnp.imag(index) >= 0, axis=-1)
        & jnp.all(d >= 0, axis=-1)
        & (wl > 0)
    )
    ndim = len(batch)
    index, d = _axis_first(index, ndim), _axis_first(d, ndim)
    c, wl = _with_axes(c, ndim), _with_axes(wl, ndim)
    return _Prepared(
        k0=2 * jnp.pi / wl,
        media=media(c, index),
        thickness=d,
        valid=jnp.broadcast_to(valid, batch),
    )


def stack_amplitudes(
    cos_theta_i: ArrayLike, wavelength_nm: ArrayLike, n: ArrayLike, thickness_nm: ArrayLike
) -> StackAmplitudes:
    """Complex reflection and transmission amplitudes of a coherent stack.

    Parameters
    ----------
    cos_theta_i
        Cosine of the angle of incidence in the ambient, clamped to ``[0, 1]``.
    wavelength_nm
        Vacuum wavelength in nm (> 0).
    n
        Complex indices ``n + ik`` (``k >= 0``), shape ``(..., L + 2)``: the ambient (real),
        the ``L`` layers from the top, the substrate. Real arrays are taken as lossless.
    thickness_nm
        Layer thicknesses in nm (>= 0), shape ``(..., L)``. All four broadcast together
        (the last axes of ``n`` and ``thickness_nm`` aside).

    Returns
    -------
    StackAmplitudes
        ``(r_s, r_p, t_s, t_p)``, complex, of the broadcast shape, in the complex dtype of
        the inputs' floating dtype; tmm's conventions (module docstring). No incoherent
        layers here: amplitudes do not pass through them (see :func:`stack_reflectance`).

    Notes
    -----
    A transfer-matrix recursion in which no exponential grows (:mod:`._coherent`), so a
    1 mm absorber or a 1 um tungsten layer gives finite values and gradients.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> amp = ff.stack_amplitudes(1.0, 550.0, [1.0, 1.5], [])  # bare glass
    >>> round(float(amp.r_s.real), 6), round(float(amp.r_p.real), 6)
    (-0.2, 0.2)
    """
    result: StackAmplitudes = _amplitudes(*_arrays(cos_theta_i, wavelength_nm, n, thickness_nm))
    return result


def _arrays(*args: ArrayLike) -> tuple[Array, ...]:
    """Arrays for the jitted functions (a list would be traced as one argument per entry)."""
    return tuple(jnp.asarray(a) for a in args)


@jit
def _amplitudes(
    cos_theta_i: Array, wavelength_nm: Array, n: Array, thickness_nm: Array
) -> StackAmplitudes:
    p = _prepare(cos_theta_i, wavelength_nm, n, thickness_nm)
    a = coherent(p.k0, p.media, p.thickness)
    nan = jnp.asarray(jnp.nan, a.r.dtype)
    r = jnp.where(p.valid, a.r, nan)
    t = jnp.where(p.valid, a.t, nan)
    # the coherent recursion carries tangential H for p; tmm's t_p is the ratio of E fields
    n, k = p.media.n, p.media.k
    t_p = t[1] * (n[0] / (n[-1] + 1j * k[-1]))
    return StackAmplitudes(r_s=r[0], r_p=r[1], t_s=t[0], t_p=t_p)


def _flags(incoherent: Sequence[bool] | None, thickness_nm: Array) -> tuple[bool, ...] | None:
    if incoherent is None:
        return None
    flags = tuple(bool(f) for f in incoherent)
    layers = thickness_nm.shape[-1] if thickness_nm.ndim else 0
    if len(flags) != layers:
        raise ValueError(
            f"incoherent has {len(flags)} entries for {layers} layers: give one boolean per "
            "layer (the ambient and substrate are always incoherent)"
        )
    return flags if any(flags) else None


@jit(static_argnames="incoherent")
def _intensities(
    cos_theta_i: ArrayLike,
    wavelength_nm: ArrayLike,
    n: ArrayLike,
    thickness_nm: ArrayLike,
    incoherent: tuple[bool, ...] | None,
) -> tuple[Array, Array]:
    """``(R, T)``, each of shape ``(2, ...)`` (s, p)."""
    p = _prepare(cos_theta_i, wavelength_nm, n, thickness_nm)
    if incoherent is None:
        a = coherent(p.k0, p.media, p.thickness)
        big_r, big_t = a.reflectance, a.transmittance
    else:
        big_r, big_t = incoherent_intensities(p.k0, p.media, p.thickness, incoherent)
    return (
        jnp.where(p.valid, clamp_unit(big_r), jnp.nan),
        jnp.where(p.valid, clamp_unit(big_t), jnp.nan),
    )


def stack_reflectance(
    cos_theta_i: ArrayLike,
    wavelength_nm: ArrayLike,
    n: ArrayLike,
    thickness_nm: ArrayLike,
    *,
    polarization: Polarization = "unpolarized",
    incoherent: Sequence[bool] | None = None,
) -> Array:
    """Reflectance of a stack, coherent or with incoherent (thick) layers.

    Parameters
    ----------
    cos_theta_i, wavelength_nm, n, thickness_nm
        As for :func:`stack_amplitudes`.
    polarization
        ``"unpolarized"`` (mean of s and p), ``"s"`` (TE) or ``"p"`` (TM).
    incoherent
        One boolean per layer (static: a new value compiles anew), True for a layer whose
        phase is lost (a 1 mm glass slab, a substrate's backside): intensities, not
        amplitudes, through it (:mod:`._incoherent`). None or all False: fully coherent.

    Returns
    -------
    Array
        ``R`` in ``[0, 1]`` of the broadcast shape, in the inputs' floating dtype.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> # a quarter-wave MgF2 layer on glass at 550 nm
    >>> r = ff.stack_reflectance(1.0, 550.0, [1.0, 1.38, 1.52], [550 / (4 * 1.38)])
    >>> round(float(r), 5)
    0.0126
    """
    args = _arrays(cos_theta_i, wavelength_nm, n, thickness_nm)
    select_polarization(jnp.zeros(()), jnp.zeros(()), polarization)  # check the name
    big_r, _ = _intensities(*args, _flags(incoherent, args[3]))
    return select_polarization(big_r[0], big_r[1], polarization)


def stack_transmittance(
    cos_theta_i: ArrayLike,
    wavelength_nm: ArrayLike,
    n: ArrayLike,
    thickness_nm: ArrayLike,
    *,
    polarization: Polarization = "unpolarized",
    incoherent: Sequence[bool] | None = None,
) -> Array:
    """Transmittance into the substrate (arguments as :func:`stack_reflectance`): the power
    that crosses into the substrate over the incident power, ``|t|**2 Re(Y_sub) / Y_0``
    (module docstring); ``1 - R - T`` is what the stack absorbs.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> round(float(ff.stack_transmittance(1.0, 550.0, [1.0, 1.5], [])), 6)
    0.96
    """
    args = _arrays(cos_theta_i, wavelength_nm, n, thickness_nm)
    select_polarization(jnp.zeros(()), jnp.zeros(()), polarization)
    _, big_t = _intensities(*args, _flags(incoherent, args[3]))
    return select_polarization(big_t[0], big_t[1], polarization)


def stack_intensities(
    cos_theta_i: ArrayLike,
    wavelength_nm: ArrayLike,
    n: ArrayLike,
    thickness_nm: ArrayLike,
    *,
    incoherent: Sequence[bool] | None = None,
) -> StackIntensities:
    """``R_s``, ``R_p``, ``T_s`` and ``T_p`` of a stack from one evaluation of its recursion
    (arguments as :func:`stack_reflectance`): what four calls of :func:`stack_reflectance`
    and :func:`stack_transmittance` give, for the cost of one. Unpolarised light's R and T
    are the means of the s and p values.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> out = ff.stack_intensities(0.5, 550.0, [1.0, 1.5], [])  # glass at 60 degrees
    >>> round(float(out.R_s), 5), round(float(out.R_p), 5), round(float(out.R_s + out.T_s), 6)
    (0.17657, 0.0018, 1.0)
    """
    args = _arrays(cos_theta_i, wavelength_nm, n, thickness_nm)
    big_r, big_t = _intensities(*args, _flags(incoherent, args[3]))
    return StackIntensities(R_s=big_r[0], R_p=big_r[1], T_s=big_t[0], T_p=big_t[1])
