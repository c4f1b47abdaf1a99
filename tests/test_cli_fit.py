"""`fresnel-fit fit`: output, JSON keys, files written, and every validation rule."""

import json
from pathlib import Path

import numpy as np
import pytest

from fresnel_fit.cli import main

DATA = Path(__file__).resolve().parents[1] / "data" / "synthetic"
HEADER = "theta_deg,R\n"
GOOD_ROWS = "".join(
    f"{t},{0.04 + 0.96 * (1 - np.cos(np.radians(t))) ** 5:.6f}\n" for t in range(0, 90, 10)
)


def _run(capsys, *args):
    status = main(["fit", *map(str, args)])
    out, err = capsys.readouterr()
    return status, out, err


def test_json_keys_and_values(capsys, tmp_path):
    status, out, _ = _run(
        capsys, DATA / "gold_spectral_clean.csv", DATA / "glass_noisy.csv", "--json"
    )
    assert status == 0
    records = json.loads(out)
    assert [r["wavelength_nm"] for r in records] == [450.0, 550.0, 650.0, 587.6]
    gold = records[1]
    for key in (
        "file",
        "model",
        "wavelength_nm",
        "n",
        "k",
        "n_stderr",
        "k_stderr",
        "rms",
        "converged",
        "num_steps",
    ):
        assert key in gold
    assert gold["model"] == "conductor" and abs(gold["n"] - 0.338) < 1e-8
    glass = records[3]
    # a dielectric chosen by auto has the conductor's keys: k = 0 (held, so no error)
    assert glass["model"] == "dielectric" and set(glass) == set(gold)
    assert glass["k"] == 0.0 and glass["k_stderr"] is None and glass["nk_correlation"] is None
    assert -1 <= gold["nk_correlation"] <= 1 and gold["f0"] == pytest.approx(0.8369, abs=1e-4)
    assert glass["f0"] == pytest.approx(((glass["n"] - 1) / (glass["n"] + 1)) ** 2)
    assert abs(glass["n"] - 1.5168) < 3 * glass["n_stderr"]


@pytest.mark.parametrize("model,key", [("schlick", "f0"), ("dielectric", "n")])
def test_models_and_outputs_written(capsys, tmp_path, model, key):
    out_csv, png = tmp_path / "r.csv", tmp_path / "r.png"
    status, out, _ = _run(
        capsys, DATA / "glass_noisy.csv", "--model", model, "--out", out_csv, "--plot", png
    )
    # Schlick is an approximation: with sigma given it is a misfit of a glass's curve, said
    # and failing the run; the exact dielectric is not
    assert status == (1 if model == "schlick" else 0) and "glass_noisy.csv" in out
    assert ("misfit" in out) == (model == "schlick"), out
    text = [line for line in out_csv.read_text().splitlines() if not line.startswith("#")]
    assert key in text[0].split(",") and len(text) == 2
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*"))  # no temporary files left


@pytest.mark.parametrize("model", ["conductor", "auto"])
def test_near_normal_angles_are_flagged_for_every_wavelength(capsys, model):
    status, out, _ = _run(capsys, DATA / "gold_near_normal_noisy.csv", "--model", model)
    flagged = [line for line in out.splitlines() if line.startswith(("warning:", "error:"))]
    assert len(flagged) == 3, out  # one per wavelength: none reported as precise
    for wavelength in ("450", "550", "650"):
        assert any(f"at {wavelength} nm" in line for line in flagged)
    if any(line.startswith("error:") for line in flagged):
        assert status == 1


def test_well_determined_fits_carry_no_warning(capsys):
    status, out, _ = _run(capsys, DATA / "gold_spectral_noisy.csv")
    assert status == 0 and "warning:" not in out and "error:" not in out


def test_refuses_to_write_over_an_input(capsys, tmp_path):
    src = tmp_path / "m.csv"
    src.write_text(HEADER + GOOD_ROWS)
    before = src.read_text()
    status, _, err = _run(capsys, src, "--out", src)
    assert status == 2 and "input" in err and src.read_text() == before


