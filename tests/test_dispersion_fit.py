"""Dispersion fits of reflectance spectra: noise-free data from published formulas fitted
back, calibrated error bars over replicates, the gain over per-wavelength fits, degenerate
models flagged, ``model="auto"`` choosing by BIC, bad input refused.

Every spectrum has one shape (tests/dispersion_data.py) and the fits several tests assert on
are module fixtures: the engine compiles once per model and shape."""

from __future__ import annotations

import re

import jax
import numpy as np
import pytest

import fresnel_fit as ff
from dispersion_data import (
    SI_TL,
    SIGMA,
    SILICA,
    THETA,
    WAVELENGTHS,
    measurements,
    reflectance,
    silica,
    silver,
)

d = ff.dispersion
DENSE = np.linspace(WAVELENGTHS[0], WAVELENGTHS[-1], 141)


@pytest.fixture(scope="module")
def glass_noisy():
    return measurements(silica(), sigma=SIGMA, seed=3)


@pytest.fixture(scope="module")
def auto_glass(glass_noisy):
    return ff.fit_dispersion(glass_noisy, "auto")


@pytest.fixture(scope="module")
def auto_metal():
    return ff.fit_dispersion(measurements(silver(), sigma=SIGMA, seed=4), "auto")


def test_noise_free_fused_silica_is_fitted_back_to_malitsons_formula() -> None:
    fit = ff.fit_dispersion(measurements(silica()), d.Sellmeier(3))
    np.testing.assert_allclose(fit.n, silica().real, rtol=1e-6)
    np.testing.assert_allclose(fit.nk(DENSE)[0], d.Sellmeier(3)(DENSE, SILICA).real, rtol=1e-6)
    assert np.all(fit.k == 0)


def test_noise_free_rakic_silver_is_fitted_back_to_its_drude_lorentz_form() -> None:
    """Rakić's five-oscillator silver; the three oscillators above 8 eV (beyond the data's
    1.24-4.13 eV) held at his values, the rest (his first oscillator at 0.816 eV, below the
    data, and his second at 4.48 eV, above) found from the automatic starts."""
    rakic = d.RAKIC["silver"]
    above = [f"f{j}" for j in (3, 4, 5)] + [
        f"{a}{j}_eV" for j in (3, 4, 5) for a in ("omega", "gamma")
    ]
    fixed = {name: rakic[name] for name in ("eps_inf", "wp_eV", *above)}
    fit = ff.fit_dispersion(measurements(silver()), d.DrudeLorentz(5), fixed=fixed)
    n, _, k, _ = fit.nk(DENSE)
    reference = d.DrudeLorentz(5)(DENSE, rakic)
    np.testing.assert_allclose(n, reference.real, rtol=1e-6)
    np.testing.assert_allclose(k, reference.imag, rtol=1e-6)
    assert fit.converged


def test_noise_free_tauc_lorentz_film_is_fitted_back() -> None:
    """Jellison and Modine's amorphous silicon, every coefficient free from the automatic
    starts (gap, peak and width on a grid, amplitude by linear least squares)."""
    truth = d.TaucLorentz(1)(WAVELENGTHS, SI_TL)
    fit = ff.fit_dispersion(measurements(np.asarray(truth)), "tauc-lorentz:1")
    n, _, k, _ = fit.nk(DENSE)
    reference = d.TaucLorentz(1)(DENSE, SI_TL)
    np.testing.assert_allclose(n, reference.real, rtol=1e-6)
    np.testing.assert_allclose(k, reference.imag, rtol=1e-6)
    for name, value in SI_TL.items():
        assert fit.coefficients[name] == pytest.approx(value, rel=1e-4), name


CAUCHY_TRUTH = np.array([1.45, 0.0036, 0.0])
FIVE = np.array([450.0, 500.0, 550.0, 600.0, 650.0])


