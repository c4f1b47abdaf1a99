"""Stack fits (`ff.fit_stack`): thickness and index recovered from data that tmm generated, the
d vs d + one period ambiguity flagged with the period that optics predicts and resolved by a
second angle, Delta compared modulo 360, misfits flagged, fits without sigma, and bad input
(one line, before anything is compiled), and minima ruled out by their bound on a thinned
copy of the file without losing an ambiguity (exact, or within the noise). Every fit reuses
one of three stacks, so that their programs compile once."""

from __future__ import annotations

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import tmm

import fresnel_fit as ff
from fresnel_fit.stack import Layer, Medium, Stack, StackParameter
from fresnel_fit.stack import _fit as stack_fit

N_FILM, N_SUB = 1.46, 3.88 + 0.02j
WAVELENGTH = 632.8
#: one free thickness, 0 to 600 nm: two interference periods at 70 degrees
OXIDE = Stack("air", [Layer(N_FILM, StackParameter(100.0, 0.0, 600.0), name="oxide")], N_SUB)
#: a film of free index and thickness on glass
FILM = Stack(
    "air",
    [
        Layer(
            Medium(n=StackParameter(1.9, 1.5, 2.6)), StackParameter(150.0, 0.0, 800.0), name="film"
        )
    ],
    1.52,
)


def _psi_delta_file(
    path: Path,
    angles: list[float],
    d: float,
    sigma: bool = True,
    shift: float = 0.0,
    wavelength: float = WAVELENGTH,
) -> Path:
    """psi and Delta of OXIDE with thickness ``d`` at 632.8 nm (Delta + ``shift`` at the
    first angle)."""
    with jax.enable_x64(True):
        psi, delta = OXIDE.ellipsometry(
            np.cos(np.radians(angles)), wavelength, values={"oxide.thickness_nm": d}
        )
    header = "theta_deg,wavelength_nm,psi_deg,delta_deg" + (
        ",sigma_psi,sigma_delta" if sigma else ""
    )
    rows = [header]
    for i, (t, p, dl) in enumerate(zip(angles, np.asarray(psi), np.asarray(delta), strict=True)):
        dl = dl + (shift if i == 0 else 0.0)
        rows.append(
            f"{t},{wavelength},{float(p)!r},{float(dl)!r}" + (",0.01,0.02" if sigma else "")
        )
    path.write_text("\n".join(rows) + "\n")
    return path


def _period(theta_deg: float) -> float:
    """The thickness period of a lossless film at one angle: lambda / (2 sqrt(n^2 - sin^2))."""
    return WAVELENGTH / (2 * math.sqrt(N_FILM**2 - math.sin(math.radians(theta_deg)) ** 2))


def test_one_angle_cannot_tell_d_from_d_plus_a_period(tmp_path: Path) -> None:
    data = ff.read_ellipsometry(_psi_delta_file(tmp_path / "one.csv", [70.0], 150.0))
    found = ff.fit_stack(OXIDE, data)
    assert found.ambiguous and found.message == "ambiguous"
    thicknesses = sorted([found.values["oxide.thickness_nm"]] + [
        a["oxide.thickness_nm"] for a in found.alternatives
    ])  # fmt: skip
    assert thicknesses[0] == pytest.approx(150.0, abs=1e-3)
    assert thicknesses[1] - thicknesses[0] == pytest.approx(_period(70.0), abs=1e-3)
    assert "cannot tell apart oxide.thickness_nm" in found.reason


def test_every_period_the_bounds_allow_is_an_alternative(tmp_path: Path) -> None:
    """At 250 nm the period is 112 nm: six thicknesses in 0-600 nm fit one angle exactly.
    Four had been listed, as if they were all (the truth among those left out)."""
    path = _psi_delta_file(tmp_path / "uv.csv", [70.0], 150.0, wavelength=250.0)
    found = ff.fit_stack(OXIDE, ff.read_ellipsometry(path))
    assert found.ambiguous
    period = 250.0 / (2 * math.sqrt(N_FILM**2 - math.sin(math.radians(70.0)) ** 2))
    expected = 150.0 + period * np.arange(-1, 5)
    assert expected[-1] < 600.0 < expected[-1] + period
    listed = sorted([found.values["oxide.thickness_nm"]] + [
        a["oxide.thickness_nm"] for a in found.alternatives
    ])  # fmt: skip
    np.testing.assert_allclose(listed, expected, atol=1e-3)


