"""A Levenberg-Marquardt solver for least-squares problems with a handful of parameters.

It is an ordinary optimistix solver (``optx.least_squares(fn, SmallLevenbergMarquardt(...),
y0)``), specialised for what Fresnel fits are: two or three parameters, tens to hundreds of
residuals, and batches of many curves under ``vmap``. Instead of a linear-operator
factorisation of the augmented Jacobian (what ``optx.LevenbergMarquardt`` does, with a
batched LAPACK QR and a linear transpose per step), it forms the p x p normal equations
``(J^T J + lambda D) delta = -J^T r`` and solves them in closed form, so a step is one fused
evaluation of the residuals and their forward-mode Jacobian.

Algorithm: Marquardt's scaling ``D = diag(J^T J)`` (Marquardt 1963, SIAM J. Appl. Math. 11,
431) and Nielsen's damping update (Nielsen 1999, IMM-REP-1999-05; Madsen, Nielsen & Tingleff,
*Methods for Non-Linear Least Squares Problems*, 2004, algorithm 3.16): after an accepted
step with gain ratio ``rho``, ``lambda *= max(1/3, 1 - (2 rho - 1)**3)``; after a rejected
one, ``lambda *= nu`` and ``nu *= 2``. It stops, as MINPACK's ``lmder`` does, when the
trial step is small (``max|delta| <= atol + rtol max|y|``), when a step's actual and
predicted reductions both change the loss by at most ``ftol`` relative, accepted or not
(MINPACK's ``ftol`` test: it ends the slow approach to a minimum where the residuals are flat
to first order, such as ``k = 0``, and the rejected steps of rounding-level size at the
minimum), or when the gradient ``J^T r`` vanishes. It also stops, without taking the next
step, when Newton's decrement of the Gauss-Newton model at an accepted point, ``g^T (J^T
J)^-1 g / 2`` (the most an undamped step could lower the loss by that model), is within
``ftol`` of the loss and ``J^T J`` is well conditioned: the step that MINPACK would take
next could only confirm convergence, and in a fit of a few steps it is a quarter of the time.

Box constraints: ``options={"lower_bound": lower, "upper_bound": upper}`` (arrays like
``y``, ``-inf`` and ``inf`` where unbounded) project every trial point into the box
(projected Levenberg-Marquardt), with the parameters that sit on a bound and whose gradient
points outwards held fixed
for the step; the predicted reduction uses the projected step. ``options={"damping": lam}``
starts from the damping ``lam`` (where > 0) that an earlier solve ended with, to resume it;
``options={"step_cap": n}`` (an array, so one compiled solve serves every cap) stops after
``n`` steps with ``nonlinear_max_steps_reached``, a round of a solve to be resumed. Other
optimistix solvers ignore these options.
"""

from __future__ import annotations

import functools
import math
import operator
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax import Array

__all__ = ["SmallLevenbergMarquardt", "small_inverse"]

#: Arrays of up to this many elements are reduced by unrolled elementwise operations.
SMALL = 4


def _small_reduce(
    x: Array, op: Callable[[Array, Array], Array], full: Callable[..., Array]
) -> Array:
    """Reduce all of ``x`` with the binary ``op``, unrolled when it has at most SMALL
    elements, else with ``full`` (the jnp reduction).

    On the CPU every reduction in a program costs each call of it (its reducer's buffers
    are allocated at every execution) and ends a fused kernel; a fit reduces many vectors of
    two elements, which elementwise operations fuse instead.
    """
    flat = x.reshape(-1)
    if flat.size == 0 or flat.size > SMALL:
        return full(flat)
    return functools.reduce(op, [flat[i] for i in range(flat.size)])


def small_sum(x: Array) -> Array:
    """``jnp.sum(x)``, unrolled for small ``x`` (see :func:`_small_reduce`)."""
    return _small_reduce(x, operator.add, jnp.sum)


def small_max(x: Array) -> Array:
    """``jnp.max(x)`` (NaN if any is), unrolled for small ``x``."""
    return _small_reduce(x, jnp.maximum, jnp.max)


def small_all(x: Array) -> Array:
    """``jnp.all(x)``, unrolled for small ``x``."""
    return _small_reduce(jnp.asarray(x, bool), operator.and_, jnp.all)


def small_any(x: Array) -> Array:
    """``jnp.any(x)``, unrolled for small ``x``."""
    return _small_reduce(jnp.asarray(x, bool), operator.or_, jnp.any)


