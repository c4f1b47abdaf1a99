"""Independent references and the named hard-case table.

The references are the textbook Fresnel formulas (Born & Wolf, Principles of Optics, §1.5.2
and §14.2) evaluated with mpmath at 60 significant digits, in complex arithmetic, with no
rewriting: deliberately *not* the cancellation-free forms the package uses, so that a shared
algebra mistake cannot hide.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

import mpmath
import numpy as np

DPS = 60

# --- the hard-case table (issue 2) -------------------------------------------------------
HARD_N = (1.0, 1.0 + 1e-9, 1.0 - 1e-9, 1e-3, 0.05, 1 / 1.5, 1.5, 4.0, 1e3)
HARD_K = (0.0, 1e-12, 1e-6, 0.5, 3.0, 1e3)
HARD_N_I = (1.0, 1.33, 1.5)
HARD_COS_FIXED = (0.0, 1e-12, 1e-7, "cos89.9999", 0.5, 1 - 1e-12, 1.0)
CRITICAL_OFFSETS = (-1e-9, 0.0, 1e-9)  # "critical - 1e-9", "critical", "critical + 1e-9"


def _mp(x: float) -> mpmath.mpf:
    return mpmath.mpf(float(x))  # exact: every float64 (and float32) is an mpf


def _reference_sp_mp(cos_theta_i, n, k, n_i) -> tuple[mpmath.mpf, mpmath.mpf]:
    """Textbook (R_s, R_p) as mpmath numbers (call within ``mpmath.workdps``); ``k`` may be
    an mpf (finer than any float)."""
    c, n_i_ = _mp(cos_theta_i), _mp(n_i)
    index = mpmath.mpc(_mp(n), k if isinstance(k, mpmath.mpf) else _mp(k))
    sin2 = 1 - c * c
    n_cos_t = mpmath.sqrt(index * index - n_i_ * n_i_ * sin2)  # N cos(theta_t)
    if mpmath.im(n_cos_t) < 0:  # the decaying (k >= 0) root
        n_cos_t = -n_cos_t
    den_s = n_i_ * c + n_cos_t
    den_p = index * index * c + n_i_ * n_cos_t
    if den_s == 0 or den_p == 0:  # index-matched grazing incidence: R = 0 by convention
        return mpmath.mpf(0), mpmath.mpf(0)
    r_s = (n_i_ * c - n_cos_t) / den_s
    r_p = (index * index * c - n_i_ * n_cos_t) / den_p
    return abs(r_s) ** 2, abs(r_p) ** 2


def _pick(r_s, r_p, polarization: str):
    return {"s": r_s, "p": r_p, "unpolarized": (r_s + r_p) / 2}[polarization]


def reference_sp(cos_theta_i: float, n: float, k: float, n_i: float) -> tuple[float, float]:
    """Textbook (R_s, R_p) at 60 digits for the inputs exactly as given."""
    with mpmath.workdps(DPS):
        r_s, r_p = _reference_sp_mp(cos_theta_i, n, k, n_i)
        return float(r_s), float(r_p)


def reference(cos_theta_i, n, k, n_i, polarization="unpolarized") -> float:
    r_s, r_p = reference_sp(cos_theta_i, n, k, n_i)
    return {"s": r_s, "p": r_p, "unpolarized": 0.5 * (r_s + r_p)}[polarization]


def reference_k_slope(cos_theta_i, n, n_i, polarization="unpolarized") -> float:
    """dR/dk at k = 0 from above, as the textbook formula's one-sided difference quotient
    (R(k = h) - R(0)) / h with h = 1e-30, at 60 digits (its error is of relative order h
    where the slope is not itself of order 1 / h, away from the critical angle)."""
    with mpmath.workdps(DPS):
        h = mpmath.mpf("1e-30")
        up = _pick(*_reference_sp_mp(cos_theta_i, n, h, n_i), polarization)
        at = _pick(*_reference_sp_mp(cos_theta_i, n, 0.0, n_i), polarization)
        return float((up - at) / h)


def critical_cos(n: float, n_i: float, dtype) -> float | None:
    """cos of the critical angle, rounded to ``dtype``; None when there is none."""
    if not n < n_i:
        return None
    with mpmath.workdps(DPS):
        return float(dtype(float(mpmath.sqrt(1 - (_mp(n) / _mp(n_i)) ** 2))))


def _cos_values(n: float, n_i: float, dtype) -> list[float]:
    values = []
    for c in HARD_COS_FIXED:
        if c == "cos89.9999":
            c = float(mpmath.cos(mpmath.radians(mpmath.mpf("89.9999"))))
        values.append(float(dtype(c)))
    crit = critical_cos(float(dtype(n)), float(dtype(n_i)), np.float64)
    if crit is not None:
        values += [float(dtype(crit + off)) for off in CRITICAL_OFFSETS]
    return sorted(set(values))


@dataclass(frozen=True)
class HardCases:
    """Columns of hard-case points, each value exactly representable in ``dtype``."""

    cos: np.ndarray
    n: np.ndarray
    k: np.ndarray
    n_i: np.ndarray

    def __len__(self) -> int:
        return len(self.cos)


@functools.cache
def hard_cases(dtype_name: str, with_k: bool) -> HardCases:
    dtype = np.dtype(dtype_name).type
    rows = set()
    for n, k, n_i in itertools.product(HARD_N, HARD_K if with_k else (0.0,), HARD_N_I):
        n_, k_, n_i_ = (float(dtype(v)) for v in (n, k, n_i))
        for c in _cos_values(n, n_i, dtype):
            rows.add((c, n_, k_, n_i_))
    cols = np.array(sorted(rows), dtype=dtype).T
    return HardCases(*cols)


def _neighbours(x: float, dtype, lo: float, hi: float) -> list[float]:
    out = []
    for direction in (-np.inf, np.inf):
        y = float(np.nextafter(dtype(x), dtype(direction)))
        if lo <= y <= hi:
            out.append(y)
    return out


@functools.cache
def reference_with_tolerance(
    dtype_name: str, with_k: bool, polarization: str, abs_tol: float
) -> tuple[np.ndarray, np.ndarray]:
    """Reference values at the hard cases and the tolerance for each point.

    The tolerance is ``abs_tol``, or, where the function is ill-conditioned, 4x the largest
    change of the reference when one input moves by one ulp of ``dtype`` (within its domain).
    """
    dtype = np.dtype(dtype_name).type
    cases = hard_cases(dtype_name, with_k)
    refs, tols = [], []
    for c, n, k, n_i in zip(cases.cos, cases.n, cases.k, cases.n_i, strict=True):
        r0 = reference(c, n, k, n_i, polarization)
        change = 0.0
        for cc in _neighbours(c, dtype, 0.0, 1.0):
            change = max(change, abs(reference(cc, n, k, n_i, polarization) - r0))
        for nn in _neighbours(n, dtype, 1e-300, np.inf):
            change = max(change, abs(reference(c, nn, k, n_i, polarization) - r0))
        if with_k:
            for kk in _neighbours(k, dtype, 0.0, np.inf):
                change = max(change, abs(reference(c, n, kk, n_i, polarization) - r0))
        for ni in _neighbours(n_i, dtype, 1e-300, np.inf):
            change = max(change, abs(reference(c, n, k, ni, polarization) - r0))
        refs.append(r0)
        tols.append(max(abs_tol, 4 * change))
    return np.array(refs), np.array(tols)


# --- points where the models are smooth, for finite-difference gradient checks -------------
SMOOTH_COS = (0.15, 0.4, 0.7, 0.95)
SMOOTH_N = (0.2, 0.9, 1.5, 2.4)
SMOOTH_K = (0.05, 1.0, 3.5)
SMOOTH_N_I = (1.0, 1.33)


def smooth_points(with_k: bool) -> tuple[np.ndarray, ...]:
    """Interior points at least 0.05 in cos away from any critical angle."""
    rows = []
    for c, n, k, n_i in itertools.product(
        SMOOTH_COS, SMOOTH_N, SMOOTH_K if with_k else (0.0,), SMOOTH_N_I
    ):
        crit = critical_cos(n, n_i, np.float64)
        if not with_k and crit is not None and abs(c - crit) < 0.05:
            continue
        rows.append((c, n, k, n_i))
    return tuple(np.array(col, dtype=np.float64) for col in zip(*rows, strict=True))