def test_a_second_angle_resolves_the_period(tmp_path: Path) -> None:
    """The period depends on the angle (277 nm at 65 degrees, 284 nm at 70): two angles pin d."""
    data = ff.read_ellipsometry(_psi_delta_file(tmp_path / "two.csv", [65.0, 70.0], 420.0))
    found = ff.fit_stack(OXIDE, data)
    assert not found.flagged, found.reason
    assert found.values["oxide.thickness_nm"] == pytest.approx(420.0, abs=1e-4)
    assert found.chi2 < 1e-6


def test_delta_is_compared_modulo_360(tmp_path: Path) -> None:
    angles = [65.0, 70.0]
    plain = ff.fit_stack(
        OXIDE, ff.read_ellipsometry(_psi_delta_file(tmp_path / "a.csv", angles, 420.0))
    )
    turned_file = _psi_delta_file(tmp_path / "b.csv", angles, 420.0, shift=-360.0)
    turned = ff.fit_stack(OXIDE, ff.read_ellipsometry(turned_file))
    assert turned.values["oxide.thickness_nm"] == pytest.approx(
        plain.values["oxide.thickness_nm"], abs=1e-9
    )
    assert turned.chi2 == pytest.approx(plain.chi2, abs=1e-9)
    assert np.nanmax(np.abs(turned.residual)) < 1e-6  # the residual wrapped, not 360


def test_without_sigma_chi2_is_not_tested(tmp_path: Path) -> None:
    data = ff.read_ellipsometry(
        _psi_delta_file(tmp_path / "s.csv", [65.0, 70.0], 420.0, sigma=False)
    )
    found = ff.fit_stack(OXIDE, data)
    assert math.isnan(found.chi2_dof) and math.isnan(found.p_value) and not found.misfit
    assert found.values["oxide.thickness_nm"] == pytest.approx(420.0, abs=1e-4)


def _nebraska(path: Path, to: Path, woollam: bool = False) -> Path:
    """``path``'s points with Delta negated (an ellipsometer's Nebraska convention), as a
    text file of columns or as a WVASE export."""
    rows = [line.split(",") for line in path.read_text().splitlines()]
    flipped = [[*r[:3], repr(-float(r[3])), *r[4:]] for r in rows[1:]]
    if woollam:
        head = "sample\nVASEmethod[EllipsometerType=5, Isotropic]\nOriginal[x.dat]\nnm\n"
        to.write_text(head + "".join("\t".join([r[1], r[0], *r[2:]]) + "\n" for r in flipped))
    else:
        to.write_text("\n".join(",".join(r) for r in [rows[0], *flipped]) + "\n")
    return to


@pytest.mark.parametrize("sigma", [True, False])
def test_delta_of_the_other_convention_is_flagged_and_read_when_told(
    tmp_path: Path, sigma: bool
) -> None:
    """An ellipsometer's Delta (exp(+i omega t)) read as this package's fits no thickness,
    or fits one of another sample without sigma; the fit says which convention fits."""
    ours = _psi_delta_file(tmp_path / "ours.csv", [65.0, 70.0], 420.0, sigma=sigma)
    theirs = _nebraska(ours, tmp_path / "theirs.csv")
    misread = ff.fit_stack(OXIDE, ff.read_ellipsometry(theirs))
    assert misread.misfit and misread.flagged
    assert "looks to be in the nebraska convention" in misread.reason
    assert "--delta-convention nebraska" in misread.reason
    told = ff.fit_stack(OXIDE, ff.read_ellipsometry(theirs, delta_convention="nebraska"))
    assert not told.flagged, told.reason
    assert told.values["oxide.thickness_nm"] == pytest.approx(420.0, abs=1e-4)


def test_a_woollam_export_is_fitted_in_its_convention(tmp_path: Path) -> None:
    ours = _psi_delta_file(tmp_path / "ours.csv", [65.0, 70.0], 420.0)
    export = ff.read_ellipsometry(_nebraska(ours, tmp_path / "w.dat", woollam=True))
    assert export.delta_convention == "nebraska"
    found = ff.fit_stack(OXIDE, export)
    assert not found.flagged, found.reason
    assert found.values["oxide.thickness_nm"] == pytest.approx(420.0, abs=1e-4)
    as_written = ff.read_ellipsometry(tmp_path / "w.dat", delta_convention="physics")
    misread = ff.fit_stack(OXIDE, as_written)
    assert misread.misfit and "looks to be in the nebraska convention, not the physics" in (
        misread.reason
    )


