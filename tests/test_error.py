"""schlick_error against errors computed independently with numpy complex arithmetic."""

import numpy as np
import pytest

import fresnel_fit as ff

THETA = np.linspace(0.0, 90.0, 1801)


def _exact(theta_deg, n, k=0.0, n_i=1.0, polarization="unpolarized"):
    """Textbook Fresnel in numpy complex128 (not the package's real-arithmetic form)."""
    c = np.cos(np.radians(theta_deg))
    index = complex(n, k)
    root = np.sqrt(index * index - n_i * n_i * (1 - c * c) + 0j)
    root = np.where(root.imag < 0, -root, root)
    r_s = np.abs((n_i * c - root) / (n_i * c + root)) ** 2
    r_p = np.abs((index * index * c - n_i * root) / (index * index * c + n_i * root)) ** 2
    return {"s": r_s, "p": r_p, "unpolarized": 0.5 * (r_s + r_p)}[polarization]


def _schlick(theta_deg, f0):
    return f0 + (1 - f0) * (1 - np.cos(np.radians(theta_deg))) ** 5


def test_glass_matches_the_known_figures_and_an_independent_computation():
    report = ff.schlick_error(1.5)
    # the figures users quote: about 0.036 near 85 degrees, about 23 % near 56 degrees
    assert report.max_abs_error == pytest.approx(0.036, abs=0.001)
    assert report.max_abs_error_theta_deg == pytest.approx(85, abs=1)
    assert report.max_rel_error == pytest.approx(0.23, abs=0.005)
    assert report.max_rel_error_theta_deg == pytest.approx(56, abs=1)
    # and every field against numpy on the same grid
    exact = _exact(THETA, 1.5)
    diff = _schlick(THETA, 0.04) - exact
    assert report.f0 == pytest.approx(0.04, rel=1e-14)
    assert report.max_abs_error == pytest.approx(np.abs(diff).max(), rel=1e-12)
    assert report.max_abs_error_theta_deg == THETA[np.abs(diff).argmax()]
    rel = np.abs(diff) / exact
    assert report.max_rel_error == pytest.approx(rel.max(), rel=1e-12)
    assert report.max_rel_error_theta_deg == THETA[rel.argmax()]
    assert report.rms_error == pytest.approx(np.sqrt(np.mean(diff**2)), rel=1e-12)
    t = np.radians(THETA)
    density = np.cos(t) * np.sin(t)
    hemi = np.trapezoid(np.abs(diff) * density, t) / np.trapezoid(density, t)
    bias = np.trapezoid(diff * density, t) / np.trapezoid(density, t)
    assert report.hemispherical_error == pytest.approx(hemi, rel=1e-10)
    assert report.hemispherical_bias == pytest.approx(bias, rel=1e-10)


def test_hemispherical_bias_is_the_albedo_error():
    """2 int (F_schlick - F_exact) mu dmu, with Schlick's integral in closed form."""
    report = ff.schlick_error(1.5, theta_deg=np.linspace(0, 90, 20001))
    mu = np.linspace(0, 1, 200001)
    exact_albedo = np.trapezoid(2 * mu * _exact(np.degrees(np.arccos(mu)), 1.5), mu)
    schlick_albedo = 0.04 + 0.96 * 2 / 42  # 2 int (1 - mu)^5 mu dmu = 2 / 42
    assert report.hemispherical_bias == pytest.approx(schlick_albedo - exact_albedo, abs=1e-7)


def test_schlick_fit_finds_the_least_squares_f0():
    for n, k in [(1.5, 0.0), (0.958, 6.69), (3.18, 3.33)]:
        report = ff.schlick_error(n, k, model="schlick_fit")
        exact = _exact(THETA, n, k)
        w = (1 - np.cos(np.radians(THETA))) ** 5
        (f0,), *_ = np.linalg.lstsq((1 - w)[:, None], exact - w, rcond=None)
        assert report.f0 == pytest.approx(f0, rel=1e-10)
        assert report.rms_error <= ff.schlick_error(n, k).rms_error


