"""Column names of measurement files: the quantity and unit each names, and which columns
make the curves (long or wide files, unpolarised, s, p or both).

The names are documented in :mod:`fresnel_fit.io`.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from ._table import MeasurementError

POLARIZATIONS = ("unpolarized", "s", "p", "sp")


# --- column names ----------------------------------------------------------------------
_BASES = {
    **dict.fromkeys(("theta", "angle", "aoi", "angle_of_incidence", "incidence_angle"), "theta"),
    **dict.fromkeys(("r", "reflectance"), "R"),
    **dict.fromkeys(("r_s", "rs", "reflectance_s"), "R_s"),
    **dict.fromkeys(("r_p", "rp", "reflectance_p"), "R_p"),
    **dict.fromkeys(("sigma", "uncertainty", "error", "sigma_r"), "sigma"),
    **dict.fromkeys(("sigma_s", "uncertainty_s", "error_s", "sigma_rs", "sigma_r_s"), "sigma_s"),
    **dict.fromkeys(("sigma_p", "uncertainty_p", "error_p", "sigma_rp", "sigma_r_p"), "sigma_p"),
    **dict.fromkeys(("wavelength", "lambda", "wl", "λ"), "wavelength"),
}
_UNITS = {
    **dict.fromkeys(("deg", "degree", "degrees", "°", "º"), "deg"),
    **dict.fromkeys(("rad", "radian", "radians"), "rad"),
    **dict.fromkeys(("%", "percent", "pct"), "percent"),
    **dict.fromkeys(("a.u.", "au", "-", "1", "fraction"), "fraction"),
    "nm": "nm",
    **dict.fromkeys(("um", "µm", "μm", "micron", "microns"), "um"),
}
_SUFFIXES = ("deg", "rad", "percent", "pct", "nm", "um", "µm", "μm")
_KIND = {"deg": "angle", "rad": "angle", "percent": "ratio", "fraction": "ratio"}
_KIND |= {"nm": "length", "um": "length"}
_QUANTITY_KIND = {"theta": "angle", "wavelength": "length"}
_WITH_UNIT = re.compile(r"(.+?)\s*[(\[]\s*(.*?)\s*[)\]]")
_WIDE = re.compile(
    r"(?:(r|reflectance|sigma|uncertainty|error)_?)?(\d+(?:\.\d*)?)_?"
    r"(nm|um|µm|μm|deg|degree|degrees|°|º|rad)?"
)
#: A polarised column of one wavelength or angle (``Rs_20deg``, ``R_p_450``, ``sigma_s_20deg``):
#: a layout this reader does not take, refused rather than ignored (the file would then read
#: as missing its angles, or worse, as another layout).
_POLARISED_WIDE = re.compile(
    r"(?:r_?|reflectance_?|sigma_?r?_?|uncertainty_?|error_?)[sp]_?\d+(?:\.\d*)?_?"
    r"(?:nm|um|µm|μm|deg|degree|degrees|°|º|rad)?"
)
KNOWN_NAMES = (
    "theta_deg, theta, angle, aoi, theta (deg), theta_rad; R, reflectance, R (%), R_percent; "
    "R_s, R_p; sigma, uncertainty, error, sigma_s, sigma_p; wavelength_nm, wavelength (nm), "
    "wavelength_um, lambda_nm; R_<nm> or <nm> for one column per wavelength; beside a "
    "wavelength column, R_<deg>deg, <deg>° or <deg> for one column per angle"
)


@dataclass(frozen=True)
class Column:
    """A header cell read as a quantity: its place, name, unit and (wide files) the
    wavelength or angle of its values. A bare number (``550``) is a wavelength, or an angle
    beside a wavelength column (:func:`layout_of`)."""

    index: int
    name: str
    quantity: str  # theta, R, R_s, R_p, sigma, sigma_s, sigma_p, wavelength
    unit: str | None  # deg, rad, percent, fraction, nm, um; None where the name gives none
    wavelength_nm: float | None = None  # a column of one wavelength (wide files)
    theta_deg: float | None = None  # a column of one angle (wide files by angle)
    bare: bool = False  # named by a number alone: a wavelength or an angle


class Name(NamedTuple):
    """What a column name says: its quantity, unit token, and a wide column's wavelength or
    angle (``at``, in nm or degrees, ``kind`` "length" or "angle", None for a bare number)."""

    quantity: str
    unit: str | None
    at: float | None = None
    kind: str | None = None


def unit_of(token: str) -> str | None:
    return _UNITS.get(token.strip().strip("()[]").strip().casefold())


def parse_name(name: str) -> Name | None:
    """What a column name says (:class:`Name`), or None if it is not known."""
    text, unit = name.strip().casefold(), None
    match = _WITH_UNIT.fullmatch(text)
    if match:
        text, unit = match.group(1), match.group(2)
    elif "/" in text:
        text, unit = (part.strip() for part in text.rsplit("/", 1))
    elif len(text) > 1 and "%" in (text[0], text[-1]):  # "%R", "R %": a spectrometer's
        text, unit = text.strip("%").strip(), "%"
    text = re.sub(r"[\s\-]+", "_", text)
    if unit is None:
        for suffix in _SUFFIXES:
            if text.endswith("_" + suffix) and len(text) > len(suffix) + 1:
                text, unit = text[: -len(suffix) - 1], suffix
                break
    if text in _BASES:
        return Name(_BASES[text], unit)
    wide = _WIDE.fullmatch(text)
    if wide is None:
        return None
    quantity = "sigma" if wide.group(1) in ("sigma", "uncertainty", "error") else "R"
    at = wide.group(3)
    if unit is not None and _KIND.get(unit_of(unit) or "") in ("length", "angle"):
        at, unit = unit, None  # "550 (nm)", "R_550_nm", "20 (deg)": the unit is the column's
    value = float(wide.group(2))
    if at is None:
        return Name(quantity, unit, value)
    at_unit = unit_of(at)
    if at_unit == "rad":
        return Name(quantity, unit, math.degrees(value), "angle")
    if at_unit == "deg":
        return Name(quantity, unit, value, "angle")
    return Name(quantity, unit, value * (1000.0 if at_unit == "um" else 1.0), "length")


def _kind(quantity: str) -> str:
    return _QUANTITY_KIND.get(quantity, "ratio")


_WHAT = {"angle": "an angle", "ratio": "a reflectance", "length": "a wavelength"}
_EXPECTED = {"angle": "deg, rad", "ratio": "%, a.u., -", "length": "nm, µm"}


def checked_unit(where: str, column: str, quantity: str, token: str | None) -> str | None:
    """The unit a name or units-row token gives, refused where it does not fit the quantity."""
    if token is None or not token.strip():
        return None
    unit, kind = unit_of(token), _kind(quantity)
    if unit is None or _KIND[unit] != kind:
        raise MeasurementError(
            f"{where}, column {column}: unit {token!r} does not fit {_WHAT[kind]}; "
            f"expected {_EXPECTED[kind]}"
        )
    return unit


def names(cells: list[str], mapped: Mapping[str, str]) -> list[Name | None]:
    """What each header cell names: ``mapped`` (a casefolded header name to a column
    name, from ``columns=``) first, then the known names."""
    return [parse_name(mapped.get(c.casefold(), c)) for c in cells]


# --- the columns -----------------------------------------------------------------------
def header_columns(
    path: Path, line: int, cells: list[str], mapped: Mapping[str, str], strict: bool
) -> tuple[list[Column], list[str]]:
    """The header's known columns, and the names of those ignored (refused if strict)."""
    where = f"{path}, line {line}"
    found: list[Column] = []
    ignored: list[str] = []
    for position, (cell, name) in enumerate(zip(cells, names(cells, mapped), strict=True), 1):
        if name is None:
            if strict:
                raise MeasurementError(
                    f"{where}, column {position} ({cell!r}): unknown column (--strict); "
                    f"expected {KNOWN_NAMES}, or --columns NAME={cell} to map it"
                )
            ignored.append(cell or f"column {position} (no name)")
            continue
        unit = checked_unit(where, cell, name.quantity, name.unit)
        place = {"wavelength_nm": name.at} if name.kind != "angle" else {"theta_deg": name.at}
        bare = name.at is not None and name.kind is None
        found.append(Column(position - 1, cell, name.quantity, unit, **place, bare=bare))
    _check_distinct(where, found)
    return found, ignored


