"""`export` and `fresnel-fit export`, checked by the renderers themselves: MaterialX validates
the documents (and generates a shader from them), Mitsuba 3 loads the BSDFs (dict and XML)
and its reflectance matches fresnel-fit's exact one; OpenPBR's values against rgb_f0 and
rgb_f82_tint with the F82-tint formula of its specification; bad input exits 2 with one line
and writes nothing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import fresnel_fit as ff
from fresnel_fit._channel_index import THETA_BAR_DEG, _largest_tint, channel_index
from fresnel_fit._channel_index import edge_reflectance as channel_edge
from fresnel_fit._cli_export import _STARTS
from fresnel_fit.cli import main

mx = pytest.importorskip("MaterialX")
mi = pytest.importorskip("mitsuba")
dr = pytest.importorskip("drjit")

METALS = [m for m in ff.materials.names() if ff.materials.load(m).kind == "metal"]
#: Mitsuba evaluates the conductor's Fresnel term in float32 with a closed form that
#: cancels (Moeller's): 32 float32 epsilons of R = 1 (its largest deviation is near 17).
MITSUBA_ATOL = 32 * float(np.finfo(np.float32).eps)
ANGLES_DEG = (0.0, 20.0, 45.0, 60.0, 75.0, 81.79, 85.0, 88.0, 89.5)


@pytest.fixture(scope="module")
def stdlib():
    library = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), library)
    return library


def _mitsuba_reflectance(bsdf, theta_deg: float, wavelengths=None) -> np.ndarray:
    """The weight of a sampled reflection off a smooth conductor: its Fresnel reflectance
    (eval of a delta BSDF is 0)."""
    si = dr.zeros(mi.SurfaceInteraction3f)
    si.n = mi.Normal3f(0, 0, 1)
    si.sh_frame = mi.Frame3f(si.n)
    t = np.radians(theta_deg)
    si.wi = mi.Vector3f(float(np.sin(t)), 0.0, float(np.cos(t)))
    if wavelengths is not None:
        si.wavelengths = mi.Spectrum(list(wavelengths))
    _, weight = bsdf.sample(mi.BSDFContext(), si, 0.5, mi.Point2f(0.5, 0.5))
    return np.array([weight[i] for i in range(len(weight))])


# --- the per-channel index ---------------------------------------------------------------
def test_reflectance_at_mu_bar_increases_along_the_family():
    r = np.linspace(0.001, 0.999, 60)[:, None]
    g = np.linspace(0.0, 1.0, 400)[None, :] * np.asarray(_largest_tint(r)) * (1 - 1e-9)
    edge = np.asarray(channel_edge(r, g))
    assert np.all(np.diff(edge, axis=1) > 0)
    assert np.allclose(edge[:, -1], 1.0, atol=1e-3)  # n < 1: beyond the critical angle


@pytest.mark.parametrize("name", ff.materials.names())
def test_channel_index_has_the_channels_f0_and_f82_reflectance(name):
    m = ff.materials.load(name)
    n, k = channel_index(m.wavelength_nm, m.n, m.k)
    f0 = np.asarray(ff.rgb_f0(m.wavelength_nm, m.n, m.k))
    edge = np.asarray(ff.rgb_reflectance(m.wavelength_nm, m.n, m.k, THETA_BAR_DEG))
    inside = f0 < 1
    np.testing.assert_allclose(np.asarray(ff.conductor(1.0, n, k))[inside], f0[inside], atol=1e-12)
    # a transparent channel's 82 degree value may lie a hair below the dielectric's with its
    # F0, the least a conductor with that F0 reaches: the nearest index (k = 0) is taken
    tolerance = 1e-12 if m.kind == "metal" else 2e-4
    np.testing.assert_allclose(np.asarray(ff.conductor(1 / 7, n, k)), edge, atol=tolerance)


def test_errors_of_every_library_material_are_the_documented_ones():
    """docs/export.md: every library material's RGB conductor within 0.005 of the exact
    colour over angle, except gold's red (F0 > 1 in sRGB) within 0.008."""
    for name in ff.materials.names():
        error = ff.export(name, format="mitsuba", rgb=True).max_rgb_error
        bound = (0.008, 0.005, 0.005) if name == "gold" else (0.005,) * 3
        assert all(e <= b for e, b in zip(error, bound, strict=True)), (name, error)


