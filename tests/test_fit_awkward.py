"""Issue 19's awkward data, through the API: every example gives the right answer or an
honest flag (``misfit``, ``ambiguous``, ``poorly_determined``, or an error), never a
confident wrong answer.

Truths come from the package's own exact model (``ff.conductor``, which is ``dielectric``
at k = 0) and the library's measured indices; every noise draw is seeded. "Right" means
every parameter within 3 standard errors of the truth (a parameter on its bound, k = 0, may
instead lie below its 95 % upper limit). "Flagged" means misfit, ambiguous, poorly
determined or not converged.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import jax
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fresnel_fit as ff

SIGMA = 1e-3
FULL = np.arange(0.0, 90.0, 2.0)  # 0, 2, ..., 88 degrees: the 45 angles of data/synthetic
NEAR = np.arange(0.0, 21.0, 1.0)  # near normal: 0-20 degrees, 21 angles
TIR = np.arange(0.0, 90.0, 5.0)  # 0, 5, ..., 85 degrees: 18 angles
METAL_ANGLES = np.linspace(1.0, 14.0, 8)  # the near-normal metal: 8 angles, 1-14 deg

# Library values (ff.materials, Johnson & Christy for the metals, Malitson for silica,
# Hale & Querry for water; water's k of 2e-9 is dropped: a dielectric).
GOLD_550 = ff.materials.load("gold").at(550.0)  # (0.4241, 2.4721)
SILICA_550 = ff.materials.load("fused silica").at(550.0)[0]  # 1.4599
WATER = ff.materials.load("water").at(589.0)[0]  # 1.3324
CHROMIUM_450 = ff.materials.load("chromium").at(450.0)  # (2.323, 3.135)
GLASS = ff.materials.load("bk7").at(587.6)[0]  # N-BK7 at the helium d line: 1.5168
# TiO2 is not in the library: rutile, ordinary ray, at 450 nm from DeVore's dispersion
# formula (J. R. DeVore, JOSA 41, 416 (1951)): n**2 = 5.913 + 0.2441 / (lambda**2 - 0.0803),
# lambda in um; 2.8126.
TIO2_450 = math.sqrt(5.913 + 0.2441 / (0.45**2 - 0.0803))
NEAR_NORMAL_METAL = (1.33, 6.03)  # the example, literal
SILVER_LIKE = (0.062, 7.35)  # the example (sigma 0.029), literal

# name: (n, k, angles, sigma, seed) of the near-normal examples. Chromium's sigma of 0.01
# and the metal's 0.003 are those of the error bars (6.87 +- 0.045, 29.18 +- 0.23);
# the seeds are ones on which today's fits give the issue's wrong answers (see the tests'
# comments), except the metal's: today's fits flag it poorly determined.
NEAR_NORMAL = {
    "water": (WATER, 0.0, NEAR, SIGMA, 30),
    "tio2": (TIO2_450, 0.0, NEAR, SIGMA, 31),
    "chromium": (*CHROMIUM_450, NEAR, 0.01, 30),
    "metal": (*NEAR_NORMAL_METAL, METAL_ANGLES, 0.003, 33),
}


# --- data ----------------------------------------------------------------------------------
def reflectance(theta_deg, n, k=0.0, n_i=1.0):
    """The exact unpolarised reflectance from the package's own model, in float64."""
    with jax.enable_x64(True):
        c = np.cos(np.radians(np.asarray(theta_deg, dtype=np.float64)))
        return np.asarray(ff.conductor(c, n, k, n_i=n_i))


def noisy(theta_deg, n, k=0.0, *, seed, n_i=1.0, sigma=SIGMA, scale=1.0, replicates=None):
    """``scale * R + N(0, sigma)``, seeded; ``replicates`` curves stacked on a leading axis."""
    rng = np.random.default_rng(seed)
    r = scale * reflectance(theta_deg, n, k, n_i)
    shape = r.shape if replicates is None else (replicates, *r.shape)
    return r + rng.normal(0.0, sigma, shape)


def scale_error_data():
    """Gold at 550 nm and fused silica, full range, every R times 0.97 (the issue's 3 %)."""
    gold = noisy(FULL, *GOLD_550, seed=1, scale=0.97)
    silica = noisy(FULL, SILICA_550, seed=2, scale=0.97)
    return gold, silica


def near_normal_data(name):
    """(theta, R, sigma) of a near-normal example."""
    n, k, theta, sigma, seed = NEAR_NORMAL[name]
    return theta, noisy(theta, n, k, seed=seed, sigma=sigma), sigma


def padded_pair(theta, r, mate_theta, mate_r, *, first=True, pad_theta=0.0, pad_r=0.0):
    """Two curves (both at ``SIGMA``) on one angle axis, the shorter padded with points of
    ``sigma = inf`` at ``pad_theta``, ``pad_r``; returns the arrays and the first's row."""
    length = max(theta.size, mate_theta.size)
    th = np.full((2, length), pad_theta)
    rr = np.full((2, length), pad_r)
    sg = np.full((2, length), np.inf)
    i, j = (0, 1) if first else (1, 0)
    th[i, : theta.size], rr[i, : theta.size], sg[i, : theta.size] = theta, r, SIGMA
    th[j, : mate_theta.size], rr[j, : mate_theta.size] = mate_theta, mate_r
    sg[j, : mate_theta.size] = SIGMA
    return th, rr, sg, i


def batch_data():
    """Water at 0-20 degrees, and a full-range glass curve to share its batch."""
    water = noisy(NEAR, WATER, seed=3)
    glass = noisy(FULL, GLASS, seed=4)
    return water, glass


def tir_examples():
    """name: (n, n_i, R) for glass -> air and air -> a medium of index 0.165, 18 angles."""
    return {
        "glass->air": (1.0, 1.5, noisy(TIR, 1.0, n_i=1.5, seed=5)),
        "air->0.165": (0.165, 1.0, noisy(TIR, 0.165, seed=6)),
    }


def random_tir_curves(count=50):
    """Half glass-like -> air (n = 1, n_i in [1.2, 2]), half air -> n in [0.1, 0.9]."""
    rng = np.random.default_rng(19)
    half = count // 2
    n_i = np.concatenate([rng.uniform(1.2, 2.0, half), np.ones(count - half)])
    n = np.concatenate([np.ones(half), rng.uniform(0.1, 0.9, count - half)])
    r = np.stack([reflectance(TIR, a, 0.0, b) for a, b in zip(n, n_i, strict=True)])
    return n, n_i, r + rng.normal(0.0, SIGMA, r.shape)


def few_angle_data(m, replicates=8):
    """Silver-like data at m angles from 30 to 80 degrees, sigma 0.029 (the issue's)."""
    theta = np.linspace(30.0, 80.0, m)
    return theta, noisy(theta, *SILVER_LIKE, seed=40 + m, sigma=0.029, replicates=replicates)


def k_zero_data(replicates=20):
    """Noisy full-range glass: k consistent with 0."""
    return noisy(FULL, GLASS, seed=7, replicates=replicates)


# --- judging -------------------------------------------------------------------------------
def flagged(fit):
    """Where a fit says that it is not to be read as a precise answer."""
    return (
        np.asarray(fit.misfit)
        | np.asarray(fit.ambiguous)
        | np.asarray(fit.poorly_determined)
        | ~np.asarray(fit.converged)
    )


def _upper(fit, name):
    try:
        return np.asarray(fit.upper_limit(name))
    except (KeyError, ValueError):  # a parameter that cannot have one
        return np.full(np.shape(fit[name]), np.nan)


def right(fit, truth, sigmas=3.0):
    """Every parameter of ``truth`` within ``sigmas`` standard errors of its true value
    (a true value on the bound 0 may instead lie below the 95 % upper limit)."""
    ok = np.ones(np.shape(fit.rms), dtype=bool)
    for name, value in truth.items():
        close = np.abs(fit[name] - value) <= sigmas * fit.error(name)
        on_bound = np.asarray(value) == 0.0
        if on_bound.any():
            upper = _upper(fit, name)
            close |= on_bound & np.isfinite(upper) & (upper >= value)
        ok &= close
    return ok