def _tmm_reflectance(
    path: Path, n: float, d: float, substrate: float, noise: float = 0.0, scale: float = 1.0
) -> Path:
    """Unpolarised R of a film from tmm's coh_tmm (an independent implementation), times a
    detector's ``scale``."""
    rng = np.random.default_rng(7)
    rows = ["wavelength_nm,theta_deg,R,sigma"]
    for w in np.arange(420.0, 741.0, 40.0):
        for t in (0.0, 20.0, 40.0, 60.0):
            media, layers = [1.0, n, substrate], [np.inf, d, np.inf]
            r = scale * np.mean(
                [tmm.coh_tmm(p, media, layers, math.radians(t), w)["R"] for p in "sp"]
            )
            rows.append(f"{w},{t},{float(r + rng.normal(0, noise))!r},0.001")
    path.write_text("\n".join(rows) + "\n")
    return path


def test_index_and_thickness_from_tmm_reflectance(tmp_path: Path) -> None:
    """tmm's R of n = 2.05, d = 247 nm on glass, fitted from n = 1.9, d = 150 nm."""
    found = ff.fit_stack(
        FILM, ff.read_measurements(_tmm_reflectance(tmp_path / "r.csv", 2.05, 247.0, 1.52))
    )
    assert not found.flagged, found.reason
    assert found.values["film.n"] == pytest.approx(2.05, rel=1e-8)
    assert found.values["film.thickness_nm"] == pytest.approx(247.0, rel=1e-8)
    refit = found.fitted_stack()
    assert refit.free["film.n"].start == pytest.approx(found.values["film.n"])


def test_a_film_under_a_held_layer_is_fitted(tmp_path: Path) -> None:
    """A known 10 nm cap (held) over an oxide of free thickness: every held thickness had
    met the candidates' arrays in one list and crashed the fit with a raw TypeError."""
    rows = ["wavelength_nm,theta_deg,R,sigma"]
    for w in np.arange(420.0, 741.0, 40.0):
        for t in (0.0, 20.0, 40.0, 60.0):
            media, layers = [1.0, 2.0, N_FILM, N_SUB], [np.inf, 10.0, 212.0, np.inf]
            r = np.mean([tmm.coh_tmm(p, media, layers, math.radians(t), w)["R"] for p in "sp"])
            rows.append(f"{w},{t},{float(r)!r},0.001")
    (tmp_path / "r.csv").write_text("\n".join(rows) + "\n")
    capped = Stack(
        "air",
        [
            Layer(2.0, 10.0, name="cap"),
            Layer(N_FILM, StackParameter(100.0, 0.0, 600.0), name="oxide"),
        ],
        N_SUB,
    )
    found = ff.fit_stack(capped, ff.read_measurements(tmp_path / "r.csv"))
    assert not found.flagged, found.reason
    assert found.values["oxide.thickness_nm"] == pytest.approx(212.0, rel=1e-8)
    with jax.enable_x64(True):
        d = capped.thickness_nm({"oxide.thickness_nm": jnp.array([1.0, 2.0, 3.0])})
    np.testing.assert_array_equal(np.asarray(d), [[10.0, 1.0], [10.0, 2.0], [10.0, 3.0]])


def test_a_film_of_nearly_its_substrates_index_under_a_cap_is_found(tmp_path: Path) -> None:
    """A free index near its substrate's (1.50 on N-BK7) has a valley narrower than the four
    index starts: from their minima the fit had ended at d = 287 nm, chi2/dof 17, "the stack
    does not describe the data". A misfit sends the thickness grid round again at the best
    fit's index, where the valley is."""
    capped = Stack(
        "air",
        [
            Layer(2.0, 10.0, name="cap"),
            Layer(Medium(n=StackParameter(1.6, 1.3, 2.5)), StackParameter(100.0, 0.0, 400.0),
                  name="film"),
        ],
        "bk7",
    )  # fmt: skip
    glass = ff.materials.load("bk7")
    rows = ["wavelength_nm,theta_deg,R,sigma"]
    for w in np.arange(400.0, 776.0, 25.0):
        for t in (0.0, 20.0, 40.0, 60.0):
            media, layers = [1.0, 2.0, 1.50, glass.at(w)[0]], [np.inf, 10.0, 120.0, np.inf]
            r = np.mean([tmm.coh_tmm(p, media, layers, math.radians(t), w)["R"] for p in "sp"])
            rows.append(f"{w},{t},{float(r)!r},0.0005")
    (tmp_path / "r.csv").write_text("\n".join(rows) + "\n")
    found = ff.fit_stack(capped, ff.read_measurements(tmp_path / "r.csv"))
    assert not found.flagged, found.reason
    assert found.values["film.n"] == pytest.approx(1.50, rel=1e-7)
    assert found.values["film.thickness_nm"] == pytest.approx(120.0, rel=1e-7)


