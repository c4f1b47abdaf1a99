"""Models of transparent media in their normal-dispersion region: Cauchy and Sellmeier.

Both give ``n`` directly (wavelength in micrometres, as their published coefficients are),
and ``k = 0`` (Cauchy's optional Urbach tail aside).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
from jax import Array

from ..fit._model import Parameter
from ._base import Dispersion, Params, energy_ev, nk_from_epsilon

__all__ = ["Cauchy", "Sellmeier"]


@dataclasses.dataclass(frozen=True)
class Cauchy(Dispersion):
    """Cauchy's ``n = A + B / lambda**2 + C / lambda**4`` (lambda in um; B in um**2, C in
    um**4), with an optional Urbach absorption tail ``k = k0 exp(urbach_per_eV (E - edge_eV))``
    (E the photon energy in eV), the form of ellipsometry software (J. A. Woollam, *Guide
    to using WVASE*; A. L. Cauchy, *Mémoire sur la dispersion de la lumière*, 1836; F.
    Urbach, Phys. Rev. 92, 1324 (1953)).

    An empirical expansion, not Kramers–Kronig consistent; valid in the transparent region
    of a glass or film, here 300-2500 nm. ``edge_eV`` is held (default 3.5 eV) since only
    ``k0 exp(-urbach_per_eV edge_eV)`` is determined: give ``fixed={"edge_eV": ...}``.
    ``n_terms`` (1 to 3, spec ``"cauchy:2"``) keeps the first terms: the others are held
    at 0 (``C`` for two, as the data of a narrow band often support no more).

    >>> import fresnel_fit as ff
    >>> round(float(ff.dispersion.Cauchy()(587.6, {"A": 1.5, "B": 0.004, "C": 0.0}).real), 6)
    1.511585
    """

    urbach: bool = False
    n_terms: int = 3
    name = "cauchy"
    kk_consistent = False
    valid_nm = (300.0, 2500.0)

    def __post_init__(self) -> None:
        if self.n_terms not in (1, 2, 3):
            raise ValueError(f"Cauchy: n_terms must be 1, 2 or 3, got {self.n_terms}")

    @property
    def absorbing(self) -> bool:  # type: ignore[override]
        return self.urbach

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        # the terms past n_terms are held at 0: the same names, so that every Cauchy fit
        # reports (and an export rebuilds) A, B and C
        held = [None if j < self.n_terms else 0.0 for j in range(3)]
        base = (
            Parameter("A", "log", 0.0, starts=(1.5,)),
            Parameter("B", "identity", -1.0, 1.0, starts=(0.005,), default=held[1]),
            Parameter("C", "identity", -1.0, 1.0, starts=(0.0,), default=held[2]),
        )
        if not self.urbach:
            return base
        return (
            *base,
            Parameter("k0", "log", 0.0, starts=(1e-4,)),
            Parameter("urbach_per_eV", "log", 0.0, starts=(1.5,)),
            Parameter("edge_eV", "log", 0.0, starts=(3.5,), default=3.5),
        )

    def nk(self, wavelength_nm: Array, params: Params) -> tuple[Array, Array]:
        inv2 = (1000.0 / wavelength_nm) ** 2  # 1 / lambda**2, lambda in um
        n = params["A"] + params["B"] * inv2 + params["C"] * inv2 * inv2
        if not self.urbach:
            return n, jnp.zeros_like(n)
        e = energy_ev(wavelength_nm)
        k = params["k0"] * jnp.exp(params["urbach_per_eV"] * (e - params["edge_eV"]))
        return n, k


@dataclasses.dataclass(frozen=True)
class Sellmeier(Dispersion):
    """Sellmeier's ``n**2 = 1 + sum_j B_j lambda**2 / (lambda**2 - C_j)`` (lambda in um,
    ``C_j`` in um**2: the Schott catalogue's form; Malitson's ``lambda_j**2 = C_j``), one
    to three terms, ``k = 0`` (but where ``n**2 < 0``, just short of a pole: there the index
    is ``i sqrt(-n**2)``, a lossless reflection band).

    The lossless limit of Lorentz oscillators at ``sqrt(C_j)``: Kramers–Kronig consistent
    with absorption lines at those wavelengths, outside the fitted range. Valid away from
    the poles; here 200-25000 nm. Reference: I. H. Malitson, J. Opt. Soc. Am. 55, 1205
    (1965), for fused silica ``B = (0.6961663, 0.4079426, 0.8974794)`` and
    ``sqrt(C) = (0.0684043, 0.1162414, 9.896161)`` um, valid 210-3710 nm.

    >>> import fresnel_fit as ff
    >>> silica = {"B1": 0.6961663, "C1": 0.0684043**2, "B2": 0.4079426,
    ...           "C2": 0.1162414**2, "B3": 0.8974794, "C3": 9.896161**2}
    >>> round(float(ff.dispersion.Sellmeier(3)(587.6, silica).real), 5)
    1.45846
    """

    n_terms: int = 1
    name = "sellmeier"
    kk_consistent = True
    absorbing = False
    valid_nm = (200.0, 25000.0)

    def __post_init__(self) -> None:
        if self.n_terms not in (1, 2, 3):
            raise ValueError(f"Sellmeier: n_terms must be 1, 2 or 3, got {self.n_terms}")

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        # typical starts: a UV resonance, a second one, an IR one (those of fused silica)
        b = (1.1, 0.4, 0.9)
        c = (0.01, 0.0135, 98.0)
        out = []
        for j in range(self.n_terms):
            out += [
                Parameter(f"B{j + 1}", "log", 0.0, starts=(b[j],)),
                Parameter(f"C{j + 1}", "log", 0.0, starts=(c[j],)),
            ]
        return tuple(out)

    def nk(self, wavelength_nm: Array, params: Params) -> tuple[Array, Array]:
        lam2 = (wavelength_nm / 1000.0) ** 2
        n2 = jnp.ones_like(lam2)
        for j in range(1, self.n_terms + 1):
            n2 = n2 + params[f"B{j}"] * lam2 / (lam2 - params[f"C{j}"])
        # n**2 < 0 on the short side of a pole (a lossless reflection band): the index is
        # i sqrt(-n**2) there, R = 1; nk_from_epsilon keeps values and gradients finite
        return nk_from_epsilon(n2, jnp.zeros_like(n2))
