"""Material library, n,k files and the colour pipeline against colour-science directly."""

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import colour
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fresnel_fit as ff
from fresnel_fit.cli import main
from helpers import reference

DATA = Path(__file__).resolve().parents[1] / "data" / "synthetic"
METALS = ("gold", "silver", "copper", "aluminium", "chromium", "iron", "titanium", "nickel",
          "platinum")  # fmt: skip
DIELECTRICS = ("water", "fused_silica", "bk7", "diamond", "sapphire")
#: The seed's renderer table (linear sRGB F0) and how far the measured data may differ.
SEED_F0 = {
    "gold": (1.0, 0.71, 0.29),
    "silver": (0.95, 0.93, 0.88),
    "copper": (0.95, 0.64, 0.54),
}


def _colour_science_rgb(wavelength_nm, reflectance, colourspace="sRGB"):
    """XYZ by colour.sd_to_XYZ ('Integration'), RGB by colour.XYZ_to_RGB: the reference."""
    sd = colour.SpectralDistribution(dict(zip(wavelength_nm, reflectance, strict=True)))
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    shape = colour.SpectralShape(380, 780, 5)
    illuminant = colour.SDS_ILLUMINANTS["D65"].copy().align(shape)
    xyz = colour.sd_to_XYZ(sd, cmfs.copy().align(shape), illuminant, method="Integration") / 100
    white = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]
    return colour.XYZ_to_RGB(xyz, colourspace, illuminant=white)


# --- the library ----------------------------------------------------------------------------
def test_library_has_every_material_with_provenance():
    assert set(ff.materials.names()) == set(METALS) | set(DIELECTRICS)
    for name in ff.materials.names():
        m = ff.materials.load(name)
        assert m.wavelength_nm[0] <= 380 and m.wavelength_nm[-1] >= 780
        assert np.all(m.n > 0) and np.all(m.k >= 0)
        assert m.reference and "refractiveindex.info" in m.database
        assert (m.kind == "metal") == (name in METALS)
        if m.kind == "metal":
            assert np.all(m.k > 1)  # absorbing: k >= 0 convention, not the database's n - ik
    # published anchors: Johnson & Christy gold near 550 nm, SCHOTT N-BK7 at 550 nm
    assert ff.materials.load("Au").at(550) == pytest.approx((0.424, 2.472), abs=2e-3)
    assert ff.materials.load("BK7").at(550)[0] == pytest.approx(1.51852, abs=1e-5)


def test_unknown_material_names_the_library():
    with pytest.raises(KeyError, match=r"unknown material 'mithril'.*gold"):
        ff.materials.load("mithril")


# --- n, k files -----------------------------------------------------------------------------
def test_nk_file_round_trip(tmp_path):
    path = tmp_path / "mine.csv"
    path.write_text("# name=mine\nwavelength_nm,n,k\n650,0.2,3.7\n450,1.5,1.9\n")
    data = ff.load_nk_csv(path)
    assert data.wavelength_nm.tolist() == [450, 650] and data.n.tolist() == [1.5, 0.2]
    assert data.metadata == {"name": "mine"}


@pytest.mark.parametrize(
    "text",
    [
        "wavelength_nm;n;k\n380;1,5;0\n580;1,5;0\n780;1,5;0\n",  # semicolons, decimal commas
        "Wavelength_nm,N,K\n380,1.5,0\n580,1.5,0\n780,1.5,0\n",  # capitals
        "wavelength (µm)\tn\tk\n0.38\t1.5\t0\n0.58\t1.5\t0\n0.78\t1.5\t0\n",  # tabs, µm
        "wavelength_um,n,k\n0.38,1.5,0\n0.58,1.5,0\n0.78,1.5,0\n",
        "wavelength_nm,n,k,\n380,1.5,0,\n580,1.5,0,\n780,1.5,0,\n",  # a trailing delimiter
        "wavelength_nm n k\n380 1.5 0\n580 1.5 0\n780 1.5 0\n",  # whitespace
        "wavelength_nm n k\n380 1,5 0,0\n580 1,5 0\n780 1,5 0\n",  # whitespace, decimal commas
    ],
    ids=["semicolon", "capitals", "tab-um", "suffix-um", "trailing", "whitespace", "ws-comma"],
)
def test_nk_files_as_spreadsheets_and_instruments_write_them(tmp_path, text):
    # each had been refused ("unknown column", "expected 3 cells"), unlike measurement files
    path = tmp_path / "nk.csv"
    path.write_text(text, encoding="utf-8")
    data = ff.load_nk_csv(path)
    assert data.wavelength_nm.tolist() == [380.0, 580.0, 780.0]
    assert data.n.tolist() == [1.5] * 3 and data.k.tolist() == [0.0] * 3


