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
