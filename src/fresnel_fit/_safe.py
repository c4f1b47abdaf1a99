"""Gradient-safe primitives: the only place where NaN guards live.

Every guard here is a *double where*: the unsafe operation is first fed a harmless
argument where it would fail, and the result is then replaced where the guard is on.
A single ``jnp.where`` is not enough, because the gradient of the discarded branch is
still computed and ``0 * inf`` is NaN. The rule throughout: *zero gradient rather than
NaN* at the guarded point, and the exact operation everywhere else.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

__all__ = [
    "as_float",
    "clamp_cos",
    "clamp_unit",
    "constant_where",
    "pin",
    "safe_div",
    "safe_sqrt",
    "unit_ratio",
]


def as_float(*args: ArrayLike) -> tuple[Array, ...]:
    """Convert the arguments to arrays of their common floating dtype.

    The dtype follows the inputs with JAX's promotion rules: Python scalars are weak,
    so ``float32`` arrays stay ``float32``; integers become the default float. Nothing
    here changes JAX's global configuration.
    """
    dtype = jnp.result_type(float, *args)
    return tuple(jnp.asarray(a, dtype=dtype) for a in args)


def safe_sqrt(x: Array) -> Array:
    """``sqrt(x)`` for ``x > 0`` and ``0`` for ``x <= 0``, with zero gradient there.

    The naive ``jnp.sqrt`` has an infinite derivative at 0 and a NaN one below it.
    """
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1)), 0)


def safe_div(num: Array, den: Array, fill: ArrayLike = 0) -> Array:
    """``num / den`` where ``den != 0``, and ``fill`` (default 0) where ``den == 0``.

    The gradient with respect to both arguments is zero where the guard is on, rather
    than the NaN that ``0 / 0`` would give.
    """
    zero = den == 0
    return jnp.where(zero, fill, num / jnp.where(zero, 1, den))


def clamp_cos(cos_theta: Array) -> Array:
    """Clamp a cosine to ``[0, 1]``, as a shader clamps ``dot(N, L)``.

    Inside ``[0, 1]`` (ends included) the value and its unit gradient pass through
    unchanged; outside, the clamped value has zero gradient. NaN stays NaN (both
    comparisons are false for it). ``jnp.clip`` would halve the gradient at the ends; and
    these two wheres compile to one max and one min that keep NaN, where
    ``where(inside, x, jnp.clip(x, 0, 1))`` compiles to several times as many instructions.
    """
    c = jnp.where(cos_theta < 0, 0, cos_theta)
    return jnp.where(c > 1, 1, c)


def clamp_unit(r: Array) -> Array:
    """Clamp a reflectance to ``[0, 1]`` with a straight-through gradient.

    Used only to remove rounding-level excursions (``1 + 2**-52``) of formulas that are
    exactly within ``[0, 1]`` in real arithmetic; the gradient is that of the formula,
    so a fit sitting at ``R = 1`` is not frozen by the clamp.
    """
    return r - jax.lax.stop_gradient(r - jnp.clip(r, 0, 1))


def pin(mask: Array, value: ArrayLike, r: Array) -> Array:
    """``value`` where ``mask``, ``r`` elsewhere, keeping the gradient of ``r`` everywhere.

    For limits that hold exactly in real arithmetic but only to rounding in the formula
    (R = 1 at grazing incidence): the value is made exact, and the one-sided derivative of
    the formula is kept rather than replaced by zero. ``r`` must be finite where ``mask``.
    """
    return r + jax.lax.stop_gradient(jnp.where(mask, value - r, 0))


def constant_where(mask: Array, x: Array) -> Array:
    """``x``, with zero derivative where ``mask``.

    For the inputs of a formula whose result does not depend on them where ``mask`` holds
    (R = 1 under total internal reflection, whatever the angle and the real indices), so
    that the formula's derivative there, rounding alone, is not propagated. The value is
    ``x`` everywhere: XLA folds the select of ``x`` with itself, so this costs nothing
    unless a derivative is taken. ``x`` is broadcast to the mask's shape first: a select of
    two broadcasts of one scalar (what ``jnp.where`` makes of it) is not folded, and it
    stays in the program with the comparison behind ``mask``. One ``where`` suffices, as
    nothing here can fail; what ``x`` is computed from needs finite derivatives where
    ``mask`` (they are multiplied by the zero).
    """
    x = jnp.broadcast_to(x, jnp.broadcast_shapes(jnp.shape(mask), jnp.shape(x)))
    return jnp.where(mask, jax.lax.stop_gradient(x), x)


@jax.custom_jvp
def unit_ratio(num: Array, den: Array, at: Array, value: Array) -> Array:
    """``num / den`` for non-negative terms whose ratio is in ``[0, 1]`` in real arithmetic.

    The numerator is clipped to ``den`` (rounding-level excursions above 1 removed), and the
    ratio set to ``value`` where ``at`` (a limit that holds exactly, such as R = 1). The
    derivative is that of the unclipped formula, ``(dnum - R dden) / den``: it keeps the
    gradient at the clip and the pin (as :func:`clamp_unit` and :func:`pin` do), and, unlike
    the quotient rule's ``num dden / den**2``, it does not underflow to ``0 / 0`` where
    ``den`` is tiny in float32. A NaN numerator stays NaN.
    """
    return jnp.where(at, value, jnp.where(num > den, den, num) / den)


@unit_ratio.defjvp
def _unit_ratio_jvp(primals: tuple[Array, ...], tangents: tuple[Array, ...]) -> tuple[Array, Array]:
    _, den, _, _ = primals
    d_num, d_den, _, _ = tangents
    ratio = unit_ratio(*primals)
    return ratio, (d_num - ratio * d_den) / den