def test_noisy_tmm_reflectance_lands_within_its_error_bars(tmp_path: Path) -> None:
    found = ff.fit_stack(
        FILM, ff.read_measurements(_tmm_reflectance(tmp_path / "r.csv", 2.05, 247.0, 1.52, 1e-3))
    )
    assert not found.flagged, found.reason
    for name, truth in (("film.n", 2.05), ("film.thickness_nm", 247.0)):
        assert abs(found.values[name] - truth) < 4 * found.stderr[name], name
    assert 0.5 < found.chi2_dof < 1.6


def test_a_wrong_substrate_is_a_misfit(tmp_path: Path) -> None:
    """The film fitted with glass of 1.52 to data over sapphire-like 1.77: flagged, not a
    confident thickness."""
    found = ff.fit_stack(
        FILM, ff.read_measurements(_tmm_reflectance(tmp_path / "r.csv", 2.05, 247.0, 1.77, 1e-3))
    )
    assert found.misfit and found.flagged
    assert "does not describe the data" in found.reason


def test_a_detector_scale_is_a_misfit_until_it_is_fitted(tmp_path: Path) -> None:
    """R 5 % low (a detector's normalisation): the film alone misfits (n = 2.014 +- 0.001,
    chi2/dof 4.5), flagged; with a free scale the film and the scale come back within their
    error bars, unflagged. (At 3 % low, 36 points give chi2/dof 1.9, p = 0.0014: too few
    to tell.)"""
    data = ff.read_measurements(
        _tmm_reflectance(tmp_path / "r.csv", 2.05, 247.0, 1.52, 1e-3, scale=0.95)
    )
    assert ff.fit_stack(FILM, data).misfit
    found = ff.fit_stack(FILM, data, free_scale=True)
    assert not found.flagged, found.reason
    truth = {"film.n": 2.05, "film.thickness_nm": 247.0, "scale": 0.95}
    for name, value in truth.items():
        assert abs(found.values[name] - value) < 4 * found.stderr[name], name
    assert found.num_parameters == 3 and "scale" in found.summary()["parameters"]
    assert np.nanmax(np.abs(found.residual)) < 4e-3  # data minus the scaled fit


def test_an_angle_offset_of_psi_and_delta_is_fitted(tmp_path: Path) -> None:
    """An ellipsometer's angle of incidence 0.3 degrees above its reading: the thickness
    alone misfits; with a free offset both are recovered. A scale of psi and Delta, ratios
    in which it cancels, is refused."""
    angles = [60.0, 65.0, 70.0, 75.0]
    path = _psi_delta_file(tmp_path / "e.csv", [a + 0.3 for a in angles], 420.0)
    path.write_text(path.read_text().replace("60.3,", "60.0,").replace("65.3,", "65.0,")
                    .replace("70.3,", "70.0,").replace("75.3,", "75.0,"))  # fmt: skip
    data = ff.read_ellipsometry(path)
    assert ff.fit_stack(OXIDE, data).misfit
    found = ff.fit_stack(OXIDE, data, free_theta_offset=True)
    assert not found.flagged, found.reason
    assert found.values["theta_offset_deg"] == pytest.approx(0.3, abs=1e-6)
    assert found.values["oxide.thickness_nm"] == pytest.approx(420.0, abs=1e-4)
    assert np.nanmax(np.abs(found.residual)) < 1e-6  # data minus the offset fit
    with pytest.raises(ValueError, match="free_scale: psi and Delta are ratios"):
        ff.fit_stack(OXIDE, data, free_scale=True)


def test_an_opaque_layer_is_flagged_when_its_bound_fits_as_well(tmp_path: Path) -> None:
    """700 nm of an absorber (n = 4 + 0.6i: light dies within about 100 nm) on glass: every
    thickness above about 560 nm gives the same R, so the curvature's error bar (880 +- 243)
    misleads. Its bound of 2000 nm fits within delta chi2 < 4: flagged, and said why."""
    absorber = 4.0 + 0.6j
    truth = Stack("air", [Layer(absorber, 700.0, name="f")], 1.52)
    angles, wavelengths = [0.0, 30.0, 60.0], np.linspace(500, 700, 21)
    theta, w = (a.reshape(-1) for a in np.meshgrid(angles, wavelengths, indexing="ij"))
    with jax.enable_x64(True):
        r = np.asarray(truth.reflectance(np.cos(np.radians(theta)), w))
    r = r + np.random.default_rng(0).normal(0.0, 1e-3, r.shape)
    rows = ["wavelength_nm,theta_deg,R,sigma"]
    rows += [f"{a},{b},{float(c)!r},0.001" for a, b, c in zip(w, theta, r, strict=True)]
    (tmp_path / "r.csv").write_text("\n".join(rows) + "\n")
    free = Stack("air", [Layer(absorber, StackParameter(100.0, 0.0, 2000.0), name="f")], 1.52)
    found = ff.fit_stack(free, ff.read_measurements(tmp_path / "r.csv"))
    assert found.poorly_determined and found.flagged
    assert "f.thickness_nm = 2000, its bound, fits within delta chi2 < 4" in found.reason