BAD_FILES = [
    ("", "empty file"),
    ("\x00\x01binary", "binary file"),
    (b"theta_deg,R\n0,\xff\n", "not UTF-8"),
    ("# only a comment\n", "no header row"),
    ("0,0.04\n10,0.05\n", "line 1: missing header row"),
    ("tilt,R\n0,0.04\n", "line 1: missing column 'theta_deg'"),
    ("R\n0.04\n", "missing column 'theta_deg'"),
    ("theta_deg,sigma\n0,0.1\n", "missing column 'R'"),
    ("theta_deg,R,R_s,R_p\n0,0.04,0.04,0.04\n", "not both"),
    ("theta_deg,R_s,sigma_p\n0,0.04,0.01\n", "column sigma_p without R_p"),
    ("theta_deg,R,R\n0,0.04,0.04\n", "appears more than once"),
    (HEADER + "0,0.04\n10\n", "line 3: expected 2 cells"),
    (HEADER + "0,abc\n", "line 2, column R: 'abc' is not a number"),
    (HEADER + "0,inf\n", "line 2, column R: non-finite value 'inf'"),
    (HEADER + "0,nan\n", "column R: no value (every cell is empty or nan)"),
    ("theta_deg,R,sigma\n0,0.04,\n", "line 2, column sigma: no sigma (an empty or nan cell)"),
    (HEADER + "0,0.04\n95,0.5\n", "line 3, column theta_deg: 95 is outside [0, 90]"),
    (HEADER + "0,1.2\n", "line 2, column R: reflectance 1.2 is outside [0, 1]"),
    ("theta_deg,R,sigma\n0,0.04,0\n10,0.04,0.01\n", "line 2, column sigma: sigma must be > 0"),
    ("theta_deg,R,sigma\n0,0.04,-1\n", "sigma must be > 0"),
    (HEADER, "no data rows"),
    ("# n_i=abc\n" + HEADER + GOOD_ROWS, "line 1: n_i='abc' is not a number"),
    ("theta_deg,R\n0,0.9\n", "1 point(s); the auto model needs at least 2"),
    ("wavelength_nm,theta_deg,R\n500,0,0.9\n500,10,0.9\n600,0,0.9\n", "at 600 nm"),
]


@pytest.mark.parametrize("content,message", BAD_FILES, ids=[m for _, m in BAD_FILES])
def test_bad_files_exit_2_with_one_line_and_write_nothing(capsys, tmp_path, content, message):
    path = tmp_path / "bad.csv"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    out_csv, png = tmp_path / "out.csv", tmp_path / "out.png"
    status, out, err = _run(capsys, path, "--out", out_csv, "--plot", png)
    assert status == 2
    assert err.count("\n") == 1 and str(path) in err and message in err, err
    assert "Traceback" not in err and out == ""
    assert not out_csv.exists() and not png.exists()


def test_bad_second_file_writes_nothing_and_keeps_old_results(capsys, tmp_path):
    good, bad = tmp_path / "good.csv", tmp_path / "bad.csv"
    good.write_text(HEADER + GOOD_ROWS)
    bad.write_text(HEADER + "0,abc\n")
    out_csv = tmp_path / "out.csv"
    old = "# fresnel-fit results 1\nfile,n\nold.csv,1.5\n"  # an earlier run's
    out_csv.write_text(old)
    status, _, err = _run(capsys, good, bad, "--out", out_csv)
    assert status == 2 and "bad.csv, line 2" in err
    assert out_csv.read_text() == old


