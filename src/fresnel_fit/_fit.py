"""Least-squares fits of F0, a dielectric index, or a complex index to reflectance curves.

Every fit is one jitted, vmapped optimistix solve over a batch of curves (a single curve is
a batch of one). The solver works on internal parameters that keep the physical ones in
their domain without a boundary to stall at:

* ``F0 = sin(z)**2`` covers ``[0, 1]``, and both ends are reached at finite ``z``;
* ``n = exp(z)`` keeps ``n > 0`` on a scale-free axis;
* ``kappa = k**2 >= 0``, kept by projection (the default solver's ``lower_bound``). The
  reflectance depends on k through ``k**2`` near ``k = 0`` (it is even in k), so in ``k``
  itself, or in ``z`` with ``k = z**2`` or ``|z|``, the minimum of dielectric data at
  ``k = 0`` is degenerate and a solver crawls towards it; in ``kappa`` it is a regular
  point, and a projected step lands on it.

Uncertainties are computed in the physical parameters from the Jacobian at the solution,
``C = s**2 (J^T W J)^-1``: with ``sigma`` given, ``W = 1/sigma**2`` and ``s = 1`` (absolute
errors); without, ``W = 1`` and ``s**2`` is the residual variance ``SSE / (m - p)``.

Starts come from a coarse grid of candidates evaluated in one vectorised pass (the best
sum of squares wins), which keeps realistic curves away from the wrong side of a critical
angle or a local minimum, followed by Levenberg-Marquardt from there.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax import Array

from ._conductor import conductor_sp, conductor_sp_divided, conductor_unpolarized, short_form_sp
from ._dielectric import POLARIZATIONS, dielectric_sp
from ._schlick import best_f0, schlick_weight
from ._solver import (
    SmallLevenbergMarquardt,
    diagonal,
    small_all,
    small_any,
    small_inverse,
    small_max,
)
from ._solver import _State as _SmallState

__all__ = ["FitResult", "fit_f0", "fit_ior", "fit_nk"]

FIT_POLARIZATIONS = (*POLARIZATIONS, "sp")
#: Any optimistix least-squares solver (``optx.AbstractLeastSquaresSolver``).
Solver = Any
#: Condition number of the correlation matrix above which a fit is flagged as poorly
#: determined: its parameters trade off against each other (|correlation| > 0.998 for two).
CONDITION_LIMIT = 1e3
#: How many of a curve's angles are used to score the grid of starting points.
GRID_ANGLES = 8
#: The optimistix outcomes a fit can report, by name; anything else is reported as
#: "unknown solver outcome" (the last entry), never as success.
_RESULT_NAMES = (
    *(
        name
        for name in (
            "successful",
            "max_steps_reached",
            "nonlinear_max_steps_reached",
            "nonlinear_divergence",
            "singular",
            "breakdown",
            "stagnation",
            "conlim",
            "nonfinite_input",
            "nonfinite",
        )
        if hasattr(optx.RESULTS, name)
    ),
    "unknown_solver_outcome",
)


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=[
        "values",
        "stderr",
        "covariance",
        "correlation",
        "rms",
        "chi2_dof",
        "condition",
        "num_points",
        "num_steps",
        "converged",
        "poorly_determined",
        "message",
    ],
    meta_fields=["model", "names"],
)
@dataclasses.dataclass(frozen=True)
class FitResult:
    """Result of a batch of fits (a single curve is a batch of shape ``()``).

    Attributes
    ----------
    model
        ``"schlick"``, ``"dielectric"`` or ``"conductor"``.
    names
        Parameter names, in the order of the last axis of ``values``: ``("f0",)``,
        ``("n",)`` or ``("n", "k")``.
    values, stderr
        Fitted parameters and their standard errors, shape ``batch + (p,)``. For ``k`` the
        error is the rise of k for a one-sigma rise of ``k**2`` (in which the reflectance
        is regular): the usual linear error for absorbing media, ``sqrt(sigma_kappa)`` at
        ``k = 0``. Near 0 the uncertainty of k is one-sided; test ``k = 0`` on ``k**2``.
    covariance, correlation
        Shape ``batch + (p, p)``.
    rms
        Root-mean-square residual (unweighted, in reflectance units).
    chi2_dof
        Chi-squared per degree of freedom when ``sigma`` was given, else NaN.
    condition
        Condition number of the correlation matrix (1 for independent parameters).
    num_points, num_steps
        Points used and solver steps taken.
    converged
        The solver met its tolerances and every output is finite.
    poorly_determined
        The data cannot pin the parameters down (``condition > CONDITION_LIMIT``, an error
        bar larger than its value, or no degrees of freedom left): the values must not be
        read as precise.
    message
        Per curve, what happened, in words: ``"converged"`` or the reason it did not.
    """

    model: str
    names: tuple[str, ...]
    values: np.ndarray
    stderr: np.ndarray
    covariance: np.ndarray
    correlation: np.ndarray
    rms: np.ndarray
    chi2_dof: np.ndarray
    condition: np.ndarray
    num_points: np.ndarray
    num_steps: np.ndarray
    converged: np.ndarray
    poorly_determined: np.ndarray
    message: np.ndarray

    @classmethod
    def _of(cls, **fields: Any) -> FitResult:
        """``FitResult(**fields)`` without the frozen dataclass's per-field
        ``object.__setattr__`` (3 of a warm single fit's microseconds): the same object, as
        there is no ``__post_init__``."""
        result = cls.__new__(cls)
        result.__dict__.update(fields)
        return result

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return tuple(self.rms.shape)

    def __getitem__(self, name: str) -> np.ndarray:
        """Fitted value of the named parameter: ``result["n"]``."""
        return np.asarray(self.values[..., self._index(name)])

    def error(self, name: str) -> np.ndarray:
        """Standard error of the named parameter."""
        return np.asarray(self.stderr[..., self._index(name)])

    def _index(self, name: str) -> int:
        if name not in self.names:
            raise KeyError(f"no parameter {name!r}; this {self.model} fit has {self.names}")
        return self.names.index(name)

    def records(self) -> list[dict[str, Any]]:
        """One flat dict per curve (row-major over the batch), as the CLI prints them."""
        out = []
        for index in np.ndindex(*self.batch_shape):
            row: dict[str, Any] = {"model": self.model}
            for j, name in enumerate(self.names):
                row[name] = float(self.values[index][j])
                row[f"{name}_stderr"] = float(self.stderr[index][j])
            row.update(
                rms=float(self.rms[index]),
                chi2_dof=_none_if_nan(float(self.chi2_dof[index])),
                condition=float(self.condition[index]),
                num_points=int(self.num_points[index]),
                num_steps=int(self.num_steps[index]),
                converged=bool(self.converged[index]),
                poorly_determined=bool(self.poorly_determined[index]),
                message=str(self.message[index]),
            )
            out.append(row)
        return out


def _none_if_nan(x: float) -> float | None:
    return None if np.isnan(x) else x


# --- models and their parametrisations -----------------------------------------------------
@dataclasses.dataclass(frozen=True)
class _Model:
    name: str
    names: tuple[str, ...]
    to_physical: Callable[[Array], Array]
    to_internal: Callable[[Array], Array]
    # reflectance(cos, params, n_i, f90, polarization) -> (2, m) for "sp" else (m,)
    reflectance: Callable[[Array, Array, Array, Array, str], Array]
    grid: np.ndarray  # (candidates, p) starts, relative indices where ``relative``
    # reflectance as a function of the solver's internal parameters
    internal_reflectance: Callable[[Array, Array, Array, Array, str], Array]
    lower_bound: tuple[float, ...] | None = None  # on the internal parameters
    # physical values -> dz/dq, the diagonal Jacobian of the internal parameters z with
    # respect to the covariance parameters q; None where it can vanish (F0 = sin(z)**2 at
    # F0 = 0 or 1), and the covariance is then computed from a fresh Jacobian in q.
    internal_scale: Callable[[Array], Array] | None = None
    # a cheaper reflectance for scoring the grid of starts (None: ``reflectance``)
    coarse_reflectance: Callable[[Array, Array, Array, Array, str], Array] | None = None
    # Whether the parameters are indices. The reflectance depends on them only through the
    # relative index (n + ik) / n_i, so these are fitted as relative indices (with n_i = 1 in
    # the model) and scaled by n_i afterwards: the compiled fit then holds no quantities
    # derived from n_i, each of which is a kernel launched before its loop.
    relative: bool = False


def _pick(r_s: Array, r_p: Array, polarization: str) -> Array:
    if polarization == "sp":  # cos has shape (2, m): row 0 for s, row 1 for p
        return jnp.stack([r_s[0], r_p[1]])
    if polarization == "s":
        return r_s
    if polarization == "p":
        return r_p
    return 0.5 * (r_s + r_p)


def _schlick_reflectance(c: Array, p: Array, n_i: Array, f90: Array, pol: str) -> Array:
    r = p[0] + (f90 - p[0]) * schlick_weight(c)
    return jnp.stack([r, r]) if pol == "sp" else r


def _dielectric_reflectance(c: Array, p: Array, n_i: Array, f90: Array, pol: str) -> Array:
    return _pick(*dielectric_sp(c, p[0], n_i), pol)


def _conductor_model(polarization: str, divided: bool) -> Callable[..., Array]:
    """The exact conductor as a fit evaluates it, for ``polarization`` (see :func:`_pick`).

    Batches use the homogeneous form of :func:`conductor` (one quotient for unpolarised
    data). The one-curve program uses ``divided`` (:func:`conductor_sp_divided`), which in
    that program compiled to kernels 60 us faster a fit (of about 320, on bench_fit's
    curves), while batches took 20 % longer with it (50 against 42 us a curve on 20,000 of
    bench_scale's curves; both measured on the development machine).
    """
    if polarization == "unpolarized" and not divided:
        return conductor_unpolarized
    sp = conductor_sp_divided if divided else conductor_sp
    return lambda *a: _pick(*sp(*a), polarization)


def _conductor_reflectance(divided: bool) -> Callable[..., Array]:
    def reflectance(c: Array, p: Array, n_i: Array, f90: Array, pol: str) -> Array:
        return _conductor_model(pol, divided)(c, p[0], p[1], n_i)

    return reflectance


def _coarse_conductor_reflectance(c: Array, p: Array, n_i: Array, f90: Array, pol: str) -> Array:
    """The conductor for scoring starts: :func:`short_form_sp`, unguarded.

    Its loss of relative accuracy near index matching does not matter for choosing a basin;
    what does is that XLA fuses it into far fewer kernels than the exact form (scoring a
    512-curve chunk's 104 candidates at 8 angles took 3.0 us a curve instead of 6.8). A
    non-finite score is never chosen.
    """
    return _pick(*short_form_sp(c, p[0] / n_i, p[1] / n_i), pol)


#: Below this k the derivative with respect to kappa = k**2 is taken at K_FLOOR (k relative
#: to n_i, as fits see it: see _Model.relative).
K_FLOOR = 1e-8


@functools.partial(jax.custom_jvp, nondiff_argnums=(4, 5))
def _conductor_kappa(
    c: Array, n: Array, kappa: Array, n_i: Array, polarization: str, divided: bool
) -> Array:
    """The reflectance as a function of ``kappa = k**2`` (``k = sqrt(max(kappa, 0))``).

    The reflectance is an even function of k (conjugating the index leaves ``|r|``
    unchanged), hence a smooth function of ``kappa`` with a finite, non-zero derivative at
    ``kappa = 0``, where ``dR/dk`` is zero. Autodiff through ``sqrt`` would give ``inf * 0``
    there, so the derivative is ``(dR/dk) / (2k)`` evaluated at ``max(k, K_FLOOR)``, which
    differs from the exact limit by a relative ``O(K_FLOOR**2)``.
    """
    return _conductor_model(polarization, divided)(c, n, jnp.sqrt(jnp.maximum(kappa, 0)), n_i)


@_conductor_kappa.defjvp
def _conductor_kappa_jvp(
    polarization: str, divided: bool, primals: tuple[Array, ...], tangents: tuple[Array, ...]
) -> tuple[Array, Array]:
    c, n, kappa, n_i = primals
    dc, dn, dkappa, dn_i = tangents
    k = jnp.maximum(jnp.sqrt(jnp.maximum(kappa, 0)), K_FLOOR)
    # One evaluation gives both: below K_FLOOR the value at k = K_FLOOR differs from the
    # one at k by about dR/dkappa * K_FLOOR**2 = 1e-16, below float64's resolution of R.
    primal, tangent = jax.jvp(
        _conductor_model(polarization, divided), (c, n, k, n_i), (dc, dn, dkappa / (2 * k), dn_i)
    )
    return primal, tangent


def _conductor_internal(divided: bool) -> Callable[..., Array]:
    def internal(c: Array, z: Array, n_i: Array, f90: Array, pol: str) -> Array:
        return _conductor_kappa(c, jnp.exp(z[0]), z[1], n_i, pol, divided)

    return internal


def _via_physical(
    reflectance: Callable[..., Array], to_physical: Callable[[Array], Array]
) -> Callable[..., Array]:
    def internal(c: Array, z: Array, n_i: Array, f90: Array, pol: str) -> Array:
        return reflectance(c, to_physical(z), n_i, f90, pol)

    return internal


#: Starts of the Schlick fit (F0) and the dielectric one (n / n_i).
_F0_GRID = np.linspace(0.005, 0.995, 12)[:, None]
_N_GRID = np.geomspace(0.05, 20.0, 24)[:, None]

#: Relative (n, k) / n_i starts of the conductor: the dielectric grid on the boundary k = 0,
#: and a coarser one with k > 0 (numpy constants: nothing to trace or compute per fit).
_NK_GRID = np.concatenate(
    [
        np.stack([np.geomspace(0.05, 20.0, 24), np.zeros(24)], axis=-1),
        np.stack(
            [
                g.ravel()
                for g in np.meshgrid(
                    np.geomspace(0.05, 10.0, 8), np.geomspace(0.03, 12.0, 7), indexing="ij"
                )
            ],
            axis=-1,
        ),
    ]
)

#: The relative index of F0 = 1/2 (a start that fits the harmless curve of bad data).
_N_HALF = (1 + math.sqrt(0.5)) / (1 - math.sqrt(0.5))
_HALF_START = {"dielectric": np.array([_N_HALF]), "conductor": np.array([_N_HALF, 0.0])}


def _f0_physical(z: Array) -> Array:
    return jnp.sin(z) ** 2


#: The relative indices n / n_i of the F0 family (a numpy constant, like _NK_GRID:
#: jnp.geomspace would be computed, powers and all, in every fit).
_F0_FAMILY_N = np.geomspace(0.03, 10.0, 24)


def _f0_family(theta: Array, reflectance: Array, weight: Array) -> Array:
    """Relative starts ``(n, k) / n_i`` that reproduce the reflectance measured closest to
    the normal.

    Taking that reflectance as F0, each relative n has one k with ``f0_from_ior(n, k) =
    F0``: ``k**2 = (F0 (n + 1)**2 - (n - 1)**2) / (1 - F0)`` (0 where negative). Scoring
    these finds the right basin for metals far better than a coarse (n, k) grid of the same
    size. The angle closest to the normal is found from ``theta`` (degrees, in [0, 90] where
    used), not from its cosine, which XLA would compute a second time for the search.
    """
    t = theta.reshape(-1, theta.shape[-1])[0]
    r = reflectance.reshape(-1, reflectance.shape[-1]).mean(axis=0)
    used = weight.reshape(-1, weight.shape[-1])[0] > 0
    f0 = jnp.clip(r[jnp.argmin(jnp.where(used, t, jnp.inf))], 0.0, 0.999)
    n = _F0_FAMILY_N
    k2 = (f0 * (n + 1) ** 2 - (n - 1) ** 2) / (1 - f0)
    return jnp.stack([jnp.broadcast_to(n, k2.shape), jnp.sqrt(jnp.maximum(k2, 0.0))], axis=-1)


MODELS = {
    "schlick": _Model(
        name="schlick",
        names=("f0",),
        to_physical=_f0_physical,
        to_internal=lambda p: jnp.arcsin(jnp.sqrt(jnp.clip(p, 0, 1))),
        reflectance=_schlick_reflectance,
        grid=_F0_GRID,
        internal_reflectance=_via_physical(_schlick_reflectance, _f0_physical),
    ),
    "dielectric": _Model(
        name="dielectric",
        names=("n",),
        to_physical=jnp.exp,
        to_internal=jnp.log,
        reflectance=_dielectric_reflectance,
        grid=_N_GRID,
        internal_reflectance=_via_physical(_dielectric_reflectance, jnp.exp),
        internal_scale=lambda p: 1 / p,  # z = log n
        relative=True,
    ),
    "conductor": _Model(
        name="conductor",
        names=("n", "k"),
        to_physical=lambda z: jnp.stack([jnp.exp(z[0]), jnp.sqrt(jnp.maximum(z[1], 0))]),
        to_internal=lambda p: jnp.stack([jnp.log(p[..., 0]), p[..., 1] ** 2], axis=-1),
        reflectance=_conductor_reflectance(divided=False),
        grid=_NK_GRID,
        internal_reflectance=_conductor_internal(divided=False),
        lower_bound=(-np.inf, 0.0),
        internal_scale=lambda p: jnp.stack([1 / p[0], jnp.ones_like(p[0])]),  # (log n, kappa)
        coarse_reflectance=_coarse_conductor_reflectance,
        relative=True,
    ),
}


#: The models as the one-curve program uses them (see :func:`_conductor_model`).
SINGLE_MODELS = {
    **MODELS,
    "conductor": dataclasses.replace(
        MODELS["conductor"],
        reflectance=_conductor_reflectance(divided=True),
        internal_reflectance=_conductor_internal(divided=True),
    ),
}


# --- the solve, one curve at a time under vmap ----------------------------------------------
#: Per-curve scalars, the second input array of a fit program: the incident index, f90,
#: whether sigma is absolute, whether the curve resumes an earlier round, the damping it
#: ended with, the steps this round may take; then the internal parameters it ended at.
_INPUT_SCALARS = ("n_i", "f90", "absolute", "resuming", "damping", "step_cap")
_IN = {name: i for i, name in enumerate(_INPUT_SCALARS)}


def _solve_one(
    model: _Model,
    polarization: str,
    solver: Solver,
    max_steps: int,
    data: Array,
    scalars: Array,
) -> Array:
    """Fit one curve and summarise it; returns the packed row described by :func:`_layout`.

    ``data`` stacks ``theta_deg``, ``R`` and ``weight = 1/sigma`` (0 drops a point) along
    its first axis. Curves with ``resuming`` set start from the internal parameters and damping
    of an earlier round that hit the step cap; the others from the grid or closed-form start.
    """
    p = len(model.names)
    theta, reflectance, weight = data[0], data[1], data[2]
    n_i, f90, absolute, resuming, resume_damping, step_cap = (
        scalars[_IN[name]] for name in _INPUT_SCALARS
    )
    resume = scalars[len(_INPUT_SCALARS) : len(_INPUT_SCALARS) + p]
    # Data problems mark this curve only (see _PROBLEMS); it is then replaced by a harmless
    # curve, so that it costs one step of the batch, not max_steps.
    used = weight > 0
    finite = jnp.isfinite(theta) & jnp.isfinite(reflectance)
    outside = used & finite & ((theta < 0) | (theta > 90))
    # The three counts in one reduction (each reduction of a short curve is a kernel or two).
    flags = jnp.stack([used & ~finite, outside, used]).astype(jnp.int32)
    counts = jnp.sum(flags.reshape(3, -1), axis=1)
    problem = jnp.where(
        counts[0] > 0, 1, jnp.where(counts[1] > 0, 2, jnp.where(counts[2] < p, 3, 0))
    )
    bad = problem > 0
    cos = jnp.where(bad | ~used, 1.0, jnp.cos(jnp.deg2rad(jnp.where(used, theta, 0.0))))
    reflectance = jnp.where(bad, 0.5, jnp.where(used, reflectance, 0.0))
    weight = jnp.where(bad, 1.0, weight)
    m = jnp.where(bad, weight.size, counts[2])  # the points fitted

    # Indices are fitted relative to n_i (see _Model.relative): the model sees n_i = 1.
    n_model = jnp.ones((), scalars.dtype) if model.relative else n_i

    def internal_residuals(z: Array, _: Any) -> Array:
        model_r = model.internal_reflectance(cos, z, n_model, f90, polarization)
        return (model_r - reflectance) * weight

    if model.name == "schlick":  # Schlick is linear in F0: start at the weighted LSQ optimum
        start = best_f0(cos, reflectance, f90=f90, weight=weight, axis=None)[None]
    else:
        # Score the grid of starts on at most GRID_ANGLES of the angles: enough to find the
        # basin, at a fraction of the cost of the full curve.
        stride = max(1, -(-cos.shape[-1] // GRID_ANGLES))
        # Taken by a gather, not a strided slice: XLA counts a gather as expensive and
        # computes it once, where it would fuse the slice (and the cosines and selects it
        # reads) into the scoring kernel and recompute them for each candidate. One gather
        # of the input, which does not wait for the checks above: the fewer kernels become
        # ready together, the less XLA:CPU hands to other threads (see _State in _solver).
        # Bad data are scored as they are: their start is replaced below.
        sub = (slice(None), Ellipsis, np.arange(0, cos.shape[-1], stride))

        # Scored in float32: choosing a basin needs no more, and the grid is most of the
        # fixed cost of a fit.
        low = jnp.float32
        theta_low, r_low, w_low = data.astype(low)[sub]
        ok = (w_low > 0) & jnp.isfinite(theta_low) & jnp.isfinite(r_low)
        c_low = jnp.where(ok, jnp.cos(jnp.deg2rad(jnp.where(ok, theta_low, 0))), 1)
        r_low, w_low = jnp.where(ok, r_low, 0), jnp.where(ok, w_low, 0)
        scalars_low = (n_model.astype(low), f90.astype(low))

        candidates = jnp.asarray(model.grid)
        if model.name == "conductor":
            family = _f0_family(theta, jnp.where(used, data[1], 0.0), data[2])
            candidates = jnp.concatenate([candidates, family])
        # Every candidate at every angle in one (angle, candidate) array, the candidates on
        # the minor axis, summed over the angles: XLA then vectorises across candidates.
        # (Summing over a minor axis of 8 angles, candidate by candidate, ran 2.2x slower.)
        q = candidates.T.astype(low)[:, None, :]
        coarse = model.coarse_reflectance or model.reflectance
        model_r = coarse(c_low[..., None], q, *scalars_low, polarization)
        misfit = ((model_r - r_low[..., None]) * w_low[..., None]) ** 2
        sse = jnp.sum(misfit.reshape(-1, misfit.shape[-1]), axis=0)
        start = candidates[jnp.argmin(jnp.where(jnp.isfinite(sse), sse, jnp.inf))]
        # The harmless curve of bad data (R = 1/2 at normal incidence) is fitted exactly
        # by the index of F0 = 1/2: it stops at its first step.
        start = jnp.where(bad, jnp.asarray(_HALF_START[model.name], start.dtype), start)

    resuming = resuming > 0
    options = {"damping": jnp.where(resuming, resume_damping, 0.0), "step_cap": step_cap}
    if model.lower_bound is not None:
        options["lower_bound"] = jnp.asarray(model.lower_bound, dtype=cos.dtype)
    sol: Any = optx.least_squares(
        internal_residuals,
        solver,
        jnp.where(resuming, resume, model.to_internal(start)),
        options=options,
        # With deferred_start, optimistix counts the evaluation of the start as a step.
        max_steps=max_steps + 1 if getattr(solver, "deferred_start", False) else max_steps,
        throw=False,
    )
    z = sol.value
    damping = jnp.asarray(getattr(sol.state, "damping", 0.0), dtype=cos.dtype)
    code = jnp.asarray(len(_RESULT_NAMES) - 1)  # "unknown" unless one of ours
    for i, name in enumerate(_RESULT_NAMES[:-1]):
        code = jnp.where(sol.result == getattr(optx.RESULTS, name), i, code)
    values = model.to_physical(z)
    # The covariance is computed in the parameters the residuals are regular in: the
    # physical ones, but kappa = k**2 instead of k (see _kappa_to_k).
    state = sol.state
    if isinstance(state, _SmallState) and model.internal_scale is not None:
        # The default solver ends holding the weighted residuals and J^T J at its answer,
        # in internal parameters z; with q(z) diagonal, J_q = J_z diag(dz/dq).
        scale = model.internal_scale(values)
        normal = state.jtj * scale[:, None] * scale[None, :]
        weighted = state.residual.reshape(reflectance.shape)
        sse = 2 * state.loss  # the solver's loss is sum(weighted**2) / 2
    else:
        q = jnp.stack([values[0], z[1]]) if model.name == "conductor" else values

        def q_residuals(q: Array) -> Array:
            internal = (
                jnp.stack([jnp.log(q[0]), q[1]])
                if model.name == "conductor"
                else (model.to_internal(q))
            )
            return internal_residuals(internal, None)

        jac = jax.jacfwd(q_residuals)(q).reshape(-1, p)
        normal = jac.T @ jac
        weighted = internal_residuals(z, None)
        sse = jnp.sum(weighted**2)
    diff = jnp.where(weight > 0, weighted / jnp.where(weight > 0, weight, 1.0), 0.0)
    dof = m - p
    # A parameter with no first-order effect on the residuals is undetermined: its variance
    # is infinite, and the others come from the problem without it.
    diag = diagonal(normal)
    free = diag > 1e-20 * small_max(diag)
    both = free[:, None] & free[None, :]
    reduced = jnp.where(both, normal, np.eye(p))  # numpy constants: jnp.eye is computed
    inverse = jnp.where(both, small_inverse(reduced), 0.0)
    inverse = inverse + jnp.diag(jnp.where(free, 0.0, jnp.inf))
    summary = _summary(model, values, inverse, sse, dof, absolute > 0)
    if model.relative:  # back from relative indices: n = n_i n_rel, k = n_i k_rel
        summary["values"] = summary["values"] * n_i
        summary["stderr"] = summary["stderr"] * n_i
        summary["covariance"] = summary["covariance"] * (n_i * n_i)
    summary.update(
        rms=jnp.sqrt(jnp.sum(diff**2) / jnp.maximum(m, 1)),
        num_points=m,
        num_steps=state.steps if isinstance(state, _SmallState) else sol.stats["num_steps"],
        code=code,
        problem=problem,
        converged=(code == 0) & small_all(jnp.isfinite(values)),
        internal=z,
        damping=damping,
    )
    # One packed row per curve: a single device-to-host transfer (see _unpack).
    return jnp.concatenate([jnp.ravel(summary[name]).astype(cos.dtype) for name, _ in _layout(p)])


def _summary(
    model: _Model, values: Array, inverse: Array, sse: Array, dof: Array, absolute: Array
) -> dict[str, Array]:
    """Covariance, error bars and diagnostics of one fit from ``(J^T J)^-1``.

    ``inverse`` is in the covariance parameters (``kappa = k**2`` for the conductor) with
    ``inf`` on the diagonal of an undetermined parameter. With ``absolute`` sigma the
    covariance is ``inverse``; otherwise it is scaled by the residual variance.
    """
    p = len(model.names)
    residual_variance = jnp.where(dof > 0, sse / jnp.maximum(dof, 1), jnp.nan)
    covariance = inverse * jnp.where(absolute, 1.0, residual_variance)
    # inf * 0 (an undetermined parameter of exact data) is still an infinite variance.
    covariance = jnp.where(jnp.isinf(inverse), jnp.inf, covariance)
    if model.name == "conductor":
        covariance = _kappa_to_k(values[1], covariance)
    variance = diagonal(covariance)
    # A parameter the data do not determine to first order gets an infinite error bar
    # (never a zero one); so does every parameter of a fit whose J^T J is singular (NaN).
    singular = small_any(jnp.isnan(covariance))
    stderr = jnp.where(singular | ~(variance >= 0), jnp.inf, jnp.sqrt(jnp.abs(variance)))
    correlation = covariance / (stderr[:, None] * stderr[None, :])
    # A parameter with a zero error bar (data the model fits exactly, sigma not given) is
    # exactly determined: correlation 1 with itself, 0 with the others, not 0 / 0.
    exact = (stderr == 0)[:, None] | (stderr == 0)[None, :]
    correlation = jnp.where(exact, np.eye(p), correlation)
    condition = _condition(jnp.where(jnp.isfinite(correlation), correlation, 0.0))
    condition = jnp.where(jnp.isfinite(condition), condition, jnp.inf)
    # Poorly determined: parameters that trade off, or one whose error bar exceeds its value
    # (a parameter sitting exactly on its bound, k = 0, is an answer, not a failure).
    vague = small_any((stderr > jnp.abs(values)) & (values != 0))
    poorly = (condition > CONDITION_LIMIT) | (dof <= 0) | small_any(jnp.isinf(stderr)) | vague
    return {
        "values": values,
        "stderr": stderr,
        "covariance": covariance,
        "correlation": correlation,
        "chi2_dof": jnp.where(absolute & (dof > 0), sse / jnp.maximum(dof, 1), jnp.nan),
        "condition": condition,
        "poorly_determined": poorly,
    }


def _kappa_to_k(k: Array, covariance: Array) -> Array:
    """Map a covariance in ``(n, kappa = k**2)`` to one in ``(n, k)``.

    The standard error of k is the change of k for a one-sigma rise of kappa,
    ``sqrt(k**2 + sigma_kappa) - k = sigma_kappa / (sqrt(k**2 + sigma_kappa) + k)``: the
    delta-method ``sigma_kappa / (2k)`` for well absorbing media, and ``sqrt(sigma_kappa)``
    at ``k = 0``, where the delta method (and any error bar linear in k) would give
    infinity or zero. Correlations are unchanged.
    """
    var_kappa = covariance[1, 1]
    sigma_kappa = jnp.sqrt(var_kappa)
    positive = sigma_kappa > 0
    factor = jnp.where(positive, 1 / (jnp.sqrt(k * k + jnp.where(positive, sigma_kappa, 1)) + k), 0)
    factor = jnp.where(jnp.isinf(var_kappa), 1.0, factor)  # undetermined stays infinite
    scale = jnp.stack([jnp.ones_like(factor), factor])
    return covariance * scale[:, None] * scale[None, :]


def _condition(a: Array) -> Array:
    """2-norm condition number of a small symmetric matrix (inf when singular)."""
    p = a.shape[0]
    if p == 1:
        return jnp.where(a[0, 0] != 0, 1.0, jnp.inf)
    if p == 2:  # eigenvalues mid +- radius
        mid = 0.5 * (a[0, 0] + a[1, 1])
        radius = jnp.hypot(0.5 * (a[0, 0] - a[1, 1]), a[0, 1])
        big, small = jnp.abs(mid) + radius, jnp.abs(jnp.abs(mid) - radius)
        return jnp.where(small > 0, big / jnp.where(small > 0, small, 1), jnp.inf)
    general: Array = jnp.linalg.cond(a)
    return general


def _layout(p: int) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """Fields of a packed row, in order, with their per-curve shapes."""
    return (
        ("values", (p,)),
        ("stderr", (p,)),
        ("covariance", (p, p)),
        ("correlation", (p, p)),
        ("rms", ()),
        ("chi2_dof", ()),
        ("condition", ()),
        ("num_points", ()),
        ("num_steps", ()),
        ("code", ()),
        ("problem", ()),
        ("converged", ()),
        ("poorly_determined", ()),
        ("internal", (p,)),
        ("damping", ()),
    )


_INT_FIELDS = ("num_points", "num_steps", "code", "problem")
_BOOL_FIELDS = ("converged", "poorly_determined")


@functools.cache
def _columns(p: int) -> dict[str, tuple[int, int, tuple[int, ...]]]:
    """Per field of a packed row: its first column, one past its last, and its shape."""
    columns, offset = {}, 0
    for name, shape in _layout(p):
        size = math.prod(shape)
        columns[name] = (offset, offset + size, shape)
        offset += size
    return columns


@functools.cache
def _unpacking(p: int) -> tuple[tuple[tuple[str, slice, tuple[int, ...]], ...], slice, slice]:
    """:func:`_columns` as :func:`_unpack` reads it: (name, columns, shape) of the float
    fields, then the columns of the integer and of the boolean fields, each a run.

    Precomputed because a warm fit of one curve is short enough for building these slices
    at every call to show."""
    columns = _columns(p)

    def run(names: tuple[str, ...]) -> slice:
        starts = [columns[name][0] for name in names]
        if starts != list(range(starts[0], starts[0] + len(names))):
            raise RuntimeError(f"_layout: {names} must be adjacent scalars, in this order")
        return slice(starts[0], starts[0] + len(names))

    floats = tuple(
        (name, slice(start, stop), shape)
        for name, (start, stop, shape) in columns.items()
        if name not in _INT_FIELDS + _BOOL_FIELDS
    )
    return floats, run(_INT_FIELDS), run(_BOOL_FIELDS)


@functools.cache
def _row_unpacking(p: int) -> tuple[tuple[str, Any, tuple[int, ...] | None], ...]:
    """:func:`_unpacking` for a single row: per float field its index into the row and the
    shape to give it (None where the index gives it already): a slice for a vector, and an
    ``(i, ...)`` index for a scalar, a 0-d view in one step (a slice and a reshape took four
    times as long, and a warm fit of one curve unpacks 15 fields)."""
    floats, _, _ = _unpacking(p)
    plan: list[tuple[str, Any, tuple[int, ...] | None]] = []
    for name, columns, shape in floats:
        if shape == ():
            plan.append((name, (columns.start, Ellipsis), None))
        else:
            plan.append((name, columns, None if len(shape) == 1 else shape))
    return tuple(plan)


def _unpack(packed: np.ndarray, p: int) -> dict[str, np.ndarray]:
    """Split packed rows, shape ``batch + (row,)``, into named fields."""
    batch = packed.shape[:-1]
    floats, ints, bools = _unpacking(p)
    if batch == ():  # one row (see _row_unpacking)
        out = {
            name: packed[index] if shape is None else packed[index].reshape(shape)
            for name, index, shape in _row_unpacking(p)
        }
        whole, flags = packed[ints].astype(np.int64), packed[bools].astype(bool)  # 0 or 1
        out.update({name: whole[i, ...] for i, name in enumerate(_INT_FIELDS)})
        out.update({name: flags[i, ...] for i, name in enumerate(_BOOL_FIELDS)})
        return out
    out = {name: packed[..., columns].reshape(batch + shape) for name, columns, shape in floats}
    whole = packed[..., ints].astype(np.int64)  # one conversion for all, then views
    flags = packed[..., bools].astype(bool)  # 0 or 1
    out.update({name: whole[..., i] for i, name in enumerate(_INT_FIELDS)})
    out.update({name: flags[..., i] for i, name in enumerate(_BOOL_FIELDS)})
    return out


def _solve_batch_impl(
    model_name: str, polarization: str, solver: Solver, max_steps: int, data: Array, scalars: Array
) -> Array:
    one = functools.partial(_solve_one, MODELS[model_name], polarization, solver, max_steps)
    return jax.vmap(one)(data, scalars)


def _solve_single_impl(
    model_name: str, polarization: str, solver: Solver, max_steps: int, data: Array, scalars: Array
) -> Array:
    return _solve_one(SINGLE_MODELS[model_name], polarization, solver, max_steps, data, scalars)


def _compiler_options(single: bool) -> dict[str, Any]:
    """XLA options for the fit programs (``single``: the one-curve program).

    On CPU the classic elemental emitter compiles a fit (a while loop of many small fused
    kernels) in about half the time of the MLIR fusion emitters, and runs it as fast. The
    one-curve program is optimised by LLVM at level 2 of 3 (level 3 compiles longer and
    runs no faster, level 1 compiles 0.1 s faster and runs 30 us slower) and generated in
    two parallel modules instead of XLA's default split, which at this size costs more in
    overhead than it gains: together as fast to compile as level 1 with the default split.
    Batches keep XLA's defaults otherwise (measured on the development machine when these
    were chosen; ``test_fit.py`` checks that the fits do not change). An XLA that does not
    know an option refuses it at the first compile, and :class:`_Program` then keeps XLA's
    defaults.
    """
    if jax.default_backend() != "cpu":
        return {}
    options: dict[str, Any] = {"xla_cpu_use_fusion_emitters": False}
    if single:
        options["xla_backend_optimization_level"] = 2
        options["xla_cpu_parallel_codegen_split_count"] = 2
    return options


class _Program:
    """A jitted fit program compiled with :func:`_compiler_options`, or with XLA's
    defaults where this XLA refuses them (checked once, at the first call)."""

    def __init__(self, fn: Callable[[Array, Array], Array], options: dict[str, Any]) -> None:
        self._fn = fn
        self._jitted = jax.jit(fn, compiler_options=options)
        self._checked = not options

    def __call__(self, data: Any, scalars: Any) -> Array:
        if self._checked:
            return self._jitted(data, scalars)  # type: ignore[no-any-return]
        try:
            out = self._jitted(data, scalars)
        except Exception as error:  # XlaRuntimeError: "No such compile option: ..."
            if "compile option" not in str(error):
                raise
            self._jitted = jax.jit(self._fn)
            out = self._jitted(data, scalars)
        self._checked = True
        return out  # type: ignore[no-any-return]


#: Compiled fit programs by (single, model, polarization, id(solver), max_steps), each with
#: the solver it was built for (held, so that its id cannot be reused while cached).
_PROGRAMS: dict[tuple[Any, ...], tuple[Solver, _Program]] = {}
_MAX_PROGRAMS = 64


def _program(
    single: bool, model_name: str, polarization: str, solver: Solver, max_steps: int
) -> _Program:
    """The jitted fit of ``(data, scalars)`` for one curve (``single``) or a vmapped chunk.

    The static configuration is bound into the function rather than passed as static
    arguments, so that a warm call hashes only its two arrays (hashing an optimistix solver
    on every call costs more than a small fit).
    """
    key = (single, model_name, polarization, id(solver), max_steps)
    cached = _PROGRAMS.get(key)
    if cached is not None and cached[0] is solver:
        return cached[1]
    if len(_PROGRAMS) >= _MAX_PROGRAMS:
        _PROGRAMS.pop(next(iter(_PROGRAMS)))
    impl = _solve_single_impl if single else _solve_batch_impl
    bound = functools.partial(impl, model_name, polarization, solver, max_steps)
    program = _Program(bound, _compiler_options(single))
    _PROGRAMS[key] = (solver, program)
    return program


def _solve_batch(
    model_name: str, polarization: str, solver: Solver, max_steps: int, data: Any, scalars: Any
) -> Array:
    """Fit a chunk of curves: ``data`` (chunk, 3, ...), ``scalars`` (chunk, 6 + p)."""
    return _program(False, model_name, polarization, solver, max_steps)(data, scalars)


def _take(array: np.ndarray, index: Any) -> np.ndarray:
    part: np.ndarray = array[index]
    return part


def _solve_sharded(
    static: tuple[str, str, Solver, int], arrays: tuple[np.ndarray, ...]
) -> np.ndarray:
    """``_solve_batch`` over the devices of the batch mesh, one shard per device.

    The chunk is laid out with :func:`batch_sharding`; each device runs the single-device
    executable on its own shard (dispatched asynchronously, so the devices work at once),
    with its own solver loop: results are bit-for-bit those of one device, and no device
    waits for the slowest curve of another. Under ``jax.distributed`` each process solves
    the shards it holds and the rows are gathered from every process.
    """
    sharding = batch_sharding(arrays[0].shape[0])
    if sharding is None:
        return np.asarray(_solve_batch(*static, *arrays))
    inputs = [
        jax.make_array_from_callback(a.shape, sharding, functools.partial(_take, a)) for a in arrays
    ]
    pieces = [
        _solve_batch(*static, *(shard.data for shard in shards))
        for shards in zip(*(x.addressable_shards for x in inputs), strict=True)
    ]
    rows = pieces[0].shape[-1]
    whole = jax.make_array_from_single_device_arrays((arrays[0].shape[0], rows), sharding, pieces)
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return np.asarray(multihost_utils.process_allgather(whole, tiled=True))
    return np.asarray(whole)


#: Large batches are solved in chunks of this many curves: one compiled shape for any batch
#: size, bounded memory, and arrays that stay in cache.
CHUNK = 512
#: Steps of the first round, for batches of more than one chunk. Under vmap a chunk runs
#: until its slowest member stops, so curves still going after ROUND_STEPS steps are set
#: aside and resumed together in later rounds, of twice as many steps each time.
ROUND_STEPS = 5
#: Chunk size for the curves that need more than ROUND_STEPS steps.
RESUME_CHUNK = 64
_MAX_STEPS_CODES = (
    _RESULT_NAMES.index("max_steps_reached"),
    _RESULT_NAMES.index("nonlinear_max_steps_reached"),
)


@functools.cache
def batch_sharding(size: int) -> jax.sharding.NamedSharding | None:
    """How a chunk of ``size`` curves is laid out over the available JAX devices.

    With more than one device (several GPUs, or ``--xla_force_host_platform_device_count``
    on CPU, or every device of a ``jax.distributed`` job) the batch axis is split over a
    one-dimensional mesh named ``"batch"``; each curve's fit is independent, so the results
    are those of one device. None (no sharding) with a single device.
    """
    devices = jax.devices()
    if len(devices) < 2 or size % len(devices):
        return None
    mesh = jax.sharding.Mesh(np.array(devices), ("batch",))
    spec = jax.sharding.PartitionSpec("batch")  # type: ignore[no-untyped-call]
    return jax.sharding.NamedSharding(mesh, spec)


def _trade_off(correlation: np.ndarray) -> np.ndarray:
    """|correlation| of the first two parameters (0 for one, 1 where undefined)."""
    if correlation.shape[-1] < 2:
        return np.zeros(correlation.shape[:-2])
    r = np.abs(correlation[..., 0, 1])
    return np.where(np.isfinite(r), r, 1.0)


def _solve_chunked(
    model_name: str,
    polarization: str,
    solver: Solver,
    max_steps: int,
    data: np.ndarray,
    scalars: np.ndarray,
) -> np.ndarray:
    """Solve ``flat`` curves in chunks and rounds; returns the packed rows, shape (flat, -)."""
    flat = data.shape[0]
    p = len(MODELS[model_name].names)
    if flat == 1:  # a batch of one curve: the program of batch shape () (see _fit)
        single = _program(True, model_name, polarization, solver, max_steps)
        return np.asarray(single(data[0], scalars[0]))[None]
    size = min(flat, CHUNK)
    devices = jax.device_count()
    size = -(-size // devices) * devices  # whole curves per device (padding repeats members)
    scalars = scalars.copy()  # resumed curves get their restart state written in
    taken = np.zeros(flat, dtype=np.int64)
    result = np.empty((0, 0))
    columns = _columns(p)
    steps_at, code_at = columns["num_steps"][0], columns["code"][0]
    internal_at, damping_at = columns["internal"][0], columns["damping"][0]
    resume_at = len(_INPUT_SCALARS)  # where a curve's internal parameters to resume go
    static = (model_name, polarization, solver, max_steps)

    def run(queue: np.ndarray, size: int, cap: int) -> np.ndarray:
        """Solve ``queue`` in chunks of ``size`` for at most ``cap`` more steps; returns the
        curves that stopped at the cap with steps left, to resume."""
        nonlocal result
        again_all = []
        scalars[queue, _IN["step_cap"]] = cap
        for start in range(0, queue.size, size):
            batch = queue[start : start + size]
            index = np.resize(batch, size)  # pad a short last chunk by repeating members
            packed = np.array(_solve_sharded(static, (data[index], scalars[index])))
            packed = packed[: batch.size]
            if result.size == 0:
                result = np.empty((flat, packed.shape[1]))
            taken[batch] += packed[:, steps_at].astype(np.int64)
            code = packed[:, code_at].astype(np.int64)
            capped = np.isin(code, _MAX_STEPS_CODES) & (taken[batch] < max_steps)
            packed[:, steps_at] = taken[batch]
            result[batch] = packed
            again = batch[capped]
            scalars[again, resume_at : resume_at + p] = packed[
                capped, internal_at : internal_at + p
            ]
            scalars[again, _IN["damping"]] = packed[capped, damping_at]
            scalars[again, _IN["resuming"]] = 1.0
            again_all.append(again)
        return np.concatenate(again_all)

    if flat <= CHUNK:
        run(np.arange(flat), size, max_steps)
        return result
    # Under vmap a chunk runs until its slowest member stops, so every curve first gets
    # ROUND_STEPS steps in a full chunk; the few that need more (poorly conditioned data
    # crawl along a valley) go on in rounds of small chunks with twice the steps each time,
    # so that a chunk is never held for long by one curve while the others wait.
    queue, done_steps, cap = np.arange(flat), 0, ROUND_STEPS
    while queue.size and done_steps < max_steps:
        cap = min(cap, max_steps - done_steps)
        queue = run(queue, size, cap)
        done_steps += cap
        # Group like with like: curves whose parameters trade off (they crawl) apart from
        # those a few steps from done, so that a chunk's loop ends with its own members.
        order = np.argsort(_trade_off(_unpack(result[queue], p)["correlation"]), kind="stable")
        queue = queue[order]
        size = -(-RESUME_CHUNK // devices) * devices  # one compiled shape for every round
        cap *= 2
    return result


_DEFAULT_SOLVER = SmallLevenbergMarquardt(rtol=1e-10, atol=1e-10, deferred_start=True)


def _fit(
    model_name: str,
    theta_deg: Any,
    reflectance: Any,
    *,
    sigma: Any,
    n_i: Any,
    f90: Any,
    polarization: str,
    solver: Solver | None,
    max_steps: int,
    absolute_sigma: Any = None,
) -> FitResult:
    if polarization not in FIT_POLARIZATIONS:
        raise ValueError(
            f"polarization must be one of {', '.join(map(repr, FIT_POLARIZATIONS))}, "
            f"got {polarization!r}"
        )
    model = MODELS[model_name]
    p = len(model.names)
    theta = np.asarray(theta_deg, dtype=np.float64)
    r = np.asarray(reflectance, dtype=np.float64)
    curve_ndim = 2 if polarization == "sp" else 1
    if theta.ndim < 1:
        raise ValueError("theta_deg: expected at least one angle")
    if polarization == "sp":
        if r.ndim < 2 or r.shape[-2] != 2:
            raise ValueError(
                "R: for polarization='sp' give shape (..., 2, angles) with R[..., 0, :] = R_s "
                f"and R[..., 1, :] = R_p, got shape {r.shape}"
            )
        theta = theta[..., None, :]
    curve_shape = r.shape[r.ndim - curve_ndim :]
    try:
        batch = r.shape[: r.ndim - curve_ndim]
        if batch != theta.shape[:-1]:
            batch = np.broadcast_shapes(batch, theta.shape[:-1])
        # Everything a curve needs goes into two arrays (one transfer each): data holds
        # theta_deg, R and 1/sigma; scalars the per-curve numbers of _INPUT_SCALARS.
        data = np.empty((*batch, 3, *curve_shape))
        batched = batch != ()
        data[_part(0, curve_ndim, batched)] = theta
        data[_part(1, curve_ndim, batched)] = r
    except ValueError:
        raise ValueError(
            f"theta_deg (shape {np.shape(theta_deg)}) and R (shape {r.shape}) do not match"
        ) from None
    if sigma is None:
        data[_part(2, curve_ndim, batched)] = 1.0
    else:
        s = _float_or_array(sigma)
        if not _all(s > 0):
            raise ValueError("sigma: every value must be > 0 (inf drops a point)")
        _fill(data, _part(2, curve_ndim, batched), 1 / s, "sigma")
    absolute = (sigma is not None) if absolute_sigma is None else np.asarray(absolute_sigma, bool)
    scalars = _scalars(batch, p, n_i, f90, absolute, max_steps)
    solver = solver if solver is not None else _DEFAULT_SOLVER
    with jax.enable_x64(True):  # numpy float64 inputs stay float64 inside
        if batch == ():  # one curve: no vmap, no chunking (a smaller program, compiled faster)
            program = _program(True, model_name, polarization, solver, int(max_steps))
            packed = np.asarray(program(data, scalars))
        else:
            flat = math.prod(batch)
            packed = _solve_chunked(
                model_name,
                polarization,
                solver,
                int(max_steps),
                data.reshape(flat, 3, *curve_shape),
                scalars.reshape(flat, -1),
            ).reshape((*batch, -1))
    out = _unpack(packed, p)
    if batch == () and out["problem"] != 0:
        raise ValueError(f"cannot fit: {_problems(out['problem'], p)}")
    return _summarise(model, out)


def _all(mask: Any) -> bool:
    """``mask.all()``, without numpy's reduction machinery for a single value (a warm fit of
    one curve spends more time in such checks than some of its kernels take)."""
    if type(mask) is bool:
        return mask
    return bool(mask) if getattr(mask, "ndim", 0) == 0 else bool(mask.all())


def _float_or_array(x: Any) -> float | np.ndarray:
    """``x`` as a Python float if it is a (Python or numpy) scalar number, else as a float64
    array: a scalar is checked and packed without numpy's array machinery (see _all)."""
    if isinstance(x, (float, int, np.floating, np.integer)):
        return float(x)
    return np.asarray(x, dtype=np.float64)


def _scalars(
    batch: tuple[int, ...], p: int, n_i: Any, f90: Any, absolute: Any, max_steps: int
) -> np.ndarray:
    """The per-curve scalars of a fit program (see _INPUT_SCALARS), shape ``batch + (6 + p,)``,
    after checking ``n_i`` and ``f90``."""
    n_i_, f90_ = _float_or_array(n_i), _float_or_array(f90)
    if not _all(n_i_ > 0):
        raise ValueError("n_i: the incident index must be > 0")
    if not _all((f90_ >= 0) & (f90_ <= 1)):
        raise ValueError("f90: must lie in [0, 1]")
    if batch == () and type(n_i_) is float and type(f90_) is float and type(absolute) is bool:
        return np.array([n_i_, f90_, absolute, 0.0, 0.0, max_steps] + [0.0] * p)
    scalars = np.zeros((*batch, len(_INPUT_SCALARS) + p))
    _fill(scalars, (Ellipsis, 0), n_i_, "n_i")
    _fill(scalars, (Ellipsis, 1), f90_, "f90")
    _fill(scalars, (Ellipsis, 2), absolute, "absolute_sigma")
    scalars[..., _IN["step_cap"]] = max_steps
    return scalars


@functools.cache
def _part(i: int, curve_ndim: int, batched: bool = True) -> Any:
    """Index of part ``i`` of a ``data`` array of shape ``batch + (3,) + curve`` (a plain
    ``i`` for one curve, ``batch == ()``: indexing with an Ellipsis costs more)."""
    return (Ellipsis, i) + (slice(None),) * curve_ndim if batched else i


def _fill(target: np.ndarray, index: Any, value: Any, name: str) -> None:
    """``target[index] = value``, broadcasting, with an error that names the parameter."""
    try:
        target[index] = value
    except ValueError:
        raise ValueError(
            f"{name}: shape {np.shape(value)} does not match the data, shape {target[index].shape}"
        ) from None


def _problems(code: np.ndarray, p: int) -> np.ndarray:
    """Per curve, in words, what makes its data unfit to fit ("" for nothing)."""
    text = ("", *_PROBLEMS[1:-1], _PROBLEMS[-1].format(p=p))
    words: np.ndarray = np.array(text, dtype=object)[code]
    return words


#: Data problems by the code a packed row carries (0: none).
_PROBLEMS = (
    "",
    "non-finite theta_deg or R",
    "theta_deg outside [0, 90]",
    "fewer points than the {p} parameter(s)",
)


_SOLVER_TEXT = np.array([name.replace("_", " ") for name in _RESULT_NAMES], dtype=object)


def _summarise(model: _Model, out: dict[str, np.ndarray]) -> FitResult:
    """The :class:`FitResult` of unpacked rows; curves with bad data become NaN rows."""
    p = len(model.names)
    fields = dict(out)
    code, problem = fields.pop("code"), fields.pop("problem")
    for name in ("internal", "damping"):
        del fields[name]
    converged = fields["converged"]
    if converged.ndim == 0 and problem == 0:  # one curve, in Python scalars (fewer numpy calls)
        word = (
            "converged" if converged else _SOLVER_TEXT[int(code)] if code else "non-finite result"
        )
        return FitResult._of(
            model=model.name, names=model.names, message=np.array(word, dtype=object), **fields
        )
    if _all(converged):
        message = (
            np.array("converged", dtype=object)
            if converged.ndim == 0
            else np.full(converged.shape, "converged", dtype=object)
        )
    else:
        message = np.where(converged, "converged", "non-finite result").astype(object)
        message = np.where(code == 0, message, _SOLVER_TEXT[code])
    bad = problem != 0
    if not _all(~bad):
        message = np.where(bad, "not fitted: " + _problems(problem, p), message)
        for name, value in fields.items():
            mask = bad.reshape(bad.shape + (1,) * (value.ndim - bad.ndim))
            if name in _INT_FIELDS:
                fields[name] = np.where(mask, 0, value)
            elif name == "converged":
                fields[name] = value & ~bad
            elif name == "poorly_determined":
                fields[name] = value | bad
            else:
                fields[name] = np.where(mask, np.nan, value)
    return FitResult._of(model=model.name, names=model.names, message=message, **fields)


# --- public entry points -------------------------------------------------------------------
_COMMON_DOC = """
    Parameters
    ----------
    theta_deg
        Angles of incidence in degrees, shape ``(..., angles)``; a leading batch axis fits
        one curve per row in a single vmapped call.
    R
        Measured reflectance, shape ``(..., angles)``; with ``polarization="sp"``, shape
        ``(..., 2, angles)`` holding ``R_s`` then ``R_p``, fitted jointly.
    sigma
        Standard deviation of each point (broadcast like ``R``). Given: residuals are
        weighted by ``1/sigma`` and the covariance is absolute. Absent: unit weights, and the
        covariance is scaled by the residual variance. ``inf`` drops a point (padding of
        ragged batches).
    solver
        Any optimistix least-squares solver; default
        ``SmallLevenbergMarquardt(rtol=1e-10, atol=1e-10, deferred_start=True)``, an
        optimistix solver with closed-form normal equations that honours the bound ``k >= 0``
        (other solvers see ``k = sqrt(max(kappa, 0))``, flat below the bound).
    max_steps
        Solver step limit (steps taken, the start's evaluation not counted); a curve that
        reaches it is reported, not raised.
    absolute_sigma
        Whether ``sigma`` holds absolute standard deviations (default: True when ``sigma``
        is given); a bool or one per curve. False treats it as relative weights and scales
        the covariance by the residual variance.

    Returns
    -------
    FitResult
        Batch shape is that of ``R`` without its curve axes. A curve with bad data (NaN,
        angles outside [0, 90], too few points) is reported in its own ``message`` and
        never fails the batch; a single curve with bad data raises ``ValueError``.

    Notes
    -----
    Computed in float64 whatever the caller's JAX settings, which are left unchanged.
"""


def _document(fn: Callable[..., FitResult]) -> Callable[..., FitResult]:
    fn.__doc__ = (fn.__doc__ or "") + _COMMON_DOC
    return fn


@_document
def fit_f0(
    theta_deg: Any,
    R: Any,
    *,
    sigma: Any = None,
    f90: Any = 1.0,
    polarization: str = "unpolarized",
    solver: Solver | None = None,
    max_steps: int = 256,
    absolute_sigma: Any = None,
) -> FitResult:
    """Fit Schlick's F0 (with a fixed ``f90``, default 1) to reflectance over angle.

    ``polarization`` only selects the layout of ``R`` (Schlick has no s/p split).

    Examples
    --------
    >>> import numpy as np, fresnel_fit as ff
    >>> theta = np.linspace(0, 85, 18)
    >>> R = 0.04 + 0.96 * (1 - np.cos(np.radians(theta))) ** 5
    >>> round(float(ff.fit_f0(theta, R)["f0"]), 10)
    0.04
    """
    return _fit(
        "schlick",
        theta_deg,
        R,
        sigma=sigma,
        n_i=1.0,
        f90=f90,
        polarization=polarization,
        solver=solver,
        max_steps=max_steps,
        absolute_sigma=absolute_sigma,
    )


@_document
def fit_ior(
    theta_deg: Any,
    R: Any,
    *,
    n_i: Any = 1.0,
    sigma: Any = None,
    polarization: str = "unpolarized",
    solver: Solver | None = None,
    max_steps: int = 256,
    absolute_sigma: Any = None,
) -> FitResult:
    """Fit the real index ``n`` of a dielectric seen from a medium of index ``n_i``.

    ``polarization`` is ``"unpolarized"``, ``"s"``, ``"p"`` or ``"sp"`` (joint s and p).

    Examples
    --------
    >>> import numpy as np, fresnel_fit as ff
    >>> theta = np.linspace(0, 85, 18)
    >>> R = ff.dielectric(np.cos(np.radians(theta)), 1.5)
    >>> round(float(ff.fit_ior(theta, R)["n"]), 6)
    1.5
    """
    return _fit(
        "dielectric",
        theta_deg,
        R,
        sigma=sigma,
        n_i=n_i,
        f90=1.0,
        polarization=polarization,
        solver=solver,
        max_steps=max_steps,
        absolute_sigma=absolute_sigma,
    )


@_document
def fit_nk(
    theta_deg: Any,
    R: Any,
    *,
    n_i: Any = 1.0,
    sigma: Any = None,
    polarization: str = "unpolarized",
    solver: Solver | None = None,
    max_steps: int = 256,
    absolute_sigma: Any = None,
) -> FitResult:
    """Fit the complex index ``n + ik`` (``k >= 0``) of an absorbing medium.

    ``polarization`` is ``"unpolarized"``, ``"s"``, ``"p"`` or ``"sp"`` (joint s and p).
    Angles that are all near normal incidence cannot separate ``n`` from ``k`` (both
    enter mainly through F0): such fits come back ``poorly_determined``.

    Examples
    --------
    >>> import numpy as np, fresnel_fit as ff
    >>> theta = np.linspace(0, 85, 18)
    >>> R = ff.conductor(np.cos(np.radians(theta)), 0.34, 2.55)
    >>> fit = ff.fit_nk(theta, R)
    >>> round(float(fit["n"]), 6), round(float(fit["k"]), 6)
    (0.34, 2.55)
    """
    return _fit(
        "conductor",
        theta_deg,
        R,
        sigma=sigma,
        n_i=n_i,
        f90=1.0,
        polarization=polarization,
        solver=solver,
        max_steps=max_steps,
        absolute_sigma=absolute_sigma,
    )