# --- MaterialX -----------------------------------------------------------------------------
def _read(text: str, stdlib):
    document = mx.createDocument()
    mx.readFromXmlString(document, text)
    document.importLibrary(stdlib)
    return document


@pytest.mark.parametrize("bsdf", ["conductor", "generalized_schlick"])
@pytest.mark.parametrize("name", ["gold", "aluminium", "bk7"])
def test_materialx_document_validates_and_generates_a_shader(name, bsdf, stdlib):
    from MaterialX import PyMaterialXGenGlsl as gen_glsl
    from MaterialX import PyMaterialXGenShader as gen_shader

    made = ff.export(name, format="mtlx", bsdf=bsdf)
    document = _read(made.text, stdlib)
    assert document.validate() == (True, "")
    assert all(node.getNodeDef() is not None for node in document.getNodes())
    assert document.getColorSpace() == "lin_rec709"
    node = document.getNode(f"{name}_bsdf")
    assert node.getCategory() == f"{bsdf}_bsdf"
    for key, value in made.data["inputs"].items():
        read = node.getInputValue(key)
        got = [read[i] for i in range(len(value))] if np.ndim(value) else read
        np.testing.assert_allclose(got, value, rtol=2**-23)  # MaterialX holds float32
    generator = gen_glsl.GlslShaderGenerator.create()
    context = gen_shader.GenContext(generator)
    context.registerSourceCodeSearchPath(mx.getDefaultDataSearchPath())
    shader = generator.generate(name, document.getNode(name), context)
    assert f"{name}_bsdf_{'ior' if bsdf == 'conductor' else 'color82'}" in shader.getSourceCode(
        gen_shader.PIXEL_STAGE
    )


def test_exports_describe_the_smooth_surface_their_errors_are_for():
    # roughness had been left at the renderers' defaults (MaterialX 0.05, OpenPBR 0.3), and
    # an OpenPBR dielectric on an opaque white diffuse base
    for bsdf in ("conductor", "generalized_schlick"):
        assert ff.export("gold", format="mtlx", bsdf=bsdf).data["inputs"]["roughness"] == [0, 0]
    water = ff.export("water", format="openpbr").data
    gold = ff.export("gold", format="openpbr").data
    assert water["specular_roughness"] == gold["specular_roughness"] == 0.0
    assert water["base_metalness"] == 0.0 and water["transmission_weight"] == 1.0
    assert gold["base_metalness"] == 1.0 and gold["transmission_weight"] == 0.0


def test_materialx_values_are_the_reductions():
    gold = ff.materials.load("gold")
    conductor = ff.export("gold", format="mtlx").data["inputs"]
    n, k = channel_index(gold.wavelength_nm, gold.n, gold.k)
    np.testing.assert_allclose(conductor["ior"], n, rtol=1e-15)
    np.testing.assert_allclose(conductor["extinction"], k, rtol=1e-15)
    schlick = ff.export("gold", format="mtlx", bsdf="generalized_schlick").data["inputs"]
    f0 = np.clip(ff.rgb_f0(gold.wavelength_nm, gold.n, gold.k), 0, 1)
    tint = np.asarray(ff.rgb_f82_tint(gold.wavelength_nm, gold.n, gold.k))
    np.testing.assert_allclose(schlick["color0"], f0, rtol=1e-12)
    np.testing.assert_allclose(schlick["color82"], tint, rtol=1e-12)
    assert schlick["color90"] == [1.0, 1.0, 1.0] and schlick["exponent"] == 5.0


def test_materialx_acescg_document_names_its_colourspace(stdlib):
    made = ff.export("copper", format="mtlx", colourspace="ACEScg")
    assert _read(made.text, stdlib).getColorSpace() == "acescg"


