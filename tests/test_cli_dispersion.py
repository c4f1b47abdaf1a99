"""`fresnel-fit fit --dispersion`: the JSON keys, the --out table read back by load_nk_csv and
`rgb --nk-csv`, the --plot, and bad input (exit 2, one line). The spectra have the shape of
tests/test_dispersion_fit.py's, so that a run of both compiles each model once."""

from __future__ import annotations

import contextlib
import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest

import fresnel_fit as ff
from dispersion_data import SIGMA, measurements, silica, write_csv
from fresnel_fit.cli import main

KEYS = {"file", "dispersion", "coefficients", "stderr", "chi2_dof", "aic", "bic", "converged"}
EXTRAS = {"misfit", "ambiguous", "alternatives", "poorly_determined", "reason", "kk_consistent",
          "num_points", "num_parameters", "comparison", "wavelength_range_nm",
          "warnings"}  # fmt: skip


@pytest.fixture(scope="module")
def glass_run(tmp_path_factory):
    """One `fit --dispersion cauchy --json --out --plot` of a noisy fused-silica file; the
    fit and the figure the plot was drawn from kept (the figure saved as usual)."""
    import fresnel_fit._plot
    import fresnel_fit.dispersion._plot as dispersion_plot

    folder = tmp_path_factory.mktemp("glass")
    path = write_csv(folder / "glass.csv", measurements(silica(), sigma=SIGMA, seed=3))
    out, plot = folder / "nk.csv", folder / "fit.png"
    kept: dict = {}
    save, draw = fresnel_fit._plot.save_atomic, dispersion_plot.plot_dispersion

    def keep_figure(fig, where):
        kept["figure"] = fig
        save(fig, where)

    def keep_fit(where, found, title=""):
        kept["fit"] = found
        draw(where, found, title)

    stdout = io.StringIO()
    with pytest.MonkeyPatch.context() as patch, contextlib.redirect_stdout(stdout):
        patch.setattr(fresnel_fit._plot, "save_atomic", keep_figure)
        patch.setattr(dispersion_plot, "plot_dispersion", keep_fit)
        status = main(["fit", str(path), "--dispersion", "cauchy", "--json", "--out", str(out),
                       "--plot", str(plot)])  # fmt: skip
    return {"status": status, "json": json.loads(stdout.getvalue()), "out": out, "plot": plot,
            "path": path, **kept}  # fmt: skip


def test_json_has_the_documented_keys_and_values(glass_run) -> None:
    assert glass_run["status"] == 0
    record = glass_run["json"]
    assert set(record) == KEYS | EXTRAS
    assert record["file"] == str(glass_run["path"]) and record["dispersion"] == "cauchy"
    assert set(record["coefficients"]) == set(record["stderr"]) == {"A", "B", "C"}
    assert record["coefficients"]["A"] == pytest.approx(1.45, abs=0.01)
    assert all(v > 0 for v in record["stderr"].values())
    assert record["converged"] is True and 0.5 < record["chi2_dof"] < 1.5
    assert record["bic"] > record["aic"]  # p ln N > 2 p for N > e**2


def test_out_table_is_read_by_load_nk_csv_and_rgb(glass_run, capsys) -> None:
    table = ff.load_nk_csv(glass_run["out"])
    np.testing.assert_allclose(table.wavelength_nm, np.linspace(300.0, 1000.0, 21))
    c = glass_run["json"]["coefficients"]
    cauchy = (
        c["A"]
        + c["B"] / (table.wavelength_nm / 1000) ** 2
        + c["C"] / (table.wavelength_nm / 1000) ** 4
    )
    np.testing.assert_allclose(table.n, cauchy, rtol=1e-9)
    assert np.all(table.k == 0)
    header = glass_run["out"].read_text().splitlines()
    assert "wavelength_nm,n,n_stderr,k,k_stderr" in header
    capsys.readouterr()
    assert main(["rgb", "--nk-csv", str(glass_run["out"]), "--json"]) == 0
    rgb = json.loads(capsys.readouterr().out)
    assert rgb  # a colour of the fitted glass


def test_plot_is_written(glass_run) -> None:
    data = glass_run["plot"].read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20000