def test_results_cells_of_numpy_scalars_are_numbers(tmp_path):
    # numpy 2 prints np.float64(0.25) as its repr: a results cell had read so (colour-science,
    # imported here, sets legacy printing process-wide, which had hidden it)
    path = tmp_path / "r.csv"
    row = {"file": "a.csv", "model": "conductor", "n": np.float64(0.25), "k": np.float32(0.5),
           "num_points": np.int64(3), "converged": np.bool_(True)}  # fmt: skip
    with np.printoptions(legacy=False):
        ff.write_results(path, [row])
    assert path.read_text().splitlines()[-1] == "a.csv,conductor,0.25,0.5,3,True"


def test_colour_leaves_numpys_print_options_alone():
    code = (
        "import numpy as np, fresnel_fit as ff\n"
        "before = np.get_printoptions()\n"
        "ff.rgb_f0([380.0, 580.0, 780.0], [1.5, 1.5, 1.5], [0.0, 0.0, 0.0])\n"
        "assert np.get_printoptions() == before, np.get_printoptions()\n"
        "print(repr(np.float64(0.25)))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "np.float64(0.25)"  # numpy 2's own, not legacy 1.13's


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "empty file"),
        ("500,1.5,0\n", "line 1: missing header row"),
        ("wavelength_nm,n,kappa\n500,1,0\n", "line 1, column 3 ('kappa'): unknown column"),
        ("wavelength_nm,k\n500,0\n", "missing column 'n'"),
        ("wavelength_nm,n,k\n", "no data rows"),
        ("wavelength_nm,n,k\n500,x,0\n", "line 2, column n: 'x' is not a number"),
        ("wavelength_nm,n,k\n500,nan,0\n", "line 2, column n: non-finite"),
        ("wavelength_nm,n,k\n500,1.5\n", "line 2: expected 3 cells"),
        ("wavelength_nm,n,k\n-5,1.5,0\n", "line 2, column wavelength_nm: must be > 0"),
        ("wavelength_nm,n,k\n500,0,0\n", "line 2, column n: must be > 0"),
        ("wavelength_nm,n,k\n500,1.5,-2\n", "line 2, column k: must be >= 0"),
        ("wavelength_nm,n,k\n500,1.5,0\n500,1.6,0\n", "line 3, column wavelength_nm: 500 nm"),
        ("wavelength_nm,n,k\n0.4,1.5,0\n0.7,1.5,0\n", "below 10 nm (0.4-0.7): in µm? name"),
        ("wavelength_nm,n,k\n500,1,5,0\n", "found 4; decimal commas? separate the cells by"),
        ('wavelength_nm,n,k\n500,"1,5",0\n', "not a number (a decimal comma? separate the"),
        ("wavelength_um,n,k\n400,1.5,0\n500,1.5,0\n", "100 µm or more (400-500 µm): in nm?"),
        ("wavelength_nm\tn\tk\n400\t1.5\t\n", "line 2, column k: an empty cell is not"),
        ('wavelength_nm,n,k,"note; a"\n500,1.5,0,x\n', "column 4 ('note; a'): unknown column"),
    ],
)
def test_bad_nk_files(tmp_path, text, message, capsys):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ff.MeasurementError, match=re.escape(message)):
        ff.load_nk_csv(path)
    assert main(["rgb", "--nk-csv", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err


# --- colour ---------------------------------------------------------------------------------
@pytest.mark.parametrize("colourspace", ["sRGB", "ACEScg"])
def test_pipeline_matches_colour_science(colourspace):
    for name in ("gold", "copper", "chromium", "diamond"):
        m = ff.materials.load(name)
        for theta in (0.0, 60.0, 85.0):
            ours = np.asarray(
                ff.rgb_reflectance(m.wavelength_nm, m.n, m.k, theta, colourspace=colourspace)
            )
            spectrum = [
                reference(np.cos(np.radians(theta)), n, k, 1.0)
                for n, k in zip(m.n, m.k, strict=True)
            ]
            expected = _colour_science_rgb(m.wavelength_nm, spectrum, colourspace)
            np.testing.assert_allclose(ours, expected, rtol=1e-9, atol=1e-12)


def test_a_perfect_reflector_is_white():
    w = ff.materials.load("silver").wavelength_nm
    for space in ("sRGB", "ACEScg"):
        matrix = ff._colour.colour_matrix(space)
        np.testing.assert_allclose(matrix @ np.ones(w.size), 1.0, atol=2e-3)


def test_seed_table_against_measured_data():
    """The seed's values are near what Johnson & Christy give, with the differences the
    docs explain: gold is outside the sRGB gamut (red > 1, clipped to 1.0 in the seed), and
    the noble metals' data sets disagree by several per cent in green and blue."""
    got = {}
    for name, seed in SEED_F0.items():
        m = ff.materials.load(name)
        got[name] = np.asarray(ff.rgb_f0(m.wavelength_nm, m.n, m.k))
        np.testing.assert_allclose(np.clip(got[name], 0, 1), seed, atol=0.11)
    assert got["gold"][0] > 1.0  # out of gamut
    np.testing.assert_allclose(got["gold"], (1.037, 0.728, 0.365), atol=1e-3)
    np.testing.assert_allclose(got["silver"], (0.989, 0.984, 0.978), atol=1e-3)
    np.testing.assert_allclose(got["copper"], (0.932, 0.623, 0.522), atol=1e-3)


def test_f82_tint_makes_the_colour_exact_at_mu_bar():
    for name in ("chromium", "gold", "aluminium"):
        m = ff.materials.load(name)
        f0 = ff.rgb_f0(m.wavelength_nm, m.n, m.k)
        tint = ff.rgb_f82_tint(m.wavelength_nm, m.n, m.k)
        exact = ff.rgb_reflectance(m.wavelength_nm, m.n, m.k, np.degrees(np.arccos(1 / 7)))
        np.testing.assert_allclose(ff.schlick_f82(1 / 7, jnp.clip(f0, 0, 1), tint), exact,
                                   rtol=1e-12)  # fmt: skip


def test_renderer_error_f82_repairs_chromium_and_gradients_flow():
    m = ff.materials.load("chromium")
    errors = ff.renderer_error(m.wavelength_nm, m.n, m.k)
    assert errors["max_rgb_error_f82"] < 0.3 * errors["max_rgb_error_schlick"]
    assert errors["max_delta_e_f82"] < errors["max_delta_e_schlick"]
    grad = jax.grad(lambda s: ff.rgb_f0(m.wavelength_nm, m.n * s, m.k * s).sum())(1.0)
    assert np.isfinite(grad) and grad != 0
    r = ff.spectral_reflectance(m.wavelength_nm, m.n, m.k, jnp.array([1.0, 0.5]))
    assert r.shape == (2, m.wavelength_nm.size)


# --- per-wavelength fits to colour, through the CLI -------------------------------------------
def test_fit_out_file_feeds_rgb(tmp_path, capsys):
    out = tmp_path / "gold_nk.csv"
    assert main(["fit", str(DATA / "gold_spectral_clean.csv"), "--model", "conductor",
                 "--out", str(out)]) == 0  # fmt: skip
    capsys.readouterr()
    assert main(["rgb", "--nk-csv", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out)
    assert "covers 450-650 nm" in captured.err
    truth = np.array([[450, 1.49, 1.91], [550, 0.338, 2.549], [650, 0.143, 3.703]])
    expected = ff.rgb_f0(truth[:, 0], truth[:, 1], truth[:, 2])
    np.testing.assert_allclose(result["f0_rgb"], expected, rtol=1e-6)
    for key in ("material", "colourspace", "f0_rgb", "f82_tint_rgb", "f0_hex",
                "max_rgb_error_schlick", "max_rgb_error_f82"):  # fmt: skip
        assert key in result
    assert len(result["f82_tint_rgb"]) == 3 and result["f0_hex"].startswith("#")


def test_a_fit_of_shipped_visible_data_exports_the_colour_it_was_made_from(tmp_path, capsys):
    """Shipped copper every 20 nm over 380-780 nm: fit --out, then export and rgb read the
    table; its F0 is that of the index the file was generated from (truth.csv), to within
    what the noise (sigma 1e-3) leaves, and nothing is flagged or noted."""
    table, mtlx = tmp_path / "cu.csv", tmp_path / "copper.mtlx"
    name = "copper_visible_noisy.csv"
    assert main(["fit", str(DATA / name), "--model", "conductor", "--out", str(table)]) == 0
    assert main(["export", "--nk-csv", str(table), "--format", "mtlx", "--out", str(mtlx)]) == 0
    capsys.readouterr()
    assert mtlx.read_text().startswith('<?xml version="1.0"?>\n<materialx')
    assert main(["rgb", "--nk-csv", str(table), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    with open(DATA / "truth.csv", newline="") as f:
        truth = np.array(
            [[float(r[c]) for c in ("wavelength_nm", "n", "k")] for r in csv.DictReader(f)
             if r["file"] == name]
        )  # fmt: skip
    assert truth.shape == (21, 3) and result["notes"] == []
    expected = ff.rgb_f0(truth[:, 0], truth[:, 1], truth[:, 2])
    np.testing.assert_allclose(result["f0_rgb"], expected, atol=3e-3)


def test_rgb_and_materials_commands(capsys):
    assert main(["rgb", "--material", "Cu", "--colourspace", "ACEScg", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    m = ff.materials.load("copper")
    np.testing.assert_allclose(
        result["f0_rgb"], ff.rgb_f0(m.wavelength_nm, m.n, m.k, colourspace="ACEScg"), rtol=1e-9
    )
    assert result["material"] == "copper" and result["colourspace"] == "ACEScg"
    assert main(["materials", "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    assert {row["name"] for row in listing} == set(METALS) | set(DIELECTRICS)
    assert main(["rgb", "--material", "mithril"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--material" in err


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda: ff.rgb_f0([550.0], [0.4], [2.5]), "two wavelengths or more"),
        (lambda: ff.rgb_f0([900.0, 1000.0], [0.2, 0.2], [5.0, 6.0]), "outside the visible"),
        (lambda: ff.rgb_reflectance([400.0, 700.0], [1.5, 1.5], [0, 0], [180.0]), "theta_deg"),
        (lambda: ff.rgb_reflectance([400.0, 700.0], [1.5, 1.5], [0, 0], [-10.0]), "theta_deg"),
        (lambda: ff.rgb_f0([400.0, 700.0], [1.5, 1.5], [0, 0],
                           observer="CIE 2015 2 Degree Standard Observer"), "observer"),
        (lambda: ff.rgb_f0([400.0, 700.0], [1.5, 1.5], [0, 0],
                           observer="Stockman & Sharpe 2 Degree Cone Fundamentals"), "observer"),
    ],
)  # fmt: skip
def test_colours_that_would_be_made_up_are_refused(call, words):
    """One wavelength had given grey, an infrared spectrum a colour held from 780 nm, an
    angle of 180 degrees grazing light, a 2015 observer a KeyError."""
    with pytest.raises(ValueError, match=words) as error:
        call()
    assert "\n" not in str(error.value)
