"""The library materials' fitted dispersions: honest deviations, published formulas recovered,
smooth values between the tabulated points, bad wavelengths refused, and the docs' table."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fresnel_fit as ff
from dispersion_data import SILICA

ROOT = Path(__file__).resolve().parents[1]
STORED = json.loads((ROOT / "src/fresnel_fit/materials_data/dispersions.json").read_text())
#: Schott's catalogue Sellmeier coefficients of N-BK7 (C in um**2).
N_BK7 = {"B1": 1.03961212, "C1": 0.00600069867, "B2": 0.231792344, "C2": 0.0200179144,
         "B3": 1.01046945, "C3": 103.560653}  # fmt: skip


def _deviations(material: ff.materials.Material) -> dict[str, float]:
    index = material.dispersion(material.wavelength_nm)
    table = material.n + 1j * material.k
    return {
        "n": float(np.max(np.abs(index.real - material.n))),
        "k": float(np.max(np.abs(index.imag - material.k))),
        "relative": float(np.max(np.abs(index - table) / np.abs(table))),
    }


@pytest.mark.parametrize("name", ff.materials.names())
def test_every_material_carries_a_kk_consistent_fit_whose_stated_deviation_is_true(name) -> None:
    material = ff.materials.load(name)
    fitted = material.fitted
    assert fitted is not None and set(STORED) == set(ff.materials.names())
    assert ff.dispersion.from_spec(fitted.dispersion).kk_consistent
    assert fitted.wavelength_nm == (material.wavelength_nm[0], material.wavelength_nm[-1])
    measured = _deviations(material)
    for key, value in measured.items():  # stored to three digits
        assert value == pytest.approx(fitted.max_deviation[key], rel=6e-3, abs=1e-12), key
    # metals within 3 % of |n + ik| (the tables' own scatter), dielectrics within 0.1 %
    assert measured["relative"] < (0.03 if material.kind == "metal" else 1e-3)


@pytest.mark.parametrize(
    ("name", "published"), [("bk7", N_BK7), ("fused_silica", SILICA)], ids=["N-BK7", "silica"]
)
def test_glass_fits_recover_the_published_sellmeier_formulas(name, published) -> None:
    """The library's glasses are tabulated from Schott's and Malitson's formulas (rounded to
    5-6 digits): their fitted Sellmeier agrees with the formula at any wavelength."""
    w = np.linspace(380.0, 780.0, 173)  # between and on the tabulated points
    with jax.enable_x64(True):
        formula = np.asarray(ff.dispersion.Sellmeier(3)(w, published)).real
    assert np.max(np.abs(ff.materials.load(name).dispersion(w).real - formula)) < 2e-5


def test_between_tabulated_points_the_fit_is_close_to_the_table() -> None:
    """Midway between two tabulated points the fitted index lies within its stated deviation
    of the table's linear interpolation, plus the interpolation's own error there (half the
    second difference of the table)."""
    for name in ff.materials.names():
        material = ff.materials.load(name)
        w = material.wavelength_nm
        middle = 0.5 * (w[1:-1] + w[2:])
        table = np.interp(middle, w, material.n) + 1j * np.interp(middle, w, material.k)
        index = material.n + 1j * material.k
        curvature = np.abs(index[:-2] - 2 * index[1:-1] + index[2:])
        bound = np.hypot(material.fitted.max_deviation["n"], material.fitted.max_deviation["k"])
        assert np.all(np.abs(material.dispersion(middle) - table) <= bound + curvature), name


@pytest.mark.parametrize("bad", [300.0, 800.0, np.nan])
def test_wavelengths_outside_the_fitted_range_are_refused_in_one_line(bad) -> None:
    with pytest.raises(ValueError) as error:
        ff.materials.load("gold").dispersion([500.0, bad])
    message = str(error.value)
    assert "wavelength_nm" in message and "380-780 nm" in message and "\n" not in message


def test_the_fitting_script_reproduces_a_stored_fit() -> None:
    path = ROOT / "data/materials/fit_dispersions.py"
    spec = importlib.util.spec_from_file_location("fit_dispersions", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    stored = STORED["fused_silica"]
    entry = script.fit_one(ff.materials.load("fused_silica"), stored["dispersion"])
    assert entry["deviation"]["relative"] == pytest.approx(
        stored["max_deviation"]["relative"], rel=1e-2
    )


def test_the_docs_list_every_fit() -> None:
    text = (ROOT / "docs/dispersion.md").read_text()
    rows = dict(re.findall(r"^\| `(\w+)` \| `([\w:-]+)` \|", text, flags=re.MULTILINE))
    assert rows == {name: entry["dispersion"] for name, entry in STORED.items()}
    for name, entry in STORED.items():
        line = next(row for row in text.splitlines() if row.startswith(f"| `{name}` |"))
        assert f"{100 * entry['max_deviation']['relative']:.2g} %" in line, name


def test_dispersion_is_traceable_under_jit_and_grad() -> None:
    """Inside jax.jit the fitted dispersion gives the numpy call's values; its derivative in
    the wavelength matches central differences; outside the range it is NaN, with finite
    gradients, rather than an extrapolated number."""
    gold = ff.materials.load("gold")
    w = np.array([381.0, 552.5, 779.0])
    traced = jax.jit(gold.dispersion)(jnp.asarray(w))
    np.testing.assert_allclose(np.asarray(traced), gold.dispersion(w), rtol=1e-13)

    def n_of(w):
        return jnp.real(gold.dispersion(w))

    slope = jax.grad(n_of)(jnp.asarray(552.5))
    h = 1e-3
    central = (gold.dispersion(552.5 + h).real - gold.dispersion(552.5 - h).real) / (2 * h)
    np.testing.assert_allclose(float(slope), float(central), rtol=1e-6)
    outside = jax.jit(gold.dispersion)(jnp.asarray([300.0, 900.0]))
    assert np.all(np.isnan(np.asarray(outside)))
    assert float(jax.grad(n_of)(jnp.asarray(900.0))) == 0.0