def record_right(record, truth, sigmas=3.0):
    """``right`` for a record (one dict of ``records()`` / ``fit_measurements``)."""
    for name, value in truth.items():
        if name not in record:
            return False
        err = record.get(f"{name}_stderr")
        err = np.nan if err is None else err
        close = abs(record[name] - value) <= sigmas * err
        upper = record.get(f"{name}_upper_95")
        if value == 0.0 and upper is not None and np.isfinite(upper):
            close = close or upper >= value
        if not close:
            return False
    return True


def record_flagged(record):
    return bool(
        record["misfit"]
        or record["ambiguous"]
        or record["poorly_determined"]
        or not record["converged"]
    )


def alternatives(fit, index=()):
    """The list of alternative minima of one curve (``index`` into the batch)."""
    if isinstance(fit.alternatives, list):  # a single curve's
        return list(fit.alternatives)
    alts = np.asarray(fit.alternatives, dtype=object)[index]
    if isinstance(alts, np.ndarray):  # a 0-d object array holding the list
        alts = alts.item()
    return list(alts)


def write_csv(path, theta, r, sigma=None, n_i=None):
    """A measurement file holding exactly these floats (repr round-trips)."""
    lines = ["# written by tests/test_fit_awkward.py"]
    if n_i is not None:
        lines.append(f"# n_i={n_i!r}")
    lines.append("theta_deg,R" + (",sigma" if sigma is not None else ""))
    for i, (t, x) in enumerate(zip(theta, r, strict=True)):
        row = f"{float(t)!r},{float(x)!r}"
        if sigma is not None:
            row += f",{float(np.broadcast_to(sigma, np.shape(theta))[i])!r}"
        lines.append(row)
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)


# --- a 3 % detector normalisation error ----------------------------------------------------
def test_a_3_percent_scale_error_is_a_misfit_not_a_confident_answer():
    # Today: gold n = 0.5437 +- 0.0022 (truth 0.4241), silica 1.4332 +- 0.0010 (truth
    # 1.4599), chi2/dof 20 and 30, converged and unflagged.
    gold, silica = scale_error_data()
    for fit in (ff.fit_nk(FULL, gold, sigma=SIGMA), ff.fit_ior(FULL, silica, sigma=SIGMA)):
        assert bool(fit.misfit), (fit.values, fit.chi2_dof)
        assert fit.p_value < 1e-3 and fit.chi2_dof > 5  # today's fits: chi2/dof 20, 30


def test_free_scale_recovers_the_truth_and_the_scale():
    # An independent fit of these data with a free scale: within 1 sigma of the truth
    # (scale 0.9693 +- 0.0010, 0.9706 +- 0.0008), p = 0.72 and 0.60.
    gold, silica = scale_error_data()
    fits = {
        "gold": (
            ff.fit_nk(FULL, gold, sigma=SIGMA, free_scale=True),
            dict(zip("nk", GOLD_550, strict=True)),
        ),
        "silica": (ff.fit_ior(FULL, silica, sigma=SIGMA, free_scale=True), {"n": SILICA_550}),
    }
    for name, (fit, truth) in fits.items():
        assert "scale" in fit.names, name
        assert right(fit, {**truth, "scale": 0.97}), (name, fit.values, fit.stderr)
        assert abs(fit["scale"] - 0.97) <= 3 * fit.error("scale")
        assert not fit.misfit and fit.converged, (name, fit.chi2_dof)
        # an independent multi-start fit of these data: correlation condition number 503
        # (gold), 3.9 (silica), below the 1e3 of poorly_determined
        assert not fit.poorly_determined, (name, fit.reason)
        (record,) = fit.records()
        assert record["scale"] == pytest.approx(float(fit["scale"]))
        assert record["scale_stderr"] == pytest.approx(float(fit.error("scale")))


def test_a_misfit_suggests_a_free_scale_only_where_the_scale_is_held():
    """A dielectric model for gold data misfits with and without a free scale; only the
    fit whose scale was held is told to free it."""
    gold, _ = scale_error_data()
    held = ff.fit_ior(FULL, gold, sigma=SIGMA)
    free = ff.fit_ior(FULL, gold, sigma=SIGMA, free_scale=True)
    assert held.misfit and free.misfit
    assert "a free scale (free_scale=True" in str(held.reason)
    assert "free scale" not in str(free.reason) and "another model" in str(free.reason)


# --- score tests of the nuisance parameters -------------------------------------------------
METAL = (0.5, 2.5)  # a metal whose n and k absorb most of a detector's scale
METAL_ANGLES_WIDE = np.linspace(5.0, 80.0, 25)


def test_a_scale_error_that_n_and_k_absorb_is_still_a_misfit():
    """25 angles of a metal read 3 % high: n and k absorb most of it, leaving chi2/dof near
    1.9 (p ~ 0.006, not a misfit by chi2) with n 34 sigma from the truth in half the
    replicates. The score test of a free scale finds what they cannot mimic: at most 10 %
    of the replicates pass unflagged."""
    r = noisy(METAL_ANGLES_WIDE, *METAL, seed=40, scale=1.03, replicates=40)
    fit = ff.fit_nk(METAL_ANGLES_WIDE, r, sigma=SIGMA)
    assert np.mean(fit.flagged) >= 0.9, fit.reason
    assert np.mean(fit.p_value < 1e-3) < 0.7  # chi2 alone flags about half
    named = [str(x) for x in np.asarray(fit.reason)[fit.misfit & (fit.p_value >= 1e-3)]]
    assert named and all(x.startswith("a free scale") for x in named), named
    # freeing the scale as told gives fits that are right or flagged
    freed = ff.fit_nk(METAL_ANGLES_WIDE, r, sigma=SIGMA, free_scale=True)
    z = np.abs(freed["n"] - METAL[0]) / freed.error("n")
    assert np.all(freed.flagged | (z < 4)), (freed["n"], freed.error("n"))


def _gains(reason):
    """The chi2 gains a reason's score tests give, in its order (scale first)."""
    found = re.search(r"would lower chi2 by ([0-9.e+]+)(?: or ([0-9.e+]+))? ", str(reason))
    assert found, reason
    return [float(g) for g in found.groups() if g is not None]


@pytest.mark.parametrize("error", ["scale", "offset"])
def test_the_score_tests_predict_what_refitting_gains(error):
    """Glass read 0.5 % high or 0.3 degrees off: each score test's first-order gain within
    10 % of the chi2 that refitting with that nuisance free gains. For glass the two
    errors look alike (gains within 1 of each other), and the reason says the data cannot
    tell which."""
    r = noisy(
        FULL + (0.3 if error == "offset" else 0.0),
        SILICA_550,
        seed=41,
        scale=1.005 if error == "scale" else 1.0,
    )
    held = ff.fit_ior(FULL, r, sigma=SIGMA)
    chi2 = held.chi2_dof * (FULL.size - 1)
    refits = [
        chi2 - ff.fit_ior(FULL, r, sigma=SIGMA, **{option: True}).chi2_dof * (FULL.size - 2)
        for option in ("free_scale", "free_theta_offset")
    ]
    assert min(refits) > 20 and held.misfit
    assert _gains(held.reason) == pytest.approx(refits, rel=0.1)
    assert "these data cannot tell which" in str(held.reason)
    remedy = str(held.reason).split("try ")[1]
    assert "a free angle offset (free_theta_offset=True" in remedy and "a free scale (" in remedy


@pytest.mark.parametrize("offset", [0.3, -0.3])
def test_with_grazing_measured_the_offset_test_is_one_sided(offset):
    """With 90 degrees measured a free offset can only be negative (no light reflects past
    grazing): glass read 0.3 degrees low has no offset gain to claim, and refitting with the
    offset free gains nothing; read 0.3 degrees high, the test's gain is refitting's."""
    theta = np.append(FULL, 90.0)
    clean = ff.dielectric(np.cos(np.radians(np.clip(theta + offset, 0.0, 90.0))), SILICA_550)
    r = np.asarray(clean) + np.random.default_rng(41).normal(0.0, SIGMA, theta.size)
    held = ff.fit_ior(theta, r, sigma=SIGMA)
    free = ff.fit_ior(theta, r, sigma=SIGMA, free_theta_offset=True)
    refit = held.chi2_dof * (theta.size - 1) - free.chi2_dof * (theta.size - 2)
    evidence, _, remedy = str(held.reason).partition("; try ")
    assert held.misfit
    if offset > 0:
        assert refit < 1 and "angle offset would" not in evidence
        assert "free_theta_offset" not in remedy, remedy
    else:
        assert refit > 100 and "angle offset would" in evidence
        assert _gains(held.reason)[-1] == pytest.approx(refit, rel=0.1)