# --- Mitsuba 3 -----------------------------------------------------------------------------
@pytest.mark.parametrize("name", ff.materials.names())
def test_mitsuba_spectral_conductor_has_the_exact_reflectance(name):
    m = ff.materials.load(name)
    made = ff.export(name, format="mitsuba")
    mi.set_variant("scalar_spectral")
    from_dict, from_xml = mi.load_dict(made.data), mi.load_string(made.text)
    # tabulated wavelengths, between them (Mitsuba interpolates linearly, as fresnel-fit
    # does), the ends and beyond them (held constant)
    for wavelengths in ((380.0, 452.5, 550.0, 601.0), (700.0, 777.5, 780.0, 800.0)):
        n = np.interp(wavelengths, m.wavelength_nm, m.n)
        k = np.interp(wavelengths, m.wavelength_nm, m.k)
        for theta in ANGLES_DEG:
            got = _mitsuba_reflectance(from_dict, theta, wavelengths)
            exact = np.asarray(ff.conductor(np.cos(np.radians(theta)), n, k))
            np.testing.assert_allclose(got, exact, rtol=0, atol=MITSUBA_ATOL)
            assert np.array_equal(_mitsuba_reflectance(from_xml, theta, wavelengths), got)


@pytest.mark.parametrize("name", [*METALS, "bk7"])
def test_mitsuba_rgb_conductor_has_the_exported_channels_reflectance(name):
    made = ff.export(name, format="mitsuba", rgb=True)
    mi.set_variant("scalar_rgb")
    from_dict, from_xml = mi.load_dict(made.data), mi.load_string(made.text)
    n, k = np.array(made.data["eta"]["value"]), np.array(made.data["k"]["value"])
    m = ff.materials.load(name)
    np.testing.assert_allclose((n, k), channel_index(m.wavelength_nm, m.n, m.k), rtol=1e-8)
    for theta in ANGLES_DEG:
        got = _mitsuba_reflectance(from_dict, theta)
        exact = np.asarray(ff.conductor(np.cos(np.radians(theta)), n, k))
        np.testing.assert_allclose(got, exact, rtol=0, atol=MITSUBA_ATOL)
        assert np.array_equal(_mitsuba_reflectance(from_xml, theta), got)


def test_mitsuba_spectra_span_mitsubas_range_and_hold_the_table():
    gold = ff.materials.load("gold")
    eta = np.array(ff.export("gold", format="mitsuba").data["eta"]["value"])
    assert eta[0, 0] == 360.0 and eta[-1, 0] == 830.0
    np.testing.assert_array_equal(eta[1:-1, 0], gold.wavelength_nm)
    np.testing.assert_allclose(eta[1:-1, 1], gold.n, rtol=1e-8)
    assert eta[0, 1] == eta[1, 1] and eta[-1, 1] == eta[-2, 1]
    glass = ff.export("bk7", format="mitsuba")  # k = 0: a float, not a spectrum
    assert glass.data["k"] == 0.0 and '<float name="k" value="0"' in glass.text


# --- OpenPBR -------------------------------------------------------------------------------
def _openpbr_metal(mu, p):
    """OpenPBR's metal Fresnel as its specification writes it: F82-tint with
    F(mu_bar) = specular_color * Schlick(mu_bar), scaled by specular_weight."""
    f0 = p["base_weight"] * np.asarray(p["base_color"])
    mu_bar = 1 / 7
    schlick = f0 + (1 - f0) * (1 - mu) ** 5
    at_bar = f0 + (1 - f0) * (1 - mu_bar) ** 5
    edge = np.asarray(p["specular_color"]) * at_bar
    f82 = schlick - mu * (1 - mu) ** 6 / (mu_bar * (1 - mu_bar) ** 6) * (at_bar - edge)
    return p["specular_weight"] * f82


