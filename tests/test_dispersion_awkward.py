"""Dispersion fits of the data that mislead per-wavelength fits: near normal incidence,
where a dielectric's n cannot be told from its twin n_i^2 / n and a metal's n from its k.
The fit is right or says why it may not be: a twin the data cannot exclude is reported as
an alternative, and a metal is fitted from the library's tables where its own per-wavelength
spectrum leads the joint fit astray."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import scipy.optimize

import fresnel_fit as ff
from dispersion_data import SIGMA, WAVELENGTHS, measurements, reflectance, silica
from fresnel_fit.io import Curve, Measurements

d = ff.dispersion
SHIPPED = Path(__file__).resolve().parents[1] / "data" / "synthetic"


def near_normal(index: np.ndarray, theta: np.ndarray, seed: int) -> Measurements:
    rng = np.random.default_rng(seed)
    curves = []
    for wavelength, value in zip(WAVELENGTHS, index, strict=True):
        r = reflectance(theta, complex(value)) + rng.normal(0.0, SIGMA, theta.shape)
        curves.append(Curve(theta, r, np.full_like(r, SIGMA), float(wavelength), ()))
    return Measurements("near_normal.csv", "unpolarized", 1.0, None, tuple(curves))


@pytest.fixture(scope="module")
def gold_fit():
    gold = np.asarray(d.DrudeLorentz(5)(WAVELENGTHS, d.RAKIC["gold"]))
    return ff.fit_dispersion(near_normal(gold, np.arange(0.0, 15.0, 2.0), 5), "drude-lorentz")


def test_a_glass_seen_near_normal_is_ambiguous_with_its_twin() -> None:
    """0-8 degrees: the twin 1 / n fits as well as n; both are reported, neither alone."""
    fit = ff.fit_dispersion(near_normal(silica(), np.arange(0.0, 9.0, 2.0), 7), "cauchy")
    assert fit.ambiguous and len(fit.alternatives) == 1
    other = fit.alternatives[0]
    assert other["chi2"] - fit.chi2 < 4 * fit.chi2 / (fit.num_points - fit.num_parameters)
    middle = len(WAVELENGTHS) // 2
    n_here = float(fit.n[middle])
    n_there = complex(fit.model(WAVELENGTHS[middle : middle + 1], fit.coefficients | other)[0])
    truth = float(silica()[middle].real)
    branches = sorted([n_here, n_there.real])
    np.testing.assert_allclose(branches, [1 / truth, truth], rtol=0.02)
    assert "ambiguous: these data cannot tell" in fit.reason
    assert fit.summary()["ambiguous"] and fit.summary()["alternatives"][0]["chi2"] == other["chi2"]


def test_a_glass_seen_at_every_angle_has_no_twin() -> None:
    fit = ff.fit_dispersion(near_normal(silica(), np.linspace(0.0, 80.0, 17), 7), "cauchy")
    assert not fit.ambiguous and fit.alternatives == ()
    np.testing.assert_allclose(fit.n, silica().real, atol=5 * np.max(fit.n_stderr))


def test_a_metal_seen_near_normal_is_fitted_not_refused(gold_fit) -> None:
    """Rakić's gold at 0-14 degrees: 8 points a wavelength, fewer than the 9 coefficients
    (the group's 168 determine them), and per-wavelength fits that confuse n with k. The
    fit describes the data, and says that its coefficients are poorly determined."""
    assert gold_fit.converged and not gold_fit.misfit
    assert gold_fit.chi2_dof < 1.5
    assert gold_fit.poorly_determined and "not fitted" not in gold_fit.reason
    truth = np.asarray(d.DrudeLorentz(5)(WAVELENGTHS, d.RAKIC["gold"]))
    inside = (WAVELENGTHS >= 400) & (WAVELENGTHS <= 900)
    pull_n = (gold_fit.n - truth.real) / gold_fit.n_stderr
    assert np.median(np.abs(pull_n[inside])) < 3


def test_a_flagged_dispersion_fit_says_why_in_one_short_line(gold_fit) -> None:
    """The curves' own reasons each carry their numbers; the fit's reason names each flag
    once."""
    assert "\n" not in gold_fit.reason and len(gold_fit.reason) < 400
    pieces = gold_fit.reason.split("; ")
    assert len(pieces) == len(set(pieces))


def test_shared_parameters_need_points_in_the_group_not_in_each_curve() -> None:
    """n and k shared by four curves of one angle each: fitted, as the dense fit of the four
    points is (a curve alone could not determine two parameters)."""
    theta = np.array([[10.0], [35.0], [60.0], [80.0]])
    rng = np.random.default_rng(3)
    index = 0.42 + 2.4j
    data = np.stack([reflectance(t, index) for t in theta]) + rng.normal(0, SIGMA, theta.shape)
    fit = ff.fit_nk(theta, data, sigma=SIGMA, shared=("n", "k"))
    assert fit.converged.all() and not np.any(fit.misfit)

    def residuals(p: np.ndarray) -> np.ndarray:
        model = np.stack([reflectance(t, complex(p[0], p[1])) for t in theta])
        return ((model - data) / SIGMA).ravel()

    dense = scipy.optimize.least_squares(residuals, [0.5, 2.0], method="lm", xtol=1e-15)
    np.testing.assert_allclose(fit["n"], dense.x[0], rtol=1e-6)
    np.testing.assert_allclose(fit["k"], dense.x[1], rtol=1e-6)


@pytest.mark.parametrize("free_scale", [False, True])
def test_a_misfit_suggests_a_free_scale_only_where_the_scale_is_held(free_scale) -> None:
    """Cauchy (k = 0) for a metal misfits at every wavelength, scale free or not; only the
    fit whose scale was held is told to free it."""
    gold = np.asarray(d.DrudeLorentz(5)(WAVELENGTHS, d.RAKIC["gold"]))
    data = near_normal(gold, np.linspace(0.0, 80.0, 9), 11)
    fit = ff.fit_dispersion(data, "cauchy", free_scale=free_scale)
    assert fit.misfit and "does not describe the data" in fit.reason
    assert ("try a free scale" in fit.reason) != free_scale


def test_a_coefficient_the_spectrum_drives_to_zero_still_starts_in_its_domain() -> None:
    """The shipped gold file at every fifth angle: its spectrum's Cauchy fit drives A to 0
    (n < 1 over most of it), past where exp of its internal coordinate is a float64. The
    joint fit still starts inside A > 0 and reports the misfit, not a start it refuses."""
    shipped = ff.read_measurements(SHIPPED / "gold_rakic_spectral_noisy.csv")
    curves = tuple(
        dataclasses.replace(c, theta_deg=c.theta_deg[::5], R=c.R[::5], sigma=c.sigma[::5])
        for c in shipped.curves
    )
    fit = ff.fit_dispersion(dataclasses.replace(shipped, curves=curves), "cauchy")
    assert fit.misfit and "does not describe the data" in fit.reason
    assert 0 < fit.coefficients["A"] < np.inf


def test_a_goniometer_zero_is_one_offset_for_every_wavelength() -> None:
    """Fused silica 0-80 degrees read 0.5 degrees low at every wavelength: with one free
    offset shared by the curves, the offset and n(lambda) come back within their error
    bars; its error bar is the joint fit's, and the offset counts as a parameter."""
    theta = np.linspace(0.0, 80.0, 17)
    rng = np.random.default_rng(4)
    curves = []
    for wavelength, value in zip(WAVELENGTHS, silica(), strict=True):
        r = reflectance(theta + 0.5, complex(value)) + rng.normal(0.0, SIGMA, theta.shape)
        curves.append(Curve(theta, r, np.full_like(r, SIGMA), float(wavelength), ()))
    data = Measurements("offset.csv", "unpolarized", 1.0, None, tuple(curves))
    plain = ff.fit_dispersion(data, "sellmeier:2")
    fit = ff.fit_dispersion(data, "sellmeier:2", free_theta_offset=True)
    assert fit.theta_offset is not None and plain.theta_offset is None
    offset, err = fit.theta_offset
    assert abs(offset - 0.5) < 4 * err < 0.1
    assert np.all(np.abs(fit.n - silica().real) < 4 * fit.n_stderr + 1e-4)
    assert not fit.misfit and fit.chi2 < plain.chi2 - 25
    assert fit.num_parameters == plain.num_parameters + 1
    summary = fit.summary()
    assert summary["theta_offset_deg"] == offset and summary["theta_offset_stderr"] == err
    assert "theta_offset_deg" not in plain.summary()


def test_a_small_scale_error_that_each_curve_passes_is_a_misfit_of_the_whole() -> None:
    """A detector reading 0.3 % low biases n at every wavelength by several of its bands;
    each curve's chi2 alone is probable, the joint fit's over 21 curves is not."""
    data = measurements(silica(), sigma=SIGMA, seed=4)
    low = tuple(Curve(c.theta_deg, 0.997 * c.R, c.sigma, c.wavelength_nm, ()) for c in data.curves)
    fit = ff.fit_dispersion(
        Measurements(data.path, data.polarization, 1.0, None, low), "sellmeier:2"
    )
    assert np.all(fit.result.p_value > 1e-3)  # no curve misfits on its own
    assert fit.misfit and np.all(fit.result.misfit)
    assert "over all 21 curves" in fit.reason and "try a free scale" in fit.reason
    assert "joint chi2/dof" in fit.result.reason[0]
