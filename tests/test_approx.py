"""F82-tint and Gulbrandsen's parametrisation against their published definitions."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import fresnel_fit as ff
from helpers import reference

MU_BAR = 1 / 7
METALS = {"gold": (0.47, 2.4), "aluminium": (0.958, 6.69), "chromium": (3.18, 3.33)}


def _f82_published(mu, f0, tint):
    """OpenPBR / Adobe Standard Material, written out as published."""
    schlick = lambda m: f0 + (1 - f0) * (1 - m) ** 5  # noqa: E731
    a = schlick(MU_BAR) * (1 - tint) / (MU_BAR * (1 - MU_BAR) ** 6)
    return schlick(mu) - a * mu * (1 - mu) ** 6


def test_f82_matches_its_published_form_and_limits():
    mu = np.linspace(0, 1, 101)
    for f0, tint in [(0.04, 0.9), (0.95, 0.7), (0.5, 1.2), (1.0, 0.0)]:
        ours = np.asarray(ff.schlick_f82(jnp.asarray(mu), jnp.float64(f0), jnp.float64(tint)))
        np.testing.assert_allclose(ours, _f82_published(mu, f0, tint), rtol=1e-13, atol=1e-15)
        assert ours[0] == 1.0 and ours[-1] == pytest.approx(f0, abs=1e-15)
    # tint = 1 is Schlick exactly
    np.testing.assert_array_equal(
        np.asarray(ff.schlick_f82(jnp.asarray(mu), 0.3, 1.0)), np.asarray(ff.schlick(mu, 0.3))
    )


@pytest.mark.parametrize("name", list(METALS))
def test_f82_tint_from_nk_makes_it_exact_at_mu_bar(name):
    n, k = METALS[name]
    f0 = ff.f0_from_ior(jnp.float64(n), k)
    tint = ff.f82_tint_from_nk(jnp.float64(n), k)
    value = float(ff.schlick_f82(jnp.float64(MU_BAR), f0, tint))
    assert value == pytest.approx(reference(MU_BAR, n, k, 1.0), rel=1e-13)
    assert 0 < float(tint) < 1  # metals dip below Schlick near grazing


def test_gulbrandsen_closed_form_ends():
    """g = 0: n = n_max, k = 0. g = 1: n = n_min, k = 2 sqrt(r) / (1 + r) (eqs. 3-6)."""
    r = jnp.linspace(0.0, 0.99, 34)
    n0, k0 = ff.gulbrandsen_nk(r, 0.0)
    n1, k1 = ff.gulbrandsen_nk(r, 1.0)
    s = np.sqrt(np.asarray(r))
    np.testing.assert_allclose(n0, (1 + s) / (1 - s), rtol=1e-12)
    np.testing.assert_array_equal(k0, 0.0)
    np.testing.assert_allclose(n1, (1 - r) / (1 + r), rtol=1e-12)
    np.testing.assert_allclose(k1, 2 * s / (1 + np.asarray(r)), rtol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, 0.995), st.floats(0.0, 1.0))
def test_gulbrandsen_round_trip(r, g):
    n, k = ff.gulbrandsen_nk(jnp.float64(r), jnp.float64(g))
    assert float(ff.f0_from_ior(n, k)) == pytest.approx(r, abs=1e-12)
    r2, g2 = ff.gulbrandsen_rg(n, k)
    assert float(r2) == pytest.approx(r, abs=1e-12)
    if r > 1e-6:  # at r = 0 every g gives (1, 0)
        assert float(g2) == pytest.approx(g, abs=1e-6)


@settings(max_examples=200, deadline=None)
@given(st.floats(0.01, 20.0), st.floats(0.0, 20.0))
def test_gulbrandsen_rg_is_in_the_unit_square_and_inverts(n, k):
    r, g = ff.gulbrandsen_rg(jnp.float64(n), jnp.float64(k))
    assert 0 <= float(r) < 1 and float(g) >= 0
    n_min = (1 - float(r)) / (1 + float(r))
    assert (float(g) <= 1 + 1e-12) == (n >= n_min * (1 - 1e-12))  # g > 1 below the family
    n2, k2 = ff.gulbrandsen_nk(r, g)
    assert float(n2) == pytest.approx(n, rel=1e-6, abs=1e-9)
    assert float(k2) == pytest.approx(k, rel=1e-6, abs=1e-5)


def test_domains_give_nan():
    assert np.isnan(ff.schlick_f82(0.5, 1.1, 0.9)) and np.isnan(ff.schlick_f82(0.5, 0.5, -0.1))
    for r, g in [(-0.1, 0.5), (1.0, 0.5), (0.5, -0.1), (0.5, 3.0)]:
        assert all(np.isnan(x) for x in ff.gulbrandsen_nk(r, g))
    assert all(np.isnan(x) for x in ff.gulbrandsen_rg(-1.0, 1.0))
    assert np.isnan(ff.f82_tint_from_nk(1.5, -1.0))


def test_gradients_are_finite_at_the_edges():
    grad_f82 = jax.grad(ff.schlick_f82, argnums=(0, 1, 2))
    for mu, f0, tint in [(0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (MU_BAR, 0.5, 0.5)]:
        assert all(np.isfinite(g) for g in grad_f82(mu, f0, tint))
    grad_nk = jax.jacfwd(lambda x: jnp.stack(ff.gulbrandsen_nk(x[0], x[1])))
    grad_rg = jax.jacfwd(lambda x: jnp.stack(ff.gulbrandsen_rg(x[0], x[1])))
    for r, g in [(0.0, 0.0), (0.0, 1.0), (0.5, 0.0), (0.5, 1.0), (0.99, 0.5)]:
        assert np.all(np.isfinite(grad_nk(jnp.array([r, g]))))
    for n, k in [(1.0, 0.0), (0.2, 3.0), (1.5, 0.0)]:
        assert np.all(np.isfinite(grad_rg(jnp.array([n, k]))))
    assert np.isfinite(jax.grad(ff.f82_tint_from_nk, argnums=(0, 1))(1.5, 0.0)).all()


def test_dtype_follows_inputs_and_vmaps():
    c = jnp.linspace(0, 1, 5, dtype=jnp.float32)
    assert ff.schlick_f82(c, 0.9, 0.8).dtype == jnp.float32
    assert ff.gulbrandsen_nk(jnp.float32(0.9), 0.5)[0].dtype == jnp.float32
    tints = jax.vmap(ff.f82_tint_from_nk)(jnp.array([0.47, 3.18]), jnp.array([2.4, 3.33]))
    assert tints.shape == (2,)
