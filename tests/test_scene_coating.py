"""Coated surfaces: the exact stack where a coating is, and no stack code anywhere else."""

import json
from collections import Counter

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fresnel_fit as ff
from fresnel_fit._colour import GRID_NM, colour_matrix
from fresnel_fit.cli import main
from test_scene import EXAMPLES, _jaxpr, _primitives

UNCOATED = ["chrome_bumper.toml", "jewellery.toml", "under_water.toml", "window_and_lake.toml"]
WAVELENGTHS = [450.0, 550.0, 650.0]
TWO_LAYERS = [{"material": "SiO2", "thickness_nm": 300}, {"n": 2.1, "k": 0.01, "thickness_nm": 50}]
LENS = {"name": "lens", "material": "bk7", "n_i": 1.2, "coating": TWO_LAYERS}
COS = np.cos(np.radians(np.linspace(0.0, 90.0, 31)))


def _scene(*surfaces, colour="spectral", **keys):
    extra = {"wavelengths_nm": WAVELENGTHS} if colour == "spectral" else {}
    return ff.Scene.from_dict({"colour": colour, **extra, **keys, "surface": list(surfaces)})


def _table(name, wavelengths):
    """n + ik of a library material, interpolated in its table as scenes do."""
    m = ff.materials.load(name)
    return np.interp(wavelengths, m.wavelength_nm, m.n) + 1j * np.interp(
        wavelengths, m.wavelength_nm, m.k
    )


def _lens_stack(wavelengths, polarization):
    """R of LENS by ff.stack_reflectance, s and p on the axis before the wavelengths."""
    w = np.asarray(wavelengths)
    n = np.stack(
        [np.full(w.shape, 1.2), _table("SiO2", w), np.full(w.shape, 2.1 + 0.01j), _table("bk7", w)],
        axis=-1,
    )
    args = (COS[:, None], w, n, np.array([300.0, 50.0]))
    if not polarization:
        return np.asarray(ff.stack_reflectance(*args))
    return np.stack([ff.stack_reflectance(*args, polarization=p) for p in ("s", "p")], axis=-2)


@pytest.mark.parametrize("polarization", [False, True])
def test_coated_surface_is_the_stack_reflectance(polarization):
    scene = _scene({**LENS, "polarization": polarization})
    got = np.asarray(scene.compile()(COS)["lens"])
    np.testing.assert_allclose(got, _lens_stack(WAVELENGTHS, polarization), rtol=1e-13, atol=1e-16)


def test_coated_surface_in_mono_and_rgb():
    mono = np.asarray(_scene(LENS, colour="mono").compile()(COS)["lens"])
    np.testing.assert_allclose(mono, _lens_stack([550.0], False)[:, 0], rtol=1e-13, atol=1e-16)
    rgb = np.asarray(_scene(LENS, colour="rgb").compile()(COS)["lens"])
    want = _lens_stack(GRID_NM, False) @ colour_matrix("sRGB").T
    np.testing.assert_allclose(rgb, want, rtol=1e-12, atol=1e-15)


def test_a_layer_too_thick_to_resolve_is_summed_incoherently():
    """A 1 mm MgF2 layer on glass: fringes 7e-5 nm apart, which no source resolves. At
    normal incidence its R is the closed form of two interfaces summed as intensities,
    ``R1 + T1**2 R2 / (1 - R1 R2)``, not the coherent value at the sampled wavelengths
    (which differs by up to 0.01); the plan says why, and a 300 nm layer stays coherent."""
    thick = {"name": "slab", "material": "bk7", "coating": [{"n": 1.38, "thickness_nm": 1e6}]}
    scene = _scene(thick)
    got = np.asarray(scene.compile()(np.ones(1))["slab"])[0]
    glass = _table("bk7", WAVELENGTHS).real
    r1, r2 = ((1.38 - 1) / (1.38 + 1)) ** 2, ((glass - 1.38) / (glass + 1.38)) ** 2
    want = r1 + (1 - r1) ** 2 * r2 / (1 - r1 * r2)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    layers = np.stack([np.ones(3), np.full(3, 1.38), glass], axis=-1)
    coherent = np.asarray(ff.stack_reflectance(1.0, np.array(WAVELENGTHS), layers, [1e6]))
    assert np.max(np.abs(coherent - want)) > 1e-3  # what it would be without
    (plan,) = scene.plan()
    assert any("incoherent, as intensities" in r and "would alias" in r for r in plan.reasons)
    (thin,) = _scene({**thick, "coating": [{"n": 1.38, "thickness_nm": 300}]}).plan()
    assert not any("incoherent" in r for r in thin.reasons)


BARE = [
    {"name": "gold", "material": "gold"},
    {"name": "glass from under water", "medium": "water", "material": "bk7"},
    {"name": "glass onto air, polarised", "n_i": 1.5, "n": 1.0, "polarization": True},
]
ZERO = [{"material": "water", "thickness_nm": 0}, {"n": 3.0, "k": 1.0, "thickness_nm": 0.0}]


