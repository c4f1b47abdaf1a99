"""Plots of fits: data with error bars, the fitted curve, residuals underneath."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np


def plot_fits(path: str | os.PathLike[str], panels: Sequence[dict[str, Any]]) -> None:
    """Write a PNG with one curve per entry of ``panels``, atomically.

    Each panel holds ``label``, ``theta_deg``, ``R`` (``(m,)`` or ``(2, m)`` for s, p),
    ``sigma`` (same shape, or None) and ``model_R`` (a callable of theta_deg in degrees
    returning the fitted reflectance in the same layout).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(
        2, 1, sharex=True, figsize=(7, 6), gridspec_kw={"height_ratios": [3, 1]}
    )
    fine = np.linspace(0, 90, 361)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    index = 0
    for panel in panels:
        theta = np.asarray(panel["theta_deg"])
        r = np.asarray(panel["R"])
        sigma = panel["sigma"]
        fitted_fine = np.asarray(panel["model_R"](fine))
        fitted = np.asarray(panel["model_R"](theta))
        parts = [("", r, sigma, fitted_fine, fitted)]
        if r.ndim == 2:
            parts = [
                (f" {name}", r[i], None if sigma is None else sigma[i], fitted_fine[i], fitted[i])
                for i, name in enumerate(("s", "p"))
            ]
        for suffix, data, err, curve, at_data in parts:
            colour = colours[index % len(colours)]
            index += 1
            label = f"{panel['label']}{suffix}"
            top.errorbar(theta, data, yerr=err, fmt="o", ms=3, color=colour, label=label)
            top.plot(fine, curve, "-", color=colour, lw=1)
            bottom.errorbar(theta, data - at_data, yerr=err, fmt="o", ms=3, color=colour)
    top.set_ylabel("reflectance R")
    top.legend(fontsize="small")
    bottom.axhline(0, color="k", lw=0.8)
    bottom.set_xlabel("angle of incidence (degrees)")
    bottom.set_ylabel("data - fit")
    fig.tight_layout()
    save_atomic(fig, path)


def save_atomic(fig: Any, path: str | os.PathLike[str]) -> None:
    """Save a figure as PNG through a temporary file and a rename, then close it."""
    import matplotlib.pyplot as plt

    target = Path(path)
    handle = tempfile.NamedTemporaryFile(
        dir=target.parent, prefix=f".{target.name}.", suffix=".png", delete=False
    )
    handle.close()
    try:
        fig.savefig(handle.name, dpi=120, format="png")
        os.replace(handle.name, target)
    except BaseException:
        Path(handle.name).unlink(missing_ok=True)
        raise
    finally:
        plt.close(fig)


def plot_error_atlas(path: str | os.PathLike[str]) -> dict[str, float]:
    """Heat maps of |Schlick - exact| and |F82-tint - exact| for dielectrics and metals.

    Left: dielectrics from air, n from 1 to 3, error over angle. Right: the metal (n, k)
    plane, maximum error over 0-90 degrees. Library materials at 550 nm are marked.
    Returns the largest error of each map, for the caller to report.
    """
    import jax
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    from . import materials
    from ._approx import f82_tint_from_nk, schlick_f82
    from ._dielectric import dielectric
    from ._error import schlick_error
    from ._pbr import f0_from_ior
    from ._schlick import schlick

    theta = np.linspace(0, 90, 361)
    n_d = np.linspace(1.0, 3.0, 201)
    with jax.enable_x64(True):
        c = np.cos(np.radians(theta))[:, None]
        exact = np.asarray(dielectric(c, n_d[None, :]))
        f0 = np.asarray(f0_from_ior(n_d))[None, :]
        dielectric_maps = {
            "schlick": np.abs(np.asarray(schlick(c, f0)) - exact),
            "f82": np.abs(np.asarray(schlick_f82(c, f0, f82_tint_from_nk(n_d)[None, :])) - exact),
        }
    n_m, k_m = np.meshgrid(np.linspace(0.05, 4.0, 120), np.linspace(0.0, 8.0, 121), indexing="xy")
    grid = np.linspace(0, 90, 361)
    metal_maps = {
        model: schlick_error(n_m, k_m, model=model, theta_deg=grid).max_abs_error
        for model in ("schlick", "f82")
    }
    norm = LogNorm(1e-4, 1.0)
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5), constrained_layout=True)
    titles = {"schlick": "Schlick (F0 from n)", "f82": "F82-tint (tint from n, k)"}
    for row, model in enumerate(("schlick", "f82")):
        left, right = axes[row]
        image = left.pcolormesh(
            n_d, theta, np.maximum(dielectric_maps[model], 1e-6), norm=norm, shading="auto"
        )
        left.set(xlabel="n (dielectric, from air)", ylabel="angle of incidence (degrees)")
        left.set_title(f"{titles[model]}: |R - R_exact|")
        right.pcolormesh(n_m, k_m, np.maximum(metal_maps[model], 1e-6), norm=norm, shading="auto")
        right.set(xlabel="n", ylabel="k")
        right.set_title(f"{titles[model]}: max |R - R_exact| over 0-90 degrees")
        for name in materials.names():
            m = materials.load(name)
            n, k = m.at(550.0)
            if m.kind == "dielectric":
                left.axvline(n, color="w", lw=0.8, ls="--")
                left.text(n, 2, f" {m.name}", color="w", rotation=90, fontsize=7)
            else:
                right.plot(n, k, "o", color="w", mec="k", ms=4)
                right.annotate(
                    m.name,
                    (n, k),
                    xytext=(3, 3),
                    textcoords="offset points",
                    color="w",
                    fontsize=7,
                )
        fig.colorbar(image, ax=[left, right], label="absolute error in R")
    save_atomic(fig, path)
    return {
        f"{kind}_{model}": float(np.max(maps[model]))
        for kind, maps in (("dielectric", dielectric_maps), ("metal", metal_maps))
        for model in ("schlick", "f82")
    }