def small_dot(a: Array, b: Array) -> Array:
    """``a @ b`` for a vector ``b`` and a vector or matrix ``a``, unrolled for small ones."""
    if a.ndim == 1:
        return small_sum(a * b)
    return jnp.stack([small_sum(row * b) for row in a])


def max_norm(x: Any) -> Array:
    """``optx.max_norm``, the largest absolute element of a pytree of arrays, unrolled for one
    small array (see :func:`_small_reduce`): the default norm of the solver's step test."""
    leaves = jax.tree_util.tree_leaves(x)
    if len(leaves) == 1 and jnp.size(leaves[0]) > 0:
        return small_max(jnp.abs(leaves[0]))
    whole: Array = optx.max_norm(x)
    return whole


class _State(eqx.Module):
    """The solver's state, in four arrays.

    Few arrays, because on the CPU every array a solve's loop carries costs each call of a
    compiled fit: a buffer to initialise before the loop and often one to copy in it, each
    a kernel of its own, and kernels that can all run at once make XLA:CPU's runtime hand
    some of them to another thread (see docs/performance.md).
    """

    residual: Array  # flattened residuals at y
    normal: Array  # [[J^T J, J^T r], [r^T J, r^T r]] at y: (p + 1, p + 1)
    numbers: Array  # damping, growth, steps taken, done, fresh, cap, dof (see _NUMBERS)
    result: Any  # an optx.RESULTS item

    @property
    def jtj(self) -> Array:
        return self.normal[:-1, :-1]

    @property
    def gradient(self) -> Array:
        return self.normal[:-1, -1]

    @property
    def loss(self) -> Array:
        """0.5 |r|^2 at y."""
        return 0.5 * self.normal[-1, -1]

    @property
    def damping(self) -> Array:
        return self.numbers[_NUMBERS["damping"]]

    @property
    def growth(self) -> Array:
        return self.numbers[_NUMBERS["growth"]]

    @property
    def steps(self) -> Array:
        """Steps taken by this solve (a float holding a whole number)."""
        return self.numbers[_NUMBERS["steps"]]

    @property
    def done(self) -> Array:
        return self.numbers[_NUMBERS["done"]] > 0

    @property
    def fresh(self) -> Array:
        """With deferred_start, before the first iteration (which evaluates y)."""
        return self.numbers[_NUMBERS["fresh"]] > 0

    @property
    def cap(self) -> Array:
        """``options["step_cap"]`` (inf without one), carried instead of read in the loop."""
        return self.numbers[_NUMBERS["cap"]]

    @property
    def dof(self) -> Array:
        """Degrees of freedom: ``options["dof"]``, or the residuals not exactly 0 at the
        start (a point of zero weight adds none) less the parameters; at least 1."""
        return self.numbers[_NUMBERS["dof"]]


_NUMBERS = {
    name: i for i, name in enumerate(("damping", "growth", "steps", "done", "fresh", "cap", "dof"))
}


def _numbers(
    damping: Any, growth: Any, steps: Any, done: Any, fresh: Any, cap: Any, dof: Any, dtype: Any
) -> Array:
    """The ``numbers`` of a :class:`_State`, in the order of _NUMBERS."""
    parts = (damping, growth, steps, done, fresh, cap, dof)
    return jnp.stack([jnp.asarray(x).astype(dtype) for x in parts])


def _dof(residual: Array, parameters: int) -> Array:
    """:attr:`_State.dof` of the residuals at the start."""
    return jnp.maximum(jnp.sum(residual != 0) - parameters, 1)


def residual_and_tangents(fn: Any, y: Array, args: Any) -> tuple[Array, list[Array], Any]:
    """Residuals ``r`` (flattened), the columns of the Jacobian ``J`` and the aux output of
    ``fn`` at ``y``.

    One forward-mode pass per parameter (there are a handful): each column of ``J`` is then
    an elementwise computation of the residuals' shape, which XLA fuses with the residuals'
    own; ``jacfwd``'s batched tangents would split it into twice the kernels, each costing
    compile and launch time.
    """

    def evaluate(z: Array) -> tuple[Array, Any]:
        out, aux = fn(z, args)
        return out, aux

    columns = []
    for e in np.eye(y.size, dtype=y.dtype):  # constants, not a computed identity
        out, tangent, aux = jax.jvp(evaluate, (y,), (e.reshape(y.shape),), has_aux=True)
        columns.append(tangent.reshape(-1))
    return out.reshape(-1), columns, aux