def test_n_i_conflict_and_domain(capsys, tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("# n_i=1.33\n" + HEADER + GOOD_ROWS)
    status, _, err = _run(capsys, path, "--n-i", "1.0")
    assert status == 2 and "line 1: n_i=1.33 in the file disagrees with --n-i 1" in err
    status, _, err = _run(capsys, path, "--n-i", "-2")
    assert status == 2 and "--n-i" in err


def test_non_convergence_exits_1_and_still_reports(capsys, tmp_path):
    out_csv = tmp_path / "out.csv"
    status, out, _ = _run(
        capsys,
        DATA / "gold_spectral_noisy.csv",
        "--model",
        "conductor",
        "--max-steps",
        "2",
        "--out",
        out_csv,
    )
    assert status == 1
    assert "did not converge" in out and "NO" in out
    assert "False" in out_csv.read_text()


# --- the advice of a poorly determined fit -----------------------------------------------
def _vague(reason, **fields):
    return {"reason": reason, "polarization": "unpolarized", "fixed": [], "shared": [], **fields}


TRADE_OFF = "parameters trade off (correlation condition number above 1e3)"
ADVICE = [
    # near-normal data: the range is what is missing
    (_vague(TRADE_OFF), (0, 20), ["measure over a wider range of angles"], []),
    # 0-85 degrees measured: not a wider range, but what separates the parameters
    (
        _vague(TRADE_OFF, scale=0.97),
        (0, 85),
        ["hold scale at a calibrated value if one is known", "measure R_s and R_p apart"],
        ["wider range"],
    ),
    (_vague(TRADE_OFF, polarization="sp"), (0, 85), [], ["wider range", "R_s and R_p"]),
    (
        _vague("fewer than 4 points per free parameter"),
        (10, 80),
        ["measure at more angles"],
        ["wider range"],
    ),
    (
        _vague("a parameter rests on a bound (the data pull it further)"),
        (0, 85),
        ["check the model and its bounds"],
        ["wider range", "more angles"],
    ),
]


@pytest.mark.parametrize(("record", "span", "said", "unsaid"), ADVICE)
def test_a_poorly_determined_fit_is_advised_what_its_data_lack(record, span, said, unsaid):
    """The warning had always advised a wider range of angles, also to fits measured over
    0-85 degrees, whose parameters trade off for other reasons."""
    from fresnel_fit._report import advice

    tip = advice(record, np.linspace(*span, 9))
    assert all(words in tip for words in said), tip
    assert not any(words in tip for words in unsaid), tip
    assert (tip == "") == (not said)


def test_what_the_reader_doubted_stays_with_the_results(capsys, tmp_path):
    """A file read with a warning (sigma in percent, unlabelled) fits, but every record of
    it carries the warning: in --json, in the table's flags, in the results file, and a
    colour computed from those n, k is refused unless flagged fits are allowed."""
    glass = GOOD_ROWS.splitlines()
    rows = [f"{w},{row},2.0" for w in (450, 650) for row in glass]
    path = tmp_path / "pct_sigma.csv"
    path.write_text("wavelength_nm,theta_deg,R,sigma\n" + "\n".join(rows) + "\n")
    status, out, err = _run(capsys, path, "--model", "dielectric", "--json")
    records = json.loads(out)
    assert status == 0 and "sigma may be in the wrong units" in err
    assert all(any("wrong units" in w for w in r["warnings"]) for r in records)
    status, out, _ = _run(capsys, path, "--model", "dielectric", "--out", tmp_path / "r.csv")
    assert "read with warnings" in out
    status = main(["rgb", "--nk-csv", str(tmp_path / "r.csv")])
    err = capsys.readouterr().err
    assert status == 2 and "read with warnings" in err and "--allow-flagged" in err
    assert err.count("\n") == 1
    # a clean file's records carry no warning
    status, out, _ = _run(capsys, DATA / "glass_noisy.csv", "--json")
    assert json.loads(out)[0]["warnings"] == []


def test_fixed_holds_a_parameter_of_the_model_named(capsys):
    glass = DATA / "glass_noisy.csv"
    status, out, _ = _run(capsys, glass, "--model", "conductor", "--fixed", "k=0.0", "--json")
    (record,) = json.loads(out)
    assert status == 0 and record["k"] == 0.0 and record["fixed"] == ["k"]
    assert record["k_stderr"] is None
    for extra, words in [
        (["--fixed", "k=0"], "--fixed with --model auto: name the model"),
        (["--model", "conductor", "--fixed", "q=1"], "the conductor model's parameters are n, k"),
        (["--model", "conductor", "--fixed", "k"], "give NAME=VALUE"),
        (["--model", "conductor", "--fixed", "k=nan"], "give NAME=VALUE"),
        (["--model", "conductor", "--fixed", "k=-1"], "k=-1: outside the conductor model's"),
        (["--model", "schlick", "--fixed", "f0=2"], "f0=2: outside the schlick model's"),
        (["--model", "dielectric", "--fixed", "n=1.5"], "nothing is left to fit"),
        (["--model", "schlick", "--fixed", "f0=0.04"], "nothing is left to fit"),  # f90 held
    ]:
        status, out, err = _run(capsys, glass, *extra)
        assert status == 2 and out == "" and words in err and err.count("\n") == 1