@pytest.mark.parametrize(
    ("upper", "words"),
    [(1e5, "not every period was tried; narrow its bounds"), (math.inf, "give it a max")],
)
def test_a_start_grid_that_may_miss_a_period_is_flagged(
    tmp_path: Path, upper: float, words: str
) -> None:
    """0-100 um: 400 grid points are 250 nm apart, wider than the film's 216 nm period, so a
    period's basin may hold none; no upper bound: the grid stops at a guess. Either fit is
    flagged with what to do, whatever it found."""
    stack = Stack("air", [Layer(N_FILM, StackParameter(100.0, 0.0, upper), name="oxide")], N_SUB)
    data = ff.read_ellipsometry(_psi_delta_file(tmp_path / "s.csv", [60.0, 70.0], 420.0))
    found = ff.fit_stack(stack, data)
    assert found.poorly_determined and words in found.reason


HEADER = "theta_deg,wavelength_nm,psi_deg,delta_deg"
FREE_D = StackParameter(100.0, 0.0, 600.0)


# --- bad input ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("theta_deg,wavelength_nm,psi_deg\n70,600,30\n", "missing column 'delta_deg'"),
        ("theta_deg,wavelength_nm,psi_deg,delta_deg,rho\n70,600,30,10,1\n", "unknown column"),
        ("theta_deg,wavelength_nm,psi_deg,delta_deg\n70,600,95,10\n", "line 2, column psi_deg"),
        ("theta_deg,wavelength_nm,psi_deg,delta_deg\n90,600,30,10\n", "column theta_deg"),
        ("theta_deg,wavelength_nm,psi_deg,delta_deg\n70,600,30,400\n", "column delta_deg"),
        ("theta_deg,wavelength_nm,psi_deg,delta_deg\n70,-5,30,10\n", "column wavelength_nm"),
        ("theta_deg,wavelength_nm,psi_deg,delta_deg\n70,600,30\n", "line 2: expected 4 cells"),
        ("theta_deg,wavelength_nm,psi_deg,delta_deg\n70,600,x,10\n", "line 2, column psi_deg"),
        ("theta_deg,wavelength_nm,psi_deg,delta_deg\n70,600,30,nan\n", "column delta_deg"),
        (HEADER + "\n70,600,30,1\n70,600,31,2\n", "line 3: theta 70"),
        (HEADER + ",sigma_psi\n70,600,30,1,0.1\n", "sigma_psi and sigma_delta"),
        (HEADER + ",sigma_psi,sigma_delta\n70,600,30,1,0,1\n", "column sigma_psi"),
        ("70,600,30,1\n", "missing header row"),
        ("theta_deg,wavelength_nm,psi_deg,delta_deg\n", "no data rows"),
        ("# n_i=zero\ntheta_deg,wavelength_nm,psi_deg,delta_deg\n70,600,30,1\n", "n_i='zero'"),
        (HEADER + "\n1.13,600,30,10\n1.22,600,31,12\n", "theta_deg: every angle lies within"),
        (HEADER + "\n70,0.6,30,10\n", "wavelength 0.6 nm is below 10 nm; looks like µm"),
        (HEADER + "\n70,600,0.52,-1.9\n65,600,0.55,-2.1\n", "psi_deg and delta_deg"),
    ],
)  # fmt: skip
def test_bad_ellipsometry_files_get_one_line(tmp_path: Path, text: str, words: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ff.MeasurementError) as error:
        ff.read_ellipsometry(path)
    message = str(error.value)
    assert "\n" not in message and str(path) in message and words in message


@pytest.mark.parametrize(
    "header",
    [
        "AOI,Wavelength (nm),Psi,Delta,psi_err,delta_err",
        "Angle of incidence (deg);Wavelength/nm;Psi (deg);Delta [deg];sigma_psi;sigma_delta",
        "theta_rad,wavelength_um,psi_rad,delta_rad,sigma_psi (rad),sigma_delta (rad)",
    ],
)
def test_instruments_column_names_and_units_are_read(tmp_path: Path, header: str) -> None:
    """The same points under the names and units instruments write: one reading."""
    points = [(70.0, 600.0, 30.0, -100.0, 0.02, 0.05), (65.0, 400.0, 31.0, 170.0, 0.02, 0.05)]
    radians, microns = "rad" in header, "um" in header
    delimiter = ";" if ";" in header else ","
    rows = [header]
    for t, w, p, d, sp, sd in points:
        angles = [math.radians(x) if radians else x for x in (t, p, d, sp, sd)]
        cells = [angles[0], w / 1000 if microns else w, *angles[1:]]
        rows.append(delimiter.join(repr(float(c)) for c in cells))
    path = tmp_path / "e.csv"
    path.write_text("\n".join(rows) + "\n")
    data = ff.read_ellipsometry(path)
    assert data.wavelength_nm.tolist() == pytest.approx([400.0, 600.0])
    first = data.curves[0]
    assert first.theta_deg.tolist() == pytest.approx([65.0])
    assert first.psi_deg.tolist() == pytest.approx([31.0])
    assert first.delta_deg.tolist() == pytest.approx([170.0])
    assert first.sigma_delta is not None and first.sigma_delta.tolist() == pytest.approx([0.05])


