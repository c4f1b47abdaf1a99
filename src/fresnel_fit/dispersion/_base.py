"""What every dispersion model shares: named parameters, epsilon and n + ik, and sums.

A dispersion model is a jittable function of wavelength (nm) and a mapping of named
coefficients to the dielectric function ``epsilon = epsilon_1 + i epsilon_2`` and to the
complex index ``n + ik = sqrt(epsilon)``. Conventions: time dependence ``exp(-i omega t)``,
so an absorbing medium has ``k >= 0`` and ``epsilon_2 >= 0``; photon energies in eV,
``E = hc / lambda`` with ``hc = 1239.841984 eV nm``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from .._safe import safe_div, safe_sqrt
from ..fit._model import Parameter

__all__ = ["HC_EV_NM", "Dispersion", "DispersionSum", "energy_ev", "nk_from_epsilon"]

#: Planck's constant times the speed of light in eV nm (CODATA 2018).
HC_EV_NM = 1239.841984

Params = Mapping[str, Any]


def energy_ev(wavelength_nm: ArrayLike) -> Array:
    """Photon energy in eV of a vacuum wavelength in nm."""
    return HC_EV_NM / jnp.asarray(wavelength_nm)


def nk_from_epsilon(eps1: Array, eps2: Array) -> tuple[Array, Array]:
    """``(n, k)`` with ``(n + ik)**2 = eps1 + i eps2`` and ``n, k >= 0`` (for ``eps2 >= 0``).

    The larger of the two is taken from ``sqrt((|eps| +- eps1) / 2)``, which has no
    cancellation, and the smaller from ``eps2 / (2 * larger)``: so ``k`` of a nearly
    transparent medium is exact to rounding, and its gradient is finite at ``k = 0``
    (where ``sqrt((|eps| - eps1) / 2)`` has an infinite one). ``epsilon = 0`` gives
    ``n = k = 0`` with zero gradient.
    """
    modulus = safe_sqrt(eps1 * eps1 + eps2 * eps2)
    positive = eps1 >= 0
    larger = safe_sqrt(0.5 * (modulus + jnp.abs(eps1)))
    smaller = safe_div(eps2, 2 * larger)
    return jnp.where(positive, larger, smaller), jnp.where(positive, smaller, larger)


class Dispersion:
    """A dispersion model: subclasses give ``name``, ``parameters``, ``kk_consistent``,
    ``valid_nm`` and either ``epsilon_parts`` or ``nk``. Models are frozen dataclasses
    equal (and hashed) by their fields, so that two ``Sellmeier(2)`` reuse one compiled fit.

    Attributes
    ----------
    name
        As results and the CLI report it.
    parameters
        Named coefficients as :class:`fresnel_fit.Parameter` (domain, internal coordinate,
        a typical value as ``starts[0]``; ``default`` set: held unless ``fixed`` says).
    kk_consistent
        Whether ``n`` and ``k`` obey the Kramers–Kronig relations for every value of the
        coefficients (a causal response function), not only by a good choice of them.
    absorbing
        Whether ``k`` can be nonzero (False: a transparent model, ``k = 0``).
    valid_nm
        The wavelengths (nm) over which the model's form is meant to hold; fits outside
        are refused.
    """

    name: str
    kk_consistent: bool
    absorbing: bool = True
    valid_nm: tuple[float, float] = (0.0, np.inf)

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        raise NotImplementedError

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def held(self) -> dict[str, float]:
        """The coefficients the model holds unless told otherwise: ``{name: default}``."""
        return {p.name: float(p.default) for p in self.parameters if p.default is not None}

    def typical(self) -> dict[str, float]:
        """Each parameter's typical value (its first start, or its held default)."""
        return {
            p.name: float(p.default if p.default is not None else p.starts[0])
            for p in self.parameters
        }

    def epsilon_parts(self, wavelength_nm: Array, params: Params) -> tuple[Array, Array]:
        """``(epsilon_1, epsilon_2)`` at ``wavelength_nm``."""
        n, k = self.nk(wavelength_nm, params)
        return n * n - k * k, 2 * n * k

    def nk(self, wavelength_nm: Array, params: Params) -> tuple[Array, Array]:
        """``(n, k)`` at ``wavelength_nm`` (arrays of its shape, ``k >= 0``)."""
        return nk_from_epsilon(*self.epsilon_parts(wavelength_nm, params))

    def epsilon(self, wavelength_nm: ArrayLike, params: Params) -> Array:
        """The complex dielectric function ``epsilon_1 + i epsilon_2``."""
        e1, e2 = self.epsilon_parts(jnp.asarray(wavelength_nm), params)
        return e1 + 1j * e2

    def index(self, wavelength_nm: ArrayLike, params: Params) -> Array:
        """The complex index ``n + ik``."""
        n, k = self.nk(jnp.asarray(wavelength_nm), params)
        return n + 1j * k

    def __call__(self, wavelength_nm: ArrayLike, params: Params | None = None) -> Array:
        """``n + ik`` at ``wavelength_nm``; ``params`` default to :meth:`typical`. A
        wavelength <= 0 (given, not traced) is refused: the formulas' energies need > 0."""
        if not isinstance(wavelength_nm, jax.core.Tracer):
            w = np.asarray(wavelength_nm, float)
            if not np.all(np.isfinite(w) & (w > 0)):
                raise ValueError("wavelength_nm: every wavelength finite and > 0 nm")
        return self.index(wavelength_nm, self.typical() if params is None else params)

    def check_wavelengths(self, wavelength_nm: ArrayLike) -> None:
        """Raise ``ValueError`` (one line) for wavelengths outside :attr:`valid_nm`."""
        w = np.asarray(wavelength_nm, float)
        lo, hi = self.valid_nm
        outside = w[(w < lo) | (w > hi)]
        if outside.size:
            raise ValueError(
                f"wavelength_nm: {outside[0]:g} nm is outside the {self.name} model's range "
                f"of validity, {lo:g}-{hi:g} nm; fit a model valid there or drop those curves"
            )

    def __add__(self, other: Dispersion) -> DispersionSum:
        """The sum of two models: their dielectric functions add."""
        mine = self.terms if isinstance(self, DispersionSum) else (self,)
        theirs = other.terms if isinstance(other, DispersionSum) else (other,)
        return DispersionSum(mine + theirs)