def gram(vectors: list[Array]) -> Array:
    """The matrix of the vectors' inner products. They are stacked as rows: XLA:CPU fuses a
    stack along the minor axis with all that computes it into one loop that evaluates, for
    every element, the whole of its column's producer (a model's evaluation, once a column
    and unvectorised), where rows keep each producer's loop whole."""
    rows = jnp.stack(vectors)
    return rows @ rows.T


def residual_and_normal(fn: Any, y: Array, args: Any) -> tuple[Array, Array, Any]:
    """Residuals ``r``, ``[[J^T J, J^T r], [r^T J, r^T r]]`` and the aux output of ``fn`` at
    ``y`` (:func:`residual_and_tangents`). The products are matrix products, exact in any
    batch layout, packed into one array for the solver's state.
    """
    r, columns, aux = residual_and_tangents(fn, y, args)
    j = jnp.stack(columns, axis=1)
    jtj, g, rr = j.T @ j, j.T @ r, jnp.sum(r * r)
    normal = jnp.concatenate(
        [jnp.concatenate([jtj, g[:, None]], axis=1), jnp.concatenate([g, rr[None]])[None, :]]
    )
    return r, normal, aux


def pushed_out(y: Array, lower: Array | None, upper: Array | None, gradient: Array) -> Array:
    """The parameters on a bound of the box (None: no bound) that the gradient of the loss,
    ``J^T r``, pushes outwards: a step holds them (projected Newton with an active set)."""
    out = jnp.zeros(jnp.shape(y), bool)
    if lower is not None:
        out = out | ((y <= lower) & (gradient > 0))
    if upper is not None:
        out = out | ((y >= upper) & (gradient < 0))
    return out


def _project(y: Array, options: dict[str, Any]) -> Array:
    """Clip ``y`` to ``options["lower_bound"]`` and ``options["upper_bound"]`` (elementwise,
    ``-inf`` and ``inf`` for none)."""
    lower, upper = options.get("lower_bound"), options.get("upper_bound")
    y = y if lower is None else jnp.maximum(y, lower)
    return y if upper is None else jnp.minimum(y, upper)


def _solve_small(a: Array, b: Array) -> Array:
    """Solve ``a x = b`` for a symmetric positive (semi-)definite p x p ``a``.

    Closed form for p <= 2 (no LAPACK call per batch member); ``x = 0`` where ``a`` is
    singular, which the caller reads as a zero step.
    """
    p = b.shape[0]
    if p == 1:
        den = a[0, 0]
        return jnp.where(den > 0, b / jnp.where(den > 0, den, 1), 0)
    if p == 2:
        det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
        ok = det > 0
        safe = jnp.where(ok, det, 1)
        x0 = (a[1, 1] * b[0] - a[0, 1] * b[1]) / safe
        x1 = (a[0, 0] * b[1] - a[1, 0] * b[0]) / safe
        return jnp.where(ok, jnp.stack([x0, x1]), 0)
    x = small_inverse(a) @ b
    return jnp.where(jnp.all(jnp.isfinite(x)), x, 0)


def _decrement(a: Array, g: Array) -> Array:
    """``g^T a^-1 g / 2``: the reduction that the model ``g.d + d^T a d / 2`` predicts for
    its minimiser ``d = -a^-1 g`` (``inf`` where ``a`` is singular, which no stopping test
    then takes for converged). Closed form for p <= 2, like :func:`_solve_small`."""
    p = g.shape[0]
    if p == 1:
        den = a[0, 0]
        return jnp.where(den > 0, 0.5 * g[0] ** 2 / jnp.where(den > 0, den, 1), jnp.inf)
    if p == 2:
        det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
        quad = a[1, 1] * g[0] ** 2 - (a[0, 1] + a[1, 0]) * g[0] * g[1] + a[0, 0] * g[1] ** 2
        return jnp.where(det > 0, 0.5 * quad / jnp.where(det > 0, det, 1), jnp.inf)
    x = small_inverse(a) @ g
    half = 0.5 * (g @ x)
    return jnp.where(jnp.all(jnp.isfinite(x)) & (half >= 0), half, jnp.inf)


def diagonal(a: Array) -> Array:
    """The diagonal of a small square matrix, from slices (``jnp.diagonal`` is a gather,
    under jit on the CPU a kernel of its own)."""
    return jnp.stack([a[i, i] for i in range(a.shape[0])])


