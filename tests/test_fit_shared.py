"""Parameters shared across curves (global fits): checked against a dense joint
least-squares fit by scipy on an independent numpy Fresnel model."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.optimize

import fresnel_fit as ff
from fresnel_fit.cli import main

THETA = np.linspace(5.0, 85.0, 33)
#: (n, k) of a gold-like metal at five wavelengths.
METAL = ((1.47, 1.95), (0.42, 2.35), (0.19, 3.10), (0.16, 3.80), (0.15, 4.50))
SIGMA = 1e-3


def reflectance(theta_deg: np.ndarray, n: float, k: float) -> np.ndarray:
    """Unpolarised reflectance from vacuum, in plain complex numpy (independent of ff)."""
    c = np.cos(np.radians(theta_deg)).astype(complex)
    s2 = 1 - c * c
    eta = n + 1j * k
    ct = np.sqrt(eta * eta - s2) / eta
    rs = (c - eta * ct) / (c + eta * ct)
    rp = (eta * c - ct) / (eta * c + ct)
    return np.asarray(0.5 * (abs(rs) ** 2 + abs(rp) ** 2))


def curves(scale: float | tuple[float, ...], seed: int = 0) -> np.ndarray:
    scales = np.broadcast_to(scale, len(METAL))
    rng = np.random.default_rng(seed)
    pairs = zip(scales, METAL, strict=True)
    clean = np.stack([s * reflectance(THETA, n, k) for s, (n, k) in pairs])
    return clean + rng.normal(0.0, SIGMA, clean.shape)


def dense_fit(data: np.ndarray, sigma: float | None) -> tuple[np.ndarray, np.ndarray]:
    """scipy's joint fit of (n_c, k_c for each curve, scale): values and standard errors."""
    weight = 1.0 / (sigma or 1.0)

    def residuals(p: np.ndarray) -> np.ndarray:
        nk, scale = p[:-1].reshape(-1, 2), p[-1]
        model = np.stack([scale * reflectance(THETA, n, k) for n, k in nk])
        return ((model - data) * weight).ravel()

    start = np.array([*np.ravel(METAL), 1.0])
    fit = scipy.optimize.least_squares(residuals, start, method="lm", xtol=1e-15, ftol=1e-15)
    covariance = np.linalg.inv(fit.jac.T @ fit.jac)
    if sigma is None:
        covariance *= np.sum(fit.fun**2) / (fit.fun.size - fit.x.size)
    return fit.x, np.sqrt(np.diag(covariance))


def as_dense(fit: ff.FitResult, which: str) -> np.ndarray:
    values = fit.values if which == "values" else fit.stderr
    names = fit.names
    nk = values[:, [names.index("n"), names.index("k")]].ravel()
    return np.array([*nk, values[0, names.index("scale")]])


@pytest.mark.parametrize("sigma", [SIGMA, None], ids=["absolute sigma", "no sigma"])
def test_a_shared_scale_is_the_dense_joint_fit(sigma: float | None) -> None:
    data = curves(0.97)
    fit = ff.fit_nk(THETA, data, sigma=sigma, free_scale=True, shared=("scale",))
    values, stderr = dense_fit(data, sigma)
    np.testing.assert_allclose(as_dense(fit, "values"), values, rtol=1e-6)
    # k's error is the rise of k for a one-sigma rise of k**2: the delta method's to
    # O(sigma / k), here below 1 %; the others are the delta method's
    is_k = np.array([name == "k" for _ in METAL for name in ("n", "k")] + [False])
    np.testing.assert_allclose(as_dense(fit, "stderr")[is_k], stderr[is_k], rtol=0.02)
    np.testing.assert_allclose(as_dense(fit, "stderr")[~is_k], stderr[~is_k], rtol=1e-5)
    assert fit.shared == ("scale",)
    assert np.ptp(fit["scale"]) == 0 and np.ptp(fit.error("scale")) == 0
    assert fit.converged.all()