@dataclasses.dataclass(frozen=True)
class DispersionSum(Dispersion):
    """Models whose dielectric functions add, ``epsilon = sum(epsilon_j)`` (as pyElli's
    ``DispersionSum``). A name that two terms share is suffixed ``_2``, ``_3``, ... in the
    later ones (``eps_inf`` of a Drude and a Lorentz term: a degenerate pair, which a fit
    reports as poorly determined; build the Lorentz with ``eps_inf=False``)."""

    terms: tuple[Dispersion, ...]

    def __post_init__(self) -> None:
        if len(self.terms) < 2:
            raise ValueError("DispersionSum: give two models or more")

    @property
    def name(self) -> str:  # type: ignore[override]
        return "+".join(t.name for t in self.terms)

    @property
    def kk_consistent(self) -> bool:  # type: ignore[override]
        return all(t.kk_consistent for t in self.terms)

    @property
    def absorbing(self) -> bool:  # type: ignore[override]
        return any(t.absorbing for t in self.terms)

    @property
    def valid_nm(self) -> tuple[float, float]:  # type: ignore[override]
        return max(t.valid_nm[0] for t in self.terms), min(t.valid_nm[1] for t in self.terms)

    def _renames(self) -> list[dict[str, str]]:
        """Per term: its parameter name -> the sum's."""
        seen: dict[str, int] = {}
        out = []
        for term in self.terms:
            mapping = {}
            for name in term.names:
                seen[name] = seen.get(name, 0) + 1
                mapping[name] = name if seen[name] == 1 else f"{name}_{seen[name]}"
            out.append(mapping)
        return out

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        return tuple(
            dataclasses.replace(p, name=mapping[p.name])
            for term, mapping in zip(self.terms, self._renames(), strict=True)
            for p in term.parameters
        )

    def epsilon_parts(self, wavelength_nm: Array, params: Params) -> tuple[Array, Array]:
        e1 = e2 = jnp.zeros(())
        for term, mapping in zip(self.terms, self._renames(), strict=True):
            a, b = term.epsilon_parts(wavelength_nm, {k: params[v] for k, v in mapping.items()})
            e1, e2 = e1 + a, e2 + b
        return e1, e2


def numbered(template: Sequence[Parameter], count: int, first: int = 1) -> list[Parameter]:
    """``count`` copies of the parameters ``template`` (names with ``{j}``), numbered."""
    return [
        dataclasses.replace(p, name=p.name.format(j=j))
        for j in range(first, first + count)
        for p in template
    ]