def _check_distinct(where: str, found: list[Column]) -> None:
    """No two columns of one quantity at one wavelength or angle."""
    for i, a in enumerate(found):
        for b in found[i + 1 :]:
            if (a.quantity, a.wavelength_nm, a.theta_deg) == (
                b.quantity,
                b.wavelength_nm,
                b.theta_deg,
            ):
                if a.name == b.name:
                    raise MeasurementError(f"{where}: column {a.name!r} appears more than once")
                at = "" if a.wavelength_nm is None else f" at {a.wavelength_nm:g}"
                at += "" if a.wavelength_nm is None or a.bare else " nm"  # a bare number: either
                at += "" if a.theta_deg is None else f" at {a.theta_deg:g} degrees"
                raise MeasurementError(
                    f"{where}: columns {a.name!r} and {b.name!r} both give {a.quantity}{at}; "
                    "name one, or map it with --columns"
                )


@dataclass(frozen=True)
class Layout:
    """Which columns make the curves: angles, then per curve its R (and R_p) and sigmas.
    A file of one column per angle (``theta`` None) has a curve per wavelength, each with a
    point per angle column: ``curves`` then holds each angle's columns and angle."""

    polarization: str
    theta: Column | None
    wavelength: Column | None
    # per curve: (reflectance columns, sigma columns or None, wavelength of a wide column),
    # or per angle column: (its reflectance, its sigma or None, its angle)
    curves: tuple[tuple[tuple[Column, ...], tuple[Column, ...] | None, float | None], ...]
    unused: tuple[str, ...]  # columns left out by the polarization asked for