@pytest.mark.parametrize("surface", BARE, ids=[s["name"] for s in BARE])
def test_zero_thickness_coating_is_the_bare_surface(surface):
    bare = _scene(surface).compile(everything=True)(COS)[surface["name"]]
    coated = _scene({**surface, "coating": ZERO}).compile()(COS)[surface["name"]]
    np.testing.assert_allclose(coated, bare, rtol=1e-10, atol=1e-14)


def test_plan_turns_thin_film_on_for_coated_surfaces_only_and_says_why():
    lens, bare = _scene(LENS, {"name": "bare", "material": "bk7"}).plan()
    assert lens.model == "stack" and lens.effects == ("thin_film", "spectral")
    assert lens.reasons[0] == "substrate: bk7 (refractiveindex.info specs/schott/N-BK7)"
    assert lens.reasons[1].startswith("model exact stack") and lens.max_error == 0
    thin = lens.reasons[2]
    assert thin.startswith("thin film on: a coating of 2 layers, outermost first")
    assert "(fused_silica (refractiveindex.info main/SiO2/Malitson), 300 nm; " in thin
    assert "; n = 2.1 + 0.01i, 50 nm): the reflections of its interfaces interfere" in thin
    assert bare.reasons[-1] == "thin film off: no coating" and "thin_film" not in bare.effects


def test_coated_absorption_tir_and_polarization_reasons():
    metal = {"name": "m", "material": "gold", "coating": [{"n": 1.5, "thickness_nm": 80}]}
    glass = {"name": "g", "n_i": 1.5, "n": 1.0, "polarization": True, "coating": ZERO[:1]}
    m, g = _scene(metal, glass, theta_deg=[0.0, 60.0]).plan()
    assert m.effects == ("thin_film", "absorption", "spectral")
    assert m.reasons[3].startswith("absorption on: k up to ")
    assert "TIR off: the substrate has n >= n_i or absorbs" in m.reasons[4]
    assert g.effects == ("thin_film", "tir", "polarization", "spectral")
    assert g.reasons[4].startswith("TIR on: n_i > n of the substrate, critical angle 41.81")
    assert g.reasons[5] == "polarization on: requested, R_s and R_p are returned"
    (late,) = _scene({**glass, "theta_deg": [0.0, 40.0]}).plan()
    assert "tir" not in late.effects and "41.81 degrees lies beyond 40" in late.reasons[4]


SOAP_FILM = {
    "name": "soap film",
    "material": "air",
    "coating": [{"material": "water", "thickness_nm": 400}],
}


def _counts(*surfaces):
    """Primitives of the compiled scene of these surfaces, the calls' own left out."""
    eqns = list(_primitives(_jaxpr(_scene(*surfaces).compile(), jnp.linspace(0.0, 1.0, 16))))
    complex_ = any(
        jnp.issubdtype(v.aval.dtype, jnp.complexfloating) for e in eqns for v in e.outvars
    )
    counts = Counter(e.primitive.name for e in eqns if e.primitive.name not in ("pjit", "jit"))
    return counts, complex_


def test_the_stack_is_compiled_for_coated_surfaces_only():
    bare_lens = {"name": "bare", "material": "bk7"}
    (bare, bare_complex), (lens, _), (film, _) = (_counts(s) for s in (bare_lens, LENS, SOAP_FILM))
    assert bare["scan"] == 0 and not bare_complex  # no transfer-matrix recursion, no n + ik
    assert lens["scan"] == film["scan"] == 1
    mixed, _ = _counts(bare_lens, LENS, SOAP_FILM)
    assert mixed == bare + lens + film  # each surface compiles as it does alone


def test_the_coated_evaluator_steps_through_angles_in_batches(monkeypatch):
    scene = _scene({**LENS, "polarization": True})
    cos = np.cos(np.radians(np.linspace(0.0, 89.0, 30))).reshape(5, 6)
    whole = np.asarray(scene.compile()(cos)["lens"])
    monkeypatch.setattr(ff.scene, "STACK_BATCH", 24)  # 30 angles as 4 batches of 8, 2 padded
    stepped = scene.compile()
    assert Counter(e.primitive.name for e in _primitives(_jaxpr(stepped, cos)))["scan"] == 2
    got = np.asarray(stepped(cos)["lens"])
    assert got.shape == (5, 6, 2, 3)
    np.testing.assert_allclose(got, whole, rtol=1e-14, atol=1e-16)


def test_a_coated_rgb_surface_at_a_million_angles_needs_under_a_gigabyte():
    """Compiled only: XLA's own account of the temporaries."""
    evaluate = _scene(SOAP_FILM, colour="rgb").compile()
    cos = jax.ShapeDtypeStruct((10**6,), jnp.float32)
    assert evaluate.lower(cos).compile().memory_analysis().temp_size_in_bytes < 1e9


@pytest.mark.parametrize("name", sorted(UNCOATED))
def test_uncoated_examples_hold_no_stack_code(name):
    scene = ff.Scene.load(EXAMPLES / name)
    for everything in (False, True):
        jaxpr = _jaxpr(scene.compile(everything=everything), jnp.linspace(0.0, 1.0, 16))
        assert not any(e.primitive.name == "scan" for e in _primitives(jaxpr))


