"""Perceptual error and fitted renderer parameters (`ff.appearance_error`,
`ff.fit_renderer_params`): CIEDE2000 recomputed by colour-science from independently computed
colours, the matched tint exact at cos = 1/7, the cosine weights, fits that never worsen the
mean they minimise and stay in the renderers' ranges, a coated surface, the docs' table, and
bad input."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import colour
import numpy as np
import pytest

import fresnel_fit as ff
from fresnel_fit._appearance import _weights, model_rgb

ROOT = Path(__file__).resolve().parents[1]
GOLD = ff.materials.load("gold")
SPECTRUM = (GOLD.wavelength_nm, GOLD.n, GOLD.k)


def _lab(rgb: np.ndarray) -> np.ndarray:
    space = colour.RGB_COLOURSPACES["sRGB"]
    return colour.XYZ_to_Lab(
        colour.RGB_to_XYZ(rgb, space, illuminant=space.whitepoint), space.whitepoint
    )


def test_delta_e_is_colour_sciences_between_the_exact_and_the_model_colour() -> None:
    theta = np.array([0.0, 45.0, 80.0])
    err = ff.appearance_error(*SPECTRUM, model="schlick", theta_deg=theta)
    exact = np.asarray(ff.rgb_reflectance(*SPECTRUM, theta))
    approx = np.asarray(ff.schlick(np.cos(np.radians(theta))[:, None], np.clip(exact[0], 0, 1)))
    expected = colour.delta_E(_lab(approx), _lab(exact), method="CIE 2000")
    np.testing.assert_allclose(err.delta_e, expected, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(err.max_abs_error, np.abs(approx - exact).max(axis=0), atol=1e-12)


def test_the_matched_tint_is_exact_at_cos_one_seventh() -> None:
    theta_bar = math.degrees(math.acos(1 / 7))
    err = ff.appearance_error(*SPECTRUM, model="f82", theta_deg=[theta_bar])
    np.testing.assert_allclose(err.model_rgb, err.exact_rgb, rtol=1e-12)
    assert err.max_delta_e < 1e-9


def test_generalized_schlick_at_five_is_schlick() -> None:
    a = ff.appearance_error(*SPECTRUM, model="schlick")
    b = ff.appearance_error(*SPECTRUM, model="generalized_schlick")
    np.testing.assert_allclose(a.delta_e, b.delta_e, rtol=1e-12, atol=1e-12)


def test_cosine_weights_integrate_the_hemisphere() -> None:
    """sum w sin^2 = int sin^3 cos / int sin cos = 1/2."""
    theta = np.linspace(0.0, 90.0, 181)
    w = _weights(theta)
    assert w.sum() == pytest.approx(1.0)
    assert np.sum(w * np.sin(np.radians(theta)) ** 2) == pytest.approx(0.5, abs=1e-4)


@pytest.mark.parametrize("name", ["copper", "titanium"])
@pytest.mark.parametrize("metric", ["delta_e", "reflectance"])
def test_fits_never_worsen_what_they_minimise_and_stay_in_range(name: str, metric: str) -> None:
    m = ff.materials.load(name)
    fit = ff.fit_renderer_params(m.wavelength_nm, m.n, m.k, model="f82", metric=metric)
    assert fit.converged
    for key in ("f0", "f82_tint"):
        assert np.all((fit.params[key] >= 0) & (fit.params[key] <= 1))
    w = _weights(fit.error.theta_deg)
    if metric == "delta_e":
        assert np.sum(w * fit.error.delta_e**2) <= np.sum(w * fit.matched.delta_e**2) * (1 + 1e-9)
    else:

        def mse(e: ff.AppearanceError) -> float:
            return float(np.sum(w[:, None] * (e.model_rgb - e.exact_rgb) ** 2))

        assert mse(fit.error) <= mse(fit.matched) * (1 + 1e-9)


def test_a_zero_thickness_coating_is_the_bare_metal() -> None:
    bare = ff.appearance_error(*SPECTRUM, model="f82", theta_deg=[0.0, 60.0, 85.0])
    coated = ff.appearance_error(
        stack=ff.Stack("air", [ff.Layer(1.46, 0.0)], "gold"),
        model="f82",
        theta_deg=[0.0, 60.0, 85.0],
    )
    np.testing.assert_allclose(coated.exact_rgb, bare.exact_rgb, rtol=1e-10)
    np.testing.assert_allclose(coated.delta_e, bare.delta_e, atol=1e-8)


def test_a_coating_changes_the_colour_the_model_must_match() -> None:
    coated = ff.Stack("air", [ff.Layer(1.46, 120.0)], "gold")
    err = ff.appearance_error(stack=coated, model="f82")
    bare = ff.appearance_error(*SPECTRUM, model="f82")
    assert not np.allclose(err.exact_rgb, bare.exact_rgb, atol=1e-3)
    rgb = model_rgb("f82", err.params, np.array([1.0]))
    np.testing.assert_allclose(rgb[0], np.clip(err.exact_rgb[0], 0, 1), rtol=1e-12)


def test_the_docs_table_is_the_librarys() -> None:
    """Two metals' rows of docs/renderer.md (every table), recomputed from the library by the
    script that writes them (the whole table: `renderer_table.py --check`): the text exactly,
    the numbers to their last digit, the fitted ones to the fit's resolution."""
    spec = importlib.util.spec_from_file_location(
        "renderer_table", ROOT / "data" / "renderer" / "renderer_table.py"
    )
    assert spec is not None and spec.loader is not None
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    doc = (ROOT / "docs" / "renderer.md").read_text().splitlines()
    fresh = script.tables(script.metal_rows(["gold", "titanium"])).splitlines()
    wanted = ("| metal", "| gold", "| titanium", "| Au", "| Ti")
    kept = [line for line in doc if line.startswith(wanted)]
    assert len([line for line in fresh if line.startswith(wanted[1:])]) == 6
    fresh_kept = [line for line in fresh if line.startswith(wanted)]
    assert script.agree("\n".join(kept), "\n".join(fresh_kept))


