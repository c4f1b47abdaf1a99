"""The fresnel-fit command."""

import math

import pytest

import fresnel_fit as ff
from fresnel_fit.cli import main


def test_table_prints_schlick_and_exact(capsys):
    assert main(["table", "--theta-deg", "0", "85"]) == 0
    out = capsys.readouterr().out
    glass = out.split("gold:")[0]
    c85 = math.cos(math.radians(85))
    exact, approx = float(ff.dielectric(c85, 1.5)), float(ff.schlick(c85, 0.04))
    assert f"85.00  {exact:9.6f}  {approx:9.6f}" in glass
    assert "F0 = 0.040000" in glass and "gold: n = 0.338 + 2.549i" in out


@pytest.mark.parametrize("bad", ["91", "-1", "nan"])
def test_table_rejects_angles_outside_the_domain(bad, capsys):
    assert main(["table", "--theta-deg", bad]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--theta-deg" in err
