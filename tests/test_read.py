"""Reading instrument-shaped measurement files: each shape is read as meant, or refused with
one line naming the file, the column and the fix. None is accepted and misread."""

import codecs
import json
import math
import re

import numpy as np
import pytest

import fresnel_fit as ff
from fresnel_fit._read_ellipsometry import is_ellipsometry
from fresnel_fit.cli import main

THETA = [0.0, 20.0, 40.0, 60.0, 80.0]
R = [0.04, 0.045, 0.062, 0.121, 0.388]
SIGMA = [0.002, 0.002, 0.003, 0.003, 0.004]


def _rows(*columns, delimiter=",", decimal=".", fmt="{:g}"):
    lines = []
    for values in zip(*columns, strict=True):
        values = [float(v) if isinstance(v, np.floating) else v for v in values]
        lines.append(delimiter.join(fmt.format(v).replace(".", decimal) for v in values))
    return "\n".join(lines) + "\n"


def _write(path, text):
    path.write_text(text)
    return path


PLAIN = "theta_deg,R,sigma\n" + _rows(THETA, R, SIGMA)
PERCENT = [100 * r for r in R]
RADIANS = [math.radians(t) for t in THETA]
GREEK = "theta_deg\tR\n" + _rows(THETA, R, delimiter="\t")


def _one(theta=THETA, r=R, sigma=None, wavelength=None):
    return {"theta": theta, "R": r, "sigma": sigma, "wavelength": wavelength}


# (name, content, options, expected polarization, expected curves)
READ = [
    ("comma", PLAIN, {}, "unpolarized", [_one(sigma=SIGMA)]),
    ("tab", "theta_deg\tR\tsigma\n" + _rows(THETA, R, SIGMA, delimiter="\t"), {}, None, None),
    (
        "semicolon decimal comma",
        "theta_deg;R;sigma\n" + _rows(THETA, R, SIGMA, delimiter=";", decimal=","),
        {},
        None,
        None,
    ),
    (
        "tab decimal comma",
        "theta_deg\tR\tsigma\n" + _rows(THETA, R, SIGMA, delimiter="\t", decimal=","),
        {},
        None,
        None,
    ),
    (
        "semicolon decimal point",
        "theta_deg;R;sigma\n" + _rows(THETA, R, SIGMA, delimiter=";"),
        {},
        None,
        None,
    ),
    (
        "whitespace aligned",
        "theta_deg   R        sigma\n" + _rows(THETA, R, SIGMA, delimiter="   "),
        {},
        None,
        None,
    ),
    (
        "comma with spaces",
        "theta_deg, R, sigma\n" + _rows(THETA, R, SIGMA, delimiter=", "),
        {},
        None,
        None,
    ),
    (
        "delimiter given",
        "theta_deg;R;sigma\n" + _rows(THETA, R, SIGMA, delimiter=";", decimal=","),
        {"delimiter": "semicolon", "decimal": ","},
        None,
        None,
    ),
    (
        "whitespace decimal comma given",
        "theta_deg R sigma\n" + _rows(THETA, R, SIGMA, delimiter=" ", decimal=","),
        {"delimiter": "whitespace", "decimal": ","},
        None,
        None,
    ),
    (
        "quoted header, trailing delimiter",
        '"theta_deg";"R";"sigma";\n'
        + _rows(THETA, R, SIGMA, delimiter=";", decimal=",").replace("\n", ";\n"),
        {},
        None,
        None,
    ),
    ("CR-only line endings", PLAIN.replace("\n", "\r"), {}, None, None),
    ("CRLF line endings", PLAIN.replace("\n", "\r\n"), {}, None, None),
    ("UTF-8 with BOM", codecs.BOM_UTF8 + PLAIN.encode(), {}, None, None),
    (
        "UTF-16 LE with BOM (Excel Unicode text)",
        codecs.BOM_UTF16_LE
        + (
            "theta_deg\tR\tsigma\r\n" + _rows(THETA, R, SIGMA, delimiter="\t").replace("\n", "\r\n")
        ).encode("utf-16-le"),
        {},
        None,
        None,
    ),
    ("UTF-16 BE with BOM", codecs.BOM_UTF16_BE + PLAIN.encode("utf-16-be"), {}, None, None),
    (
        "Latin-1 given",
        ("# Probe: Goniometer, 20 °C\ntheta (°),R,sigma\n" + _rows(THETA, R, SIGMA)).encode(
            "latin-1"
        ),
        {"encoding": "latin-1"},
        None,
        None,
    ),
    ("theta", "theta,R\n" + _rows(THETA, R), {}, "unpolarized", [_one()]),
    ("angle", "Angle,Reflectance\n" + _rows(THETA, R), {}, None, [_one()]),
    ("AOI", "AOI,R\n" + _rows(THETA, R), {}, None, [_one()]),
    ("theta (deg)", "Theta (deg),R\n" + _rows(THETA, R), {}, None, [_one()]),
    ("angle_deg, brackets", "angle_deg,R [a.u.]\n" + _rows(THETA, R), {}, None, [_one()]),
    ("quantity/unit", "theta/deg,R/%\n" + _rows(THETA, PERCENT), {}, None, [_one()]),
    ("theta_rad", "theta_rad,R\n" + _rows(RADIANS, R, fmt="{!r}"), {}, None, [_one()]),
    (
        "radians given",
        "theta_deg,R\n" + _rows(RADIANS, R, fmt="{!r}"),
        {"radians": True},
        None,
        [_one()],
    ),
    ("R (%)", "theta_deg,R (%)\n" + _rows(THETA, PERCENT), {}, None, [_one()]),
    (
        "R_percent with sigma in percent",
        "theta_deg,R_percent,sigma\n" + _rows(THETA, PERCENT, [100 * s for s in SIGMA]),
        {},
        None,
        [_one(sigma=SIGMA)],
    ),
    (
        "percent given",
        "theta_deg,R,uncertainty\n" + _rows(THETA, PERCENT, [100 * s for s in SIGMA]),
        {"percent": True},
        None,
        [_one(sigma=SIGMA)],
    ),
    (
        "R (%) with sigma as a fraction",
        "theta_deg,R (%),error (a.u.)\n" + _rows(THETA, PERCENT, SIGMA),
        {},
        None,
        [_one(sigma=SIGMA)],
    ),
    (
        "units row",
        "theta,R,sigma\ndeg,%,%\n" + _rows(THETA, PERCENT, [100 * s for s in SIGMA]),
        {},
        None,
        [_one(sigma=SIGMA)],
    ),
    (
        "units row in radians",
        "angle;R\n[rad];[-]\n" + _rows(RADIANS, R, delimiter=";", fmt="{!r}"),
        {},
        None,
        [_one()],
    ),
    (
        "instrument metadata before the header",
        "Instrument: Cary 7000 UMA\nDate: 2024-05-01 12:30\nSample: gold film, 50 nm\n\n" + PLAIN,
        {},
        None,
        [_one(sigma=SIGMA)],
    ),
    (
        "skip rows past numeric metadata",
        "Cary 7000\n2024 05 01\n1.5 2.0\n" + PLAIN,
        {"skip_rows": 3},
        None,
        [_one(sigma=SIGMA)],
    ),
    (
        "columns mapped",
        "Winkel;Refl\n" + _rows(THETA, R, delimiter=";", decimal=","),
        {"columns": {"theta_deg": "Winkel", "R": "Refl"}},
        None,
        [_one()],
    ),
    (
        "columns mapped with units",
        "phi,Refl\n" + _rows(RADIANS, PERCENT, fmt="{!r}"),
        {"columns": {"theta_rad": "PHI", "R_percent": "refl"}},
        None,
        [_one()],
    ),
    (
        "extra columns ignored",
        "theta_deg,R,Temp_°C,comment\n"
        + _rows(THETA, R, [21, 21, 22, 22, 22], ["ok_1", "ok", "ä", "", "x"], fmt="{}"),
        {},
        None,
        [_one()],
    ),
    ("R_s only", "theta_deg,R_s,sigma_s\n" + _rows(THETA, R, SIGMA), {}, "s", [_one(sigma=SIGMA)]),
    (
        "Rs only with sigma",
        "theta_deg,Rs,sigma\n" + _rows(THETA, R, SIGMA),
        {},
        "s",
        [_one(sigma=SIGMA)],
    ),
    ("Rp only", "theta_deg,Rp\n" + _rows(THETA, R), {}, "p", [_one()]),
    ("R read as s", "theta_deg,R\n" + _rows(THETA, R), {"polarization": "s"}, "s", [_one()]),
    ("R read as p", "theta_deg,R\n" + _rows(THETA, R), {"polarization": "p"}, "p", [_one()]),
    (
        "R_s and R_p",
        "theta_deg,R_s,R_p,sigma_s,sigma_p\n" + _rows(THETA, R, [r / 2 for r in R], SIGMA, SIGMA),
        {},
        "sp",
        [
            {
                "theta": THETA,
                "R": [R, [r / 2 for r in R]],
                "sigma": [SIGMA, SIGMA],
                "wavelength": None,
            }
        ],
    ),
    (
        "R_p of R_s and R_p",
        "theta_deg,R_s,R_p\n" + _rows(THETA, [r / 2 for r in R], R),
        {"polarization": "p"},
        "p",
        [_one()],
    ),
    (
        "wavelength_nm",
        "wavelength_nm,theta_deg,R\n"
        + _rows([450] * 5 + [550] * 5, THETA * 2, R + [r / 2 for r in R]),
        {},
        None,
        [_one(wavelength=450.0), _one(r=[r / 2 for r in R], wavelength=550.0)],
    ),
    (
        "wavelength (nm)",
        "wavelength (nm),theta_deg,R\n"
        + _rows([450] * 5 + [550] * 5, THETA * 2, R + [r / 2 for r in R]),
        {},
        None,
        [_one(wavelength=450.0), _one(r=[r / 2 for r in R], wavelength=550.0)],
    ),
    (
        "lambda_nm",
        "lambda_nm,theta_deg,R\n" + _rows([633] * 5, THETA, R),
        {},
        None,
        [_one(wavelength=633.0)],
    ),
    (
        "wavelength_um",
        "wavelength_um,theta_deg,R\n"
        + _rows([0.45] * 5 + [0.55] * 5, THETA * 2, R + [r / 2 for r in R]),
        {},
        None,
        [_one(wavelength=450.0), _one(r=[r / 2 for r in R], wavelength=550.0)],
    ),
    (
        "wavelength (µm)",
        "wavelength (µm),theta_deg,R\n" + _rows([0.633] * 5, THETA, R),
        {},
        None,
        [_one(wavelength=633.0)],
    ),
    (
        "wide R_450",
        "theta_deg,R_450,R_550\n" + _rows(THETA, R, [r / 2 for r in R]),
        {},
        "unpolarized",
        [_one(wavelength=450.0), _one(r=[r / 2 for r in R], wavelength=550.0)],
    ),
    (
        "wide numeric headers",
        "theta_deg;450;550 nm;650nm\n"
        + _rows(THETA, R, R, [r / 2 for r in R], delimiter=";", decimal=","),
        {},
        None,
        [
            _one(wavelength=450.0),
            _one(wavelength=550.0),
            _one(r=[r / 2 for r in R], wavelength=650.0),
        ],
    ),
    (
        "wide with sigma",
        "theta_deg,R_450,R_550,sigma_450,sigma_550\n" + _rows(THETA, R, R, SIGMA, SIGMA),
        {},
        None,
        [_one(sigma=SIGMA, wavelength=450.0), _one(sigma=SIGMA, wavelength=550.0)],
    ),
    (
        "wide in percent",
        "theta_deg,R_450 (%),R_550 (%)\n" + _rows(THETA, PERCENT, PERCENT),
        {},
        None,
        [_one(wavelength=450.0), _one(wavelength=550.0)],
    ),
    (
        "wide read as s",
        "theta_deg,R_450\n" + _rows(THETA, R),
        {"polarization": "s"},
        "s",
        [_one(wavelength=450.0)],
    ),
    (
        "n_i comment in metadata",
        "# n_i=1.333\nMeasured under water\n" + PLAIN,
        {},
        None,
        [_one(sigma=SIGMA)],
    ),
]


