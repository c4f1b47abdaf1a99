"""Write the synthetic measurement files in this folder from fresnel-fit's own models.

    python data/synthetic/generate.py

Deterministic: one seeded generator (SEED) draws all the noise, in a fixed order. The index
values are representative of the materials (rounded literature values, see MATERIALS); the
truth file `truth.csv` lists exactly what each file was generated with.
"""

from __future__ import annotations

import csv
from pathlib import Path

import jax
import numpy as np

import fresnel_fit as ff

SEED = 20261213
HERE = Path(__file__).resolve().parent
SIGMA = 1e-3
ANGLES = np.arange(0.0, 90.0, 2.0)  # 0, 2, ..., 88 degrees: 45 angles

# name: wavelength_nm -> (n, k); representative, rounded values
MATERIALS = {
    "glass": {587.6: (1.5168, 0.0)},  # N-BK7 at the helium d line
    "water": {589.0: (1.333, 0.0)},
    "diamond": {589.0: (2.417, 0.0)},
    "gold": {450.0: (1.49, 1.91), 550.0: (0.338, 2.549), 650.0: (0.143, 3.703)},
    "silver": {550.0: (0.059, 3.32)},
    "aluminium": {550.0: (0.958, 6.69)},
    "chromium": {550.0: (3.18, 3.33)},
}


def _spectrum(dispersion: ff.dispersion.Dispersion, params: dict, wavelengths: np.ndarray) -> dict:
    """wavelength_nm -> (n, k) of a published dispersion formula."""
    with jax.enable_x64(True):
        index = np.asarray(dispersion(wavelengths, params))
    return {
        float(w): (float(x.real), float(x.imag)) for w, x in zip(wavelengths, index, strict=True)
    }


#: Schott's catalogue Sellmeier coefficients of N-BK7 (C in um**2).
N_BK7 = {"B1": 1.03961212, "C1": 0.00600069867, "B2": 0.231792344, "C2": 0.0200179144,
         "B3": 1.01046945, "C3": 103.560653}  # fmt: skip
# multi-wavelength files for dispersion fits: N-BK7 from Schott's formula, gold from Rakić's
# Drude-Lorentz model (Appl. Opt. 37, 5271 (1998), ff.dispersion.RAKIC)
MATERIALS["glass_spectral"] = _spectrum(
    ff.dispersion.Sellmeier(3), N_BK7, np.arange(400.0, 701.0, 15.0)
)
MATERIALS["gold_rakic"] = _spectrum(
    ff.dispersion.DrudeLorentz(5), ff.dispersion.RAKIC["gold"], np.arange(400.0, 1001.0, 30.0)
)
# the visible, every 20 nm, of the library's copper: a fit of it exports (export needs 380-780)
_copper = ff.materials.load("copper")
_visible = np.arange(380.0, 781.0, 20.0)
MATERIALS["copper_visible"] = {
    float(w): (float(n), float(k))
    for w, n, k in zip(
        _visible,
        np.interp(_visible, _copper.wavelength_nm, _copper.n),
        np.interp(_visible, _copper.wavelength_nm, _copper.k),
        strict=True,
    )
}

# file name, material, polarised?, noisy?, n_i, angles
FILES = [
    ("glass_clean.csv", "glass", False, False, 1.0, ANGLES),
    ("glass_noisy.csv", "glass", False, True, 1.0, ANGLES),
    ("glass_sp_noisy.csv", "glass", True, True, 1.0, ANGLES),
    ("glass_to_air_noisy.csv", "glass", False, True, None, ANGLES),  # from inside the glass
    ("water_noisy.csv", "water", False, True, 1.0, ANGLES),
    ("diamond_noisy.csv", "diamond", False, True, 1.0, ANGLES),
    ("gold_spectral_clean.csv", "gold", False, False, 1.0, ANGLES),
    ("gold_spectral_noisy.csv", "gold", False, True, 1.0, ANGLES),
    ("silver_noisy.csv", "silver", False, True, 1.0, ANGLES),
    ("aluminium_sp_noisy.csv", "aluminium", True, True, 1.0, ANGLES),
    ("chromium_noisy.csv", "chromium", False, True, 1.0, ANGLES),
    ("gold_near_normal_noisy.csv", "gold", False, True, 1.0, np.arange(0.0, 13.0, 1.0)),
    ("glass_spectral_noisy.csv", "glass_spectral", False, True, 1.0, ANGLES),
    ("gold_rakic_spectral_noisy.csv", "gold_rakic", False, True, 1.0, ANGLES),
    ("copper_visible_noisy.csv", "copper_visible", False, True, 1.0, ANGLES),
]