def test_the_reader_groups_by_wavelength_and_keeps_lines(tmp_path: Path) -> None:
    path = tmp_path / "e.csv"
    path.write_text(
        "# n_i=1.0\ntheta_deg;wavelength_nm;psi_deg;delta_deg\n"
        "70;500;30;-100\n65;400;31;170\n70;400;32;-179\n"
    )
    data = ff.read_ellipsometry(path)
    assert data.wavelength_nm.tolist() == [400.0, 500.0]
    assert data.curves[0].theta_deg.tolist() == [65.0, 70.0]
    assert data.curves[0].lines.tolist() == [4, 5] and data.n_i_line == 1


def test_refusals_name_the_problem(tmp_path: Path) -> None:
    psi_delta = ff.read_ellipsometry(_psi_delta_file(tmp_path / "p.csv", [70.0], 150.0))
    held = Stack("air", [Layer(1.46, 100.0)], N_SUB)
    with pytest.raises(ValueError, match="no free parameter"):
        ff.fit_stack(held, psi_delta)
    thick = Stack("air", [Layer(1.5, StackParameter(1e6, 0, 2e6), incoherent=True)], 1.5)
    with pytest.raises(ValueError, match="coherent stack"):
        ff.fit_stack(thick, psi_delta)
    path = tmp_path / "r.csv"
    path.write_text("theta_deg,R\n10,0.1\n20,0.1\n30,0.1\n")
    with pytest.raises(ValueError, match="no wavelength column"):
        ff.fit_stack(FILM, ff.read_measurements(path))
    other = tmp_path / "n_i.csv"
    other.write_text("# n_i=1.33\n" + (tmp_path / "p.csv").read_text())
    with pytest.raises(ValueError, match=r"n_i=1.33 differs from the stack's ambient"):
        ff.fit_stack(OXIDE, ff.read_ellipsometry(other))
    two = tmp_path / "two.csv"
    two.write_text("wavelength_nm,theta_deg,R\n500,10,0.1\n500,20,0.1\n")
    with pytest.raises(ValueError, match="2 points for 2 free parameters"):
        ff.fit_stack(FILM, ff.read_measurements(two))
    glass = Stack("air", [Layer(1.46, StackParameter(100.0, 0.0, 600.0))], "bk7")
    far = tmp_path / "far.csv"
    far.write_text("theta_deg,wavelength_nm,psi_deg,delta_deg\n70,900,30,10\n65,900,31,12\n")
    with pytest.raises(ValueError, match="substrate: bk7 is tabulated over 380-780 nm"):
        ff.fit_stack(glass, ff.read_ellipsometry(far))
    # a dispersion model past its range of validity is refused as a table past its ends
    cauchy = Medium(
        dispersion=ff.dispersion.Cauchy(), coefficients={"A": 1.45, "B": 0.0035, "C": 0.0}
    )
    film = Stack("air", [Layer(cauchy, StackParameter(100.0, 0.0, 600.0), name="film")], N_SUB)
    deep = tmp_path / "deep.csv"
    deep.write_text("theta_deg,wavelength_nm,psi_deg,delta_deg\n70,250,30,10\n65,250,31,12\n")
    words = "film: wavelength_nm: 250 nm is outside the cauchy model's range of validity"
    with pytest.raises(ValueError, match=words):
        ff.fit_stack(film, ff.read_ellipsometry(deep))
    with pytest.raises(ValueError, match=words):
        film.reflectance(np.ones(1), 250.0)


