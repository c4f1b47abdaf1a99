"""Dispersion models against independent references: Malitson's published indices of fused
silica, an independent complex-number form of Rakić's Drude–Lorentz model, a numerical
Kramers–Kronig integral of the Tauc–Lorentz epsilon_2, and finite differences."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate

import fresnel_fit as ff
from fresnel_fit.dispersion._kramers_kronig import MIN_WAVELENGTHS

d = ff.dispersion
SILICA = {"B1": 0.6961663, "C1": 0.0684043**2, "B2": 0.4079426, "C2": 0.1162414**2,
          "B3": 0.8974794, "C3": 9.896161**2}  # fmt: skip
#: Malitson (1965), Table I: measured n of fused silica at 20 C (wavelength in nm).
MALITSON_MEASURED = ((404.656, 1.46962), (546.074, 1.46008), (656.272, 1.45637),
                     (1013.98, 1.45024))  # fmt: skip
SI_TL = {"eps_inf": 1.0, "Eg_eV": 1.2, "A1_eV": 122.0, "E01_eV": 3.45, "C1_eV": 2.54}


def test_sellmeier_reproduces_malitsons_measured_indices_of_fused_silica() -> None:
    w, n = np.array(MALITSON_MEASURED).T
    fitted = d.Sellmeier(3)(w, SILICA)
    # the published formula fits the measurements to 1e-5
    np.testing.assert_allclose(fitted.real, n, atol=1e-5)
    assert np.all(fitted.imag == 0)


def rakic_numpy(w: np.ndarray, p: dict) -> np.ndarray:
    """Rakić's eq. 3-5 as published (exp(+i omega t), epsilon = e1 - i e2), in numpy."""
    omega = 1239.841984 / w
    eps = 1 - p["f0"] * p["wp_eV"] ** 2 / (omega * (omega - 1j * p["gamma0_eV"]))
    for j in range(1, 6):
        eps += (
            p[f"f{j}"]
            * p["wp_eV"] ** 2
            / (p[f"omega{j}_eV"] ** 2 - omega**2 + 1j * omega * p[f"gamma{j}_eV"])
        )
    return np.conj(np.sqrt(eps))  # n - ik -> n + ik


@pytest.mark.parametrize("metal", ["silver", "gold"])
def test_drude_lorentz_is_rakics_published_form(metal: str) -> None:
    w = np.linspace(250.0, 2000.0, 50)
    index = d.DrudeLorentz(5)(w, d.RAKIC[metal])
    np.testing.assert_allclose(index, rakic_numpy(w, d.RAKIC[metal]), rtol=1e-12)
    assert np.all(index.imag > 0)


def test_drude_plus_lorentz_is_drude_lorentz() -> None:
    summed = d.Drude() + d.Lorentz(1, eps_inf=False)
    assert summed.names == ("eps_inf", "wp_eV", "gamma_eV", "A1_eV2", "E1_eV", "G1_eV")
    p = {"eps_inf": 1.3, "wp_eV": 8.0, "gamma_eV": 0.07, "A1_eV2": 20.0, "E1_eV": 3.0,
         "G1_eV": 0.8}  # fmt: skip
    dl = {"eps_inf": 1.3, "wp_eV": 8.0, "f0": 1.0, "gamma0_eV": 0.07, "f1": 20.0 / 64,
          "omega1_eV": 3.0, "gamma1_eV": 0.8}  # fmt: skip
    w = np.linspace(300.0, 900.0, 7)
    np.testing.assert_allclose(summed.epsilon(w, p), d.DrudeLorentz(1).epsilon(w, dl), rtol=1e-12)
    assert summed.kk_consistent and not (summed + d.Cauchy()).kk_consistent
    # a name both terms have is told apart
    assert (d.Drude() + d.Lorentz(1)).names[3] == "eps_inf_2"


@pytest.mark.parametrize("energy", [0.5, 1.2, 1.5, 2.0, 3.45, 4.0, 6.0])
def test_tauc_lorentz_epsilon_1_is_the_kramers_kronig_integral_of_epsilon_2(energy: float) -> None:
    model = d.TaucLorentz(1)
    a, e0, c, gap = SI_TL["A1_eV"], SI_TL["E01_eV"], SI_TL["C1_eV"], SI_TL["Eg_eV"]

    def eps2(x: float) -> float:  # Jellison and Modine's eq. 1, in plain Python
        if x <= gap:
            return 0.0
        return a * e0 * c * (x - gap) ** 2 / (((x * x - e0 * e0) ** 2 + c * c * x * x) * x)

    model_eps2 = model.epsilon_parts(jnp.asarray(1239.841984 / energy), SI_TL)[1]
    np.testing.assert_allclose(float(model_eps2), eps2(energy), rtol=1e-12)

    top = 80.0
    if energy > gap:  # principal value: quad's Cauchy weight 1 / (x - E)
        core = scipy.integrate.quad(
            lambda x: x * eps2(x) / (x + energy), gap, top, weight="cauchy", wvar=energy,
            limit=400,
        )[0]  # fmt: skip
    else:
        core = scipy.integrate.quad(lambda x: x * eps2(x) / (x * x - energy**2), gap, top)[0]
    tail = scipy.integrate.quad(lambda x: x * eps2(x) / (x * x - energy**2), top, np.inf)[0]
    eps1 = float(model.epsilon_parts(jnp.asarray(1239.841984 / energy), SI_TL)[0])
    np.testing.assert_allclose(eps1, SI_TL["eps_inf"] + 2 / np.pi * (core + tail), rtol=1e-9)