#: An ignored column of photon energies, or of a polariser's setting: ignored, it would merge
#: the rows of several energies (or of s and p) into one curve.
_ENERGY = re.compile(r"(photon_?)?energy.*|ev|e_?ev|.*[_(\[ ]ev[)\]]?")
_POLARISER = re.compile(r".*(polari[sz]|analy[sz]er).*|pol|te_?/?_?tm|s_?/_?p")
#: Ignored columns of wavenumbers or frequencies, which would merge the rows of every one of
#: them into one curve, each with how to give the wavelength instead.
_SPECTRAL = (
    (re.compile(r".*wave_?numbers?.*|.*cm-?1.*|.*cm\^-1.*|.*1/cm.*"), "1e7 / nu nm, nu in cm-1"),
    (
        re.compile(r"(freq(uency)?|f|nu)([_(\[].*)?|.*[_(\[](thz|ghz|hz)[)\]]?"),
        "299792.458 / f nm, f in THz",
    ),
)


def check_ignored(
    where: str, ignored: list[str], found: list[Column], polarization: str | None
) -> None:
    """A one-line refusal of ignored columns that say the rows are not one curve: polarised
    columns of one wavelength or angle each, photon energies without a wavelength column,
    a polariser's setting beside an unpolarised R column."""
    quantities = {c.quantity for c in found}
    wavelengths = "wavelength" in quantities or any(c.wavelength_nm is not None for c in found)
    for name in ignored:
        plain = re.sub(r"\s+", "", name.casefold())
        if _POLARISED_WIDE.fullmatch(plain):
            raise MeasurementError(
                f"{where}: column {name!r}: polarised columns of one angle or wavelength each "
                "are not read; give one row a point, with columns wavelength_nm, theta_deg, "
                "R_s and R_p (and sigma_s, sigma_p)"
            )
        if not wavelengths and _ENERGY.fullmatch(plain):
            raise MeasurementError(
                f"{where}: column {name!r}: photon energies are not read, and ignored they "
                "would merge every energy's rows into one curve; give a column wavelength_nm "
                "(1239.84 / E nm)"
            )
        for pattern, conversion in _SPECTRAL:
            if not wavelengths and pattern.fullmatch(plain):
                raise MeasurementError(
                    f"{where}: column {name!r}: wavenumbers and frequencies are not read, and "
                    "ignored they would merge the rows of every one into one curve; give a "
                    f"column wavelength_nm ({conversion})"
                )
        if polarization is None and "R" in quantities and _POLARISER.fullmatch(plain):
            raise MeasurementError(
                f"{where}: column {name!r}: the rows may be of different polarisations, which "
                "an R column reads as one unpolarised curve; give R_s and R_p columns, or "
                "--polarization s (or p) where every row is of one"
            )