@pytest.mark.parametrize("name", METALS)
def test_openpbr_metal_has_f0_and_the_f82_value(name):
    m = ff.materials.load(name)
    p = json.loads(ff.export(name, format="openpbr").text)
    assert {"base_color", "base_metalness", "specular_color", "specular_weight",
            "specular_ior"} <= set(p)  # fmt: skip
    assert p["base_metalness"] == 1.0 and p["specular_weight"] == 1.0
    f0 = np.asarray(ff.rgb_f0(m.wavelength_nm, m.n, m.k))
    tint = np.asarray(ff.rgb_f82_tint(m.wavelength_nm, m.n, m.k))
    np.testing.assert_allclose(p["base_color"], np.clip(f0, 0, 1), rtol=1e-8)
    np.testing.assert_allclose(p["specular_color"], np.clip(tint, 0, 1), rtol=1e-8)
    edge = np.asarray(ff.rgb_reflectance(m.wavelength_nm, m.n, m.k, THETA_BAR_DEG))
    inside = (f0 < 1) & (tint <= 1)
    np.testing.assert_allclose(_openpbr_metal(1 / 7, p)[inside], edge[inside], rtol=1e-7)
    np.testing.assert_allclose(_openpbr_metal(1.0, p), p["base_color"], rtol=1e-12)


def test_openpbr_glass_is_a_dielectric_at_the_d_line():
    bk7 = ff.materials.load("bk7")
    p = ff.export("bk7", format="openpbr").data
    assert p["base_metalness"] == 0.0 and p["specular_color"] == [1.0, 1.0, 1.0]
    assert p["specular_ior"] == pytest.approx(np.interp(587.56, bk7.wavelength_nm, bk7.n))
    assert p["specular_ior"] == pytest.approx(1.5168, abs=1e-4)  # BK7's catalogue n_d
    assert max(p["max_rgb_error"]) < 0.002


# --- sources -------------------------------------------------------------------------------
def _gold_fit(**flags) -> dict:
    """gold's fitted dispersion as `fit --dispersion --json` prints a fit (the name without
    its count, as DispersionFit.summary() gives it)."""
    fitted = ff.materials.load("gold").fitted
    return {"file": "gold.csv", "dispersion": "drude-lorentz",
            "coefficients": dict(fitted.coefficients), "converged": True,
            "poorly_determined": False, "reason": "", **flags}  # fmt: skip


def test_a_dispersion_fit_is_exported_from_its_model():
    made = ff.export(_gold_fit(), format="mitsuba")
    eta = np.array(made.data["eta"]["value"])
    np.testing.assert_allclose(eta[:, 0], np.arange(360.0, 831.0, 5.0))
    model = ff.materials.load("gold").dispersion(np.arange(380.0, 781.0, 5.0))
    np.testing.assert_allclose(eta[4:-10, 1], model.real, rtol=1e-8)
    assert made.name == "drude-lorentz"


def test_sources_alike_give_one_export():
    gold = ff.materials.load("gold")
    by_name = ff.export("gold", format="mtlx").text
    assert ff.export(gold, format="mtlx").text == by_name
    arrays = ff.export((gold.wavelength_nm, gold.n, gold.k), format="mtlx", name="gold")
    assert arrays.text == by_name


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"source": "unobtainium", "format": "mtlx"}, "unknown material 'unobtainium'"),
        ({"source": "gold", "format": "usd"}, "format: unknown 'usd'"),
        ({"source": "gold", "format": "openpbr", "bsdf": "generalized_schlick"}, "mtlx' only"),
        ({"source": "gold", "format": "mtlx", "rgb": True}, "'mitsuba' only"),
        ({"source": "gold", "format": "mtlx", "colourspace": "P3"}, "colourspace"),
        ({"source": _gold_fit(converged=False), "format": "mtlx"}, "flagged (not converged)"),
        ({"source": _gold_fit(misfit=True), "format": "mtlx"}, "flagged (misfit)"),
        ({"source": ([400.0, 700.0], [1.5, 1.5], [0, 0]), "format": "mtlx"},
         "380-400 nm and 700-780 nm missing"),
        ({"source": _gold_fit(wavelength_range_nm=[450.0, 780.0]), "format": "mtlx"},
         "380-450 nm missing"),
    ],
)  # fmt: skip
def test_library_refusals_are_one_line_value_errors(kwargs, words):
    source = kwargs.pop("source")
    with pytest.raises(ValueError) as caught:
        ff.export(source, **kwargs)
    assert words in str(caught.value) and "\n" not in str(caught.value)