def test_a_held_offset_is_tested_from_where_it_is_held():
    """Glass read 0.8 degrees off, fitted with the offset held at 0.5: the offset's test
    starts from the held offset, and its gain is what freeing the offset gains."""
    clean = ff.dielectric(np.cos(np.radians(FULL + 0.8)), SILICA_550)
    r = np.asarray(clean) + np.random.default_rng(43).normal(0.0, SIGMA, FULL.size)
    held = ff.fit_ior(FULL, r, sigma=SIGMA, free_theta_offset=True, fixed={"theta_offset_deg": 0.5})
    free = ff.fit_ior(FULL, r, sigma=SIGMA, free_theta_offset=True)
    refit = held.chi2_dof * (FULL.size - 1) - free.chi2_dof * (FULL.size - 2)
    assert held.misfit and refit > 50 and "a free angle offset would" in str(held.reason)
    assert _gains(held.reason)[-1] == pytest.approx(refit, rel=0.1)
    # the remedy releases the held offset; it does not repeat the flag already given
    assert "theta_offset_deg is held: leave it out of fixed=" in str(held.reason)
    assert "free_theta_offset=True" not in str(held.reason)


def test_an_offset_held_below_grazing_is_tested_both_ways():
    """Glass measured to 90 degrees with no offset, fitted with the offset held at -0.3: the
    measured angles reach 89.7 degrees, so the offset's move back up to 0 is inside the box,
    and the test's gain is what freeing the offset gains."""
    theta = np.append(FULL, 90.0)
    clean = ff.dielectric(np.cos(np.radians(theta)), SILICA_550)
    r = np.asarray(clean) + np.random.default_rng(47).normal(0.0, SIGMA, theta.size)
    held = ff.fit_ior(
        theta, r, sigma=SIGMA, free_theta_offset=True, fixed={"theta_offset_deg": -0.3}
    )
    free = ff.fit_ior(theta, r, sigma=SIGMA, free_theta_offset=True)
    refit = held.chi2_dof * (theta.size - 1) - free.chi2_dof * (theta.size - 2)
    assert held.misfit and refit > 50 and "a free angle offset would" in str(held.reason)
    assert _gains(held.reason)[-1] == pytest.approx(refit, rel=0.1)


def test_the_score_tests_rarely_flag_right_models():
    """Right models, right sigma: 200 replicates each of gold and silica, unflagged by the
    score tests (two more tests at p < 1e-3: about 0.4 % expected) in at most 1.5 %."""
    for n, k in (GOLD_550, (SILICA_550, 0.0)):
        r = noisy(FULL, n, k, seed=43, replicates=200)
        fit = ff.fit_nk(FULL, r, sigma=SIGMA)
        scored = ["score test" in str(x) for x in np.asarray(fit.reason)]
        assert np.mean(scored) <= 0.015, (n, k, np.mean(scored))


def test_the_score_tests_quick_decision_is_the_exact_one():
    """The comparison with chi2(1)'s critical value that spares most fits the p-values
    decides as the p-values do, with sigma (chi2) and without (F), on either side."""
    from types import SimpleNamespace

    from fresnel_fit.fit._api import MISFIT_P, _nuisance_misfit, nuisance_p

    rng = np.random.default_rng(7)
    rows = 20_000
    dof = rng.integers(1, 200, rows).astype(float)
    sse = dof * rng.uniform(0.2, 3.0, rows) * 10.0 ** rng.uniform(-8, 0, rows)
    gain = np.column_stack([sse * rng.uniform(0, 1.2, rows), rng.exponential(8.0, rows)])
    gain[rng.uniform(size=(rows, 2)) < 0.05] = np.nan  # already free
    solution = SimpleNamespace(
        nuisance_gain=gain,
        sse=sse,
        dof=dof,
        chi2_dof=np.where(rng.uniform(size=rows) < 0.5, sse / dof, np.nan),
        rms=np.sqrt(sse / (dof + 2)),
    )
    exact = np.any(nuisance_p(solution) < MISFIT_P, axis=-1)
    assert 0.05 < exact.mean() < 0.95
    np.testing.assert_array_equal(_nuisance_misfit(solution), exact)
    quiet = SimpleNamespace(
        **{**vars(solution), "nuisance_gain": np.minimum(gain, 1e-9 * sse[:, None])}
    )
    assert not _nuisance_misfit(quiet).any()


