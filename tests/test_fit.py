"""Fitting: recovery of noise-free parameters, calibrated error bars, batches, flags."""

import dataclasses
import functools
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fresnel_fit as ff

THETA = np.arange(0.0, 90.0, 1.0)
COS = np.cos(np.radians(THETA))
METALS = {
    "gold": (0.338, 2.549),
    "silver": (0.059, 3.32),
    "aluminium": (0.958, 6.69),
    "chromium": (3.18, 3.33),
    "gold 450 nm": (1.49, 1.91),
}
DIELECTRICS = {"water": 1.333, "glass": 1.5168, "diamond": 2.417}


def _curves(n, k, n_i=1.0, polarization="unpolarized"):
    if polarization == "sp":
        return np.stack(
            [np.asarray(ff.conductor(COS, n, k, n_i=n_i, polarization=p)) for p in ("s", "p")]
        )
    return np.asarray(ff.conductor(COS, n, k, n_i=n_i, polarization=polarization))


@pytest.mark.parametrize("polarization", ["unpolarized", "s", "p", "sp"])
def test_noise_free_nk_recovered_to_1e_8(polarization):
    truth = np.array(list(METALS.values()))
    r = np.stack([_curves(n, k, polarization=polarization) for n, k in truth])
    fit = ff.fit_nk(THETA, r, polarization=polarization)
    assert fit.converged.all(), fit.message
    np.testing.assert_allclose(fit.values, truth, rtol=1e-8)


@pytest.mark.parametrize("polarization", ["unpolarized", "sp"])
def test_noise_free_ior_recovered_to_1e_8_from_either_side(polarization):
    n = np.array(list(DIELECTRICS.values()))
    r = np.stack([_curves(x, 0.0, polarization=polarization) for x in n])
    fit = ff.fit_ior(THETA, r, polarization=polarization)
    np.testing.assert_allclose(fit["n"], n, rtol=1e-8)
    # light inside the medium meeting air: total internal reflection beyond the critical angle
    r = np.stack([_curves(1.0, 0.0, n_i=x, polarization=polarization) for x in n])
    fit = ff.fit_ior(THETA, r, n_i=n, polarization=polarization)
    assert fit.converged.all()
    np.testing.assert_allclose(fit["n"], 1.0, rtol=1e-8)


def test_noise_free_f0_recovered_to_1e_10():
    f0 = np.array([0.0, 0.02, 0.04, 0.5, 0.95, 1.0])
    r = f0[:, None] + (1 - f0[:, None]) * (1 - COS) ** 5
    fit = ff.fit_f0(THETA, r)
    assert fit.converged.all()
    np.testing.assert_allclose(fit["f0"], f0, rtol=0, atol=1e-10)


@pytest.mark.parametrize("model", ["nk", "ior"])
def test_the_steps_do_not_depend_on_the_units_of_sigma(model):
    """sigma only weighs the residuals: a million-fold smaller sigma scales chi-squared, not
    the minimum, so the solver takes the same steps to the same point. (Its starting damping
    had been relative to the largest diagonal of J^T J, which scales with 1 / sigma**2:
    gold took 6 steps at sigma 1e-3 and 81 at 1e-9.)"""
    fit = ff.fit_nk if model == "nk" else ff.fit_ior
    truth = (0.424, 2.47) if model == "nk" else (1.5, 0.0)
    r = _curves(*truth) + np.random.default_rng(3).normal(0, 1e-9, THETA.size)
    coarse, fine = fit(THETA, r, sigma=1e-3), fit(THETA, r, sigma=1e-9)
    assert coarse.converged and fine.converged
    assert int(fine.num_steps) == int(coarse.num_steps) <= 6
    np.testing.assert_allclose(fine.values, coarse.values, rtol=1e-9)
    np.testing.assert_allclose(fine.stderr, 1e-6 * coarse.stderr, rtol=1e-2)


def test_dielectric_data_fitted_as_conductor_converge_to_k_zero():
    r = np.stack([_curves(x, 0.0) for x in DIELECTRICS.values()])
    fit = ff.fit_nk(THETA, r)
    assert fit.converged.all() and (fit.num_steps < 30).all(), fit.num_steps
    np.testing.assert_allclose(fit["n"], list(DIELECTRICS.values()), rtol=1e-8)
    assert np.all(fit["k"] ** 2 <= 1e-12)  # R depends on k**2 here: no effect above 1e-12


