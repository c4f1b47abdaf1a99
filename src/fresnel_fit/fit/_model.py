"""What a fit needs to know about a model: named parameters with domains, starts and basins.

A :class:`Model` is a jittable reflectance ``R(cos_theta, params, n_i, polarization)`` and a
tuple of :class:`Parameter`. The engine never names a model: Schlick, the dielectric and the
conductor below are three instances, and :meth:`Model.from_function` makes one from a
user's JAX function.

Each parameter is fitted in an internal coordinate ``z`` that keeps it in its domain:

* ``"log"``: ``p = exp(z)``, a positive, scale-free quantity (an index);
* ``"square"``: ``z = p**2 >= 0``, kept by projection, for a quantity the reflectance depends
  on evenly (``k``: conjugating the index leaves ``|r|`` unchanged). In ``p`` itself the
  minimum at ``p = 0`` is degenerate and a solver crawls towards it; in ``p**2`` it is a
  regular point that a projected step lands on. (Not under total internal reflection,
  where ``R = 1 - O(|k|)``: there fits in ``k**2`` approach ``k = 0`` in many steps.)
* ``"sin2"``: ``p = lower + (upper - lower) sin(z)**2``, a bounded quantity (F0) whose ends
  are reached at finite ``z``;
* ``"identity"``: ``z = p``, with ``[lower, upper]`` kept by projection.
"""

from __future__ import annotations

import dataclasses
import inspect
import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import jax.numpy as jnp
import numpy as np
from jax import Array

from .._conductor import conductor_sp, conductor_unpolarized, short_form_sp
from .._dielectric import dielectric_sp
from .._schlick import schlick_weight

__all__ = ["CONDUCTOR", "DIELECTRIC", "SCHLICK", "Model", "Parameter", "incidence_cos"]