@pytest.mark.parametrize("rank", [1, 2, 3])
def test_the_score_tests_project_off_the_span_of_a_singular_jacobian(rank):
    """A dispersion model's coefficients all move one n at one curve: J of rank 1 in three
    columns. The projection is that onto J's span (numpy's least squares), not the noise
    of inverting a singular matrix (it had flagged the shipped glass's Cauchy fit)."""
    from fresnel_fit.fit._one import _eliminated

    rng = np.random.default_rng(rank)
    basis = rng.normal(size=(40, rank))
    j = basis @ rng.normal(size=(rank, 3))  # three columns spanning `rank` directions
    a, r = rng.normal(size=(40, 2)), rng.normal(size=40)
    columns = np.column_stack([j, a, r])
    got = np.asarray(_eliminated(jax.numpy.asarray(columns.T @ columns), np.zeros(3, bool)))
    off = lambda v: v - basis @ np.linalg.lstsq(basis, v, rcond=None)[0]  # noqa: E731
    expected = np.column_stack([off(a), off(r)])
    np.testing.assert_allclose(got, expected.T @ expected, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize(
    ("kappa_variance", "k_error"),
    [(-1e-3, np.inf), (np.nan, np.inf), (np.inf, np.inf), (0.0, 0.0), (4e-4, 0.02**0.5)],
)
def test_a_variance_of_k_squared_that_rounding_broke_is_no_error_bar(kappa_variance, k_error):
    """Near normal incidence n, k and a free scale trade off so closely that the inverse
    normal matrix can come out with a variance of kappa = k**2 below 0. That had become an
    error bar of exactly 0 ("k = 0.000000000000 +- 0" from the shipped near-normal gold at
    650 nm, batched with its file's other curves); it is none (inf), as for n and the scale.
    A usable variance at k = 0 gives sqrt(sigma_kappa), the rise of k for one sigma of
    kappa."""
    from fresnel_fit.fit._model import CONDUCTOR
    from fresnel_fit.fit._one import Setup, _square_to_value

    setup = Setup(CONDUCTOR, ("n", "k"), "unpolarized", None, 10)
    covariance = np.array([[1e-4, 0.0], [0.0, kappa_variance]])
    got = np.asarray(_square_to_value(setup, jax.numpy.array([1.5, 0.0]), covariance))
    variance = got[1, 1]
    error = np.sqrt(variance) if variance >= 0 else np.inf  # the summary's rule
    assert error == pytest.approx(k_error, rel=1e-12)
    assert got[0, 0] == 1e-4


@pytest.mark.parametrize(
    ("effect", "words", "not_words"),
    [
        ((True, True), "parameters trade off", "no effect"),  # the inverse broke
        ((True, False), "no effect", "trade off"),  # k has no effect: inf is its error bar
    ],
)
def test_an_infinite_error_bar_says_whether_its_parameter_has_an_effect(effect, words, not_words):
    """An infinite error bar of a parameter that has an effect comes of an inverse that
    trade-offs broke (n, k and a scale near normal): the reason says they trade off, not
    that a parameter has no effect on the data, as it had for every infinite error bar."""
    from fresnel_fit.fit._model import CONDUCTOR
    from fresnel_fit.fit._one import VAGUE, Setup, _vague

    setup = Setup(CONDUCTOR, ("n", "k"), "unpolarized", None, 10)
    j = jax.numpy
    values, stderr = j.array([1.5, 0.1]), j.array([0.01, j.inf])
    fit = (j.array(10.0), j.array(20), j.array(18), 2)  # condition, points, dof, charged
    bits = int(_vague(setup, values, stderr, j.array(effect), *fit))
    reason = "; ".join(text for bit, text in enumerate(VAGUE) if bits >> bit & 1)
    assert words in reason and not_words not in reason, reason


def test_a_lower_bound_above_zero_of_a_square_parameter_is_a_bound_like_any_other():
    """k >= 0 at 0 is an upper limit; k held at a user's bound of 2.53 (truth 2.5) or 0.05
    (truth 0) rests on a bound, flagged, with no upper limit."""
    metal = noisy(FULL, *GOLD_550, seed=44)
    fit = ff.fit_nk(FULL, metal, sigma=SIGMA, bounds={"k": (GOLD_550[1] + 0.03, 5.0)})
    assert fit.poorly_determined and "rests on a bound" in str(fit.reason)
    glass = noisy(FULL, SILICA_550, seed=45)
    fit = ff.fit_nk(FULL, glass, sigma=SIGMA, bounds={"k": (0.05, 3.0)})
    assert fit.poorly_determined and "rests on a bound" in str(fit.reason)
    assert np.isnan(fit.upper_limit("k"))
    free = ff.fit_nk(FULL, glass, sigma=SIGMA)
    assert not free.flagged and np.isfinite(free.upper_limit("k"))


# --- near-normal data ----------------------------------------------------------------------
@pytest.mark.parametrize("name", list(NEAR_NORMAL))
def test_near_normal_fits_are_right_or_flagged(name):
    # Today (fit_ior, unflagged): water n = 0.7485 (its twin; 88 % of 300 draws land there),
    # TiO2 0.3690 +- 0.0002 (chi2/dof 294) for 2.81. fit_nk flags all four poorly determined.
    n, k, *_ = NEAR_NORMAL[name]
    theta, r, sigma = near_normal_data(name)
    fits = {"fit_nk": (ff.fit_nk(theta, r, sigma=sigma), {"n": n, "k": k})}
    if k == 0.0:
        fits["fit_ior"] = (ff.fit_ior(theta, r, sigma=sigma), {"n": n})
    for how, (fit, truth) in fits.items():
        assert right(fit, truth) or flagged(fit), (how, fit.values, fit.stderr, fit.reason)


def test_near_normal_water_is_ambiguous_with_its_twin():
    # Near normal incidence R depends on n almost only through ((n - n_i) / (n + n_i))**2,
    # the same for n and n_i**2 / n: an independent fit puts the twin's minimum within
    # delta chi2 = 0.4 of the truth's (noise-free), far inside the 4 of `ambiguous`.
    # Today: n = 0.7485 +- 0.0011, converged, unflagged.
    theta, r, sigma = near_normal_data("water")
    fit = ff.fit_ior(theta, r, sigma=sigma)
    assert fit.ambiguous, (fit["n"], fit.chi2_dof)
    alts = alternatives(fit)
    best = float(fit["n"])
    twins = [a for a in alts if abs(a["n"] - 1.0 / best) < 0.01 / best]  # n_i = 1
    assert twins, (best, alts)
    chi2_best = float(fit.chi2_dof) * (int(fit.num_points) - 1)
    assert all(-1e-6 <= a["chi2"] - chi2_best < 4 for a in alts), (chi2_best, alts)
    # one of the two is the truth
    assert min(abs(best - WATER), abs(twins[0]["n"] - WATER)) < 0.01
    # the record says so too
    (record,) = fit.records()
    assert record["ambiguous"] is True and len(record["alternatives"]) == len(alts)


def test_near_normal_tio2_finds_the_index_not_its_twin():
    # The twin 1/2.81 misses these angles by delta chi2 = 5600 (an independent fit, noise
    # free): a fit that searches both sides of n = n_i finds 2.81 and has nothing to be
    # ambiguous about. Today: 0.3690 +- 0.0002, chi2/dof 294, unflagged.
    theta, r, sigma = near_normal_data("tio2")
    fit = ff.fit_ior(theta, r, sigma=sigma)
    assert right(fit, {"n": TIO2_450}) and not fit.ambiguous, (fit["n"], fit.chi2_dof)
    assert not fit.misfit


@pytest.mark.parametrize("name", ["chromium", "metal"])
def test_auto_never_reports_a_confident_dielectric_for_a_near_normal_metal(tmp_path, name):
    # Today, chromium at 450 nm (sigma 0.01): the conductor fit ends on k = 0, so auto
    # reports "dielectric n = 6.937 +- 0.046", unflagged. A conductor fits these data at
    # least as well as any dielectric (the dielectric is the conductor at k = 0).
    n, k, *_ = NEAR_NORMAL[name]
    theta, r, sigma = near_normal_data(name)
    data = ff.read_measurements(write_csv(tmp_path / f"{name}.csv", theta, r, sigma))
    (record,) = ff.fit_measurements([data], model="auto")
    assert record["model"] != "dielectric" or record["ambiguous"], record
    if record["model"] == "conductor":
        assert record_right(record, {"n": n, "k": k}) or record_flagged(record), record
    assert record["reason"], record  # auto says why it chose


def test_auto_gives_no_upper_limit_where_fixing_k_at_zero_is_excluded():
    """Glass (n = 1.2) seen from n_i = 1.5, past its critical angle: the upper limit's
    parabola in k**2 can call k consistent with 0 where the dielectric's fit, the exact
    profile at k = 0, raises chi2 by more than 4. auto then chooses the conductor and had
    printed "k < 7.67e-05 (95 %)" beside "fixing k = 0 raises chi-squared by 4.38 (> 4)"."""
    theta = np.arange(0.0, 89.1, 3.0)
    truth = np.asarray(ff.dielectric(np.cos(np.radians(theta)), 1.2, n_i=1.5))
    rng = np.random.default_rng(4)
    curves = tuple(
        ff.io.Curve(theta, truth + rng.normal(0, 1e-3, theta.size), np.full(theta.size, 1e-3),
                    None, np.arange(theta.size) + 2)
        for _ in range(40)
    )  # fmt: skip
    data = ff.Measurements("tir.csv", "unpolarized", 1.5, 1, curves)
    conductor = ff.fit_measurements([data], model="conductor")
    chosen = ff.fit_measurements([data], model="auto")
    excluded = [
        i for i, r in enumerate(chosen) if "raises chi-squared" in r["reason"]
    ]  # fmt: skip
    assert excluded  # the case occurs
    for i in excluded:
        assert chosen[i]["model"] == "conductor" and chosen[i].get("k_upper_95") is None
        # the conductor's own limit is the exact profile's there, so it gives none either
        assert conductor[i].get("k_upper_95") is None, conductor[i]


# --- batch independence --------------------------------------------------------------------
@pytest.mark.parametrize("fit_name", ["fit_ior", "fit_nk"])
def test_a_curve_fits_alone_as_it_does_in_a_padded_batch(fit_name):
    # Today (fit_ior): water alone n = 1.3312, beside the glass 0.7517, both "converged".
    fit = getattr(ff, fit_name)
    water, glass = batch_data()
    alone = fit(NEAR, water, sigma=SIGMA)
    theta, r, sigma, i = padded_pair(NEAR, water, FULL, glass)
    batch = fit(theta, r, sigma=sigma)
    _assert_same_fit(alone, batch, i)


def _assert_same_fit(alone, batch, i):
    if alone.poorly_determined:
        # Such a fit stops where its valley is flat to the data (the solver's loose ftol
        # there), and the sums over a longer, padded angle axis round differently: the
        # same point to a millionth of an error bar, not to the bit.
        atol = 1e-6 * np.nan_to_num(alone.stderr, nan=0.0, posinf=0.0)
        gap = np.abs(batch.values[i] - alone.values)
        assert np.all(gap <= 1e-12 * np.abs(alone.values) + atol), (gap, alone.stderr)
        np.testing.assert_allclose(batch.chi2_dof[i], alone.chi2_dof, rtol=1e-9)
    else:
        np.testing.assert_allclose(batch.values[i], alone.values, rtol=1e-12, atol=0)
        np.testing.assert_allclose(batch.chi2_dof[i], alone.chi2_dof, rtol=1e-12)
    np.testing.assert_allclose(batch.stderr[i], alone.stderr, rtol=1e-6, atol=0)
    assert int(batch.num_points[i]) == int(alone.num_points)  # padding is not data
    for flag in ("misfit", "ambiguous", "poorly_determined", "converged"):
        assert bool(getattr(batch, flag)[i]) == bool(getattr(alone, flag)), flag
    ours, theirs = alternatives(batch, i), alternatives(alone)
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs, strict=True):
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-12, err_msg=key)


