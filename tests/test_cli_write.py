"""`fresnel-fit fit --out`: nothing already written is lost.

Two runs on one output (a lock), --resume against a damaged, incomplete or mismatched
results file, outputs that must be refused, inputs that used to raise tracebacks, and write
failures (disk full, read-only file system, no permission) simulated by patching the write.
Every refusal is one line with exit status 2, and leaves the results file byte for byte.
"""

import csv
import errno
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import fresnel_fit as ff
from fresnel_fit import _write
from fresnel_fit.cli import main

SRC = Path(__file__).resolve().parents[1] / "src"
STACKS = Path(__file__).resolve().parents[1] / "data" / "stacks"
THETA = np.arange(0.0, 90.0, 10.0)


def _curve_rows(n, wavelength=None):
    r = np.asarray(ff.dielectric(np.cos(np.radians(THETA)), n))
    prefix = "" if wavelength is None else f"{wavelength},"
    return "".join(f"{prefix}{t},{float(x)!r}\n" for t, x in zip(THETA, r, strict=True))


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Four single-curve files and one with three wavelengths (exact dielectric data)."""
    folder = tmp_path_factory.mktemp("inputs")
    paths = []
    for i in range(4):
        path = folder / f"glass_{i}.csv"
        path.write_text("theta_deg,R\n" + _curve_rows(1.4 + 0.05 * i))
        paths.append(path)
    spectral = folder / "spectral.csv"
    spectral.write_text(
        "wavelength_nm,theta_deg,R\n"
        + "".join(_curve_rows(1.5 + 0.01 * j, w) for j, w in enumerate((450, 550, 650)))
    )
    return [*paths, spectral]


@pytest.fixture(scope="module")
def results(inputs, tmp_path_factory):
    """A results file of every input, fitted once for the module."""
    out = tmp_path_factory.mktemp("results") / "results.csv"
    assert main(["fit", *map(str, inputs), "--model", "dielectric", "--out", str(out)]) == 0
    return out


def _fit(capsys, *args):
    status = main(["fit", *map(str, args)])
    out, err = capsys.readouterr()
    return status, out, err


def _copy(results, tmp_path, edit=None):
    out = tmp_path / "results.csv"
    text = results.read_text()
    out.write_text(edit(text) if edit else text)
    return out


def _one_line(err):
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


# --- resume ---------------------------------------------------------------------------------
def test_resume_of_a_complete_file_fits_nothing_and_changes_nothing(
    capsys, inputs, results, tmp_path
):
    out = _copy(results, tmp_path)
    before = out.read_bytes()
    status, stdout, err = _fit(capsys, *inputs, "--model", "dielectric", "--out", out, "--resume")
    assert status == 0 and "5 of 5 files already fitted" in err
    assert "glass_" not in stdout and out.read_bytes() == before


def test_resume_refits_a_file_with_curves_missing(capsys, inputs, results, tmp_path):
    # 1 of the 3 wavelengths of spectral.csv left in the results
    def drop(text):
        return "".join(
            line
            for line in text.splitlines(keepends=True)
            if not ("spectral.csv," in line and (",550.0," in line or ",650.0," in line))
        )

    out = _copy(results, tmp_path, drop)
    status, stdout, err = _fit(capsys, *inputs, "--model", "dielectric", "--out", out, "--resume")
    assert status == 0, err
    assert "spectral.csv: 1 of its 3 curves are in" in err and "4 of 5 files" in err
    fitted = [line.split()[0] for line in stdout.splitlines()[1:] if ".csv" in line]
    assert fitted == ["spectral.csv"] * 3
    kept = [line for line in out.read_text().splitlines() if "spectral.csv," in line]
    assert sorted(line.split(",")[1] for line in kept) == ["450.0", "550.0", "650.0"]


def test_resume_refits_a_file_changed_since_it_was_fitted(capsys, inputs, tmp_path):
    # Before: the path and the curve count matched, so the old rows were kept ("2 of 2
    # files already fitted") with n = 1.40 for a file that now holds n = 1.6's curve.
    first, second = tmp_path / "a.csv", tmp_path / "b.csv"
    first.write_bytes(inputs[0].read_bytes())
    second.write_bytes(inputs[1].read_bytes())
    out = tmp_path / "r.csv"
    assert _fit(capsys, first, second, "--model", "dielectric", "--out", out)[0] == 0
    assert '"sha256": "' in out.read_text()
    first.write_text("theta_deg,R\n" + _curve_rows(1.6))
    status, _, err = _fit(capsys, first, second, "--model", "dielectric", "--out", out, "--resume")
    assert status == 0, err
    assert f"{first}: changed since {out} was written; fitting it again" in err
    assert "1 of 2 files already fitted" in err
    with open(out, newline="") as f:
        rows = {
            r["file"]: r for r in csv.DictReader(line for line in f if not line.startswith("#"))
        }
    assert float(rows[str(first)]["n"]) == pytest.approx(1.6, rel=1e-9)
    assert float(rows[str(second)]["n"]) == pytest.approx(1.45, rel=1e-9)
    # unchanged now: nothing is fitted again
    status, _, err = _fit(capsys, first, second, "--model", "dielectric", "--out", out, "--resume")
    assert status == 0 and "2 of 2 files already fitted" in err, err


def test_resume_refits_a_file_a_results_file_has_no_digest_of(capsys, inputs, results, tmp_path):
    # a results file of an older version cannot tell a changed input from an unchanged one:
    # its rows had been kept ("5 of 5 files already fitted") whatever the inputs held
    import re

    out = _copy(results, tmp_path, lambda text: re.sub(r', "sha256": "[0-9a-f]+"', "", text))
    assert "sha256" not in out.read_text()
    status, _, err = _fit(capsys, *inputs, "--model", "dielectric", "--out", out, "--resume")
    assert status == 0, err
    assert "records no digest of it (an older version wrote it); fitting it again" in err
    assert "0 of 5 files already fitted" in err
    assert out.read_text().count('"sha256": "') == len(inputs)  # recorded now


def test_resume_names_a_file_relatively_then_absolutely_as_one(
    capsys, inputs, tmp_path, monkeypatch
):
    monkeypatch.chdir(inputs[0].parent)
    out = tmp_path / "results.csv"
    assert _fit(capsys, inputs[0].name, "--model", "dielectric", "--out", out)[0] == 0
    status, stdout, err = _fit(capsys, inputs[0], "--model", "dielectric", "--out", out, "--resume")
    assert status == 0 and "1 of 1 files already fitted" in err and "glass_0" not in stdout


def _cut_last_row(text):
    return text[: text.rstrip("\n").rfind(",")]  # mid-row, no end of line


def _blank_n(text):
    lines = text.splitlines(keepends=True)
    header = next(line for line in lines if line.startswith("file,")).split(",")
    at = header.index("n")
    for i, line in enumerate(lines):
        if "glass_2.csv," in line and not line.startswith("#"):
            cells = line.split(",")
            cells[at] = ""
            lines[i] = ",".join(cells)
    return "".join(lines)


def _garbage_n(text):
    return _blank_n(text).replace(",dielectric,,", ",dielectric,1.5x,")


def _negative_n(text):
    return _blank_n(text).replace(",dielectric,,", ",dielectric,-1.5,")


def _duplicate_row(text):
    row = next(line for line in text.splitlines() if "glass_1.csv," in line)
    return text + row + "\n"


def _without_header(text):
    return "".join(line for line in text.splitlines(keepends=True) if not line.startswith("#"))


DAMAGED = [
    (_cut_last_row, "cut short (no end of line)"),
    (_blank_n, "column n: an empty cell is not a number; delete the line to refit its file"),
    (_garbage_n, "column n: '1.5x' is not a number"),
    (_negative_n, "column n: -1.5 lies outside (0, inf): not a fit's value"),
    (_duplicate_row, "repeats line"),
    (_without_header, "written without the options header"),
]


@pytest.mark.parametrize("edit,message", DAMAGED, ids=[m for _, m in DAMAGED])
def test_resume_refuses_a_damaged_results_file(capsys, inputs, results, tmp_path, edit, message):
    out = _copy(results, tmp_path, edit)
    before = out.read_bytes()
    status, stdout, err = _fit(capsys, *inputs, "--model", "dielectric", "--out", out, "--resume")
    assert status == 2 and stdout == ""
    assert message in _one_line(err) and str(out) in err
    if edit is not _without_header:
        assert ", line " in err
    assert out.read_bytes() == before


@pytest.mark.parametrize(
    "extra,message",
    [
        (["--model", "conductor"], "line 2: made with --model dielectric, this run has --model"),
        (["--model", "dielectric", "--n-i", "1.33"], "made with --n-i (none), this run has"),
        (["--model", "dielectric", "--free-scale"], "made with no --free-scale"),
    ],
)
def test_resume_refuses_other_options(capsys, inputs, results, tmp_path, extra, message):
    out = _copy(results, tmp_path)
    before = out.read_bytes()
    status, _, err = _fit(capsys, *inputs, *extra, "--out", out, "--resume")
    assert status == 2 and message in _one_line(err) and "use a new --out" in err
    assert out.read_bytes() == before


# --- outputs refused --------------------------------------------------------------------------
def test_refused_outputs_write_nothing(capsys, inputs, tmp_path):
    same = tmp_path / "r.png"
    cases = [
        (["--out", same, "--plot", tmp_path / "." / "r.png"], "both name"),
        (["--out", "/dev/null"], "not a regular file"),
        (["--out", tmp_path], "is a folder"),
        (["--out", ""], "empty file name"),
        (["--plot", ""], "empty file name"),
        (["--out", f"{tmp_path / 'new.csv'}/"], "ends in a slash"),  # had written new.csv
        (["--out", inputs[0]], "refusing to write over an input file"),
        (["--plot", inputs[0]], "refusing to write over an input file"),
    ]
    for extra, message in cases:
        status, stdout, err = _fit(capsys, inputs[0], *extra)
        assert status == 2 and stdout == "" and message in _one_line(err)
    assert list(tmp_path.iterdir()) == []
    assert Path("/dev/null").is_char_device()


def test_a_folder_without_write_permission_is_refused_before_fitting(
    capsys, inputs, tmp_path, monkeypatch
):
    # as root every folder is writable: os.access is patched to say what it says to a user
    real = os.access
    monkeypatch.setattr(
        _write.os, "access", lambda p, mode: False if Path(p) == tmp_path else real(p, mode)
    )
    status, _, err = _fit(capsys, inputs[0], "--out", tmp_path / "r.csv")
    assert status == 2 and "no permission to write in folder" in _one_line(err)
    assert list(tmp_path.iterdir()) == []


def test_a_write_protected_results_file_is_refused(capsys, inputs, tmp_path, monkeypatch):
    # the atomic rename of a write would replace it, as a shell's redirect would not
    locked = tmp_path / "r.csv"
    locked.write_text("kept\n")
    real = os.access
    monkeypatch.setattr(
        _write.os, "access", lambda p, mode: False if Path(p) == locked else real(p, mode)
    )
    status, _, err = _fit(capsys, inputs[0], "--out", locked)
    assert status == 2 and "write-protected" in _one_line(err)
    assert locked.read_text() == "kept\n"


def test_a_file_without_write_permission_is_refused_for_root_too(capsys, inputs, tmp_path):
    # root passes os.access; no write bit for anyone is the owner's word all the same
    locked = tmp_path / "r.csv"
    locked.write_text("kept\n")
    locked.chmod(0o444)
    status, _, err = _fit(capsys, inputs[0], "--out", locked)
    assert status == 2 and "write-protected" in _one_line(err)
    assert locked.read_text() == "kept\n"


def test_a_file_that_holds_no_results_is_not_replaced(capsys, inputs, results, tmp_path):
    """A measurement (not among this run's inputs) or any other data named by --out would be
    lost: refused before fitting. An earlier run's results, and an empty file, are replaced."""
    data = tmp_path / "other_sample.csv"
    data.write_text("theta_deg,R\n10,0.04\n")
    status, stdout, err = _fit(capsys, inputs[0], "--out", data)
    assert status == 2 and stdout == "" and "is not a fresnel-fit results file" in _one_line(err)
    assert data.read_text() == "theta_deg,R\n10,0.04\n"
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    for target in (_copy(results, tmp_path), empty):
        status, _, _ = _fit(capsys, inputs[0], "--out", target)
        assert status == 0 and target.read_text().startswith("# fresnel-fit results 1")


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write in any folder")
def test_a_read_only_folder_is_refused(capsys, inputs, tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir(mode=0o555)
    status, _, err = _fit(capsys, inputs[0], "--out", folder / "r.csv")
    assert status == 2 and "no permission" in _one_line(err)


# --- inputs that used to raise tracebacks ---------------------------------------------------
# (CR-only line endings are read: tests/test_read.py)
@pytest.mark.parametrize(
    "content,message",
    [(b"theta_deg,R\n0,0.04\n10," + b"1" * 10_000_000 + b"\n", "line 3")],
    ids=["10 MB cell"],
)
def test_awkward_inputs_are_one_line(capsys, tmp_path, content, message):
    path = tmp_path / "m.csv"
    path.write_bytes(content)
    status, _, err = _fit(capsys, path, "--out", tmp_path / "r.csv")
    assert status == 2 and message in _one_line(err) and str(path) in err
    assert not (tmp_path / "r.csv").exists()


def test_a_non_utf8_file_name_is_refused_before_any_work(capsys, inputs, tmp_path):
    name = tmp_path / os.fsdecode(b"caf\xe9.csv")
    name.write_bytes(inputs[0].read_bytes())
    out = tmp_path / "r.csv"
    status, stdout, err = _fit(capsys, name, "--out", out)
    assert status == 2 and stdout == "" and "file name is not UTF-8" in _one_line(err)
    assert "caf\\xe9.csv" in err and not out.exists()


# --- write failures ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "where,code,message",
    [
        ("write", errno.ENOSPC, "No space left on device); it is unchanged; free some space"),
        ("mkstemp", errno.EROFS, "Read-only file system); it is unchanged"),
        ("mkstemp", errno.EACCES, "Permission denied); it is unchanged"),
    ],
)
def test_a_failed_write_keeps_the_results_there(
    capsys, inputs, results, tmp_path, monkeypatch, where, code, message
):
    # glass_3's row dropped, so that the resumed run has something to write
    out = _copy(
        results,
        tmp_path,
        lambda t: "".join(x for x in t.splitlines(keepends=True) if "glass_3.csv," not in x),
    )
    before = out.read_bytes()

    def fail(*args, **kwargs):
        raise OSError(code, os.strerror(code))

    real_write = os.write
    if where == "write":  # the results file's bytes, not the lock's process id

        def fail_big(fd, data):
            return fail() if len(data) > 200 else real_write(fd, data)

        monkeypatch.setattr(_write.os, "write", fail_big)
    else:
        monkeypatch.setattr(_write.tempfile, "mkstemp", fail)
    status, _, err = _fit(capsys, *inputs, "--model", "dielectric", "--out", out, "--resume")
    last = err.splitlines()[-1]  # after the resume's notes
    assert status == 2 and "Traceback" not in err and message in last and str(out) in last
    assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.csv"]  # no temporary, lock


def test_a_failed_first_write_leaves_nothing(capsys, inputs, tmp_path, monkeypatch):
    def fail(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(_write.tempfile, "mkstemp", fail)
    status, _, err = _fit(capsys, inputs[0], "--out", tmp_path / "r.csv")
    assert status == 2 and "it was not written" in _one_line(err)
    assert list(tmp_path.iterdir()) == []


def test_a_plot_that_cannot_be_written_says_the_results_were(capsys, inputs, tmp_path, monkeypatch):
    """--out is written before --plot: a plot that then fails must not read as if nothing
    had been written (it had said 'nothing was written' beside a new results file)."""
    out, png = tmp_path / "r.csv", tmp_path / "r.png"
    real = _write.atomic_write_bytes

    def fail_png(path, data):
        if str(path).endswith(".png"):
            raise _write._cannot(Path(path), OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)))
        return real(path, data)

    monkeypatch.setattr(_write, "atomic_write_bytes", fail_png)
    status, _, err = _fit(capsys, inputs[0], "--model", "dielectric", "--out", out, "--plot", png)
    line = _one_line(err)
    assert status == 2 and f"{png}: cannot write" in line
    assert f"the results were written to {out}" in line and out.exists()