def test_noisy_dielectric_data_give_k_compatible_with_zero():
    rng = np.random.default_rng(11)
    r = _curves(1.5168, 0.0) + rng.normal(0, 1e-3, (100, THETA.size))
    fit = ff.fit_nk(THETA, r, sigma=1e-3)
    assert fit.converged.all() and (fit.num_steps < 60).all()
    assert np.mean(fit["k"] == 0) > 0.3  # the bound is reached exactly, not crawled towards
    # the error bar of k near 0 is the k of a one-sigma rise of kappa = k**2: finite, and
    # kappa (in which R is regular) is within 2 sigma of 0 as often as a one-sided normal
    # variable is (97.7 %)
    k, err = fit["k"], fit.error("k")
    assert np.all(np.isfinite(err)) and np.all(err > 0)
    sigma_kappa = (k + err) ** 2 - k**2
    assert np.mean(k**2 <= 2 * sigma_kappa) > 0.93


def _coverage(fit, truth):
    z = np.abs(fit.values - truth) / fit.stderr
    return np.mean(z < 1, axis=0), np.mean(z < 2, axis=0)


@pytest.mark.parametrize("weighted", [True, False])
def test_error_bars_are_calibrated(weighted):
    rng = np.random.default_rng(7)
    replicates, sigma = 300, 1e-3
    n, k = METALS["gold"]
    r = _curves(n, k) + rng.normal(0, sigma, (replicates, THETA.size))
    fit = ff.fit_nk(THETA, r, sigma=sigma if weighted else None)
    assert fit.converged.all()
    one, two = _coverage(fit, np.array([n, k]))
    assert np.all(np.abs(one - 0.68) <= 0.07), one
    assert np.all(np.abs(two - 0.95) <= 0.04), two
    r = _curves(1.5168, 0.0) + rng.normal(0, sigma, (replicates, THETA.size))
    fit = ff.fit_ior(THETA, r, sigma=sigma if weighted else None)
    one, two = _coverage(fit, np.array([1.5168]))
    assert np.all(np.abs(one - 0.68) <= 0.07), one
    assert np.all(np.abs(two - 0.95) <= 0.04), two
    if weighted:
        assert abs(np.mean(fit.chi2_dof) - 1) < 0.05


def test_one_bad_member_never_fails_the_batch():
    good = _curves(0.338, 2.549)
    r = np.stack([good, good, good])
    r[1, 5] = np.nan
    theta = np.stack([THETA, THETA, THETA])
    theta[2, 3] = 95.0
    fit = ff.fit_nk(theta, r)
    assert fit.converged.tolist() == [True, False, False]
    assert fit.message[1] == "not fitted: non-finite theta_deg or R"
    assert fit.message[2] == "not fitted: theta_deg outside [0, 90]"
    assert np.isnan(fit.values[1:]).all()
    np.testing.assert_allclose(fit.values[0], [0.338, 2.549], rtol=1e-8)


def test_single_bad_curve_raises_naming_the_problem():
    with pytest.raises(ValueError, match="non-finite"):
        ff.fit_ior(THETA, np.full(THETA.shape, np.nan))
    with pytest.raises(ValueError, match="sigma"):
        ff.fit_ior(THETA, _curves(1.5, 0.0), sigma=0.0)
    with pytest.raises(ValueError, match="n_i"):
        ff.fit_ior(THETA, _curves(1.5, 0.0), n_i=-1.0)
    with pytest.raises(ValueError, match="polarization"):
        ff.fit_nk(THETA, _curves(1.5, 0.0), polarization="x")
    with pytest.raises(ValueError, match="fewer points"):
        ff.fit_nk(THETA[:1], _curves(1.5, 0.0)[:1])


def test_parameters_that_do_not_match_the_data_are_named():
    r = np.stack([_curves(1.5, 0.0)] * 3)
    with pytest.raises(ValueError, match=r"^n_i: shape \(2,\) does not match"):
        ff.fit_ior(THETA, r, n_i=[1.0, 1.33])
    with pytest.raises(ValueError, match=r"^sigma: shape \(3,\) does not match"):
        ff.fit_ior(THETA, r, sigma=[1e-3, 1e-3, 1e-3])
    with pytest.raises(ValueError, match="do not match"):
        ff.fit_ior(THETA[:-1], r)
    fit = ff.fit_ior(THETA, r, n_i=[1.0, 1.0, 1.33])  # one per curve is fine
    np.testing.assert_allclose(fit["n"][:2], 1.5, rtol=1e-8)