@settings(
    max_examples=6,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    n=st.floats(0.3, 3.0),
    top=st.floats(10.0, 60.0),
    seed=st.integers(0, 2**31),
    mate=st.floats(1.3, 2.5),
    pad_theta=st.sampled_from([0.0, 45.0, 90.0]),
    pad_r=st.sampled_from([0.0, 0.5, 1.0]),
    first=st.booleans(),
    fit_name=st.sampled_from(["fit_ior", "fit_nk"]),
)
def test_batch_independence_property(n, top, seed, mate, pad_theta, pad_r, first, fit_name):
    """Whatever the curve, its batch-mate, its place in the batch and what the padding
    holds, a padded batch fits each curve as it fits alone (fixed shapes: 21 angles padded
    to 45, so that the examples share their compiled programs)."""
    fit = getattr(ff, fit_name)
    theta = np.linspace(0.0, top, NEAR.size)
    r = noisy(theta, n, seed=seed)
    alone = fit(theta, r, sigma=SIGMA)
    th, rr, sg, i = padded_pair(
        theta, r, FULL, noisy(FULL, mate, seed=seed + 1), first=first, pad_theta=pad_theta,
        pad_r=pad_r,
    )  # fmt: skip
    _assert_same_fit(alone, fit(th, rr, sigma=sg), i)


# --- total internal reflection -------------------------------------------------------------
@pytest.mark.parametrize("how", ["fit_nk", "fit_ior", "auto"])
@pytest.mark.parametrize("example", ["glass->air", "air->0.165"])
def test_total_internal_reflection_is_fitted_right_or_flagged_misfit(tmp_path, example, how):
    # Today (fit_nk, converged, unflagged): glass -> air n = 1.0148 +- 0.0003 after one
    # step, chi2/dof 191 (1.1 at the truth); air -> 0.165: n = 0.1839 +- 0.0004 after one
    # step, chi2/dof 2e4 (fit_ior: 0.1849, 1.9e4). An independent multi-start fit finds
    # both within 2 sigma of the truth, chi2/dof 1.08 and 1.01.
    n, n_i, r = tir_examples()[example]
    if how == "auto":
        data = ff.read_measurements(write_csv(tmp_path / "tir.csv", TIR, r, SIGMA, n_i=n_i))
        (record,) = ff.fit_measurements([data], model="auto")
        assert record["n_i"] == n_i
        truth = {"n": n, "k": 0.0} if record["model"] == "conductor" else {"n": n}
        if not record["misfit"]:  # then right, with a sane chi2/dof (16 dof)
            assert record_right(record, truth) and record["chi2_dof"] < 3, record
        return
    fit = getattr(ff, how)(TIR, r, n_i=n_i, sigma=SIGMA)
    truth = {"n": n, "k": 0.0} if how == "fit_nk" else {"n": n}
    if not fit.misfit:  # then right, with a sane chi2/dof (16 dof)
        assert right(fit, truth) and fit.chi2_dof < 3, (fit.values, fit.stderr, fit.chi2_dof)


def test_random_tir_curves_never_give_an_unflagged_bad_fit():
    # Today: 41 of these 50 fits are unflagged with chi2/dof > 10. An independent
    # multi-start fit finds every one of them within 3 sigma, chi2/dof < 3.
    n, n_i, r = random_tir_curves()
    fit = ff.fit_nk(np.broadcast_to(TIR, r.shape), r, n_i=n_i, sigma=SIGMA)
    bad = ~flagged(fit) & ~(fit.chi2_dof <= 10)
    assert not bad.any(), (
        f"{bad.sum()} of {(~flagged(fit)).sum()} unflagged fits have chi2/dof > 10: "
        f"n = {fit['n'][bad]}, truth {n[bad]}, n_i {n_i[bad]}"
    )
    # ... and the flags are not raised instead of fitting: most of them are found
    good = right(fit, {"n": n, "k": np.zeros_like(n)}) & ~fit.misfit
    assert good.mean() >= 0.8, f"{good.sum()} of {good.size} fits right and not misfit"


# --- few angles ----------------------------------------------------------------------------
@pytest.mark.parametrize("m", [3, 4, 5, 6])
def test_few_angle_fits_are_not_reported_as_precise(m):
    # Today: in 5 of these 32 draws of silver-like data (truth 0.062 + 7.35i, sigma 0.029)
    # n = 0.50001 +- 2e-5, k = 0 +- 1e-5, unflagged: n = sin 30 deg puts the first angle on
    # the kink of total internal reflection, and R = 1 beyond it.
    theta, r = few_angle_data(m)
    fit = ff.fit_nk(np.broadcast_to(theta, r.shape), r, sigma=0.029)
    # Fewer than 4 p = 8 points for p = 2: poorly determined by the count alone.
    assert fit.poorly_determined.all(), fit.reason
    for reason in np.asarray(fit.reason).ravel():
        assert "point" in str(reason).lower(), reason  # says why: too few points
    assert (right(fit, dict(zip("nk", SILVER_LIKE, strict=True))) | flagged(fit)).all()


def test_three_angle_dielectric_fit_is_poorly_determined():
    theta = np.array([10.0, 40.0, 70.0])
    fit = ff.fit_ior(theta, noisy(theta, GLASS, seed=8), sigma=SIGMA)
    assert fit.poorly_determined and "point" in str(fit.reason).lower(), fit.reason


# --- constant and absurd reflectance -------------------------------------------------------
def test_constant_reflectance_is_a_misfit_never_a_precise_k():
    # Today: R = 0.5 at the 18 angles gives k = 2.118 +- 0.020 (chi2/dof 540), converged,
    # unflagged. No index gives R = 0.5 at every angle (R -> 1 at grazing incidence).
    r = np.full(TIR.size, 0.5)
    for fit in (ff.fit_nk(TIR, r, sigma=SIGMA), ff.fit_ior(TIR, r, sigma=SIGMA)):
        assert fit.misfit or not fit.converged, (fit.values, fit.stderr, fit.chi2_dof)


def test_absurd_reflectance_is_an_error_or_a_misfit():
    # Today: R = 1e6 at every angle "converged", chi2/dof 1e18 (poorly determined).
    r = np.full(TIR.size, 1e6)
    for fit_name in ("fit_nk", "fit_ior"):
        try:
            fit = getattr(ff, fit_name)(TIR, r, sigma=SIGMA)
        except ValueError as error:
            assert "R" in str(error), error  # names the offending input
            continue
        assert fit.misfit or not fit.converged, (fit_name, fit.values, fit.chi2_dof)


