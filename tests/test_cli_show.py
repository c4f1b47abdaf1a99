"""How results are shown: the table's flags column, the plot's panels, `rgb --nk-csv` on fit
results, `--version`, `schlick-error --material`."""

import json
from pathlib import Path

import numpy as np
import pytest

import fresnel_fit as ff
from fresnel_fit import _plot
from fresnel_fit.cli import main

DATA = Path(__file__).resolve().parents[1] / "data" / "synthetic"


@pytest.fixture(scope="module")
def shown(tmp_path_factory):
    """One run over a flagged file (near-normal angles only) and a clean one, with --plot."""
    folder = tmp_path_factory.mktemp("shown")
    figures = []
    real = _plot.save_atomic

    def keep(fig, path):
        figures.append(fig)
        real(fig, path)

    files = [DATA / "gold_near_normal_noisy.csv", DATA / "gold_spectral_clean.csv"]
    out, png = folder / "r.csv", folder / "r.png"
    mp = pytest.MonkeyPatch()
    mp.setattr(_plot, "save_atomic", keep)
    try:
        import contextlib
        import io

        stdout = io.StringIO()
        with contextlib.redirect_stdout(stdout):
            status = main(["fit", *map(str, files), "--model", "conductor", "--out", str(out),
                           "--plot", str(png)])  # fmt: skip
    finally:
        mp.undo()
    return {"status": status, "stdout": stdout.getvalue(), "out": out, "png": png,
            "figure": figures[0]}  # fmt: skip


def test_table_has_a_flags_column(shown):
    lines = shown["stdout"].splitlines()
    assert lines[0].split()[-1] == "flags"
    rows = [line for line in lines[1:] if line.startswith("gold_")]
    near = [line for line in rows if line.startswith("gold_near_normal")]
    clean = [line for line in rows if line.startswith("gold_spectral_clean")]
    assert len(near) == 3 and len(clean) == 3
    assert all(line.endswith("poorly determined") or "ambiguous" in line for line in near)
    assert all(line.endswith("  -") for line in clean)