# --- the command ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("options", "kwargs"),
    [(["--format", "mtlx"], {"format": "mtlx"}),
     (["--format", "mtlx", "--bsdf", "generalized_schlick"],
      {"format": "mtlx", "bsdf": "generalized_schlick"}),
     (["--format", "mitsuba"], {"format": "mitsuba"}),
     (["--format", "mitsuba", "--rgb"], {"format": "mitsuba", "rgb": True}),
     (["--format", "openpbr", "--colourspace", "ACEScg"],
      {"format": "openpbr", "colourspace": "ACEScg"})],
)  # fmt: skip
def test_command_writes_what_export_makes(tmp_path, capsys, options, kwargs):
    out = tmp_path / "copper.out"
    assert main(["export", "--material", "copper", *options, "--out", str(out)]) == 0
    captured = capsys.readouterr()
    made = ff.export("copper", **kwargs)
    assert out.read_text() == made.text and captured.out == ""
    assert ("note: largest |R - exact colour|" in captured.err) == (made.max_rgb_error is not None)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copper.out"]  # no lock, no temporary
    assert main(["export", "--material", "copper", *options]) == 0
    assert capsys.readouterr().out == made.text


def _gold_table(path: Path) -> Path:
    gold = ff.materials.load("gold")
    rows = zip(gold.wavelength_nm.tolist(), gold.n.tolist(), gold.k.tolist(), strict=True)
    path.write_text("wavelength_nm,n,k\n" + "".join(f"{w!r},{n!r},{k!r}\n" for w, n, k in rows))
    return path


def test_command_reads_nk_csv_and_dispersion_json(tmp_path, capsys, stdlib):
    table = _gold_table(tmp_path / "gold_nk.csv")
    assert main(["export", "--nk-csv", str(table), "--format", "mtlx"]) == 0
    text = capsys.readouterr().out
    assert _read(text, stdlib).getNode("gold_nk") is not None
    assert text == ff.export("gold", format="mtlx", name="gold_nk").text
    fit = tmp_path / "fit.json"
    fit.write_text(json.dumps(_gold_fit()))
    assert main(["export", "--dispersion-json", str(fit), "--format", "mitsuba"]) == 0
    mi.set_variant("scalar_spectral")
    assert 'id="fit"' in capsys.readouterr().out


def _flagged_results(path: Path) -> Path:
    path.write_text(
        "file,model,wavelength_nm,n,k,converged,poorly_determined,ambiguous,misfit\n"
        "g.csv,conductor,450,1.4,1.9,True,True,False,False\n"
    )
    return path