@pytest.mark.parametrize(
    ("keywords", "error", "match"),
    [
        ({"R": None}, ValueError, r"^R: expected numbers, got None$"),
        ({"fixed": ["k"]}, TypeError, r"^fixed: expected \{name: value\}, got \['k'\]$"),
        ({"start": [1.5, 0.1]}, TypeError, r"^start: expected \{name: value\}"),
        ({"bounds": [("n", (1, 2))]}, TypeError, r"^bounds: expected \{name: \(lower, upper\)\}"),
        ({"groups": [0]}, ValueError, r"^groups: labels curves for shared=; give shared="),
        ({"bounds": {"scale": (0.9, 1.1)}}, ValueError, r"scale is fitted only with free_scale"),
    ],
)
def test_options_of_the_wrong_kind_are_refused_in_one_line(keywords, error, match):
    """Never an IndexError from inside, nor an option ignored without a word."""
    arguments = {"R": _curves(1.5, 0.0), **keywords}
    with pytest.raises(error, match=match):
        ff.fit(ff.CONDUCTOR, THETA, **arguments)


def test_bounds_on_a_freed_scale_hold_it():
    """A 10 % low scale fitted within (0.95, 1.05) stops on the bound and says so."""
    r = 0.9 * _curves(1.5, 0.0)
    fit = ff.fit(ff.DIELECTRIC, THETA, r, free_scale=True, bounds={"scale": (0.95, 1.05)})
    free = ff.fit(ff.DIELECTRIC, THETA, r, free_scale=True)
    np.testing.assert_allclose(free["scale"], 0.9, rtol=1e-6)
    assert 0.95 - 1e-9 <= fit["scale"] <= 0.95 + 1e-6
    assert fit.flagged and "rests on a bound" in str(fit.reason)


def test_a_single_curve_fits_as_it_does_inside_a_batch():
    """One curve runs its own (unvmapped) program; it agrees with the batched one.

    The two programs round differently, so the solver's ftol test (1e-10 of the loss) can
    end them a step apart: the same minimum to a small fraction of the error bar, and the
    same loss to far better than ftol.
    """
    rng = np.random.default_rng(8)
    r = np.stack([_curves(*metal) for metal in METALS.values()])
    r = r + rng.normal(0, 1e-3, r.shape)
    batch = ff.fit_nk(THETA, r, sigma=1e-3)
    for i in range(len(r)):
        alone = ff.fit_nk(THETA, r[i], sigma=1e-3)
        assert np.all(np.abs(alone.values - batch.values[i]) <= 1e-4 * batch.stderr[i])
        np.testing.assert_allclose(alone.chi2_dof, batch.chi2_dof[i], rtol=1e-10)
        np.testing.assert_allclose(alone.stderr, batch.stderr[i], rtol=1e-6)
        assert alone.converged  # step counts may differ: rounding decides the last steps


def test_scalar_inputs_as_numbers_or_as_arrays_give_the_same_fit():
    """Python numbers take a shorter path through the input checks than arrays do: the same
    fit, to the bit, and the same errors for bad values."""
    rng = np.random.default_rng(5)
    curve = _curves(0.338, 2.549) + rng.normal(0, 1e-3, THETA.size)
    numbers = ff.fit_nk(THETA, curve, sigma=1e-3, n_i=1.0)
    for sigma, n_i in ((np.full(THETA.size, 1e-3), np.asarray(1.0)), (np.float64(1e-3), 1)):
        arrays = ff.fit_nk(THETA, curve, sigma=sigma, n_i=n_i)
        for name in ("values", "stderr", "covariance", "rms", "chi2_dof", "num_steps"):
            np.testing.assert_array_equal(getattr(arrays, name), getattr(numbers, name))
    for bad in (0.0, -1.0, np.nan, np.array([0.0])):
        with pytest.raises(
            ValueError, match=r"^n_i: the incident index must be a finite number > 0"
        ):
            ff.fit_nk(THETA, curve, n_i=bad)
    for bad in (0.0, np.nan, np.zeros(THETA.size)):
        with pytest.raises(ValueError, match=r"^sigma: every value must be > 0"):
            ff.fit_nk(THETA, curve, sigma=bad)
    for bad in (1.5, -0.1, np.nan):
        with pytest.raises(ValueError, match=r"^f90: must lie in \[0, 1\]"):
            ff.fit_f0(THETA, curve, f90=bad)