def _ill_conditioned(a: Array, limit: float) -> Array:
    """Whether ``_scaled_condition(a) > limit``, without its roots and divisions for p <= 2.

    For p = 2 the scaled condition number is ``(1 + r)/(1 - r)`` with ``r = |a01| /
    sqrt(a00 a11)``, above ``limit`` exactly where ``a01**2 > rho**2 a00 a11`` with ``rho =
    (limit - 1)/(limit + 1)``: also where a diagonal element is 0 and ``a01`` is not.
    """
    p = a.shape[0]
    if p == 1:
        return jnp.zeros((), bool)
    if p == 2:
        rho = (limit - 1) / (limit + 1)
        return a[0, 1] * a[1, 0] > rho * rho * a[0, 0] * a[1, 1]
    return _scaled_condition(a) > limit


def _scaled_condition(a: Array) -> Array:
    """Condition number of ``a`` scaled to unit diagonal (1 for p = 1, inf if singular)."""
    p = a.shape[0]
    if p == 1:
        return jnp.ones((), a.dtype)
    d = jnp.sqrt(jnp.maximum(diagonal(a), float(np.finfo(a.dtype).tiny)))
    scaled = a / d[:, None] / d[None, :]
    if p == 2:
        r = jnp.abs(scaled[0, 1])
        return jnp.where(r < 1, (1 + r) / jnp.where(r < 1, 1 - r, 1), jnp.inf)
    # the 1-norm condition number: within a factor p of the 2-norm's, without eigenvalues
    inverse = small_inverse(scaled)
    norm = jnp.max(jnp.sum(jnp.abs(scaled), axis=0)) * jnp.max(jnp.sum(jnp.abs(inverse), axis=0))
    return jnp.where(jnp.isfinite(norm), norm, jnp.inf)


#: The largest matrix that :func:`small_inverse` inverts by unrolled elimination.
UNROLLED_INVERSE = 4


def small_inverse(a: Array) -> Array:
    """Inverse of a small symmetric positive (semi-)definite matrix (inf/NaN if singular).

    Closed form for p <= 2; up to UNROLLED_INVERSE, Gauss-Jordan elimination unrolled on the
    matrix scaled to unit diagonal (stable without pivoting for such matrices), so that no
    LAPACK call is compiled per batch member; above, LAPACK's LU on that scaled matrix (the
    unrolled form's O(p**2) operations would dominate the compile time).
    """
    p = a.shape[0]
    if p == 1:
        inverse: Array = 1 / a
        return inverse
    if p == 2:
        det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
        rows = [jnp.stack([a[1, 1], -a[0, 1]]), jnp.stack([-a[1, 0], a[0, 0]])]
        return jnp.stack(rows) / det
    d = jnp.sqrt(diagonal(a))
    scale = d[:, None] * d[None, :]
    if p > UNROLLED_INVERSE:
        lapack: Array = jnp.linalg.inv(a / scale) / scale
        return lapack
    left = [row for row in a / scale]
    right = [row for row in jnp.eye(p, dtype=a.dtype)]
    for i in range(p):
        pivot = left[i][i]
        left[i], right[i] = left[i] / pivot, right[i] / pivot
        for j in range(p):
            if j != i:
                factor = left[j][i]
                left[j] = left[j] - factor * left[i]
                right[j] = right[j] - factor * right[i]
    return jnp.stack(right) / scale


