"""Scenes: decide per surface which effects and which model it needs, and compile just that.

A scene file (TOML) lists surfaces with their materials, the angles of interest and the
accuracy wanted::

    tolerance = 0.01           # max |R - R_exact| allowed, scene-wide default
    # tolerance_delta_e = 1.0  rgb: max CIEDE2000 from the exact colour allowed
    theta_deg = [0.0, 80.0]    # angle range of interest
    colour = "mono"            # "mono" | "spectral" | "rgb"
    wavelength_nm = 550.0      # mono: the wavelength (default 550)
    # wavelengths_nm = [450.0, 550.0, 650.0]   spectral: the channels
    # colourspace = "sRGB"     rgb: "sRGB" or "ACEScg"
    polarization = false       # true: the evaluator returns R_s and R_p

    [[surface]]
    name = "window"
    n_i = 1.0                  # incident medium: an index, or medium = "<library material>"
    material = "BK7"           # a library material or "air"; or n = 1.5 (and k = 0.0);
                               # or f0 = 0.04; or base_color = [r, g, b] with metallic = 0..1
    tolerance = 0.02           # optional per-surface tolerance (and tolerance_delta_e),
                               # theta_deg, polarization
    coating = [{n = 1.38, thickness_nm = 99.6}]   # optional thin-film layers on the material

:meth:`Scene.plan` chooses for each surface the cheapest model whose largest error against
the exact reflectance over the surface's angle range (0.25 degree steps, every channel, s
and p when polarisation is on) meets its tolerance, in the order of their measured cost
(:data:`MODEL_COST_NS`): Schlick, Schlick with best-fit F0, F82-tint, exact dielectric
(no absorption), exact conductor. It says which effects are on and why: the s/p split, the
total-internal-reflection branch, absorption, spectral integration (exact RGB integrates
81 wavelengths; approximations carry 3 channels). :meth:`Scene.compile` returns a jitted
function of ``cos_theta`` that computes exactly that.

``tolerance_delta_e`` (rgb scenes) bounds the colour difference instead: CIEDE2000
(colour-science, as in :func:`fresnel_fit.appearance_error`) between each model's RGB
reflectance and the exact one at every angle of the grid (of R_s and R_p apart when
polarisation is on), colours as reflected from the illuminant's white. A model must meet
every tolerance given to its surface, on the surface or scene-wide; the reflectance
tolerance defaults to 0.01 only where no ``tolerance_delta_e`` applies, so a scene with
``tolerance_delta_e`` alone is judged by eye alone. The reasons say which tolerance rejected
each model and which decided the choice (what either alone would allow). The exact conductor
and a coated surface's stack are the reference itself, CIEDE2000 0. ``colour = "mono"`` and
``"spectral"`` have no colour: a surface's own ``tolerance_delta_e`` there is refused, a
scene-wide one is ignored with a reason (the reflectance tolerance decides).

A ``coating`` is a list of layers, **outermost first** (the first faces the incident medium,
the last lies on the surface's material, which is the substrate), each a table with
``material = NAME`` (a library material or ``"air"``) or ``n`` (and ``k``), and
``thickness_nm >= 0``. A film with the same medium on both sides, such as a soap film, is a
coating on ``material = "air"`` (``"air"`` and ``"vacuum"`` are ``n = 1`` exactly, as in
``ff.Stack``). ``coating = []`` is no coating; renderer parameters cannot be coated. A
coated surface gets the effect ``thin_film`` and the model ``"stack"``: the exact reflectance
of the coherent stack (``ff.stack_amplitudes``, docs/stacks.md) at each of the scene's
wavelengths (the 81 behind the RGB channels for rgb scenes, as interference colours need),
R_s and R_p averaged unless polarisation is on. A layer whose interference fringes lie
closer than :data:`COHERENT_FRINGE_NM` at the scene's shortest wavelength (a 40 µm
clearcoat, a 1 mm slab) is summed incoherently instead, and the plan says so: no light
source or colour grid resolves such fringes, and sampled they alias into false colour. No
approximation is tried, since interference is no correction a Fresnel approximation could
absorb. The stack is one
formula: absorption and TIR are reported where they change R, and computed regardless.
Uncoated surfaces compile without any stack code. The stack costs far more per angle and
wavelength than a Fresnel formula, and an rgb scene runs it at 81 wavelengths; the
evaluator takes the angles in batches (:data:`STACK_BATCH`) to bound its memory.

Surfaces given by ``f0`` stand for the dielectric with that F0 (``n = ior_from_f0(f0)``).
Surfaces given by ``base_color`` and ``metallic`` are renderer parameters with no physical
index: their model is Schlick with ``F0 = metallic_f0(base_color, metallic)``, and there is
no exact reflectance to measure it against.

Reading and checking a scene's surfaces is :mod:`._scene_schema`'s; this module plans them
and compiles their evaluators.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ._appearance import _delta_e, _lab
from ._approx import f82_tint_from_nk, schlick_f82
from ._colour import COLOURSPACES, GRID_NM, colour_matrix, rgb_f0, rgb_f82_tint
from ._compile import jit
from ._conductor import conductor_sp
from ._dielectric import dielectric_sp
from ._pbr import f0_from_ior
from ._safe import clamp_unit
from ._scene_schema import (
    INDEX_RANGE,
    SCENE_KEYS,
    CoatingLayer,
    SceneError,
    Surface,
    angles,
    boolean,
    number,
    read_surface,
)
from ._schlick import best_f0, schlick_weight
from .stack import stack_amplitudes, stack_intensities

__all__ = [
    "INDEX_RANGE", "MODEL_COST_NS", "CoatingLayer", "Plan", "Scene", "SceneError", "Surface",
]  # fmt: skip

#: ns per evaluation of each model's float32 evaluator over 10**6 angles: the float32 column
#: of the accuracy-cost table in docs/performance.md (``benchmarks/accuracy_cost.py``; a test
#: keeps the two equal). Only the order is used: the planner tries the cheapest model first.
MODEL_COST_NS = {
    "schlick": 0.22,
    "schlick_fit": 0.25,
    "f82": 0.39,
    "dielectric": 1.09,
    "conductor": 1.12,
}
EFFECTS = ("thin_film", "tir", "absorption", "polarization", "spectral")
#: Angle step of the grid on which errors are measured.
STEP_DEG = 0.25
NO_COATING = "thin film off: no coating"
#: Angle-wavelength pairs a coated surface's evaluator takes at a time: the stack holds some
#: 200 bytes per pair, so 10**6 angles at 81 wavelengths at once would need ~16 GB.
STACK_BATCH = 2**21
#: A coating layer whose fringes at normal incidence lie closer than this (twice the 5 nm
#: colour grid's step) is incoherent: the spacing lambda**2 / (2 n d) sampled on that grid,
#: or seen by any real source's bandwidth, averages out, and evaluated point by point it
#: aliases.
COHERENT_FRINGE_NM = 10.0


@dataclass(frozen=True)
class Plan:
    """What one surface is evaluated with, and why.

    ``max_error`` and ``max_delta_e`` are the chosen model's largest reflectance error and
    CIEDE2000 over the surface's angles (None where not measured); ``tolerance`` and
    ``tolerance_delta_e`` the ones it was chosen under (None where none applies).
    """

    surface: str
    model: str
    effects: tuple[str, ...]
    max_error: float | None
    tolerance: float | None
    reasons: tuple[str, ...]
    # the model's parameters per channel (f0, tint, n, k, n_i), for compile()
    parameters: dict[str, np.ndarray] = field(repr=False, default_factory=dict)
    max_delta_e: float | None = None
    tolerance_delta_e: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return {
            "surface": self.surface,
            "model": self.model,
            "effects": list(self.effects),
            "max_error": self.max_error,
            "tolerance": self.tolerance,
            "max_delta_e": self.max_delta_e,
            "tolerance_delta_e": self.tolerance_delta_e,
            "reasons": list(self.reasons),
        }


class Scene:
    """Surfaces with their tolerances, angle ranges and colour mode; see the module docs."""

    def __init__(
        self,
        surfaces: Sequence[Surface],
        *,
        colour: str = "mono",
        wavelengths_nm: Sequence[float] | np.ndarray = (550.0,),
        colourspace: str = "sRGB",
        source: str = "<scene>",
    ) -> None:
        if not surfaces:
            raise SceneError(f"{source}: no [[surface]] in the scene")
        names = [s.name for s in surfaces]
        for name in names:
            if names.count(name) > 1:
                raise SceneError(f"{source}, surface {name!r}: the name is used twice")
        for s in surfaces:
            if s.tolerance is None and (s.tolerance_delta_e is None or colour != "rgb"):
                raise SceneError(
                    f"{source}, surface {s.name!r}: no tolerance applies; give tolerance (or "
                    "tolerance_delta_e in an rgb scene)"
                )
        self.surfaces = tuple(surfaces)
        self.colour = colour
        self.wavelengths_nm = np.asarray(wavelengths_nm, dtype=np.float64)
        self.colourspace = colourspace
        self.source = source
        self._plans: tuple[Plan, ...] | None = None

    # --- reading -------------------------------------------------------------------------
    @classmethod
    def load(cls, path: str | Path) -> Scene:
        """Read and validate a TOML scene file."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except OSError as error:
            raise SceneError(f"{path}: cannot read file ({error.strerror})") from None
        except UnicodeDecodeError:
            raise SceneError(f"{path}: not UTF-8 text") from None
        except tomllib.TOMLDecodeError as error:
            raise SceneError(f"{path}: not valid TOML ({error})") from None
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "<scene>") -> Scene:
        """Build a scene from Python objects laid out as the TOML file is."""
        for key in data:
            if key not in SCENE_KEYS:
                raise SceneError(
                    f"{source}: unknown key {key!r}; expected {', '.join(sorted(SCENE_KEYS))}"
                )
        tol, tol_de = (
            number(source, key, data[key], positive=True) if key in data else None
            for key in ("tolerance", "tolerance_delta_e")
        )
        theta = angles(source, data.get("theta_deg", [0.0, 90.0]))
        polarization = boolean(source, "polarization", data.get("polarization", False))
        colour = data.get("colour", "mono")
        if colour not in ("mono", "spectral", "rgb"):
            raise SceneError(
                f"{source}: key 'colour': expected mono, spectral or rgb, got {colour!r}"
            )
        given = {"mono": "wavelength_nm", "spectral": "wavelengths_nm", "rgb": "colourspace"}
        for key in ("wavelength_nm", "wavelengths_nm", "colourspace"):
            if key in data and given[colour] != key:
                raise SceneError(f"{source}: key {key!r} does not apply to colour = {colour!r}")
        colourspace = data.get("colourspace", "sRGB")
        if colour == "mono":
            wavelengths = np.array(
                [number(source, "wavelength_nm", data.get("wavelength_nm", 550.0), positive=True)]
            )
        elif colour == "spectral":
            values = data.get("wavelengths_nm")
            if not isinstance(values, list) or not values:
                raise SceneError(
                    f"{source}: key 'wavelengths_nm': colour = 'spectral' needs a list of "
                    "wavelengths"
                )
            wavelengths = np.array(
                [number(source, "wavelengths_nm", v, positive=True) for v in values]
            )
            if np.any(np.diff(wavelengths) <= 0):
                raise SceneError(f"{source}: key 'wavelengths_nm': wavelengths must increase")
        else:
            if colourspace not in COLOURSPACES:
                raise SceneError(
                    f"{source}: key 'colourspace': expected one of {', '.join(COLOURSPACES)}, "
                    f"got {colourspace!r}"
                )
            wavelengths = GRID_NM
        raw = data.get("surface", [])
        if not isinstance(raw, list):
            raise SceneError(f"{source}: key 'surface': expected [[surface]] tables")
        surfaces = [
            read_surface(
                source,
                i,
                entry,
                wavelengths,
                colour,
                (tol, tol_de),
                theta,
                polarization,
                colourspace,
            )
            for i, entry in enumerate(raw)
        ]
        return cls(
            surfaces,
            colour=colour,
            wavelengths_nm=wavelengths,
            colourspace=colourspace,
            source=source,
        )

    # --- planning ------------------------------------------------------------------------
    def plan(self) -> tuple[Plan, ...]:
        """For each surface: model, effects and the reasons (computed once, then kept)."""
        if self._plans is None:
            with jax.enable_x64(True):
                self._plans = tuple(_plan(self, s) for s in self.surfaces)
        return self._plans

    def compile(self, *, everything: bool = False) -> Callable[[Any], dict[str, Array]]:
        """A jitted ``cos_theta -> {surface: R}`` that computes what the plan chose.

        Each value has shape ``cos_theta.shape`` for a mono scene, ``+ (channels,)``
        otherwise; with polarisation on, ``R_s`` and ``R_p`` are stacked on an axis before
        the channels (``(..., 2)`` for mono). ``everything=True`` gives the everything-on
        evaluator of the same scene (exact conductor, s and p, the TIR branch, spectral
        integration for rgb scenes; the same stack for coated surfaces), for comparison.
        Results hold within each surface's tolerances over its angle range; outside it they
        are not promised.
        """
        plans = self.plan()
        matrix = colour_matrix(self.colourspace) if self.colour == "rgb" else None
        evaluators = {
            p.surface: _evaluator(p, s, matrix, self.colour == "mono", everything)
            for p, s in zip(plans, self.surfaces, strict=True)
        }

        @jit
        def evaluate(cos_theta: Any) -> dict[str, Array]:
            c = jnp.asarray(cos_theta)
            return {name: fn(c) for name, fn in evaluators.items()}

        return evaluate


