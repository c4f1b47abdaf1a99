"""From spectral n, k to renderer colours: RGB F0, F82 tint and angle-resolved RGB reflectance.

A reflectance spectrum ``R(lambda)`` becomes a colour the way colour-science's
``sd_to_XYZ(..., method="Integration")`` does it (CIE 015:2018 §7): tristimulus values
``XYZ = sum cmf(lambda) S(lambda) R(lambda) / sum ybar(lambda) S(lambda)`` over a 5 nm grid
from 380 to 780 nm, with ``S`` the illuminant, so a perfect reflector has ``Y = 1``; then
``RGB = M XYZ`` with ``M`` colour-science's ``XYZ_to_RGB`` for the colourspace, chromatically
adapted (CAT02) from the illuminant's white to the colourspace's. Both steps are linear, so
the pipeline is one ``(3, wavelengths)`` matrix, built once with colour-science and applied
in JAX: ``rgb_f0`` and friends are differentiable in ``n`` and ``k``.

Spectra given on other wavelengths are interpolated linearly in ``n`` and ``k`` onto the
grid, and held constant beyond their ends.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ._approx import MU_BAR, schlick_f82
from ._conductor import conductor_sp
from ._safe import as_float
from ._schlick import schlick

__all__ = [
    "COLOURSPACES",
    "GRID_NM",
    "colour_matrix",
    "renderer_error",
    "rgb_f0",
    "rgb_f82_tint",
    "rgb_reflectance",
    "spectral_reflectance",
]

GRID_NM = np.arange(380.0, 781.0, 5.0)
COLOURSPACES = ("sRGB", "ACEScg")
DEFAULT_OBSERVER = "CIE 1931 2 Degree Standard Observer"


@functools.cache
@functools.cache
def colour_science() -> Any:
    """The ``colour`` package, imported without its side effect on the caller: on import it
    sets numpy's print options to ``legacy="1.13"`` process-wide, which changes how every
    numpy scalar prints (``repr(np.float64(0.25))``) in the user's own code."""
    options = np.get_printoptions()
    import colour

    np.set_printoptions(**options)
    return colour


#: A gap between tabulated wavelengths within 380-780 nm wider than this is worth a note:
#: the colour matching functions change much over it, and the interpolation fills it.
GAP_NM = 50.0


def widest_gap(wavelength_nm: Any) -> tuple[float, float] | None:
    """The widest interval between tabulated wavelengths that lies within 380-780 nm (or
    overlaps it) and exceeds GAP_NM, as its ends; None where the table is denser."""
    w = np.asarray(wavelength_nm, float)
    low, high = float(GRID_NM[0]), float(GRID_NM[-1])
    starts, ends = w[:-1], w[1:]
    overlap = np.minimum(ends, high) - np.maximum(starts, low)
    if not np.any(overlap > GAP_NM):
        return None
    j = int(np.argmax(overlap))
    return float(starts[j]), float(ends[j])


def gap_note(path: str, wavelength_nm: Any) -> str | None:
    """The words of a note on :func:`widest_gap` of a file's spectrum, or None."""
    gap = widest_gap(wavelength_nm)
    if gap is None:
        return None
    return (
        f"{path} has no point between {gap[0]:g} and {gap[1]:g} nm; n and k are interpolated "
        "linearly across it"
    )


def colour_matrix(
    colourspace: str = "sRGB", illuminant: str = "D65", observer: str = DEFAULT_OBSERVER
) -> np.ndarray:
    """The ``(3, len(GRID_NM))`` matrix from a reflectance spectrum to linear RGB.

    Built with colour-science: its colour matching functions and illuminant, aligned to
    ``GRID_NM``, and its ``XYZ_to_RGB`` (CAT02 adaptation to the colourspace's white).
    """
    colour = colour_science()

    if colourspace not in COLOURSPACES:
        raise ValueError(
            f"colourspace must be one of {', '.join(COLOURSPACES)}, got {colourspace!r}"
        )
    if illuminant not in colour.SDS_ILLUMINANTS:
        raise ValueError(f"illuminant: unknown {illuminant!r} (colour.SDS_ILLUMINANTS)")
    # XYZ colour matching functions with the illuminants' whites: not cone fundamentals,
    # RGB matching functions, or the 2015 observers, which colour-science gives no whites
    observers = [o for o in colour.CCS_ILLUMINANTS if o in colour.MSDS_CMFS]
    if observer not in observers or illuminant not in colour.CCS_ILLUMINANTS[observer]:
        raise ValueError(
            f"observer: {observer!r} with illuminant {illuminant!r} has no XYZ colour matching "
            f"functions and white here; use one of {', '.join(map(repr, observers[:2]))}"
        )
    shape = colour.SpectralShape(GRID_NM[0], GRID_NM[-1], GRID_NM[1] - GRID_NM[0])
    cmfs = colour.MSDS_CMFS[observer].copy().align(shape).values  # (L, 3)
    light = colour.SDS_ILLUMINANTS[illuminant].copy().align(shape).values  # (L,)
    to_xyz = (cmfs * light[:, None]).T / np.sum(cmfs[:, 1] * light)
    white = colour.CCS_ILLUMINANTS[observer][illuminant]
    xyz_to_rgb = colour.XYZ_to_RGB(
        np.eye(3), colourspace, illuminant=white, chromatic_adaptation_transform="CAT02"
    ).T  # column j is the image of the j-th unit vector
    matrix: np.ndarray = xyz_to_rgb @ to_xyz
    return matrix


