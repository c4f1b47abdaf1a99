"""ff.solve: one curve's fit as a pure function, under jax.jit, jax.vmap and jax.grad."""

import jax
import jax.numpy as jnp
import numpy as np

import fresnel_fit as ff

THETA = jnp.linspace(0.0, 85.0, 18)
COS = jnp.cos(jnp.radians(THETA))
SIGMA = 1e-3


def _noisy(n, k, seed):
    rng = np.random.default_rng(seed)
    return ff.conductor(COS, n, k) + jnp.asarray(rng.normal(0.0, SIGMA, THETA.size))


def test_solve_under_jit_and_vmap_gives_the_fits_answer():
    curves = jnp.stack([_noisy(0.338, 2.549, 1), _noisy(1.5, 0.0, 2), _noisy(0.958, 6.69, 3)])
    jitted = jax.jit(jax.vmap(lambda r: ff.solve(ff.CONDUCTOR, THETA, r, sigma=SIGMA)))
    solved = jitted(curves)
    fit = ff.fit_nk(np.asarray(THETA), np.asarray(curves), sigma=SIGMA)
    np.testing.assert_allclose(solved.values, fit.values, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(solved.stderr, fit.stderr, rtol=1e-5)
    np.testing.assert_allclose(solved.chi2_dof, fit.chi2_dof, rtol=1e-7)


def test_gradients_of_the_fitted_index_with_respect_to_the_data_match_finite_differences():
    """Through optimistix's implicit adjoint: d(n, k)/dR and d(n, k)/d sigma at the
    solution, against central differences of re-solved fits."""
    r = _noisy(0.338, 2.549, 4)
    sigma = jnp.full(THETA.size, SIGMA)

    @jax.jit
    def values(r, sigma):
        return ff.solve(ff.CONDUCTOR, THETA, r, sigma=sigma).values

    d_r, d_sigma = jax.jit(jax.jacobian(values, argnums=(0, 1)))(r, sigma)
    assert d_r.shape == (2, THETA.size) and bool(jnp.all(jnp.isfinite(d_r)))
    for j in (0, 15):
        for grad, h, bump in ((d_r, 1e-6, True), (d_sigma, 2e-6, False)):
            e = jnp.zeros(THETA.size).at[j].set(h)
            if bump:
                fd = (values(r + e, sigma) - values(r - e, sigma)) / (2 * h)
            else:
                fd = (values(r, sigma + e) - values(r, sigma - e)) / (2 * h)
            np.testing.assert_allclose(grad[:, j], fd, rtol=2e-3, atol=1e-4 * np.abs(fd).max())
    # the data pull the fit: raising R at normal incidence raises F0, so n + k moves
    assert float(jnp.abs(d_r[:, 0]).max()) > 0.01


def test_solve_finds_the_better_twin_where_the_first_start_misleads():
    """Near-normal water: the best scored start may sit in the twin's basin; solve also
    solves from every other basin and from the twin, and keeps the least chi-squared."""
    theta = jnp.linspace(0.0, 20.0, 11)
    c = jnp.cos(jnp.radians(theta))
    rng = np.random.default_rng(7)
    r = ff.dielectric(c, 1.333) + jnp.asarray(rng.normal(0.0, SIGMA, theta.size))
    sol = jax.jit(lambda r: ff.solve(ff.DIELECTRIC, theta, r, sigma=SIGMA))(r)
    fit = ff.fit_ior(np.asarray(theta), np.asarray(r), sigma=SIGMA)
    np.testing.assert_allclose(sol.values, fit.values, rtol=1e-7)
    twins = [a["n"] for a in fit.alternatives]  # one curve: a list
    assert fit.ambiguous and any(abs(t * float(fit["n"]) - 1) < 0.02 for t in twins)