LENS_TOML = "[[surface]]\nname = 'a'\nmaterial = 'bk7'\n"
BAD = [
    ("coating = {n = 1.38, thickness_nm = 99.6}", "surface 'a': key 'coating': expected a list"),
    ("coating = 'SiO2'", "surface 'a': key 'coating': expected a list of layers"),
    ("coating = [1.38]", "surface 'a': key 'coating[0]': expected a table"),
    ("coating = [{material = 'SiO2'}]", "surface 'a': key 'coating[0].thickness_nm': missing"),
    (
        "coating = [{n = 1.4, thickness_nm = 10}, {material = 'SiO2', thickness_nm = -5}]",
        "surface 'a': key 'coating[1].thickness_nm': must be >= 0, got -5",
    ),
    (
        "coating = [{n = 1.4, thickness_nm = nan}]",
        "key 'coating[0].thickness_nm': must be a finite",
    ),
    ("coating = [{n = 1.4, thickness_nm = '9'}]", "key 'coating[0].thickness_nm': expected a num"),
    (
        "coating = [{material = 'mithril', thickness_nm = 10}]",
        "surface 'a': key 'coating[0].material': unknown material 'mithril'",
    ),
    ("coating = [{n = 1.4, thickness = 10}]", "key 'coating[0]': unknown key 'thickness'"),
    ("coating = [{thickness_nm = 10}]", "key 'coating[0]': give exactly one of material, n"),
    (
        "coating = [{material = 'water', k = 0.1, thickness_nm = 10}]",
        "surface 'a': key 'coating[0].k' goes with 'n'",
    ),
    ("coating = [{n = 0, thickness_nm = 10}]", "surface 'a': key 'coating[0].n': must be a finite"),
    ("coating = [{n = 1.4, k = -1, thickness_nm = 10}]", "key 'coating[0].k': must be >= 0"),
    ("coating = [{n = 1e300, thickness_nm = 10}]", "key 'coating[0].n': 1e+300 is outside"),
]
BASE_COLOR = "[[surface]]\nname = 'a'\nbase_color = [1, 0.8, 0.3]\ncoating = []\n"


@pytest.mark.parametrize(
    ("text", "message"),
    [(LENS_TOML + line + "\n", message) for line, message in BAD]
    + [(BASE_COLOR, "surface 'a': key 'coating': base_color/metallic have no index")],
)
def test_bad_coatings_name_the_file_surface_and_key(tmp_path, text, message, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ff.SceneError) as info:
        ff.Scene.load(path)
    assert message in str(info.value) and str(path) in str(info.value)
    assert main(["scene", str(path), "--plan"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_an_empty_coating_is_no_coating():
    (plan,) = _scene({"name": "a", "material": "bk7", "coating": []}).plan()
    assert plan.model == "dielectric" and plan.reasons[-1] == "thin film off: no coating"


# --- the example scene ---
EXAMPLE = EXAMPLES / "coated_lens_and_soap_film.toml"


@pytest.fixture(scope="module")
def example():
    """The example scene, planned once for the tests that read it."""
    scene = ff.Scene.load(EXAMPLE)
    scene.plan()
    return scene


def test_example_plan(example):
    plans = {p.surface: p for p in example.plan()}
    lens, bare, film = plans["coated lens"], plans["bare lens"], plans["soap film"]
    thin = "thin film on: a coating of 1 layer, outermost first (n = 1.38 + 0i, 99.6 nm)"
    assert lens.reasons[2].startswith(thin)
    assert film.reasons[0] == "substrate: air (n = 1)"
    assert "(water (refractiveindex.info main/H2O/Hale), 400 nm)" in film.reasons[2]
    assert "within the tolerance (the stack carries it regardless)" in film.reasons[3]
    assert bare.reasons[-1] == "thin film off: no coating" and "thin_film" not in bare.effects


def test_example_evaluates_and_the_coating_does_what_it_is_for(example, capsys):
    cos = np.cos(np.radians(np.linspace(0.0, 80.0, 81)))  # the scene's angles
    values = example.compile()(cos)
    assert all(np.all(np.isfinite(v)) and np.all((v >= 0) & (v <= 1)) for v in values.values())
    lens, bare, film = (np.asarray(values[k]) for k in ("coated lens", "bare lens", "soap film"))
    assert np.all(lens[0] < 0.5 * bare[0])  # anti-reflection at normal incidence, every channel
    assert np.ptp(film[0]) > 0.05  # interference colour: the channels differ
    assert main(["scene", str(EXAMPLE), "--plan"]) == 0
    out = capsys.readouterr().out
    assert "coated lens: model stack, effects: thin_film, spectral, max error 0" in out
    assert main(["scene", str(EXAMPLE), "--eval", "--theta-deg", "0", "45", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)["surfaces"]["soap film"]["R"]
    np.testing.assert_allclose(got[0], film[0], rtol=1e-12)
