"""`fresnel-fit stack`: the JSON equals the library on the same grid, the shipped examples, the
quarter-wave minimum, --out (read back, atomic, locked), the s and p columns, --plot, and bad
input (exit 2, one line). The grids are few, so that the stack programs compile a few times."""

from __future__ import annotations

import contextlib
import csv
import errno
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fresnel_fit as ff
import fresnel_fit._write
from fresnel_fit._cli_stack import MAX_TABLE_ROWS, parse_grid
from fresnel_fit._write import output_lock
from fresnel_fit.cli import main

ROOT = Path(__file__).resolve().parents[1]
AR = ROOT / "data" / "stacks" / "ar_coating.toml"
OXIDE = ROOT / "data" / "stacks" / "oxide_on_silicon.toml"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
THETA, WAVELENGTH = "0:60:20", "450,550,650"  # 4 angles x 3 wavelengths: the table, not a summary
QUARTER_WAVE = """
ambient = "air"
substrate = 1.52
[[layer]]
name = "mgf2"
n = 1.38
thickness_nm = 99.63768115942028  # 550 / (4 * 1.38)
"""


def _run(capsys, *args: str) -> tuple[int, str, str]:
    status = main(["stack", *args])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def _json(capsys, *args: str) -> dict:
    status, out, err = _run(capsys, *args, "--json")
    assert status == 0, err
    return json.loads(out)


@pytest.fixture(scope="module")
def ar_run(tmp_path_factory):
    """One `stack ar_coating.toml --json --out --plot` on the small grid."""
    folder = tmp_path_factory.mktemp("ar")
    out, plot = folder / "ar.csv", folder / "ar.png"
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        status = main(["stack", str(AR), "--theta-deg", THETA, "--wavelength-nm", WAVELENGTH,
                       "--json", "--out", str(out), "--plot", str(plot)])  # fmt: skip
    return {"status": status, "json": json.loads(stdout.getvalue()), "out": out, "plot": plot}


def _library(path: Path, theta: np.ndarray, wavelength: np.ndarray, polarization="unpolarized"):
    """R, T, psi, Delta of ``path`` from the array functions, on the CLI's grid layout."""
    stack = ff.Stack.from_toml(path)
    cos = np.cos(np.radians(theta))
    wl = wavelength[:, None]
    n, d = stack.indices(wl), stack.thickness_nm()
    r = ff.stack_reflectance(cos, wl, n, d, polarization=polarization)
    t = ff.stack_transmittance(cos, wl, n, d, polarization=polarization)
    psi, delta = ff.ellipsometry(cos, wl, n, d)
    return [np.asarray(x) for x in (r, t, psi, delta)]


def test_json_equals_the_library_on_the_same_grid(ar_run) -> None:
    assert ar_run["status"] == 0
    record = ar_run["json"]
    assert list(record) == ["stack", "theta_deg", "wavelength_nm", "R", "T", "psi_deg",
                            "delta_deg"]  # fmt: skip
    assert record["stack"] == str(AR)
    assert record["theta_deg"] == [0.0, 20.0, 40.0, 60.0]
    assert record["wavelength_nm"] == [450.0, 550.0, 650.0]
    theta, wavelength = np.asarray(record["theta_deg"]), np.asarray(record["wavelength_nm"])
    expected = _library(AR, theta, wavelength)
    for key, value in zip(("R", "T", "psi_deg", "delta_deg"), expected, strict=True):
        assert np.shape(record[key]) == (3, 4)  # by wavelength, then angle
        np.testing.assert_array_equal(np.asarray(record[key]), value, err_msg=key)


def test_out_round_trips_the_json(ar_run) -> None:
    with ar_run["out"].open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0]) == ["wavelength_nm", "theta_deg", "R", "T", "psi_deg", "delta_deg"]
    record = ar_run["json"]
    assert len(rows) == 12
    for i, row in enumerate(rows):
        w, a = divmod(i, 4)
        assert float(row["wavelength_nm"]) == record["wavelength_nm"][w]
        assert float(row["theta_deg"]) == record["theta_deg"][a]
        for key in ("R", "T", "psi_deg", "delta_deg"):
            assert float(row[key]) == record[key][w][a]  # repr: every digit


def test_plot_writes_a_png(ar_run) -> None:
    assert ar_run["plot"].read_bytes()[:8] == PNG_MAGIC
    assert sorted(p.name for p in ar_run["plot"].parent.iterdir()) == ["ar.csv", "ar.png"]