# --- the plan --------------------------------------------------------------------------------
def _theta(surface: Surface) -> np.ndarray:
    """The angles (degrees) on which the planner measures errors."""
    low, high = surface.theta_deg
    return np.linspace(low, high, max(2, round((high - low) / STEP_DEG) + 1))


def _exact(c: np.ndarray, n: np.ndarray, k: np.ndarray, n_i: np.ndarray) -> np.ndarray:
    """(2, angles, wavelengths): R_s and R_p."""
    r_s, r_p = conductor_sp(
        jnp.asarray(c)[:, None], jnp.asarray(n), jnp.asarray(k), jnp.asarray(n_i)
    )
    return np.stack([np.asarray(r_s), np.asarray(r_p)])


def _channels(r: np.ndarray, matrix: np.ndarray | None) -> np.ndarray:
    return r if matrix is None else r @ matrix.T


NAMES = {
    "schlick": "Schlick",
    "schlick_fit": "Schlick with best-fit F0",
    "f82": "F82-tint",
    "dielectric": "exact dielectric",
    "conductor": "exact conductor",
}


@dataclass(frozen=True)
class _Measured:
    """A model's largest reflectance error and colour difference against the exact one."""

    error: float
    delta_e: float | None  # None where no colour-difference tolerance applies
    delta_e_theta_deg: float = 0.0