def test_the_docs_table_check_tells_apart_what_it_should() -> None:
    spec = importlib.util.spec_from_file_location(
        "renderer_table", ROOT / "data" / "renderer" / "renderer_table.py"
    )
    assert spec is not None and spec.loader is not None
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    head = "| metal | F0 matched | tint fitted |\n"
    assert script.agree(head + "| gold | 0.9996 | 0.9996 |", head + "| gold | 0.9995 | 0.9950 |")
    assert not script.agree(head + "| gold | 0.9996 | 1 |", head + "| gold | 0.9993 | 1 |")
    assert not script.agree(head + "| gold | 1 | 0.9996 |", head + "| gold | 1 | 0.9800 |")
    assert not script.agree(head + "| gold | 1 | 1 |", head + "| gold | 1 | 1 at 85° |")


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"model": "beckmann"}, "model must be one of"),
        ({"metric": "psnr"}, "metric must be one of"),
        ({"colourspace": "P3"}, "colourspace must be one of"),
        ({"theta_deg": [95.0]}, "theta_deg"),
    ],
)
def test_bad_input_is_one_line(kwargs: dict, words: str) -> None:
    with pytest.raises(ValueError) as error:
        ff.fit_renderer_params(*SPECTRUM, **kwargs)
    assert words in str(error.value) and "\n" not in str(error.value)


def test_bad_params_and_sources_are_one_line() -> None:
    with pytest.raises(ValueError, match="takes f0, f82_tint"):
        ff.appearance_error(*SPECTRUM, model="f82", params={"f0": [1, 1, 1]})
    with pytest.raises(ValueError, match="not both"):
        ff.appearance_error(*SPECTRUM, stack=ff.Stack("air", [], "gold"))
    with pytest.raises(ValueError, match="or stack="):
        ff.appearance_error(model="f82")