def test_a_shared_scale_recovers_a_detector_error_that_per_curve_fits_cannot() -> None:
    data = curves(0.97, seed=3)
    shared = ff.fit_nk(THETA, data, sigma=SIGMA, free_scale=True, shared=("scale",))
    alone = ff.fit_nk(THETA, data, sigma=SIGMA, free_scale=True)
    assert abs(shared["scale"][0] - 0.97) < 3 * shared.error("scale")[0]
    truth = np.array(METAL)
    assert np.all(np.abs(shared["n"] - truth[:, 0]) < 3 * shared.error("n"))
    assert np.all(np.abs(shared["k"] - truth[:, 1]) < 3 * shared.error("k"))
    assert not shared.flagged.any()
    # one scale from five curves is better determined than any curve's own
    assert shared.error("scale")[0] < alone.error("scale").min()
    # and each curve's n, k error bar includes the scale's uncertainty: larger than with
    # the scale held at its value
    held = ff.fit_nk(THETA, data / shared["scale"][0], sigma=SIGMA / shared["scale"][0])
    assert np.all(shared.error("n") > held.error("n"))


def test_groups_share_among_themselves() -> None:
    scales = (0.97, 0.97, 0.97, 1.02, 1.02)
    data = curves(scales, seed=5)
    groups = np.array(["a", "a", "a", "b", "b"])
    fit = ff.fit_nk(THETA, data, sigma=SIGMA, free_scale=True, shared=("scale",), groups=groups)
    scale, err = fit["scale"], fit.error("scale")
    assert np.ptp(scale[:3]) == 0 and np.ptp(scale[3:]) == 0
    assert np.all(np.abs(scale - np.array(scales)) < 3 * err)
    # a group is the joint fit of its own curves alone
    alone = ff.fit_nk(THETA, data[3:], sigma=SIGMA, free_scale=True, shared=("scale",))
    np.testing.assert_allclose(fit.values[3:], alone.values, rtol=1e-8)
    np.testing.assert_allclose(fit.stderr[3:], alone.stderr, rtol=1e-6)


def test_a_curve_with_bad_data_leaves_the_others_to_share() -> None:
    data = curves(0.97, seed=7)
    data[2, 4] = np.nan
    fit = ff.fit_nk(THETA, data, sigma=SIGMA, free_scale=True, shared=("scale",))
    assert fit.message[2].startswith("not fitted") and np.isnan(fit["n"][2])
    good = [0, 1, 3, 4]
    alone = ff.fit_nk(THETA, data[good], sigma=SIGMA, free_scale=True, shared=("scale",))
    np.testing.assert_allclose(fit.values[good], alone.values, rtol=1e-8)


@pytest.mark.parametrize(
    ("options", "words"),
    [
        ({"shared": ("scale",)}, "add free_scale=True"),
        ({"shared": ("n",), "fixed": {"n": 1.0}}, "also fixed"),
        ({"shared": ("q",)}, "not a fitted parameter"),
        (
            {"shared": ("scale",), "free_scale": True, "groups": [0, 1]},
            "groups: shape (2,) does not match",
        ),
    ],
)
def test_bad_shared_options_are_refused(options: dict, words: str) -> None:
    with pytest.raises(ValueError, match=r".*") as error:
        ff.fit_nk(THETA, curves(1.0), sigma=SIGMA, **options)
    assert words in str(error.value)


def dielectric_r(theta_deg: np.ndarray, n: np.ndarray, n_i: np.ndarray) -> np.ndarray:
    return reflectance(theta_deg, n / n_i, 0.0)


def test_a_parameter_shared_by_every_curve_is_one_joint_fit() -> None:
    """One glass seen from air and from water: n shared, nothing per curve."""
    n_i = np.array([1.0, 1.333, 1.0])
    rng = np.random.default_rng(2)
    data = np.stack([dielectric_r(THETA, 1.52, m) for m in n_i])
    data = data + rng.normal(0.0, SIGMA, data.shape)
    fit = ff.fit_ior(THETA, data, sigma=SIGMA, n_i=n_i, shared=("n",))

    def residuals(p: np.ndarray) -> np.ndarray:
        model = np.stack([dielectric_r(THETA, p[0], m) for m in n_i])
        return ((model - data) / SIGMA).ravel()

    dense = scipy.optimize.least_squares(residuals, [1.5], method="lm", xtol=1e-15, ftol=1e-15)
    error = np.sqrt(np.linalg.inv(dense.jac.T @ dense.jac)[0, 0])
    np.testing.assert_allclose(fit["n"], dense.x[0], rtol=1e-8)
    np.testing.assert_allclose(fit.error("n"), error, rtol=1e-6)
    assert fit.converged.all() and not fit.flagged.any()