def test_plot_has_a_panel_per_file_with_values_flags_and_legend_outside(shown):
    assert shown["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    axes = shown["figure"].axes
    tops = [ax for ax in axes if ax.get_title()]
    assert [ax.get_title().split(" — ")[0] for ax in tops] == [
        "gold_near_normal_noisy.csv",
        "gold_spectral_clean.csv",
    ]
    assert "3 of 3 fits flagged" in tops[0].get_title()
    assert "flagged" not in tops[1].get_title()
    for ax in tops:
        legend = ax.get_legend()
        texts = [t.get_text() for t in legend.get_texts()]
        assert [t.split(":")[0] for t in texts] == ["450 nm", "550 nm", "650 nm"]
        assert all("n = " in t and "±" in t for t in texts)
        # outside the data: the legend's left edge right of the axes
        assert legend.get_bbox_to_anchor().x0 >= ax.get_window_extent().x1 - 1
    assert all("[poorly determined" in t.get_text() or "[ambiguous" in t.get_text()
               for t in tops[0].get_legend().get_texts())  # fmt: skip
    # one colour scale by wavelength: the three curves differ, each panel alike
    colours = [
        [tuple(line.get_color()) for line in ax.get_lines() if line.get_label()[0] != "_"]
        for ax in tops
    ]
    assert len(set(colours[1])) == 3 and colours[0] == colours[1]


def test_rgb_refuses_flagged_rows_unless_allowed(shown, capsys):
    path = str(shown["out"])
    assert main(["rgb", "--nk-csv", path]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "line " in err and "is flagged" in err
    assert "--allow-flagged" in err
    # the clean file's rows alone are a spectrum the flags do not stop
    assert main(["rgb", "--nk-csv", path, "--allow-flagged", "--json"]) == 2
    assert "fits of 2 input files" in capsys.readouterr().err


def test_a_latin_1_nk_file_is_read_with_the_encoding_its_error_names(tmp_path, capsys):
    # the error had advised --encoding, which rgb and export did not have
    path = tmp_path / "latin.csv"
    path.write_bytes(b"# source=\xb5 lab\nwavelength_nm,n,k\n380,1.5,0\n580,1.5,0\n780,1.5,0\n")
    assert main(["rgb", "--nk-csv", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "give --encoding latin-1" in err
    assert main(["rgb", "--nk-csv", str(path), "--encoding", "latin-1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["f0_rgb"] == pytest.approx([0.04] * 3, abs=1e-4)
    assert main(["export", "--nk-csv", str(path), "--encoding", "latin-1", "--format", "mtlx"]) == 0
    capsys.readouterr()
    assert ff.load_nk_csv(path, encoding="latin-1").metadata["source"] == "\u00b5 lab"
    assert main(["rgb", "--material", "gold", "--encoding", "latin-1"]) == 2
    assert "--encoding applies to --nk-csv files only" in capsys.readouterr().err


def test_a_sparse_spectrum_says_where_it_is_interpolated(tmp_path, capsys):
    # two points, 380 and 780 nm, had given a colour without a word
    path = tmp_path / "two.csv"
    path.write_text("wavelength_nm,n,k\n380,0.5,2.5\n780,0.2,4.5\n")
    words = "has no point between 380 and 780 nm; n and k are interpolated linearly across it"
    assert main(["rgb", "--nk-csv", str(path)]) == 0
    assert words in capsys.readouterr().err
    assert main(["export", "--nk-csv", str(path), "--format", "mtlx"]) == 0
    assert words in capsys.readouterr().err
    assert main(["rgb", "--material", "gold"]) == 0  # tabulated every few nm: no note
    assert "note" not in capsys.readouterr().err


def test_rgb_of_a_single_wavelength_says_so(tmp_path, capsys):
    theta = np.arange(0.0, 90.0, 10.0)
    r = np.asarray(ff.dielectric(np.cos(np.radians(theta)), 1.5))
    data = tmp_path / "glass.csv"
    data.write_text(
        "theta_deg,R\n" + "".join(f"{t},{x!r}\n" for t, x in zip(theta, r.tolist(), strict=True))
    )
    out = tmp_path / "r.csv"
    assert main(["fit", str(data), "--model", "dielectric", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["rgb", "--nk-csv", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "column wavelength_nm: a fit without a wavelength" in err
    one = tmp_path / "one.csv"
    one.write_text("wavelength_nm,n,k\n550,0.3,2.5\n")
    assert main(["rgb", "--nk-csv", str(one)]) == 2
    assert "n, k at one wavelength (550 nm)" in capsys.readouterr().err
    infrared = tmp_path / "infrared.csv"  # the refusal alone: no note of coverage before it
    infrared.write_text("wavelength_nm,n,k\n1000,0.2,6\n1500,0.3,9\n")
    assert main(["rgb", "--nk-csv", str(infrared)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "lies outside the visible, 380-780 nm" in err, err
    part = tmp_path / "part.csv"  # a part of the visible: computed, with the note
    part.write_text("wavelength_nm,n,k\n500,0.2,6\n600,0.3,7\n")
    assert main(["rgb", "--nk-csv", str(part)]) == 0
    assert "covers 500-600 nm" in capsys.readouterr().err


def test_version(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0 and capsys.readouterr().out == f"fresnel-fit {ff.__version__}\n"


def test_schlick_error_of_a_library_material(capsys):
    assert main(["schlick-error", "--material", "gold", "--json"]) == 0
    by_name = json.loads(capsys.readouterr().out)
    n, k = ff.materials.load("gold").at(550.0)
    assert main(["schlick-error", "--n", repr(n), "--k", repr(k), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == by_name
    assert main(["schlick-error", "--material", "gold", "--wavelength-nm", "450"]) == 0
    assert "gold at 450 nm" in capsys.readouterr().out
    for argv, message in (
        (["--material", "unobtainium"], "--material"),
        (["--material", "gold", "--n", "1.5"], "not both"),
        (["--n", "1.5", "--wavelength-nm", "500"], "goes with --material"),
        (["--material", "gold", "--wavelength-nm", "5"], "outside"),
    ):
        assert main(["schlick-error", *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, err


def test_rgb_errors_are_the_illuminants_named(capsys):
    """The Schlick and F82 errors are computed under --illuminant (they had been D65's
    under any name), and an unknown illuminant is one line (it was a traceback)."""
    assert main(["rgb", "--material", "gold", "--illuminant", "A", "--json"]) == 0
    under_a = json.loads(capsys.readouterr().out)
    expected = ff.renderer_error(*_gold_spectrum(), illuminant="A")
    assert {k: under_a[k] for k in expected} == pytest.approx(expected)
    assert under_a["max_rgb_error_schlick"] != pytest.approx(
        ff.renderer_error(*_gold_spectrum())["max_rgb_error_schlick"]
    )
    assert main(["rgb", "--material", "gold", "--illuminant", "XYZ"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--illuminant: unknown 'XYZ'" in err


def _gold_spectrum():
    gold = ff.materials.load("gold")
    return gold.wavelength_nm, gold.n, gold.k


def test_rgb_of_an_index_no_formula_evaluates_is_refused(tmp_path, capsys):
    path = tmp_path / "huge.csv"
    path.write_text("wavelength_nm,n,k\n380,1e300,0\n780,1e300,0\n")
    assert main(["rgb", "--nk-csv", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the spectrum gives no colour" in err


def test_rgb_json_says_what_range_its_colour_rests_on(tmp_path, capsys):
    """A spectrum of 450-650 nm is held constant beyond: the JSON, which scripts read
    without stderr, carries the note and the range; a full spectrum carries no note."""
    path = tmp_path / "short.csv"
    path.write_text("wavelength_nm,n,k\n450,1.5,0\n550,1.5,0\n650,1.5,0\n")
    assert main(["rgb", "--nk-csv", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["spectrum_nm"] == [450.0, 650.0]
    assert len(out["notes"]) == 1 and "covers 450-650 nm" in out["notes"][0]
    assert main(["rgb", "--material", "gold", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["notes"] == []


def test_an_nk_file_without_k_says_k_is_zero(tmp_path, capsys):
    """Right for glass, wrong for a metal whose k column was left out: said, in words and
    in the JSON; a file with a k column of zeros says nothing of it."""
    path = tmp_path / "n_only.csv"
    path.write_text("wavelength_nm,n\n" + "".join(f"{w},1.5\n" for w in range(380, 781, 10)))
    assert ff.load_nk_csv(path).notes == (ff.io.NO_K_NOTE,)
    assert main(["rgb", "--nk-csv", str(path), "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["notes"] == [f"{path}: {ff.io.NO_K_NOTE}"]
    assert "no k column: k = 0" in err
    assert main(["export", "--nk-csv", str(path), "--format", "openpbr"]) == 0
    assert "no k column: k = 0" in capsys.readouterr().err
    zeros = tmp_path / "zeros.csv"
    zeros.write_text("wavelength_nm,n,k\n380,1.5,0\n780,1.48,0\n")
    assert ff.load_nk_csv(zeros).notes == ()