def test_f82_is_exact_at_its_anchor_and_repairs_metals():
    anchor = np.degrees(np.arccos(1 / 7))
    grid = np.sort(np.append(np.linspace(0, 90, 181), anchor))
    for n, k in [(0.958, 6.69), (3.18, 3.33)]:  # aluminium, chromium
        f82 = ff.schlick_error(n, k, model="f82", theta_deg=grid)
        exact = _exact(grid, n, k)
        tint = float(ff.f82_tint_from_nk(n, k))
        approx = np.asarray(ff.schlick_f82(np.cos(np.radians(grid)), f82.f0, f82.f82_tint))
        i = np.searchsorted(grid, anchor)
        assert abs(approx[i] - exact[i]) < 1e-6
        assert f82.f82_tint == pytest.approx(tint, rel=1e-6)
        assert f82.max_abs_error < 0.5 * ff.schlick_error(n, k, theta_deg=grid).max_abs_error


def test_vectorised_over_a_plane_equals_scalar_calls():
    n, k = np.meshgrid([0.2, 1.0, 2.5], [0.0, 1.0, 4.0], indexing="ij")
    plane = ff.schlick_error(n, k, model="f82")
    assert plane.max_abs_error.shape == (3, 3)
    for i, j in [(0, 0), (1, 2), (2, 1)]:
        one = ff.schlick_error(n[i, j], k[i, j], model="f82")
        assert plane.max_abs_error[i, j] == pytest.approx(float(one.max_abs_error), rel=1e-14)
        assert plane.f82_tint[i, j] == pytest.approx(float(one.f82_tint), rel=1e-14)


def test_a_callable_model_and_the_dielectric_model():
    def my_schlick(c, n, k, n_i):
        f0 = ((n - n_i) ** 2 + k**2) / ((n + n_i) ** 2 + k**2)
        return f0 + (1 - f0) * (1 - c) ** 5

    mine = ff.schlick_error(2.0, 1.0, model=my_schlick)
    builtin = ff.schlick_error(2.0, 1.0)
    assert mine.model == "my_schlick"
    assert mine.max_abs_error == pytest.approx(float(builtin.max_abs_error), rel=1e-12)
    assert mine.f0 == pytest.approx(float(builtin.f0), rel=1e-12)
    assert ff.schlick_error(1.5, model="dielectric").max_abs_error == 0
    gold = ff.schlick_error(0.47, 2.4, model="dielectric")  # dropping k: badly wrong
    dropped = np.abs(_exact(THETA, 0.47, 0) - _exact(THETA, 0.47, 2.4)).max()
    assert gold.max_abs_error == pytest.approx(dropped)


def test_polarised_errors_and_brewster():
    p = ff.schlick_error(1.5, polarization="p", theta_deg=[0, np.degrees(np.arctan(1.5)), 80])
    assert np.isinf(p.max_rel_error) or p.max_rel_error > 1e6  # exact R_p ~ 0 at Brewster
    s = ff.schlick_error(1.5, polarization="s")
    diff = np.abs(_schlick(THETA, 0.04) - _exact(THETA, 1.5, polarization="s"))
    assert s.max_abs_error == pytest.approx(diff.max(), rel=1e-12)


def test_total_internal_reflection_from_inside_glass():
    inside = ff.schlick_error(1.0, n_i=1.5)  # Schlick knows nothing of the critical angle
    diff = np.abs(_schlick(THETA, 0.04) - _exact(THETA, 1.0, n_i=1.5))
    assert inside.max_abs_error == pytest.approx(diff.max(), rel=1e-12)
    assert inside.max_abs_error > 0.5


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"n": 0.0}, "n: every value must be finite and > 0"),
        ({"n": 1.5, "k": -1.0}, "k: every value"),
        ({"n": 1.5, "n_i": np.nan}, "n_i: every value"),
        ({"n": 1.5, "model": "fancy"}, "model must be one of"),
        ({"n": 1.5, "polarization": "q"}, "polarization must be one of"),
        ({"n": 1.5, "theta_deg": [0, 95]}, r"theta_deg: every angle must lie in \[0, 90\]"),
        ({"n": 1.5, "theta_deg": [10, 5]}, "strictly increasing"),
        ({"n": 1.5, "theta_deg": [10]}, "at least 2 angles"),
    ],
)
def test_bad_input_names_the_parameter(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ff.schlick_error(**kwargs)


def test_report_as_dict():
    d = ff.schlick_error(1.5).as_dict()
    assert d["model"] == "schlick" and isinstance(d["max_abs_error"], float)
    assert np.isnan(d["f82_tint"])
