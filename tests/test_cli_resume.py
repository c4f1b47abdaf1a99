"""`fresnel-fit fit` over many files: results rewritten atomically per group, and resumed.

Interruptions are made deterministic: the run is killed (SIGKILL) or interrupted (Ctrl-C,
KeyboardInterrupt) from inside, at a chosen write of the results file, before or during its
rename. The results file must then parse, hold only whole groups, and a --resume run must
finish the job without refitting what was done.
"""

import csv
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import fresnel_fit as ff

FILES = 12
PER_BATCH = 3


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("many")
    theta = np.arange(0.0, 90.0, 8.0)
    paths = []
    for i in range(FILES):
        n = 1.3 + 0.05 * i
        r = np.asarray(ff.dielectric(np.cos(np.radians(theta)), n))
        path = folder / f"sample_{i:02d}.csv"
        path.write_text(
            "theta_deg,R\n" + "".join(f"{t},{float(x)!r}\n" for t, x in zip(theta, r, strict=True))
        )
        paths.append(path)
    return paths


def _run(paths, out, *extra, interrupt=None):
    """Run the CLI in a fresh process; ``interrupt = (call, how)`` stops it at a write."""
    hook = ""
    if interrupt is not None:
        call, how = interrupt
        hook = textwrap.dedent(
            f"""
            import os, signal
            import fresnel_fit.io as io
            calls = [0]
            real_replace = os.replace
            def replace(src, dst):
                if str(dst).endswith({str(out)!r}):
                    calls[0] += 1
                    if calls[0] == {call} and {how!r} == "kill-before-rename":
                        os.kill(os.getpid(), signal.SIGKILL)
                    if calls[0] == {call} and {how!r} == "ctrl-c-before-rename":
                        raise KeyboardInterrupt
                real_replace(src, dst)
                if calls[0] == {call} and {how!r} == "kill-after-rename":
                    os.kill(os.getpid(), signal.SIGKILL)
            io.os.replace = replace
            real_write = os.write
            writes = [0]
            def write(fd, data):
                if len(data) > 200 and {how!r} == "kill-mid-write":  # a results file
                    writes[0] += 1
                    if writes[0] == {call}:
                        real_write(fd, bytes(data)[: len(data) // 2])
                        os.kill(os.getpid(), signal.SIGKILL)
                return real_write(fd, data)
            io.os.write = write
            """
        )
    argv = ["fit", *map(str, paths), "--model", "dielectric", "--out", str(out)]
    argv += ["--files-per-batch", str(PER_BATCH), *extra]
    code = hook + f"import sys\nfrom fresnel_fit.cli import main\nsys.exit(main({argv!r}))\n"
    env = {**os.environ, "FRESNEL_FIT_CACHE_DIR": ""}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)


def _rows(out):
    with out.open(newline="") as handle:
        return list(csv.DictReader(line for line in handle if not line.startswith("#")))


@pytest.fixture(scope="module")
def reference(inputs, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "results.csv"
    run = _run(inputs, out)
    assert run.returncode == 0, run.stderr
    return {row["file"]: float(row["n"]) for row in _rows(out)}


@pytest.mark.parametrize(
    ("how", "whole_groups"),
    [
        ("kill-after-rename", 2),
        ("kill-before-rename", 1),
        ("kill-mid-write", 1),
        ("ctrl-c-before-rename", 1),
    ],
)
def test_interrupted_run_leaves_whole_groups_and_resumes(
    inputs, reference, tmp_path, how, whole_groups
):
    out = tmp_path / "results.csv"
    run = _run(inputs, out, interrupt=(2, how))
    assert run.returncode != 0
    if how.startswith("ctrl-c"):  # one line, no traceback
        assert run.returncode == 130 and "Traceback" not in run.stderr
        assert run.stderr.splitlines()[-1] == (
            f"fresnel-fit fit: interrupted; {out} is whole, as last written (--resume fits "
            "the files it lacks)"
        )
    rows = _rows(out)
    assert len(rows) == whole_groups * PER_BATCH  # the last complete write, never a partial one
    assert all(row["n"] and row["converged"] == "True" for row in rows)
    resumed = _run(inputs, out, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert f"{whole_groups * PER_BATCH} of {FILES} files already fitted" in resumed.stderr
    # only the files not yet in the results were fitted this time
    fitted = [line for line in resumed.stdout.splitlines() if line.startswith("sample_")]
    assert len(fitted) == FILES - whole_groups * PER_BATCH
    assert "warning" not in resumed.stdout  # exact data: exactly determined, not flagged
    final = _rows(out)
    assert sorted(row["file"] for row in final) == sorted(map(str, inputs))
    for row in final:
        assert float(row["n"]) == pytest.approx(reference[row["file"]], rel=1e-12)
    assert not list(tmp_path.glob(".results.csv.*"))  # no temporary left behind


def test_resume_needs_out_and_a_results_file(inputs, tmp_path, capsys):
    from fresnel_fit.cli import main

    assert main(["fit", str(inputs[0]), "--resume"]) == 2
    assert "--resume needs --out" in capsys.readouterr().err
    not_results = tmp_path / "notes.csv"
    not_results.write_text("a,b\n1,2\n")
    assert main(["fit", str(inputs[0]), "--out", str(not_results), "--resume"]) == 2
    assert "not a fresnel-fit results file" in capsys.readouterr().err
    assert not_results.read_text() == "a,b\n1,2\n"