def test_the_fit_programs_xla_options_do_not_change_the_answers(monkeypatch):
    """The fit programs are compiled with non-default XLA options on CPU (faster to
    compile); the same programs compiled with XLA's defaults give the same fits."""
    from fresnel_fit import _compile
    from fresnel_fit.fit import _batch

    assert _compile.options(_compile.FIT_OPTIONS) or jax.default_backend() != "cpu"
    rng = np.random.default_rng(9)
    curves = np.stack([_curves(0.338, 2.549), _curves(1.5, 0.0)])
    curves = curves + rng.normal(0, 1e-3, curves.shape)
    ours = ff.fit_nk(THETA, curves, sigma=1e-3)
    monkeypatch.setattr(_compile, "options", lambda extra=None: {})
    _batch._program.cache_clear()
    default = ff.fit_nk(THETA, curves, sigma=1e-3)
    _batch._program.cache_clear()
    # The same minimum, to the solver's tolerance (rounding differs, so the last step does):
    # far inside the 1e-8 of the noise-free recovery tests.
    np.testing.assert_allclose(ours.values, default.values, rtol=1e-8)
    np.testing.assert_allclose(ours.stderr, default.stderr, rtol=1e-6)
    assert np.all(ours.num_steps > 0)
    np.testing.assert_allclose(ours.values[0], [0.338, 2.549], rtol=2e-2)


