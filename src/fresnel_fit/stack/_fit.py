"""Fitting a stack's free parameters to reflectance or ellipsometry, through the fit engine.

The stack becomes a spectral :class:`fresnel_fit.Model` (:func:`stack_model`) whose
parameters are the stack's free ones (``"oxide.thickness_nm"``, ``"film.A"``). Every point of
a file, whatever its angle and wavelength, is one curve's point (each with its own
wavelength), so that the engine's one-curve solve fits them all at once with its bounds,
covariance and flags; for psi and Delta the model compares Delta modulo 360 degrees.

Starts: reflectance and ellipsometry are periodic in a layer's optical thickness, with
period ``lambda / (2 n)`` at normal incidence, so a fit from one start lands in whichever
period it starts near. Each free thickness is tried on a grid of :data:`GRID_STEP` of that
period (at the shortest wavelength) across its bounds, scored in one program; the best
:data:`MAX_STARTS` local minima of the grid are solved by the engine, each from its grid
point, and where the best of them cannot be told from another, every minimum of the grid (up
to :data:`MAX_MINIMA`), so that each period the data allow is among the alternatives. A free
index ``n`` is crossed with :data:`INDEX_STARTS` values over its bounds, so that a layer's
index is tried on both sides of its neighbours'. Minima other than the best whose
chi-squared lies within ``AMBIGUOUS_DELTA`` (in sigma**2, or in the residual variance
without sigma) are the fit's ``alternatives``: data that cannot tell ``d`` from ``d`` plus
one period are so flagged ``ambiguous``.

A thinned copy of the file (every few wavelengths, all their angles, every fringe resolved:
:func:`_thinned`) makes this cheap without ruling out anything the data allow. The grid is
scored on it, and each minimum is first solved on it. Every point adds a square to
chi-squared, so at any parameters the file's chi-squared is at least the thinned copy's, and
a minimum's chi-squared on the file at least its minimum on the copy: a bound (given, as of
every solve from a start, that the solve finds the lowest point of the basin it starts in).
Minima are then solved on every point, from their thinned solutions, lowest bound first,
until a bound shows that neither it nor any after it can fit better than the best found or
within ``AMBIGUOUS_DELTA`` of it.

Delta's sign differs between conventions (:data:`fresnel_fit._read_ellipsometry.DELTA_CONVENTIONS`);
a psi/Delta fit that misfits, or has no sigma, is repeated with Delta negated and flagged
where that fits (:func:`_checked_convention`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.ndimage
import scipy.special
from jax import Array

from .._compile import SINGLE_OPTIONS, Jitted, jit
from .._read import Measurements
from .._read_ellipsometry import DELTA_CONVENTIONS, Ellipsometry
from ..fit._api import DEFAULT_SOLVER, _model_for, _setup
from ..fit._batch import Layout, pack_solution, unpack_solutions
from ..fit._model import Model, Parameter
from ..fit._one import VAGUE, Curve, Setup, Solution, _predict, solve_curve, z_of_params
from ..fit._result import AMBIGUOUS_DELTA, MISFIT_P
from ._describe import Medium, Stack, StackParameter

__all__ = ["StackFit", "fit_stack", "stack_model"]

#: Grid step of a free thickness, as a fraction of its period (several points per period,
#: so that every period's minimum has a grid point in its basin).
GRID_STEP = 1 / 8
#: Grid points per free thickness at most, and candidates in all (the grid is coarsened).
MAX_GRID = 400
MAX_CANDIDATES = 4096
#: Local minima of the grid solved by the engine; where the best of them cannot be told
#: from another, every minimum up to MAX_MINIMA (each period the data may allow).
MAX_STARTS = 4
MAX_MINIMA = 64
#: Starts of a free index n besides its own, spread over its bounds within a factor
#: INDEX_SPAN of its start.
INDEX_STARTS = 4
INDEX_SPAN = 2.0
#: Points of the thinned copy of a file, about (whole wavelengths are kept or dropped), and
#: at least this many of its wavelengths per interference fringe of the thickest films the
#: bounds allow: a copy that resolves every fringe has the file's basins.
THINNED_POINTS = 64
SAMPLES_PER_FRINGE = 6
#: How many error bars from the fit a bound must lie for its fitting as well to be news.
FAR_FROM_BOUND = 3.0
#: Lowest index a free ``n`` may take: the stack's formulas need ``n > 0``.
N_FLOOR = 1e-3
#: Without sigma, how many times smaller chi2 must be with Delta of the other sign for the
#: file's convention to be doubted (noise against a systematic misfit: far apart).
OTHER_SIGN_RATIO = 100.0


# --- the model --------------------------------------------------------------------------------
def _parameter(name: str, spec: StackParameter) -> Parameter:
    """The engine's parameter for a stack's free number: its bounds, clipped to where the
    stack is defined (thicknesses and ``k`` >= 0, ``n`` > 0)."""
    key = name.rsplit(".", 1)[-1]
    lower = spec.min
    if key in ("thickness_nm", "k"):
        lower = max(lower, 0.0)
    elif key == "n":
        lower = max(lower, N_FLOOR)
    return Parameter(name, "identity", lower, spec.max, starts=(spec.start,))


def _wrapped_delta(predicted: Array, measured: Array) -> Array:
    """psi, and Delta modulo 360 degrees into [-180, 180): axis 0 holds psi then Delta."""
    d = predicted - measured
    return jnp.stack([d[0], d[1] - 360.0 * jnp.round(d[1] / 360.0)])


#: Models by the stack's description and kind, so that the same stack read twice (a CLI
#: run per file) reuses its compiled programs; each entry holds its stack to compare.
_MODELS: dict[tuple[str, str], tuple[Stack, Model]] = {}


def stack_model(stack: Stack, kind: str = "reflectance") -> Model:
    """The spectral model of ``stack``'s free parameters: its reflectance (``kind =
    "reflectance"``, any polarisation) or its ``(psi, Delta)`` in degrees (``kind =
    "ellipsometry"``, fitted as polarisation ``"sp"``: psi then Delta). One model per stack
    description and kind, so that fits reuse their compiled programs."""
    if kind not in ("reflectance", "ellipsometry"):
        raise ValueError(f"kind must be 'reflectance' or 'ellipsometry', got {kind!r}")
    key = (repr(stack), kind)
    cached = _MODELS.get(key)
    if cached is not None and cached[0] == stack:
        return cached[1]
    free = stack.free
    if not free:
        raise ValueError(
            "the stack has no free parameter: mark some {start, min, max, free = true}"
        )
    if kind == "ellipsometry":
        stack._coherent_only()

    def reflectance(
        cos: Array, params: Mapping[str, Array], n_i: Array, polarization: str, w: Array
    ) -> Array:
        values = dict(params)
        if kind == "ellipsometry":
            return jnp.stack(stack.ellipsometry(cos, w, values=values))
        if polarization == "sp":
            return jnp.stack(
                [stack.reflectance(cos, w, polarization=p, values=values) for p in ("s", "p")]
            )
        return stack.reflectance(cos, w, polarization=polarization, values=values)  # type: ignore[arg-type]

    model = Model(
        name="stack" if kind == "reflectance" else "stack ellipsometry",
        parameters=tuple(_parameter(name, spec) for name, spec in free.items()),
        reflectance=reflectance,
        spectral=True,
        difference=_wrapped_delta if kind == "ellipsometry" else None,
    )
    if len(_MODELS) >= 32:
        _MODELS.pop(next(iter(_MODELS)))
    _MODELS[key] = (stack, model)
    return model


# --- the data ---------------------------------------------------------------------------------
class _Data(NamedTuple):
    """Every point of a file, flat: one axis of points, each with its angle and wavelength."""

    kind: str
    polarization: str
    theta_deg: np.ndarray  # (points,)
    values: np.ndarray  # (points,), or (2, points): R_s, R_p or psi, Delta
    sigma: np.ndarray  # like values (inf drops a value)
    wavelength_nm: np.ndarray  # (points,)
    absolute: bool
    path: str
    n_i: float | None  # the file's n_i where it sets one


def _from_reflectance(data: Measurements) -> _Data:
    for c in data.curves:
        if c.wavelength_nm is None:
            raise ValueError(
                f"{data.path}: no wavelength column; a stack fit needs each curve's wavelength"
            )
    curves = data.curves
    values = np.concatenate([c.R for c in curves], axis=-1)
    sigma = np.concatenate(
        [np.ones_like(c.R) if c.sigma is None else c.sigma for c in curves], axis=-1
    )
    measured = ~np.isnan(values)  # NaN: not measured (an empty cell of an s/p file)
    return _Data(
        kind="reflectance",
        polarization=data.polarization,
        theta_deg=np.concatenate([c.theta_deg for c in curves]),
        values=np.where(measured, values, 0.0),
        sigma=np.where(measured, sigma, np.inf),
        wavelength_nm=np.concatenate([np.full(c.theta_deg.size, c.wavelength_nm) for c in curves]),
        absolute=all(c.sigma is not None for c in curves),
        path=data.path,
        n_i=data.n_i if data.n_i_line is not None else None,
    )


def _from_ellipsometry(data: Ellipsometry) -> _Data:
    curves = data.curves
    given = curves[0].sigma_psi is not None

    def joined(name: str) -> np.ndarray:
        return np.concatenate([getattr(c, name) for c in curves])

    sigma = np.stack([joined("sigma_psi"), joined("sigma_delta")]) if given else None
    values = np.stack([joined("psi_deg"), joined("delta_deg")])
    return _Data(
        kind="ellipsometry",
        polarization="sp",
        theta_deg=joined("theta_deg"),
        values=values,
        sigma=np.ones_like(values) if sigma is None else sigma,
        wavelength_nm=np.concatenate([np.full(c.theta_deg.size, c.wavelength_nm) for c in curves]),
        absolute=given,
        path=data.path,
        n_i=data.n_i if data.n_i_line is not None else None,
    )


def _thinned(data: _Data, fringes: float) -> _Data:
    """Every few wavelengths of the file with all their points: about THINNED_POINTS points,
    and SAMPLES_PER_FRINGE wavelengths for each of ``fringes`` (whole wavelengths, so that
    the copy keeps every angle's dependence on the thickness); the file itself where that
    would drop nothing."""
    used = np.isfinite(data.sigma).reshape(-1, data.theta_deg.size).any(axis=0)
    wavelengths = np.unique(data.wavelength_nm[used])
    per_wavelength = int(used.sum()) / max(wavelengths.size, 1)
    wanted = max(THINNED_POINTS / per_wavelength, SAMPLES_PER_FRINGE * fringes, 1.0)
    step = max(1, wavelengths.size // math.ceil(wanted))
    keep = used & np.isin(data.wavelength_nm, wavelengths[::step])
    if keep.sum() == used.sum():
        return data
    return data._replace(
        theta_deg=data.theta_deg[keep],
        values=data.values[..., keep],
        sigma=data.sigma[..., keep],
        wavelength_nm=data.wavelength_nm[keep],
    )


def _indices(stack: Stack, wavelength_nm: Any) -> np.ndarray:
    """The media's indices (free parameters at their starts): at one wavelength, shape
    ``(media,)``, or at each of an array's, ``(wavelengths, media)``. Compiled once per
    stack description (and shape): a dispersion model evaluated op by op costs a
    compilation per operation."""
    key = repr(stack)
    program = _INDICES.get(key)
    if program is None:
        if len(_INDICES) >= 32:
            _INDICES.pop(next(iter(_INDICES)))
        program = _INDICES[key] = jit(stack.indices)
    with jax.enable_x64(True):
        index: np.ndarray = np.asarray(program(jnp.atleast_1d(jnp.asarray(wavelength_nm))))
    return index if np.ndim(wavelength_nm) else index[0]


_INDICES: dict[str, Any] = {}


def _check(stack: Stack, data: _Data, parameters: int) -> np.ndarray:
    """Refusals that would otherwise give a plausible number: a file's ambient unlike the
    stack's, wavelengths outside a material's table, media the formulas do not hold for,
    too few points for the ``parameters`` fitted. Returns the media's indices at the
    file's shortest wavelength, which the start grid's periods take."""
    stack.check_wavelengths(data.wavelength_nm)
    wavelengths = np.unique(data.wavelength_nm)
    index = _indices(stack, wavelengths)  # (wavelengths, media)
    stack.check_indices(wavelengths, index, data.path)
    ambient = complex(index[np.searchsorted(wavelengths, data.wavelength_nm[0]), 0])
    if data.n_i is not None and not math.isclose(data.n_i, ambient.real, rel_tol=1e-9):
        raise ValueError(
            f"{data.path}: the file's n_i={data.n_i:g} differs from the stack's ambient, "
            f"n = {ambient.real:g}; make them agree"
        )
    points = int(np.isfinite(data.sigma).sum())
    if points <= parameters:
        raise ValueError(
            f"{data.path}: {points} points for {parameters} free parameters; a fit "
            "needs more points than parameters"
        )
    shortest: np.ndarray = index[0]
    return shortest


# --- starts and programs -------------------------------------------------------------------
class _Axis(NamedTuple):
    """A free thickness on the start grid."""

    column: int  # among the model's parameters
    period: float  # of its interference at the shortest wavelength, normal incidence
    values: np.ndarray  # its grid, ascending


def _thickness_axes(stack: Stack, model: Model, data: _Data, index: np.ndarray) -> list[_Axis]:
    """Per free thickness, its column among the model's parameters, period and grid
    (``index``: the media's indices at the shortest wavelength)."""
    w_min = float(np.min(data.wavelength_nm))
    labels = stack.labels
    axes = []
    for col, p in enumerate(model.parameters):
        label, _, key = p.name.rpartition(".")
        if key != "thickness_nm":
            continue
        period = w_min / (2 * max(abs(index[labels.index(label)].real), N_FLOOR))
        start = p.starts[0]
        upper = p.upper if math.isfinite(p.upper) else max(2 * start, start + 2 * period)
        count = min(MAX_GRID, math.ceil((upper - p.lower) / (period * GRID_STEP)) + 1)
        grid = np.unique(np.append(np.linspace(p.lower, upper, count), start))
        axes.append(_Axis(col, period, grid))
    return axes


def _fringes(axes: list[_Axis], data: _Data) -> float:
    """The interference fringes that the thickest films of the grid show across the file's
    wavelengths: ``2 n d (1 / lambda_min - 1 / lambda_max)`` summed over the free thicknesses
    (normal incidence, which has the most)."""
    w = data.wavelength_nm
    span = 1 - float(np.min(w)) / float(np.max(w))
    return sum(float(axis.values[-1]) / axis.period * span for axis in axes)


def _coarsened(axes: list[_Axis]) -> list[np.ndarray]:
    """Each axis's grid as scored: coarsened so that the crossed grids hold at most
    MAX_CANDIDATES points."""
    per_axis = int(MAX_CANDIDATES ** (1 / max(len(axes), 1)))
    return [
        a.values if a.values.size <= per_axis else np.linspace(a.values[0], a.values[-1], per_axis)
        for a in axes
    ]


def _index_axes(model: Model) -> list[tuple[int, np.ndarray]]:
    """Per free real index ``n``, its column and starts: its own and INDEX_STARTS across its
    bounds (geometric), so that both sides of every neighbour's index are tried. A solve
    cannot cross a neighbour's index: there the layer vanishes (index matching) and a thin
    layer's thickness and index trade off, so it stalls on the side it starts."""
    axes = []
    for col, p in enumerate(model.parameters):
        if p.name.rpartition(".")[2] != "n":
            continue
        start = p.starts[0]
        lower = max(p.lower, start / INDEX_SPAN)
        upper = min(p.upper, start * INDEX_SPAN)
        axes.append((col, np.unique(np.append(np.geomspace(lower, upper, INDEX_STARTS), start))))
    return axes


def _grid(
    model: Model, axes: list[_Axis], base: np.ndarray | None = None, indices: bool = True
) -> tuple[np.ndarray, tuple[int, ...]]:
    """Candidates ``(C, parameters)``: the thickness grids crossed (:func:`_coarsened`) and
    crossed with the free indices' starts (:func:`_index_axes`, unless not ``indices``),
    every other parameter at ``base`` (default its start); and the grid's shape."""
    if base is None:
        base = np.array([p.starts[0] for p in model.parameters], float)
    index_axes = _index_axes(model) if indices else []
    columns = [a.column for a in axes] + [col for col, _ in index_axes]
    values = _coarsened(axes) + [v for _, v in index_axes]
    if not columns:
        return base[None, :], (1,)
    mesh = np.meshgrid(*values, indexing="ij")
    candidates = np.repeat(base[None, :], mesh[0].size, axis=0)
    for column, grid in zip(columns, mesh, strict=True):
        candidates[:, column] = grid.reshape(-1)
    return candidates, mesh[0].shape


def _search_gaps(model: Model, axes: list[_Axis]) -> list[str]:
    """Where the start grid may have missed a period: a step wider than half the period
    (a period's basin may hold no grid point), or no upper bound (the grid stops at a
    guess). Either way the fit found the best of what it tried, not of every period."""
    gaps = []
    for axis, grid in zip(axes, _coarsened(axes), strict=True):
        p = model.parameters[axis.column]
        step = float(np.max(np.diff(grid))) if grid.size > 1 else math.inf
        if step > axis.period / 2:
            gaps.append(
                f"{p.name}: the start grid's step ({step:.3g} nm) is wider than half its "
                f"period ({axis.period:.3g} nm), so not every period was tried; narrow its "
                "bounds"
            )
        if not math.isfinite(p.upper):
            gaps.append(
                f"{p.name}: no upper bound, so the start grid stopped at {grid[-1]:.4g} nm; "
                "give it a max"
            )
    return gaps


def _local_minima(sse: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Indices of the grid's local minima (each no worse than its neighbours), best first;
    the best point where none is finite."""
    grid = np.where(np.isfinite(sse), sse, np.inf).reshape(shape)
    lowest = scipy.ndimage.minimum_filter(grid, size=3, mode="nearest")
    minima = np.flatnonzero((grid <= lowest) & np.isfinite(grid))
    if minima.size == 0:
        return np.array([int(np.argmin(grid))])
    return minima[np.argsort(grid.reshape(-1)[minima], kind="stable")]


def _unsettled(setup: Setup, solutions: Solution, absolute: bool) -> bool:
    """Whether the best of the minima solved leaves the search open: another fits within
    AMBIGUOUS_DELTA of it (each period the data allow should be listed), or it misfits (a
    minimum the first starts missed may fit)."""
    best = int(np.argmin(solutions.sse))
    unit = _best([_row(solutions, best)], absolute)[1]
    names = setup.model.names
    ambiguous = bool(_alternatives(names, solutions, solutions.sse, best, unit))
    return ambiguous or _misfits(setup, solutions, absolute)


def _misfits(setup: Setup, solutions: Solution, absolute: bool) -> bool:
    """Whether the best of the minima solved misfits (:func:`_misfit`)."""
    best = int(np.argmin(solutions.sse))
    dof = int(solutions.num_points[best]) - len(setup.model.names)
    p = _p_value(float(solutions.sse[best]), dof, absolute)
    return bool(_misfit(p, float(solutions.runs_z[best]), absolute))


def _misfit(p: float, runs_z: float, absolute: bool) -> str:
    """The evidence that a fit misfits ("" for none): chi2 improbably large (with sigma
    given), or the residuals' signs in improbably long runs (sigma or not). The engine's
    two tests, so that a file misread (Delta off by 180 degrees, psi and Delta swapped)
    never fits "converged" for want of sigma."""
    evidence = []
    if absolute and p < MISFIT_P:
        evidence.append(f"chi2 improbably large (p = {p:.2g})")
    if scipy.special.ndtr(runs_z) < MISFIT_P:
        evidence.append(f"the residuals run in long stretches of one sign (z = {runs_z:.2g})")
    return " and ".join(evidence)


def _p_value(chi2: float, dof: int, absolute: bool) -> float:
    """The probability of a chi2 above ``chi2`` (NaN without absolute sigma)."""
    return float(scipy.special.gammaincc(max(dof, 1) / 2, chi2 / 2)) if absolute else math.nan


def _curve(data: _Data, start: Array) -> Curve:
    """The engine's curve of every point, starting at ``start`` (internal z)."""
    used = np.isfinite(data.sigma)
    return Curve(
        theta_deg=jnp.asarray(data.theta_deg),
        R=jnp.asarray(np.where(used, data.values, 0.0)),
        weight=jnp.asarray(np.where(used, 1 / np.where(used, data.sigma, 1.0), 0.0)),
        n_i=jnp.asarray(1.0),  # the model takes the ambient from the stack
        wavelength_nm=jnp.asarray(data.wavelength_nm),
        absolute=jnp.asarray(data.absolute),
        fixed=jnp.zeros(start.shape[-1]),
        start=start,
        given=jnp.asarray(True),
        damping=jnp.asarray(0.0),  # the solver's own start
        step_cap=jnp.asarray(0.0),
    )


def _predicted(setup: Setup, curve: Curve, values: Array) -> Array:
    """The model at every point of the curve, for physical parameter values ``(P,)``."""
    params = {name: values[i] for i, name in enumerate(setup.model.names)}
    cos = jnp.cos(jnp.deg2rad(curve.theta_deg))
    return _predict(setup, params, curve, cos)  # with the scale and angle offset, if free


@functools.lru_cache(maxsize=32)
def _score_program(setup: Setup) -> Any:
    """``(curve, candidates (C, P)) -> weighted SSE (C,)`` of physical candidates."""

    def one(curve: Curve, values: Array) -> Array:
        r = _predicted(setup, curve, values)
        sse = jnp.sum((setup.model.residual(r, curve.R) * curve.weight) ** 2)
        return jnp.where(jnp.isfinite(sse), sse, jnp.inf)

    return Jitted(jax.vmap(one, in_axes=(None, 0)), SINGLE_OPTIONS)


@functools.lru_cache(maxsize=32)
def _solve_program(setup: Setup) -> Any:
    """The engine's one-curve solve from the curve's start: ``curve -> Solution`` of numpy
    arrays, the solution packed into one array on the device (one transfer, not one a
    field)."""
    layout: Layout = []

    def packed(curve: Curve) -> Array:
        vector, layout[:] = pack_solution(solve_curve(setup, curve), curve.R.dtype)
        return vector

    program = Jitted(packed, SINGLE_OPTIONS)

    def solve(curve: Curve) -> Solution:
        row = np.asarray(program(curve))[None]
        return Solution(*(a[0] for a in unpack_solutions(row, layout)))

    return solve


@functools.lru_cache(maxsize=32)
def _residual_program(setup: Setup) -> Any:
    """``(curve, values (P,)) -> data minus model`` at every point (Delta's wrapped)."""

    def run(curve: Curve, values: Array) -> Array:
        return -setup.model.residual(_predicted(setup, curve, values), curve.R)

    return Jitted(run, SINGLE_OPTIONS)


# --- the result -------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class StackFit:
    """A stack's free parameters fitted to one file.

    Attributes
    ----------
    stack
        The stack fitted (its free parameters at their starts); :meth:`fitted_stack` holds
        the fitted values.
    kind
        ``"reflectance"`` or ``"ellipsometry"``.
    values, stderr
        ``{name: value}`` of every free parameter (1-sigma error bars; inf where the data do
        not determine one).
    covariance, correlation
        Over the free parameters, in the order of ``values``.
    chi2, chi2_dof, p_value, num_points, num_parameters
        Over every point (psi and Delta count apart); ``chi2_dof`` and ``p_value`` NaN
        without absolute sigma, when ``chi2`` is the weighted sum of squares.
    converged, misfit, poorly_determined, ambiguous
        The flags: ``misfit`` when ``p_value < 1e-3`` or the residuals' signs run in
        improbably long stretches (with sigma or without); ``ambiguous`` when another minimum
        (``alternatives``) fits within ``AMBIGUOUS_DELTA``.
    alternatives
        ``[{name: value, ..., "chi2": value}]``: the other minima the data cannot rule out.
    message, reason
        ``"converged"`` or what is wrong, and why.
    starts
        How many grid points were scored, how many of their minima were solved on every
        point, and how many were ruled out by their bound on the thinned copy of the file
        (module docstring).
    theta_deg, wavelength_nm, measured, residual
        Every point's angle and wavelength, the data and data minus fit there (Delta's
        modulo 360 degrees; shape ``(2, points)`` for R_s and R_p, or psi and Delta; NaN
        where a point was dropped).
    """

    stack: Stack
    kind: str
    values: dict[str, float]
    stderr: dict[str, float]
    covariance: np.ndarray
    correlation: np.ndarray
    chi2: float
    chi2_dof: float
    p_value: float
    num_points: int
    num_parameters: int
    converged: bool
    misfit: bool
    poorly_determined: bool
    ambiguous: bool
    alternatives: list[dict[str, float]]
    message: str
    reason: str
    starts: tuple[int, int, int]
    theta_deg: np.ndarray
    wavelength_nm: np.ndarray
    measured: np.ndarray
    residual: np.ndarray

    @property
    def flagged(self) -> bool:
        """Whether the fit is anything but converged and clean."""
        return not self.converged or self.misfit or self.poorly_determined or self.ambiguous

    def fitted_stack(self) -> Stack:
        """The stack with each free parameter starting at its fitted value."""
        return _with_starts(self.stack, self.values)

    def summary(self) -> dict[str, Any]:
        """The fit as JSON-ready values (the CLI's ``--json``)."""
        return {
            "kind": self.kind,
            "parameters": dict(self.values),
            "stderr": {k: _finite(v) for k, v in self.stderr.items()},
            "chi2": _finite(self.chi2),
            "chi2_dof": _finite(self.chi2_dof),
            "p_value": _finite(self.p_value),
            "num_points": self.num_points,
            "num_parameters": self.num_parameters,
            "converged": self.converged,
            "misfit": self.misfit,
            "poorly_determined": self.poorly_determined,
            "ambiguous": self.ambiguous,
            "alternatives": [dict(a) for a in self.alternatives],
            "message": self.message,
            "reason": self.reason,
            "starts_scored": self.starts[0],
            "minima_solved": self.starts[1],
            "minima_ruled_out": self.starts[2],
        }


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _with_starts(stack: Stack, values: Mapping[str, float]) -> Stack:
    """``stack`` with the named free parameters' starts replaced (clipped to their bounds)."""

    def update(label: str, key: str, value: Any) -> Any:
        name = f"{label}.{key}"
        if isinstance(value, StackParameter) and name in values:
            return dataclasses.replace(
                value, start=float(np.clip(values[name], value.min, value.max))
            )
        return value

    def medium(label: str, m: Medium) -> Medium:
        if m.n is not None:
            return dataclasses.replace(m, n=update(label, "n", m.n), k=update(label, "k", m.k))
        if m.dispersion is not None:
            coefficients = {key: update(label, key, v) for key, v in m.coefficients.items()}
            return dataclasses.replace(m, coefficients=coefficients)
        return m

    labels = stack.labels
    layers = [
        dataclasses.replace(
            layer,
            medium=medium(label, Medium.of(layer.medium)),
            thickness_nm=update(label, "thickness_nm", layer.thickness_nm),
        )
        for label, layer in zip(labels[1:-1], stack.layers, strict=True)
    ]
    ambient, substrate = (Medium.of(m) for m in (stack.ambient, stack.substrate))
    return Stack(medium(labels[0], ambient), layers, medium(labels[-1], substrate))


# --- the fit ----------------------------------------------------------------------------------
def fit_stack(
    stack: Stack,
    data: Measurements | Ellipsometry,
    *,
    free_scale: bool = False,
    free_theta_offset: bool = False,
    max_steps: int = 256,
) -> StackFit:
    """Fit the free parameters of ``stack`` (:attr:`Stack.free`) to a file's points.

    Parameters
    ----------
    stack
        The stack, its free parameters marked (start, bounds): ``Stack.from_toml``.
    data
        Reflectance (:func:`fresnel_fit.read_measurements`: ``R``, or ``R_s`` and ``R_p``,
        with a wavelength per curve) or ellipsometry (:func:`fresnel_fit.read_ellipsometry`:
        psi and Delta in degrees).
    free_scale, free_theta_offset
        Also fit ``scale`` (the measured R is ``scale * R``: a detector's normalisation;
        reflectance only, since psi and Delta are ratios in which it cancels) and
        ``theta_offset_deg`` (the stack is evaluated at ``theta_deg + offset``: an angle of
        incidence's calibration), reported like the stack's parameters.
    max_steps
        Solver step limit (a fit that reaches it is reported not converged).

    Returns
    -------
    StackFit
        The best minimum, with the others the data cannot rule out (module docstring).

    Raises
    ------
    ValueError
        One line: no free parameter, no wavelength per curve, wavelengths outside a
        material's table, the file's ``n_i`` unlike the stack's ambient, too few points, an
        incoherent layer in an ellipsometry fit, a free scale of psi and Delta.
    """
    if int(max_steps) < 1:
        raise ValueError(f"max_steps: must be at least 1, got {max_steps}")
    found = _from_ellipsometry(data) if isinstance(data, Ellipsometry) else _from_reflectance(data)
    if free_scale and found.kind == "ellipsometry":
        raise ValueError(
            f"{found.path}: free_scale: psi and Delta are ratios of r_p to r_s, in which a "
            "detector's scale cancels; fit a scale to reflectance, or an angle offset here "
            "(free_theta_offset)"
        )
    model = _model_for(stack_model(stack, found.kind), None, free_scale, free_theta_offset)
    fitted = _fitted(stack, found, model, int(max_steps))
    if isinstance(data, Ellipsometry):
        fitted = _checked_convention(stack, found, model, int(max_steps), fitted, data)
    return fitted


def _fitted(stack: Stack, found: _Data, model: Model, max_steps: int) -> StackFit:
    """The search, the best minimum's bounds checked, and the fit summarised."""
    shortest = _check(stack, found, len(model.names))
    # the stack fit tests its misfits by chi2 and runs (_misfit), without score tests
    setup = _setup(model, model.names, found.polarization, DEFAULT_SOLVER, max_steps, ())
    axes = _thickness_axes(stack, model, found, shortest)
    thinned = _thinned(found, _fringes(axes, found))
    with jax.enable_x64(True):
        cap = jnp.asarray(float(max_steps))
        start = jnp.zeros(len(model.names))
        curve = _curve(found, start)._replace(step_cap=cap)
        rough = curve if thinned is found else _curve(thinned, start)._replace(step_cap=cap)
        solutions, tried, boxed = _search(setup, axes, (curve, rough), found.absolute)
        best = int(np.argmin(solutions.sse))
        residual = np.asarray(_residual_program(setup)(curve, jnp.asarray(solutions.values[best])))
        unit = _best([_row(solutions, best)], found.absolute)[1]
        boxed += _limited_by_bounds(setup, (curve, rough), _row(solutions, best), unit)
    boxed += _search_gaps(model, axes)
    return _summarise(stack, setup, found, solutions, best, residual, tried, boxed)


def _checked_convention(
    stack: Stack, found: _Data, model: Model, max_steps: int, fitted: StackFit, data: Ellipsometry
) -> StackFit:
    """``fitted``, flagged as a misfit where Delta of the other sign fits: a file in the other
    convention, whose own fit would be a plausible number for another sample. Tried where
    the fit misfits, or without sigma (no misfit to tell) where it fits OTHER_SIGN_RATIO
    times better; a Delta the sign does not change (transparent media) fits alike."""
    if found.absolute and not fitted.misfit:
        return fitted
    flipped = found._replace(values=found.values * np.array([[1.0], [-1.0]]))
    other = _fitted(stack, flipped, model, max_steps)
    if found.absolute:
        better = other.converged and not other.misfit
    else:
        better = other.converged and other.chi2 * OTHER_SIGN_RATIO < fitted.chi2
    if not better:
        return fitted
    name = next(c for c in DELTA_CONVENTIONS if c != data.delta_convention)
    words = (
        f"Delta of the other sign fits (chi2 {other.chi2:.4g} against {fitted.chi2:.4g}): the "
        f"file's Delta looks to be in the {name} convention, not the {data.delta_convention} "
        f"it was read in; read it with delta_convention={name!r} (--delta-convention {name})"
    )
    message = "misfit" if fitted.message in ("converged", "poorly determined") else fitted.message
    reason = "; ".join(r for r in (words, fitted.reason) if r)  # the likelier cause first
    return dataclasses.replace(fitted, misfit=True, message=message, reason=reason)


def _search(
    setup: Setup, axes: list[_Axis], curves: tuple[Curve, Curve], absolute: bool
) -> tuple[Solution, tuple[int, int, int], list[str]]:
    """The minima solved, the count of starts scored, minima solved and ruled out, and a
    flag where the search stopped short. First the start grid's best MAX_STARTS minima;
    where the best of them leaves the search open (:func:`_unsettled`), every minimum of the
    grid up to MAX_MINIMA; where the best still misfits, the thickness grid again at its
    other values (an index valley narrower than the grid's few index starts)."""
    curve, rough = curves
    candidates, shape = _grid(setup.model, axes)
    minima = _scored_minima(setup, rough, candidates, shape)
    scored = len(candidates)
    solutions, ruled_out = _solve_minima(
        setup, curve, rough, candidates[minima[:MAX_STARTS]], absolute
    )
    if minima.size > MAX_STARTS and _unsettled(setup, solutions, absolute):
        starts = candidates[minima[:MAX_MINIMA]]
        solutions, ruled_out = _solve_minima(setup, curve, rough, starts, absolute)
    flags = []
    if minima.size > MAX_MINIMA and len(solutions.sse) + ruled_out == MAX_MINIMA:
        flags.append(
            f"the start grid has {minima.size} minima and the {MAX_MINIMA} lowest were solved: "
            "others may fit as well; narrow the bounds"
        )
    if axes and _misfits(setup, solutions, absolute):
        base = solutions.values[int(np.argmin(solutions.sse))]
        again, again_shape = _grid(setup.model, axes, base=base, indices=False)
        more = _scored_minima(setup, rough, again, again_shape)[:MAX_STARTS]
        extra, extra_out = _solve_minima(setup, curve, rough, again[more], absolute)
        solutions = Solution(
            *(np.concatenate([a, b]) for a, b in zip(solutions, extra, strict=True))
        )
        scored, ruled_out = scored + len(again), ruled_out + extra_out
    return solutions, (scored, len(solutions.sse), ruled_out), flags


def _scored_minima(
    setup: Setup, rough: Curve, candidates: np.ndarray, shape: tuple[int, ...]
) -> np.ndarray:
    """The local minima of the candidates' chi-squared on the thinned copy, best first."""
    sse = np.asarray(_score_program(setup)(rough, jnp.asarray(candidates)))
    return _local_minima(sse, shape)


def _row(solutions: Solution, i: int) -> Solution:
    """Minimum ``i`` of stacked solutions."""
    return Solution(*(np.asarray(field)[i] for field in solutions))


def _limited_by_bounds(
    setup: Setup, curves: tuple[Curve, Curve], best: Solution, unit: float
) -> list[str]:
    """The flags of free parameters that only their bounds limit: a bound more than
    FAR_FROM_BOUND error bars from the fit at which, every other parameter held, chi-squared
    is within AMBIGUOUS_DELTA of the best. The curvature's error bar then understates how
    far the parameter may lie (an absorbing layer thicker than light crosses: every
    thickness beyond fits alike). Held at the best, the others make the bound's chi-squared
    at least its profile's, so a flag is never raised by the test itself. ``curves``: every
    point, and the thinned copy, whose chi-squared is a lower bound of every point's and
    rules most bounds out first."""
    values, stderr = np.asarray(best.values, float), np.asarray(best.stderr, float)
    candidates, bounds = [], []
    for j, p in enumerate(setup.model.parameters):
        for bound in (p.lower, p.upper):
            reach = FAR_FROM_BOUND * stderr[j]
            if math.isfinite(bound) and math.isfinite(reach) and abs(bound - values[j]) > reach:
                candidates.append(np.where(np.arange(values.size) == j, bound, values))
                bounds.append((p.name, bound))
    if not candidates:
        return []
    sse = np.full(len(candidates), -np.inf)
    curve, rough = curves
    for data in [rough] if rough is curve else [rough, curve]:  # the thinned copy first
        left = np.flatnonzero(sse - float(best.sse) < AMBIGUOUS_DELTA * unit)
        if left.size == 0:
            break
        found = _score_program(setup)(data, jnp.asarray(np.stack(candidates)[left]))
        sse[left] = np.asarray(found)
    return [
        f"{name} = {bound:g}, its bound, fits within delta chi2 < {AMBIGUOUS_DELTA:g} of the "
        f"best: the data do not limit it on that side, and its error bar understates its reach"
        for (name, bound), chi2 in zip(bounds, sse, strict=True)
        if chi2 - float(best.sse) < AMBIGUOUS_DELTA * unit
    ]


def _solve_minima(
    setup: Setup, curve: Curve, rough: Curve, starts: np.ndarray, absolute: bool
) -> tuple[Solution, int]:
    """The minima of ``starts`` solved on every point (``curve``), but those that their
    bound on the thinned copy (``rough``) rules out (module docstring); and how many were
    ruled out. One after another: a batch of starts would run as many steps as its slowest,
    and one program serves every count of starts."""
    program = _solve_program(setup)

    def solve(data: Curve, z: Array) -> Solution:
        return _ranked(program(data._replace(start=z)))

    zs = list(z_of_params(setup, jnp.asarray(starts)))
    if rough is curve:
        return _stacked([solve(curve, z) for z in zs]), 0
    thinned = [solve(rough, z) for z in zs]
    bounds = [_bound(t) for t in thinned]
    solved: list[Solution] = []
    for i in np.argsort(bounds, kind="stable"):
        if solved and _rules_out(bounds[i], *_best(solved, absolute)):
            break  # and every bound after it, which is no lower
        z = thinned[i].z if np.all(np.isfinite(thinned[i].z)) else zs[i]
        solved.append(solve(curve, jnp.asarray(z)))
    return _stacked(solved), len(starts) - len(solved)


def _ranked(solution: Solution) -> Solution:
    """A solution whose chi-squared ranks last where it is not finite."""
    return solution._replace(sse=np.where(np.isfinite(solution.sse), solution.sse, np.inf))


def _stacked(solutions: list[Solution]) -> Solution:
    return Solution(*(np.stack(parts) for parts in zip(*solutions, strict=True)))


def _bound(thinned: Solution) -> float:
    """The lowest chi-squared that the minimum a thinned solve found can have on every point:
    its chi-squared on the thinned copy where the solve converged on clean data, else none
    (-inf): a solve stopped short of its minimum bounds nothing."""
    sse = float(thinned.sse)
    sound = thinned.code == 0 and thinned.problem == 0 and math.isfinite(sse)
    return sse if sound else -math.inf


def _best(solved: list[Solution], absolute: bool) -> tuple[float, float]:
    """The lowest chi-squared solved and its unit of delta chi-squared (1 with absolute
    sigma, else the residual variance), as :func:`_summarise` takes them."""
    best = min(solved, key=lambda s: float(s.sse))
    sse = float(best.sse)
    dof = int(best.num_points) - len(best.values)
    return sse, 1.0 if absolute else sse / max(dof, 1)


def _rules_out(sse: float, best: float, unit: float) -> bool:
    """Whether a minimum of chi-squared ``sse`` (or at least ``sse``) is neither better than
    the ``best`` nor its alternative: at least AMBIGUOUS_DELTA units worse; a data set fitted
    exactly without sigma (unit 0) admits only minima as exact."""
    if not (math.isfinite(best) and math.isfinite(unit)):
        return False
    excess = sse - best
    return excess >= AMBIGUOUS_DELTA * unit if unit > 0 else excess > 0


def _summarise(
    stack: Stack,
    setup: Setup,
    data: _Data,
    solutions: Solution,
    best: int,
    residual: np.ndarray,
    starts: tuple[int, int, int],
    boxed: list[str],
) -> StackFit:
    names = setup.model.names
    sse = solutions.sse
    points = int(solutions.num_points[best])
    dof = points - len(names)
    unit = _best([_row(solutions, best)], data.absolute)[1]
    alternatives = _alternatives(names, solutions, sse, best, unit)
    converged = bool(solutions.code[best] == 0) and math.isfinite(sse[best])
    vague = int(solutions.vague[best])
    reasons = [words for bit, words in enumerate(VAGUE) if vague >> bit & 1] + boxed
    chi2 = float(sse[best])
    p = _p_value(chi2, dof, data.absolute)
    evidence = _misfit(p, float(solutions.runs_z[best]), data.absolute)
    misfit = bool(evidence)
    message, reason = _words(
        names, solutions.values[best], alternatives, converged, evidence, reasons
    )
    stderr = solutions.stderr[best]
    return StackFit(
        stack=stack,
        kind=data.kind,
        values={n: float(v) for n, v in zip(names, solutions.values[best], strict=True)},
        stderr={n: float(v) for n, v in zip(names, stderr, strict=True)},
        covariance=np.asarray(solutions.covariance[best]),
        correlation=np.asarray(solutions.correlation[best]),
        chi2=chi2,
        chi2_dof=chi2 / max(dof, 1) if data.absolute else math.nan,
        p_value=p,
        num_points=points,
        num_parameters=len(names),
        converged=converged,
        misfit=misfit,
        poorly_determined=vague != 0 or bool(boxed),
        ambiguous=bool(alternatives),
        alternatives=alternatives,
        message=message,
        reason=reason,
        starts=starts,
        theta_deg=data.theta_deg,
        wavelength_nm=data.wavelength_nm,
        measured=np.where(np.isfinite(data.sigma), data.values, np.nan),
        residual=np.where(np.isfinite(data.sigma), residual, np.nan),
    )


def _alternatives(
    names: tuple[str, ...], solutions: Solution, sse: np.ndarray, best: int, unit: float
) -> list[dict[str, float]]:
    """The other minima within AMBIGUOUS_DELTA of the best, each distinct from the best and
    from those kept before it by more than the best's error bar (or a millionth)."""
    values = np.asarray(solutions.values)
    stderr = np.asarray(solutions.stderr[best])
    scale = np.abs(values[best]) + 1.0
    tolerance = np.maximum(np.where(np.isfinite(stderr), stderr, 0.0), 1e-6 * scale)
    kept = [best]
    for g in np.argsort(sse, kind="stable"):
        if g == best or not math.isfinite(sse[g]) or solutions.problem[g] != 0:
            continue
        if _rules_out(float(sse[g]), float(sse[best]), unit):
            break
        if all(np.any(np.abs(values[g] - values[k]) > tolerance) for k in kept):
            kept.append(int(g))
    return [
        {**{n: float(v) for n, v in zip(names, values[g], strict=True)}, "chi2": float(sse[g])}
        for g in kept[1:]
    ]


def _words(
    names: tuple[str, ...],
    best: np.ndarray,
    alternatives: list[dict[str, float]],
    converged: bool,
    misfit: str,
    vague: list[str],
) -> tuple[str, str]:
    """The fit's message and reason (``misfit``: its evidence, "" for none)."""
    reasons = list(vague)
    if alternatives:
        told = []
        for j, name in enumerate(names):
            others = [a[name] for a in alternatives]
            if any(abs(v - best[j]) > 1e-6 * (abs(best[j]) + 1) for v in others):
                told.append(f"{name} = " + " or ".join(f"{v:.6g}" for v in [best[j], *others]))
        reasons.insert(0, f"the data cannot tell apart {', '.join(told)}")
    if misfit:
        reasons.append(
            f"{misfit}: the stack does not describe the data; check its layers, its free "
            "parameters, the file's units and Delta's convention, or sigma"
        )
    if not converged:
        message = "not converged"
    elif alternatives:
        message = "ambiguous"
    elif misfit:
        message = "misfit"
    elif vague:
        message = "poorly determined"
    else:
        message = "converged"
    return message, "; ".join(reasons)