def main() -> None:
    rng = np.random.default_rng(SEED)
    truth = []
    for name, material, polarised, noisy, n_i, angles in FILES:
        c = np.cos(np.radians(angles))
        rows, header = [], ["wavelength_nm", "theta_deg"]
        header += ["R_s", "R_p"] if polarised else ["R"]
        if noisy:
            header += ["sigma_s", "sigma_p"] if polarised else ["sigma"]
        for wavelength, (n, k) in MATERIALS[material].items():
            # "glass_to_air": light inside the glass meets air (n = 1, n_i = glass)
            n_eff, n_i_eff = (1.0, n) if n_i is None else (n, n_i)
            with jax.enable_x64(True):
                pols = ("s", "p") if polarised else ("unpolarized",)
                curves = [
                    np.asarray(ff.conductor(c, n_eff, k, n_i=n_i_eff, polarization=p)) for p in pols
                ]
            if noisy:
                curves = [r + rng.normal(0.0, SIGMA, r.shape) for r in curves]
            for i, theta in enumerate(angles):
                row = [wavelength, theta] + [float(r[i]) for r in curves]
                if noisy:
                    row += [SIGMA] * len(curves)
                rows.append(row)
            truth.append(
                {
                    "file": name,
                    "wavelength_nm": wavelength,
                    "n": n_eff,
                    "k": k,
                    "n_i": n_i_eff,
                    "polarization": "sp" if polarised else "unpolarized",
                    "noise_sigma": SIGMA if noisy else 0.0,
                }
            )
        with open(HERE / name, "w", newline="") as f:
            f.write(f"# synthetic {material}, generated by generate.py (seed {SEED})\n")
            f.write(f"# n_i={n_i_eff}\n")
            writer = csv.writer(f)
            writer.writerow(header)
            writer.writerows(rows)
    with open(HERE / "truth.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(truth[0]))
        writer.writeheader()
        writer.writerows(truth)


STACK_SEED = SEED + 1
STACKS = HERE.parent / "stacks"
#: file, stack file (its free parameters set to the truth), truth, kind, angles, wavelengths,
#: noise (sigma of R, or of psi and Delta in degrees)
STACK_FILES = [
    (
        "oxide_film_psi_delta_noisy.csv",
        "oxide_film_fit.toml",
        {"oxide.thickness_nm": 312.0, "oxide.A": 1.455, "oxide.B": 0.0035},
        "ellipsometry",
        np.array([65.0, 70.0, 75.0]),
        np.linspace(400.0, 800.0, 201),
        (0.02, 0.05),
    ),
    (
        "film_on_glass_reflectance_noisy.csv",
        "film_on_glass_fit.toml",
        {"film.thickness_nm": 247.0, "film.n": 2.05},
        "reflectance",
        np.arange(0.0, 61.0, 10.0),
        np.arange(400.0, 761.0, 10.0),
        (SIGMA,),
    ),
]


def stack_files() -> None:
    """The layer-stack files: psi and Delta (or R) of a stack file at its true parameters,
    rows by wavelength then angle, with Gaussian noise."""
    rng = np.random.default_rng(STACK_SEED)
    truth = []
    for name, stack_file, values, kind, angles, wavelengths, sigma in STACK_FILES:
        stack = ff.Stack.from_toml(STACKS / stack_file)
        w, theta = (a.reshape(-1) for a in np.meshgrid(wavelengths, angles, indexing="ij"))
        c = np.cos(np.radians(theta))
        with jax.enable_x64(True):
            if kind == "ellipsometry":
                exact = [np.asarray(x) for x in stack.ellipsometry(c, w, values=values)]
                header = ["theta_deg", "wavelength_nm", "psi_deg", "delta_deg"]
                header += ["sigma_psi", "sigma_delta"]
            else:
                exact = [np.asarray(stack.reflectance(c, w, values=values))]
                header = ["wavelength_nm", "theta_deg", "R", "sigma"]
        noisy = [x + rng.normal(0.0, s, x.shape) for x, s in zip(exact, sigma, strict=True)]
        if kind == "ellipsometry":  # Delta back into (-180, 180] after its noise
            noisy[1] = 180.0 - np.mod(180.0 - noisy[1], 360.0)
            columns = [theta, w, *noisy, *(np.full(w.shape, s) for s in sigma)]
        else:
            columns = [w, theta, *noisy, np.full(w.shape, sigma[0])]
        with open(HERE / name, "w", newline="") as f:
            f.write(f"# synthetic {kind} of {stack_file}, generated by generate.py ")
            f.write(f"(seed {STACK_SEED})\n")
            writer = csv.writer(f)
            writer.writerow(header)
            writer.writerows(zip(*(np.round(col, 6).tolist() for col in columns), strict=True))
        for parameter, value in values.items():
            truth.append({"file": name, "stack": stack_file, "parameter": parameter,
                          "value": value, "noise_sigma": " ".join(map(str, sigma))})  # fmt: skip
    with open(HERE / "stack_truth.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(truth[0]))
        writer.writeheader()
        writer.writerows(truth)


if __name__ == "__main__":
    main()
    stack_files()