# --- k consistent with 0 -------------------------------------------------------------------
def test_k_consistent_with_zero_is_an_upper_limit_from_the_profile_likelihood():
    # Today: k gets a symmetric error bar: draw 13 has k = 0.069 +- 0.016 (a "4 sigma"
    # absorption) where fixing k = 0 raises chi2 by 3.67 only.
    r = k_zero_data()
    free = ff.fit_nk(FULL, r, sigma=SIGMA)
    dielectric = ff.fit_ior(FULL, r, sigma=SIGMA)
    m = FULL.size
    # chi2 rise of fixing k at its bound: the dielectric fit against the free one
    rise = dielectric.chi2_dof * (m - 1) - free.chi2_dof * (m - 2)
    consistent = rise < 4
    assert consistent.sum() >= 15, rise  # a chi2(1) variable is below 4 in 95 % of draws
    upper = free.upper_limit("k")
    np.testing.assert_array_equal(np.asarray(free.k_upper_95), upper)
    assert np.all(np.isfinite(upper[consistent])) and np.all(
        upper[consistent] >= free["k"][consistent]
    )
    assert np.all(np.isnan(upper[~consistent]))
    assert np.all(upper[consistent] < 1.0)  # glass: a limit, not a value
    # the limit is where the profile chi2 has risen by 2.71 from the best fit (the engine
    # takes the profile's parabola in k**2: within 0.15 of 2.71, about 1 % in k)
    for i in np.flatnonzero(consistent)[:3]:
        held = ff.fit_nk(FULL, r[i], sigma=SIGMA, fixed={"k": float(upper[i])})
        delta = held.chi2_dof * (m - 1) - free.chi2_dof[i] * (m - 2)
        assert delta == pytest.approx(2.71, abs=0.15), (i, upper[i], delta)
    # a metal's k is far from its bound: no upper limit
    gold = ff.fit_nk(FULL, noisy(FULL, *GOLD_550, seed=9), sigma=SIGMA)
    assert np.isnan(gold.upper_limit("k")) and np.isfinite(gold.error("k"))
    for record, limit in zip(free.records(), upper, strict=True):
        assert "k_upper_95" in record
        if np.isfinite(limit):
            assert record["k_upper_95"] == pytest.approx(float(limit))


def _profile_limit(theta, r, n_i, free_scale=False):
    """The 95 % upper limit of k from chi2 profiled over n (and a scale, in closed form, as
    R is linear in it) by scipy (bounded scalar minimisation of numpy's Fresnel chi2 at each
    k, a root of the rise by brentq): independent of the library."""
    import scipy.optimize

    cos = np.cos(np.radians(theta)).astype(complex)

    def chi2(n, k):
        # unpolarised Fresnel in plain complex numpy, the root of Im >= 0 (decaying)
        eta = (n + 1j * k) / n_i
        g = np.sqrt(eta * eta - (1 - cos * cos))
        g = np.where(g.imag < 0, -g, g)
        rs, rp = (cos - g) / (cos + g), (eta * eta * cos - g) / (eta * eta * cos + g)
        model = 0.5 * (np.abs(rs) ** 2 + np.abs(rp) ** 2)
        scale = np.dot(model, r) / np.dot(model, model) if free_scale else 1.0
        return float(np.sum(((scale * model - r) / SIGMA) ** 2))

    def profile(k):
        return scipy.optimize.minimize_scalar(
            lambda n: chi2(n, k), bounds=(0.5, 1.5), method="bounded", options={"xatol": 1e-9}
        ).fun

    ks = np.geomspace(1e-7, 1e-2, 41)
    values = np.array([profile(k) for k in ks])
    least = min(profile(0.0), values.min())
    above = np.flatnonzero((values - least > 2.7055) & (ks > ks[np.argmin(values)]))[0]
    rise = lambda k: profile(k) - least - 2.7055  # noqa: E731
    return scipy.optimize.brentq(rise, ks[above - 1], ks[above], xtol=1e-12)


def test_k_upper_limit_past_a_critical_angle_is_the_exact_profiles():
    # Before: glass -> air (18 angles, 0-85 degrees, k = 0) gave "k < 7e-07 (95 %)" where
    # the profile's limit is 2.5e-05: under total internal reflection R falls linearly in k,
    # and the parabola in k**2 is many times too narrow.
    r = noisy(TIR, 1.0, 0.0, n_i=GLASS, seed=31, replicates=2)
    fit = ff.fit_nk(np.broadcast_to(TIR, r.shape), r, n_i=GLASS, sigma=SIGMA)
    for i in range(2):
        exact = _profile_limit(TIR, r[i], GLASS)
        assert fit.k_upper_95[i] == pytest.approx(exact, rel=2e-3), (i, fit.k_upper_95, exact)
        assert not flagged(fit)[i]
    # with a free scale the parabola's line had moved n and the scale so much that chi2 rose
    # as predicted while k did nothing: "k < 2.2e-06" where the profile's limit is 2.4e-4
    scaled = 0.97 * r
    fit = ff.fit_nk(np.broadcast_to(TIR, r.shape), scaled, n_i=GLASS, sigma=SIGMA,
                    free_scale=True)  # fmt: skip
    for i in range(2):
        exact = _profile_limit(TIR, scaled[i], GLASS, free_scale=True)
        assert fit.k_upper_95[i] == pytest.approx(exact, rel=2e-3), (i, fit.k_upper_95, exact)
    # coverage: with a true k of 2e-5 the limits lie above it in about 95 % of the draws
    # (the parabola's lay below it in nearly all)
    truth = 2e-5
    r = noisy(TIR, 1.0, truth, n_i=GLASS, seed=32, replicates=60)
    fit = ff.fit_nk(np.broadcast_to(TIR, r.shape), r, n_i=GLASS, sigma=SIGMA)
    limited = np.isfinite(fit.k_upper_95)
    assert limited.sum() >= 45, limited.sum()
    assert np.mean(fit.k_upper_95[limited] >= truth) >= 0.88, fit.k_upper_95
    # with n held, the profile is chi2 itself
    held = ff.fit_nk(TIR, r[0], n_i=GLASS, sigma=SIGMA, fixed={"n": 1.0})
    ks = np.linspace(0.0, 2e-4, 4001)
    cos = np.cos(np.radians(TIR))
    model = np.asarray(ff.conductor(cos[None, :], 1.0, ks[:, None], n_i=GLASS))
    chi2 = np.sum(((model - r[0]) / SIGMA) ** 2, axis=1)
    crossing = ks[np.flatnonzero((chi2 - chi2.min() > 2.7055) & (ks > ks[np.argmin(chi2)]))[0]]
    assert float(held.k_upper_95) == pytest.approx(crossing, abs=1e-7)


def test_held_solves_that_stop_short_never_tighten_the_profiles_limit(monkeypatch):
    """A held solve stopped short of its minimum overstates chi2, which would close the
    bracket early (a limit too tight). Made to stop short every other call (chi2 overstated,
    not converged), the limit stays at or above the exact profile's; at every call, none."""
    from fresnel_fit.fit import _profile

    r = noisy(TIR, 1.0, 0.0, n_i=GLASS, seed=31, replicates=2)
    exact = np.array([_profile_limit(TIR, r[i], GLASS) for i in range(2)])
    honest = _profile._held_program

    def stopping(every):
        calls = iter(range(10**6))

        def program(setup):
            run = honest(setup)

            def held(trial):
                sse, converged = run(trial)
                if next(calls) % every == every - 1:  # this call's solves stopped short
                    return sse + 1e6, np.zeros_like(converged)
                return sse, converged

            return held

        return program

    theta = np.broadcast_to(TIR, r.shape)
    monkeypatch.setattr(_profile, "_held_program", stopping(every=2))
    fit = ff.fit_nk(theta, r, n_i=GLASS, sigma=SIGMA)
    assert np.all(fit.k_upper_95 >= exact * (1 - 2e-3)), (fit.k_upper_95, exact)
    monkeypatch.setattr(_profile, "_held_program", stopping(every=1))
    fit = ff.fit_nk(theta, r, n_i=GLASS, sigma=SIGMA)
    assert np.all(np.isnan(fit.k_upper_95)), fit.k_upper_95


# --- ambiguity statistics ------------------------------------------------------------------
STATISTICS_CASES = {  # name: (fit, truth); seeds 100 + position
    "water": (ff.fit_ior, {"n": WATER}),
    "tio2": (ff.fit_ior, {"n": TIO2_450}),
    "gold": (ff.fit_nk, dict(zip("nk", GOLD_550, strict=True))),
    "chromium": (ff.fit_nk, dict(zip("nk", CHROMIUM_450, strict=True))),
}


