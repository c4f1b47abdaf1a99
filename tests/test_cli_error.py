"""`fresnel-fit schlick-error` and `fresnel-fit bench`: output, JSON keys, files, bad input."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import fresnel_fit as ff
from fresnel_fit import _bench
from fresnel_fit.cli import ERROR_JSON_KEYS, main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_json_has_the_documented_keys_and_the_reports_values(capsys):
    assert main(["schlick-error", "--n", "0.958", "--k", "6.69", "--model", "f82", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out)[: len(ERROR_JSON_KEYS)] == list(ERROR_JSON_KEYS)
    report = ff.schlick_error(0.958, 6.69, model="f82")
    assert out["model"] == "f82" and out["n"] == 0.958 and out["k"] == 6.69 and out["n_i"] == 1
    for key in ERROR_JSON_KEYS[4:]:
        assert out[key] == pytest.approx(float(getattr(report, key)), rel=1e-12)


def test_text_report_for_glass(capsys):
    assert main(["schlick-error", "--n", "1.5"]) == 0
    out = capsys.readouterr().out
    assert "max absolute error      0.035692 at 84.95 degrees" in out
    assert "max relative error      23.24% at 55.55 degrees" in out


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["--n", "0"], "--n"),
        (["--n", "nan"], "--n"),
        (["--n", "1.5", "--k", "-1"], "--k"),
        (["--n", "1.5", "--n-i", "inf"], "--n-i"),
        ([], "--n"),
        (["--atlas", "/no/such/folder/atlas.png"], "--atlas"),
    ],
)
def test_bad_input_is_one_line_naming_the_option(args, option, capsys):
    assert main(["schlick-error", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and option in err


def test_unknown_model_is_refused_by_the_parser(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["schlick-error", "--n", "1.5", "--model", "fancy"])
    assert exit_info.value.code == 2


def test_atlas_is_written(tmp_path, capsys):
    target = tmp_path / "atlas.png"
    assert main(["schlick-error", "--atlas", str(target)]) == 0
    assert target.read_bytes()[:8] == PNG_MAGIC
    assert [p.name for p in tmp_path.iterdir()] == ["atlas.png"]  # no temporary left behind
    out = capsys.readouterr().out
    assert "metal_schlick" in out and "dielectric_f82" in out


def test_bench_table_figures_and_readme(tmp_path):
    """A small run through the CLI: every row, errors against exact, PNG and README block."""
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{_bench.README_START}\nOLD-BLOCK\n{_bench.README_END}\ntail\n")
    png = tmp_path / "pareto.png"
    env = {**os.environ, "DRJIT_LIBLLVM_PATH": str(tmp_path / "no-llvm.so")}
    args = ["bench", "--angles", "1000", "--repeat", "1", "--no-fits"]
    code = (
        "import sys; from fresnel_fit.cli import main; "
        f"sys.exit(main({[*args, '--png', str(png), '--readme', str(readme)]!r}))"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert run.returncode == 0, run.stderr
    out = run.stdout
    for label in _bench.MODELS.values():
        assert label in out
    assert "numpy exact conductor" in out and "Mitsuba's formula, jitted by XLA" in out
    assert png.read_bytes()[:8] == PNG_MAGIC
    text = readme.read_text()
    assert text.startswith("intro\n") and text.endswith("tail\n") and "OLD-BLOCK" not in text
    assert "exact conductor s and p" in text and "pareto.png" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["README.md", "pareto.png"]


def test_bench_errors_against_exact():
    params = {name: _bench._parameters(name) for name in _bench.MATERIALS}
    bench = _bench.Bench(angles=1000, repeat=1)
    _bench.measure_models(bench, params)
    rows = {(r.group, r.key): r for r in bench.rows}
    for key in ("conductor", "conductor_sp"):  # float32 evaluation of the exact model
        assert rows["fresnel-fit", key].max_error < 1e-6
        assert rows["numpy", key].max_error < 1e-14
    report = ff.schlick_error(
        np.array([_bench.NAMED_550[m].n for m in _bench.MATERIALS]),
        np.array([_bench.NAMED_550[m].k for m in _bench.MATERIALS]),
    )
    schlick = rows["fresnel-fit", "schlick"]
    for name, expected in zip(_bench.MATERIALS, report.max_abs_error, strict=True):
        assert schlick.errors[name] == pytest.approx(expected, abs=1e-6)  # float32 vs float64
    mitsuba = [r for r in bench.rows if r.group == "Mitsuba 3"]
    assert bench.mitsuba.startswith("Mitsuba") == bool(mitsuba)
    for row in mitsuba:  # when the peer runs, it computes the same physics
        assert all(row.errors[m] < 1e-5 for m in ("water", "glass", "diamond"))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--angles", "10"], "--angles"),
        (["--repeat", "0"], "--repeat"),
        (["--png", "/no/such/folder/p.png"], "--png"),
        (["--readme", "/no/such/file.md"], "--readme"),
    ],
)
def test_bench_bad_arguments(args, message, capsys):
    assert main(["bench", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_readme_without_markers_is_refused(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text("no markers\n")
    assert main(["bench", "--readme", str(readme)]) == 2
    assert "no <!-- bench:start -->" in capsys.readouterr().err
    assert readme.read_text() == "no markers\n"