class _Judge:
    """The tolerances that apply to one surface, and the words of each verdict."""

    def __init__(self, scene: Scene, surface: Surface) -> None:
        self.tolerance = surface.tolerance
        self.delta_e = surface.tolerance_delta_e if scene.colour == "rgb" else None
        self.colourspace = scene.colourspace
        self.span = f"over {surface.theta_deg[0]:g}-{surface.theta_deg[1]:g} degrees"
        self.keys = [
            key
            for key, value in (("tolerance", self.tolerance), ("tolerance_delta_e", self.delta_e))
            if value is not None
        ]
        self.ignored: list[str] = []
        if surface.tolerance_delta_e is not None and self.delta_e is None:
            self.ignored.append(
                f"tolerance_delta_e ignored: CIEDE2000 compares colours, and colour = "
                f"{scene.colour!r} has none; the tolerance decides"
            )

    def measure(self, approx: np.ndarray, exact: np.ndarray, theta: np.ndarray) -> _Measured:
        """``approx`` against ``exact``, both ``(angles, ..., channels)``."""
        error = float(np.max(np.abs(approx - exact)))
        if self.delta_e is None:
            return _Measured(error, None)
        de = _delta_e(approx, _lab(exact, self.colourspace), self.colourspace)
        worst = np.unravel_index(np.argmax(de), de.shape)[0]
        return _Measured(error, float(np.max(de)), float(theta[worst]))

    def verdicts(self, m: _Measured) -> list[tuple[str, bool, str]]:
        """(tolerance key, met, words) for each tolerance that applies."""
        out = []
        if self.tolerance is not None:
            ok = m.error <= self.tolerance
            words = f"max error {m.error:.3g} {'<=' if ok else '>'} tolerance {self.tolerance:g}"
            out.append(("tolerance", ok, words))
        if self.delta_e is not None:
            assert m.delta_e is not None
            ok = m.delta_e <= self.delta_e
            at = f" at {m.delta_e_theta_deg:g} degrees" if m.delta_e > 0 else ""
            words = (
                f"max CIEDE2000 {m.delta_e:.3g}{at} {'<=' if ok else '>'} "
                f"tolerance_delta_e {self.delta_e:g}"
            )
            out.append(("tolerance_delta_e", ok, words))
        return out

    def passes(self, m: _Measured, key: str | None = None) -> bool:
        return all(ok for name, ok, _ in self.verdicts(m) if key in (None, name))

    def broken(self, m: _Measured) -> str:
        """The words of each tolerance ``m`` breaks."""
        return ", ".join(words for _, ok, words in self.verdicts(m) if not ok)

    def failed(self, m: _Measured) -> str:
        """The tolerances ``m`` breaks, as a noun."""
        return _noun([name for name, ok, _ in self.verdicts(m) if not ok])

    def rejected(self, model: str, m: _Measured) -> str:
        met = ", ".join(words for _, ok, words in self.verdicts(m) if ok)
        return f"{model} rejected: {self.broken(m)} {self.span}" + (f" ({met})" if met else "")

    def chosen(self, model: str, m: _Measured, measured: Mapping[str, _Measured]) -> str:
        """Why ``model``, and which tolerance decided where a colour difference one applies."""
        within = ", ".join(words for *_, words in self.verdicts(m))
        text = f"model {NAMES[model]}: {within} {self.span}"
        if self.delta_e is None:
            return text
        if self.tolerance is None:
            return (
                f"{text}; tolerance_delta_e decided, no reflectance tolerance given (max error "
                f"{m.error:.3g})"
            )
        alone = {
            key: next(name for name, x in measured.items() if self.passes(x, key))
            for key in ("tolerance", "tolerance_delta_e")
        }
        if model == next(iter(measured)):
            return text + "; the cheapest model meets both tolerances"
        if alone["tolerance"] == alone["tolerance_delta_e"] == model:
            return text + "; both tolerances decided (each alone calls for it)"
        for key, other in (("tolerance", "tolerance_delta_e"), ("tolerance_delta_e", "tolerance")):
            if alone[key] == model:
                return text + f"; {key} decided ({other} alone allows {NAMES[alone[other]]})"
        return text + (
            f"; both tolerances decided (alone, tolerance allows {NAMES[alone['tolerance']]} and "
            f"tolerance_delta_e {NAMES[alone['tolerance_delta_e']]})"
        )