def test_a_spectral_model_shares_its_coefficients_over_wavelengths() -> None:
    """Cauchy's n = A + B / lambda**2 (lambda in um): a model of the whole spectrum."""
    wavelength = np.array([450.0, 500.0, 550.0, 600.0, 650.0])

    def cauchy(cos, params, n_i, polarization, wavelength_nm):
        n = params["A"] + params["B"] / (wavelength_nm / 1000.0) ** 2
        return ff.dielectric(cos, n, n_i=n_i, polarization=polarization)

    model = ff.Model(
        name="cauchy",
        parameters=(
            ff.Parameter("A", "log", 0.0, starts=(1.5,)),
            ff.Parameter("B", "identity", -1.0, 1.0, starts=(0.0,)),
        ),
        reflectance=cauchy,
        spectral=True,
    )
    rng = np.random.default_rng(4)
    truth = 1.45 + 0.0036 / (wavelength / 1000.0) ** 2
    data = np.stack([dielectric_r(THETA, n, 1.0) for n in truth])
    data = data + rng.normal(0.0, SIGMA, data.shape)
    fit = ff.fit(model, THETA, data, sigma=SIGMA, wavelength_nm=wavelength, shared=("A", "B"))

    def residuals(p: np.ndarray) -> np.ndarray:
        n = p[0] + p[1] / (wavelength / 1000.0) ** 2
        model = np.stack([dielectric_r(THETA, m, 1.0) for m in n])
        return ((model - data) / SIGMA).ravel()

    dense = scipy.optimize.least_squares(residuals, [1.5, 0.0], method="lm", xtol=1e-15)
    errors = np.sqrt(np.diag(np.linalg.inv(dense.jac.T @ dense.jac)))
    np.testing.assert_allclose(fit.values[0], dense.x, rtol=1e-7)
    np.testing.assert_allclose(fit.stderr[0], errors, rtol=1e-5)
    assert np.all(np.abs(fit.values[0] - [1.45, 0.0036]) < 3 * errors)
    with pytest.raises(ValueError, match="wavelength_nm: the spectral model 'cauchy' needs"):
        ff.fit(model, THETA, data, sigma=SIGMA, shared=("A", "B"))


