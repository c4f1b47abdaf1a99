"""Reading in blocks: a file read with blocks of plain numbers parsed by numpy gives exactly
what the line-by-line checks give (the same arrays, or the same one-line message)."""

import contextlib
import tempfile
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fresnel_fit as ff
from fresnel_fit import _blocks, _rows


def _outcome(path, **options):
    """What reading gives: the message, or every array of every curve as bytes."""
    try:
        data = ff.read_measurements(path, **options)
    except ff.MeasurementError as error:
        return ("refused", str(error))
    curves = [
        (
            c.theta_deg.tobytes(),
            np.asarray(c.R).tobytes(),
            None if c.sigma is None else np.asarray(c.sigma).tobytes(),
            c.wavelength_nm,
            np.asarray(c.lines).tolist(),
        )
        for c in data.curves
    ]
    return ("read", curves, data.notes, data.warnings, data.n_i, data.n_i_line)


@contextlib.contextmanager
def _line_by_line():
    with mock.patch.object(_rows, "plain_rows", return_value=None):
        yield


def _both(path, block_bytes, **options):
    with mock.patch.object(_blocks, "BLOCK_BYTES", block_bytes):
        plain = _outcome(path, **options)
    with _line_by_line():
        exact = _outcome(path, **options)
    return plain, exact


# --- files as instruments (and mistakes) write them ------------------------------------
HEADERS = {
    ",": [
        "theta_deg,R",
        "wavelength_nm,theta_deg,R,sigma",
        "theta_deg,R,Temp",
        "theta_deg,R_s,R_p",
        "wavelength_nm,R_20deg,R_40deg",
    ],
    ";": ["theta_deg;R", "wavelength_nm;theta_deg;R;sigma", "wavelength_nm;20;40"],
    "\t": ["theta_deg\tR\tsigma", "theta_deg\tR\tTemp"],
    " ": ["theta_deg R", "wavelength_nm theta_deg R"],
}
ODD_CELLS = [
    "", " ", "1_0", "\u0664\u0665", "\uff14\uff15", "nan", "inf", "1e999", "-1e999", "1 2",
    "1.2.3", "-", "e", "1e", "+", ".", "abc", "0,5", "0.5", "1,", "--1", "+.5e-1", " 7 ",
]  # fmt: skip


def _value(quantity, draw):
    if quantity == "theta":
        x = draw(st.sampled_from([0.0, 10.0, 30.0, 45.5, 60.0, 89.999, 90.0, 1.2]))
    elif quantity == "wavelength":
        x = draw(st.sampled_from([450.0, 550.0, 633.0, 0.5]))
    elif quantity == "sigma":
        x = draw(st.sampled_from([0.001, 0.002, 0.5, 0.0]))
    else:
        x = draw(st.floats(-0.03, 1.03, allow_nan=False))
    fmt = draw(st.sampled_from(["{:g}", "{:.3f}", "{:.17g}", "{:e}", "{:+.4E}", " {:g}"]))
    return fmt.format(x)


@st.composite
def files(draw):
    delimiter = draw(st.sampled_from(sorted(HEADERS)))
    header = draw(st.sampled_from(HEADERS[delimiter]))
    names = header.split(delimiter if delimiter != " " else None)
    quantity = {"theta_deg": "theta", "wavelength_nm": "wavelength", "sigma": "sigma"}
    comma = delimiter in ";\t" and draw(st.booleans())
    lines = [f"# n_i={draw(st.sampled_from(['1', '1.33']))}", header]
    if draw(st.booleans()):
        units = {"theta_deg": "deg", "wavelength_nm": "nm"}
        lines.append(delimiter.join(units.get(n, "-") for n in names))
    for _ in range(draw(st.integers(1, 40))):
        kind = draw(st.sampled_from(["row"] * 12 + ["blank", "comment", "odd", "ragged"]))
        if kind == "blank":
            lines.append(draw(st.sampled_from(["", "  "])))
            continue
        if kind == "comment":
            lines.append("# a note")
            continue
        cells = [_value(quantity.get(n, "R"), draw) for n in names]
        if comma:
            cells = [c.replace(".", ",") for c in cells]
        if kind == "odd":
            cells[draw(st.integers(0, len(cells) - 1))] = draw(st.sampled_from(ODD_CELLS))
        if kind == "ragged":
            cells = draw(st.sampled_from([cells[:-1], [*cells, "1"], [*cells, ""]]))
        lines.append(delimiter.join(cells))
    end = draw(st.sampled_from(["\n", "\r\n", "\r"]))
    return end.join(lines) + draw(st.sampled_from([end, ""]))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(text=files(), block_bytes=st.integers(8, 300))