@pytest.mark.parametrize(
    ("stack", "words"),
    [
        (lambda: Stack("air", [Layer(Medium(n=2.0, k=-0.1), FREE_D)], N_SUB), "k = -0.1"),
        (lambda: Stack("air", [Layer(Medium(n=-2.0), FREE_D)], N_SUB), "n = -2"),
        (
            lambda: Stack(Medium(n=1.0, k=0.1), [Layer(2.0, FREE_D)], N_SUB),
            r"ambient has n \+ ik = 1 \+ 0.1i",
        ),
    ],
)
def test_media_the_formulas_do_not_hold_for_are_refused(
    tmp_path: Path, stack: object, words: str
) -> None:
    """An index with n <= 0 or k < 0, or an absorbing ambient, makes every reflectance no
    number: refused in one line (the fit had reported thickness 0 +- inf as 'not
    converged')."""
    data = ff.read_ellipsometry(_psi_delta_file(tmp_path / "p.csv", [70.0], 150.0))
    with pytest.raises(ValueError, match=words) as error:
        ff.fit_stack(stack(), data)  # type: ignore[operator]
    assert "\n" not in str(error.value)


def test_a_film_matching_its_substrate_has_no_thickness_to_report(tmp_path: Path) -> None:
    """A film of the substrate's own index: R does not depend on its thickness, whose error
    bar (6.6e14 nm) is far wider than its bounds; flagged, not 'converged' (it was)."""
    rows = ["wavelength_nm,theta_deg,R,sigma"]
    rng = np.random.default_rng(2)
    for w in np.arange(400.0, 761.0, 40.0):
        for t in (0.0, 20.0, 40.0, 60.0):
            r = np.mean(
                [
                    tmm.coh_tmm(p, [1.0, 1.52], [np.inf, np.inf], math.radians(t), w)["R"]
                    for p in "sp"
                ]
            )
            rows.append(f"{w},{t},{float(r + rng.normal(0, 1e-3))!r},0.001")
    path = tmp_path / "matched.csv"
    path.write_text("\n".join(rows) + "\n")
    matched = Stack("air", [Layer(1.52, StackParameter(100.0, 0.0, 800.0), name="film")], 1.52)
    found = ff.fit_stack(matched, ff.read_measurements(path))
    assert found.poorly_determined and found.flagged
    assert "wider than its parameter's bounds" in found.reason or "no effect" in found.reason


def test_a_free_index_is_tried_on_both_sides_of_its_substrates(tmp_path: Path) -> None:
    """20 nm of n = 1.40 on 1.52, the index started at 1.6: a solve from there stalls where
    the film matches its substrate and vanishes (it had ended at n = 1.566, chi2/dof 2560,
    flagged a misfit of a stack that is right). The index's starts span its bounds."""
    low = Stack(
        "air",
        [Layer(Medium(n=StackParameter(1.6, 1.3, 2.2)), StackParameter(50.0, 0.0, 300.0),
               name="film")],
        1.52,
    )  # fmt: skip
    rng = np.random.default_rng(0)
    w, theta = (a.reshape(-1) for a in np.meshgrid(np.arange(450.0, 701.0, 25.0),
                                                   [30.0, 40.0, 50.0], indexing="ij"))  # fmt: skip
    truth = {"film.n": 1.40, "film.thickness_nm": 20.0}
    with jax.enable_x64(True):
        psi, delta = (np.asarray(x) for x in low.ellipsometry(np.cos(np.radians(theta)), w,
                                                              values=truth))  # fmt: skip
    psi, delta = psi + rng.normal(0, 0.02, psi.shape), delta + rng.normal(0, 0.05, delta.shape)
    rows = [HEADER + ",sigma_psi,sigma_delta"]
    points = zip(theta, w, psi.tolist(), delta.tolist(), strict=True)
    rows += [f"{t},{x},{p!r},{d!r},0.02,0.05" for t, x, p, d in points]
    path = tmp_path / "low.csv"
    path.write_text("\n".join(rows) + "\n")
    found = ff.fit_stack(low, ff.read_ellipsometry(path))
    assert not found.flagged, found.reason
    for name, value in truth.items():
        assert abs(found.values[name] - value) < 4 * found.stderr[name], name


def test_r_s_and_r_p_files_are_fitted_jointly(tmp_path: Path) -> None:
    """R_s and R_p columns (tmm's) fitted together: the same film as from unpolarised R."""
    rows = ["wavelength_nm,theta_deg,R_s,R_p,sigma_s,sigma_p"]
    for w in (450.0, 550.0, 650.0):
        for t in (10.0, 35.0, 60.0, 75.0):
            media, layers = [1.0, 2.05, 1.52], [np.inf, 247.0, np.inf]
            r_s, r_p = (tmm.coh_tmm(p, media, layers, math.radians(t), w)["R"] for p in "sp")
            rows.append(f"{w},{t},{float(r_s)!r},{float(r_p)!r},0.001,0.001")
    path = tmp_path / "sp.csv"
    path.write_text("\n".join(rows) + "\n")
    data = ff.read_measurements(path)
    assert data.polarization == "sp"
    found = ff.fit_stack(FILM, data)
    assert not found.flagged, found.reason
    assert found.values["film.n"] == pytest.approx(2.05, rel=1e-8)
    assert found.values["film.thickness_nm"] == pytest.approx(247.0, rel=1e-8)
    assert found.residual.shape == (2, 12)