def test_unflagged_near_normal_fits_are_rarely_far_from_the_truth():
    """Over 240 near-normal replicates (water, TiO2, gold, chromium at 0-20 degrees), at
    most 1 % of the fits that are not flagged lie more than 3 sigma from the truth (the
    Gaussian rate is 0.3 %). One call per material."""
    replicates = 60
    unflagged, far, summary = 0, 0, {}
    for j, (name, (fit_fn, truth)) in enumerate(STATISTICS_CASES.items()):
        n, k = truth["n"], truth.get("k", 0.0)
        r = noisy(NEAR, n, k, seed=100 + j, replicates=replicates)
        fit = fit_fn(np.broadcast_to(NEAR, r.shape), r, sigma=SIGMA)
        ok = ~flagged(fit)
        wrong = ok & ~right(fit, truth)
        unflagged += ok.sum()
        far += wrong.sum()
        summary[name] = (int(ok.sum()), int(wrong.sum()))
    assert far <= 0.01 * unflagged, f"(unflagged, > 3 sigma) per material: {summary}"
    # The flags are not raised everywhere: TiO2's index is determined by these data (its
    # twin misses by delta chi2 = 5600; an independent multi-start fit leaves all 60
    # unflagged and within 3 sigma, and finds each of water's 60 ambiguous).
    assert summary["tio2"][0] >= 0.9 * replicates, summary


#: Angles that see one side of a metal's curve only, with the polarisation measured: over
#: them n and k trade off along a valley that bends within the linearised error bars.
CURVED_VALLEYS = {
    "near normal, s": (np.linspace(0.0, 20.0, 10), "s"),
    "grazing only, s": (np.linspace(70.0, 89.0, 10), "s"),
    "mid-range only, unpolarised": (np.linspace(35.0, 55.0, 10), "unpolarized"),
}


@pytest.mark.parametrize("window", CURVED_VALLEYS)
def test_error_bars_over_a_valley_that_bends_are_flagged_not_reported(window):
    """Metals and dielectrics seen over one side of their curve: n and k trade off along a
    curved valley, whose straight error bars put the truth hundreds of them away (a
    dielectric of n = 2.56 seen at grazing in s: n = 1.56 +- 0.58, k = 1.011 +- 0.0035).
    Those fits are flagged: at most 1 % of all fits are left unflagged more than 3 sigma
    from the truth (before: 13 of 300 near normal in s, 5 at grazing in s, 5 in the
    mid-range; now 0, 1 and 0)."""
    theta, polarization = CURVED_VALLEYS[window]
    rng = np.random.default_rng(sorted(CURVED_VALLEYS).index(window))
    count = 300
    dielectric = rng.random(count) < 0.4
    n = np.where(dielectric, rng.uniform(1.2, 3.0, count), rng.uniform(0.05, 3.5, count))
    k = np.where(dielectric, 0.0, rng.uniform(0.5, 7.0, count))
    with jax.enable_x64(True):
        c = np.cos(np.radians(theta))
        clean = np.asarray(ff.conductor(c, n[:, None], k[:, None], polarization=polarization))
    r = clean + rng.normal(0.0, 2e-3, clean.shape)
    fit = ff.fit_nk(np.broadcast_to(theta, r.shape), r, sigma=2e-3, polarization=polarization)
    ok = ~flagged(fit)
    wrong = ok & ~right(fit, {"n": n, "k": k})
    assert wrong.sum() <= 0.01 * count, (int(ok.sum()), int(wrong.sum()))
    curved = "chi-squared is not quadratic over the error bars (a curved valley)"
    assert any(curved in str(reason) for reason in np.ravel(fit.reason))


def test_a_metal_seen_over_its_whole_curve_is_not_called_curved():
    """The check of the error bars' ends leaves well-measured fits alone: of metals and
    dielectrics over 0-88 degrees only dielectrics whose k came out a few error bars above 0
    (where k's error bar is lopsided: it is that of k**2) are flagged, about 1 % of fits."""
    rng = np.random.default_rng(41)
    count = 300
    dielectric = rng.random(count) < 0.4
    n = np.where(dielectric, rng.uniform(1.2, 3.0, count), rng.uniform(0.05, 3.5, count))
    k = np.where(dielectric, 0.0, rng.uniform(0.5, 7.0, count))
    with jax.enable_x64(True):
        clean = np.asarray(ff.conductor(np.cos(np.radians(FULL)), n[:, None], k[:, None]))
    r = clean + rng.normal(0.0, SIGMA, clean.shape)
    fit = ff.fit_nk(np.broadcast_to(FULL, r.shape), r, sigma=SIGMA)
    vague = np.asarray(fit.poorly_determined)
    assert vague.sum() <= 0.02 * count, fit.reason[vague]
    assert np.all(dielectric[vague]) and np.all(fit["k"][vague] < 8 * fit.error("k")[vague])
    assert right(fit, {"n": n, "k": k})[~vague].mean() > 0.99


# --- a user-defined model ------------------------------------------------------------------
def _rough_dielectric(cos_theta, n, g):
    """A dielectric with a Debye-Waller roughness factor, R = R_F exp(-g cos**2), with
    g = (4 pi h / lambda)**2 for an rms height h: a plain JAX function of the user's."""
    import jax.numpy as jnp

    return ff.dielectric(cos_theta, n) * jnp.exp(-g * cos_theta**2)


def _rough_model():
    return ff.Model.from_function(
        _rough_dielectric,
        parameters=(
            ff.Parameter("n", transform="log", lower=0.0, starts=(1.2, 1.6, 2.5)),
            ff.Parameter("g", transform="square", lower=0.0, starts=(0.0, 0.1)),
        ),
        name="rough dielectric",
    )


def test_a_user_defined_model_fits_noise_free_data_to_1e_8():
    model = _rough_model()
    truth = (GLASS, 0.05)  # g = 0.05: h = 10 nm at 550 nm
    with jax.enable_x64(True):
        c = np.cos(np.radians(FULL))
        clean = np.asarray(_rough_dielectric(c, *truth))
    fit = ff.fit(model, FULL, clean)
    assert fit.names == ("n", "g") and fit.model == "rough dielectric"
    assert fit.converged, fit.message
    np.testing.assert_allclose(fit.values, truth, rtol=1e-8)
    # and in a batch, with sigma given, from the noisy data within their error bars (an
    # independent fit of these draws: 68 % and 70 % within 1 sigma, none beyond 2.8 sigma,
    # correlation condition number 21)
    rng = np.random.default_rng(10)
    r = clean + rng.normal(0.0, SIGMA, (100, FULL.size))
    fit = ff.fit(model, np.broadcast_to(FULL, r.shape), r, sigma=SIGMA)
    assert fit.converged.all() and not fit.poorly_determined.any()
    z = np.abs(fit.values - np.array(truth)) / fit.stderr
    assert np.all(z < 4), z.max(axis=0)
    within = np.mean(z < 1, axis=0)
    assert np.all(np.abs(within - 0.68) <= 0.12), within
    assert np.mean(fit.misfit) <= 0.05


# --- fixed parameters ----------------------------------------------------------------------
def test_fixing_k_at_zero_gives_the_dielectric_fit():
    r = noisy(FULL, GLASS, seed=11)
    held = ff.fit_nk(FULL, r, sigma=SIGMA, fixed={"k": 0.0})
    dielectric = ff.fit_ior(FULL, r, sigma=SIGMA)
    # conductor at k = 0 is the dielectric: the same fit, its dof those of one parameter
    np.testing.assert_allclose(held["n"], dielectric["n"], rtol=1e-9)
    np.testing.assert_allclose(held.error("n"), dielectric.error("n"), rtol=1e-6)
    np.testing.assert_allclose(held.chi2_dof, dielectric.chi2_dof, rtol=1e-9)
    assert "k" in held.fixed and "n" not in held.fixed
    assert held["k"] == 0.0 and np.isnan(held.error("k"))
    (record,) = held.records()
    assert record["k"] == 0.0 and (record["k_stderr"] is None or np.isnan(record["k_stderr"]))
    # a metal's n with its k held at the library value
    gold = noisy(FULL, *GOLD_550, seed=12)
    held = ff.fit_nk(FULL, gold, sigma=SIGMA, fixed={"k": GOLD_550[1]})
    assert right(held, {"n": GOLD_550[0]}) and held["k"] == GOLD_550[1]
    with pytest.raises((ValueError, KeyError), match="kappa"):
        ff.fit_nk(FULL, gold, sigma=SIGMA, fixed={"kappa": 1.0})  # names the unknown one


