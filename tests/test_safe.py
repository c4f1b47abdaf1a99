"""Each guard of _safe.py at the point where the naive operation fails."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fresnel_fit._safe import (
    as_float,
    clamp_cos,
    clamp_unit,
    constant_where,
    pin,
    safe_div,
    safe_sqrt,
    unit_ratio,
)


def test_safe_sqrt_gradient_at_zero_and_below():
    assert not np.isfinite(jax.grad(jnp.sqrt)(0.0))  # the failure being guarded against
    for x in (0.0, -1.0):
        assert float(jax.grad(safe_sqrt)(x)) == 0.0
        assert float(safe_sqrt(jnp.asarray(x))) == 0.0
    assert float(jax.grad(safe_sqrt)(4.0)) == 0.25
    assert float(safe_sqrt(jnp.asarray(2.25))) == 1.5


def test_safe_div_zero_over_zero():
    assert np.isnan(jax.grad(lambda x: x / x)(0.0))
    value, grads = jax.value_and_grad(lambda a, b: safe_div(a, b), argnums=(0, 1))(0.0, 0.0)
    assert float(value) == 0.0 and all(float(g) == 0.0 for g in grads)
    assert float(safe_div(jnp.asarray(1.0), jnp.asarray(0.0), fill=7.0)) == 7.0
    assert float(safe_div(jnp.asarray(3.0), jnp.asarray(2.0))) == 1.5


def test_clamp_cos_keeps_unit_gradient_at_the_ends():
    assert float(jax.grad(lambda c: jnp.clip(c, 0.0, 1.0))(1.0)) == 0.5  # what clip does
    for c in (0.0, 0.3, 1.0):
        assert float(jax.grad(clamp_cos)(c)) == 1.0
    for c in (-0.2, 1.2):
        assert float(jax.grad(clamp_cos)(c)) == 0.0
    assert clamp_cos(jnp.array([-0.5, 1.5])).tolist() == [0.0, 1.0]
    assert np.isnan(clamp_cos(jnp.asarray(np.nan)))


def test_clamp_unit_is_straight_through():
    r = jnp.asarray(1.0 + 2**-52)
    assert float(clamp_unit(r)) == 1.0
    assert float(jax.grad(lambda x: clamp_unit(3 * x))(r)) == 3.0


def test_as_float_follows_inputs():
    assert all(a.dtype == jnp.float32 for a in as_float(jnp.ones(2, jnp.float32), 1.5, 2))
    assert all(a.dtype == jnp.float64 for a in as_float(np.ones(2), 1.5))
    assert as_float(np.ones(2, np.int32))[0].dtype == jnp.float64  # x64 is on in the tests


def test_pin_makes_the_value_exact_and_keeps_the_gradient():
    def f(x):
        return pin(x == 0, 1.0, 1 - 1e-16 - 2 * x)

    assert float(f(jnp.asarray(0.0))) == 1.0
    assert float(jax.grad(f)(0.0)) == -2.0
    assert float(f(jnp.asarray(0.25))) == 1 - 1e-16 - 0.5


def test_unit_ratio_clips_pins_and_keeps_the_formula_gradient():
    def ratio(num, den, at=False, value=0.0):
        return unit_ratio(num, den, jnp.asarray(at), jnp.asarray(value))

    assert float(ratio(3.0, 4.0)) == 0.75
    assert float(ratio(1 + 2**-52, 1.0)) == 1.0  # clipped
    assert float(ratio(0.999, 1.0, at=True, value=1.0)) == 1.0  # pinned
    assert np.isnan(ratio(np.nan, 1.0))
    # straight through the clip and the pin: the derivative of num / den = x / (1 - eps),
    # about 1 at x = 1 (a clip or pin that dropped the numerator's tangent would give 0)
    eps = 2.0**-40
    for at in (False, True):
        g = jax.grad(lambda x, at=at: ratio(x * x, x * (1 - eps), at=at, value=1.0))
        assert float(g(1.0)) == pytest.approx(1 / (1 - eps), rel=1e-12)
    assert float(jax.grad(lambda x: ratio(3 * x, 4.0))(1.0)) == 0.75
    # where den**2 underflows in float32 the quotient rule gives 0 / 0; this does not
    num, den = jnp.float32(0.0), jnp.float32(1e-25)
    assert np.isnan(jax.grad(lambda d: num / d)(den))  # the failure being guarded against
    grads = jax.grad(lambda n, d: ratio(n, d), argnums=(0, 1))(num, den)
    assert all(np.isfinite(np.asarray(g)) for g in grads)
    assert float(grads[1]) == 0.0


def test_constant_where_drops_a_derivative_of_rounding_and_costs_nothing():
    def one(x):  # 1 in real arithmetic; its derivative, 1 / x - sqrt(x)**2 / x**2, rounding
        return jnp.sqrt(x) ** 2 / x

    x = jnp.asarray(3.0)
    assert float(jax.grad(one)(x)) != 0.0  # the failure being guarded against
    assert float(jax.grad(lambda x: one(constant_where(x > 2, x)))(x)) == 0.0
    assert float(jax.grad(lambda x: constant_where(x > 4, x) ** 2)(x)) == 6.0  # mask off
    xs = jnp.linspace(0.5, 4.0, 8)
    np.testing.assert_array_equal(constant_where(xs > 2, xs), xs)
    # no select left in the compiled value, an array or a scalar broadcast to the mask
    for x_of in (lambda v: v, lambda v: v[0]):
        program = jax.jit(lambda v, x_of=x_of: 2 * constant_where(v > 2, x_of(v)))
        assert "select" not in program.lower(xs).compile().as_text()
        np.testing.assert_array_equal(program(xs), 2 * jnp.broadcast_to(x_of(xs), xs.shape))
