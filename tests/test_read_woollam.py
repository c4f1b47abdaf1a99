"""J. A. Woollam's exports (WVASE and CompleteEASE ``.dat``) read by `ff.read_ellipsometry`:
the points, angles, wavelengths and sigmas as pyElli's own Woollam reader reads them, Delta
converted from the instrument's Nebraska convention (so Delta here is minus pyElli's), the
spectral units converted, other rows skipped with a note, and every malformed export refused
with one line naming the file and line. Reading only: nothing here compiles."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.constants

import fresnel_fit as ff
from fresnel_fit import cli

elli = pytest.importorskip("elli")

HEADER = (
    "Glass substrate, zone average\n"
    "VASEmethod[EllipsometerType=5, Isotropic, AutoRetarder=1, WVASE=3.688]\n"
    "Original[glass_e1.dat]\n"
)
#: (wavelength nm, angle, psi, Delta as the instrument writes it, sigma psi, sigma Delta)
POINTS = [
    (300.0, 65.0, 12.140821, 1.5609661, 0.37071, 3.46024),
    (305.0, 65.0, 12.102021, 2.0674098, 0.231736, 2.08727),
    (300.0, 70.0, 19.702559, 101.5639738, 0.197535, 1.13828),
    (305.0, 70.0, 19.83551, 350.2471725, 0.196566, 1.13518),
]


def _wvase(rows: list[tuple[float, ...]] = POINTS) -> str:
    return HEADER + "nm\n" + "".join("\t".join(f"{v:.6f}" for v in r) + "\n" for r in rows)


def _complete_ease(rows: list[tuple[float, ...]] = POINTS) -> str:
    lines = []
    for r in rows:
        lines.append("E\t" + "\t".join(f"{v:.6f}" for v in r))
        lines.append(f"dPolE\t{r[0]:.6f}\t{r[1]:.6f}\t0.350000\t0.020000")
    return HEADER + "nm\n" + "\n".join(lines) + "\n"


def _points(data: ff.io.Ellipsometry) -> dict[tuple[float, float], tuple[float, ...]]:
    found = {}
    for c in data.curves:
        assert c.sigma_psi is not None and c.sigma_delta is not None
        for i, theta in enumerate(c.theta_deg):
            found[(c.wavelength_nm, float(theta))] = (
                float(c.psi_deg[i]),
                float(c.delta_deg[i]),
                float(c.sigma_psi[i]),
                float(c.sigma_delta[i]),
            )
    return found


@pytest.mark.parametrize(
    ("layout", "text", "newline", "bom"),
    [
        ("wvase", _wvase(), "\n", False),
        ("complete_ease", _complete_ease(), "\r\n", True),
    ],
)
def test_exports_are_read_as_pyelli_reads_them_with_delta_negated(
    tmp_path: Path, layout: str, text: str, newline: str, bom: bool
) -> None:
    path = tmp_path / f"{layout}.dat"
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.replace("\n", newline).encode())
    data = ff.read_ellipsometry(path)
    theirs = elli.read_woollam_psi_delta(str(path))  # psi, Delta indexed by (angle, wavelength)
    ours = _points(data)
    assert len(ours) == len(theirs) == len(POINTS)
    for (theta, wavelength), (psi, delta) in theirs.iterrows():
        mine = ours[(wavelength, theta)]
        assert mine[0] == psi
        assert mine[1] == -delta  # the Nebraska convention's Delta, negated
    for w, theta, _, _, s_psi, s_delta in POINTS:
        assert ours[(w, theta)][2:] == (s_psi, s_delta)
    assert data.delta_convention == "nebraska"
    assert any("nebraska convention" in note for note in data.notes)
    if layout == "complete_ease":
        assert any("skipped 4 dPolE rows" in note for note in data.notes)


def test_the_convention_can_be_given_for_any_file(tmp_path: Path) -> None:
    path = tmp_path / "w.dat"
    path.write_text(_wvase())
    kept = ff.read_ellipsometry(path, delta_convention="physics")
    assert kept.delta_convention == "physics" and not kept.notes
    np.testing.assert_allclose(
        sorted(v[1] for v in _points(kept).values()), sorted(p[3] for p in POINTS), atol=1e-6
    )
    csv = tmp_path / "neb.csv"
    csv.write_text(
        "theta_deg,wavelength_nm,psi_deg,delta_deg\n"
        + "".join(f"{t},{w},{p},{d}\n" for w, t, p, d, _, _ in POINTS)
    )
    flipped = ff.read_ellipsometry(csv, delta_convention="nebraska")
    plain = ff.read_ellipsometry(csv)
    for a, b in zip(flipped.curves, plain.curves, strict=True):
        np.testing.assert_array_equal(a.delta_deg, -b.delta_deg)
    with pytest.raises(ff.MeasurementError, match="delta_convention: expected one of physics"):
        ff.read_ellipsometry(csv, delta_convention="woollam")


@pytest.mark.parametrize(
    ("unit", "to_nm"),
    [
        ("eV", lambda x: scipy.constants.h * scipy.constants.c / scipy.constants.e / x * 1e9),
        ("um", lambda x: 1000.0 * x),
        ("A", lambda x: x / 10.0),
        ("1/cm", lambda x: 1e7 / x),
    ],
)
def test_spectral_units_are_converted_to_nm(tmp_path: Path, unit: str, to_nm: object) -> None:
    given = {"eV": 2.0, "um": 0.55, "A": 5500.0, "1/cm": 18000.0}[unit]
    path = tmp_path / "u.dat"
    path.write_text(HEADER + f"{unit}\n{given}\t70\t20.5\t110.2\t0.02\t0.05\n")
    (curve,) = ff.read_ellipsometry(path).curves
    assert curve.wavelength_nm == pytest.approx(to_nm(given), rel=1e-12)  # type: ignore[operator]


def test_header_variants_are_read(tmp_path: Path) -> None:
    """More lines of text before the marker, headers of two words, the unit spelt out."""
    path = tmp_path / "v.dat"
    path.write_text(
        "Sample\nline two\nline three\nline four\nline five\nline six\n"
        + HEADER.split("\n", 1)[1].replace("Original[", "Original Data[")
        + "Angstrom\n5500.0\t70.0\t20.5\t110.2\t0.02\t0.05\n"
    )
    (curve,) = ff.read_ellipsometry(path).curves
    assert curve.wavelength_nm == 550.0 and curve.delta_deg[0] == -110.2


def test_rows_without_sigmas_are_read_without(tmp_path: Path) -> None:
    path = tmp_path / "n.dat"
    path.write_text(HEADER + "nm\n" + "".join(f"{w}\t{t}\t{p}\t{d}\n" for w, t, p, d, *_ in POINTS))
    data = ff.read_ellipsometry(path)
    assert all(c.sigma_psi is None and c.sigma_delta is None for c in data.curves)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("nm  TRIG\n300 70 .245 .123\n", "Tan(Psi)/Cos(Delta) form"),
        ("furlongs\n300\t70\t20\t100\t0.1\t0.2\n", "line 4: expected the spectral unit"),
        ("nm\n300\t70\t20\t100\t0.1\n", "line 5: expected 4 or 6 numbers"),
        ("nm\n300\t70\t20\t100\t0.1\t0.2\n305\t70\t20\t100\n", "line 6: expected 6 numbers"),
        ("nm\ndPolE\t300\t70\t0.3\t0.1\n", "no psi/Delta rows after the unit on line 4 (only 1"),
        ("nm\nuR\t300\t70\t0.3\t0.1\nuR\t310\t70\t0.3\t0.1\n", "(only 2 uR rows); its uR"),
        ("nm\n300\t70\t20\t100\t0\t0.2\n", "line 5, column sigma_psi: must be > 0"),
        ("nm\n300\t70\t95\t100\t0.1\t0.2\n", "line 5, column psi_deg: must lie in [0, 90]"),
        ("nm\n300\t70\t20\tl00\t0.1\t0.2\n", "line 5, column delta_deg: 'l00' is not a number"),
        ("nm\n300\t70\t20\t100\t0.1\t0.2\n300\t70\t21\t101\t0.1\t0.2\n", "also on line 5"),
        ("", "no spectral unit line"),
        ("nm\nnan\t70\t20\t100\t0.1\t0.2\n", "line 5, column wavelength_nm: non-finite"),
        ("eV\n0\t70\t20\t100\t0.1\t0.2\n", "line 5, column wavelength: 0 eV must be > 0"),
        ("nm\n0.55\t70\t20\t100\t0.1\t0.2\n", "looks like µm: the unit line should then say"),
        ("nm\n300\t70\t20,5\t100\t0.1\t0.2\n", "(Woollam exports use a decimal point)"),
    ],
)
def test_malformed_exports_are_refused_with_one_line(tmp_path: Path, text: str, words: str) -> None:
    path = tmp_path / "bad.dat"
    path.write_text(HEADER + text)
    with pytest.raises(ff.MeasurementError) as caught:
        ff.read_ellipsometry(path)
    message = str(caught.value)
    assert message.startswith(str(path)) and "\n" not in message
    assert words in message, message


def test_a_latin_1_sample_name_is_read_with_its_encoding(tmp_path: Path) -> None:
    path = tmp_path / "l.dat"
    path.write_bytes(("Probe Glas \u00e4\u00df\n" + _wvase().split("\n", 1)[1]).encode("latin-1"))
    with pytest.raises(ff.MeasurementError, match="give --encoding latin-1"):
        ff.read_ellipsometry(path)
    assert len(_points(ff.read_ellipsometry(path, encoding="latin-1"))) == len(POINTS)


def test_a_file_decoded_wrongly_is_refused_in_a_short_line(tmp_path: Path) -> None:
    path = tmp_path / "w.csv"
    path.write_text("theta_deg,wavelength_nm,psi_deg,delta_deg\n" + "70,500,20,100\n" * 200)
    with pytest.raises(ff.MeasurementError) as caught:
        ff.read_ellipsometry(path, encoding="utf-16-le")  # the whole file as one header cell
    assert len(str(caught.value)) < 300 and "characters)" in str(caught.value)


def test_the_cli_sends_an_export_to_a_stack_fit_and_checks_its_flags(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    export = tmp_path / "w.dat"
    export.write_text(_wvase())
    assert cli.main(["fit", str(export)]) == 2
    assert "fit a layer stack to it with --stack" in capsys.readouterr().err
    reflectance = tmp_path / "r.csv"
    reflectance.write_text("theta_deg,R\n10,0.04\n20,0.041\n")
    assert cli.main(["fit", str(reflectance), "--delta-convention", "nebraska"]) == 2
    assert "--delta-convention applies to psi/Delta files" in capsys.readouterr().err
    stack = tmp_path / "s.toml"
    stack.write_text('ambient = "air"\nsubstrate = 1.5\n[[layer]]\nn = 1.4\nthickness_nm = '
                     "{ start = 100, min = 0, max = 500 }\n")  # fmt: skip
    args = ["fit", str(reflectance), "--stack", str(stack), "--delta-convention", "physics"]
    assert cli.main(args) == 2
    assert "--delta-convention applies to psi/Delta files only" in capsys.readouterr().err
    assert cli.main(["fit", str(export), "--stack", str(stack), "--percent"]) == 2
    assert "--percent does not apply to a psi/Delta file" in capsys.readouterr().err
    # an export in another encoding is still told apart from a reflectance file
    western = tmp_path / "cp1252.dat"
    western.write_bytes(("Probe \u00e4\n" + _wvase().split("\n", 1)[1]).encode("cp1252"))
    assert cli.main(["fit", str(western), "--encoding", "cp1252"]) == 2
    assert "fit a layer stack to it with --stack" in capsys.readouterr().err