def test_outputs_get_the_usual_permissions(capsys, inputs, tmp_path):
    old = os.umask(0o022)
    try:
        out, png = tmp_path / "r.csv", tmp_path / "r.png"
        assert _fit(capsys, inputs[0], "--model", "dielectric", "--out", out, "--plot", png)[0] == 0
    finally:
        os.umask(old)
    assert (out.stat().st_mode & 0o777) == 0o644 and (png.stat().st_mode & 0o777) == 0o644


# --- two runs on one output -------------------------------------------------------------------
def _cli(args, cache):
    env = {**os.environ, "PYTHONPATH": str(SRC), "FRESNEL_FIT_CACHE_DIR": str(cache)}
    code = f"import sys\nfrom fresnel_fit.cli import main\nsys.exit(main({args!r}))\n"
    return subprocess.Popen(
        [sys.executable, "-c", code],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def test_a_second_run_on_a_locked_output_refuses_or_waits(inputs, results, tmp_path):
    out = _copy(results, tmp_path)
    before = out.read_bytes()
    args = ["fit", str(inputs[0]), "--model", "dielectric", "--out", str(out)]
    holder = textwrap.dedent(
        f"""
        import sys, time
        from fresnel_fit._write import output_lock
        with output_lock({str(out)!r}):
            print("locked", flush=True)
            sys.stdin.readline()
        """
    )
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    first = subprocess.Popen(
        [sys.executable, "-c", holder],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert first.stdout.readline() == "locked\n"
        second = _cli(args, tmp_path / "cache").communicate(timeout=120)
        assert "another fresnel-fit run (process " in _one_line(second[1])
        assert "--wait" in second[1] and out.read_bytes() == before
        waiting = _cli([*args, "--wait", "--resume"], tmp_path / "cache")
        time.sleep(1.0)
        assert waiting.poll() is None  # blocked on the lock
        first.stdin.write("\n")
        first.stdin.flush()
        assert first.wait(timeout=30) == 0
        _, err = waiting.communicate(timeout=240)
        assert waiting.returncode == 0 and "1 of 1 files already fitted" in err, err
    finally:
        first.kill()
    assert out.read_bytes() == before
    assert not list(tmp_path.glob(".results.csv.*"))


def test_two_runs_with_disjoint_inputs_keep_every_row(inputs, tmp_path):
    out = tmp_path / "results.csv"
    runs = [
        _cli(
            [
                "fit",
                *map(str, part),
                "--model",
                "dielectric",
                "--out",
                str(out),
                "--resume",
                "--wait",
                "--files-per-batch",
                "1",
            ],
            tmp_path / "cache",
        )
        for part in (inputs[:2], inputs[2:])
    ]
    for run in runs:
        _, err = run.communicate(timeout=300)
        assert run.returncode == 0, err
    rows = [line for line in out.read_text().splitlines() if not line.startswith(("#", "file,"))]
    assert sorted(Path(r.split(",")[0]).name for r in rows) == sorted(
        [p.name for p in inputs[:4]] + ["spectral.csv"] * 3
    )


def test_a_results_file_reached_through_a_link_is_the_one_written(capsys, inputs, tmp_path):
    """--out through a symbolic link replaces the file it points to, locked beside that
    file: the link had been replaced by a file of its own, the shared file left behind."""
    shared = tmp_path / "shared"
    shared.mkdir()
    real, link = shared / "results.csv", tmp_path / "link.csv"
    assert _fit(capsys, inputs[0], "--model", "dielectric", "--out", real)[0] == 0
    link.symlink_to(real)
    status = _fit(capsys, *inputs[:2], "--model", "dielectric", "--out", link, "--resume")[0]
    assert status == 0 and link.is_symlink() and link.resolve() == real
    assert str(inputs[1]) in real.read_text()
    assert sorted(p.name for p in shared.iterdir()) == ["results.csv"]  # no temporary, lock
    assert _write.lock_path(link) == _write.lock_path(real)


def test_an_interrupted_run_says_so_in_one_line(capsys, inputs, tmp_path, monkeypatch):
    """Ctrl-C during the second group: one line (it had been a traceback), exit 130, and
    the results file holds the first group whole."""
    from fresnel_fit import _cli_fit

    real, calls = _cli_fit.fit_measurements, []

    def interrupted(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(_cli_fit, "fit_measurements", interrupted)
    out = tmp_path / "r.csv"
    args = (*inputs[:2], "--model", "dielectric", "--out", out, "--files-per-batch", "1")
    status, _, err = _fit(capsys, *args)
    assert status == 130 and "Traceback" not in err
    assert (
        _one_line(err)
        .rstrip()
        .endswith(
            f"interrupted; {out} is whole, as last written (--resume fits the files it lacks)"
        )
    )
    assert str(inputs[0]) in out.read_text() and str(inputs[1]) not in out.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv"]


def test_a_ctrl_c_swallowed_inside_a_callback_still_stops_the_run(
    capsys, inputs, tmp_path, monkeypatch
):
    """SIGINT during the first group lands in a garbage-collector callback of JAX's, which
    swallows the KeyboardInterrupt ("Exception ignored in ..."): the run had fitted every file
    and exited 0. The handler remembers it, and the run stops before the next group."""
    import signal

    from fresnel_fit import _cli_fit

    real, calls = _cli_fit.fit_measurements, []

    def swallowed(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            try:  # the handler of the SIGINT, as it runs inside a callback ...
                signal.getsignal(signal.SIGINT)(signal.SIGINT, None)
            except KeyboardInterrupt:
                pass  # ... that swallows what it raised
        return real(*args, **kwargs)

    monkeypatch.setattr(_cli_fit, "fit_measurements", swallowed)
    out = tmp_path / "r.csv"
    args = (*inputs[:2], "--model", "dielectric", "--out", out, "--files-per-batch", "1")
    before = signal.getsignal(signal.SIGINT)
    status, _, err = _fit(capsys, *args)
    assert status == 130 and "interrupted" in _one_line(err), err
    assert len(calls) == 1
    assert str(inputs[0]) in out.read_text() and str(inputs[1]) not in out.read_text()
    assert signal.getsignal(signal.SIGINT) is before  # restored


@pytest.mark.parametrize(
    "command",
    [
        ["export", "--material", "gold", "--format", "mitsuba", "--out"],
        ["export", "--material", "gold", "--format", "mtlx", "--out"],
        ["export", "--material", "gold", "--format", "openpbr", "--out"],
        ["stack", str(STACKS / "ar_coating.toml"), "--wavelength-nm", "550", "--out"],
        ["stack", str(STACKS / "ar_coating.toml"), "--wavelength-nm", "550", "--plot"],
        ["schlick-error", "--atlas"],
    ],
    ids=["mitsuba", "mtlx", "openpbr", "stack table", "stack plot", "atlas"],
)
def test_every_output_refuses_a_file_of_another_kind_and_replaces_its_own(
    capsys, tmp_path, command
):
    """A measurement named by an export's, a stack table's or a figure's output would be
    lost: refused, and kept. The output's own earlier file (and an empty one) is replaced."""
    data = tmp_path / "measurement.csv"
    data.write_text("theta_deg,R\n10,0.04\n")
    status = main([*command, str(data)])
    err = capsys.readouterr().err
    assert status == 2 and "Traceback" not in err and "exists and is not" in err.splitlines()[-1]
    assert data.read_text() == "theta_deg,R\n10,0.04\n"
    own = tmp_path / "own"
    assert main([*command, str(own)]) == 0 and own.stat().st_size > 0
    assert main([*command, str(own)]) == 0  # an earlier run's file is replaced
    capsys.readouterr()


def test_mitsuba_rgb_is_srgb_only(capsys):
    status = main(
        ["export", "--material", "gold", "--format", "mitsuba", "--rgb", "--colourspace", "ACEScg"]
    )
    err = capsys.readouterr().err
    assert status == 2 and "read every RGB value as linear sRGB" in _one_line(err)