def test_the_shipped_coating_is_an_antireflection_coating(ar_run) -> None:
    r = np.asarray(ar_run["json"]["R"])
    bare = ((1.5185 - 1) / (1.5185 + 1)) ** 2  # N-BK7 near 550 nm
    assert np.all(r[:, 0] < 0.3 * bare)  # normal incidence, 450-650 nm
    t = np.asarray(ar_run["json"]["T"])
    np.testing.assert_allclose(r + t, 1.0, atol=1e-12)  # lossless


def test_text_table_has_one_row_per_point(capsys) -> None:
    status, out, _ = _run(capsys, str(AR), "--theta-deg", THETA, "--wavelength-nm", WAVELENGTH)
    assert status == 0
    lines = out.splitlines()
    assert lines[0] == f"{AR}: mgf2, zro2; unpolarized light"
    assert lines[1].split() == ["wavelength_nm", "theta_deg", "R", "T", "psi_deg", "delta_deg"]
    assert len(lines) == 2 + 12
    assert lines[2].split()[:2] == ["450", "0"] and lines[-1].split()[:2] == ["650", "60"]


def test_quarter_wave_minimum_at_the_design_wavelength(tmp_path, capsys) -> None:
    path = tmp_path / "quarter.toml"
    path.write_text(QUARTER_WAVE)
    record = _json(capsys, str(path), "--wavelength-nm", "400:700:5")
    r = np.asarray(record["R"])[:, 0]
    wavelength = np.asarray(record["wavelength_nm"])
    assert wavelength[np.argmin(r)] == 550.0
    ideal = ((1.52 - 1.38**2) / (1.52 + 1.38**2)) ** 2  # a quarter wave: (n_s - n^2)^2/(...)^2
    assert r.min() == pytest.approx(ideal, rel=1e-12)
    # the many-row text is a summary naming where the extremes are
    status, out, _ = _run(capsys, str(path), "--wavelength-nm", "400:700:5")
    assert status == 0 and len(out.splitlines()) == 2 + 4
    assert f"more than {MAX_TABLE_ROWS}" in out and "--out" in out
    assert f"min {ideal:.6g} at 550 nm, 0 deg" in out


def test_sp_columns_and_map_plot(tmp_path, capsys) -> None:
    out, plot = tmp_path / "sp.csv", tmp_path / "map.png"
    args = (str(OXIDE), "--theta-deg", "0:80:40", "--wavelength-nm", "400:760:40")
    record = _json(capsys, *args, "--polarization", "sp", "--out", str(out), "--plot", str(plot))
    assert {"R_s", "R_p", "T_s", "T_p"} <= set(record) and not {"R", "T"} & set(record)
    unpolarized = _json(capsys, *args)
    np.testing.assert_allclose(
        (np.asarray(record["R_s"]) + np.asarray(record["R_p"])) / 2, unpolarized["R"], rtol=1e-14
    )
    assert np.asarray(record["R_s"]).shape == (10, 3)
    header = out.read_text().splitlines()[0]
    assert header == "wavelength_nm,theta_deg,R_s,R_p,T_s,T_p,psi_deg,delta_deg"
    assert plot.read_bytes()[:8] == PNG_MAGIC  # 10 wavelengths: maps


def test_incoherent_layers_give_r_and_t_only(tmp_path, capsys) -> None:
    path = tmp_path / "slab.toml"
    path.write_text('ambient = "air"\nsubstrate = "air"\n'
                    "[[layer]]\nn = 1.5\nthickness_nm = 1e6\nincoherent = true\n")  # fmt: skip
    status, out, err = _run(capsys, str(path), "--wavelength-nm", "550", "--json")
    assert status == 0 and "incoherent" in err
    record = json.loads(out)
    assert record["psi_deg"] is None and record["delta_deg"] is None
    r1 = 0.04
    assert record["R"][0][0] == pytest.approx(2 * r1 / (1 + r1), rel=1e-12)