def test_cli_shares_a_scale_per_file(tmp_path, capsys) -> None:
    data = curves(0.97, seed=11)
    path = tmp_path / "metal.csv"
    lines = ["theta_deg,R,sigma,wavelength_nm"]
    for w, row in zip((450, 500, 550, 600, 650), data, strict=True):
        lines += [f"{t:g},{r:.6f},{SIGMA:g},{w}" for t, r in zip(THETA, row, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    code = main(["fit", str(path), "--model", "conductor", "--free-scale", "--shared", "scale",
                 "--json"])  # fmt: skip
    records = json.loads(capsys.readouterr().out)
    assert code == 0
    scales = {r["scale"] for r in records}
    assert len(scales) == 1 and abs(scales.pop() - 0.97) < 3 * records[0]["scale_stderr"]
    assert all(r["shared"] == ["scale"] for r in records)
    assert main(["fit", str(path), "--model", "conductor", "--shared", "scale"]) == 2
    assert "add --free-scale" in capsys.readouterr().err


def _metal_file(path, angles_at_650=None):
    data = curves(0.97, seed=11)
    lines = ["theta_deg,R,sigma,wavelength_nm"]
    for w, row in zip((450, 500, 550, 600, 650), data, strict=True):
        keep = slice(None) if w != 650 or angles_at_650 is None else slice(0, angles_at_650)
        lines += [f"{t:g},{r:.6f},{SIGMA:g},{w}" for t, r in zip(THETA[keep], row[keep],
                                                                 strict=True)]  # fmt: skip
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize(
    ("options", "words"),
    [
        (["--free-scale", "--shared", "scale"], "--shared with --model auto"),
        (["--model", "conductor", "--shared", "foo"], "--shared foo: the conductor model fits"),
        (["--model", "dielectric", "--shared", "k"], "--shared k: the dielectric model fits n,"),
        (["--model", "schlick", "--shared", "f90"], "fits f0, scale, theta_offset_deg (f90 held)"),
    ],
)
def test_cli_shared_names_it_cannot_fit_are_one_line(tmp_path, capsys, options, words) -> None:
    """They had ended in a traceback, exit 1; auto would hold two shared values at once."""
    path = _metal_file(tmp_path / "metal.csv")
    assert main(["fit", str(path), *options]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err and "Traceback" not in err


def test_cli_a_curve_needs_points_for_its_own_parameters_only(tmp_path, capsys) -> None:
    """Two points at 650 nm: enough for n and k with the scale shared by the file (the
    check had counted the shared scale as the curve's own and refused the file)."""
    path = _metal_file(tmp_path / "metal.csv", angles_at_650=2)
    code = main(["fit", str(path), "--model", "conductor", "--free-scale", "--shared", "scale",
                 "--json"])  # fmt: skip
    records = json.loads(capsys.readouterr().out)
    assert code == 0 and len(records) == 5
    assert records[-1]["num_points"] == 2 and records[-1]["poorly_determined"]


def test_the_damping_stays_finite_where_no_decrease_was_predicted() -> None:
    """Nielsen's update divides by the predicted decrease: a prediction of 0 (a zero step)
    or below (rounding) counts as a gain of 0, and the damping stays finite and positive."""
    import jax.numpy as jnp

    from fresnel_fit.fit._shared import Joint, _damping

    state = Joint(*(None,) * 4, damping=jnp.full(4, 1e-3), growth=jnp.full(4, 2.0),
                  sse=None, done=None, steps=None)  # fmt: skip
    better = jnp.array([True, True, False, True])
    actual, predicted = jnp.array([1e-9, 1.0, 0.0, 2.0]), jnp.array([0.0, -1e-12, 0.0, 2.0])
    damping, growth = _damping(state, better, actual, predicted)
    assert np.all(np.isfinite(damping)) and np.all(damping > 0)
    # gain 0: up by Nielsen's factor 2; refused: up by the growth; gain 1: down by 3
    np.testing.assert_allclose(damping, [2e-3, 2e-3, 2e-3, 1e-3 / 3])
    np.testing.assert_allclose(growth, [2.0, 2.0, 4.0, 2.0])


@pytest.mark.parametrize(("angles", "few"), [(2, True), (6, False)])
def test_a_group_with_few_points_for_its_shared_parameters_is_flagged(angles, few) -> None:
    """One angle a curve and n shared: each curve pays for no parameter of its own, so the
    group's points count: 2 points for one parameter are too few, 6 are not."""
    theta = np.linspace(10.0, 60.0, angles)[:, None]
    rng = np.random.default_rng(5)
    data = np.stack([reflectance(t, 1.5, 0.0) for t in theta])
    fit = ff.fit_ior(theta, data + rng.normal(0.0, SIGMA, data.shape), sigma=SIGMA, shared=("n",))
    flagged = ["fewer than 4 points per free parameter" in str(r) for r in fit.reason]
    assert all(flagged) if few else not any(flagged)
    if not few:
        np.testing.assert_allclose(fit["n"], 1.5, atol=4 * fit.error("n")[0])


def test_a_fully_shared_fit_starts_from_every_minimum_of_its_curves() -> None:
    """One angle a curve, n shared: each curve alone has a minimum on each side of n = 1,
    and the median of their best ones (both below 1 here) lies in neither basin of the
    joint problem. Started from each curve's minima, the joint fit finds n = 1.5."""
    theta = np.array([[10.0], [35.0]])
    rng = np.random.default_rng(1)
    data = np.stack([reflectance(t, 1.5, 0.0) for t in theta])
    fit = ff.fit_ior(theta, data + rng.normal(0.0, SIGMA, data.shape), sigma=SIGMA, shared=("n",))
    np.testing.assert_allclose(fit["n"], 1.5, atol=4 * fit.error("n")[0])
    assert not np.any(fit.misfit) and fit.poorly_determined.all()  # 2 points, 1 parameter


@pytest.mark.parametrize(("theta", "twin"), [((0.0, 4.0, 8.0), True), ((10.0, 40.0, 60.0), False)])
def test_a_fully_shared_fit_reports_a_twin_its_data_cannot_exclude(theta, twin) -> None:
    """Three curves near normal incidence cannot tell n = 1.5 from its twin 1 / 1.5 even
    together: both are reported. Over 10-60 degrees they can."""
    angles = np.array(theta)[None, :] + np.array([[0.0], [1.0], [2.0]])
    rng = np.random.default_rng(2)
    data = np.stack([reflectance(t, 1.5, 0.0) for t in angles])
    fit = ff.fit_ior(angles, data + rng.normal(0.0, SIGMA, data.shape), sigma=SIGMA, shared=("n",))
    assert fit.ambiguous.all() == twin and fit.ambiguous.any() == twin
    if twin:
        found = sorted([float(fit["n"][0]), fit.alternatives[0][0]["n"]])
        np.testing.assert_allclose(found, [1 / 1.5, 1.5], rtol=0.02)
        assert fit.alternatives[0][0]["chi2"] < float(np.sum(fit.chi2_dof * 3)) + 4
        assert "cannot tell" in fit.reason[0]
    else:
        np.testing.assert_allclose(fit["n"], 1.5, atol=4 * fit.error("n")[0])


def test_a_partly_shared_fit_starts_from_every_basin_of_its_curves() -> None:
    """n shared, a scale per curve: one curve over 0-80 degrees pins n = 1.5, two over 0-20
    degrees alone leave n free (their scale absorbs it), and the median of the three's own
    fits lies below 1. From the median only the joint fit ended at n = 0.065, chi2/dof 8500;
    started from each basin's best minimum it finds the truth, unflagged."""
    theta = np.stack([np.linspace(0.0, 80.0, 17), *[np.linspace(0.0, 20.0, 17)] * 2])
    scales = np.array([[0.97], [1.0], [1.02]])
    rng = np.random.default_rng(1)
    data = scales * np.stack([reflectance(t, 1.5, 0.0) for t in theta])
    data = data + rng.normal(0.0, SIGMA, data.shape)
    fit = ff.fit_ior(theta, data, sigma=SIGMA, free_scale=True, shared=("n",))
    np.testing.assert_allclose(fit["n"], 1.5, atol=4 * fit.error("n")[0])
    assert np.all(np.abs(fit["scale"] - scales[:, 0]) < 4 * fit.error("scale"))
    assert not (fit.misfit.any() or fit.ambiguous.any() or fit.poorly_determined.any())


def test_a_partly_shared_fit_reports_a_twin_its_data_cannot_exclude() -> None:
    """n shared, a goniometer zero per curve, 0-10 degrees: the joint minima at n = 1.5 and
    its twin 1 / 1.5 lie within delta chi2 < 4, each with its own offsets; both are
    reported, whichever is the best."""
    theta = np.linspace(0.0, 10.0, 9)
    rng = np.random.default_rng(3)
    data = np.stack([reflectance(theta + offset, 1.5, 0.0) for offset in (0.3, -0.2)])
    data = data + rng.normal(0.0, 1e-4, data.shape)
    fit = ff.fit_ior(theta, data, sigma=1e-4, free_theta_offset=True, shared=("n",))
    assert fit.ambiguous.all()
    for i in range(2):
        found = sorted([float(fit["n"][i]), fit.alternatives[i][0]["n"]])
        np.testing.assert_allclose(found, [1 / 1.5, 1.5], rtol=1e-3)
        assert "cannot tell n = " in fit.reason[i]


def test_a_shared_offset_on_one_members_bound_flags_every_member() -> None:
    """One goniometer zero for a curve to 88 degrees and one to 70: the group's box stops
    the offset at 2 degrees (the first curve's grazing); resting there, the shared value
    describes no minimum for either curve, so both are flagged, not only the first."""
    theta = np.stack([np.linspace(5.0, 88.0, 25), np.linspace(5.0, 70.0, 25)])
    rng = np.random.default_rng(8)
    clean = np.stack([reflectance(t + 1.5, n, 0.0) for t, n in zip(theta, (1.5, 1.6), strict=True)])
    data = 0.93 * clean + rng.normal(0.0, SIGMA, clean.shape)
    fit = ff.fit_ior(
        theta, data, sigma=SIGMA, free_scale=True, free_theta_offset=True,
        shared=("theta_offset_deg",),
    )  # fmt: skip
    np.testing.assert_array_equal(fit["theta_offset_deg"], 2.0)  # on the bound
    assert fit.poorly_determined.all()
    assert all("rests on a bound" in reason for reason in fit.reason)


def test_a_joint_fit_with_k_held_at_zero_by_its_bound_converges() -> None:
    """Two absorbing and two transparent curves, one scale: the transparent curves' k**2
    sits on its bound 0 with the gradient pushing out. Solved for and clipped, it had given
    the other parameters steps for a move the box forbids, and the joint solve crawled past
    its step limit ('did not converge' on every curve, in 3 seeds of 5)."""
    theta = np.arange(0.0, 89.0, 4.0)
    truths = [(2.2, 1.6), (2.6, 0.9), (2.35, 0.0), (2.3, 0.0)]
    clean = np.stack([reflectance(theta, n, k) for n, k in truths])
    for seed in (100, 103, 104):  # 3 of 5 draws had run past the step limit
        rng = np.random.default_rng(seed)
        data = 0.96 * clean + rng.normal(0.0, SIGMA, clean.shape)
        fit = ff.fit_nk(theta, data, sigma=SIGMA, free_scale=True, shared=("scale",))
        assert fit.converged.all() and not fit.misfit.any(), seed
        assert np.all(np.abs(fit["scale"] - 0.96) < 4 * fit.error("scale"))
        assert np.all(np.abs(fit["n"] - [n for n, _ in truths]) < 4 * fit.error("n"))


def test_a_joint_fit_under_total_internal_reflection_converges() -> None:
    """Glass -> air (n_i = 1.5, n = 1, k = 0), three curves, one scale: past the critical
    angle R falls as sqrt(k**2), and the joint steps, each lowering chi2 by more than 1e-12
    of itself, crawled to the step limit (every curve "max steps reached"). A step below
    the one-curve solver's tolerance now ends the fit, as it ends the one-curve solve."""
    theta = np.arange(0.0, 89.0, 4.0)
    clean = reflectance(theta, 1.0 / 1.5, 0.0)  # the relative index: n_i = 1.5 to n = 1
    data = 1.02 * clean + np.random.default_rng(7).normal(0.0, SIGMA, (3, theta.size))
    fit = ff.fit_nk(theta, data, sigma=SIGMA, n_i=1.5, free_scale=True, shared=("scale",))
    assert fit.converged.all() and not fit.misfit.any(), fit.message
    assert np.all(np.abs(fit["scale"] - 1.02) < 4 * fit.error("scale"))
    assert np.all(np.abs(fit["n"] - 1.0) < 4 * fit.error("n"))
    assert np.all(np.isfinite(fit.k_upper_95))  # k consistent with 0, its limit exact


def test_an_exact_upper_limit_includes_the_shared_scales_uncertainty() -> None:
    """Glass to air past the critical angle: R falls linearly in k, so k's upper limit is
    the exact profile's. With a shared scale, the profile of one curve's k must let the
    scale (and the other curve) move; held at its fitted value the limit was a sixth too
    tight. Against scipy's profile of the dense joint problem on an independent model."""
    theta, n_i, sigma = np.linspace(10.0, 80.0, 15), 1.5, 0.01
    c = np.cos(np.radians(theta)).astype(complex)

    def model(n: float, k: float) -> np.ndarray:
        eta, s2 = (n + 1j * k) / n_i, 1 - c * c
        ct = np.sqrt(eta * eta - s2) / eta
        rs, rp = (c - eta * ct) / (c + eta * ct), (eta * c - ct) / (eta * c + ct)
        return np.asarray(0.5 * (abs(rs) ** 2 + abs(rp) ** 2))

    rng = np.random.default_rng(3)
    data = np.stack([model(n, 0.0) + rng.normal(0.0, sigma, theta.size) for n in (1.0, 1.05)])
    fit = ff.fit_nk(theta, data, sigma=sigma, n_i=n_i, free_scale=True, shared=("scale",))
    assert not fit.flagged.any()

    def profile(k0: float) -> float:
        def residuals(p: np.ndarray) -> np.ndarray:
            n0, n1, k1, s = p
            return np.concatenate([s * model(n0, k0) - data[0], s * model(n1, k1) - data[1]])

        start = [fit["n"][0], fit["n"][1], max(fit["k"][1], 1e-6), fit["scale"][0]]
        bounds = ([0.1, 0.1, 0.0, 0.5], [5.0, 5.0, 1.0, 1.5])
        found = scipy.optimize.least_squares(
            residuals, start, bounds=bounds, xtol=1e-15, ftol=1e-15, gtol=1e-15
        )
        return float(np.sum(found.fun**2) / sigma**2)

    lowest = min(profile(k) for k in (0.0, 1e-5, 1e-4))
    limit = scipy.optimize.brentq(lambda k: profile(k) - lowest - 2.7055, 1e-5, 0.1, xtol=1e-9)
    assert fit.upper_limit("k")[0] == pytest.approx(limit, rel=5e-3)