class SmallLevenbergMarquardt(optx.AbstractLeastSquaresSolver):  # type: ignore[type-arg]
    """Levenberg-Marquardt with closed-form normal equations, for a few parameters.

    Parameters
    ----------
    rtol, atol
        Stop when the trial step satisfies ``max|delta| <= atol + rtol max|y|``.
    ftol
        Stop when a step, accepted or not, changes the loss by at most ``ftol`` of it and the
        model predicted no more; or, at a well-conditioned accepted point, when the model
        predicts no more than that for the next step (Newton's decrement).
    initial_damping
        ``lambda`` at the start, relative to each parameter's diagonal of ``J^T J``
        (Marquardt's scaling), so free of the units of the residuals and parameters: the same
        steps whatever sigma is. Small, as fits here start from a scored grid: Gauss-Newton
        steps from the first step, damping only on failure.
    deferred_start
        Evaluate the residuals and Jacobian at the start in the first iteration of the
        solve's loop instead of in ``init``. The compiled solve then holds one copy of
        that evaluation instead of two (a third less to compile, the same results and
        speed: docs/performance.md). optimistix's
        ``max_steps`` and ``stats["num_steps"]`` then count that first iteration as a
        step: ``state.steps`` counts the steps taken either way.
    ill_conditioned, ill_ftol
        Where the scaled ``J^T J`` has a condition number above ``ill_conditioned`` (the
        parameters trade off: correlation beyond 0.999998 for two), the loss tolerance is
        ``ill_ftol`` of the loss per degree of freedom (``options["dof"]``, or counted from
        the residuals at the start) instead of ``ftol`` of the loss.
        Such fits crawl along a valley in which the loss changes by far less than the data
        can resolve; they stop there, and are reported as poorly determined by their
        covariance. With ``sigma`` given (loss = chi2 / 2, chi2 about the degrees of
        freedom), ``ill_ftol = 0.01`` stops where a step gains about 0.02 in chi2, against
        the 1 of a one-sigma change, however many points are fitted.
    """

    rtol: float
    atol: float
    norm: Callable[[Any], Array] = max_norm
    ftol: float = 1e-10
    initial_damping: float = 1e-6
    deferred_start: bool = False
    ill_conditioned: float = 1e6
    ill_ftol: float = 0.01

    def _state(
        self, fn: Any, y: Array, args: Any, damping: Any, growth: Any, cap: Any, dof: Any = None
    ) -> tuple[_State, Any]:
        """The state at ``y``; ``dof`` None: counted from its residuals (see _dof)."""
        r, normal, aux = residual_and_normal(fn, y, args)
        state = _State(
            residual=r,
            normal=normal,
            numbers=_numbers(
                damping,
                growth,
                0,
                False,
                False,
                cap,
                _dof(r, y.size) if dof is None else dof,
                y.dtype,
            ),
            result=optx.RESULTS.successful,
        )
        return state, aux

    def init(
        self,
        fn: Any,
        y: Array,
        args: Any,
        options: dict[str, Any],
        f_struct: Any,
        aux_struct: Any,
        tags: frozenset[object],
    ) -> _State:
        resumed = options.get("damping")  # the damping a previous solve ended with
        cap = options.get("step_cap", np.inf)
        given = jnp.maximum(options["dof"], 1) if "dof" in options else None
        if self.deferred_start:  # a placeholder, replaced by the first iteration (see step)
            size = sum(math.prod(leaf.shape) for leaf in jax.tree_util.tree_leaves(f_struct))
            normal = np.zeros((y.size + 1, y.size + 1), y.dtype)
            normal[-1, -1] = np.inf  # the loss
            damping = 0.0 if resumed is None else resumed
            return _State(
                residual=jnp.zeros(size, y.dtype),
                normal=jnp.asarray(normal),
                numbers=_numbers(
                    damping, 2.0, 0, False, True, cap, 1 if given is None else given, y.dtype
                ),
                result=optx.RESULTS.successful,
            )
        state, _ = self._state(fn, y, args, jnp.zeros((), y.dtype), 2.0, cap, given)
        damping = jnp.asarray(self.initial_damping, y.dtype)
        if resumed is not None:
            damping = jnp.where(resumed > 0, resumed, damping)
        numbers = state.numbers.at[_NUMBERS["damping"]].set(damping)
        initialised: _State = eqx.tree_at(lambda s: s.numbers, state, numbers)
        return initialised

    def step(
        self,
        fn: Any,
        y: Array,
        args: Any,
        options: dict[str, Any],
        state: _State,
        tags: frozenset[object],
    ) -> tuple[Array, _State, Any]:
        diag = diagonal(state.jtj)
        scale = jnp.maximum(diag, 1e-12 * small_max(diag))  # a dead parameter stays put
        eye = np.eye(y.size, dtype=y.dtype)  # a constant: jnp.diag computes its mask
        a = state.jtj + state.damping * scale[None, :] * eye
        # Parameters held at their lower bound by a gradient pushing outwards are fixed for
        # this step (projected Newton with an active set): solving for them and clipping
        # would bias the step of the others, and the iteration would never settle.
        lower, upper = options.get("lower_bound"), options.get("upper_bound")
        if lower is not None or upper is not None:
            free = ~pushed_out(y, lower, upper, state.gradient)
            a = jnp.where(free[:, None] & free[None, :], a, eye * jnp.where(free, 0, 1.0))
            delta = jnp.where(free, _solve_small(a, -jnp.where(free, state.gradient, 0)), 0)
        else:
            delta = _solve_small(a, -state.gradient)
        fresh = state.fresh
        y_new = _project(y + jnp.where(fresh, 0, delta), options)
        delta = y_new - y  # the step actually taken, for the predicted reduction
        trial, aux = self._state(fn, y_new, args, state.damping, state.growth, state.cap, state.dof)
        predicted = -small_dot(delta, state.gradient) - 0.5 * small_dot(
            delta, small_dot(state.jtj, delta)
        )
        actual = state.loss - trial.loss
        rho = jnp.where(predicted > 0, actual / jnp.where(predicted > 0, predicted, 1), -1.0)
        accept = fresh | (jnp.isfinite(trial.loss) & (actual > 0) & (rho > 1e-4))
        shrink = jnp.maximum(1 / 3, 1 - (2 * rho - 1) ** 3)
        damping = jnp.where(accept, state.damping * shrink, state.damping * state.growth)
        start = jnp.asarray(self.initial_damping, y.dtype)
        damping = jnp.where(fresh, jnp.where(state.damping > 0, state.damping, start), damping)
        growth = jnp.where(accept, 2.0, 2 * state.growth)
        small_step = self.norm(delta) <= self.atol + self.rtol * self.norm(y)
        ill = _ill_conditioned(state.jtj, self.ill_conditioned)
        dof = state.dof
        if "dof" not in options:  # counted at the first evaluation (a reduction each step)
            dof = jnp.where(fresh, _dof(trial.residual, y.size), dof)
        ftol = jnp.where(ill, self.ill_ftol / dof, self.ftol)
        # MINPACK's test (lmder, info = 1), taken whether or not the step was accepted: at
        # the minimum a step's actual change is rounding (often slightly negative, so the
        # step is rejected) and the damping would otherwise double until the step is small.
        flat = (
            (jnp.abs(actual) <= ftol * state.loss) & (predicted <= ftol * state.loss) & (rho <= 2)
        )
        stationary = small_all(state.gradient == 0)
        # Newton's decrement at the accepted point (Boyd & Vandenberghe, *Convex
        # Optimization*, 2004, section 9.5.1), for the Gauss-Newton model: the most the next
        # undamped step could lower the loss. Where that is within the ftol test, the step
        # that would only confirm convergence is not taken.
        settled = (
            accept
            & ~_ill_conditioned(trial.jtj, self.ill_conditioned)
            & (_decrement(trial.jtj, trial.gradient) <= self.ftol * trial.loss)
        )
        done = ~fresh & (small_step | flat | settled | stationary) | ~jnp.isfinite(damping)
        keep = jax.tree_util.tree_map(
            lambda new, old: jnp.where(accept, new, old),
            (y_new, trial.residual, trial.normal),
            (y, state.residual, state.normal),
        )
        y_out, residual, normal = keep
        result = optx.RESULTS.where(
            jnp.isfinite(damping), optx.RESULTS.successful, optx.RESULTS.nonlinear_divergence
        )
        steps = state.steps + jnp.where(fresh, 0, 1)
        new_state = _State(
            residual=residual,
            normal=normal,
            numbers=_numbers(damping, growth, steps, done, False, state.cap, dof, y.dtype),
            result=result,
        )
        return y_out, new_state, aux

    def terminate(
        self,
        fn: Any,
        y: Array,
        args: Any,
        options: dict[str, Any],
        state: _State,
        tags: frozenset[object],
    ) -> tuple[Array, optx.RESULTS]:
        if options.get("step_cap") is None:
            return state.done, state.result
        # A round of a longer solve: stop at the cap, reported as a step limit (the caller
        # resumes from y and the damping, see options["damping"]).
        capped = ~state.done & (state.steps >= state.cap) & ~state.fresh  # the start is evaluated
        result = optx.RESULTS.where(capped, optx.RESULTS.nonlinear_max_steps_reached, state.result)
        return state.done | capped, result

    def postprocess(
        self,
        fn: Any,
        y: Array,
        aux: Any,
        args: Any,
        options: dict[str, Any],
        state: _State,
        tags: frozenset[object],
        result: optx.RESULTS,
    ) -> tuple[Array, Any, dict[str, Any]]:
        return y, aux, {}
