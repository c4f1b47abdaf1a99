"""`fresnel-fit bench`, the benchmark harness in benchmarks/, and the documented cost table."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fresnel_fit as ff
from fresnel_fit import _bench
from fresnel_fit.cli import main
from fresnel_fit.scene import MODEL_COST_NS

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

import _harness  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_bench_times_every_model_beside_the_planners_table(capsys):
    assert main(["bench", "--angles", "1000", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    for key, label in _bench.MODELS.items():
        row = next(line for line in out.splitlines() if line.startswith(label + " "))
        if key in MODEL_COST_NS:
            assert row.split()[-1] == f"{MODEL_COST_NS[key]:.2f}"
    assert "fresnel_fit.scene.MODEL_COST_NS" in out
    assert "Mitsuba" not in out and "numpy exact" not in out  # no peers in the package


@pytest.mark.parametrize(
    ("args", "message"),
    [(["--angles", "10"], "--angles"), (["--repeat", "0"], "--repeat")],
)
def test_bench_bad_arguments(args, message, capsys):
    assert main(["bench", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_bench_has_no_options_that_write_files(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["bench", "--readme", "README.md"])
    assert exit_info.value.code == 2


def _documented_costs() -> dict[str, float]:
    """The float32 column of the accuracy-cost table in docs/performance.md."""
    start, end = _harness.markers("accuracy_cost")
    text = (ROOT / "docs" / "performance.md").read_text(encoding="utf-8")
    block = text[text.index(start) : text.index(end)]
    costs = {}
    for key, label in _harness.MODELS.items():
        rows = [line for line in block.splitlines() if line[:36].strip() == label]
        assert len(rows) == 1, label
        costs[key] = float(rows[0][36:].split()[len(_harness.MATERIALS)])
    return costs


def test_the_planners_cost_table_is_the_documented_one():
    documented = _documented_costs()
    assert {key: documented[key] for key in MODEL_COST_NS} == MODEL_COST_NS


def test_accuracy_cost_writes_its_block_and_plot_and_nothing_else(tmp_path):
    """A small run of the script: every row, errors against exact, PNG and the docs block."""
    doc = tmp_path / "performance.md"
    start, end = _harness.markers("accuracy_cost")
    other = "\n".join(_harness.markers("bench_fit"))
    doc.write_text(f"intro\n{start}\nOLD-BLOCK\n{end}\n{other}\ntail\n")
    png = tmp_path / "accuracy_cost.png"
    env = {
        **os.environ,
        "DRJIT_LIBLLVM_PATH": str(tmp_path / "no-llvm.so"),  # Mitsuba: not run
        "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")]),
    }
    command = [sys.executable, str(BENCHMARKS / "accuracy_cost.py")]
    command += ["--angles", "1000", "--repeat", "1", "--no-fits"]
    command += ["--png", str(png), "--doc", str(doc)]
    run = subprocess.run(command, capture_output=True, text=True, env=env, check=False)
    assert run.returncode == 0, run.stderr
    for label in _harness.MODELS.values():
        assert label in run.stdout
    assert "numpy exact conductor" in run.stdout and "Mitsuba's formula, jitted" in run.stdout
    assert "peer: not run" in run.stdout
    assert png.read_bytes()[:8] == PNG_MAGIC
    text = doc.read_text()
    assert text.startswith(f"intro\n{start}\n```\naccuracy against cost")
    assert text.endswith(f"![accuracy cost](accuracy_cost.png)\n{end}\n{other}\ntail\n")
    assert "OLD-BLOCK" not in text and "exact conductor s and p" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["accuracy_cost.png", "performance.md"]


def test_a_doc_without_the_block_is_refused_before_the_run(tmp_path):
    doc = tmp_path / "performance.md"
    doc.write_text("no markers\n")
    with pytest.raises(SystemExit) as exit_info, _harness.doc_block(str(doc), "accuracy"):
        pytest.fail("the benchmark ran")
    assert "no <!-- bench:accuracy:start -->" in str(exit_info.value.code)
    assert doc.read_text() == "no markers\n"


def test_harness_errors_against_exact():
    params = _harness.material_parameters()
    bench = _harness.Bench(angles=1000, repeat=1)
    _harness.measure_models(bench, params, mitsuba=False)
    rows = {(r.group, r.key): r for r in bench.rows}
    for key in ("conductor", "conductor_sp"):  # float32 evaluation of the exact model
        assert rows["fresnel-fit", key].max_error < 1e-6
        assert rows["numpy", key].max_error < 1e-14
    names = list(_harness.MATERIALS)
    index = np.array([ff.materials.load(name).at(550.0) for name in names])
    report = ff.schlick_error(index[:, 0], index[:, 1])
    schlick = rows["fresnel-fit", "schlick"]
    for name, expected in zip(names, report.max_abs_error, strict=True):
        assert schlick.errors[name] == pytest.approx(expected, abs=1e-6)  # float32 vs float64


def test_bench_stack_runs_on_a_small_grid(tmp_path, capsys):
    """A few points of the layer-stack benchmark: every row and its block, figures only."""
    import argparse

    import jax

    import bench_stack

    doc = tmp_path / "performance.md"
    doc.write_text("\n".join(_harness.markers("bench_stack")) + "\n")
    args = argparse.Namespace(angles=3, wavelengths=4, repeat=1, tmm_points=4)
    with jax.enable_x64(True), _harness.doc_block(str(doc), "bench_stack"):
        bench_stack.run(args)
    out = capsys.readouterr().out
    for label in ("fresnel-fit", "tmm_faster", "tmm_fast", "tmm (pure Python"):
        assert label in out
    assert "x fresnel-fit" in doc.read_text()