def _noun(keys: Sequence[str]) -> str:
    if len(keys) > 1:
        return "both tolerances"
    return "the tolerance" if keys == ["tolerance"] else "tolerance_delta_e"


def _plan(scene: Scene, surface: Surface) -> Plan:
    judge = _Judge(scene, surface)
    low, high = surface.theta_deg
    if surface.n is None:
        assert surface.f0_rgb is not None
        return Plan(
            surface.name, "schlick", (), None, surface.tolerance,
            (
                f"material: {surface.source}",
                "model Schlick: base_color/metallic are renderer parameters; there is no "
                "exact index to measure them against",
                *judge.ignored,
                "polarization off: not requested",
                NO_COATING,
            ),
            {"f0": surface.f0_rgb},
            tolerance_delta_e=judge.delta_e,
        )  # fmt: skip
    if surface.coating:
        return _plan_coated(scene, surface, judge)
    assert surface.k is not None
    matrix = colour_matrix(scene.colourspace) if scene.colour == "rgb" else None
    theta = _theta(surface)
    c = np.cos(np.radians(theta))
    n, k, n_i = surface.n, surface.k, surface.n_i
    # angles first, then s and p, then the channels: the axis order measure() reads
    exact_sp = np.moveaxis(_channels(_exact(c, n, k, n_i), matrix), 0, 1)
    exact = exact_sp.mean(axis=1)
    weight = np.asarray(schlick_weight(jnp.asarray(c)))[:, None]
    reasons = [f"material: {surface.source}"]
    if matrix is None:
        f0 = np.asarray(f0_from_ior(n, k, n_i=n_i))
        tint = np.asarray(f82_tint_from_nk(n, k, n_i=n_i))
    else:  # the renderer's RGB parameters (the scene's wavelengths are the colour grid)
        space = scene.colourspace
        f0 = np.clip(np.asarray(rgb_f0(GRID_NM, n, k, n_i=n_i, colourspace=space)), 0, 1)
        tint = np.asarray(rgb_f82_tint(GRID_NM, n, k, n_i=n_i, colourspace=space))
    f0_fit = np.asarray(best_f0(c[:, None], exact, axis=0))
    candidates: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]] = {
        "schlick": (f0 + (1 - f0) * weight, {"f0": f0}),
        "schlick_fit": (f0_fit + (1 - f0_fit) * weight, {"f0": f0_fit}),
        "f82": (
            np.asarray(schlick_f82(jnp.asarray(c)[:, None], f0, np.maximum(tint, 0))),
            {"f0": f0, "tint": np.maximum(tint, 0)},
        ),
    }
    no_k_sp = np.moveaxis(_channels(_exact(c, n, np.zeros_like(k), n_i), matrix), 0, 1)
    physical = {"n": n, "k": k, "n_i": n_i}
    order = sorted(MODEL_COST_NS, key=lambda m: MODEL_COST_NS[m])
    # every model is measured, not only up to the chosen one: the reasons say what each
    # tolerance alone would allow
    measured: dict[str, _Measured] = {}
    for model in order:
        if model in candidates:
            if surface.polarization:
                continue
            measured[model] = judge.measure(candidates[model][0], exact, theta)
        elif model == "dielectric":
            if surface.polarization:
                measured[model] = judge.measure(no_k_sp, exact_sp, theta)
            else:
                measured[model] = judge.measure(no_k_sp.mean(axis=1), exact, theta)
        else:  # the exact conductor is the reference itself
            measured[model] = _Measured(0.0, None if judge.delta_e is None else 0.0)
    chosen = next(model for model in measured if judge.passes(measured[model]))
    for model in order[: order.index(chosen)]:
        if model not in measured:
            reasons.append(f"{model} rejected: it cannot give s and p")
        else:
            reasons.append(judge.rejected(model, measured[model]))
    reasons.append(judge.chosen(chosen, measured[chosen], measured))
    reasons.extend(judge.ignored)
    effects = []
    exact_model = chosen in ("dielectric", "conductor")
    # absorption
    if chosen == "conductor":
        effects.append("absorption")
        without = judge.broken(measured["dielectric"])
        reasons.append(f"absorption on: k up to {np.max(k):.3g} > 0; without it {without}")
    elif np.max(k) > 0:
        reasons.append(
            f"absorption off: k up to {np.max(k):.3g}, within {_noun(judge.keys)} without it"
        )
    else:
        reasons.append("absorption off: k = 0")
    # total internal reflection
    below = n < n_i
    if not exact_model:
        reasons.append(f"TIR off: the {NAMES[chosen]} model has no TIR branch")
    elif chosen == "conductor" and np.all(k > 0):
        reasons.append(
            "TIR off: absorbing medium, the conductor formula covers it without a branch"
        )
    elif not np.any(below):
        reasons.append("TIR off: n_i < n, it cannot occur")
    else:
        critical = float(np.degrees(np.arcsin(np.min((n / n_i)[below]))))
        if critical >= high:
            reasons.append(
                f"TIR off: the critical angle {critical:.2f} degrees lies beyond {high:g}"
            )
        else:
            effects.append("tir")
            reasons.append(
                f"TIR on: n_i > n, critical angle {critical:.2f} degrees within {low:g}-{high:g}"
            )
    # polarisation
    if surface.polarization:
        effects.append("polarization")
        reasons.append("polarization on: requested, R_s and R_p are returned")
    else:
        reasons.append("polarization off: not requested")
    # spectral integration
    if scene.colour == "rgb" and exact_model:
        effects.append("spectral")
        reasons.append(
            f"spectral on: the exact colour integrates {GRID_NM.size} wavelengths into RGB"
        )
    elif scene.colour == "rgb":
        reasons.append("spectral off: 3 RGB channels of the approximation's parameters")
    elif scene.colour == "spectral":
        effects.append("spectral")
        reasons.append(f"spectral on: {scene.wavelengths_nm.size} wavelengths requested")
    else:
        reasons.append(f"spectral off: mono, one wavelength ({scene.wavelengths_nm[0]:g} nm)")
    reasons.append(NO_COATING)
    parameters = candidates[chosen][1] if chosen in candidates else physical
    if chosen == "dielectric":
        parameters = {"n": n, "n_i": n_i}
    return Plan(
        surface.name,
        chosen,
        tuple(e for e in EFFECTS if e in effects),
        measured[chosen].error,
        surface.tolerance,
        tuple(reasons),
        parameters,
        max_delta_e=measured[chosen].delta_e,
        tolerance_delta_e=judge.delta_e,
    )


