"""`fresnel-fit fit FILE --stack STACK.toml`: the shipped psi/Delta and reflectance examples
fitted within 4 sigma of the parameters they were generated with (`stack_truth.csv`), their
--json, --out and --plot, a misfit's exit 1, and bad input (exit 2, one line, nothing
written)."""

from __future__ import annotations

import csv
import hashlib
import json
import math
from collections.abc import Callable
from pathlib import Path

import pytest

from fresnel_fit.cli import main

ROOT = Path(__file__).resolve().parents[1]
SYNTHETIC = ROOT / "data" / "synthetic"
STACKS = ROOT / "data" / "stacks"
PSI_DELTA = SYNTHETIC / "oxide_film_psi_delta_noisy.csv"
REFLECTANCE = SYNTHETIC / "film_on_glass_reflectance_noisy.csv"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _truth(name: str) -> dict[str, float]:
    with open(SYNTHETIC / "stack_truth.csv", newline="") as f:
        return {r["parameter"]: float(r["value"]) for r in csv.DictReader(f) if r["file"] == name}


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_the_shipped_psi_delta_file_is_fitted_within_its_error_bars(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_csv, png = tmp_path / "fit.csv", tmp_path / "fit.png"
    argv = ["fit", str(PSI_DELTA), "--stack", str(STACKS / "oxide_film_fit.toml"), "--json"]
    code, out, _ = _run([*argv, "--out", str(out_csv), "--plot", str(png)], capsys)
    assert code == 0
    (summary,) = json.loads(out)
    assert summary["kind"] == "ellipsometry" and summary["message"] == "converged"
    assert summary["num_points"] == 2 * 3 * 201 and not summary["ambiguous"]
    assert 0.8 < summary["chi2_dof"] < 1.2
    for name, truth in _truth(PSI_DELTA.name).items():
        value, err = summary["parameters"][name], summary["stderr"][name]
        assert abs(value - truth) < 4 * err, (name, value, truth, err)
    with open(out_csv, newline="") as f:
        (row,) = [r for r in csv.DictReader(line for line in f if not line.startswith("#"))]
    assert float(row["oxide.thickness_nm"]) == pytest.approx(
        summary["parameters"]["oxide.thickness_nm"]
    )
    assert row["converged"] == "True" and row["kind"] == "ellipsometry"
    assert png.read_bytes()[:8] == PNG_MAGIC


def test_the_shipped_reflectance_file_is_fitted_within_its_error_bars(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, out, _ = _run(
        ["fit", str(REFLECTANCE), "--stack", str(STACKS / "film_on_glass_fit.toml")], capsys
    )
    assert code == 0
    assert "stack fit of reflectance (259 points" in out and "converged" in out
    assert "film.thickness_nm = 247.0" in out and "chi2/dof = " in out


def test_a_stack_that_does_not_describe_the_data_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The reflectance file with a 3 % detector scale error, which the stack has no
    parameter for: flagged, not a confident thickness (and the same shapes, so the same
    compiled fit)."""
    lines = REFLECTANCE.read_text().splitlines()
    scaled = [lines[0], lines[1]]
    for line in lines[2:]:
        w, t, r, s = line.split(",")
        scaled.append(f"{w},{t},{0.97 * float(r)!r},{s}")
    data = tmp_path / "scaled.csv"
    data.write_text("\n".join(scaled) + "\n")
    code, out, _ = _run(
        ["fit", str(data), "--stack", str(STACKS / "film_on_glass_fit.toml")], capsys
    )
    assert code == 1
    assert "misfit" in out and "chi2 improbably large" in out
    argv = ["fit", str(data), "--stack", str(STACKS / "film_on_glass_fit.toml")]
    code, out, _ = _run([*argv, "--free-scale", "--json"], capsys)
    assert code == 0
    (summary,) = json.loads(out)
    truth = {**_truth(REFLECTANCE.name), "scale": 0.97}
    for name, value in truth.items():
        assert abs(summary["parameters"][name] - value) < 4 * summary["stderr"][name], name


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--dispersion", "cauchy"], "--dispersion does not apply to --stack fits"),
        (["--free-scale"], "--free-scale: psi and Delta are ratios of r_p to r_s"),
        (["--n-i", "1.5"], "--n-i does not apply to --stack fits"),
        (["--model", "conductor"], "--model does not apply to --stack fits"),
    ],
)
def test_options_that_mean_nothing_with_a_stack_are_refused(
    capsys: pytest.CaptureFixture[str], extra: list[str], words: str
) -> None:
    argv = ["fit", str(PSI_DELTA), "--stack", str(STACKS / "oxide_film_fit.toml"), *extra]
    code, _, err = _run(argv, capsys)
    assert code == 2 and words in err and err.count("\n") == 1


def test_bad_files_exit_2_with_one_line_and_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("theta_deg,wavelength_nm,psi_deg,delta_deg\n70,500,30,10\n70,600,91,10\n")
    out_csv = tmp_path / "out.csv"
    stack = str(STACKS / "oxide_film_fit.toml")
    code, _, err = _run(["fit", str(bad), "--stack", stack, "--out", str(out_csv)], capsys)
    assert code == 2 and f"{bad}, line 3, column psi_deg" in err and err.count("\n") == 1
    assert not out_csv.exists()
    missing = tmp_path / "none.toml"
    code, _, err = _run(["fit", str(PSI_DELTA), "--stack", str(missing)], capsys)
    assert code == 2 and f"--stack: {missing}: cannot read" in err and err.count("\n") == 1
    held = tmp_path / "held.toml"
    held.write_text('ambient = "air"\nsubstrate = 1.5\n[[layer]]\nn = 1.4\nthickness_nm = 90\n')
    code, _, err = _run(["fit", str(PSI_DELTA), "--stack", str(held)], capsys)
    assert code == 2 and "no free parameter" in err


def test_outputs_naming_an_input_are_refused_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--out or --plot onto the stack file or the data had replaced them (the stack file
    with the results, the data with a PNG)."""
    stack = tmp_path / "s.toml"
    stack.write_bytes((STACKS / "oxide_film_fit.toml").read_bytes())
    data = tmp_path / "d.csv"
    data.write_bytes(PSI_DELTA.read_bytes())
    before = {p: p.read_bytes() for p in (stack, data)}
    for option, target, what in [
        ("--out", stack, "the stack file"),
        ("--plot", stack, "the stack file"),
        ("--plot", data, "an input file"),
        ("--out", data, "an input file"),
    ]:
        code, out, err = _run(
            ["fit", str(data), "--stack", str(stack), option, str(target)], capsys
        )
        assert code == 2 and out == "" and f"refusing to write over {what}" in err, err
        assert err.count("\n") == 1
    assert {p: p.read_bytes() for p in (stack, data)} == before


def test_python_m_reports_a_verbs_refusal_in_one_line(tmp_path: Path) -> None:
    """`python -m fresnel_fit.cli`: a refusal raised in another module's verb exits 2 with
    one line, as the installed command does (not a traceback)."""
    import subprocess
    import sys

    missing = tmp_path / "none.toml"
    run = subprocess.run(
        [sys.executable, "-m", "fresnel_fit.cli", "fit", str(PSI_DELTA), "--stack", str(missing)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert run.returncode == 2, run.stderr
    assert run.stderr.count("\n") == 1 and "Traceback" not in run.stderr


@pytest.mark.parametrize(
    "extra", [["--radians"], ["--degrees"], ["--percent"], ["--delimiter", ";"]]
)
def test_reading_options_a_psi_delta_file_would_ignore_are_refused(
    capsys: pytest.CaptureFixture[str], extra: list[str]
) -> None:
    """A psi/Delta file has one format: an option that would change how it is read (angles
    in radians, say) is refused, not silently dropped."""
    argv = ["fit", str(PSI_DELTA), "--stack", str(STACKS / "oxide_film_fit.toml"), *extra]
    code, _, err = _run(argv, capsys)
    assert code == 2 and err.count("\n") == 1
    assert f"{extra[0]} does not apply to a psi/Delta file" in err


def test_a_psi_delta_file_without_a_stack_says_how_to_fit_it(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, _, err = _run(["fit", str(PSI_DELTA)], capsys)
    assert code == 2 and err.count("\n") == 1
    assert "an ellipsometry file" in err and "--stack STACK.toml" in err


@pytest.mark.parametrize(
    ("toml", "words"),
    [
        ("n = 2.0\nk = -0.1\n", "layer[0]: k = -0.1: an index needs k >= 0"),
        ("n = -2.0\n", "layer[0]: n = -2: an index needs n > 0"),
    ],
)
def test_a_held_index_the_stack_cannot_have_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], toml: str, words: str
) -> None:
    """It had printed thickness 0 +- undetermined, 'chi2/dof: not tested (no sigma)' of a
    file with sigma, and exit 1."""
    stack = tmp_path / "bad.toml"
    stack.write_text(
        'ambient = "air"\nsubstrate = "bk7"\n[[layer]]\n' + toml
        + "thickness_nm = {start = 100, min = 0, max = 500}\n"
    )  # fmt: skip
    code, out, err = _run(["fit", str(REFLECTANCE), "--stack", str(stack)], capsys)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert f"--stack: {stack}: {words}" in err


def test_a_psi_delta_file_missing_a_column_names_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "psi.csv"
    path.write_text("theta_deg,wavelength_nm,psi_deg\n70,600,30\n65,600,31\n")
    stack = str(STACKS / "oxide_film_fit.toml")
    code, _, err = _run(["fit", str(path), "--stack", stack], capsys)
    assert code == 2 and "missing column 'delta_deg'" in err and err.count("\n") == 1


def test_a_reflectance_file_with_empty_cells_is_fitted_on_its_values_and_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Two rows of the shipped file left empty (R and sigma): the stack fit uses the other
    257 points and prints the reader's note, as ``fit`` without a stack does (the stack
    fit printed no reader note or warning at all)."""
    lines = REFLECTANCE.read_text().splitlines()
    for i in (5, 40):
        w, t, _, _ = lines[i].split(",")
        lines[i] = f"{w},{t},,"
    data = tmp_path / "gaps.csv"
    data.write_text("\n".join(lines) + "\n")
    code, out, err = _run(
        ["fit", str(data), "--stack", str(STACKS / "film_on_glass_fit.toml")], capsys
    )
    assert code == 0 and "stack fit of reflectance (257 points" in out, out
    assert f"note: {data}: reflectance cells with no value (2 in R)" in err, err
    assert "film.thickness_nm = 247.0" in out


def _rewritten(path: Path, to: Path, row: Callable[[list[float]], list[float]], keep: int) -> Path:
    """The shipped psi/Delta file's first ``keep`` columns, each row through ``row``."""
    lines = [x for x in path.read_text().splitlines() if not x.startswith("#")]
    out = [",".join(lines[0].split(",")[:keep])]
    out += [
        ",".join(repr(v) for v in row([float(c) for c in x.split(",")])[:keep]) for x in lines[1:]
    ]
    to.write_text("\n".join(out) + "\n")
    return to


@pytest.mark.parametrize(
    "misread",
    [
        lambda r: [r[0], r[1], r[2], r[3] - 180.0],  # tmm's Delta, 180 degrees from ours
        lambda r: [r[0], r[1], r[2], math.radians(r[3])],  # Delta in radians, psi not
    ],
    ids=["delta + 180", "delta in radians"],
)
def test_a_misread_file_without_sigma_is_a_misfit(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    misread: Callable[[list[float]], list[float]],
) -> None:
    """Without sigma chi2 cannot be tested, but the residuals' signs can: a thickness fitted
    to a misread file runs in long stretches of one sign and is never 'converged'."""
    stack = str(STACKS / "oxide_film_fit.toml")
    plain = _rewritten(PSI_DELTA, tmp_path / "plain.csv", lambda r: r, keep=4)
    code, out, _ = _run(["fit", str(plain), "--stack", stack, "--json"], capsys)
    assert code == 0 and not json.loads(out)[0]["misfit"]
    bad = _rewritten(PSI_DELTA, tmp_path / "bad.csv", misread, keep=4)
    code, out, _ = _run(["fit", str(bad), "--stack", stack, "--json"], capsys)
    (summary,) = json.loads(out)
    assert code == 1 and summary["misfit"] and summary["message"] != "converged"
    assert "the residuals run in long stretches of one sign" in summary["reason"]


def test_sigma_far_too_large_is_a_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    wide = _rewritten(
        PSI_DELTA, tmp_path / "wide.csv", lambda r: [*r[:4], 100 * r[4], 100 * r[5]], 6
    )
    code, _, err = _run(["fit", str(wide), "--stack", str(STACKS / "oxide_film_fit.toml")], capsys)
    assert code == 0 and "sigma may be in the wrong units" in err and "far too large" in err


def test_a_stack_fits_results_file_says_what_made_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The stack file (path and SHA-256), the options and each input's digest, as `fit`
    records them, so that the numbers can be traced to what made them."""
    stack, out = STACKS / "oxide_film_fit.toml", tmp_path / "fit.csv"
    assert _run(["fit", str(PSI_DELTA), "--stack", str(stack), "--out", str(out)], capsys)[0] == 0
    head = [line for line in out.read_text().splitlines() if line.startswith("#")]
    digest = hashlib.sha256(stack.read_bytes()).hexdigest()
    assert f'# option stack="{stack.resolve()}"' in head
    assert f'# option stack_sha256="{digest}"' in head
    assert any(line.startswith("# input ") and str(PSI_DELTA.name) in line for line in head)