def _on_grid(wavelength_nm: Any, values: Any) -> Array:
    """Linear interpolation onto GRID_NM along the last axis (held constant at the ends).
    A spectrum of one wavelength, or none within the grid, would be a colour held from
    elsewhere: refused."""
    w = np.asarray(wavelength_nm, dtype=np.float64)
    if w.ndim != 1 or w.size < 2:
        raise ValueError(
            "wavelength_nm: expected a 1-d array of two wavelengths or more (a colour needs a "
            "spectrum; at one wavelength, f0_from_ior gives F0)"
        )
    if not (np.all(np.isfinite(w)) and np.all(w > 0)) or np.any(np.diff(w) <= 0):
        raise ValueError("wavelength_nm: wavelengths must be finite, > 0 and increasing")
    if w[-1] < GRID_NM[0] or w[0] > GRID_NM[-1]:
        raise ValueError(
            f"wavelength_nm: {w[0]:g}-{w[-1]:g} nm lies outside the visible, "
            f"{GRID_NM[0]:g}-{GRID_NM[-1]:g} nm; a colour needs n, k there"
        )
    v = jnp.asarray(values)
    v = jnp.broadcast_to(v, (*v.shape[:-1], w.size)) if v.ndim else jnp.broadcast_to(v, w.shape)
    interp = functools.partial(jnp.interp, jnp.asarray(GRID_NM, v.dtype), jnp.asarray(w, v.dtype))
    flat = v.reshape(-1, w.size)
    return jax.vmap(interp)(flat).reshape((*v.shape[:-1], GRID_NM.size))


def spectral_reflectance(
    wavelength_nm: Any, n: Any, k: Any, cos_theta: Any, *, n_i: Any = 1.0
) -> Array:
    """Exact unpolarised reflectance of ``n(lambda) + ik(lambda)`` at each wavelength.

    ``n`` and ``k`` are given on ``wavelength_nm`` (last axis); ``cos_theta`` of any shape
    ``A`` gives a result of shape ``A + (len(wavelength_nm),)``. Differentiable in ``n``,
    ``k`` and ``cos_theta``.
    """
    c, n_, k_, n_i_ = as_float(cos_theta, n, k, n_i)
    n_, k_ = jnp.broadcast_arrays(n_, k_)
    r_s, r_p = conductor_sp(c[..., None], n_, k_, n_i_)
    return 0.5 * (r_s + r_p)


def _rgb(reflectance_grid: Array, matrix: np.ndarray) -> Array:
    return reflectance_grid @ jnp.asarray(matrix.T, reflectance_grid.dtype)


def rgb_reflectance(
    wavelength_nm: Any,
    n: Any,
    k: Any,
    theta_deg: Any,
    *,
    n_i: Any = 1.0,
    colourspace: str = "sRGB",
    illuminant: str = "D65",
    observer: str = DEFAULT_OBSERVER,
) -> Array:
    """Linear RGB reflectance over angle: shape ``theta_deg.shape + (3,)``.

    The spectrally exact colour of the reflection of a white (``illuminant``) light at each
    angle: every wavelength reflected exactly, then integrated (module docstring).
    """
    matrix = colour_matrix(colourspace, illuminant, observer)
    n_grid = _on_grid(wavelength_nm, jnp.asarray(n))
    k_grid = _on_grid(wavelength_nm, jnp.asarray(k, n_grid.dtype))
    if not isinstance(theta_deg, jax.core.Tracer):
        theta = np.asarray(theta_deg, float)
        if not np.all((theta >= 0) & (theta <= 90)):
            raise ValueError("theta_deg: every angle within [0, 90] degrees")
    cos = jnp.cos(jnp.radians(jnp.asarray(theta_deg, n_grid.dtype)))
    return _rgb(spectral_reflectance(GRID_NM, n_grid, k_grid, cos, n_i=n_i), matrix)