def test_blocks_of_plain_numbers_read_as_line_by_line(text, block_bytes):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "m.csv"
        path.write_text(text, newline="")
        plain, exact = _both(path, block_bytes)
        assert plain == exact


# --- named cases -----------------------------------------------------------------------
def _long_file(rows, wavelengths=(450.0, 550.0, 650.0)):
    theta = np.linspace(0.0, 89.0, rows // len(wavelengths))
    lines = ["wavelength_nm,theta_deg,R,sigma"]
    for w in wavelengths:
        r = 0.04 + 0.9 * (1 - np.cos(np.radians(theta))) ** 5
        lines += [f"{w:g},{t:.4f},{x:.8f},0.001" for t, x in zip(theta, r, strict=True)]
    return lines


def test_a_bad_cell_in_the_middle_of_a_large_file_names_its_line(tmp_path):
    lines = _long_file(3000)
    lines[1801] = lines[1801].replace(",0.001", ",0.0o1")
    path = tmp_path / "m.csv"
    path.write_text("\n".join(lines) + "\n")
    with mock.patch.object(_blocks, "BLOCK_BYTES", 4096):
        with pytest.raises(ff.MeasurementError) as info:
            ff.read_measurements(path)
    assert str(info.value) == f"{path}, line 1802, column sigma: '0.0o1' is not a number"


def test_a_large_file_reads_as_line_by_line_and_groups_by_wavelength(tmp_path):
    lines = _long_file(3000)
    path = tmp_path / "m.csv"
    path.write_text("\n".join(lines) + "\n")
    plain, exact = _both(path, 4096)
    assert plain == exact
    data = ff.read_measurements(path)
    assert [c.wavelength_nm for c in data.curves] == [450.0, 550.0, 650.0]
    assert data.curves[1].lines[0] == 1002 and data.curves[2].lines[-1] == 3001


def test_interleaved_wavelengths_keep_file_order_within_each(tmp_path):
    rows = [(550, 10), (450, 20), (550, 30), (650, 40), (450, 50), (550, 60)]
    text = "wavelength_nm,theta_deg,R\n" + "".join(f"{w},{t},0.1\n" for w, t in rows)
    path = tmp_path / "m.csv"
    path.write_text(text)
    data = ff.read_measurements(path)
    assert [c.wavelength_nm for c in data.curves] == [550.0, 450.0, 650.0]
    assert [c.theta_deg.tolist() for c in data.curves] == [[10, 30, 60], [20, 50], [40]]
    assert [c.lines.tolist() for c in data.curves] == [[2, 4, 7], [3, 6], [5]]


def test_a_detected_decimal_comma_names_the_line_it_was_seen_on(tmp_path):
    lines = ["theta_deg;R"] + [f"{t};0" for t in range(0, 90)] + ["45;0,5", "50;0.5"]
    path = tmp_path / "m.csv"
    path.write_text("\n".join(lines) + "\n")
    plain, exact = _both(path, 64)
    assert plain == exact
    assert "decimal comma (as on line 92)" in plain[1]


@pytest.mark.parametrize("end", ["\r\n", "\r"])
def test_crlf_and_cr_only_files_read_as_lf_files(tmp_path, end):
    lines = _long_file(300)
    path = tmp_path / "m.csv"
    path.write_bytes(end.join(lines).encode() + end.encode())
    lf = tmp_path / "lf.csv"
    lf.write_text("\n".join(lines) + "\n")
    plain, exact = _both(path, 512)
    assert plain == exact
    assert plain[1] == _outcome(lf)[1]