def finite_difference(f, x: float, h: float = 1e-6) -> float:
    return (f(x + h) - f(x - h)) / (2 * h)


@pytest.mark.parametrize(
    ("model", "params", "name", "wavelength"),
    [
        (d.Sellmeier(3), SILICA, "B1", 600.0),  # k = 0 identically
        (d.TaucLorentz(1), SI_TL, "Eg_eV", 1239.841984 / 1.2),  # at the gap
        (d.TaucLorentz(1), SI_TL, "A1_eV", 2000.0),  # below the gap: k = 0
        (d.TaucLorentz(1), SI_TL, "C1_eV", 400.0),
        (d.DrudeLorentz(5), d.RAKIC["gold"], "gamma0_eV", 700.0),
        (d.Cauchy(urbach=True), {"A": 1.5, "B": 0.004, "C": 0.0, "k0": 1e-9,
                                 "urbach_per_eV": 1.5, "edge_eV": 3.5}, "k0", 500.0),
    ],
)  # fmt: skip
def test_gradients_are_finite_and_match_finite_differences(model, params, name, wavelength) -> None:
    for part in (0, 1):

        def f(x, part=part):
            return model.nk(jnp.asarray(wavelength), {**params, name: x})[part]

        grad = float(jax.grad(f)(jnp.asarray(params[name])))
        assert np.isfinite(grad)
        if name == "Eg_eV":  # one-sided at the gap: compare with the side above
            reference = (float(f(params[name])) - float(f(params[name] - 1e-7))) / 1e-7
        else:
            reference = finite_difference(lambda x: float(f(x)), params[name])
        # (at the gap k rises as (E - Eg)**2: its one-sided difference is O(h), not 0)
        np.testing.assert_allclose(grad, reference, rtol=1e-4, atol=1e-6)


def test_k_of_a_nearly_transparent_medium_is_exact_to_rounding() -> None:
    n, k = d.nk_from_epsilon(jnp.asarray(2.25), jnp.asarray(3e-12))
    assert float(n) == 1.5 and abs(float(k) / 1e-12 - 1) < 1e-12


def test_kramers_kronig_residual_tells_consistent_spectra_from_inconsistent_ones() -> None:
    w = np.linspace(300.0, 1200.0, 91)
    ripple = 1 + 0.02 * np.sin(w / 100)
    for model, params in ((d.DrudeLorentz(5), d.RAKIC["gold"]), (d.TaucLorentz(1), SI_TL)):
        n, k = model.nk(w, params)
        assert ff.kramers_kronig_residual(w, n, k).relative < 3e-3
    n, k = d.TaucLorentz(1).nk(w, SI_TL)
    assert ff.kramers_kronig_residual(w, np.asarray(n) * ripple, k).relative > 7e-3
    n, k = d.DrudeLorentz(5).nk(w, d.RAKIC["gold"])
    assert ff.kramers_kronig_residual(w, n, np.asarray(k) * ripple).relative > 7e-3


def test_kramers_kronig_residual_needs_more_points_than_its_background_can_fit() -> None:
    """With 6-8 wavelengths the six background terms fitted any spectrum exactly: random
    n, k came out 'consistent' to 1e-13. The fewest wavelengths now taken leave random
    spectra far from consistent and a Drude-Lorentz metal at its floor."""
    rng = np.random.default_rng(0)
    w = np.linspace(380.0, 780.0, MIN_WAVELENGTHS)
    for _ in range(20):
        n, k = rng.uniform(0.2, 2.0, w.size), rng.uniform(0.0, 4.0, w.size)
        assert ff.kramers_kronig_residual(w, n, k).relative > 0.1
    n, k = d.DrudeLorentz(5).nk(w, d.RAKIC["gold"])
    assert ff.kramers_kronig_residual(w, n, k).relative < 3e-3
    few = np.linspace(380.0, 780.0, MIN_WAVELENGTHS - 1)
    ones = np.ones(few.size)
    for args, words in (
        ((few, ones, ones), "needs 14 or more"),
        ((w, np.full(w.size, np.nan), np.ones(w.size)), "n: every value finite"),
        ((w, np.ones(w.size), -np.ones(w.size)), "k: every value finite and >= 0"),
    ):
        with pytest.raises(ValueError, match=words):
            ff.kramers_kronig_residual(*args)