BAD = {
    "unknown material": (["--material", "unobtainium", "--format", "mtlx"], "unknown material"),
    "unknown format": (["--material", "gold", "--format", "usd"], "--format: unknown 'usd'"),
    "unknown bsdf": (["--material", "gold", "--format", "mtlx", "--bsdf", "x"], "--bsdf: "),
    "bsdf elsewhere": (
        ["--material", "gold", "--format", "mitsuba", "--bsdf", "generalized_schlick"],
        "applies to format 'mtlx' only",
    ),
    "rgb elsewhere": (["--material", "gold", "--format", "openpbr", "--rgb"], "--rgb applies"),
    "unknown colourspace": (["--material", "gold", "--format", "mtlx", "--colourspace", "P3"],
                            "--colourspace"),
    "unknown illuminant": (["--material", "gold", "--format", "mtlx", "--illuminant", "Z9"],
                           "--illuminant: unknown 'Z9'"),
    "flagged rows": (["--nk-csv", "{flagged}", "--format", "mtlx"], "is flagged (poorly det"),
    "not converged": (["--dispersion-json", "{not_converged}", "--format", "openpbr"],
                      "flagged (not converged)"),
    "poorly determined": (["--dispersion-json", "{poor}", "--format", "openpbr"],
                          "flagged (poorly determined)"),
    "misfit": (["--dispersion-json", "{misfit}", "--format", "openpbr"], "flagged (misfit)"),
    "short spectrum": (["--nk-csv", "{short}", "--format", "mitsuba"],
                       "covers 400-700 nm; colour needs 380-780 nm: 380-400 nm and 700-780 nm "
                       "missing"),
    "red end missing": (["--nk-csv", "{blue}", "--format", "mitsuba"], ": 700-780 nm missing"),
    "one wavelength": (["--nk-csv", "{one}", "--format", "mtlx"], "covers 550-550 nm"),
    "limit nan": (["--material", "gold", "--format", "mtlx", "--max-rgb-error", "nan"],
                  "--max-rgb-error: must be a number >= 0, got nan"),
    # Mitsuba's float32 had given NaN weights for it (exit 0)
    "huge index": (["--nk-csv", "{huge}", "--format", "mitsuba"],
                   "n = 1e+300 at 405 nm lies outside [0.001, 1000]"),
    "not json": (["--dispersion-json", "{short}", "--format", "mtlx"], "not JSON"),
    "a json list": (["--dispersion-json", "{listed}", "--format", "mtlx"], "one JSON object"),
    "not a dispersion": (["--dispersion-json", "{empty}", "--format", "mtlx"],
                         "not a dispersion fit"),
}  # fmt: skip


FLAGGED = {"not_converged": {"converged": False}, "poor": {"poorly_determined": True},
           "misfit": {"misfit": True}}  # fmt: skip


@pytest.fixture
def bad_files(tmp_path):
    files = {
        "flagged": _flagged_results(tmp_path / "results.csv"),
        "short": tmp_path / "short.csv",
        "blue": tmp_path / "blue.csv",
        "one": tmp_path / "one.csv",
        "listed": tmp_path / "listed.json",
        "empty": tmp_path / "empty.json",
    }
    files["short"].write_text("wavelength_nm,n,k\n400,1.5,0\n550,1.5,0\n700,1.5,0\n")
    files["blue"].write_text("wavelength_nm,n,k\n300,1.5,0\n700,1.5,0\n")
    files["one"].write_text("wavelength_nm,n,k\n550,0.3,2.5\n")
    files["huge"] = tmp_path / "huge.csv"
    files["huge"].write_text("wavelength_nm,n,k\n380,1.5,0\n405,1e300,0\n780,1.5,0\n")
    files["listed"].write_text(json.dumps([_gold_fit()]))
    files["empty"].write_text("{}")
    for key, flags in FLAGGED.items():
        files[key] = tmp_path / f"{key}.json"
        files[key].write_text(json.dumps(_gold_fit(**flags)))
    return files


def _earlier_export(out: Path, arguments: list[str]) -> str:
    """An earlier file of the format asked for at ``out`` (one of another kind is refused
    before anything else is checked), its text returned."""
    fmt = arguments[arguments.index("--format") + 1] if "--format" in arguments else "mtlx"
    kept = _STARTS.get(fmt, _STARTS["mtlx"])[0].decode() + " kept\n"
    out.write_text(kept)
    return kept


