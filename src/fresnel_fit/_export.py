"""``export``: a spectral index as files that renderers load (docs/export.md).

MaterialX (a ``conductor_bsdf`` with per-channel ``ior``/``extinction``, or a
``generalized_schlick_bsdf`` with F0 and F82 tint), Mitsuba 3 (a smooth ``conductor`` with
spectral or RGB ``eta``/``k``), OpenPBR (its metal's ``base_color``/``specular_color``, or
its dielectric's ``specular_ior``). Every export is the reflection of a smooth surface seen
from air; the RGB ones are judged against the exact colour over 0-90 degrees, clipped to
``[0, 1]`` (what an RGB renderer can show).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from . import materials
from ._approx import schlick_f82
from ._channel_index import THETA_DEG, channel_index
from ._colour import colour_matrix, rgb_f0, rgb_f82_tint, rgb_reflectance
from ._conductor import conductor
from ._dielectric import dielectric
from ._export_formats import (
    materialx_text,
    mitsuba_dict,
    mitsuba_nodes,
    mitsuba_text,
    openpbr_text,
)
from ._scene_schema import INDEX_RANGE
from .io import NKData

__all__ = ["BSDFS", "FORMATS", "SPAN_NM", "Export", "Spectrum", "check_options", "export",
           "spectrum_of"]  # fmt: skip

FORMATS = ("mtlx", "mitsuba", "openpbr")
BSDFS = ("conductor", "generalized_schlick")
#: The wavelengths colour is integrated over (CIE 015): a source must cover them.
SPAN_NM = (380.0, 780.0)
#: OpenPBR's ``specular_ior`` is the index at the Fraunhofer d line (its dispersion section).
D_LINE_NM = 587.56
#: The largest |R - exact colour| an RGB export may have by default: the library's
#: materials stay within 0.033 in every format; beyond this the file shows another colour.
MAX_RGB_ERROR = 0.05
#: OpenPBR's defaults, written where n and k do not decide a value (a metal's unused
#: dielectric index, a dielectric's diffuse colour).
OPENPBR_IOR = 1.5
OPENPBR_BASE_COLOR = (0.8, 0.8, 0.8)


@dataclasses.dataclass(frozen=True)
class Export:
    """What :func:`export` made.

    Attributes
    ----------
    format, name
        The format and the material's name (its identifier in the file).
    text
        The file: MaterialX or Mitsuba XML, or OpenPBR JSON.
    data
        The same as Python values: Mitsuba's dict for ``mitsuba.load_dict``, OpenPBR's
        parameters, MaterialX's BSDF node and inputs.
    max_rgb_error
        Per channel, the largest ``|R - exact|`` over 0-90 degrees of what the file
        describes, against the exact colour clipped to ``[0, 1]``; None for Mitsuba's
        spectral conductor, exact at every wavelength.
    """

    format: str
    name: str
    text: str
    data: dict[str, Any]
    max_rgb_error: tuple[float, float, float] | None


@dataclasses.dataclass(frozen=True)
class Spectrum:
    """A named ``n + ik`` over wavelengths covering :data:`SPAN_NM`."""

    name: str
    wavelength_nm: np.ndarray
    n: np.ndarray
    k: np.ndarray


def check_options(
    format: str, bsdf: str, rgb: bool, colourspace: str = "sRGB", illuminant: str = "D65"
) -> None:
    """Raise ``ValueError`` (one line) for an unknown format, BSDF, colourspace or
    illuminant, or an option of another format."""
    if format not in FORMATS:
        raise ValueError(f"format: unknown {format!r}; choose one of {', '.join(FORMATS)}")
    if bsdf not in BSDFS:
        raise ValueError(f"bsdf: unknown {bsdf!r}; choose one of {', '.join(BSDFS)}")
    if bsdf != "conductor" and format != "mtlx":
        raise ValueError(f"bsdf {bsdf!r} applies to format 'mtlx' only")
    if rgb and format != "mitsuba":
        raise ValueError("rgb applies to format 'mitsuba' only (the others are RGB already)")
    colour_matrix(colourspace, illuminant)
    if format == "mitsuba" and colourspace != "sRGB":
        # the file has no colour space of its own: Mitsuba reads any RGB as linear sRGB
        raise ValueError(
            f"colourspace {colourspace!r}: Mitsuba's RGB variants read every RGB value as "
            "linear sRGB; export sRGB (the default) and let the renderer convert"
        )


# --- sources ---------------------------------------------------------------------------------
def spectrum_of(source: Any, *, name: str | None = None, allow_flagged: bool = False) -> Spectrum:
    """The spectrum of a source: a library material's name or :class:`Material`, an
    :class:`NKData` (``load_nk_csv``), a dispersion fit or its ``summary()`` (the JSON of
    ``fit --dispersion --json``), or ``(wavelength_nm, n, k)``.

    Raises ``ValueError`` (one line) for an unknown material, a flagged fit (unless
    ``allow_flagged``), a spectrum that is not an index or does not cover 380-780 nm.
    """
    from .dispersion import DispersionFit

    if isinstance(source, str):
        try:
            source = materials.load(source)
        except KeyError as error:
            raise ValueError(error.args[0]) from None
    if isinstance(source, materials.Material):
        found = Spectrum(source.name, source.wavelength_nm, source.n, source.k)
    elif isinstance(source, NKData):
        if source.flags and not allow_flagged:
            more = f" (and {len(source.flags) - 1} more)" if len(source.flags) > 1 else ""
            raise ValueError(
                f"{source.path}: {source.flags[0]}{more}: its n, k are not a precise answer; "
                "refit it, or allow flagged fits (--allow-flagged)"
            )
        label = source.metadata.get("name") or Path(source.path).stem
        found = Spectrum(label, source.wavelength_nm, source.n, source.k)
    elif isinstance(source, DispersionFit | Mapping):
        summary = source.summary() if isinstance(source, DispersionFit) else source
        found = _dispersion_spectrum(summary, allow_flagged)
    elif isinstance(source, tuple | list) and len(source) == 3:
        found = _arrays(*source)
    else:
        raise ValueError(
            "source: expected a material name, a Material, NKData, a dispersion fit or its "
            f"summary, or (wavelength_nm, n, k); got {type(source).__name__}"
        )
    _check_span(found.wavelength_nm)
    _check_range(found)
    return dataclasses.replace(found, name=name) if name else found


def _check_range(spectrum: Spectrum) -> None:
    """Indices a renderer computes without overflow (its float32 squares n and k): those a
    scene may hold."""
    low, high = INDEX_RANGE
    for label, values, least in (("n", spectrum.n, low), ("k", spectrum.k, 0.0)):
        bad = np.flatnonzero((values < least) | (values > high))
        if bad.size:
            j = int(bad[0])
            raise ValueError(
                f"{label} = {values[j]:g} at {spectrum.wavelength_nm[j]:g} nm lies "
                f"outside [{least:g}, {high:g}], the indices renderers compute in float32 "
                "without overflow; check the data"
            )


def _arrays(wavelength_nm: Any, n: Any, k: Any) -> Spectrum:
    w, n_, k_ = (np.asarray(x, np.float64) for x in (wavelength_nm, n, k))
    if not (w.ndim == 1 and w.shape == n_.shape == k_.shape):
        raise ValueError("wavelength_nm, n, k: expected 1-d arrays of one length")
    if not np.all(np.isfinite(w) & (w > 0)) or np.any(np.diff(w) <= 0):
        raise ValueError("wavelength_nm: wavelengths must be finite, > 0 and increasing")
    if not np.all(np.isfinite(n_) & (n_ > 0) & np.isfinite(k_) & (k_ >= 0)):
        raise ValueError("n, k: the index must be finite with n > 0 and k >= 0")
    return Spectrum("spectrum", w, n_, k_)


def _check_span(wavelength_nm: np.ndarray) -> None:
    low, high = SPAN_NM
    first, last = float(wavelength_nm[0]), float(wavelength_nm[-1])
    missing = [f"{low:g}-{first:g} nm"] if first > low else []
    missing += [f"{last:g}-{high:g} nm"] if last < high else []
    if missing:
        raise ValueError(
            f"the spectrum covers {first:g}-{last:g} nm; colour needs {low:g}-{high:g} nm: "
            f"{' and '.join(missing)} missing"
        )


def _flags(summary: Mapping[str, Any]) -> list[str]:
    words = [] if summary.get("converged") is True else ["not converged"]
    words += ["poorly determined"] if summary.get("poorly_determined") else []
    words += ["read with warnings"] if summary.get("warnings") else []
    return words + (["misfit"] if summary.get("misfit") else [])


def _dispersion_spectrum(summary: Mapping[str, Any], allow_flagged: bool) -> Spectrum:
    """The fitted model's n, k on 360-830 nm in 5 nm steps, within its range of validity and
    the span of the data it was fitted to (where the summary gives it)."""
    spec, coefficients = summary.get("dispersion"), summary.get("coefficients")
    if not isinstance(spec, str) or not isinstance(coefficients, Mapping):
        raise ValueError(
            "not a dispersion fit: expected the 'dispersion' and 'coefficients' of "
            "`fit --dispersion --json`"
        )
    words = _flags(summary)
    if words and not allow_flagged:
        raise ValueError(
            f"the {spec} fit is flagged ({', '.join(words)}): its n, k are not a precise "
            "answer; refit it, or allow flagged fits (--allow-flagged)"
        )
    model = _dispersion_model(spec, coefficients)
    try:
        params = {key: float(value) for key, value in coefficients.items()}
    except (TypeError, ValueError):
        raise ValueError(f"the {spec} fit: every coefficient must be a number") from None
    w = np.arange(360.0, 831.0, 5.0)
    w = w[(w >= model.valid_nm[0]) & (w <= model.valid_nm[1])]
    # a fit is a measurement over its data's wavelengths only: no extrapolation beyond
    span = summary.get("wavelength_range_nm")
    if span is not None:
        low, high = (float(x) for x in span)
        w = np.unique(np.clip(w, low, high))
    if w.size == 0:
        raise ValueError(f"the {spec} model holds over {model.valid_nm} nm only")
    with jax.enable_x64(True):
        n, k = model.nk(jnp.asarray(w), {key: jnp.asarray(v) for key, v in params.items()})
    found = _arrays(w, np.asarray(n), np.asarray(k))
    return dataclasses.replace(found, name=spec.partition(":")[0])


def _dispersion_model(spec: str, coefficients: Mapping[str, Any]) -> Any:
    """The model of a fit's name (``sellmeier``: the count is not in the name) whose
    coefficients are exactly those given."""
    from .dispersion._model import SPECS, from_spec

    base = spec.strip().lower().partition(":")[0]
    if base not in SPECS:
        raise ValueError(f"dispersion {spec!r}: not one of {', '.join(SPECS)}")
    candidates = [spec, f"{base}-urbach", *(f"{base}:{count}" for count in range(1, 17))]
    for candidate in candidates:
        try:
            model = from_spec(candidate)
        except ValueError:
            continue
        if set(model.names) == set(coefficients):
            return model
    raise ValueError(f"dispersion {spec!r}: no such model has coefficients {sorted(coefficients)}")


# --- the formats -----------------------------------------------------------------------------
def export(
    source: Any,
    *,
    format: str,
    bsdf: str = "conductor",
    rgb: bool = False,
    colourspace: str = "sRGB",
    illuminant: str = "D65",
    name: str | None = None,
    allow_flagged: bool = False,
    max_rgb_error: float = MAX_RGB_ERROR,
) -> Export:
    """A material as a file a renderer loads: ``format`` ``"mtlx"``, ``"mitsuba"`` or
    ``"openpbr"`` (docs/export.md gives the mappings and their errors).

    Parameters
    ----------
    source
        A library material's name or :class:`Material`, an :class:`NKData`, a dispersion
        fit or its ``summary()``, or ``(wavelength_nm, n, k)``, covering 380-780 nm.
    bsdf
        MaterialX: ``"conductor"`` (per-channel ``ior``/``extinction``) or
        ``"generalized_schlick"`` (``color0`` = F0, ``color82`` = F82 tint).
    rgb
        Mitsuba: RGB ``eta``/``k`` for its RGB variants, instead of spectra.
    colourspace, illuminant
        Of the RGB values, as in :func:`rgb_f0`.
    name
        The material's identifier in the file (default: the source's name).
    max_rgb_error
        The largest deviation over 0-90 degrees from the exact colour an RGB export may
        have (``Export.max_rgb_error``): a colour that one value per channel cannot hold
        (a channel's F0 outside ``[0, 1]`` in the colourspace) is refused, not written.

    Raises
    ------
    ValueError
        One line: an unknown format, BSDF, material or colourspace, an option of another
        format, a flagged fit, a spectrum not covering 380-780 nm, an RGB export beyond
        ``max_rgb_error``.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> params = ff.export("gold", format="openpbr").data
    >>> params["base_metalness"], [round(x, 3) for x in params["base_color"]]
    (1.0, [1.0, 0.728, 0.365])
    """
    check_options(format, bsdf, rgb, colourspace, illuminant)
    if not max_rgb_error >= 0:  # NaN too: a limit no error can be tested against
        raise ValueError(f"max_rgb_error: must be a number >= 0, got {max_rgb_error:g}")
    spectrum = spectrum_of(source, name=name, allow_flagged=allow_flagged)
    options = {"colourspace": colourspace, "illuminant": illuminant}
    if format == "mtlx":
        made = _materialx(spectrum, bsdf, options)
    elif format == "mitsuba":
        made = _mitsuba_rgb(spectrum, options) if rgb else _mitsuba_spectral(spectrum)
    else:
        made = _openpbr(spectrum, options)
    _check_rgb_error(made, colourspace, max_rgb_error)
    return made


def _check_rgb_error(made: Export, colourspace: str, limit: float) -> None:
    if made.max_rgb_error is None:
        return
    worst = int(np.argmax(made.max_rgb_error))
    error = made.max_rgb_error[worst]
    if not error <= limit:
        raise ValueError(
            f"{made.name}: the {made.format} file's {'RGB'[worst]} channel ({colourspace}) "
            f"misses the exact colour by up to {error:.2g} over 0-90 deg (limit {limit:g}); "
            "export the spectrum (Mitsuba without rgb), choose another colourspace, or "
            "raise max_rgb_error"
        )


def _exact(spectrum: Spectrum, options: dict[str, str]) -> np.ndarray:
    with jax.enable_x64(True):
        args = (spectrum.wavelength_nm, spectrum.n, spectrum.k)
        curve = np.asarray(rgb_reflectance(*args, THETA_DEG, **options))
    clipped: np.ndarray = np.clip(curve, 0.0, 1.0)
    return clipped


def _deviation(model: Any, exact: np.ndarray) -> tuple[float, float, float]:
    worst = np.max(np.abs(np.broadcast_to(np.asarray(model), exact.shape) - exact), axis=0)
    return float(worst[0]), float(worst[1]), float(worst[2])


def _cos() -> Any:
    return np.cos(np.radians(THETA_DEG))[:, None]


def _f82(
    spectrum: Spectrum, options: dict[str, str], tint_max: float
) -> tuple[np.ndarray, np.ndarray]:
    """F0 clipped to ``[0, 1]`` (renderers clip it) and the F82 tint to ``[0, tint_max]``
    (OpenPBR's range is ``[0, 1]``; MaterialX's generalized Schlick takes any)."""
    args = (spectrum.wavelength_nm, spectrum.n, spectrum.k)
    with jax.enable_x64(True):
        f0 = np.asarray(rgb_f0(*args, **options))
        tint = np.asarray(rgb_f82_tint(*args, **options))
    return np.clip(f0, 0.0, 1.0), np.clip(tint, 0.0, tint_max)


def _f82_curve(f0: np.ndarray, tint: np.ndarray) -> np.ndarray:
    with jax.enable_x64(True):
        curve: np.ndarray = np.asarray(schlick_f82(_cos(), f0, tint))
    return curve


def _conductor_curve(n: np.ndarray, k: np.ndarray) -> np.ndarray:
    with jax.enable_x64(True):
        curve: np.ndarray = np.asarray(conductor(_cos(), n, k))
    return curve


def _materialx(spectrum: Spectrum, bsdf: str, options: dict[str, str]) -> Export:
    if bsdf == "conductor":
        n, k = channel_index(spectrum.wavelength_nm, spectrum.n, spectrum.k, **options)
        inputs: dict[str, Any] = {"ior": n, "extinction": k}
        model = _conductor_curve(n, k)
    else:
        f0, tint = _f82(spectrum, options, np.inf)
        inputs = {"color0": f0, "color82": tint, "color90": np.ones(3), "exponent": 5.0}
        model = _f82_curve(f0, tint)
    inputs["roughness"] = (0.0, 0.0)  # smooth, as the error is quoted (the default is 0.05)
    node = f"{bsdf}_bsdf"
    text = materialx_text(spectrum.name, options["colourspace"], node, inputs)
    values = {key: np.asarray(v).tolist() for key, v in inputs.items()}
    error = _deviation(model, _exact(spectrum, options))
    return Export("mtlx", spectrum.name, text, {"node": node, "inputs": values}, error)


def _mitsuba_rgb(spectrum: Spectrum, options: dict[str, str]) -> Export:
    n, k = channel_index(spectrum.wavelength_nm, spectrum.n, spectrum.k, **options)
    bsdf = mitsuba_dict(("rgb", n), ("rgb", k))
    error = _deviation(_conductor_curve(n, k), _exact(spectrum, options))
    return Export("mitsuba", spectrum.name, mitsuba_text(spectrum.name, bsdf), bsdf, error)


def _mitsuba_spectral(spectrum: Spectrum) -> Export:
    eta = mitsuba_nodes(spectrum.wavelength_nm, spectrum.n)
    k = mitsuba_nodes(spectrum.wavelength_nm, spectrum.k)
    # Mitsuba refuses a spectrum that is 0 everywhere: a transparent medium's k is a float
    bsdf = mitsuba_dict(("spectrum", eta), ("spectrum", k) if np.any(k[1] > 0) else ("float", 0))
    return Export("mitsuba", spectrum.name, mitsuba_text(spectrum.name, bsdf), bsdf, None)


def _openpbr(spectrum: Spectrum, options: dict[str, str]) -> Export:
    """OpenPBR's metal (F82-tint) or its dielectric (exact Fresnel at ``specular_ior``),
    whichever is closer to the exact colour over angle."""
    exact = _exact(spectrum, options)
    f0, tint = _f82(spectrum, options, 1.0)
    metal_error = _deviation(_f82_curve(f0, tint), exact)
    n_d = float(np.interp(D_LINE_NM, spectrum.wavelength_nm, spectrum.n))
    with jax.enable_x64(True):
        glass = np.asarray(dielectric(_cos(), n_d))
    glass_error = _deviation(glass, exact)
    metal = max(metal_error) <= max(glass_error)
    parameters: dict[str, Any] = {
        "material": spectrum.name,
        "colourspace": options["colourspace"],
        "illuminant": options["illuminant"],
        "base_weight": 1.0,
        "base_color": f0 if metal else np.asarray(OPENPBR_BASE_COLOR),
        "base_metalness": 1.0 if metal else 0.0,
        "specular_weight": 1.0,
        "specular_color": tint if metal else np.ones(3),
        "specular_ior": OPENPBR_IOR if metal else n_d,
        # smooth, as the error is quoted (the default roughness is 0.3); a dielectric of one
        # index is a medium that transmits what it does not reflect, not a diffuse base
        "specular_roughness": 0.0,
        "transmission_weight": 0.0 if metal else 1.0,
    }
    error = metal_error if metal else glass_error
    text = openpbr_text({**parameters, "max_rgb_error": np.asarray(error)})
    return Export("openpbr", spectrum.name, text, json.loads(text), error)
