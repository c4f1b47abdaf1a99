"""A dispersion model as the fit engine sees it: a spectral :class:`fresnel_fit.Model`, and
the names by which the CLI and ``fit_dispersion`` ask for one."""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from typing import Any

import jax
import jax.numpy as jnp
from jax import Array
from jax.custom_derivatives import SymbolicZero

from .._conductor import conductor_sp, conductor_unpolarized
from .._dielectric import dielectric_sp
from ..fit._model import Model, _pick
from ._base import Dispersion
from ._oscillators import Drude, DrudeLorentz
from ._tauc_lorentz import TaucLorentz
from ._transparent import Cauchy, Sellmeier

__all__ = ["SPECS", "as_model", "from_spec"]

#: The names ``fit_dispersion`` and ``--dispersion`` take, each with its default count.
SPECS: dict[str, tuple[Callable[[int], Dispersion], int | None]] = {
    "cauchy": (lambda n: Cauchy(n_terms=n), 3),
    "cauchy-urbach": (lambda n: Cauchy(urbach=True, n_terms=n), 3),
    "sellmeier": (Sellmeier, 2),
    "drude": (lambda n: Drude(), None),
    "drude-lorentz": (DrudeLorentz, 2),
    "tauc-lorentz": (TaucLorentz, 1),
}


@functools.lru_cache(maxsize=64)
def from_spec(spec: str) -> Dispersion:
    """``"sellmeier:3"``, ``"drude-lorentz"`` (its default count), ... as a model (cached:
    one instance per name, so that fits reuse their compiled code)."""
    name, _, count = spec.strip().lower().partition(":")
    if name not in SPECS:
        raise ValueError(f"dispersion {spec!r}: choose one of {', '.join(SPECS)} or auto")
    make, default = SPECS[name]
    if default is None and count:
        raise ValueError(f"dispersion {spec!r}: {name} takes no count")
    try:
        number = int(count) if count else default
    except ValueError:
        raise ValueError(f"dispersion {spec!r}: the count after ':' must be an integer") from None
    try:
        return make(number or 0)
    except ValueError as error:  # a count the model does not take
        raise ValueError(f"dispersion {spec!r}: {error}") from None


@functools.lru_cache(maxsize=64)
def as_model(dispersion: Dispersion) -> Model:
    """The spectral reflectance model of a medium with this dispersion (cached per model,
    so that the engine reuses its compiled fit): conductor Fresnel equations for an
    absorbing model, dielectric ones for a transparent one."""

    def reflectance(
        cos: Array,
        params: Mapping[str, Array],
        n_i: Array,
        polarization: str,
        wavelength_nm: Array,
    ) -> Array:
        n, k = dispersion.nk(wavelength_nm, params)
        return of_index(cos, n, k, n_i, polarization, dispersion.absorbing)

    return Model(
        name=dispersion.name,
        parameters=dispersion.parameters,
        reflectance=reflectance,
        spectral=True,
    )


def _fresnel(
    cos: Array, n: Array, k: Array, n_i: Array, polarization: str, absorbing: bool
) -> Array:
    """R of a medium of index ``n + ik`` (``k`` ignored where the model is transparent)."""
    if not absorbing:
        return _pick(*dielectric_sp(cos, n, n_i), polarization)
    if polarization == "unpolarized":
        return conductor_unpolarized(cos, n, k, n_i)
    return _pick(*conductor_sp(cos, n, k, n_i), polarization)


@functools.partial(jax.custom_jvp, nondiff_argnums=(4, 5))
def of_index(
    cos: Array, n: Array, k: Array, n_i: Array, polarization: str, absorbing: bool
) -> Array:
    """:func:`_fresnel`, differentiated through the index by the chain rule.

    The coefficients enter R only through ``n`` and ``k`` at each wavelength, so a
    Jacobian's column is ``dR/dn dn/dp + dR/dk dk/dp``: the partials of R over the angles are
    computed once (the same for every column, which the compiler shares), and each of the
    many coefficients costs a product, not a pass through the Fresnel equations."""
    return _fresnel(cos, n, k, n_i, polarization, absorbing)


def _of_index_jvp(
    polarization: str, absorbing: bool, primals: tuple[Array, ...], tangents: tuple[Any, ...]
) -> tuple[Array, Array]:
    # R is elementwise in (cos, n, k, n_i) after broadcasting, so a tangent of ones in one
    # input gives that input's partial derivative at every element.
    def f(cos: Array, n: Array, k: Array, n_i: Array) -> Array:
        return _fresnel(cos, n, k, n_i, polarization, absorbing)

    value = f(*primals)
    out = jnp.zeros_like(value)
    for i, tangent in enumerate(tangents):
        if isinstance(tangent, SymbolicZero):
            continue
        unit = tuple(
            jnp.ones_like(p) if j == i else jnp.zeros_like(p) for j, p in enumerate(primals)
        )
        out = out + jax.jvp(f, primals, unit)[1] * tangent
    return value, out


of_index.defjvp(_of_index_jvp, symbolic_zeros=True)