def _plan_coated(scene: Scene, surface: Surface, judge: _Judge) -> Plan:
    """The exact stack: interference is no correction an approximation could absorb."""
    assert surface.n is not None and surface.k is not None
    layers = surface.coating
    n = np.stack([surface.n_i, *(layer.n for layer in layers), surface.n], axis=-1)
    k = np.stack([np.zeros_like(surface.n_i), *(layer.k for layer in layers), surface.k], axis=-1)
    listed = "; ".join(f"{layer.source}, {layer.thickness_nm:g} nm" for layer in layers)
    count = f"{len(layers)} layer{'s' if len(layers) > 1 else ''}"
    checks = {
        "thin_film": (
            True,
            f"thin film on: a coating of {count}, outermost first ({listed}): the reflections "
            "of its interfaces interfere" + _incoherent_words(scene, surface),
        ),
        "absorption": _coated_absorption(scene, surface, judge, n, k),
        "tir": _coated_tir(surface),
        "polarization": (
            surface.polarization,
            "polarization on: requested, R_s and R_p are returned"
            if surface.polarization
            else "polarization off: not requested, the stack's R_s and R_p are averaged",
        ),
        "spectral": _coated_spectral(scene),
    }
    reasons = [
        f"substrate: {surface.source}",
        "model exact stack: a coating needs the transfer-matrix stack at each wavelength; "
        "no approximation is tried",
        *judge.ignored,
        *(reason for _, reason in checks.values()),
    ]
    return Plan(
        surface.name,
        "stack",
        tuple(e for e in EFFECTS if checks[e][0]),
        0.0,
        surface.tolerance,
        tuple(reasons),
        _stack_parameters(scene, surface, n, k),
        max_delta_e=None if judge.delta_e is None else 0.0,
        tolerance_delta_e=judge.delta_e,
    )