# --- nuisance parameters at the edges -------------------------------------------------------
def test_an_angle_offset_never_takes_a_measured_angle_past_grazing():
    """Data to 88 degrees, a goniometer zero of +1.5 and a 7 % low scale: an offset past
    2 degrees would put the 88-degree point beyond grazing, where a model held at 90
    reflects exactly ``scale`` and so pins it (the fit had ended 46 sigma from the scale,
    unflagged). The offset stays within 90 - 88, and the fit is right or flagged."""
    theta = np.linspace(5.0, 88.0, 25)
    rng = np.random.default_rng(8)
    r = 0.93 * reflectance(theta + 1.5, 1.5) + rng.normal(0.0, SIGMA, theta.shape)
    fit = ff.fit_ior(theta, r, sigma=SIGMA, free_scale=True, free_theta_offset=True)
    assert fit["theta_offset_deg"] <= 90.0 - theta.max()
    assert right(fit, {"n": 1.5, "scale": 0.93, "theta_offset_deg": 1.5}, 4.0) or flagged(fit)
    if fit["theta_offset_deg"] == 90.0 - theta.max():
        assert "rests on a bound" in str(fit.reason)


def test_a_shared_scale_above_one_is_found_where_the_data_exceed_one():
    """Two dielectric-like metals 5 % high, one scale shared: with the scale held at its
    start of 1, a curve above R = 1 has no minimum but n, k -> 0 (the fit had stopped at
    scale 1, a misfit). The group starts again from its curves' own scales."""
    theta = np.linspace(5.0, 85.0, 25)
    rng = np.random.default_rng(4)
    truths = [(2.0, 0.5), (0.15, 3.5)]
    clean = np.stack([reflectance(theta, n, k) for n, k in truths])
    r = 1.05 * clean + rng.normal(0.0, SIGMA, clean.shape)
    assert r.max() > 1.0
    fit = ff.fit_nk(theta, r, sigma=SIGMA, free_scale=True, shared=("scale",))
    assert not flagged(fit).any()
    assert np.all(np.abs(fit["scale"] - 1.05) < 4 * fit.error("scale"))
    assert right(fit, {"n": [n for n, _ in truths], "k": [k for _, k in truths]}, 4.0).all()


def test_a_fit_with_nuisance_parameters_runs_inside_jit_on_its_first_call():
    """The nuisance parameters' start grid is made in numpy: inside a trace, jnp would give
    tracers that cannot become the model's grid."""
    theta = np.linspace(5.0, 85.0, 25)
    r = 0.97 * reflectance(theta, 0.31, 2.47)  # a scale and an index no other test uses
    with jax.enable_x64(True):
        values = jax.jit(lambda r: ff.solve(ff.CONDUCTOR, theta, r, free_scale=True).values)(r)
    np.testing.assert_allclose(values, [0.31, 2.47, 0.97], rtol=1e-6)


# --- bad parameters and inputs --------------------------------------------------------------
def test_bad_parameters_and_models_are_refused_in_one_line():
    theta = np.linspace(5.0, 85.0, 25)
    r = reflectance(theta, 1.5)
    cases = [
        (lambda: ff.Parameter("n", "log", 0.0, starts=(-1.0,)), "start -1 lies outside"),
        (lambda: ff.Parameter("g", "identity", 0.0, 1.0, starts=(5.0,)), r"\[0, 1\]"),
        (lambda: ff.fit_nk(theta, r, fixed={"n": 0.0}), r"fixed\['n'\]: must lie in \(0, inf\)"),
        (lambda: ff.fit_nk(theta, r, start={"n": 1.5, "k": -2.5}), r"start\['k'\]"),
        (lambda: ff.fit_ior(theta, r, bounds={"n": (1.0, 2.0)}, start={"n": 3.0}), r"\[1, 2\]"),
        (lambda: ff.fit("conductor", theta, r), "expected an ff.Model"),
        (lambda: ff.fit_ior([], []), "at least one angle"),
        (lambda: ff.fit_ior(np.zeros((0, 5)), np.zeros((0, 5))), "at least one angle"),
        (lambda: ff.fit_ior(theta, r.astype(complex)), "R: complex values"),
        (lambda: ff.fit_ior(theta, r, sigma="small"), "sigma: expected numbers"),
        (lambda: ff.fit_nk(theta, r, fixed={"k": "zero"}), r"fixed\['k'\]: expected numbers"),
        (lambda: jax.jit(lambda r: ff.fit_ior(theta, r).values)(r), "fit with ff.solve"),
    ]
    for make, words in cases:
        with pytest.raises((ValueError, TypeError), match=words) as error:
            make()
        assert "\n" not in str(error.value)


def test_a_user_model_is_checked_for_names_it_cannot_have():
    def rough(cos_theta, n, scale):
        return scale * ff.dielectric(cos_theta, n)

    log = ff.Parameter("n", "log", 0.0, starts=(1.5,))
    with pytest.raises(ValueError, match="'n' is named twice"):
        ff.Model.from_function(rough, [log, log])
    model = ff.Model.from_function(rough, [log, ff.Parameter("scale", "log", 0.0)])
    theta = np.linspace(5.0, 85.0, 25)
    with pytest.raises(ValueError, match="free_scale: model 'user' has a parameter 'scale'"):
        ff.fit(model, theta, reflectance(theta, 1.5), free_scale=True)


def test_a_user_model_in_numpy_is_told_to_use_jax():
    def numpy_model(cos_theta, n):
        return np.asarray(ff.dielectric(cos_theta, n))  # numpy: no tracing through it

    model = ff.Model.from_function(numpy_model, [ff.Parameter("n", "log", 0.0)])
    theta = np.linspace(5.0, 85.0, 25)
    with pytest.raises(TypeError, match="must be a JAX function") as error:
        ff.fit(model, theta, reflectance(theta, 1.5))
    assert "\n" not in str(error.value)


def test_a_parameter_without_starts_starts_inside_its_domain():
    assert ff.Parameter("n", "log", 0.0).starts == (1.0,)
    assert ff.Parameter("f", "sin2", 0.0, 1.0).starts == (0.5,)
    assert ff.Parameter("d", "identity", 10.0).starts == (10.0,)
    assert ff.Parameter("x", "identity", 1.0, 4.0, starts=2.0).starts == (2.0,)


def test_shared_names_one_parameter_as_a_string():
    theta = np.linspace(5.0, 85.0, 25)
    rng = np.random.default_rng(5)
    r = 0.97 * np.stack([reflectance(theta, n) for n in (1.5, 1.7)])
    r = r + rng.normal(0.0, SIGMA, r.shape)
    by_name = ff.fit_ior(theta, r, sigma=SIGMA, free_scale=True, shared="scale")
    by_tuple = ff.fit_ior(theta, r, sigma=SIGMA, free_scale=True, shared=("scale",))
    np.testing.assert_array_equal(by_name.values, by_tuple.values)


def test_a_bright_metal_measured_high_starts_at_the_scale_it_was_scored_at():
    """Silver-like (0.05 + 3.1i) 1.5 % high, R above 1 near grazing: the scored starts
    chose their basin at their best scale, but the solve began at scale 1, where no index
    reaches the data; it ended at n = 0.0003, k = 0 (R = 1 everywhere), a misfit with
    alternatives at n = 1e13 and 7e57. Started at the scored scale, it finds the metal."""
    theta = np.arange(0.0, 86.1, 3.0)
    clean = reflectance(theta, 0.05, 3.1)
    for seed in (5, 8, 18):  # 3 of the 6 draws in 40 that had ended so
        rng = np.random.default_rng(seed)
        r = 1.015 * clean + rng.normal(0.0, SIGMA, theta.shape)
        fit = ff.fit_nk(theta, r, sigma=SIGMA, free_scale=True)
        assert not fit.misfit and fit.chi2_dof < 2, seed
        assert right(fit, {"n": 0.05, "k": 3.1, "scale": 1.015}, 4.0), seed