def test_plot_shows_bands_over_the_points_and_the_residual_map(glass_run) -> None:
    """The figure's contents: n and k panels (the model line, its band, the per-wavelength
    points) and one residual map over angle and wavelength."""
    fig, found = glass_run["figure"], glass_run["fit"]
    n_axis, k_axis, residual_axis = fig.axes[:3]
    assert n_axis.get_ylabel() == "n" and k_axis.get_ylabel() == "k"
    band = n_axis.collections[0].get_paths()[0].vertices  # the 1-sigma band's outline
    assert np.ptp(band[:, 1]) > 0
    line = n_axis.get_lines()[0]
    np.testing.assert_allclose(line.get_ydata(), found.nk(line.get_xdata())[0], rtol=1e-12)
    points = next(ln for ln in n_axis.get_lines() if ln.get_marker() == "o")
    np.testing.assert_allclose(points.get_ydata(), found.spectrum["n"], rtol=1e-12)
    mesh = residual_axis.collections[0]
    values = np.asarray(mesh.get_array()).reshape(21, 45)
    np.testing.assert_allclose(values, found.residual, atol=1e-12)
    assert "residual" in residual_axis.get_title()
    assert 0 < np.nanmax(np.abs(found.residual)) < 6 * SIGMA


def _fails(capsys, tmp_path, wavelengths, spec):
    w = np.array(wavelengths, float)
    path = write_csv(tmp_path / "bad.csv", measurements(np.full(w.size, 1.5 + 0j), w, 1e-3))
    status = main(["fit", str(path), "--dispersion", spec])
    return status, capsys.readouterr().err


