"""Fit a dispersion model to every library material's tabulated n, k.

Writes ``src/fresnel_fit/materials_data/dispersions.json``: for each material the chosen
model (a ``--dispersion`` name), its coefficients, the wavelength range fitted and the
largest deviations from the tabulated data. ``ff.materials.load(name).dispersion(w)``
evaluates it; docs/dispersion.md lists the fits (a test ties that table to this file).

Each candidate is fitted to the table by least squares on the relative complex deviation
``|n_model + i k_model - (n + ik)| / |n + ik|`` from the automatic starts of
``fit_dispersion``'s spectrum stage. Dielectrics try Sellmeier with 1-3 terms, metals
Drude-Lorentz with 1-5 oscillators (``wp_eV`` held at its 9 eV default: only the products
``f_j wp**2`` are determined), all Kramers-Kronig consistent. The model kept is the one
with the fewest coefficients whose largest relative deviation is within ``CLOSE`` times the
best candidate's: terms that gain less than that follow the table's scatter, not the
material.

    python data/materials/fit_dispersions.py
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np

import fresnel_fit as ff
from fresnel_fit.dispersion import from_spec
from fresnel_fit.dispersion._fit import _spectrum_fit

OUT = Path(__file__).resolve().parents[2] / "src" / "fresnel_fit" / "materials_data"
#: A model within this factor of the best candidate's largest deviation is close enough.
CLOSE = 1.25
CANDIDATES = {
    "dielectric": ("sellmeier:1", "sellmeier:2", "sellmeier:3"),
    "metal": (
        "drude-lorentz:1",
        "drude-lorentz:2",
        "drude-lorentz:3",
        "drude-lorentz:4",
        "drude-lorentz:5",
    ),
}


def deviations(material: ff.materials.Material, spec: str, coefficients: dict) -> dict:
    """The largest absolute deviations in n and k, and the largest relative one."""
    model = from_spec(spec)
    w = material.wavelength_nm
    index = np.asarray(model(w, coefficients))
    table = material.n + 1j * material.k
    return {
        "n": float(np.max(np.abs(index.real - material.n))),
        "k": float(np.max(np.abs(index.imag - material.k))),
        "relative": float(np.max(np.abs(index - table) / np.abs(table))),
    }


def fit_one(material: ff.materials.Material, spec: str) -> dict:
    model = from_spec(spec)
    held = {p.name: float(p.default) for p in model.parameters if p.default is not None}
    free = tuple(name for name in model.names if name not in held)
    scale = 1e-3 * np.abs(material.n + 1j * material.k)
    spectrum = {"n": material.n, "k": material.k, "n_stderr": scale, "k_stderr": scale}
    found = _spectrum_fit(model, free, held, material.wavelength_nm, spectrum)
    coefficients = held | found
    with jax.enable_x64(True):
        worst = deviations(material, spec, coefficients)
    return {"dispersion": spec, "coefficients": coefficients, "deviation": worst}


def choose(material: ff.materials.Material) -> dict:
    tried = [fit_one(material, spec) for spec in CANDIDATES[material.kind]]
    for entry in tried:
        print(f"  {material.name:13s} {entry['dispersion']:16s} {entry['deviation']}")
    best = min(e["deviation"]["relative"] for e in tried)
    return next(e for e in tried if e["deviation"]["relative"] <= CLOSE * best)


def main() -> None:
    out = {}
    for name in ff.materials.names():
        material = ff.materials.load(name)
        entry = choose(material)
        lo, hi = float(material.wavelength_nm[0]), float(material.wavelength_nm[-1])
        out[name] = {
            "dispersion": entry["dispersion"],
            "coefficients": {k: float(f"{v:.10g}") for k, v in entry["coefficients"].items()},
            "wavelength_nm": [lo, hi],
            "max_deviation": {k: float(f"{v:.3g}") for k, v in entry["deviation"].items()},
        }
        print(f"{name}: {entry['dispersion']} {out[name]['max_deviation']}")
    path = OUT / "dispersions.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