@pytest.mark.parametrize(
    ("name", "content", "options", "polarization", "curves"), READ, ids=[r[0] for r in READ]
)
def test_each_shape_is_read_as_meant(tmp_path, name, content, options, polarization, curves):
    path = tmp_path / "m.txt"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    data = ff.read_measurements(path, **options)
    assert data.polarization == (polarization or "unpolarized")
    expected = curves or [_one(sigma=SIGMA)]
    assert len(data.curves) == len(expected)
    for curve, want in zip(data.curves, expected, strict=True):
        np.testing.assert_allclose(curve.theta_deg, want["theta"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(curve.R, want["R"], rtol=1e-14, atol=0)
        if want["sigma"] is None:
            assert curve.sigma is None
        else:
            np.testing.assert_allclose(curve.sigma, want["sigma"], rtol=1e-14, atol=0)
        assert curve.wavelength_nm == want["wavelength"]
    assert data.warnings == ()


ANGLES = [20.0, 40.0, 60.0]
#: R at (450, 550 nm) x ANGLES, and its sigma
BY_ANGLE = [[0.05, 0.055, 0.09], [0.048, 0.053, 0.088]]
BY_ANGLE_SIGMA = [[0.001, 0.002, 0.003], [0.004, 0.005, 0.006]]


@pytest.mark.parametrize(
    "header",
    [
        "wavelength_nm,R_20deg,R_40deg,R_60deg",
        "Wavelength (nm),20,40,60",
        "wavelength_nm;20°;40 deg;R_60_deg",
        "lambda_nm\tR 20deg\tR 40deg\tR 60deg",
    ],
)
def test_one_column_per_angle_is_a_curve_per_wavelength(tmp_path, header):
    """Spectra measured at a few angles, a column each: the long file's curves."""
    delimiter = next((d for d in ";\t" if d in header), ",")
    rows = [
        delimiter.join([w, *(f"{r:g}" for r in row)])
        for w, row in zip(["450", "550"], BY_ANGLE, strict=True)
    ]
    data = ff.read_measurements(_write(tmp_path / "a.csv", header + "\n" + "\n".join(rows)))
    long = "wavelength_nm,theta_deg,R\n" + "".join(
        f"{w},{t:g},{r:g}\n" for w, row in zip([450, 550], BY_ANGLE, strict=True)
        for t, r in zip(ANGLES, row, strict=True)
    )  # fmt: skip
    expected = ff.read_measurements(_write(tmp_path / "long.csv", long))
    assert len(data.curves) == 2
    for got, want in zip(data.curves, expected.curves, strict=True):
        assert got.wavelength_nm == want.wavelength_nm
        np.testing.assert_array_equal(got.theta_deg, want.theta_deg)
        np.testing.assert_array_equal(got.R, want.R)
        assert got.sigma is None
        assert list(got.lines) == [2 + [450.0, 550.0].index(got.wavelength_nm)] * 3


def test_one_column_per_angle_with_sigmas_percent_and_empty_cells(tmp_path):
    header = "wavelength_nm,R_20deg (%),R_40deg (%),R_60deg (%),sigma_20deg,sigma_40deg,sigma_60deg"
    rows = [
        ",".join([w, *(f"{100 * r:g}" for r in row), *(f"{100 * e:g}" for e in err)])
        for w, row, err in zip(["450", "550"], BY_ANGLE, BY_ANGLE_SIGMA, strict=True)
    ]
    rows[1] = rows[1].replace(",5.3,", ",,").replace(",0.5,", ",,")  # 40 degrees not measured
    data = ff.read_measurements(_write(tmp_path / "a.csv", header + "\n" + "\n".join(rows)))
    first, second = data.curves
    np.testing.assert_allclose(first.R, BY_ANGLE[0], rtol=1e-14)
    np.testing.assert_allclose(first.sigma, BY_ANGLE_SIGMA[0], rtol=1e-14)
    np.testing.assert_array_equal(second.theta_deg, [20.0, 60.0])
    np.testing.assert_allclose(second.sigma, [0.004, 0.006], rtol=1e-14)


def test_one_column_per_angle_in_radians_and_other_spellings(tmp_path):
    radians = [math.radians(t) for t in ANGLES]
    rows = "\n450," + ",".join(f"{r:g}" for r in BY_ANGLE[0])
    header = "wavelength_nm," + ",".join(f"{a:.6f}" for a in radians)
    (curve,) = ff.read_measurements(_write(tmp_path / "r.csv", header + rows), radians=True).curves
    np.testing.assert_allclose(curve.theta_deg, ANGLES, atol=1e-4)
    header = "wavelength_nm,R_0.349066rad,R_40degrees,60º"
    (curve,) = ff.read_measurements(_write(tmp_path / "s.csv", header + rows)).curves
    np.testing.assert_allclose(curve.theta_deg, ANGLES, atol=1e-4)


def test_one_angle_column_and_named_radians_are_read_whole(tmp_path):
    rows = "\n500,0.05\n600,0.051\n700,0.052\n"
    for header in ("wavelength_nm,R_45", "wavelength_nm\tR_45 (%)"):
        text = header + rows.replace(",", "\t" if "\t" in header else ",")
        data = ff.read_measurements(_write(tmp_path / "one.csv", text), percent=False)
        assert [c.wavelength_nm for c in data.curves] == [500.0, 600.0, 700.0], text
    # names in radians are radians with or without --radians (a bare number is what it says)
    text = "wavelength_nm,R_0.35rad,R_0.7rad\n500,0.05,0.06\n"
    for radians in (False, True):
        (curve,) = ff.read_measurements(_write(tmp_path / "r.csv", text), radians=radians).curves
        np.testing.assert_allclose(curve.theta_deg, np.degrees([0.35, 0.7]), rtol=1e-12)


def test_psi_delta_rows_ending_in_a_delimiter_are_read(tmp_path):
    text = "theta_deg,wavelength_nm,psi_deg,delta_deg,\n70,500,20,100,\n65,500,21,110,\n"
    (curve,) = ff.read_ellipsometry(_write(tmp_path / "e.csv", text)).curves
    np.testing.assert_array_equal(curve.psi_deg, [20.0, 21.0])


def test_a_metadata_line_of_a_wavelength_before_the_header_stays_metadata(tmp_path):
    for metadata in ("Wavelength,633", "Wavelength (nm),632.8\nAngle step,5"):
        data = ff.read_measurements(_write(tmp_path / "m.csv", metadata + "\n" + PLAIN))
        assert len(data.curves) == 1 and "before the header" in data.notes[0]


@pytest.mark.parametrize(
    "metadata",
    ["Angle,45", "AOI (deg);45", "Theta (deg),45\nWavelength (nm),633", "AOI,45\n\n# goniometer"],
)
def test_a_metadata_line_named_like_a_header_is_metadata_when_the_header_follows(
    tmp_path, metadata
):
    """``Angle,45`` reads as a header (an angle, and R at 45 nm): where it cannot read the
    file and the header stands below it, past lines of text only, it was metadata."""
    plain = ff.read_measurements(_write(tmp_path / "p.csv", PLAIN))
    data = ff.read_measurements(_write(tmp_path / "m.csv", metadata + "\n" + PLAIN))
    np.testing.assert_array_equal(data.curves[0].R, plain.curves[0].R)
    header = metadata.count("\n") + 2
    assert f"before the header on line {header} skipped" in data.notes[0]


def test_a_second_header_after_data_rows_is_no_header(tmp_path):
    text = "Angle,45\n10,0.04\ntheta_deg,R\n10,0.04\n20,0.05\n"
    with pytest.raises(ff.MeasurementError, match="line 3, column Angle"):
        ff.read_measurements(_write(tmp_path / "m.csv", text))


@pytest.mark.parametrize(
    ("header", "words"),
    [
        ("wavelength_nm,R_20deg,R_95deg", "column R_95deg: angle 95 is outside [0, 90]"),
        ("theta_deg,R_20deg,R_40deg", "column 'theta_deg' beside columns of one angle each"),
        ("R_20deg,R_40deg,R_60deg", "columns of one angle each need a wavelength column"),
        ("wavelength_nm,R_20deg,R_40deg,sigma_20deg", "a sigma column for every angle, or none"),
        ("wavelength_nm,R_20deg,20", "both give R at 20 degrees"),
        ("wavelength_nm,20,40,R_450nm", "column 'R_450nm' beside columns of one angle each"),
        ("wavelength_nm,0.35,0.7,1.05", "columns 0.35...1.05: every angle lies within [0, 1.05]"),
        ("wavelength_nm,20,20.0", "both give R at 20; name one"),
    ],
)
def test_one_column_per_angle_refusals(tmp_path, header, words):
    cells = len(header.split(","))
    path = _write(tmp_path / "a.csv", header + "\n" + ",".join(["450"] + ["0.05"] * (cells - 1)))
    with pytest.raises(ff.MeasurementError) as info:
        ff.read_measurements(path)
    assert "\n" not in str(info.value) and words in str(info.value), str(info.value)


def test_notes_name_what_was_skipped_or_ignored(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("Instrument: X\nOperator: Y\ntheta_deg,R,Temp\n" + _rows(THETA, R, THETA))
    data = ff.read_measurements(path)
    assert len(data.notes) == 2
    assert str(path) in data.notes[0] and "lines 1-2 before the header on line 3" in data.notes[0]
    assert "'Temp' ignored" in data.notes[1] and "--strict" in data.notes[1]
    path.write_text("theta_deg,R_s,R_p\n" + _rows(THETA, R, R))
    assert "'R_p' not read" in ff.read_measurements(path, polarization="s").notes[0]


def test_metadata_after_the_data_is_skipped_but_never_data(tmp_path):
    """A Cary's CSV export ends with its metadata after a blank line: read as the table
    alone, with a note; a data row after that text is refused, not dropped."""
    table = "theta_deg,R\n" + _rows(THETA, R)
    plain = ff.read_measurements(_write(tmp_path / "plain.csv", table))
    trailer = "\nCollection Time: 12/24/2026 10:00:00 AM\nStart (nm),800.0000\nStop (nm),300\n"
    path = _write(tmp_path / "cary.csv", table + trailer)
    data = ff.read_measurements(path)
    np.testing.assert_array_equal(data.curves[0].R, plain.curves[0].R)
    first = len(THETA) + 3  # the header, the rows, the blank line
    assert any(f"lines {first}-{first + 2} after the data skipped" in n for n in data.notes)
    _write(path, table + trailer + "85,0.5\n")
    with pytest.raises(
        ff.MeasurementError,
        match=f"line {first + 3}: a data row after line {first}, which follows a blank",
    ):
        ff.read_measurements(path)
    # text without a blank line before it is a bad row, as before
    _write(path, table + "Collection Time: 12/24/2026\n")
    with pytest.raises(ff.MeasurementError, match="expected 2 cells"):
        ff.read_measurements(path)
    # a text column the reader ignores is no metadata: groups parted by blank lines stay
    groups = "sample,wavelength_nm,theta_deg,R\n" + "\n".join(
        f"BK7-01,{w},20,0.04\nBK7-01,{w},40,0.05\n" for w in (450, 550, 650)
    )
    assert len(ff.read_measurements(_write(path, groups)).curves) == 3
    # a data row after the text is refused whatever its cells: a spreadsheet's trailing
    # delimiter, a ragged row
    for row in ("85,0.5,\n", "85,0.5,,1\n"):
        with pytest.raises(ff.MeasurementError, match="a data row after line"):
            ff.read_measurements(_write(path, table + trailer + row))
    # a bad row after a blank line is refused by the row's checks, never taken for metadata
    for row in ("85,0.5x\n", "85\n", "85,-\n", "85 deg,0.5\n"):
        with pytest.raises(ff.MeasurementError, match=f"line {first}"):
            ff.read_measurements(_write(path, table + "\n" + row))
    # psi/Delta files alike
    psi = "theta_deg,wavelength_nm,psi_deg,delta_deg\n70,500,20,100\n65,500,21,110\n"
    data = ff.read_ellipsometry(_write(tmp_path / "e.csv", psi + trailer))
    assert len(data.curves[0].theta_deg) == 2 and "lines 5-7 after the data" in data.notes[0]
    with pytest.raises(ff.MeasurementError, match="line 8: a data row after line 5"):
        ff.read_ellipsometry(_write(tmp_path / "e.csv", psi + trailer + "60,500,22,120\n"))


def test_summary_rows_of_a_spreadsheet_are_skipped_and_named(tmp_path):
    """Rows that an ignored column labels Mean or Std hold no measurement: skipped, with a
    note naming each, wherever they stand; a row whose label only mentions one is data."""
    rows = "".join(f"BK7,{t:g},{r:g}\n" for t, r in zip(THETA, R, strict=True))
    text = "sample,theta_deg,R\n" + rows + "Mean,40,0.131\n" + rows + "\n Std. Dev. ,20,0.1\n"
    data = ff.read_measurements(_write(tmp_path / "s.csv", text))
    np.testing.assert_array_equal(data.curves[0].R, R + R)
    [note] = [n for n in data.notes if "summary rows" in n]
    first = len(THETA) + 2
    assert f"line {first}: 'Mean' in column 'sample'" in note
    assert f"line {2 * first}: 'Std. Dev.' in column 'sample'" in note
    data = ff.read_measurements(_write(tmp_path / "s.csv", text.replace("Mean", "mean of 3")))
    assert len(data.curves[0].R) == 2 * len(THETA) + 1


@pytest.mark.parametrize(
    "label", ["mean value", "Std. deviation", "STDEV.S", "Mittelwert", "Stabw", "Écart-type"]
)
def test_summary_rows_in_other_words_are_skipped(tmp_path, label):
    rows = "".join(f"BK7,{t:g},{r:g}\n" for t, r in zip(THETA, R, strict=True))
    data = ff.read_measurements(
        _write(tmp_path / "s.csv", f"sample,theta_deg,R\n{rows}{label},40,0.13\n")
    )
    np.testing.assert_array_equal(data.curves[0].R, R)
    assert any(f"{label!r} in column 'sample'" in n for n in data.notes)


def test_a_text_column_naming_two_samples_is_a_warning(tmp_path):
    """Rows of two samples in one file are read as one sample's: said, not left silent; one
    sample's name on every row, or a comment on a row or two, is no warning."""
    rows = {s: "".join(f"{s},{t:g},{r:g}\n" for t, r in zip(THETA, R, strict=True)) for s in "AB"}
    data = ff.read_measurements(
        _write(tmp_path / "s.csv", "sample,theta_deg,R\n" + rows["A"] + rows["B"])
    )
    [warning] = data.warnings
    assert "column 'sample' labels groups of rows ('A', 'B')" in warning and "own file" in warning
    notes = ["scratched", "dusty", "", "", ""]
    text = "sample,theta_deg,R,note\n" + _rows(["A"] * 5, THETA, R, notes, fmt="{}")
    assert not ff.read_measurements(_write(tmp_path / "s.csv", text)).warnings


def test_sigma_larger_than_the_spread_of_r_is_a_warning(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("wavelength_nm,theta_deg,R,sigma\n" + _rows([550] * 5, THETA, R, [0.5] * 5))
    data = ff.read_measurements(path)
    [warning] = data.warnings
    assert str(path) in warning and "at 550 nm" in warning and "wrong units" in warning
    np.testing.assert_allclose(data.curves[0].sigma, 0.5)  # kept as given: only a warning


# (name, content, options, fragments every message must hold: the column and the fix)
REFUSED = [
    (
        "radians under theta_deg",
        "theta_deg,R\n" + _rows(RADIANS, R),
        {},
        ["column theta_deg", "looks like radians: use --radians or name the column theta_rad"],
    ),
    (
        "radians under angle",
        "Angle;R\n" + _rows(RADIANS, R, delimiter=";", decimal=","),
        {},
        ["column Angle", "looks like radians: use --radians"],
    ),
    (
        "radians beyond pi/2",
        "theta_rad,R\n0,0.04\n1.7,0.9\n",
        {},
        ["line 3, column theta_rad", "outside [0, pi/2]"],
    ),
    (
        "percent under R",
        "theta_deg,R,sigma\n" + _rows(THETA, PERCENT, SIGMA),
        {},
        ["line 2, column R", "looks like percent: use --percent"],
    ),
    (
        "percent under R_s",
        "theta_deg,R_s\n" + _rows(THETA, PERCENT),
        {},
        ["column R_s", "looks like percent: use --percent"],
    ),
    (
        "percent under a wide column",
        "theta_deg,R_450,R_550\n" + _rows(THETA, R, PERCENT),
        {},
        ["column R_550", "looks like percent: use --percent"],
    ),
    (
        "percent beyond 100",
        "theta_deg,R (%)\n0,4\n40,150\n",
        {},
        ["line 3, column R (%)", "outside [0, 100] %"],
    ),
    (
        "µm under wavelength_nm",
        "wavelength_nm,theta_deg,R\n" + _rows([0.55] * 5, THETA, R),
        {},
        ["column wavelength_nm", "looks like µm", "wavelength_um"],
    ),
    (
        "µm under a wide header",
        "theta_deg,R_0.45,R_0.55\n" + _rows(THETA, R, R),
        {},
        ["column R_0.45", "looks like µm"],
    ),
    (
        "underscore digits",
        "theta_deg,R\n0,0.04\n1_0,0.05\n",
        {},
        ["line 3, column theta_deg", "'1_0' is not a plain decimal"],
    ),
    (
        "Arabic-Indic digits",
        "theta_deg,R\n0,0.04\n\u0664\u0665,0.05\n",
        {},
        ["line 3, column theta_deg", "not a plain decimal"],
    ),
    (
        "full-width digits",
        "theta_deg,R\n0,0.04\n\uff14\uff15,0.05\n",
        {},
        ["line 3, column theta_deg", "not a plain decimal"],
    ),
    (
        "mixed decimal marks",
        "theta_deg;R\n0;0,04\n40;0.06\n",
        {},
        ["line 3, column R", "decimal comma (as on line 2)"],
    ),
    (
        "decimal comma in a whitespace file",
        "theta_deg R\n0 0,04\n40 0,06\n",
        {},
        ["line 2, column R", "give --decimal ,"],
    ),
    (
        "decimal comma asked of a comma file with decimal points",
        PLAIN,
        {"decimal": ","},
        ["'0.04' has a decimal point, but the file's numbers use a decimal comma"],
    ),
    (
        "decimal comma unquoted in a comma file",
        "theta_deg,R\n0,0,04\n40,0,06\n",
        {"decimal": ","},
        ["expected 2 cells", "found 3"],
    ),
    (
        "Latin-1 without --encoding",
        "theta (°),R\n0,0.04\n".encode("latin-1"),
        {},
        ["not UTF-8", "--encoding latin-1"],
    ),
    (
        "UTF-16 without a BOM",
        PLAIN.encode("utf-16-le"),
        {},
        ["binary file", "--encoding utf-16-le"],
    ),
    (
        "unknown column with strict",
        "theta_deg,R,Temp\n" + _rows(THETA, R, THETA),
        {"strict": True},
        ["column 3 ('Temp'): unknown column (--strict)", "--columns NAME=Temp"],
    ),
    (
        "units row disagrees with the name",
        "theta_deg,R\nrad,-\n" + _rows(THETA, R),
        {},
        ["line 2, column theta_deg", "the units row says 'rad'"],
    ),
    (
        "unit that fits no angle",
        "theta (nm),R\n" + _rows(THETA, R),
        {},
        ["column theta (nm)", "does not fit an angle"],
    ),
    (
        "two angle columns",
        "theta,angle,R\n" + _rows(THETA, THETA, R),
        {},
        ["'theta' and 'angle' both give theta", "--columns"],
    ),
    (
        "wide and long at once",
        "theta_deg,R,R_550\n" + _rows(THETA, R, R),
        {},
        ["column 'R'", "give one layout"],
    ),
    (
        "p asked of an s-only file",
        "theta_deg,R_s\n" + _rows(THETA, R),
        {"polarization": "p"},
        ["R_s only", "--polarization p disagrees"],
    ),
    (
        "unknown --columns name",
        PLAIN,
        {"columns": {"tilt": "theta_deg"}},
        ["columns: 'tilt' is not a column name"],
    ),
    (
        "no angle column",
        "Tilt,R\n" + _rows(THETA, R),
        {},
        ["missing column 'theta_deg'", "--columns theta_deg=NAME"],
    ),
    (
        "a --columns header name misspelt",
        "Tilt,R\n" + _rows(THETA, R),
        {"columns": {"theta_deg": "Tlit"}},
        ["missing column 'theta_deg'", "columns theta_deg=tlit: no such header cell"],
    ),
]


@pytest.mark.parametrize(
    ("name", "content", "options", "fragments"), REFUSED, ids=[r[0] for r in REFUSED]
)
def test_each_misreadable_shape_is_refused_with_the_fix(
    tmp_path, name, content, options, fragments
):
    path = tmp_path / "m.txt"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(ff.MeasurementError) as info:
        ff.read_measurements(path, **options)
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(path))
    for fragment in fragments:
        assert fragment in message, message


_CLI_FLAGS = {
    "radians": ["--radians"], "percent": ["--percent"], "strict": ["--strict"],
    "encoding": lambda v: ["--encoding", v], "decimal": lambda v: ["--decimal", v],
    "polarization": lambda v: ["--polarization", v],
    "columns": lambda v: ["--columns", ",".join(f"{k}={x}" for k, x in v.items())],
}  # fmt: skip


def _flags(options):
    args = []
    for key, value in options.items():
        flag = _CLI_FLAGS[key]
        args += flag(value) if callable(flag) else flag
    return args


@pytest.mark.parametrize(
    ("name", "content", "options", "fragments"), REFUSED, ids=[r[0] for r in REFUSED]
)
def test_the_cli_refuses_them_with_one_line_and_exit_2(
    capsys, tmp_path, name, content, options, fragments
):
    path = tmp_path / "m.txt"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    out_csv = tmp_path / "out.csv"
    status = main(["fit", str(path), "--out", str(out_csv), *_flags(options)])
    out, err = capsys.readouterr()
    assert status == 2 and out == "" and not out_csv.exists()
    assert err.count("\n") == 1 and str(path) in err, err
    for fragment in fragments:
        assert fragment in err, err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--columns", "theta_deg"], "--columns: expected NAME=HEADER pairs"),
        (["--skip-rows", "-1"], "--skip-rows: must be at least 0"),
        (["--delimiter", "pipe"], "expected comma, tab, semicolon or whitespace"),
    ],
)
def test_cli_reading_flags_are_checked(capsys, tmp_path, args, message):
    path = tmp_path / "m.csv"
    path.write_text(PLAIN)
    assert main(["fit", str(path), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err


def _fresnel_s(theta_deg, n):
    """R_s of a dielectric from air (the Fresnel equations, written out here)."""
    c = np.cos(np.radians(theta_deg))
    ct = np.sqrt(1 - (1 - c**2) / n**2)
    return ((c - n * ct) / (c + n * ct)) ** 2


def test_cli_fits_an_s_only_file_as_s_and_warns_of_a_tiny_chi2(capsys, tmp_path):
    theta = np.arange(0.0, 81.0, 8.0)
    r = _fresnel_s(theta, 1.5)
    s_only = tmp_path / "s.csv"
    s_only.write_text("theta_deg,R_s,sigma_s\n" + _rows(theta, r, [0.01] * theta.size, fmt="{!r}"))
    status = main(["fit", str(s_only), "--model", "dielectric", "--json"])
    out, err = capsys.readouterr()
    [record] = json.loads(out)
    assert status == 0 and record["polarization"] == "s"
    assert abs(record["n"] - 1.5) < 1e-6, record
    assert "chi2/dof" in err and "sigma may be in the wrong units" in err and str(s_only) in err


def test_cli_reads_an_odd_export_like_the_plain_file(capsys, tmp_path):
    theta = np.arange(0.0, 81.0, 8.0)
    r = _fresnel_s(theta, 1.5)
    odd = tmp_path / "odd.txt"
    body = "Gerät: Goniometer\nDatum: 01.05.2024\nWinkel;Refl;Temp\n" + _rows(
        theta, 100 * r, [21.0] * theta.size, delimiter=";", decimal=",", fmt="{!r}"
    )
    odd.write_bytes(body.replace("\n", "\r").encode("latin-1"))
    args = ["--encoding", "latin-1", "--columns", "theta_deg=Winkel,R=Refl", "--percent"]
    status = main(
        ["fit", str(odd), "--model", "dielectric", "--polarization", "s", "--json", *args]
    )
    out, err = capsys.readouterr()
    [record] = json.loads(out)
    assert status == 0 and record["polarization"] == "s"
    assert abs(record["n"] - 1.5) < 1e-6, record
    notes = [line for line in err.splitlines() if ": note: " in line]
    assert len(notes) == 2 and "lines 1-2 before the header" in notes[0] and "'Temp'" in notes[1]


def test_a_detector_scale_above_one_is_read_where_the_fit_frees_it(tmp_path, capsys):
    """A bright metal 3 % high reaches R = 1.03: refused as noise by default, with the
    option that explains it named, and read by fit --free-scale (it had been refused as
    'looks like percent', whose advice gave scale = 0.0103)."""
    from fresnel_fit.cli import main

    theta = np.arange(0.0, 86.0, 5.0)
    r = 1.03 * np.asarray(ff.conductor(np.cos(np.radians(theta)), 0.05, 3.7))
    path = tmp_path / "silver.csv"
    path.write_text("theta_deg,R,sigma\n" + _rows(theta, r, [1e-3] * theta.size, fmt="{!r}"))
    with pytest.raises(ff.MeasurementError, match="or, for a detector's scale, --free-scale"):
        ff.read_measurements(path)
    assert ff.read_measurements(path, r_tolerance=0.25).curves[0].R.max() > 1.02
    negative = tmp_path / "negative.csv"  # a scale multiplies R: below 0 is still refused
    negative.write_text("theta_deg,R\n0,0.04\n40,-0.2\n80,0.4\n")
    with pytest.raises(ff.MeasurementError, match=r"noise tolerance 0\.02"):
        ff.read_measurements(negative, r_tolerance=0.25)
    assert main(["fit", str(path), "--model", "conductor", "--free-scale", "--json"]) == 0
    (record,) = json.loads(capsys.readouterr().out)
    assert abs(record["scale"] - 1.03) < 4 * record["scale_stderr"]


# --- cells left empty: not measured -------------------------------------------------------
def _sp_rows(theta, rs, rp, keep_s, keep_p):
    """Rows of an s/p file whose R_s (R_p) cell is empty where ``keep_s`` (``keep_p``) is False,
    as an instrument writes one that measures the two at different angles."""
    rows = []
    for t, s, p, ks, kp in zip(theta, rs, rp, keep_s, keep_p, strict=True):
        cells = [repr(float(t)), repr(float(s)) if ks else "", repr(float(p)) if kp else "nan"]
        rows.append(",".join([*cells, "0.001" if ks else "", "0.001"]))
    return "theta_deg,R_s,R_p,sigma_s,sigma_p\n" + "\n".join(rows) + "\n"


def test_an_sp_file_with_empty_cells_fits_the_points_it_has(tmp_path, capsys):
    """R_s at some angles, R_p at others (empty or nan cells), and a row with neither: each
    measured point is fitted, each missing one is not, and a note counts them (an empty cell
    had been refused as not a number)."""
    theta = np.arange(5.0, 86.0, 5.0)
    c = np.cos(np.radians(theta))
    rs = np.asarray(ff.conductor(c, 0.3, 3.0, polarization="s"))
    rp = np.asarray(ff.conductor(c, 0.3, 3.0, polarization="p"))
    index = np.arange(theta.size)
    keep_s, keep_p = index % 3 != 1, index % 4 != 2  # row 10 has neither
    path = tmp_path / "sp.csv"
    path.write_text(_sp_rows(theta, rs, rp, keep_s, keep_p))
    data = ff.read_measurements(path)
    (curve,) = data.curves
    assert curve.R.shape == (2, theta.size - 1) and 10 not in (curve.lines - 2).tolist()
    kept = keep_s | keep_p
    np.testing.assert_array_equal(np.isnan(curve.R[0]), ~keep_s[kept])
    np.testing.assert_array_equal(np.isnan(curve.sigma[1]), ~keep_p[kept])
    assert data.notes == (
        f"{path}: reflectance cells with no value (6 in R_s, 4 in R_p): not measured, those "
        "points are not fitted",
    )
    assert main(["fit", str(path), "--model", "conductor", "--json"]) == 0
    out, err = capsys.readouterr()
    (record,) = json.loads(out)
    assert record["num_points"] == keep_s.sum() + keep_p.sum()  # the measured cells
    assert abs(record["n"] - 0.3) < 1e-6 and abs(record["k"] - 3.0) < 1e-6, record
    assert "reflectance cells with no value (6 in R_s, 4 in R_p)" in err


EMPTY_REFUSED = [
    (
        "theta_deg,R_s,R_p,sigma_s,sigma_p\n0,0.5,0.5,0.01,\n10,0.5,0.5,0.01,0.01\n",
        "line 2, column sigma_p: no sigma (an empty or nan cell) where R_p has a value; give "
        "its sigma, or leave both empty",
    ),
    (
        "theta_deg,R,sigma\n10,0.5,0.01\n20,0.52,nan\n",
        "line 3, column sigma: no sigma (an empty or nan cell) where R has a value; give its "
        "sigma, or leave both empty",
    ),
    (  # a wavelength's rows interleaved with another's: its own lines
        "wavelength_nm,theta_deg,R\n500,0,0.04\n600,0,\n500,40,0.05\n600,40,nan\n",
        "lines 3, 5: no reflectance at 600 nm (every R cell is empty or nan)",
    ),
    (
        "theta_deg,R_450,R_550\n0,0.04,\n40,0.05,nan\n80,0.4,\n",
        "column R_550: no value (every cell is empty or nan); fill or remove it",
    ),
    (
        "wavelength_nm,theta_deg,R\n450,0,0.04\n450,40,0.05\n550,0,\n550,40,nan\n",
        "lines 4-5: no reflectance at 550 nm (every R cell is empty or nan)",
    ),
    ("theta_deg,R\n,0.04\n10,0.05\n", "line 2, column theta_deg: an empty cell is not a number"),
    (
        "wavelength_nm,theta_deg,R\n,0,0.04\n",
        "line 2, column wavelength_nm: an empty cell is not a number",
    ),
]


@pytest.mark.parametrize(("content", "message"), EMPTY_REFUSED)
def test_empty_cells_that_leave_nothing_or_a_value_without_sigma_are_refused(
    tmp_path, content, message
):
    path = tmp_path / "m.csv"
    path.write_text(content)
    with pytest.raises(ff.MeasurementError) as info:
        ff.read_measurements(path)
    assert str(info.value) == f"{path}, {message}" or str(info.value) == f"{path}: {message}"


def test_an_empty_cell_in_one_column_of_a_wide_file_drops_that_angle_there_only(tmp_path):
    path = tmp_path / "wide.csv"
    path.write_text("theta_deg,R_450,R_550\n0,0.04,0.05\n40,,0.06\n80,0.4,0.41\n")
    data = ff.read_measurements(path)
    assert [c.theta_deg.tolist() for c in data.curves] == [[0.0, 80.0], [0.0, 40.0, 80.0]]
    assert [c.lines.tolist() for c in data.curves] == [[2, 4], [2, 3, 4]]
    assert not any(np.isnan(c.R).any() for c in data.curves)
    assert "1 in R_450" in data.notes[0]


def test_points_not_measured_carry_no_weight_in_stack_and_dispersion_data(tmp_path):
    """The stack and dispersion fits take files through their own data paths: there too a
    point not measured is given sigma = inf (dropped) and a finite placeholder value."""
    from fresnel_fit.fit._measurements import _padded
    from fresnel_fit.stack._fit import _from_reflectance

    path = tmp_path / "sp.csv"
    path.write_text(
        "wavelength_nm,theta_deg,R_s,R_p\n500,10,0.3,\n500,50,0.4,0.2\n600,10,nan,0.25\n"
    )
    data = ff.read_measurements(path)
    stack = _from_reflectance(data)
    np.testing.assert_array_equal(stack.sigma, [[1, 1, np.inf], [np.inf, 1, 1]])
    assert np.isfinite(stack.values).all()
    batch = _padded([(i, data, c) for i, c in enumerate(data.curves)], None, "sp")
    np.testing.assert_array_equal(batch["sigma"][0], [[1, 1], [np.inf, 1]])
    np.testing.assert_array_equal(batch["sigma"][1], [[np.inf, np.inf], [1, np.inf]])
    assert np.isfinite(batch["R"]).all()


# (content, R of the one curve read): shapes instruments and spreadsheets write
EMPTY_READ = [
    # tabs at a row's ends delimit empty cells (Excel's tab-delimited and Unicode text)
    ("theta_deg\tR_s\tR_p\n10\t0.17\t\n20\t\t0.15\n", [[0.17, None], [None, 0.15]]),
    ("R_s\tR_p\ttheta_deg\n\t0.15\t10\n0.2\t0.1\t20\n", [[None, 0.2], [0.15, 0.1]]),
    # a spreadsheet's blank rows: delimiters only
    ("theta_deg,R\n10,0.5\n,\n20,0.52\n,\n", [0.5, 0.52]),
    # other spellings of a value not measured
    ("theta_deg,R_s,R_p\n10,0.17,NA\n20,#N/A,0.15\n30,-nan,0.1\n", [[0.17, None, None],
                                                                     [None, 0.15, 0.1]]),
    # a row that starts with #N/A is a row, not a comment: its R_p is kept
    ("R_s,R_p,theta_deg\n#N/A,0.15,10\n0.2,0.1,20\n", [[None, 0.2], [0.15, 0.1]]),
]  # fmt: skip


@pytest.mark.parametrize(("content", "expected"), EMPTY_READ)
def test_cells_not_measured_are_read_as_instruments_write_them(tmp_path, content, expected):
    path = tmp_path / "m.txt"
    path.write_text(content)
    (curve,) = ff.read_measurements(path).curves
    got = np.where(np.isnan(curve.R), -1.0, curve.R)
    want = np.where(np.equal(expected, None), -1.0, np.array(expected, dtype=object)).astype(float)
    np.testing.assert_array_equal(got, want)


N_I_WRITTEN = [
    "# n_i=1.33",
    "# n_i = 1.33",
    "# n_i: 1.33",
    "# N_i=1.33",
    "# n_i=1,33",  # a decimal comma: 1.33, never 1 followed by 33
    "# n_i = 1,33;",
    "# n_i;1,33",  # a spreadsheet's cells, commented
    "n_i=1.33",  # a line of metadata before the header
    "n_i,1.33",
]


@pytest.mark.parametrize("line", N_I_WRITTEN)
def test_n_i_is_read_as_people_write_it(tmp_path, line):
    data = ff.read_measurements(_write(tmp_path / "m.csv", line + "\n" + PLAIN))
    assert (data.n_i, data.n_i_line) == (1.33, 1)
    if not line.startswith("#"):  # skipped as metadata, and said to be read
        assert any("line 1: n_i=1.33 read from it" in note for note in data.notes)
    psi = "theta_deg,wavelength_nm,psi_deg,delta_deg\n70,500,20,100\n65,500,21,110\n"
    if line.startswith("#"):
        assert ff.read_ellipsometry(_write(tmp_path / "e.csv", line + "\n" + psi)).n_i == 1.33


@pytest.mark.parametrize(
    ("lines", "message"),
    [
        ("# n_i=1.33\n# n_i=1.0\n", "line 2: n_i=1 contradicts n_i=1.33 on line 1"),
        ("# n_i=1.33\nn_i=1.5\n", "line 2: n_i=1.5 contradicts n_i=1.33 on line 1"),
        ("# n_i=water\n", "line 1: n_i='water' is not a number"),
        ("# n_i=1.33nm\n", "line 1: n_i='1.33nm' is not a number"),
        ("# n_i=\n", "line 1: n_i='' is not a number"),
        ("# n_i=0\n", "line 1: n_i must be a finite number > 0"),
        # a mention in words may be another run's medium: neither read nor ignored
        ("# the last run used n_i=1.33, now in air\n", "line 1: 'n_i=1.33' among a comment's"),
    ],
)
def test_n_i_that_cannot_be_one_value_is_refused(tmp_path, lines, message):
    with pytest.raises(ff.MeasurementError, match=message):
        ff.read_measurements(_write(tmp_path / "m.csv", lines + PLAIN))
    psi = "theta_deg,wavelength_nm,psi_deg,delta_deg\n70,500,20,100\n"
    if all(line.startswith("#") for line in lines.splitlines()):
        with pytest.raises(ff.MeasurementError, match=message):
            ff.read_ellipsometry(_write(tmp_path / "e.csv", lines + psi))


def test_n_i_set_on_a_line_of_settings_is_read_and_said(tmp_path):
    for line in ("# Measured in water, n_i=1.33", "# sample=glass; n_i: 1.33"):
        data = ff.read_measurements(_write(tmp_path / "m.csv", line + "\n" + PLAIN))
        assert (data.n_i, data.n_i_line) == (1.33, 1)
        assert any("line 1: n_i=1.33 read from it" in note for note in data.notes)


def test_a_comment_naming_n_i_without_a_value_sets_nothing(tmp_path):
    for line in ("# columns: theta, R, n_i, k", "# fitted n_i, k below"):
        data = ff.read_measurements(_write(tmp_path / "m.csv", line + "\n" + PLAIN))
        assert (data.n_i, data.n_i_line) == (1.0, None)


def test_a_psi_delta_file_after_an_instrument_preamble_is_read(tmp_path):
    """Lines of text before a psi/Delta header (instrument, sample, date) are skipped with a
    note, as before a reflectance header, and the file is still told from a reflectance's."""
    psi = "theta_deg,wavelength_nm,psi_deg,delta_deg\n70,500,20,100\n65,500,21,110\n"
    for preamble in ("Instrument: M-2000\nSample: SiO2\n\n", "Instrument: M-2000\nn_i=1.33\n"):
        path = _write(tmp_path / "e.csv", preamble + psi)
        data = ff.read_ellipsometry(path)
        np.testing.assert_array_equal(data.curves[0].psi_deg, [20.0, 21.0])
        assert "lines 1-2 before the header" in data.notes[0]
        assert data.n_i == (1.33 if "n_i" in preamble else 1.0)
    # the CLI reads it as psi/Delta, not as a reflectance file missing theta_deg
    assert is_ellipsometry(_write(tmp_path / "e.csv", "Instrument: M-2000\n\n" + psi))
    assert not is_ellipsometry(_write(tmp_path / "r.csv", "Instrument: M-2000\n" + PLAIN))
    # a reflectance file's metadata that mentions a Delta is no psi/Delta header
    for line in ("Delta wavelength,1", "Instrument: x\nDelta T: 5 K"):
        assert not is_ellipsometry(_write(tmp_path / "r.csv", line + "\n" + PLAIN))


def test_a_spectrometers_percent_column_is_read_after_a_sample_line(tmp_path):
    """A Cary's export: the sample's name, then ``AOI,%R`` in percent."""
    text = "Sample1,\nAOI,%R\n" + _rows(THETA, PERCENT)
    data = ff.read_measurements(_write(tmp_path / "cary.csv", text))
    np.testing.assert_allclose(data.curves[0].R, R, rtol=1e-12)
    for header in ("theta_deg,R%", "theta_deg,% R", "theta_deg,R (%)"):
        text = header + "\n" + _rows(THETA, PERCENT)
        np.testing.assert_allclose(
            ff.read_measurements(_write(tmp_path / "p.csv", text)).curves[0].R, R, rtol=1e-12
        )


@pytest.mark.parametrize(
    ("text", "words"),
    [
        # polarised columns of one angle each: refused, not read as a file without angles
        ("wavelength_nm,Rs_20deg,Rp_20deg\n500,0.1,0.05\n", "column 'Rs_20deg': polarised"),
        ("wavelength_nm,R_s_20deg,R_p_20deg\n500,0.1,0.05\n", "column 'R_s_20deg': polarised"),
        # the refusal names the line that looks like a header, and how to map a column
        ("Sample1,\nAOI,Refl.\n10,0.04\n", "line 2: missing column 'R' (or reflectance"),
        # photon energies under a wavelength name are not taken for µm without a word
        ("wavelength,theta_deg,R\n2.75,20,0.4\n", "energies in eV are not read here"),
        # ignored columns that would merge rows of several energies or polarisations
        ("energy_eV,theta_deg,R\n2.7,20,0.4\n2.2,20,0.8\n", "photon energies are not read"),
        ("E (eV),theta_deg,R\n2.7,20,0.4\n", "photon energies are not read"),
        ("theta_deg,polarizer_deg,R\n20,0,0.4\n20,90,0.3\n", "may be of different polarisations"),
        ("theta_deg,pol,R\n20,s,0.4\n20,p,0.3\n", "may be of different polarisations"),
        # ignored, wavenumbers and frequencies would merge every one's rows into one curve
        ("wavenumber (cm-1),theta_deg,R\n25000,20,0.4\n", "wavenumbers and frequencies are"),
        ("frequency (THz),theta_deg,R\n600,20,0.4\n", "(299792.458 / f nm, f in THz)"),
        # nm under a µm name: not read as 450 µm
        ("wavelength (um),theta_deg,R\n450,20,0.4\n", "450 µm is above 100 µm; looks like nm"),
    ],
)
def test_layouts_this_reader_does_not_take_are_refused_with_the_fix(tmp_path, text, words):
    with pytest.raises(ff.MeasurementError, match=re.escape(words)):
        ff.read_measurements(_write(tmp_path / "m.csv", text))


def test_angles_this_near_normal_are_degrees_when_told(tmp_path):
    """0-1.5 degrees look like radians and are refused, but a user who says they are degrees
    (radians=False, --degrees) gets them read as such."""
    text = "theta_deg,R\n" + _rows([0.0, 0.5, 1.0, 1.5], [0.04] * 4)
    path = _write(tmp_path / "near.csv", text)
    with pytest.raises(ff.MeasurementError, match=r"looks like radians.*--degrees"):
        ff.read_measurements(path)
    np.testing.assert_array_equal(
        ff.read_measurements(path, radians=False).curves[0].theta_deg, [0.0, 0.5, 1.0, 1.5]
    )
    wide = _write(tmp_path / "wide.csv", "wavelength_nm,R_0.5deg,R_1deg\n500,0.04,0.04\n")
    np.testing.assert_array_equal(
        ff.read_measurements(wide, radians=False).curves[0].theta_deg, [0.5, 1.0]
    )
    assert main(["fit", str(path), "--degrees", "--model", "dielectric"]) in (0, 1)
    with pytest.raises(SystemExit) as refused:  # argparse's: the two are one choice
        main(["fit", str(path), "--degrees", "--radians"])
    assert refused.value.code == 2


def test_an_energy_column_beside_wavelengths_and_a_polariser_told_are_read(tmp_path):
    text = "wavelength_nm,energy_eV,theta_deg,R\n450,2.755,20,0.4\n450,2.755,30,0.41\n"
    assert len(ff.read_measurements(_write(tmp_path / "e.csv", text)).curves) == 1
    text = "theta_deg,polarizer_deg,R\n20,0,0.4\n30,0,0.41\n"
    data = ff.read_measurements(_write(tmp_path / "p.csv", text), polarization="s")
    assert data.polarization == "s"
    # a column that only sounds alike is ignored as any other
    text = "theta_deg,analyst,R\n20,AB,0.4\n30,AB,0.41\n"
    assert ff.read_measurements(_write(tmp_path / "a.csv", text)).polarization == "unpolarized"


def test_a_column_mapping_that_matches_nothing_is_noted(tmp_path):
    """The file reads by its own names; the mapping that mapped nothing is said, not dropped."""
    path = _write(tmp_path / "m.csv", PLAIN)
    data = ff.read_measurements(path, columns={"theta_deg": "AOI"})
    np.testing.assert_allclose(data.curves[0].theta_deg, THETA)
    assert [n for n in data.notes if "columns theta_deg=aoi: no such header cell" in n]
    assert not ff.read_measurements(path, columns={"theta_deg": "THETA_DEG"}).notes


def test_quoted_decimal_commas_in_a_comma_separated_file_are_read_when_told(tmp_path):
    """A spreadsheet's CSV quotes each decimal-comma cell; the hint ('give --decimal ,')
    leads to a reading, not to another refusal."""
    rows = "".join(f'"{t:g}","{r:g}"\n'.replace(".", ",") for t, r in zip(THETA, R, strict=True))
    path = _write(tmp_path / "q.csv", "theta_deg,R\n" + rows)
    with pytest.raises(ff.MeasurementError, match=r"is not a number \(a decimal comma\? give"):
        ff.read_measurements(path)
    curve = ff.read_measurements(path, decimal=",").curves[0]
    np.testing.assert_allclose(curve.theta_deg, THETA)
    np.testing.assert_allclose(curve.R, R)