def test_out_is_atomic_and_locked(tmp_path, capsys, monkeypatch) -> None:
    out = tmp_path / "r.csv"
    old = "wavelength_nm,theta_deg,R\n"  # an earlier table: only such a file is replaced
    out.write_text(old)
    with output_lock(out):  # another run holds it
        status, _, err = _run(capsys, str(OXIDE), "--wavelength-nm", "632.8", "--out", str(out))
    assert status == 2 and err.count("\n") == 1 and "another fresnel-fit run" in err

    def full(*_args):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(fresnel_fit._write.os, "replace", full)
    status, _, err = _run(capsys, str(OXIDE), "--wavelength-nm", "632.8", "--out", str(out))
    assert status == 2 and err.count("\n") == 1 and "it is unchanged" in err
    assert out.read_text() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv"]  # no temporary, no lock


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["--theta-deg", "95"], "--theta-deg"),
        (["--theta-deg=-1"], "--theta-deg"),
        (["--theta-deg", "0,abc"], "--theta-deg"),
        (["--theta-deg", "0:90:0"], "--theta-deg"),
        (["--theta-deg", "90:0:10"], "--theta-deg"),
        (["--theta-deg", "nan"], "--theta-deg"),
        (["--wavelength-nm", "0"], "--wavelength-nm"),
        (["--wavelength-nm=-550"], "--wavelength-nm"),
        (["--wavelength-nm", "300"], "--wavelength-nm"),  # below N-BK7's 380 nm
        (["--out", "/no/such/folder/r.csv"], "--out"),
        (["--plot", "/no/such/folder/r.png"], "--plot"),
        (["--out", str(AR)], "--out"),
    ],
)
def test_bad_options_are_one_line_naming_the_option(args, named, capsys) -> None:
    status, _, err = _run(capsys, str(AR), "--wavelength-nm", "550", *args)
    assert status == 2, err
    assert err.count("\n") == 1 and named in err and err.startswith("fresnel-fit stack: error: ")


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ('ambient = "air"\nsubstrate = [', "not TOML"),
        ('ambient = "air"\n', "substrate: missing"),
        ('ambient = "air"\nsubstrate = "unobtainium"\n', "substrate"),
        ('ambient = "air"\nsubstrate = 1.5\n[[layer]]\nn = 1.4\n', "no thickness_nm"),
        # had been "R is not a number on this grid", naming no medium
        (
            "ambient = {n = 1.0, k = 0.1}\nsubstrate = 1.5\n",
            "the stack's ambient has n + ik = 1 + 0.1i at 550 nm; the stack needs k = 0",
        ),
        ('ambient = "gold"\nsubstrate = 1.5\n', "the stack's ambient has n + ik"),
    ],
)
def test_bad_files_are_one_line_naming_the_file(text, says, tmp_path, capsys) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    status, _, err = _run(capsys, str(path), "--wavelength-nm", "550")
    assert status == 2 and err.count("\n") == 1 and str(path) in err and says in err


def test_missing_file(capsys) -> None:
    status, _, err = _run(capsys, "no_such_stack.toml", "--wavelength-nm", "550")
    assert status == 2 and err.count("\n") == 1 and "no_such_stack.toml: cannot read" in err


def test_grids() -> None:
    assert parse_grid("0:0.3:0.1", "--theta-deg").size == 4  # the stop on the grid, rounded
    assert parse_grid("0:1:0.3", "--theta-deg").tolist()[-1] == pytest.approx(0.9)
    assert parse_grid(" 10 , 5 ", "--theta-deg").tolist() == [10.0, 5.0]  # as given


def test_command_line_on_the_oxide_example(tmp_path, capsys) -> None:
    """The one subprocess: the module run as a command, its exit status and output, equal to
    the same run in process (whose program it loads from the tests' compilation cache)."""
    args = ["--theta-deg", "70", "--wavelength-nm", "632.8", "--json"]
    path = os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])
    env = {**os.environ, "PYTHONPATH": path}
    command = [sys.executable, "-m", "fresnel_fit.cli", "stack", str(OXIDE), *args]
    run = subprocess.run(command, capture_output=True, text=True, env=env, check=False)
    assert run.returncode == 0, run.stderr
    record = json.loads(run.stdout)
    assert record == _json(capsys, str(OXIDE), *args[:-1])
    # 2 nm of oxide raises Delta above bare silicon's by about 3 degrees per nm at 70 degrees
    bare = tmp_path / "bare.toml"
    bare.write_text(OXIDE.read_text().replace("start = 2.0", "start = 0.0"))
    delta_bare = _json(capsys, str(bare), *args[:-1])["delta_deg"][0][0]
    assert 4 < record["delta_deg"][0][0] - delta_bare < 8


def test_the_table_shows_delta_in_its_stated_range_and_no_minus_zero() -> None:
    # Delta = -179.99999999999997 had been shown as -180.0000, outside (-180, 180]
    from fresnel_fit._cli_stack import _cell_text

    assert _cell_text("delta_deg", -179.99999999999997) == "  180.0000"
    assert _cell_text("delta_deg", -180.0 + 1e-3) == " -179.9990"
    assert _cell_text("delta_deg", -1e-9) == "    0.0000"
    assert _cell_text("psi_deg", -1e-9) == "    0.0000"
    assert _cell_text("R", 0.1234564) == "  0.123456"