def test_tabulated_interpolates_and_knows_its_range() -> None:
    gold = ff.materials.load("gold")
    table = d.Tabulated(gold.wavelength_nm, gold.n, gold.k)
    index = table(np.array([402.5, 611.0]))
    np.testing.assert_allclose(index.real, np.interp([402.5, 611.0], gold.wavelength_nm, gold.n))
    with pytest.raises(ValueError, match="outside the tabulated model's range"):
        table.check_wavelengths([300.0, 500.0])


def test_parameters_are_fit_parameters_with_domains() -> None:
    for model in (d.Cauchy(), d.Sellmeier(2), d.Drude(), d.DrudeLorentz(3), d.TaucLorentz(2)):
        assert all(isinstance(p, ff.Parameter) for p in model.parameters)
        assert len(set(model.names)) == len(model.names)
    assert d.DrudeLorentz(3) == d.DrudeLorentz(3) and hash(d.Sellmeier(2)) == hash(d.Sellmeier(2))


@pytest.mark.parametrize("polarization", ["unpolarized", "s", "p"])
@pytest.mark.parametrize("spec", ["drude-lorentz:2", "sellmeier:2"])
def test_the_reflectance_is_differentiated_through_the_index_exactly(spec, polarization) -> None:
    """The engine's model differentiates R through n, k by the chain rule (its own JVP);
    its Jacobian in every coefficient, in the angle and in n_i equals plain autodiff of the
    same formula, at normal and grazing incidence too."""
    from fresnel_fit.dispersion._model import _fresnel, as_model, from_spec

    dispersion = from_spec(spec)
    engine = as_model(dispersion)
    params = {p.name: jnp.asarray(p.starts[0], jnp.float64) for p in dispersion.parameters}
    cos = jnp.asarray([1.0, 0.8, 0.3, 1e-3, 0.0])
    n_i, w = jnp.asarray(1.2), jnp.asarray(550.0)

    def chain(params, cos, n_i):
        return engine.reflectance(cos, params, n_i, polarization, w)

    def plain(params, cos, n_i):
        n, k = dispersion.nk(w, params)
        return _fresnel(cos, n, k, n_i, polarization, dispersion.absorbing)

    for jac in (jax.jacfwd, jax.jacrev):
        got = jac(chain, argnums=(0, 1, 2))(params, cos, n_i)
        want = jac(plain, argnums=(0, 1, 2))(params, cos, n_i)
        for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
            assert np.all(np.isfinite(a))
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


def test_sellmeier_short_of_a_pole_is_a_lossless_reflection_band() -> None:
    """Malitson's silica at 9-9.5 um, short of its 9.9 um pole: n**2 < 0, so the index is
    i sqrt(-n**2) (it had been 0, inside the model's stated range)."""
    silica = {"B1": 0.6961663, "C1": 0.0684043**2, "B2": 0.4079426, "C2": 0.1162414**2,
              "B3": 0.8974794, "C3": 9.896161**2}  # fmt: skip
    model = d.Sellmeier(3)
    with jax.enable_x64(True):
        for w in (9000.0, 9500.0):
            lam2 = (w / 1000.0) ** 2
            n2 = 1 + sum(silica[f"B{j}"] * lam2 / (lam2 - silica[f"C{j}"]) for j in (1, 2, 3))
            assert n2 < 0
            index = complex(model(w, silica))
            assert index.real == 0.0 and index.imag == pytest.approx(np.sqrt(-n2), rel=1e-12)
            at = jnp.asarray(w)
            grad = jax.grad(lambda b, at=at: model.nk(at, {**silica, "B3": b})[1])(0.8974794)
            assert np.isfinite(float(grad)) and float(grad) > 0


def test_tables_and_wavelengths_no_index_comes_from_are_refused() -> None:
    w = np.array([400.0, 500.0, 600.0])
    cases = [
        (np.array([1.5, -1.0, 1.5]), None, "n must be finite and > 0"),
        (np.array([1.5, np.nan, 1.5]), None, "n must be finite"),
        (np.full(3, 1.5), np.array([0.0, np.nan, 0.0]), "k must be finite"),
    ]
    for n, k, words in cases:
        with pytest.raises(ValueError, match=words):
            d.Tabulated(w, n, k)
    with pytest.raises(ValueError, match="every wavelength finite and > 0 nm"):
        d.Drude()(-5.0)
    gold = ff.materials.load("gold")
    with pytest.raises(TypeError, match="one wavelength"):
        gold.at(np.array([500.0, 600.0]))
    with pytest.raises(TypeError, match="expected a material's name"):
        ff.materials.load(None)  # type: ignore[arg-type]
