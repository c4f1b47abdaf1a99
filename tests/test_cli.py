"""The fresnel-fit command."""

import math
import os
import subprocess
import sys

import pytest

import fresnel_fit as ff
from fresnel_fit.cli import main


def test_table_prints_schlick_and_exact_for_library_materials(capsys):
    assert main(["table", "--theta-deg", "0", "85"]) == 0
    out = capsys.readouterr().out
    glass = out.split("gold:")[0]
    c85 = math.cos(math.radians(85))
    n, _ = ff.materials.load("bk7").at(550.0)
    f0 = float(ff.f0_from_ior(n))
    exact, approx = float(ff.dielectric(c85, n)), float(ff.schlick(c85, f0))
    assert f"85.00  {exact:9.6f}  {approx:9.6f}" in glass
    assert f"F0 = {f0:.6f}" in glass
    gold_n, gold_k = ff.materials.load("gold").at(550.0)
    assert f"gold: n = {gold_n:g} + {gold_k:g}i at 550 nm" in out


@pytest.mark.parametrize("bad", ["91", "-1", "nan"])
def test_table_rejects_angles_outside_the_domain(bad, capsys):
    assert main(["table", "--theta-deg", bad]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--theta-deg" in err


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
@pytest.mark.parametrize("option", ["--help", "--version"])
def test_help_and_version_lost_to_a_full_disk_exit_2(option):
    # argparse's own exit had reported success (0, silent) for the text it could not write
    code = "import sys; from fresnel_fit.cli import main; sys.exit(main(sys.argv[1:]))"
    with open("/dev/full", "w") as full:
        done = subprocess.run(
            [sys.executable, "-c", code, option], stdout=full, stderr=subprocess.PIPE,
            text=True, check=False,
        )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert done.stderr == "fresnel-fit: error: cannot write the output (No space left on device)\n"


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_full_disk_under_stdout_is_one_line_and_exit_2():
    # the verbs had ended in a traceback of the interpreter's flush, exit 1
    code = "import sys; from fresnel_fit.cli import main; sys.exit(main(sys.argv[1:]))"
    with open("/dev/full", "w") as full:
        done = subprocess.run(
            [sys.executable, "-c", code, "materials"], stdout=full, stderr=subprocess.PIPE,
            text=True, check=False,
        )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert done.stderr == (
        "fresnel-fit materials: error: cannot write the output (No space left on device)\n"
    )