def _stack_parameters(
    scene: Scene, surface: Surface, n: np.ndarray, k: np.ndarray
) -> dict[str, np.ndarray]:
    return {
        "n": n,  # (wavelengths, ambient + layers + substrate)
        "k": k,
        "thickness_nm": np.array([layer.thickness_nm for layer in surface.coating]),
        "wavelength_nm": scene.wavelengths_nm,
        "incoherent": _incoherent(scene, surface),
    }


def _fringe_nm(scene: Scene, surface: Surface) -> np.ndarray:
    """Each layer's fringe spacing at normal incidence and the shortest wavelength, where
    fringes lie closest: ``lambda**2 / (2 n d)`` (inf for an empty layer)."""
    i = int(np.argmin(scene.wavelengths_nm))
    w = scene.wavelengths_nm[i]
    optical = np.array([layer.n[i] * layer.thickness_nm for layer in surface.coating])
    with np.errstate(divide="ignore"):
        spacing: np.ndarray = np.where(optical > 0, w * w / (2 * optical), np.inf)
    return spacing


def _incoherent(scene: Scene, surface: Surface) -> np.ndarray:
    return _fringe_nm(scene, surface) < COHERENT_FRINGE_NM


def _incoherent_words(scene: Scene, surface: Surface) -> str:
    """The plan's words for the layers summed incoherently ("" for none)."""
    spacing = _fringe_nm(scene, surface)
    thick = np.flatnonzero(spacing < COHERENT_FRINGE_NM)
    if not thick.size:
        return ""
    named = ", ".join(f"{surface.coating[i].source} ({spacing[i]:.2g} nm apart)" for i in thick)
    return (
        f"; incoherent, as intensities: {named}, whose fringes lie closer than "
        f"{COHERENT_FRINGE_NM:g} nm and would alias"
    )


