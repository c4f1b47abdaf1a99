"""The other spectra a dispersion fit starts from, where the per-wavelength fits may mislead.

The joint fit starts from the model fitted to the per-wavelength (n, k). Two kinds of data
make that spectrum a poor guide, and each gives further spectra to start from:

* per-wavelength fits that are ambiguous (near normal incidence a dielectric's n cannot be
  told from its twin n_i^2 / n, nor a metal's n from its k): the best of each wavelength is
  then a mixture of branches. :func:`branches` gives the consistent ones, each wavelength's
  candidate of least and of greatest n;
* a joint fit that misfits (per-wavelength fits wrong where the data cannot separate n from
  k): :func:`library_tables` gives the tables of the library materials of the model's kind
  whose reflectance lies nearest the data.

The joint fits from every start are compared by chi-squared; those of other minima that the
data cannot tell from the best are its alternatives.
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from .. import materials
from .._conductor import conductor
from ..fit._result import FitResult

__all__ = ["LIBRARY_STARTS", "branches", "library_tables"]

#: Library materials whose tables start a fit where the data's own spectrum fails.
LIBRARY_STARTS = 2

Spectrum = dict[str, np.ndarray]


def branches(result: FitResult, spectrum: Spectrum) -> list[Spectrum]:
    """``spectrum`` (the per-wavelength fits ``result``'s) with each ambiguous wavelength's
    minimum (the best or an alternative) of least n, and with that of greatest n; none
    where no wavelength is ambiguous."""
    ambiguous = np.flatnonzero(np.asarray(result.ambiguous, bool))
    out = []
    for pick in (min, max) if ambiguous.size else ():
        n, k = np.array(spectrum["n"], float), np.array(spectrum["k"], float)
        for i in ambiguous:
            others = [(a["n"], a.get("k", 0.0)) for a in result.alternatives[i] if "n" in a]
            n[i], k[i] = pick([(n[i], k[i]), *others], key=lambda m: m[0])
        out.append(spectrum | {"n": n, "k": k})
    return out


def library_tables(
    absorbing: bool, batch: dict[str, Any], wavelength: np.ndarray, least: int
) -> list[Spectrum]:
    """The tables (at the data's wavelengths, NaN outside each table) of the LIBRARY_STARTS
    library materials of the kind (metals if ``absorbing``, else dielectrics) whose
    reflectance is nearest the data's; a table must cover ``least`` wavelengths."""
    kind = "metal" if absorbing else "dielectric"
    scored = []
    for name in materials.names():
        material = materials.load(name)
        inside = (wavelength >= material.wavelength_nm[0]) & (
            wavelength <= material.wavelength_nm[-1]
        )
        if material.kind != kind or inside.sum() < least:
            continue
        n = np.where(inside, np.interp(wavelength, material.wavelength_nm, material.n), np.nan)
        k = np.where(inside, np.interp(wavelength, material.wavelength_nm, material.k), np.nan)
        error = 0.01 * np.hypot(n, k)  # the table as a 1 % measurement
        table = {"n": n, "n_stderr": error, "k": k, "k_stderr": error}
        scored.append((_table_misfit(n, k, batch), name, table))
    return [table for _, _, table in sorted(scored, key=lambda s: s[:2])[:LIBRARY_STARTS]]


def _table_misfit(n: np.ndarray, k: np.ndarray, batch: dict[str, Any]) -> float:
    """The mean squared weighted residual of the data against a tabulated ``n + ik`` (one
    value a curve; curves where the table has none do not count)."""
    theta = np.nan_to_num(np.asarray(batch["theta_deg"], float))
    cos = np.cos(np.deg2rad(np.clip(theta, 0.0, 90.0)))
    column = (slice(None), None)
    n_i, layout = np.asarray(batch["n_i"], float)[column], batch["polarization"]
    with jax.enable_x64(True):
        parts = [
            np.asarray(conductor(cos, n[column], k[column], n_i=n_i, polarization=p))
            for p in (("s", "p") if layout == "sp" else (layout,))
        ]
    predicted = np.stack(parts, axis=1) if layout == "sp" else parts[0]
    sigma = np.asarray(batch["sigma"])
    r = ((predicted - np.asarray(batch["R"])) / sigma)[np.isfinite(sigma) & np.isfinite(predicted)]
    return float(np.mean(r**2)) if r.size else float("inf")
