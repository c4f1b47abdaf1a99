"""A stack described by name: media from numbers, library materials or dispersion models.

:class:`Stack` holds an ambient, :class:`Layer` s and a substrate, each layer a
:class:`Medium` and a thickness; it builds the arrays :func:`fresnel_fit.stack_reflectance`
and its siblings take. A number anywhere (an index, a thickness, a coefficient) may instead be
a :class:`StackParameter`: a start value with bounds, marked free or held, which a fit will
vary; :attr:`Stack.free` lists the free ones by name (``"oxide.thickness_nm"``,
``"substrate.k"``, ``"film.B"``), and every evaluation takes ``values`` for them (their starts
by default). :meth:`Stack.from_toml` reads the same description from TOML (docs/stacks.md).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, Union

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from .. import materials
from .._dielectric import Polarization
from ..dispersion import Dispersion
from ._ellipsometry import ellipsometry
from ._models import StackAmplitudes, stack_amplitudes, stack_reflectance, stack_transmittance

__all__ = ["Layer", "Medium", "Stack", "StackParameter"]

#: Names that are a constant index rather than a library material.
CONSTANTS = {"air": 1.0, "vacuum": 1.0}
#: A library ambient's k at or below this is taken as 0: the formulas need a transparent
#: ambient, and a liquid's k of 2e-9 (water) absorbs over metres, not over a measurement.
AMBIENT_K = 1e-6


@dataclasses.dataclass(frozen=True)
class StackParameter:
    """A number a fit may vary: its start, bounds and whether it is free (else held at start)."""

    start: float
    min: float = -math.inf
    max: float = math.inf
    free: bool = True

    def __post_init__(self) -> None:
        if not self.min <= self.start <= self.max:
            raise ValueError(
                f"start {self.start:g} is outside [min, max] = [{self.min:g}, {self.max:g}]"
            )


Value = Union[float, complex, StackParameter]  # noqa: UP007 (a runtime alias)


def _start(value: Value) -> Any:
    return value.start if isinstance(value, StackParameter) else value


@dataclasses.dataclass(frozen=True)
class Medium:
    """The index of one medium, from exactly one of: ``n`` (and ``k``), a library
    ``material`` (:func:`fresnel_fit.materials.load`, linearly interpolated in wavelength),
    or a ``dispersion`` model with its ``coefficients``.

    >>> Medium.of(1.5 + 0.1j).parameters()
    {'n': 1.5, 'k': 0.1}
    >>> Medium.of("SiO2").material, Medium.of("air").parameters()
    ('SiO2', {'n': 1.0, 'k': 0.0})
    """

    n: Value | None = None
    k: Value = 0.0
    material: str | None = None
    dispersion: Dispersion | None = None
    coefficients: Mapping[str, Value] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        given = [x is not None for x in (self.n, self.material, self.dispersion)]
        if sum(given) != 1:
            raise ValueError("a medium needs exactly one of n, material or dispersion")
        if self.n is not None:
            n, k = _start(self.n), _start(self.k)
            if not n > 0:
                raise ValueError(f"n = {n:g}: an index needs n > 0")
            if not k >= 0:
                raise ValueError(f"k = {k:g}: an index needs k >= 0 (n + ik, k absorbs)")
        if self.material is not None and self.material.lower() not in CONSTANTS:
            materials.load(self.material)  # a KeyError naming the library, now
        if self.dispersion is not None:
            # a coefficient the model holds by default (``cauchy:2``'s C, an Urbach edge)
            # may be left out: it is held at that default, as in ``fit_dispersion``
            held = self.dispersion.held()
            object.__setattr__(self, "coefficients", {**held, **self.coefficients})
            missing = set(self.dispersion.names) - set(self.coefficients)
            extra = set(self.coefficients) - set(self.dispersion.names)
            if missing or extra:
                raise ValueError(
                    f"the {self.dispersion.name} model takes coefficients "
                    f"{', '.join(self.dispersion.names)}; missing {sorted(missing)}, "
                    f"unknown {sorted(extra)}"
                )

    @classmethod
    def of(cls, spec: Medium | str | complex | float) -> Medium:
        """A medium from a number (real or complex index), a library name or ``"air"``."""
        if isinstance(spec, Medium):
            return spec
        if isinstance(spec, str):
            if spec.lower() in CONSTANTS:
                return cls(n=CONSTANTS[spec.lower()])
            return cls(material=spec)
        index = complex(spec)
        return cls(n=index.real, k=index.imag)

    def parameters(self) -> dict[str, Value]:
        """The numbers of this medium by key (``n``, ``k`` or the coefficients)."""
        if self.n is not None:
            return {"n": self.n, "k": self.k}
        return dict(self.coefficients)

    def index(self, wavelength_nm: ArrayLike, label: str, values: Mapping[str, Any]) -> Array:
        """``n + ik`` at ``wavelength_nm``; ``values`` overrides parameters by full name."""

        def get(key: str, value: Value) -> Any:
            return values.get(f"{label}.{key}", _start(value))

        if self.n is not None:
            n = jnp.asarray(get("n", self.n)) + 1j * jnp.asarray(get("k", self.k))
            return jnp.broadcast_to(n, jnp.shape(wavelength_nm))
        if self.dispersion is not None:
            if not isinstance(wavelength_nm, jax.core.Tracer):  # as a material's, below
                self.check_wavelengths(wavelength_nm, label)
            params = {key: get(key, v) for key, v in self.coefficients.items()}
            return self.dispersion.index(wavelength_nm, params)
        assert self.material is not None
        if self.material.lower() in CONSTANTS:
            return jnp.broadcast_to(jnp.asarray(CONSTANTS[self.material.lower()] + 0j),
                                    jnp.shape(wavelength_nm))  # fmt: skip
        m = materials.load(self.material)
        # a traced wavelength (inside a fit) is checked where the fit begins
        if not isinstance(wavelength_nm, jax.core.Tracer):
            self.check_wavelengths(wavelength_nm, label)
        w = jnp.asarray(wavelength_nm)
        n_, k_ = (jnp.interp(w, m.wavelength_nm, x) for x in (m.n, m.k))
        return n_ + 1j * k_

    def check_wavelengths(self, wavelength_nm: ArrayLike, label: str) -> None:
        """A one-line ValueError where a library material is asked for a wavelength outside
        its table (interpolation would hold its end value), or a dispersion model for one
        outside its range of validity (a Cauchy glass at 50 nm is no glass)."""
        if self.dispersion is not None:
            try:
                self.dispersion.check_wavelengths(wavelength_nm)
            except ValueError as error:
                raise ValueError(f"{label}: {error}") from None
            return
        if self.material is None or self.material.lower() in CONSTANTS:
            return
        m = materials.load(self.material)
        w = np.asarray(wavelength_nm, float)
        lo, hi = m.wavelength_nm[0], m.wavelength_nm[-1]
        if np.any((w < lo) | (w > hi)):
            raise ValueError(
                f"{label}: {m.name} is tabulated over {lo:g}-{hi:g} nm; give wavelengths "
                "there or a dispersion model"
            )


@dataclasses.dataclass(frozen=True)
class Layer:
    """A layer: its medium (anything :meth:`Medium.of` takes), thickness in nm, whether it is
    incoherent (a thick slab whose phase is lost), and a name for its parameters."""

    medium: Medium | str | complex | float
    thickness_nm: Value
    incoherent: bool = False
    name: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "medium", Medium.of(self.medium))
        if _start(self.thickness_nm) < 0:
            raise ValueError(f"thickness_nm must be >= 0, got {_start(self.thickness_nm)}")


@dataclasses.dataclass(frozen=True)
class Stack:
    """Ambient, layers (top first) and substrate, evaluated by name (module docstring).

    >>> import fresnel_fit as ff
    >>> ar = ff.Stack("air", [ff.Layer(1.38, 99.6, name="mgf2")], "bk7")
    >>> round(float(ar.reflectance(1.0, 550.0)), 4)
    0.0127
    """

    ambient: Medium | str | complex | float
    layers: Sequence[Layer]
    substrate: Medium | str | complex | float

    def __post_init__(self) -> None:
        object.__setattr__(self, "ambient", Medium.of(self.ambient))
        object.__setattr__(self, "substrate", Medium.of(self.substrate))
        object.__setattr__(self, "layers", tuple(self.layers))
        names = self.labels
        reserved = [name for name in names[1:-1] if name in ("ambient", "substrate")]
        if reserved:
            raise ValueError(
                f"layer name {reserved[0]!r} is reserved (it names the stack's "
                f"{reserved[0]}); name the layer otherwise"
            )
        if len(set(names)) != len(names):
            raise ValueError(f"layer names must be distinct, got {names[1:-1]}")

    @property
    def labels(self) -> tuple[str, ...]:
        """The names of the media, ambient first: parameter names start with them."""
        inner = [layer.name or f"layer{j + 1}" for j, layer in enumerate(self.layers)]
        return ("ambient", *inner, "substrate")

    @property
    def media(self) -> tuple[Medium, ...]:
        media = (self.ambient, *(layer.medium for layer in self.layers), self.substrate)
        return tuple(Medium.of(m) for m in media)

    @property
    def parameters(self) -> dict[str, Value]:
        """Every number of the description by full name, held or free."""
        out: dict[str, Value] = {}
        thickness = [None, *(layer.thickness_nm for layer in self.layers), None]
        for label, medium, d in zip(self.labels, self.media, thickness, strict=True):
            out.update({f"{label}.{key}": v for key, v in medium.parameters().items()})
            if d is not None:
                out[f"{label}.thickness_nm"] = d
        return out

    @property
    def free(self) -> dict[str, StackParameter]:
        """The parameters marked free, by full name, in the order of the description."""
        return {
            name: v
            for name, v in self.parameters.items()
            if isinstance(v, StackParameter) and v.free
        }

    @property
    def incoherent(self) -> tuple[bool, ...] | None:
        flags = tuple(layer.incoherent for layer in self.layers)
        return flags if any(flags) else None

    def indices(self, wavelength_nm: ArrayLike, values: Mapping[str, Any] | None = None) -> Array:
        """Complex indices of shape ``wavelength_nm.shape + (L + 2,)``."""
        values = values or {}
        cols = [
            m.index(wavelength_nm, label, values)
            for label, m in zip(self.labels, self.media, strict=True)
        ]
        if self.media[0].material is not None:
            cols[0] = jnp.where(jnp.imag(cols[0]) <= AMBIENT_K, jnp.real(cols[0]) + 0j, cols[0])
        return jnp.stack(jnp.broadcast_arrays(*cols), axis=-1)

    def check_indices(self, wavelength_nm: Any, index: Any, origin: str) -> None:
        """A one-line ValueError naming the medium, its index and the wavelength where the
        formulas are not defined (``index``: :meth:`indices` at ``wavelength_nm``): n <= 0,
        k < 0, or an absorbing ambient, whose reflectance would be no number."""
        index = np.asarray(index)
        wavelength = np.broadcast_to(np.asarray(wavelength_nm, float), index.shape[:-1])
        for j, label in enumerate(self.labels):
            n, k = index[..., j].real.ravel(), index[..., j].imag.ravel()
            bad = ~((n > 0) & (k >= 0)) | ((j == 0) & (k != 0))
            if bad.any():
                w = int(np.argmax(bad))
                need = "k = 0 (a transparent ambient)" if j == 0 else "n > 0 and k >= 0"
                raise ValueError(
                    f"{origin}: the stack's {label} has n + ik = {n[w]:g} + {k[w]:g}i at "
                    f"{wavelength.ravel()[w]:g} nm; the stack needs {need} there"
                )

    def check_wavelengths(self, wavelength_nm: ArrayLike) -> None:
        """A one-line ValueError naming the medium where a wavelength lies outside a
        library material's table."""
        for label, medium in zip(self.labels, self.media, strict=True):
            medium.check_wavelengths(wavelength_nm, label)

    def thickness_nm(self, values: Mapping[str, Any] | None = None) -> Array:
        """Layer thicknesses, shape ``(..., L)``: ``(L,)`` unless ``values`` holds arrays
        (a fit's candidates), whose shape leads; held thicknesses broadcast against them."""
        values = values or {}
        each = [
            jnp.asarray(values.get(f"{label}.thickness_nm", _start(layer.thickness_nm)))
            for label, layer in zip(self.labels[1:-1], self.layers, strict=True)
        ]
        if not each:
            return jnp.zeros((0,))
        return jnp.stack(jnp.broadcast_arrays(*each), axis=-1)

    def _args(
        self, wavelength_nm: ArrayLike, values: Mapping[str, Any] | None
    ) -> tuple[Array, Array, Array]:
        wl = jnp.asarray(wavelength_nm)
        return wl, self.indices(wl, values), self.thickness_nm(values)

    def reflectance(
        self,
        cos_theta_i: ArrayLike,
        wavelength_nm: ArrayLike,
        *,
        polarization: Polarization = "unpolarized",
        values: Mapping[str, Any] | None = None,
    ) -> Array:
        """:func:`fresnel_fit.stack_reflectance` of this stack (incoherent layers included)."""
        wl, n, d = self._args(wavelength_nm, values)
        return stack_reflectance(
            cos_theta_i, wl, n, d, polarization=polarization, incoherent=self.incoherent
        )

    def transmittance(
        self,
        cos_theta_i: ArrayLike,
        wavelength_nm: ArrayLike,
        *,
        polarization: Polarization = "unpolarized",
        values: Mapping[str, Any] | None = None,
    ) -> Array:
        """:func:`fresnel_fit.stack_transmittance` of this stack."""
        wl, n, d = self._args(wavelength_nm, values)
        return stack_transmittance(
            cos_theta_i, wl, n, d, polarization=polarization, incoherent=self.incoherent
        )

    def _coherent_only(self) -> None:
        if self.incoherent is not None:
            raise ValueError(
                "amplitudes and ellipsometric angles need a coherent stack: mark no layer "
                "incoherent (or use reflectance and transmittance)"
            )

    def amplitudes(
        self,
        cos_theta_i: ArrayLike,
        wavelength_nm: ArrayLike,
        *,
        values: Mapping[str, Any] | None = None,
    ) -> StackAmplitudes:
        """:func:`fresnel_fit.stack_amplitudes` of this (coherent) stack."""
        self._coherent_only()
        wl, n, d = self._args(wavelength_nm, values)
        return stack_amplitudes(cos_theta_i, wl, n, d)

    def ellipsometry(
        self,
        cos_theta_i: ArrayLike,
        wavelength_nm: ArrayLike,
        *,
        values: Mapping[str, Any] | None = None,
    ) -> tuple[Array, Array]:
        """:func:`fresnel_fit.ellipsometry` (psi, Delta in degrees) of this coherent stack."""
        self._coherent_only()
        wl, n, d = self._args(wavelength_nm, values)
        return ellipsometry(cos_theta_i, wl, n, d)

    @classmethod
    def from_toml(cls, source: Any) -> Stack:
        """A stack from a TOML file (a path) or TOML text; the schema is in docs/stacks.md."""
        from ._toml import stack_from_toml

        return stack_from_toml(source)
