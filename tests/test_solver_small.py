"""The solver's unrolled reductions of small arrays against jnp's reductions."""

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from fresnel_fit.fit._solver import SMALL, small_all, small_any, small_dot, small_max, small_sum

values = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=200, deadline=None)
@given(
    x=hnp.arrays(np.float64, hnp.array_shapes(min_dims=1, max_dims=2, max_side=3), elements=values)
)
def test_small_reductions_equal_jnps(x):
    """Maxima and logical reductions agree exactly (NaN included), sums of two to the bit
    and longer ones to rounding (their additions may associate differently)."""
    a = jnp.asarray(x)
    np.testing.assert_array_equal(small_max(a), jnp.max(a))
    np.testing.assert_array_equal(small_all(a > 0), jnp.all(a > 0))
    np.testing.assert_array_equal(small_any(a > 0), jnp.any(a > 0))
    if x.size <= 2:
        np.testing.assert_array_equal(small_sum(a), jnp.sum(a))
    elif np.all(np.abs(x) < 1e100):  # more may associate differently: equal to rounding
        np.testing.assert_allclose(small_sum(a), jnp.sum(a), rtol=1e-12, atol=1e-280)


@pytest.mark.parametrize("size", [1, 2, SMALL, SMALL + 3])
def test_small_dot_is_a_matrix_vector_or_vector_product(size):
    rng = np.random.default_rng(size)
    a, b = rng.normal(size=(size, size)), rng.normal(size=size)
    np.testing.assert_allclose(small_dot(jnp.asarray(a), jnp.asarray(b)), a @ b, rtol=1e-14)
    np.testing.assert_allclose(small_dot(jnp.asarray(b), jnp.asarray(b)), b @ b, rtol=1e-14)


def test_the_solvers_default_norm_is_optimistixs_max_norm():
    """Unrolled for one small array, optimistix's own for the rest: the same values."""
    import optimistix as optx

    from fresnel_fit import SmallLevenbergMarquardt
    from fresnel_fit.fit._solver import max_norm

    for x in (
        jnp.array([0.3, -2.0]),
        jnp.array([np.nan, 1.0]),
        jnp.arange(-7.0, 3.0),
        (jnp.array([1.0, -4.0]), jnp.array([3.0])),
        jnp.zeros(0),
    ):
        np.testing.assert_array_equal(max_norm(x), optx.max_norm(x))
    assert SmallLevenbergMarquardt(rtol=1e-10, atol=1e-10).norm is max_norm


def _near_normal_residuals(padding):
    """Weighted residuals of a metal (n = 1.7, k = 2.6) seen at 0-20 degrees, in the fit's
    coordinates z = (log n, k**2), with ``padding`` residuals that are always 0 (points of
    zero weight)."""
    import fresnel_fit as ff

    theta = np.linspace(0.0, 20.0, 21)
    cos = jnp.cos(jnp.radians(jnp.asarray(theta)))
    r = np.asarray(ff.conductor(cos, 1.7, 2.6))
    r = r + np.random.default_rng(5).normal(0.0, 1e-3, theta.size)

    def residuals(z, _):
        model = ff.conductor(cos, jnp.exp(z[0]), jnp.sqrt(z[1]))
        return jnp.concatenate([(model - r) / 1e-3, jnp.zeros(padding)])

    return residuals


@pytest.mark.parametrize("deferred_start", [False, True])
def test_the_ill_conditioned_tolerance_counts_the_points_not_the_padding(deferred_start):
    """Near-normal data leave n and k in a long valley (condition number of the scaled J^T J
    far above 1e6), where the loss tolerance is per degree of freedom: points that are
    always 0 (padding) are no degrees of freedom, and the solve takes the same steps to
    the same point with or without them."""
    import optimistix as optx

    from fresnel_fit import SmallLevenbergMarquardt
    from fresnel_fit.fit._solver import _scaled_condition, residual_and_normal

    solver = SmallLevenbergMarquardt(rtol=1e-10, atol=1e-10, deferred_start=deferred_start)
    z0 = jnp.array([np.log(2.0), 4.0])
    solved = [
        optx.least_squares(_near_normal_residuals(p), solver, z0, max_steps=400, throw=False)
        for p in (0, 70)
    ]
    # as the fit engine solves: the degrees of freedom given (21 points less 2 parameters)
    given = optx.least_squares(
        _near_normal_residuals(70), solver, z0, options={"dof": 19.0}, max_steps=400, throw=False
    )
    a, b = solved
    assert a.result == optx.RESULTS.successful and b.result == optx.RESULTS.successful
    assert int(a.state.steps) == int(b.state.steps) == int(given.state.steps) > 5
    np.testing.assert_allclose(given.value, b.value, rtol=1e-12, atol=0)
    # sums over the longer vector round differently, which the flat valley lets show
    np.testing.assert_allclose(a.value, b.value, rtol=1e-6, atol=0)
    fn = _near_normal_residuals(0)
    normal = residual_and_normal(lambda z, _: (fn(z, None), None), a.value, None)[1]
    assert _scaled_condition(normal[:-1, :-1]) > 1e6  # the loose tolerance applied