def _coated_absorption(
    scene: Scene, surface: Surface, judge: _Judge, n: np.ndarray, k: np.ndarray
) -> tuple[bool, str]:
    """On where k changes R (or the colour) by more than the tolerances; the stack computes
    it either way."""
    if np.max(k) == 0:
        return False, "absorption off: k = 0 in every layer and the substrate"
    m = judge.measure(
        _stack_r(scene, surface, n, 0 * k), _stack_r(scene, surface, n, k), _theta(surface)
    )
    changes = f"k up to {np.max(k):.3g} changes R by {m.error:.3g}"
    if m.delta_e is not None:
        changes += (
            f" and the colour by CIEDE2000 {m.delta_e:.3g} (at {m.delta_e_theta_deg:g} degrees)"
        )
    if not judge.passes(m):
        return True, f"absorption on: {changes} {judge.span}, beyond {judge.failed(m)}"
    return False, (
        f"absorption off: {changes} {judge.span}, within {_noun(judge.keys)} (the stack carries "
        "it regardless)"
    )


def _stack_r(scene: Scene, surface: Surface, n: np.ndarray, k: np.ndarray) -> np.ndarray:
    """The compiled evaluator's R on the planner's grid, per channel (s and p if polarised)."""
    matrix = colour_matrix(scene.colourspace) if scene.colour == "rgb" else None
    parameters = _stack_parameters(scene, surface, n, k)
    fn = _stack_evaluator(parameters, surface.polarization, matrix, lambda r: r)
    return np.asarray(fn(jnp.asarray(np.cos(np.radians(_theta(surface))))))


def _coated_tir(surface: Surface) -> tuple[bool, str]:
    """Whether light can be totally reflected: only a lossless substrate below n_i decides,
    since Snell's invariant is the ambient's whatever the layers (thin ones frustrate it)."""
    assert surface.n is not None and surface.k is not None
    low, high = surface.theta_deg
    below = (surface.n < surface.n_i) & (surface.k == 0)
    if not np.any(below):
        return False, "TIR off: the substrate has n >= n_i or absorbs, it cannot occur"
    critical = float(np.degrees(np.arcsin(np.min((surface.n / surface.n_i)[below]))))
    if critical >= high:
        return False, f"TIR off: the critical angle {critical:.2f} degrees lies beyond {high:g}"
    return True, (
        f"TIR on: n_i > n of the substrate, critical angle {critical:.2f} degrees within "
        f"{low:g}-{high:g}; the stack's evanescent waves carry it"
    )


def _coated_spectral(scene: Scene) -> tuple[bool, str]:
    if scene.colour == "rgb":
        return True, (
            f"spectral on: the interference colour integrates {GRID_NM.size} wavelengths into RGB"
        )
    if scene.colour == "spectral":
        return True, f"spectral on: {scene.wavelengths_nm.size} wavelengths requested"
    return False, f"spectral off: mono, one wavelength ({scene.wavelengths_nm[0]:g} nm)"