def layout_of(where: str, found: list[Column], polarization: str | None) -> Layout:
    plain = [c for c in found if c.wavelength_nm is None and c.theta_deg is None]
    kinds = {c.quantity for c in plain}
    if any(c.theta_deg is not None for c in found) or (
        "wavelength" in kinds and "theta" not in kinds and any(map(_bare_angle, found))
    ):
        return _by_angle(where, found, polarization)
    by = {c.quantity: c for c in found if c.wavelength_nm is None}
    wide = [c for c in found if c.wavelength_nm is not None and c.quantity == "R"]
    wide_sigma = {
        c.wavelength_nm: c for c in found if c.wavelength_nm is not None and c.quantity == "sigma"
    }
    if "theta" not in by:
        raise MeasurementError(
            f"{where}: missing column 'theta_deg' (or theta, angle, aoi, theta_rad; "
            "--columns theta_deg=NAME maps another)"
        )
    present = set(by)
    if polarization is not None and polarization not in POLARIZATIONS:
        raise MeasurementError(
            f"{where}: polarization {polarization!r}: expected one of {', '.join(POLARIZATIONS)}"
        )
    if wide:
        return _wide(where, by, wide, wide_sigma, polarization)
    if wide_sigma:
        w = next(iter(wide_sigma.values()))
        raise MeasurementError(
            f"{where}: column {w.name!r} has no reflectance column R_{w.wavelength_nm:g}"
        )
    if "R" in present and present & {"R_s", "R_p", "sigma_s", "sigma_p"}:
        raise MeasurementError(
            f"{where}: give either R (unpolarised) or R_s and R_p (polarised), not both"
        )
    if "R" in present:
        if present & {"sigma_s", "sigma_p"}:
            raise MeasurementError(f"{where}: sigma_s/sigma_p go with R_s and R_p; use sigma")
        if polarization == "sp":
            raise MeasurementError(f"{where}: --polarization sp needs columns R_s and R_p")
        sigma = (by["sigma"],) if "sigma" in by else None
        return Layout(
            polarization or "unpolarized",
            by["theta"],
            by.get("wavelength"),
            (((by["R"],), sigma, None),),
            (),
        )
    if not present & {"R_s", "R_p"}:
        raise MeasurementError(
            f"{where}: missing column 'R' (or reflectance, R (%), R_s, R_p; --columns R=NAME "
            "maps another, --columns R_percent=NAME one in percent)"
        )
    if {"R_s", "R_p"} <= present:
        return _both(where, by, polarization)
    side = "s" if "R_s" in present else "p"
    other = "p" if side == "s" else "s"
    if polarization not in (None, side):
        raise MeasurementError(
            f"{where}: the file has R_{side} only (light {side}-polarised); "
            f"--polarization {polarization} disagrees (give R_{other} or R)"
        )
    if f"sigma_{other}" in present:
        raise MeasurementError(f"{where}: column sigma_{other} without R_{other}")
    sigmas = [by[k] for k in ("sigma", f"sigma_{side}") if k in by]
    if len(sigmas) > 1:
        raise MeasurementError(f"{where}: give sigma or sigma_{side}, not both")
    return Layout(
        side,
        by["theta"],
        by.get("wavelength"),
        (((by[f"R_{side}"],), tuple(sigmas) or None, None),),
        (),
    )


