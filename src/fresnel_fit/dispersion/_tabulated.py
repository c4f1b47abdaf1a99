"""A tabulated spectrum (per-wavelength n, k) behind the dispersion models' interface."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp
import numpy as np
from jax import Array

from ..fit._model import Parameter
from ._base import Dispersion, Params

__all__ = ["Tabulated"]


@dataclasses.dataclass(frozen=True, eq=False)
class Tabulated(Dispersion):
    """``n`` and ``k`` interpolated linearly in wavelength between tabulated points (a
    library material, or per-wavelength fits). No coefficients; valid over the table only;
    not Kramers–Kronig consistent by construction (measure it with
    :func:`kramers_kronig_residual`).

    >>> import fresnel_fit as ff
    >>> table = ff.dispersion.Tabulated([500.0, 600.0], [1.5, 1.4], [0.0, 0.2])
    >>> complex(table(550.0))
    (1.45+0.1j)
    """

    wavelength_nm: Any
    n: Any
    k: Any = None
    name = "tabulated"
    kk_consistent = False

    def __post_init__(self) -> None:
        w = np.asarray(self.wavelength_nm, float)
        n = np.asarray(self.n, float)
        k = np.zeros_like(n) if self.k is None else np.asarray(self.k, float)
        if w.ndim != 1 or w.size < 2 or n.shape != w.shape or k.shape != w.shape:
            raise ValueError(
                "Tabulated: give wavelength_nm, n (and k) as 1-d arrays of one length >= 2"
            )
        if not np.all(np.isfinite(w) & (w > 0)) or np.any(np.diff(w) <= 0):
            raise ValueError("Tabulated: wavelength_nm must be finite, > 0 and increase strictly")
        if not np.all(np.isfinite(n) & (n > 0)):
            raise ValueError("Tabulated: n must be finite and > 0")
        if not np.all(np.isfinite(k) & (k >= 0)):
            raise ValueError("Tabulated: k must be finite and >= 0 (the index is n + ik)")
        object.__setattr__(self, "wavelength_nm", w)
        object.__setattr__(self, "n", n)
        object.__setattr__(self, "k", k)

    @property
    def valid_nm(self) -> tuple[float, float]:  # type: ignore[override]
        return float(self.wavelength_nm[0]), float(self.wavelength_nm[-1])

    @property
    def absorbing(self) -> bool:  # type: ignore[override]
        return bool(np.any(self.k > 0))

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        return ()

    def nk(self, wavelength_nm: Array, params: Params) -> tuple[Array, Array]:
        w = jnp.asarray(wavelength_nm)
        table = jnp.asarray(self.wavelength_nm, w.dtype)
        n = jnp.interp(w, table, jnp.asarray(self.n, w.dtype))
        return n, jnp.interp(w, table, jnp.asarray(self.k, w.dtype))
