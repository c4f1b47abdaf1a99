"""`fresnel-fit schlick-error`: output, JSON keys, files, bad input."""

import json

import pytest

import fresnel_fit as ff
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