TRANSFORMS = ("log", "square", "sin2", "identity")
#: R(cos_theta, params, n_i, polarization[, wavelength_nm]); "sp" returns (2, angles): R_s
#: then R_p. A spectral model takes the wavelength too.
Reflectance = Callable[..., Array]


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One fitted quantity: its name, domain, internal coordinate and starting values.

    Parameters
    ----------
    name
        As results report it (``fit["n"]``).
    transform
        The internal coordinate (module docstring): ``"log"``, ``"square"``, ``"sin2"`` or
        ``"identity"``.
    lower, upper
        The domain. ``"log"`` needs ``lower >= 0``, ``"square"`` ``lower == 0`` (or more),
        ``"sin2"`` both finite.
    starts
        Values tried as starts (crossed with the other parameters' starts), inside the
        domain; default one: the middle of a finite domain, else 1 (log) or 0.
    index
        The starts are relative to the incident index ``n_i`` (multiplied by it).
    default
        The value a parameter holds when it is not fitted (``f90 = 1``); None: always fitted.
    """

    name: str
    transform: str = "identity"
    lower: float = -math.inf
    upper: float = math.inf
    starts: tuple[float, ...] = ()  # none given: see _inside
    index: bool = False
    default: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.starts, (int, float)):  # one start, given as a number
            object.__setattr__(self, "starts", (float(self.starts),))
        elif not self.starts:
            object.__setattr__(self, "starts", (self._inside(),))
        if self.transform not in TRANSFORMS:
            raise ValueError(f"parameter {self.name!r}: transform must be one of {TRANSFORMS}")
        if not self.lower < self.upper:
            raise ValueError(f"parameter {self.name!r}: lower {self.lower} >= upper {self.upper}")
        if self.transform in ("log", "square") and self.lower < 0:
            raise ValueError(f"parameter {self.name!r}: a {self.transform} domain needs lower >= 0")
        if self.transform == "sin2" and not (
            math.isfinite(self.lower) and math.isfinite(self.upper)
        ):
            raise ValueError(f"parameter {self.name!r}: a sin2 domain needs finite bounds")
        outside = [s for s in self.starts if not self.contains(s)]
        if outside:
            raise ValueError(
                f"parameter {self.name!r}: start {outside[0]:g} lies outside its domain "
                f"{self.domain}; give starts= inside it"
            )

    def _inside(self) -> float:
        """A start when none is given: the middle of a finite domain (geometric for a log
        one), else 1 for a log parameter and 0 (or the finite bound) otherwise."""
        lo, hi = self.lower, self.upper
        if math.isfinite(lo) and math.isfinite(hi):
            return math.sqrt(lo * hi) if self.transform == "log" and lo > 0 else (lo + hi) / 2
        if self.transform == "log":
            return max(1.0, 2 * lo)
        return float(np.clip(0.0, lo, hi))

    @property
    def domain(self) -> str:
        """The domain in words: ``(0, inf)`` for a log parameter from 0, which ``exp``
        never reaches, and for infinite ends; closed ends elsewhere."""
        open_low = not math.isfinite(self.lower) or (self.transform == "log" and self.lower == 0)
        left, right = "(["[not open_low], ")]"[math.isfinite(self.upper)]
        return f"{left}{self.lower:g}, {self.upper:g}{right}"

    def contains(self, value: Any) -> Any:
        """Whether ``value`` (a number or an array) lies in the domain."""
        v = np.asarray(value, float)
        above = v > self.lower if self.transform == "log" and self.lower == 0 else v >= self.lower
        return np.isfinite(v) & above & (v <= self.upper)

    def bounded(self, lower: float, upper: float) -> Parameter:
        """This parameter restricted to ``[lower, upper]`` (a user's bounds)."""
        lo, hi = max(lower, self.lower), min(upper, self.upper)
        transform = self.transform
        if transform == "sin2" and (lo, hi) != (self.lower, self.upper):
            transform = "identity"  # projection keeps any box
        if transform == "log" and lo > 0:
            transform = "identity"
        starts = tuple(float(np.clip(s, lo, hi)) for s in self.starts)
        return dataclasses.replace(self, transform=transform, lower=lo, upper=hi, starts=starts)

    @property
    def one_sided(self) -> bool:
        """Whether an estimate at the lower bound is an upper limit: a ``"square"`` quantity
        bounded by 0 only (``k >= 0``). A lower bound above 0 is a user's limit, and a fit
        resting there is flagged like any other on a bound."""
        return self.transform == "square" and self.lower == 0

    # --- coordinates: physical p, internal z (the solver's), covariance q ----------------
    def z_bounds(self) -> tuple[float, float]:
        """Box on z kept by the solver's projection (``-inf, inf`` for none)."""
        if self.transform == "identity":
            return self.lower, self.upper
        if self.transform == "square":
            return self.lower**2, self.upper**2
        if self.transform == "log" and math.isfinite(self.upper):
            return -math.inf, math.log(self.upper)
        return -math.inf, math.inf

    def to_z(self, p: Array) -> Array:
        if self.transform == "log":
            return jnp.log(p)
        if self.transform == "square":
            return p * p
        if self.transform == "sin2":
            unit = (p - self.lower) / (self.upper - self.lower)
            return jnp.arcsin(jnp.sqrt(jnp.clip(unit, 0.0, 1.0)))
        return p

    def q_of_z(self, z: Array) -> Array:
        """The covariance coordinate q: the physical value, but ``p**2`` for ``"square"``
        (the coordinate the reflectance is regular in)."""
        if self.transform == "log":
            return jnp.exp(z)
        if self.transform == "sin2":
            return self.lower + (self.upper - self.lower) * jnp.sin(z) ** 2
        return z


@dataclasses.dataclass(frozen=True, eq=False)
class Model:
    """A reflectance model as fits see it.

    Parameters
    ----------
    name
        Reported in results.
    parameters
        The model's parameters, in the order results list them.
    reflectance
        ``R(cos_theta, params, n_i, polarization)``: jittable, ``params`` a mapping from
        name to scalar, ``polarization`` one of ``"unpolarized"``, ``"s"``, ``"p"`` or
        ``"sp"`` (then shape ``(2, angles)``, R_s then R_p).
    score
        A cheaper reflectance of the same signature, for scoring starts in float32 (None:
        ``reflectance``); it may lose accuracy where that cannot change the chosen basin.
    basin
        ``basin(params, n_i) -> int array``: which basin a start belongs to. Each basin's
        best start is solved where the data cannot rule it out (see the fit engine), so
        minima the data cannot tell apart are all found. None: one basin.
    extra_starts
        ``extra_starts(theta_deg, R, weight, n_i) -> (candidates, len(parameters))``:
        data-driven starts added to the grid (None: the grid only).
    n_basins
        How many basin labels ``basin`` gives (0 to ``n_basins - 1``).
    starts
        The grid of starts, shape ``(candidates, len(parameters))``, instead of the
        parameters' starts crossed.
    twin
        ``twin(params, n_i) -> params``: the point that reflects alike at normal incidence
        (``n -> n_i**2 / n``), solved as an alternative where the data cannot rule it out.
    spectral
        ``reflectance`` (and ``score``) take a fifth argument, the curve's wavelength in nm
        (fits give it from their ``wavelength_nm``): a model of a whole spectrum, such as a
        dispersion model, whose parameters are shared by the curves of every wavelength.
    difference
        ``difference(predicted, measured) -> residual`` before weighting (None: their
        difference): where the measured quantity is not a reflectance, such as an angle
        that wraps (ellipsometry's Delta).
    """

    name: str
    parameters: tuple[Parameter, ...]
    reflectance: Reflectance
    score: Reflectance | None = None
    basin: Callable[[Mapping[str, Array], Array], Array] | None = None
    extra_starts: Callable[[Array, Array, Array, Array], Array] | None = None
    n_basins: int = 1
    starts: np.ndarray | None = None  # (candidates, parameters) instead of the crossed grid
    twin: Callable[[Mapping[str, Array], Array], dict[str, Array]] | None = None
    spectral: bool = False
    difference: Callable[[Array, Array], Array] | None = None

    def __post_init__(self) -> None:
        names = [p.name for p in self.parameters]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(f"model {self.name!r}: parameter {twice[0]!r} is named twice")

    def residual(self, predicted: Array, measured: Array) -> Array:
        """Predicted minus measured, as this model compares them (see ``difference``)."""
        if self.difference is None:
            return predicted - measured
        return self.difference(predicted, measured)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def parameter(self, name: str) -> Parameter:
        for p in self.parameters:
            if p.name == name:
                return p
        raise KeyError(f"model {self.name!r} has no parameter {name!r}; it has {self.names}")

    def grid(self) -> np.ndarray:
        """The starts, shape ``(candidates, parameters)`` (index starts relative to n_i):
        ``starts`` where given, else every parameter's starts crossed."""
        if self.starts is not None:
            return np.asarray(self.starts, float)
        return np.array(list(itertools.product(*(p.starts for p in self.parameters))), float)

    def with_parameters(self, parameters: Sequence[Parameter]) -> Model:
        return dataclasses.replace(self, parameters=tuple(parameters))

    @classmethod
    def from_function(
        cls,
        fn: Callable[..., Array],
        parameters: Sequence[Parameter],
        *,
        name: str = "user",
    ) -> Model:
        """A model from ``fn(cos_theta, **params) -> R``, a plain JAX function.

        ``fn`` may also take ``n_i`` and ``polarization`` keywords; without them the same
        curve is used for every polarisation (R_s = R_p), as for Schlick.

        Examples
        --------
        >>> import numpy as np, jax.numpy as jnp, fresnel_fit as ff
        >>> def tinted(cos_theta, f0, p):  # a Schlick curve with a free exponent
        ...     return f0 + (1 - f0) * (1 - cos_theta) ** p
        >>> model = ff.Model.from_function(tinted, [
        ...     ff.Parameter("f0", "sin2", 0.0, 1.0, starts=(0.05, 0.5)),
        ...     ff.Parameter("p", "log", 0.0, starts=(3.0, 5.0, 8.0))])
        >>> theta = np.linspace(0, 85, 18)
        >>> fit = ff.fit(model, theta, tinted(np.cos(np.radians(theta)), 0.04, 5.5))
        >>> round(float(fit["f0"]), 8), round(float(fit["p"]), 8)
        (0.04, 5.5)
        """
        accepted = inspect.signature(fn).parameters
        takes = {key for key in ("n_i", "polarization") if key in accepted}

        def reflectance(
            cos: Array, params: Mapping[str, Array], n_i: Array, polarization: str
        ) -> Array:
            extra: dict[str, Any] = {}
            if "n_i" in takes:
                extra["n_i"] = n_i
            if "polarization" in takes:
                if polarization == "sp":
                    return jnp.stack([fn(cos, **params, **extra, polarization=p) for p in "sp"])
                extra["polarization"] = polarization
            r = fn(cos, **params, **extra)
            return jnp.stack([r, r]) if polarization == "sp" else r

        model = cls(name=name, parameters=tuple(parameters), reflectance=reflectance)
        _check_arguments(fn, name, list(model.names), accepted)
        return model


def _check_arguments(
    fn: Callable[..., Array], model: str, names: list[str], accepted: Mapping[str, Any]
) -> None:
    """``fn(cos_theta, **params)`` can be called with these parameters' names: a mismatch
    found here is one line, found by the fit's tracing it is a page of JAX."""
    kinds = [a.kind for a in accepted.values()]
    if inspect.Parameter.VAR_KEYWORD not in kinds:
        missing = [n for n in names if n not in list(accepted)[1:]]
        if missing:
            raise ValueError(
                f"model {model!r}: {getattr(fn, '__name__', 'fn')} has no argument "
                f"{missing[0]!r} for the parameter of that name; its arguments are "
                f"{', '.join(accepted)} (the first is cos_theta)"
            )
    unfilled = [
        a.name
        for a in list(accepted.values())[1:]
        if a.default is inspect.Parameter.empty
        and a.kind not in (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)
        and a.name not in (*names, "n_i", "polarization")
    ]
    if unfilled:
        raise ValueError(
            f"model {model!r}: {getattr(fn, '__name__', 'fn')}'s argument {unfilled[0]!r} is "
            f"none of its parameters ({', '.join(names)}): add ff.Parameter({unfilled[0]!r}, "
            "...) or give the argument a default"
        )


# --- the built-in models --------------------------------------------------------------------
def _pick(r_s: Array, r_p: Array, polarization: str) -> Array:
    if polarization == "sp":
        return jnp.stack([r_s, r_p])
    if polarization == "s":
        return r_s
    if polarization == "p":
        return r_p
    return 0.5 * (r_s + r_p)


def _schlick(cos: Array, params: Mapping[str, Array], n_i: Array, polarization: str) -> Array:
    r = params["f0"] + (params["f90"] - params["f0"]) * schlick_weight(cos)
    return jnp.stack([r, r]) if polarization == "sp" else r


def _dielectric(cos: Array, params: Mapping[str, Array], n_i: Array, polarization: str) -> Array:
    return _pick(*dielectric_sp(cos, params["n"], n_i), polarization)


def _conductor(cos: Array, params: Mapping[str, Array], n_i: Array, polarization: str) -> Array:
    n, k = params["n"], params["k"]
    if polarization == "unpolarized":
        return conductor_unpolarized(cos, n, k, n_i)
    return _pick(*conductor_sp(cos, n, k, n_i), polarization)


def _conductor_score(
    cos: Array, params: Mapping[str, Array], n_i: Array, polarization: str
) -> Array:
    """The renderers' short form, unguarded: it loses accuracy only near index matching,
    where it cannot change which basin scores best, and fuses into far fewer kernels."""
    return _pick(*short_form_sp(cos, params["n"] / n_i, params["k"] / n_i), polarization)


def _index_basin(params: Mapping[str, Array], n_i: Array) -> Array:
    """Below or above the incident index: the twins ``n`` and ``n_i**2 / n`` reflect alike
    at normal incidence, and only oblique angles tell them apart."""
    return (params["n"] > n_i).astype(jnp.int32)


def _index_twin(params: Mapping[str, Array], n_i: Array) -> dict[str, Array]:
    """``eta -> 1 / conj(eta)`` in relative index: the same ``|r|`` at normal incidence."""
    n, k = params["n"], params.get("k", jnp.zeros_like(params["n"]))
    scale = n_i * n_i / (n * n + k * k)
    twin = dict(params)
    twin["n"] = n * scale
    if "k" in params:
        twin["k"] = k * scale
    return twin


def _conductor_basin(params: Mapping[str, Array], n_i: Array) -> Array:
    """The index basins of :func:`_index_basin`, absorbing or not."""
    return _index_basin(params, n_i) + 2 * (params["k"] > 0.05 * n_i).astype(jnp.int32)


#: Relative indices n / n_i of the F0 family of conductor starts.
_FAMILY_N = np.geomspace(0.03, 10.0, 24)


def _f0_family(theta_deg: Array, reflectance: Array, weight: Array, n_i: Array) -> Array:
    """Conductor starts ``(n, k)`` that reproduce the reflectance measured closest to the
    normal: taking it as F0, each n has one k with ``f0_from_ior(n, k) = F0``,
    ``k**2 = (F0 (n + 1)**2 - (n - 1)**2) / (1 - F0)`` (relative indices, 0 where negative).
    These find the basin of a metal far better than a coarse (n, k) grid of the same size.
    """
    r = reflectance.reshape(-1, reflectance.shape[-1]).mean(axis=0)
    used = weight.reshape(-1, weight.shape[-1]).min(axis=0) > 0
    f0 = jnp.clip(r[jnp.argmin(jnp.where(used, theta_deg, jnp.inf))], 0.0, 0.999)
    n = _FAMILY_N
    k2 = (f0 * (n + 1) ** 2 - (n - 1) ** 2) / (1 - f0)
    k = jnp.sqrt(jnp.maximum(k2, 0.0))
    return jnp.stack([jnp.broadcast_to(n, k.shape) * n_i, k * n_i], axis=-1)


#: Relative index starts: both sides of n = n_i, and critical angles all over (0, 90).
_N_STARTS = tuple(float(x) for x in np.geomspace(0.05, 20.0, 24))
_K_STARTS = (0.0, *(float(x) for x in np.geomspace(0.03, 12.0, 7)))

SCHLICK = Model(
    name="schlick",
    parameters=(
        Parameter("f0", "sin2", 0.0, 1.0, starts=tuple(np.linspace(0.005, 0.995, 12))),
        Parameter("f90", "sin2", 0.0, 1.0, starts=(1.0,), default=1.0),
    ),
    reflectance=_schlick,
)

DIELECTRIC = Model(
    name="dielectric",
    parameters=(Parameter("n", "log", 0.0, starts=_N_STARTS, index=True),),
    reflectance=_dielectric,
    basin=_index_basin,
    n_basins=2,
    twin=_index_twin,
)

CONDUCTOR = Model(
    name="conductor",
    parameters=(
        Parameter("n", "log", 0.0, starts=_N_STARTS, index=True),
        Parameter("k", "square", 0.0, starts=_K_STARTS, index=True),
    ),
    reflectance=_conductor,
    score=_conductor_score,
    basin=_conductor_basin,
    n_basins=4,
    twin=_index_twin,
    extra_starts=_f0_family,
    # the dielectric line k = 0, and a coarser grid of absorbing media
    starts=np.concatenate(
        [
            np.stack([_N_STARTS, np.zeros(len(_N_STARTS))], axis=-1),
            np.array(list(itertools.product(np.geomspace(0.05, 10.0, 8), _K_STARTS[1:]))),
        ]
    ),
)

#: Nuisance parameters a fit can add to any model (see :func:`with_nuisance`).
SCALE = Parameter("scale", "log", 0.0, starts=(1.0,))
THETA_OFFSET = Parameter("theta_offset_deg", "identity", -10.0, 10.0, starts=(0.0,))
NUISANCE = (SCALE.name, THETA_OFFSET.name)


def incidence_cos(theta_deg: Array, offset: Array | float) -> Array:
    """cos of the angle of incidence at the goniometer reading ``theta_deg`` and zero
    ``offset``, held within [0, 90]: past grazing no light reaches the surface, so fits keep
    every measured angle at most there (``_one.box``); below normal incidence R is flat to
    second order, and its mirror image would give near-normal data a second basin."""
    return jnp.cos(jnp.deg2rad(jnp.clip(theta_deg + offset, 0.0, 90.0)))


def with_nuisance(model: Model, *, scale: bool, theta_offset: bool) -> Model:
    """``model`` with the nuisance parameters asked for appended: ``scale`` (the measured R
    is ``scale * R``: a detector's normalisation) and ``theta_offset_deg`` (the model is
    evaluated at ``theta_deg + offset``: a goniometer's zero). The fit engine applies them;
    they start at 1 and 0."""
    extra = tuple(p for p, on in ((SCALE, scale), (THETA_OFFSET, theta_offset)) if on)
    if not extra:
        return model
    for p in extra:
        if p.name in model.names:
            option = "free_scale" if p is SCALE else "free_theta_offset"
            raise ValueError(
                f"{option}: model {model.name!r} has a parameter {p.name!r} of its own; "
                "rename it, or leave the option off"
            )
    columns = np.array([p.starts[0] for p in extra], float)

    def widen(starts: Array) -> Array:
        constant = jnp.broadcast_to(
            jnp.asarray(columns, starts.dtype), (*starts.shape[:-1], len(extra))
        )
        return jnp.concatenate([starts, constant], axis=-1)

    grid = model.grid()  # in numpy: a model may be made inside a trace (jax.jit of a fit)
    constant = np.broadcast_to(columns, (grid.shape[0], len(extra)))
    extra_starts = model.extra_starts
    return dataclasses.replace(
        model,
        parameters=model.parameters + extra,
        starts=np.concatenate([grid, constant], axis=-1),
        extra_starts=None if extra_starts is None else lambda *a: widen(extra_starts(*a)),
    )
