"""`fresnel-fit fit` on issue 19's awkward data: exit status, the flags in the text and the
JSON keys. The data are those of test_fit_awkward.py (seeded, from the package's models),
written to files holding the exact floats.

Exit status (as a user scripting the command expects): 2 for a bad input, 1 when any fit
did not converge or is a misfit (the answer is wrong), else 0; ambiguous and poorly
determined fits carry a warning and leave the status 0.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

import test_fit_awkward as awkward
from fresnel_fit.cli import main
from test_fit_awkward import FULL, SIGMA, TIR, record_flagged, record_right, write_csv

NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
# the keys of every fit's JSON object (ENGINE_SPEC.md: records() plus the file's)
JSON_KEYS = {
    "file",
    "wavelength_nm",
    "n_i",
    "polarization",
    "model",
    "rms",
    "chi2_dof",
    "p_value",
    "misfit",
    "ambiguous",
    "alternatives",
    "condition",
    "num_points",
    "num_steps",
    "converged",
    "poorly_determined",
    "reason",
    "message",
}


def _run(capsys, *args):
    status = main(["fit", *map(str, args)])
    out, err = capsys.readouterr()
    return status, out, err


def _json(capsys, *args):
    status, out, err = _run(capsys, *args, "--json")
    return status, {Path(r["file"]).name: r for r in json.loads(out)}, err


def _expected_status(records):
    bad = any(r["misfit"] or not r["converged"] for r in records)
    return 1 if bad else 0


def _lines(out, name, prefixes=("warning:", "error:", "note:")):
    """The note, warning and error lines about one file."""
    return [line for line in out.splitlines() if line.startswith(prefixes) and name in line]


def _row(out, name):
    """The table row of one file."""
    (row,) = [line for line in out.splitlines() if line.startswith(name)]
    return row


def _numbers(text):
    return [float(x) for x in NUMBER.findall(text)]


def _scale_files(tmp_path):
    gold, silica = awkward.scale_error_data()
    return (
        write_csv(tmp_path / "gold.csv", FULL, gold, SIGMA),
        write_csv(tmp_path / "silica.csv", FULL, silica, SIGMA),
    )


# --- a 3 % detector normalisation error ----------------------------------------------------
def test_a_scale_error_is_reported_as_a_misfit_with_its_chi2(capsys, tmp_path):
    # Today: gold n = 0.544 +- 0.002, silica n = 1.433 +- 0.001, exit 0, no warning, and
    # chi2/dof (20, 30) not in the text table.
    files = _scale_files(tmp_path)
    status, records, _ = _json(capsys, *files)
    assert status == 1, records
    for name, r in records.items():
        assert JSON_KEYS <= r.keys(), (name, JSON_KEYS - r.keys())
        assert r["misfit"] is True and r["p_value"] < 1e-3 and r["chi2_dof"] > 5, r
        assert r["n_stderr"] is not None
    status, out, _ = _run(capsys, *files)
    assert status == 1
    header = out.splitlines()[0]
    assert re.search(r"(χ²|chi2)/dof", header), header
    for name, r in records.items():
        # the row shows chi2/dof, and a flag line says what to try
        assert any(
            abs(x - r["chi2_dof"]) <= 0.01 * r["chi2_dof"] for x in _numbers(_row(out, name))
        )
        flags = _lines(out, name, ("warning:", "error:"))
        assert any("--free-scale" in line for line in flags), out


def test_free_scale_fits_the_scale_and_the_truth(capsys, tmp_path):
    files = _scale_files(tmp_path)
    status, records, _ = _json(capsys, *files, "--free-scale")
    assert status == 0, records
    truths = {
        "gold.csv": dict(zip("nk", awkward.GOLD_550, strict=True)),
        "silica.csv": {"n": awkward.SILICA_550},
    }
    for name, r in records.items():
        truth = dict(truths[name])
        if r["model"] == "conductor":
            truth.setdefault("k", 0.0)
        assert record_right(r, {**truth, "scale": 0.97}), r
        assert not record_flagged(r), r
    status, out, _ = _run(capsys, *files, "--free-scale")
    assert status == 0
    assert not [line for line in out.splitlines() if line.startswith(("warning:", "error:"))]
    assert "scale" in _row(out, "gold.csv")


# --- near-normal data ----------------------------------------------------------------------
def _near_normal_files(tmp_path):
    files = {}
    for name in awkward.NEAR_NORMAL:
        theta, r, sigma = awkward.near_normal_data(name)
        files[name] = write_csv(tmp_path / f"{name}.csv", theta, r, sigma)
    return files


def test_near_normal_files_are_right_or_flagged_and_metals_never_confident_dielectrics(
    capsys, tmp_path
):
    # Today (--model auto): chromium "dielectric n = 6.937 +- 0.046", exit 0, one note.
    files = _near_normal_files(tmp_path)
    status, records, _ = _json(capsys, *files.values())  # one padded batch: 21 and 8 angles
    assert status == _expected_status(records.values())
    for name, (n, k, *_) in awkward.NEAR_NORMAL.items():
        r = records[f"{name}.csv"]
        if k > 0:
            assert r["model"] != "dielectric" or r["ambiguous"], r
        truth = {"n": n, "k": k} if r["model"] == "conductor" else {"n": n}
        assert record_right(r, truth) or record_flagged(r), r
    status, out, _ = _run(capsys, *files.values())
    for name, r in records.items():
        if record_flagged(r):  # said in words, not only in JSON
            assert _lines(out, name, ("warning:", "error:")), out
        if r["poorly_determined"] and not (r["misfit"] or r["ambiguous"]):
            said = " ".join(_lines(out, name, ("warning:",)))
            assert "measure over a wider range of angles" in said, said


def test_near_normal_water_says_which_indices_it_cannot_tell_apart(capsys, tmp_path):
    # Today (--model dielectric): n = 0.7485 +- 0.0011 (truth 1.333), exit 0, no warning.
    theta, r, sigma = awkward.near_normal_data("water")
    path = write_csv(tmp_path / "water.csv", theta, r, sigma)
    status, records, _ = _json(capsys, path, "--model", "dielectric")
    record = records["water.csv"]
    assert record["ambiguous"] is True, record
    twins = [a["n"] for a in record["alternatives"] if abs(a["n"] * record["n"] - 1) < 0.01]
    assert twins, record["alternatives"]
    assert status == _expected_status([record])
    status, out, _ = _run(capsys, path, "--model", "dielectric")
    said = [line for line in _lines(out, "water.csv") if "ambiguous" in line.lower()]
    assert said, out
    shown = _numbers(said[0])
    for value in (record["n"], twins[0]):  # both values, e.g. "n = 1.337 or 0.749"
        assert any(abs(x - value) <= 0.002 * value for x in shown), (value, said[0])


# --- batch independence --------------------------------------------------------------------
@pytest.mark.parametrize("model", ["dielectric", "auto"])
def test_a_file_fits_the_same_with_a_longer_file_beside_it(capsys, tmp_path, model):
    # Today (dielectric): water alone n = 1.3312, beside the full-range glass 0.7517.
    water, glass = awkward.batch_data()
    w = write_csv(tmp_path / "water.csv", awkward.NEAR, water, SIGMA)
    g = write_csv(tmp_path / "glass.csv", FULL, glass, SIGMA)
    _, alone, _ = _json(capsys, w, "--model", model)
    _, both, _ = _json(capsys, w, g, "--model", model)
    a, b = alone["water.csv"], both["water.csv"]
    assert a.keys() == b.keys()
    # a poorly determined fit stops where its valley is flat to the data: the same point to
    # rounding of the longer sums, not to the bit (see test_fit_awkward)
    rel = 1e-6 if a["poorly_determined"] else 1e-12
    for key in a:
        if isinstance(a[key], float):
            assert b[key] == pytest.approx(a[key], rel=rel, abs=0.0), key
        elif key != "alternatives":
            assert b[key] == a[key], key
    assert len(a["alternatives"]) == len(b["alternatives"])
    for x, y in zip(a["alternatives"], b["alternatives"], strict=True):
        assert x.keys() == y.keys() and all(y[k] == pytest.approx(x[k], rel=1e-9) for k in x)


# --- total internal reflection -------------------------------------------------------------
@pytest.mark.parametrize("model", ["conductor", "auto"])
@pytest.mark.parametrize("example", ["glass->air", "air->0.165"])
def test_total_internal_reflection_is_fitted_right_or_flagged(capsys, tmp_path, example, model):
    # Today (conductor): glass -> air n = 1.0148 +- 0.0003 after one step, chi2/dof 191;
    # air -> 0.165: n = 0.1839, chi2/dof 2e4; both converged, exit 0.
    n, n_i, r = awkward.tir_examples()[example]
    path = write_csv(tmp_path / "tir.csv", TIR, r, SIGMA, n_i=n_i)
    status, records, _ = _json(capsys, path, "--model", model)
    record = records["tir.csv"]
    assert record["n_i"] == n_i
    truth = {"n": n, "k": 0.0} if record["model"] == "conductor" else {"n": n}
    if not record["misfit"]:
        assert record_right(record, truth) and record["chi2_dof"] < 3, record
    assert status == _expected_status([record])
    if record["misfit"]:
        status, out, _ = _run(capsys, path, "--model", model)
        assert _lines(out, "tir.csv", ("warning:", "error:")), out


# --- few angles ----------------------------------------------------------------------------
def test_few_angle_fits_carry_a_warning_and_a_reason(capsys, tmp_path):
    # Today: at 4-6 angles some draws give n = 0.50001 +- 1e-5, k = 0 +- 1e-5, unflagged.
    paths = []
    for m in (3, 4, 5, 6):
        theta, r = awkward.few_angle_data(m, replicates=1)
        r = np.clip(r[0], 0.0, 1.019)  # the reader allows noise up to 0.02 beyond [0, 1]
        paths.append(write_csv(tmp_path / f"few{m}.csv", theta, r, 0.029))
    status, records, _ = _json(capsys, *paths, "--model", "conductor")
    assert status == _expected_status(records.values())
    status, out, _ = _run(capsys, *paths, "--model", "conductor")
    for name, r in records.items():
        assert r["poorly_determined"] is True and r["reason"], r
        assert _lines(out, name, ("warning:", "error:")), out


# --- constant and absurd reflectance -------------------------------------------------------
@pytest.mark.parametrize("model", ["conductor", "auto"])
def test_constant_reflectance_is_flagged_misfit(capsys, tmp_path, model):
    # Today (conductor): k = 2.118 +- 0.020, exit 0, no warning.
    path = write_csv(tmp_path / "flat.csv", TIR, np.full(TIR.size, 0.5), SIGMA)
    status, records, _ = _json(capsys, path, "--model", model)
    record = records["flat.csv"]
    assert record["misfit"] or not record["converged"], record
    assert status == 1
    status, out, _ = _run(capsys, path, "--model", model)
    assert status == 1 and _lines(out, "flat.csv", ("warning:", "error:")), out


def test_absurd_reflectance_is_a_clear_error(capsys, tmp_path):
    path = write_csv(tmp_path / "absurd.csv", TIR, np.full(TIR.size, 1e6), SIGMA)
    status, out, err = _run(capsys, path)
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and "absurd.csv" in err and "outside [0, 1]" in err, err


# --- k consistent with 0 -------------------------------------------------------------------
def test_k_consistent_with_zero_is_printed_as_an_upper_limit(capsys, tmp_path):
    # Draw 13: today "k = 0.069 +- 0.016" (a 4 sigma absorption) where fixing k = 0 raises
    # chi2 by 3.67 only.
    r = awkward.k_zero_data()[13]
    path = write_csv(tmp_path / "glass.csv", FULL, r, SIGMA)
    status, records, _ = _json(capsys, path, "--model", "conductor")
    record = records["glass.csv"]
    limit = record["k_upper_95"]
    assert limit is not None and 0 <= record["k"] <= limit < 1, record
    assert status == 0
    status, out, _ = _run(capsys, path, "--model", "conductor")
    row = _row(out, "glass.csv")
    shown = re.search(r"k < (\S+) \(95 ?%\)", row)
    assert shown, row
    assert float(shown.group(1)) == pytest.approx(limit, rel=0.01)
    assert not re.search(r"k = \S+ ±", row), row  # no symmetric error bar for k


# --- chi2 without sigma --------------------------------------------------------------------
def test_without_sigma_the_text_says_chi2_cannot_be_tested(capsys, tmp_path):
    path = write_csv(tmp_path / "glass.csv", FULL, awkward.k_zero_data()[0])  # no sigma
    status, records, _ = _json(capsys, path, "--model", "dielectric")
    record = records["glass.csv"]
    assert record["chi2_dof"] is None and record["p_value"] is None
    assert record["misfit"] is False
    status, out, _ = _run(capsys, path, "--model", "dielectric")
    assert status == 0 and "cannot be tested" in out, out