@pytest.mark.parametrize(
    ("wavelengths", "spec", "words"),
    [
        ([550.0], "cauchy", "needs two wavelengths or more"),
        ([500.0, 600.0], "sellmeier:3", "more than the 2 wavelengths"),
        ([250.0, 500.0, 600.0], "cauchy", "250 nm is outside the cauchy model's range"),
        ([500.0, 600.0], "sellmeier:x", "must be an integer"),
        ([500.0, 600.0], "cauchy:4", "dispersion 'cauchy:4': Cauchy: n_terms must be 1, 2 or 3"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, tmp_path, wavelengths, spec, words) -> None:
    status, err = _fails(capsys, tmp_path, wavelengths, spec)
    assert status == 2
    assert words in err and len(err.strip().splitlines()) == 1, err


SHIPPED = Path(__file__).resolve().parents[1] / "data" / "synthetic"


@pytest.mark.parametrize(
    ("name", "spec", "banded"),
    [
        ("glass_spectral_noisy.csv", "cauchy", True),
        ("gold_rakic_spectral_noisy.csv", "drude-lorentz:2", False),
    ],
)
def test_the_shipped_multi_wavelength_files_are_fitted_right_or_flagged(
    name, spec, banded, tmp_path, capsys
) -> None:
    """The shipped N-BK7 (Schott's formula) and gold (Rakić's five-oscillator model) files:
    the fit converges with chi2/dof near 1 and its n(λ) + ik(λ) lies within 1 % of the
    generating formula's (truth.csv). The glass's n lies within 4 of its 1-sigma bands at
    every wavelength. Two oscillators for Rakić's five leave a bias of up to 5 sigma in the
    gold's n near 780 nm that chi2 cannot see: that fit must be flagged."""
    out = tmp_path / "nk.csv"
    status = main(["fit", str(SHIPPED / name), "--dispersion", spec, "--json", "--out", str(out)])
    record = json.loads(capsys.readouterr().out)
    assert status == 0 and record["converged"] and record["chi2_dof"] < 1.3
    with open(SHIPPED / "truth.csv", newline="") as f:
        truth = [row for row in csv.DictReader(f) if row["file"] == name]
    rows = list(csv.DictReader(line for line in out.read_text().splitlines() if line[:1] != "#"))
    table = {key: np.array([float(r[key]) for r in rows]) for key in rows[0]}
    np.testing.assert_allclose(table["wavelength_nm"], [float(r["wavelength_nm"]) for r in truth])
    exact = {column: np.array([float(r[column]) for r in truth]) for column in ("n", "k")}
    index = exact["n"] + 1j * exact["k"]
    assert np.all(np.abs(table["n"] + 1j * table["k"] - index) < 0.01 * np.abs(index))
    header = [line for line in out.read_text().splitlines() if line[:1] == "#"]
    assert any(line.startswith("# dispersion=") for line in header), header
    if not banded:
        assert record["poorly_determined"] and "trade off" in record["reason"]
        # the table says so, and what reads it refuses it unless flagged fits are allowed
        # (it had given a colour and an export, exit 0)
        assert "# flags=poorly determined" in header, header
        assert main(["rgb", "--nk-csv", str(out)]) == 2
        assert "is flagged (poorly determined)" in capsys.readouterr().err
        assert main(["rgb", "--nk-csv", str(out), "--allow-flagged", "--json"]) == 0
        capsys.readouterr()
        data = ff.load_nk_csv(out)
        assert data.flags and "flagged (poorly determined)" in data.flags[0]
        with pytest.raises(ValueError, match="is flagged"):
            ff.export(data, format="mitsuba")
        with pytest.raises(ValueError, match="covers 400-1000 nm"):  # past the flags
            ff.export(data, format="mitsuba", allow_flagged=True)
        return
    flagged = record["poorly_determined"] or record["misfit"] or record["ambiguous"]
    assert any(line.startswith("# flags=") for line in header) == flagged, header
    assert np.all(np.abs(table["n"] - exact["n"]) < 4 * table["n_stderr"])
    assert np.all(table["k"] == 0) and not np.any(exact["k"])


def test_a_free_angle_offset_is_one_for_the_file(capsys) -> None:
    """The shipped glass has no goniometer error: its one offset comes back within its
    error bar of 0, in --json and in the text."""
    argv = ["fit", str(SHIPPED / "glass_spectral_noisy.csv"), "--dispersion", "cauchy"]
    status = main([*argv, "--free-theta-offset", "--json"])
    record = json.loads(capsys.readouterr().out)
    assert status == 0 and record["converged"]
    assert abs(record["theta_offset_deg"]) < 4 * record["theta_offset_stderr"]
    assert main([*argv, "--free-theta-offset"]) == 0
    assert "theta_offset_deg = " in capsys.readouterr().out


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--shared", "n"], "--shared does not apply to --dispersion fits"),
        (["--model", "conductor"], "--model conductor does not apply to --dispersion fits"),
    ],
)
def test_options_a_dispersion_fit_would_ignore_are_refused(capsys, extra, words) -> None:
    argv = ["fit", str(SHIPPED / "glass_spectral_noisy.csv"), "--dispersion", "cauchy", *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1, err


def test_a_wavelength_left_with_one_point_is_fitted_with_the_others(tmp_path, capsys) -> None:
    """Every R cell at the first wavelength but one left empty: a dispersion fit, which
    determines its coefficients from every wavelength at once, fits it (the CLI had refused
    "1 point(s) at 400 nm; the auto model needs at least 2", a count for one-curve fits and
    a model not in use). The padded batch keeps the shipped file's shapes."""
    lines = (SHIPPED / "glass_spectral_noisy.csv").read_text().splitlines()
    rows = [i for i, line in enumerate(lines) if line.startswith("400.0,")]
    for i in rows[1:]:
        w, t, _, _ = lines[i].split(",")
        lines[i] = f"{w},{t},,"
    path = tmp_path / "gaps.csv"
    path.write_text("\n".join(lines) + "\n")
    status = main(["fit", str(path), "--dispersion", "cauchy", "--json"])
    out, err = capsys.readouterr()
    record = json.loads(out)
    assert status == 0 and record["converged"], (record, err)
    full = sum(1 for line in lines if line[:1].isdigit())
    assert record["num_points"] == full - len(rows) + 1
    assert f"({len(rows) - 1} in R)" in err


def test_fixed_holds_a_coefficient(glass_run, capsys) -> None:
    """--fixed C=0: the two-term Cauchy the data may support, C reported as held."""
    argv = ["fit", str(glass_run["path"]), "--dispersion", "cauchy", "--fixed", "C=0", "--json"]
    assert main(argv) in (0, 1)
    record = json.loads(capsys.readouterr().out)
    assert record["coefficients"]["C"] == 0.0 and record["stderr"]["C"] is None
    assert record["stderr"]["A"] < glass_run["json"]["stderr"]["A"]  # one trade-off fewer
    assert main([*argv[:-1], "--fixed", "Q=0"]) == 2
    assert "the cauchy model has no 'Q'" in capsys.readouterr().err


def test_out_table_says_what_made_it(glass_run) -> None:
    head = [line for line in glass_run["out"].read_text().splitlines() if line.startswith("#")]
    assert '# option dispersion="cauchy"' in head and "# option free_scale=false" in head
    assert any(line.startswith("# input ") and '"sha256"' in line for line in head)