@pytest.mark.parametrize("batch", [False, True])
def test_the_deferred_start_gives_the_fits_of_an_evaluated_start(batch):
    """The default solver evaluates the start in its first iteration (deferred_start): the
    same fits, steps and error bars as with the start evaluated in init."""
    rng = np.random.default_rng(4)
    curves = np.stack(
        [_curves(n, k) for n, k in ((0.338, 2.549), (1.5, 0.0), (0.958, 6.69), (2.4, 0.3))]
    )
    curves = curves + rng.normal(0, 1e-3, curves.shape)
    eager = ff.SmallLevenbergMarquardt(rtol=1e-10, atol=1e-10)
    for curve in [curves] if batch else curves:
        deferred_fit = ff.fit_nk(THETA, curve, sigma=1e-3)
        eager_fit = ff.fit_nk(THETA, curve, sigma=1e-3, solver=eager)
        np.testing.assert_array_equal(deferred_fit.num_steps, eager_fit.num_steps)
        assert np.all(deferred_fit.num_steps > 0) and np.all(deferred_fit.converged)
        np.testing.assert_allclose(deferred_fit.values, eager_fit.values, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(deferred_fit.stderr, eager_fit.stderr, rtol=1e-6)


def test_an_xla_that_refuses_the_options_gets_its_defaults(monkeypatch):
    """The one-curve, batch and joint (shared-parameter) programs alike."""
    from fresnel_fit import _compile
    from fresnel_fit.fit import _batch, _shared

    monkeypatch.setattr(_compile, "options", lambda extra=None: {"xla_no_such_option": True})
    # programs of their own for this test, leaving the other tests' compiled ones cached
    for module, name in (
        (_batch, "_program"),
        (_shared, "_joint_program"),
        (_shared, "_summary_program"),
    ):
        monkeypatch.setattr(module, name, functools.lru_cache(getattr(module, name).__wrapped__))
    fit = ff.fit_ior(THETA[::3], _curves(1.5, 0.0)[::3])
    np.testing.assert_allclose(fit["n"], 1.5, rtol=1e-8)
    two = np.stack([_curves(1.5, 0.0)[::3], _curves(1.5, 0.0)[::3] * 0.97])
    shared = ff.fit_ior(THETA[::3], two, free_scale=True, shared=("n",))
    np.testing.assert_allclose(shared["n"], 1.5, rtol=1e-8)
    np.testing.assert_allclose(shared["scale"], [1.0, 0.97], rtol=1e-8)


def test_near_normal_angles_are_flagged_not_reported_as_precise():
    rng = np.random.default_rng(3)
    near = THETA < 15
    r = _curves(0.338, 2.549)[near] + rng.normal(0, 1e-3, (20, near.sum()))
    fit = ff.fit_nk(THETA[near], r, sigma=1e-3)
    assert fit.poorly_determined.all()
    full = ff.fit_nk(
        THETA, _curves(0.338, 2.549) + rng.normal(0, 1e-3, (20, THETA.size)), sigma=1e-3
    )
    assert not full.poorly_determined.any()


def test_result_fields_and_records():
    fit = ff.fit_nk(THETA, _curves(0.338, 2.549) + 1e-3 * np.sin(THETA), sigma=1e-3)
    assert fit.names == ("n", "k") and fit.values.shape == (2,)
    assert fit.covariance.shape == fit.correlation.shape == (2, 2)
    np.testing.assert_allclose(np.diag(fit.correlation), 1.0)
    np.testing.assert_allclose(np.sqrt(np.diag(fit.covariance)), fit.stderr)
    (record,) = fit.records()
    assert {"n", "k", "n_stderr", "k_stderr", "rms", "converged", "num_steps"} <= set(record)
    assert jax.tree_util.tree_leaves(fit)  # a pytree
    with pytest.raises(KeyError, match="f0"):
        fit["f0"]
    # Built without the dataclass's __init__ (FitResult._of), it is the object __init__ makes:
    # the same fields, frozen, a pytree that round-trips.
    fields = {f.name: getattr(fit, f.name) for f in dataclasses.fields(fit)}
    assert vars(ff.FitResult(**fields)).keys() == vars(fit).keys()
    with pytest.raises(dataclasses.FrozenInstanceError):
        fit.rms = np.array(0.0)  # type: ignore[misc]
    leaves, tree = jax.tree_util.tree_flatten(fit)
    again = jax.tree_util.tree_unflatten(tree, leaves)
    assert again.model == fit.model and np.array_equal(again.values, fit.values)


def test_fits_leave_the_callers_precision_alone():
    code = (
        "import jax, numpy as np, fresnel_fit as ff; "
        "t = np.linspace(0, 80, 30); "
        "f = ff.fit_ior(t, np.asarray(ff.dielectric(np.cos(np.radians(t)), 1.5))); "
        "assert not jax.config.jax_enable_x64; assert abs(f['n'] - 1.5) < 1e-6; "
        "print(f.values.dtype)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "float64"


def test_chunks_and_rounds_give_the_same_fits(monkeypatch):
    """Large batches run in fixed-size chunks, and slow curves resume in later rounds."""
    from fresnel_fit.fit import _batch

    rng = np.random.default_rng(5)
    truth = np.array(list(METALS.values()) * 5 + [(x, 0.0) for x in DIELECTRICS.values()] * 3)
    r = np.stack([_curves(n, k) for n, k in truth]) + rng.normal(0, 1e-3, (len(truth), THETA.size))
    whole = ff.fit_nk(THETA, r, sigma=1e-3)
    monkeypatch.setattr(_batch, "CHUNK", 8)
    monkeypatch.setattr(_batch, "ROUND_STEPS", 1)
    chunked = ff.fit_nk(THETA, r, sigma=1e-3)
    assert whole.converged.all() and chunked.converged.all()
    assert (chunked.num_steps > 1 + 2).any()  # some needed a third round (caps 1, 2, 4, ...)
    np.testing.assert_allclose(chunked.values, whole.values, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(chunked.stderr, whole.stderr, rtol=1e-5, atol=1e-9)


def _numpy_conductor(c, n, k):
    index = complex(n, k)
    root = np.sqrt(index * index - (1 - c * c))
    r_s = (c - root) / (c + root)
    r_p = (index * index * c - root) / (index * index * c + root)
    return 0.5 * (np.abs(r_s) ** 2 + np.abs(r_p) ** 2)


@pytest.mark.parametrize("solver", ["default", "optimistix LM"])
def test_error_bars_match_an_independent_jacobian(solver):
    """stderr = sqrt(diag((J^T J)^-1)) sigma, with J by central differences of numpy's model.

    The default solver's errors come from its own final state; other solvers' from a fresh
    Jacobian. Both must agree with the independent one.
    """
    import optimistix as optx

    rng = np.random.default_rng(11)
    r = _curves(0.338, 2.549) + rng.normal(0, 1e-3, THETA.size)
    kwargs = {} if solver == "default" else {"solver": optx.LevenbergMarquardt(1e-12, 1e-12)}
    fit = ff.fit_nk(THETA, r, sigma=1e-3, **kwargs)
    n, k = fit.values
    h = 1e-6
    jac = (
        np.stack(
            [
                (_numpy_conductor(COS, n + h, k) - _numpy_conductor(COS, n - h, k)) / (2 * h),
                (_numpy_conductor(COS, n, k + h) - _numpy_conductor(COS, n, k - h)) / (2 * h),
            ],
            axis=-1,
        )
        / 1e-3
    )
    expected = np.sqrt(np.diag(np.linalg.inv(jac.T @ jac)))
    np.testing.assert_allclose(fit.stderr, expected, rtol=2e-3)
    residual = (_numpy_conductor(COS, n, k) - r) / 1e-3
    np.testing.assert_allclose(fit.chi2_dof, residual @ residual / (THETA.size - 2), rtol=1e-8)


def test_exact_data_without_sigma_are_exactly_determined_not_flagged():
    # the mean of s and p, the form fits evaluate (ff.dielectric's one quotient rounds
    # differently): the residuals are exactly 0, so the error bar is exactly 0
    r_s, r_p = (np.asarray(ff.dielectric(COS, 1.5, polarization=p)) for p in ("s", "p"))
    r = 0.5 * (r_s + r_p)
    fit = ff.fit_ior(THETA, r)
    assert fit.stderr[0] < 1e-12 and fit.condition == 1.0 and not fit.poorly_determined
    np.testing.assert_array_equal(fit.correlation, [[1.0]])


def test_ill_conditioned_fits_stop_in_the_valley_instead_of_crawling():
    """Near-normal data: n and k trade off along a long, flat valley. The loose loss
    tolerance for ill-conditioned J^T J stops the crawl far sooner, at chi-squared values
    that a solver left to crawl (1000 steps, no loose tolerance) lowers by a statistically
    meaningless amount, and the fits stay flagged as poorly determined."""
    rng = np.random.default_rng(2)
    near = THETA < 15
    r = _curves(0.338, 2.549)[near] + rng.normal(0, 1e-3, (20, near.sum()))
    default = ff.fit_nk(THETA[near], r, sigma=1e-3)
    strict = ff.fit_nk(
        THETA[near],
        r,
        sigma=1e-3,
        max_steps=1000,
        solver=ff.SmallLevenbergMarquardt(rtol=1e-10, atol=1e-10, ill_conditioned=np.inf),
    )
    assert 3 * default.num_steps.sum() < strict.num_steps.sum()
    assert default.poorly_determined.all() and strict.poorly_determined.all()
    assert default.converged.mean() > 0.9  # the crawl would reach 256 steps for half of them
    excess = (default.chi2_dof - strict.chi2_dof) * (default.num_points - 2)
    assert np.median(excess) < 0.1  # Delta chi2 = 1 is a one-sigma change


@pytest.mark.parametrize("deferred_start", [False, True])
def test_a_capped_solve_resumes_to_the_uncapped_answer(deferred_start):
    """The solver's step_cap option stops a solve as a step limit; resuming from where it
    stopped, with the damping it ended with, reaches the uncapped solve's answer. With
    deferred_start, optimistix counts the evaluation of the start as one more step."""
    import optimistix as optx

    curve = jnp.asarray(_curves(0.958, 6.69))  # aluminium: a few steps from the grid
    cos = jnp.asarray(COS)

    def residuals(z, _):
        return ff.conductor(cos, jnp.exp(z[0]), jnp.sqrt(jnp.maximum(z[1], 0.0))) - curve

    solver = ff.SmallLevenbergMarquardt(rtol=1e-10, atol=1e-10, deferred_start=deferred_start)
    start = jnp.array([0.0, 4.0])  # (log n, k**2) = (1, 2)
    lower = {"lower_bound": jnp.array([-jnp.inf, 0.0])}
    with jax.enable_x64(True):
        start, lower["lower_bound"] = start.astype(float), lower["lower_bound"].astype(float)
        whole = optx.least_squares(residuals, solver, start, options=lower, throw=False)
        capped = optx.least_squares(
            residuals, solver, start, options={**lower, "step_cap": 2}, throw=False
        )
        resumed = optx.least_squares(
            residuals,
            solver,
            capped.value,
            options={**lower, "damping": capped.state.damping},
            throw=False,
        )
    assert capped.result == optx.RESULTS.nonlinear_max_steps_reached
    assert capped.state.steps == 2 and whole.state.steps > 2
    assert capped.stats["num_steps"] == capped.state.steps + deferred_start
    assert whole.result == optx.RESULTS.successful == resumed.result
    np.testing.assert_allclose(resumed.value, whole.value, rtol=1e-9)
    np.testing.assert_allclose(np.exp(whole.value[0]), 0.958, rtol=1e-8)


@pytest.mark.parametrize("polarization", ["unpolarized", "s", "p", "sp"])
def test_the_coarse_conductor_that_scores_starts_agrees_with_the_exact_one(polarization):
    theta = np.linspace(0.0, 90.0, 31)
    c = np.cos(np.radians(theta))
    with jax.enable_x64(True):
        for n_i in (1.0, 1.33, 1.5):
            grid = n_i * ff.CONDUCTOR.grid()  # as the starts are scored: candidates minor
            params = {"n": jnp.asarray(grid[:, 0]), "k": jnp.asarray(grid[:, 1])}
            coarse = np.asarray(ff.CONDUCTOR.score(c[:, None], params, n_i, polarization))
            exact = ff.CONDUCTOR.reflectance(c[:, None], params, jnp.asarray(n_i), polarization)
            assert coarse.shape == np.shape(exact)
            assert np.max(np.abs(coarse - np.asarray(exact))) < 1e-9


def test_a_fit_stops_at_its_minimum_instead_of_doubling_the_damping():
    """At the minimum a trial step changes the loss by rounding only, and is often rejected
    (the loss comes out a hair larger). MINPACK's ftol test, taken whether or not the step
    was accepted, ends the solve there; requiring an accepted step instead doubles the
    damping, step after step, until the step falls below rtol."""
    import optimistix as optx

    a = np.linspace(1.0, 2.0, 50)
    b = (-1.0) ** np.arange(50)
    b = b - a * (a @ b) / (a @ a)  # residuals at the minimum y = 1, orthogonal to J = a
    start = 1.0 + 1e-8  # a Gauss-Newton step of 1e-8: far above rtol, far below the noise

    def residuals(y, _):
        # Anywhere but the start the residuals read 1e-13 larger: rounding, modelled.
        bump = jnp.where(y[0] == start, 1.0, 1.0 + 1e-13)
        return a * (y[0] - 1.0) + b * bump

    with jax.enable_x64(True):
        solver = ff.SmallLevenbergMarquardt(rtol=1e-10, atol=1e-10)
        sol = optx.least_squares(residuals, solver, jnp.array([start]), max_steps=50, throw=False)
        assert sol.result == optx.RESULTS.successful
        assert int(sol.state.steps) == 1
        assert float(sol.value[0]) == start  # the rejected step is not taken


def test_the_solvers_cheap_ill_conditioning_test_agrees_with_the_condition_number():
    from fresnel_fit.fit._solver import _ill_conditioned, _scaled_condition, diagonal

    rng = np.random.default_rng(3)
    with jax.enable_x64(True):
        for _ in range(300):
            scale = np.exp(rng.uniform(-10, 10, 2))
            corr = 1 - 10.0 ** rng.uniform(-9, 0)  # up to 1 - 1e-9, either side of 1e6
            a = np.array([[1, corr], [corr, 1]]) * np.sqrt(np.outer(scale, scale))
            a = jnp.asarray(a)
            assert bool(_ill_conditioned(a, 1e6)) == bool(_scaled_condition(a) > 1e6)
            assert np.array_equal(diagonal(a), np.diagonal(a))
        for a in ([[0.0, 0.0], [0.0, 1.0]], [[0.0, 1e-3], [1e-3, 1.0]], [[4.0, 2.0], [2.0, 1.0]]):
            a = jnp.asarray(a)
            assert bool(_ill_conditioned(a, 1e6)) == bool(_scaled_condition(a) > 1e6)


def test_newtons_decrement_matches_a_linear_solve_and_is_infinite_where_singular():
    from fresnel_fit.fit._solver import _decrement

    rng = np.random.default_rng(5)
    with jax.enable_x64(True):
        for p in (1, 2, 3):
            for _ in range(50):
                j = rng.normal(size=(10, p)) * np.exp(rng.uniform(-3, 3, p))
                a, g = j.T @ j, rng.normal(size=p)
                want = 0.5 * g @ np.linalg.solve(a, g)
                got = float(_decrement(jnp.asarray(a), jnp.asarray(g)))
                assert got == pytest.approx(want, rel=1e-9)
            singular = np.zeros((p, p))
            singular[0, 0] = 1.0  # rank 1: singular for p > 1
            if p == 1:
                singular[0, 0] = 0.0
            assert float(_decrement(jnp.asarray(singular), jnp.ones(p))) == np.inf
        # J^T J of two parameters that trade off exactly, with its determinant rounded below
        # zero: a negative "decrement" would pass any stopping test.
        rounded = jnp.asarray([[1.0, 1.0 + 1e-12], [1.0 + 1e-12, 1.0]])
        assert float(_decrement(rounded, jnp.asarray([1.0, -1.0]))) == np.inf


def test_a_fit_that_has_converged_does_not_take_a_step_to_confirm_it():
    """Undamped, a linear least-squares problem is solved by one Gauss-Newton step; Newton's
    decrement at the answer is rounding, so the solve ends after that step. Without the test
    it takes a second step whose only use is to show that nothing changes any more."""
    import optimistix as optx

    rng = np.random.default_rng(8)
    a = rng.normal(size=(40, 2))
    b = a @ np.array([0.3, -1.2]) + 1e-3 * rng.normal(size=40)

    def residuals(y, _):
        return a @ y - b

    with jax.enable_x64(True):
        solver = ff.SmallLevenbergMarquardt(rtol=1e-10, atol=1e-10, initial_damping=0.0)
        sol = optx.least_squares(residuals, solver, jnp.zeros(2), max_steps=50, throw=False)
        assert sol.result == optx.RESULTS.successful
        assert int(sol.state.steps) == 1
        want = np.linalg.lstsq(a, b, rcond=None)[0]
        np.testing.assert_allclose(np.asarray(sol.value), want, rtol=1e-12)


@pytest.mark.parametrize("fit_name", ["fit_ior", "fit_nk"])
def test_indices_are_fitted_relative_to_n_i_and_scaled_after(fit_name):
    """The reflectance depends on the index only through n / n_i, so the fits solve for
    the relative index and scale it by n_i afterwards: the same curve fitted from a medium
    of index 1.5 gives 1.5 times the values and error bars of the fit from vacuum (to
    rounding: the starts scale with n_i), with the same steps and flags."""
    rng = np.random.default_rng(4)
    curve = _curves(0.338 / 1.5, 2.549 / 1.5) + rng.normal(0, 1e-3, THETA.size)
    fit = getattr(ff, fit_name)
    vacuum = fit(THETA, curve, sigma=1e-3)
    medium = fit(THETA, curve, sigma=1e-3, n_i=1.5)
    np.testing.assert_allclose(medium.values, 1.5 * vacuum.values, rtol=1e-10)
    np.testing.assert_allclose(medium.stderr, 1.5 * vacuum.stderr, rtol=1e-7)
    np.testing.assert_allclose(medium.covariance, (1.5 * 1.5) * vacuum.covariance, rtol=1e-7)
    for name in ("correlation", "rms", "chi2_dof", "condition"):
        np.testing.assert_allclose(getattr(medium, name), getattr(vacuum, name), rtol=1e-7)
    for name in ("num_steps", "converged", "misfit", "ambiguous", "poorly_determined"):
        np.testing.assert_array_equal(getattr(medium, name), getattr(vacuum, name), name)
    if fit_name == "fit_nk":  # and the scaled fit is the fit: the truth, seen from n_i = 1.5
        np.testing.assert_allclose(medium.values, [0.338, 2.549], rtol=2e-2)


def test_bad_members_of_a_batch_stop_at_their_first_step():
    """A curve with bad data gets zero weights (its residuals and gradient vanish): it costs
    the batch one step, and is reported with its problem."""
    good = _curves(0.338, 2.549)
    r = np.stack([good, good, good])
    r[1, 5] = np.nan
    theta = np.stack([THETA, THETA, THETA])
    theta[2, 3] = 95.0
    fit = ff.fit_nk(theta, r)
    assert fit.num_steps[0] > 1 and (fit.num_steps[1:] <= 1).all(), fit.num_steps
    assert list(fit.message[1:]) == [
        "not fitted: non-finite theta_deg or R",
        "not fitted: theta_deg outside [0, 90]",
    ]
    assert fit.converged[0] and not fit.converged[1:].any()