def test_minima_ruled_out_by_their_bound_change_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    """The shipped psi/Delta file: the three wrong minima are ruled out by their chi2 on the
    thinned copy, and the fit is the one that solves every minimum on every point."""
    root = Path(__file__).resolve().parents[1]
    stack = Stack.from_toml(root / "data" / "stacks" / "oxide_film_fit.toml")
    data = ff.read_ellipsometry(root / "data" / "synthetic" / "oxide_film_psi_delta_noisy.csv")
    found = ff.fit_stack(stack, data)
    monkeypatch.setattr(stack_fit, "THINNED_POINTS", 10**9)  # no thinned copy
    every = ff.fit_stack(stack, data)
    assert found.starts == (every.starts[0], 1, 3) and every.starts[1:] == (4, 0)
    assert found.message == every.message == "converged"
    assert found.chi2 == pytest.approx(every.chi2, rel=1e-9)
    for name, value in every.values.items():
        assert abs(found.values[name] - value) < 1e-4 * every.stderr[name], name
        assert found.stderr[name] == pytest.approx(every.stderr[name], rel=1e-6)


def test_a_period_common_to_every_wavelength_survives_the_bound(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """At wavelengths 2 D g / m (m = 1 to 4) a film of thickness d and one of d + D give the
    same psi and Delta at every wavelength: the minima ruled out on a thinned copy of two
    wavelengths are others, and the ambiguity is still flagged."""
    g = math.sqrt(N_FILM**2 - math.sin(math.radians(70.0)) ** 2)
    rows = ["theta_deg,wavelength_nm,psi_deg,delta_deg,sigma_psi,sigma_delta"]
    with jax.enable_x64(True):
        for w in (1000.0 * g / m for m in (1, 2, 3, 4)):
            psi, delta = OXIDE.ellipsometry(
                math.cos(math.radians(70.0)), w, values={"oxide.thickness_nm": 50.0}
            )
            rows.append(f"70,{w!r},{float(psi)!r},{float(delta)!r},0.01,0.02")
    path = tmp_path / "common.csv"
    path.write_text("\n".join(rows) + "\n")
    monkeypatch.setattr(stack_fit, "THINNED_POINTS", 2)  # two of the four wavelengths
    monkeypatch.setattr(stack_fit, "SAMPLES_PER_FRINGE", 0)
    found = ff.fit_stack(OXIDE, ff.read_ellipsometry(path))
    assert found.starts[2] > 0  # some minima were ruled out
    assert found.ambiguous and found.message == "ambiguous"
    thicknesses = sorted([found.values["oxide.thickness_nm"]] + [
        a["oxide.thickness_nm"] for a in found.alternatives
    ])  # fmt: skip
    assert thicknesses == pytest.approx([50.0, 550.0], abs=1e-6)


def test_noisy_data_over_a_narrow_band_stay_ambiguous(tmp_path: Path) -> None:
    """201 wavelengths over 0.5 nm with psi and Delta to 2 and 4 degrees (seeded noise): d and
    d + one period fit alike, and the minima ruled out on the thinned copy are not that one."""
    rng = np.random.default_rng(3)
    rows = ["theta_deg,wavelength_nm,psi_deg,delta_deg,sigma_psi,sigma_delta"]
    with jax.enable_x64(True):
        for w in np.linspace(600.0, 600.5, 201):
            psi, delta = OXIDE.ellipsometry(
                math.cos(math.radians(70.0)), float(w), values={"oxide.thickness_nm": 150.0}
            )
            noisy = float(psi) + rng.normal(0, 2.0), float(delta) + rng.normal(0, 4.0)
            rows.append(f"70,{float(w)!r},{noisy[0]!r},{noisy[1]!r},2,4")
    path = tmp_path / "narrow.csv"
    path.write_text("\n".join(rows) + "\n")
    found = ff.fit_stack(OXIDE, ff.read_ellipsometry(path))
    assert found.starts[2] > 0 and found.ambiguous
    (other,) = found.alternatives
    gap = other["oxide.thickness_nm"] - found.values["oxide.thickness_nm"]
    period = 600.0 / (2 * math.sqrt(N_FILM**2 - math.sin(math.radians(70.0)) ** 2))
    assert gap == pytest.approx(period, rel=0.01)
    assert other["chi2"] - found.chi2 < 4