def rgb_f0(
    wavelength_nm: Any,
    n: Any,
    k: Any,
    *,
    n_i: Any = 1.0,
    colourspace: str = "sRGB",
    illuminant: str = "D65",
    observer: str = DEFAULT_OBSERVER,
) -> Array:
    """Linear RGB F0: the colour of normal-incidence reflectance, shape ``(3,)``.

    Examples
    --------
    >>> import fresnel_fit as ff
    >>> gold = ff.materials.load("gold")
    >>> [round(float(x), 3) for x in ff.rgb_f0(gold.wavelength_nm, gold.n, gold.k)]
    [1.037, 0.728, 0.365]
    """
    return rgb_reflectance(
        wavelength_nm, n, k, 0.0, n_i=n_i, colourspace=colourspace, illuminant=illuminant,
        observer=observer,
    )  # fmt: skip


def rgb_f82_tint(
    wavelength_nm: Any,
    n: Any,
    k: Any,
    *,
    n_i: Any = 1.0,
    colourspace: str = "sRGB",
    illuminant: str = "D65",
    observer: str = DEFAULT_OBSERVER,
) -> Array:
    """Per-channel F82 tint: the exact RGB reflectance at ``cos theta = 1/7`` over
    Schlick's with ``rgb_f0``, so that ``schlick_f82(1/7, rgb_f0, tint)`` is exact there.
    """
    options: dict[str, Any] = {"n_i": n_i, "colourspace": colourspace, "illuminant": illuminant}
    f0 = rgb_f0(wavelength_nm, n, k, observer=observer, **options)
    theta_bar = float(np.degrees(np.arccos(MU_BAR)))
    at_bar = rgb_reflectance(wavelength_nm, n, k, theta_bar, observer=observer, **options)
    tint: Array = at_bar / schlick(jnp.asarray(MU_BAR, f0.dtype), jnp.clip(f0, 0, 1))
    return tint


def renderer_error(
    wavelength_nm: Any,
    n: Any,
    k: Any,
    *,
    n_i: float = 1.0,
    colourspace: str = "sRGB",
    illuminant: str = "D65",
    theta_deg: Any = None,
) -> dict[str, float]:
    """How far the renderer's models are from the spectrally exact colour, over angle.

    Compares the metallic-workflow Schlick model with ``F0 = rgb_f0`` and F82-tint with
    ``rgb_f82_tint`` against ``rgb_reflectance`` (default 0-90 degrees in 0.5 degree
    steps). Returns the largest absolute error of any channel at any angle, and the largest
    CIEDE2000 difference, of each model (colours as reflected from the illuminant's white,
    L* = 100 for a perfect reflector), with the angles where they occur.
    """
    colour = colour_science()

    theta = np.linspace(0, 90, 181) if theta_deg is None else np.asarray(theta_deg, float)
    options: dict[str, Any] = {"n_i": n_i, "colourspace": colourspace, "illuminant": illuminant}
    with jax.enable_x64(True):
        exact = np.asarray(rgb_reflectance(wavelength_nm, n, k, theta, **options))
        f0 = np.clip(np.asarray(rgb_f0(wavelength_nm, n, k, **options)), 0, 1)
        tint = np.asarray(rgb_f82_tint(wavelength_nm, n, k, **options))
        cos = np.cos(np.radians(theta))[:, None]
        models = {
            "schlick": np.asarray(schlick(cos, f0)),
            "f82": np.asarray(schlick_f82(cos, f0, np.maximum(tint, 0))),
        }
    space = colour.RGB_COLOURSPACES[colourspace]

    def lab(rgb: np.ndarray) -> np.ndarray:
        xyz = colour.RGB_to_XYZ(rgb, space, illuminant=space.whitepoint)
        return np.asarray(colour.XYZ_to_Lab(xyz, space.whitepoint))

    out: dict[str, float] = {}
    for name, approx in models.items():
        per_angle = np.max(np.abs(approx - exact), axis=-1)
        delta_e = np.asarray(colour.delta_E(lab(approx), lab(exact), method="CIE 2000"))
        out[f"max_rgb_error_{name}"] = float(per_angle.max())
        out[f"max_rgb_error_{name}_theta_deg"] = float(theta[per_angle.argmax()])
        out[f"max_delta_e_{name}"] = float(delta_e.max())
        out[f"max_delta_e_{name}_theta_deg"] = float(theta[delta_e.argmax()])
    return out
