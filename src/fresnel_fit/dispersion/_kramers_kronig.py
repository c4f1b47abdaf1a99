"""How far a spectrum n(lambda), k(lambda) is from obeying the Kramers–Kronig relations.

Method. In photon energy ``E``, causality ties the real part of ``epsilon`` to its
imaginary part::

    epsilon_1(E) - eps_inf = (2 / pi) P int_0^inf xi epsilon_2(xi) / (xi**2 - E**2) dxi

``epsilon_2`` is taken piecewise linear between the given points, for which each
segment's principal-value integral has a closed form (logarithms; the singular terms of
the two segments that meet at ``E`` cancel, since ``epsilon_2`` is continuous there).
Absorption outside the measured range cannot be integrated. Its contribution is modelled:
``epsilon_2`` continued as a constant beyond each end (which removes the logarithmic
singularity of the truncated integral at the ends), and a smooth background fitted by
linear least squares, ``eps_inf + a E**2 + b / E**2`` (the leading orders of absorption far
above and far below the range), ``c ln(E_max**2 - E**2) + d ln(E**2 - E_min**2)`` (how
the absorption near each end differs from the constant continuation) and ``e / ((1.5
E_max)**2 - E**2)`` (an absorption line above the range). The two end points, where the
truncation is singular, are left out. What remains, as an RMS over the points relative to
the RMS of ``|epsilon|``, is the residual: 2e-4 to 2e-3 on KK-consistent Drude–Lorentz and
Tauc–Lorentz spectra over 300-1200 nm (its floor: the truncation model), about 1e-2 for a
2 % ripple in the part of the index that dominates epsilon (k of a metal, n of a
dielectric; docs/dispersion.md).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ._base import HC_EV_NM

__all__ = ["KramersKronigResidual", "kramers_kronig_residual"]

#: Fewest wavelengths measured: twice as many points between the ends as background terms.
MIN_WAVELENGTHS = 14


@dataclasses.dataclass(frozen=True)
class KramersKronigResidual:
    """The result of :func:`kramers_kronig_residual`, on the input's wavelengths.

    ``epsilon_1`` from the data, ``epsilon_1_kk`` from the transform of ``epsilon_2`` plus
    the modelled absorption outside the range; ``residual`` their difference (NaN at the
    two end points, left out); ``relative`` the RMS residual divided by the RMS of
    ``|epsilon|`` over the other points.
    """

    wavelength_nm: np.ndarray
    epsilon_1: np.ndarray
    epsilon_1_kk: np.ndarray
    residual: np.ndarray
    relative: float


def _principal_value(energy: np.ndarray, eps2: np.ndarray) -> np.ndarray:
    """``(2 / pi) P int xi eps2 / (xi**2 - E**2)`` over the range, at every node E, with
    ``eps2`` linear on each segment (module docstring)."""
    x1, x2 = energy[:-1, None], energy[1:, None]
    y1, y2 = eps2[:-1, None], eps2[1:, None]
    slope = (y2 - y1) / (x2 - x1)
    offset = y1 - slope * x1  # eps2 = offset + slope * xi on the segment
    e = energy[None, :]

    def log_abs_ratio(top: np.ndarray, bottom: np.ndarray) -> np.ndarray:
        # a node at E contributes ln|0| to both of its segments with opposite signs and
        # the same coefficient eps2(E): both are dropped, exactly what cancels
        with np.errstate(divide="ignore"):
            lt = np.where(top == 0, 0.0, np.log(np.abs(np.where(top == 0, 1.0, top))))
            lb = np.where(bottom == 0, 0.0, np.log(np.abs(np.where(bottom == 0, 1.0, bottom))))
        return lt - lb

    # xi (a + b xi) / (xi**2 - E**2) = b + (a + bE) / (2 (xi - E)) + (a - bE) / (2 (xi + E))
    segment = (
        slope * (x2 - x1)
        + 0.5 * (offset + slope * e) * log_abs_ratio(x2 - e, x1 - e)
        + 0.5 * (offset - slope * e) * np.log((x2 + e) / (x1 + e))
    )
    result: np.ndarray = (2 / np.pi) * segment.sum(axis=0)
    return result


def kramers_kronig_residual(wavelength_nm: Any, n: Any, k: Any) -> KramersKronigResidual:
    """Measure the Kramers–Kronig inconsistency of a spectrum ``n + ik`` (module docstring).

    Parameters
    ----------
    wavelength_nm, n, k
        The spectrum, at :data:`MIN_WAVELENGTHS` wavelengths or more (any order, each once;
        ``n > 0`` and ``k >= 0``, finite): the background has six terms, fitted to the
        points between the ends, and with few more points than terms it fits any spectrum.

    Examples
    --------
    >>> import numpy as np, fresnel_fit as ff
    >>> w = np.linspace(300.0, 1200.0, 181)
    >>> model = ff.dispersion.DrudeLorentz(5)
    >>> n, k = model.nk(w, ff.dispersion.RAKIC["gold"])
    >>> ff.kramers_kronig_residual(w, n, k).relative < 0.005
    True
    """
    w = np.asarray(wavelength_nm, float)
    n_, k_ = np.asarray(n, float), np.asarray(k, float)
    if w.ndim != 1 or n_.shape != w.shape or k_.shape != w.shape:
        raise ValueError("kramers_kronig_residual: give 1-d wavelength_nm, n, k of one length")
    if w.size < MIN_WAVELENGTHS:
        raise ValueError(
            f"wavelength_nm: {w.size} wavelengths; the residual needs {MIN_WAVELENGTHS} or more "
            "(with fewer its six background terms fit any spectrum): interpolate onto more"
        )
    if not np.all(np.isfinite(w) & (w > 0)) or np.unique(w).size != w.size:
        raise ValueError("wavelength_nm: finite, > 0 and each wavelength once")
    if not np.all(np.isfinite(n_) & (n_ > 0)):
        raise ValueError("n: every value finite and > 0")
    if not np.all(np.isfinite(k_) & (k_ >= 0)):
        raise ValueError("k: every value finite and >= 0 (n + ik, k absorbs)")
    order = np.argsort(-w)  # increasing energy
    energy = HC_EV_NM / w[order]
    eps1 = (n_ * n_ - k_ * k_)[order]
    eps2 = (2 * n_ * k_)[order]
    transform = _principal_value(energy, eps2)[1:-1]
    inner = energy[1:-1]
    low, high = energy[0], energy[-1]
    # eps2 continued as constants beyond the ends (the integrals of c xi / (xi**2 - E**2))
    transform += (
        eps2[0] * np.log(1 - (low / inner) ** 2) - eps2[-1] * np.log(high**2 - inner**2)
    ) / np.pi
    basis = np.stack(
        [
            np.ones_like(inner),
            inner**2,
            inner**-2,
            np.log(high**2 - inner**2),
            np.log(inner**2 - low**2),
            1 / ((1.5 * high) ** 2 - inner**2),
        ],
        axis=-1,
    )
    coefficients, *_ = np.linalg.lstsq(basis, eps1[1:-1] - transform, rcond=None)
    kk = np.full_like(eps1, np.nan)
    kk[1:-1] = transform + basis @ coefficients
    residual = eps1 - kk
    scale = float(np.sqrt(np.mean((eps1**2 + eps2**2)[1:-1])))
    relative = float(np.sqrt(np.mean(residual[1:-1] ** 2)) / scale)
    back = np.argsort(order)
    return KramersKronigResidual(
        wavelength_nm=w,
        epsilon_1=eps1[back],
        epsilon_1_kk=kk[back],
        residual=residual[back],
        relative=relative,
    )
