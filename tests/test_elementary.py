"""sincos and expm1 in vector arithmetic against numpy's libm, in float64 and float32, and
their derivatives."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fresnel_fit._elementary import expm1, sincos

_RNG = np.random.default_rng(20261224)

#: The range in which the reduction is exact (module docstring of _elementary): |x| < 2**27
#: for float64, 2**15 for float32; each case is drawn from its own seeded generator, so
#: that a case's numbers do not depend on which tests ran before it.
_SINCOS_CASES = [
    *((np.float64, 3e-16, scale) for scale in (1e-300, 1e-8, 1.0, 10.0, 1e3, 1e5, 1e7)),
    *((np.float32, 2e-7, scale) for scale in (1e-30, 1e-8, 1.0, 10.0, 1e3, 3e4)),
]


@pytest.mark.parametrize(("dtype", "atol", "scale"), _SINCOS_CASES)
def test_sincos_matches_libm(dtype, atol, scale):
    rng = np.random.default_rng([20261224, int(np.log10(scale) + 400), np.dtype(dtype).itemsize])
    x = rng.uniform(-scale, scale, 20_000).astype(dtype)
    s, c = jax.jit(sincos)(jnp.asarray(x))
    assert s.dtype == c.dtype == dtype
    wide = x.astype(np.float64)
    np.testing.assert_allclose(np.asarray(s, np.float64), np.sin(wide), rtol=0, atol=atol)
    np.testing.assert_allclose(np.asarray(c, np.float64), np.cos(wide), rtol=0, atol=atol)


def test_float32_sincos_beyond_its_exact_range_stays_bounded():
    x = np.random.default_rng(7).uniform(-1e7, 1e7, 20_000).astype(np.float32)
    s, c = jax.jit(sincos)(jnp.asarray(x))
    assert np.all(np.abs(np.asarray(s)) <= 1 + 1e-6) and np.all(np.abs(np.asarray(c)) <= 1 + 1e-6)


def test_sincos_is_exact_at_zero_and_bounded_far_out():
    s, c = sincos(jnp.asarray([0.0, -0.0, 1e300]))
    assert float(s[0]) == 0.0 and float(c[0]) == 1.0 and float(s[1]) == 0.0
    assert abs(float(s[2])) <= 1 + 1e-9 and abs(float(c[2])) <= 1 + 1e-9


@pytest.mark.parametrize("scale", [1e-300, 1e-10, 1e-3, 0.3, 1.0, 30.0, 800.0])
@pytest.mark.parametrize(("dtype", "ulps"), [(np.float64, 4), (np.float32, 4)])
def test_expm1_matches_libm_for_x_at_most_zero(scale, dtype, ulps):
    x = -_RNG.uniform(0, scale, 20_000).astype(dtype)
    m = np.asarray(jax.jit(expm1)(jnp.asarray(x)), np.float64)
    ref = np.expm1(x.astype(np.float64))
    eps = np.finfo(dtype).eps
    assert np.all(np.abs(m - ref) <= ulps * eps * np.maximum(np.abs(ref), np.finfo(dtype).tiny))


def test_expm1_ends():
    m = expm1(jnp.asarray([0.0, -1e4, -np.inf, np.nan]))
    assert float(m[0]) == 0.0 and float(m[1]) == -1.0 and float(m[2]) == -1.0
    assert np.isnan(float(m[3]))


def test_derivatives_are_those_of_the_functions():
    x = jnp.asarray(_RNG.uniform(-20, 0, 200))
    ds = jax.vmap(jax.grad(lambda v: sincos(v)[0]))(x)
    dc = jax.vmap(jax.grad(lambda v: sincos(v)[1]))(x)
    dm = jax.vmap(jax.grad(expm1))(x)
    np.testing.assert_allclose(ds, np.cos(x), rtol=0, atol=3e-16)
    np.testing.assert_allclose(dc, -np.sin(x), rtol=0, atol=3e-16)
    np.testing.assert_allclose(dm, np.exp(x), rtol=0, atol=3e-16)  # 1 + expm1(x)