def test_error_bars_are_calibrated_and_beat_per_wavelength_fits() -> None:
    """240 noisy replicates of a Cauchy glass (5 wavelengths), fitted in one batch: each
    replicate a group of its own, sharing its coefficients over its wavelengths."""
    replicates = 240
    model = d.Cauchy()
    truth_n = d.Cauchy()(FIVE, dict(zip(model.names, CAUCHY_TRUTH, strict=True))).real
    clean = np.stack([reflectance(THETA, n) for n in truth_n])
    rng = np.random.default_rng(21)
    data = clean[None] + rng.normal(0.0, SIGMA, (replicates, *clean.shape))
    flat = data.reshape(-1, THETA.size)
    wavelength = np.tile(FIVE, replicates)
    groups = np.repeat(np.arange(replicates), FIVE.size)
    fit = ff.fit(d.as_model(model), THETA, flat, sigma=SIGMA, wavelength_nm=wavelength,
                 shared=model.names, groups=groups,
                 start=dict(zip(model.names, CAUCHY_TRUTH, strict=True)))  # fmt: skip
    values = fit.values[:: FIVE.size]
    errors = fit.stderr[:: FIVE.size]
    pulls = (values - CAUCHY_TRUTH) / errors
    inside = np.mean(np.abs(pulls) < 1, axis=0)
    # 68.3 % within one sigma; the binomial spread over 240 replicates is 3 %
    assert np.all(np.abs(inside - 0.683) < 0.09), inside
    assert np.all(np.abs(np.std(pulls, axis=0) - 1) < 0.15)
    # n(lambda) of the dispersion fit against each wavelength's own fit
    with jax.enable_x64(True):
        n_model = np.stack(
            [np.asarray(model.nk(FIVE, dict(zip(model.names, v, strict=True)))[0]) for v in values]
        )
    alone = ff.fit_ior(THETA, flat, sigma=SIGMA)["n"].reshape(replicates, -1)
    rms_model = np.sqrt(np.mean((n_model - truth_n) ** 2))
    rms_alone = np.sqrt(np.mean((alone - truth_n) ** 2))
    print(f"coverage {inside}, n rms: dispersion {rms_model:.3g}, per wavelength {rms_alone:.3g}")
    assert rms_model < 0.8 * rms_alone


def test_too_many_terms_are_flagged(glass_noisy) -> None:
    fit = ff.fit_dispersion(glass_noisy, d.Sellmeier(3))
    assert fit.poorly_determined and "trade off" in fit.reason


def test_auto_picks_a_transparent_model_for_a_glass_and_says_why_by_bic(auto_glass) -> None:
    assert auto_glass.model.name in ("cauchy", "sellmeier")
    assert not auto_glass.model.absorbing and np.all(auto_glass.k == 0)
    table = {row["dispersion"]: row for row in auto_glass.comparison}
    assert set(d.AUTO_CANDIDATES) <= set(table)
    for spec in set(table) - set(d.AUTO_CANDIDATES):  # a term fewer, of a vague candidate
        (parent,) = [p for p, simpler in d.AUTO_SIMPLER.items() if simpler == spec]
        assert table[parent]["poorly_determined"] and not table[parent]["misfit"]
    fitted = [row for row in table.values() if "error" not in row and row["converged"]]
    assert auto_glass.bic == min(row["bic"] for row in fitted)
    assert f"has the least BIC, {auto_glass.bic:.1f}" in auto_glass.reason
    for row in fitted:  # each other converged candidate named with its BIC
        if row["bic"] != auto_glass.bic:
            assert f"{row['dispersion']} {row['bic']:.1f}" in auto_glass.reason
    # Malitson's n(lambda) within a few noise-limited 1e-4
    assert np.max(np.abs(auto_glass.n - silica().real)) < 1e-3


def test_auto_picks_drude_lorentz_for_a_metal_and_says_why_by_bic(auto_metal) -> None:
    assert auto_metal.model == d.DrudeLorentz(2)
    assert "auto: drude-lorentz:2 has the least BIC" in auto_metal.reason
    table = {row["dispersion"]: row for row in auto_metal.comparison}
    others = [row["bic"] for spec, row in table.items() if spec != "drude-lorentz:2"
              and "error" not in row]  # fmt: skip
    assert others and auto_metal.bic < min(others)
    # every other candidate is named: with its BIC, or as one that did not converge
    for spec, row in table.items():
        if spec == "drude-lorentz:2":
            continue
        compared = row["converged"] and f"{spec} {row['bic']:.1f}" in auto_metal.reason
        dropped = re.search(
            rf"; [^;]*\b{re.escape(spec)}\b[^;]* did not converge", auto_metal.reason
        )
        assert compared or (not row["converged"] and dropped), (spec, auto_metal.reason)
    assert auto_metal.chi2_dof < 1.5
    np.testing.assert_allclose(auto_metal.k, silver().imag, rtol=2e-2)