@pytest.mark.parametrize("case", BAD)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(case, bad_files, tmp_path, capsys):
    arguments, words = BAD[case]
    arguments = [a.format(**bad_files) for a in arguments]
    out = tmp_path / "kept.mtlx"
    kept = _earlier_export(out, arguments)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["export", *arguments, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and captured.err.startswith("fresnel-fit export: error:")
    assert words in captured.err, captured.err
    assert out.read_text() == kept
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_the_api_refuses_n_k_of_flagged_fits_as_the_command_does(bad_files):
    # ff.export(ff.load_nk_csv(...)) had exported a flagged row; allow_flagged did nothing
    data = ff.load_nk_csv(bad_files["flagged"])
    assert data.flags == ("line 2: the fit at 450 nm is flagged (poorly determined)",)
    with pytest.raises(ValueError, match=r"results.csv: line 2: .* flagged \(poorly determined"):
        ff.export(data, format="mtlx")
    with pytest.raises(ValueError, match="covers 450-450 nm"):  # past the flags
        ff.export(data, format="mtlx", allow_flagged=True)


def test_allow_flagged_exports_a_flagged_fit(bad_files, capsys):
    assert main(["export", "--dispersion-json", str(bad_files["poor"]), "--format", "openpbr",
                 "--allow-flagged"]) == 0  # fmt: skip
    assert json.loads(capsys.readouterr().out)["base_metalness"] == 1.0


def test_out_over_the_input_or_into_a_missing_folder_is_refused(tmp_path, capsys):
    table = _gold_table(tmp_path / "gold.csv")
    before = table.read_text()
    assert main(["export", "--nk-csv", str(table), "--format", "mtlx", "--out", str(table)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "over the input file" in err and table.read_text() == before
    missing = tmp_path / "no" / "gold.mtlx"
    assert main(["export", "--material", "gold", "--format", "mtlx", "--out", str(missing)]) == 2
    assert "does not exist" in capsys.readouterr().err


def _half_metal(path: Path) -> Path:
    """Transparent (n = 1.5) below 560 nm, a metal (0.2 + 4i) above: sRGB's blue F0 of this
    colour is below 0, which one index per channel cannot hold (it had been written as the
    index of air, reflecting nothing)."""
    w = np.arange(360.0, 841.0, 20.0)
    metal = w >= 560.0
    n, k = np.where(metal, 0.2, 1.5), np.where(metal, 4.0, 0.0)
    rows = "".join(f"{a:g},{b:g},{c:g}\n" for a, b, c in zip(w, n, k, strict=True))
    path.write_text("wavelength_nm,n,k\n" + rows)
    return path


@pytest.mark.parametrize(
    "options",
    [["--format", "mtlx"], ["--format", "mitsuba", "--rgb"],
     ["--format", "mtlx", "--bsdf", "generalized_schlick"]],
)  # fmt: skip
def test_an_rgb_export_far_from_the_exact_colour_is_refused(tmp_path, capsys, options):
    table = _half_metal(tmp_path / "half.csv")
    out = tmp_path / "half.out"
    before = _earlier_export(out, options)
    assert main(["export", "--nk-csv", str(table), *options, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "misses the exact colour by up to" in err and err.count("\n") == 1
    assert out.read_text() == before
    spectrum = ff.load_nk_csv(table)
    source = (spectrum.wavelength_nm, spectrum.n, spectrum.k)
    kwargs = {"format": options[1]} | ({"rgb": True} if "--rgb" in options else {})
    kwargs |= {"bsdf": options[3]} if "--bsdf" in options else {}
    with pytest.raises(ValueError, match="raise max_rgb_error"):
        ff.export(source, **kwargs)
    made = ff.export(source, **kwargs, max_rgb_error=2.0)  # asked for: written as it is
    assert max(made.max_rgb_error) > 0.05
    assert ff.export(source, format="mitsuba").max_rgb_error is None  # the spectrum is exact


def test_a_transparent_medium_exported_as_a_reflector_says_what_it_renders_as(capsys):
    # water and glass had been written as conductors with no word: opaque black glass
    cases = [("water", "mitsuba", True), ("bk7", "mtlx", True), ("water", "openpbr", False),
             ("gold", "mitsuba", False)]  # fmt: skip
    for material, fmt, noted in cases:
        assert main(["export", "--material", material, "--format", fmt]) == 0
        err = capsys.readouterr().err
        assert ("is transparent" in err) == noted, (material, fmt, err)
        if noted:
            assert "--format openpbr writes a transmitting dielectric" in err