# --- compiled evaluators -----------------------------------------------------------------------
def _evaluator(
    plan: Plan, surface: Surface, matrix: np.ndarray | None, mono: bool, everything: bool
) -> Callable[[Array], Array]:
    polarized = surface.polarization

    def finish(r: Array) -> Array:  # (..., [2,] channels) -> drop the channel axis for mono
        return r[..., 0] if mono else r

    if plan.model == "stack":  # exact already: the everything-on evaluator is the same
        return _stack_evaluator(plan.parameters, polarized, matrix, finish)
    if everything and surface.n is not None:
        assert surface.k is not None
        n, k, n_i = (jnp.asarray(x) for x in (surface.n, surface.k, surface.n_i))
        spectral_matrix = matrix

        def full(c: Array) -> Array:
            r_s, r_p = conductor_sp(
                c[..., None], n.astype(c.dtype), k.astype(c.dtype), n_i.astype(c.dtype)
            )
            r = jnp.stack([r_s, r_p], axis=-2)
            if spectral_matrix is not None:
                r = r @ jnp.asarray(spectral_matrix.T, c.dtype)
            return finish(r if polarized else r.mean(axis=-2))

        return full
    p = {key: jnp.asarray(value) for key, value in plan.parameters.items()}
    if plan.model in ("schlick", "schlick_fit"):

        def approx(c: Array) -> Array:
            f0 = p["f0"].astype(c.dtype)
            return finish(f0 + (1 - f0) * schlick_weight(c)[..., None])

        return approx
    if plan.model == "f82":

        def f82(c: Array) -> Array:
            return finish(
                schlick_f82(c[..., None], p["f0"].astype(c.dtype), p["tint"].astype(c.dtype))
            )

        return f82
    tir = "tir" in plan.effects

    def exact(c: Array) -> Array:
        if plan.model == "dielectric":
            r_s, r_p = dielectric_sp(
                c[..., None], p["n"].astype(c.dtype), p["n_i"].astype(c.dtype), tir=tir
            )
        else:
            r_s, r_p = conductor_sp(
                c[..., None],
                p["n"].astype(c.dtype),
                p["k"].astype(c.dtype),
                p["n_i"].astype(c.dtype),
            )
        if polarized:
            r = jnp.stack([r_s, r_p], axis=-2)
        else:
            r = 0.5 * (r_s + r_p)
        if matrix is not None:
            r = r @ jnp.asarray(matrix.T, c.dtype)
        return finish(r)

    return exact


def _stack_evaluator(
    p: Mapping[str, np.ndarray],
    polarized: bool,
    matrix: np.ndarray | None,
    finish: Callable[[Array], Array],
) -> Callable[[Array], Array]:
    """R of the stack ambient | coating | substrate at each of the scene's wavelengths."""

    incoherent = tuple(bool(x) for x in p["incoherent"])

    def batch(c: Array) -> Array:  # (angles,) -> (angles, [2,] channels)
        index = jnp.asarray(p["n"], c.dtype) + 1j * jnp.asarray(p["k"], c.dtype)
        wavelength = jnp.asarray(p["wavelength_nm"], c.dtype)
        thickness = jnp.asarray(p["thickness_nm"], c.dtype)
        if any(incoherent):
            out = stack_intensities(
                c[..., None], wavelength, index, thickness, incoherent=incoherent
            )
            r_s, r_p = out.R_s, out.R_p
        else:
            a = stack_amplitudes(c[..., None], wavelength, index, thickness)
            # R = |r|**2 clamped to [0, 1], as ff.stack_reflectance forms it
            r_s, r_p = (clamp_unit(jnp.real(r) ** 2 + jnp.imag(r) ** 2) for r in (a.r_s, a.r_p))
        r = jnp.stack([r_s, r_p], axis=-2) if polarized else 0.5 * (r_s + r_p)
        if matrix is not None:
            r = r @ jnp.asarray(matrix.T, c.dtype)
        return r

    def stack(c: Array) -> Array:
        return finish(_batched(batch, c, max(1, STACK_BATCH // p["wavelength_nm"].size)))

    return stack


def _batched(fn: Callable[[Array], Array], c: Array, size: int) -> Array:
    """``fn`` over the flattened ``c``, at most ``size`` values at a time, shaped as ``c``."""
    flat = c.reshape(-1)
    if flat.size <= size:
        r = fn(flat)
    else:  # padded with normal incidence, which every stack evaluates finitely
        count = -(-flat.size // size)
        size = -(-flat.size // count)  # equal batches: less than one value each is padding
        padded = jnp.pad(flat, (0, count * size - flat.size), constant_values=1)
        r = jax.lax.map(fn, padded.reshape(count, size))
        r = r.reshape(count * size, *r.shape[2:])[: flat.size]
    return r.reshape(*c.shape, *r.shape[1:])