def _both(where: str, by: dict[str, Column], polarization: str | None) -> Layout:
    present = set(by)
    if "sigma" in present:
        raise MeasurementError(f"{where}: with R_s and R_p give sigma_s and sigma_p, not sigma")
    if ("sigma_s" in present) != ("sigma_p" in present):
        raise MeasurementError(f"{where}: give both sigma_s and sigma_p, or neither")
    if polarization == "unpolarized":
        raise MeasurementError(
            f"{where}: the file gives R_s and R_p; --polarization unpolarized needs R"
        )
    sides = "sp" if polarization in (None, "sp") else polarization
    r = tuple(by[f"R_{x}"] for x in sides)
    sigma = tuple(by[f"sigma_{x}"] for x in sides) if "sigma_s" in present else None
    unused = tuple(by[k].name for k in by if k[-2:] in ("_s", "_p") and k[-1] not in sides)
    return Layout(sides, by["theta"], by.get("wavelength"), ((r, sigma, None),), unused)


def _wide(
    where: str,
    by: dict[str, Column],
    wide: list[Column],
    wide_sigma: dict[float, Column],
    polarization: str | None,
) -> Layout:
    """One curve per wavelength column (``R_450``, ``550 nm``)."""
    for name in ("R", "R_s", "R_p", "sigma", "sigma_s", "sigma_p", "wavelength"):
        if name in by:
            raise MeasurementError(
                f"{where}: column {by[name].name!r} beside columns of one wavelength each "
                f"({wide[0].name!r}, ...); give one layout"
            )
    if polarization == "sp":
        raise MeasurementError(f"{where}: --polarization sp needs columns R_s and R_p")
    known = {c.wavelength_nm for c in wide}
    for w, column in wide_sigma.items():
        if w not in known:
            raise MeasurementError(f"{where}: column {column.name!r} has no reflectance column")
    curves = tuple(
        (
            (c,),
            (wide_sigma[c.wavelength_nm],) if c.wavelength_nm in wide_sigma else None,
            c.wavelength_nm,
        )
        for c in wide
    )
    if wide_sigma and len(wide_sigma) != len(wide):
        raise MeasurementError(f"{where}: give a sigma column for every wavelength, or none")
    return Layout(polarization or "unpolarized", by["theta"], None, curves, ())


def _by_angle(where: str, found: list[Column], polarization: str | None) -> Layout:
    """One curve per wavelength of a file of one column per angle (``R_20deg``, ``20°``,
    or a bare ``20`` beside a wavelength column), each row a wavelength."""
    angled = [
        dataclasses.replace(c, wavelength_nm=None, theta_deg=c.wavelength_nm)
        if _bare_angle(c)
        else c
        for c in found
    ]
    _check_distinct(where, angled)
    by = {c.quantity: c for c in angled if c.theta_deg is None}
    for c in angled:
        if c.wavelength_nm is not None or (c.theta_deg is None and c.quantity != "wavelength"):
            raise MeasurementError(
                f"{where}: column {c.name!r} beside columns of one angle each; give one layout "
                "(wavelength and R_<angle>deg columns, or theta_deg and R columns)"
            )
    if "wavelength" not in by:
        raise MeasurementError(f"{where}: columns of one angle each need a wavelength column")
    if polarization == "sp":
        raise MeasurementError(f"{where}: --polarization sp needs columns R_s and R_p")
    r = [c for c in angled if c.quantity == "R"]
    sigma = {c.theta_deg: c for c in angled if c.quantity == "sigma"}
    for angle, column in sigma.items():
        if angle not in {c.theta_deg for c in r}:
            raise MeasurementError(f"{where}: column {column.name!r} has no reflectance column")
    if sigma and len(sigma) != len(r):
        raise MeasurementError(f"{where}: give a sigma column for every angle, or none")
    curves = tuple(
        ((c,), (sigma[c.theta_deg],) if c.theta_deg in sigma else None, c.theta_deg) for c in r
    )
    return Layout(polarization or "unpolarized", None, by["wavelength"], curves, ())


def _bare_angle(column: Column) -> bool:
    """A column named by a number alone that can be an angle (beside a wavelength column,
    which makes it one); above 90 it stays the wavelength a bare number otherwise is."""
    return column.bare and column.wavelength_nm is not None and column.wavelength_nm <= 90