@pytest.mark.parametrize(
    ("wavelengths", "model", "words"),
    [
        ([550.0], "cauchy", "needs two wavelengths or more"),
        ([500.0, 600.0], "sellmeier:3", "more than the 2 wavelengths"),
        ([250.0, 500.0, 600.0, 700.0], "cauchy", "outside the cauchy model's range of validity"),
    ],
)
def test_bad_input_is_refused_in_one_line(wavelengths, model, words) -> None:
    w = np.array(wavelengths)
    data = measurements(np.full(w.size, 1.5 + 0j), w, 1e-3)
    with pytest.raises(ValueError) as error:
        ff.fit_dispersion(data, model)
    assert words in str(error.value) and "\n" not in str(error.value)


def test_auto_refuses_coefficients_to_hold() -> None:
    """A held coefficient belongs to one model; auto had dropped it, and any name, silently."""
    w = np.linspace(450.0, 700.0, 6)
    data = measurements(np.full(w.size, 1.5 + 0j), w, 1e-3)
    for fixed in ({"A": 1.7}, {"nonsense": 3.0}):
        with pytest.raises(ValueError, match="name the model to hold its coefficients") as error:
            ff.fit_dispersion(data, "auto", fixed=fixed)
        assert "\n" not in str(error.value)


def test_auto_tries_a_plain_drude_metal_that_few_wavelengths_support() -> None:
    """A free-electron metal at four wavelengths: Drude-Lorentz(2) has more coefficients than
    the wavelengths allow, and Sellmeier misfits it; auto had no Drude to try."""
    w = np.array([400.0, 550.0, 700.0, 850.0])
    metal = np.asarray(d.Drude()(w, {"eps_inf": 1.5, "wp_eV": 9.0, "gamma_eV": 0.1}))
    fit = ff.fit_dispersion(measurements(metal, w, sigma=SIGMA, seed=2), "auto")
    assert fit.model.name == "drude" and not (fit.misfit or fit.poorly_determined), fit.reason
    assert "auto: drude has the least BIC" in fit.reason
    np.testing.assert_allclose(fit.n + 1j * fit.k, metal, rtol=1e-2)


def test_auto_tries_a_term_fewer_where_the_data_support_no_more(monkeypatch) -> None:
    """Fused silica at six wavelengths over 450-700 nm: Cauchy's third term trades off with
    the first two, a poorly determined fit. auto also fits the two-term form (C held at 0),
    whose BIC is less, and keeps it: precise, unflagged, within its bands of the truth. It
    had kept the flagged three-term fit (the shipped glass's, which export then refused)."""
    from fresnel_fit.dispersion import _fit as dispersion_fit

    monkeypatch.setattr(dispersion_fit, "AUTO_CANDIDATES", ("cauchy",))
    w = np.linspace(450.0, 700.0, 6)
    truth = np.asarray(d.Sellmeier(3)(w, SILICA)).real
    fit = ff.fit_dispersion(measurements(truth + 0j, w, sigma=SIGMA, seed=5), "auto")
    table = {row["dispersion"]: row for row in fit.comparison}
    assert table["cauchy"]["poorly_determined"] and not table["cauchy"]["misfit"]
    assert table["cauchy:2"]["bic"] < table["cauchy"]["bic"]
    assert fit.model == d.Cauchy(n_terms=2) and fit.coefficients["C"] == 0
    assert not (fit.poorly_determined or fit.misfit or fit.ambiguous), fit.reason
    assert "auto: cauchy:2 has the least BIC" in fit.reason and "cauchy " in fit.reason
    assert np.all(np.abs(fit.n - truth) < 4 * fit.n_stderr)


def test_auto_with_one_candidate_fitted_says_no_comparison_was_made(monkeypatch) -> None:
    from fresnel_fit.dispersion import _fit as dispersion_fit

    monkeypatch.setattr(dispersion_fit, "AUTO_CANDIDATES", ("cauchy", "sellmeier:x"))
    fit = ff.fit_dispersion(measurements(silica(), sigma=SIGMA, seed=3), "auto")
    assert "auto: cauchy is the only candidate fitted (sellmeier:x: " in fit.reason
