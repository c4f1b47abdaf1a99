"""Write the notebooks from the cell sources below (outputs stripped, ids fixed).

The .ipynb files are the documents users open; this script is how they are kept: edit the
cells here, run ``python notebooks/build.py``, commit both. Stored notebooks carry no
outputs, so diffs show only source changes; the test suite executes every notebook.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent
NOTEBOOKS: dict[str, list[tuple[str, str]]] = {}

NOTEBOOKS["01_fit_ior_from_csv.ipynb"] = [
    (
        "md",
        """# Fit an index of refraction from a measurement file

**Question:** what is the refractive index of the sample in `data/synthetic/glass_noisy.csv`,
how well is it determined, and is it a dielectric or an absorbing material? And what goes wrong
when only angles near normal incidence are measured?""",
    ),
    (
        "code",
        """from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import fresnel_fit as ff

DATA = Path("..") / "data" / "synthetic"
glass = ff.read_measurements(DATA / "glass_noisy.csv")
curve = glass.curves[0]
print(f"{curve.theta_deg.size} angles from {curve.theta_deg.min():g} to {curve.theta_deg.max():g} degrees, "
      f"sigma = {curve.sigma[0]:g}, n_i = {glass.n_i:g}")""",
    ),
    (
        "md",
        """## Two models

`fit_ior` fits a real index (a dielectric); `fit_nk` a complex index n + ik. With `sigma` given,
the residuals are weighted and the error bars are absolute; χ²/dof near 1 says the model and
the noise level agree.""",
    ),
    (
        "code",
        """dielectric = ff.fit_ior(curve.theta_deg, curve.R, sigma=curve.sigma, n_i=glass.n_i)
conductor = ff.fit_nk(curve.theta_deg, curve.R, sigma=curve.sigma, n_i=glass.n_i)
for fit in (dielectric, conductor):
    values = ", ".join(f"{name} = {fit[name]:.5f} ± {fit.error(name):.5f}" for name in fit.names)
    print(f"{fit.model:10} {values}; chi2/dof = {fit.chi2_dof:.3f}; {fit.message}")
dof = conductor.num_points - 1
delta_chi2 = float(dielectric.chi2_dof * dof - conductor.chi2_dof * (dof - 1)) + 0.0
delta_chi2 = max(delta_chi2, 0.0)  # the conductor fit contains the dielectric one (k = 0)
print(f"fixing k = 0 raises chi-squared by {delta_chi2:.2f} (a real absorption would raise it by far more than 4)")""",
    ),
    ("md", "## Data, fit and residuals"),
    (
        "code",
        """fine = np.linspace(0, 90, 361)
fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7, 5), gridspec_kw={"height_ratios": [3, 1]})
top.errorbar(curve.theta_deg, curve.R, yerr=curve.sigma, fmt="o", ms=3, label="measured")
top.plot(fine, ff.dielectric(np.cos(np.radians(fine)), dielectric["n"]), label=f"dielectric n = {dielectric['n']:.4f}")
top.set_ylabel("R"); top.legend()
model = np.asarray(ff.dielectric(np.cos(np.radians(curve.theta_deg)), dielectric["n"]))
bottom.errorbar(curve.theta_deg, curve.R - model, yerr=curve.sigma, fmt="o", ms=3)
bottom.axhline(0, color="k", lw=0.8); bottom.set_xlabel("angle of incidence (degrees)"); bottom.set_ylabel("data - fit")
plt.show()""",
    ),
    (
        "md",
        """## How honest are the error bars?

The file was made by `data/synthetic/generate.py` from a known index (listed in `truth.csv`):
the fitted value should be within a few standard errors of it.""",
    ),
    (
        "code",
        """truth = 1.5168
pull = (dielectric["n"] - truth) / dielectric.error("n")
print(f"n = {dielectric['n']:.5f} ± {dielectric.error('n'):.5f}: {pull:+.2f} standard errors from the truth {truth}")""",
    ),
    (
        "md",
        """## Near-normal angles only

Below about 15° the reflectance of a metal depends on n and k almost only through F0, so n and
k trade off. The fit says so instead of reporting a precise answer.""",
    ),
    (
        "code",
        """near = ff.read_measurements(DATA / "gold_near_normal_noisy.csv").curves[1]  # 550 nm
full = ff.read_measurements(DATA / "gold_spectral_noisy.csv").curves[1]
for label, c in (("angles to %g degrees" % near.theta_deg.max(), near), ("angles to %g degrees" % full.theta_deg.max(), full)):
    fit = ff.fit_nk(c.theta_deg, c.R, sigma=c.sigma)
    print(f"{label:22} n = {fit['n']:.3f} ± {fit.error('n'):.3f}, k = {fit['k']:.3f} ± {fit.error('k'):.3f}, "
          f"correlation {fit.correlation[0, 1]:+.4f}, condition {fit.condition:.3g}, poorly determined: {fit.poorly_determined}")
near_fit = ff.fit_nk(near.theta_deg, near.R, sigma=near.sigma)""",
    ),
    ("md", "## Conclusion"),
    (
        "code",
        """print(f"The sample is a dielectric with n = {dielectric['n']:.4f} ± {dielectric.error('n'):.4f} "
      f"({abs(pull):.1f} standard errors from the index it was made with); absorption is not needed "
      f"(Δχ² = {delta_chi2:.2f}). With near-normal angles only, the gold fit's condition number is "
      f"{near_fit.condition:.0f} and it is flagged poorly determined: {bool(near_fit.poorly_determined)}.")""",
    ),
]

NOTEBOOKS["02_where_schlick_fails.ipynb"] = [
    (
        "md",
        """# Where Schlick fails

**Question:** for which materials and angles is Schlick's approximation wrong by more than a
renderer can afford, how much of that does F82-tint repair, and what does each step of accuracy
cost in time?""",
    ),
    (
        "code",
        """import time

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import LogNorm

import fresnel_fit as ff""",
    ),
    (
        "md",
        """## Dielectrics: error over angle

Schlick is exact at normal incidence by construction and, for glass, wrong by about 0.036 near
85° and by 23 % (relative) near 56°.""",
    ),
    (
        "code",
        """glass = ff.schlick_error(1.5)
print(f"glass: max |error| {glass.max_abs_error:.4f} at {glass.max_abs_error_theta_deg:.2f} deg, "
      f"max relative {glass.max_rel_error:.1%} at {glass.max_rel_error_theta_deg:.2f} deg")
theta = np.linspace(0, 90, 361)
n = np.linspace(1.01, 3.0, 200)
c = np.cos(np.radians(theta))[:, None]
error = np.asarray(ff.schlick(c, ff.f0_from_ior(n)[None, :])) - np.asarray(ff.dielectric(c, n[None, :]))
plt.figure(figsize=(7, 4))
plt.pcolormesh(n, theta, error, cmap="RdBu_r", vmin=-0.2, vmax=0.2, shading="auto")
plt.colorbar(label="Schlick - exact")
plt.xlabel("n (from air)"); plt.ylabel("angle (degrees)"); plt.title("Schlick's signed error, dielectrics")
plt.show()""",
    ),
    ("md", """## Metals: the (n, k) plane, with the library's metals at 550 nm"""),
    (
        "code",
        """nn, kk = np.meshgrid(np.linspace(0.05, 4.0, 80), np.linspace(0.5, 8.0, 76))
grid = np.linspace(0, 90, 181)
maps = {model: ff.schlick_error(nn, kk, model=model, theta_deg=grid).max_abs_error for model in ("schlick", "f82")}
metals = [ff.materials.load(name) for name in ff.materials.names() if ff.materials.load(name).kind == "metal"]
fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
for ax, (model, values) in zip(axes, maps.items()):
    image = ax.pcolormesh(nn, kk, values, norm=LogNorm(1e-3, 0.5), shading="auto")
    for m in metals:
        n550, k550 = m.at(550)
        ax.plot(n550, k550, "o", color="w", mec="k")
        ax.annotate(m.name, (n550, k550), xytext=(3, 3), textcoords="offset points", color="w", fontsize=8)
    ax.set(title=f"{model}: max |R - R_exact| over 0-90 deg", xlabel="n", ylabel="k")
fig.colorbar(image, ax=axes, label="absolute error")
plt.show()""",
    ),
    (
        "code",
        """rows = []
for m in metals:
    n550, k550 = m.at(550)
    s = float(ff.schlick_error(n550, k550).max_abs_error)
    f = float(ff.schlick_error(n550, k550, model="f82").max_abs_error)
    rows.append((m.name, s, f))
    print(f"{m.name:10} Schlick {s:.4f}   F82-tint {f:.4f}   repaired {1 - f / s:5.1%}")
worst = max(rows, key=lambda r: r[1])""",
    ),
    (
        "md",
        """## What each step costs

Each model, jitted, over 10⁶ angles in float32 (best of a few runs; `fresnel-fit bench` times
them properly on this machine, and `benchmarks/accuracy_cost.py` beside their peers).""",
    ),
    (
        "code",
        """cos = jnp.asarray(np.random.default_rng(0).random(1_000_000), jnp.float32)
gold = ff.materials.load("gold").at(550)
f0 = float(ff.f0_from_ior(*gold)); tint = float(ff.f82_tint_from_nk(*gold))
models = {
    "Schlick": jax.jit(lambda c: ff.schlick(c, f0)),
    "F82-tint": jax.jit(lambda c: ff.schlick_f82(c, f0, tint)),
    "exact dielectric": jax.jit(lambda c: ff.dielectric(c, 1.5)),
    "exact conductor": jax.jit(lambda c: ff.conductor(c, *gold)),
}
cost = {}
for name, fn in models.items():
    fn(cos).block_until_ready()  # compile
    times = []
    for _ in range(5):
        t0 = time.perf_counter(); fn(cos).block_until_ready(); times.append(time.perf_counter() - t0)
    cost[name] = min(times) / cos.size * 1e9
    print(f"{name:17} {cost[name]:6.2f} ns/eval  ({cost[name] / cost['Schlick']:.1f}x Schlick)")""",
    ),
    ("md", "## Conclusion"),
    (
        "code",
        """name, s, f = worst
print(f"Schlick is worst on {name} (max error {s:.3f} at 550 nm); F82-tint brings it to {f:.3f} "
      f"for {cost['F82-tint'] / cost['Schlick']:.1f}x Schlick's time, while the exact conductor costs "
      f"{cost['exact conductor'] / cost['Schlick']:.1f}x.")""",
    ),
]

NOTEBOOKS["03_material_design.ipynb"] = [
    (
        "md",
        """# Gradient-based material design

**Question:** can we design materials by differentiating through the exact Fresnel equations and
the colour pipeline? Three designs: (a) a dielectric whose reflectance at 60° is 0.10; (b) the
real-time material (base colour, metallic, F82 tint) that best matches measured gold at every
angle; (c) a hypothetical metal with a chosen F0 colour and a neutral edge, checked for physical
plausibility; (d) the same metal designed through a Drude–Lorentz model, so that its spectra obey
Kramers–Kronig.""",
    ),
    (
        "code",
        """import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
import optimistix as optx

import fresnel_fit as ff

jax.config.update("jax_enable_x64", True)  # this notebook's choice; the package never sets it""",
    ),
    (
        "md",
        """## (a) An index for a target reflectance

Solve `dielectric(cos 60°, n) = 0.10` for n with Newton's method (optimistix), the derivative
coming from `jax` through the exact model.""",
    ),
    (
        "code",
        """cos60 = jnp.cos(jnp.radians(60.0))
target = 0.10
solution = optx.root_find(lambda n, _: ff.dielectric(cos60, n) - target, optx.Newton(rtol=1e-12, atol=1e-12), jnp.array(1.5))
n_design = float(solution.value)
print(f"n = {n_design:.6f}: R(60 deg) = {float(ff.dielectric(cos60, n_design)):.10f}, "
      f"dR/dn there = {float(jax.grad(ff.dielectric, argnums=1)(cos60, n_design)):.4f}")""",
    ),
    (
        "md",
        """## (b) A real-time gold

Target: the spectrally exact angle-resolved reflectance of Johnson & Christy gold, in linear
ACEScg (in linear sRGB gold's red is 1.037 at normal incidence, outside the gamut, and no base
colour could reach it).
Model: the metallic workflow with F82-tint, `schlick_f82(cos θ, metallic_f0(base_color, metallic), tint)`.
Parameters stay in range through `sin²` (colours and metallic in [0, 1], both ends reached at
finite values: gold's red wants exactly 1) and a square (tint ≥ 0).""",
    ),
    (
        "code",
        """gold = ff.materials.load("gold")
theta = jnp.linspace(0.0, 89.0, 90)
cos = jnp.cos(jnp.radians(theta))
exact = ff.rgb_reflectance(gold.wavelength_nm, gold.n, gold.k, theta, colourspace="ACEScg")

def unpack(z):
    return jnp.sin(z[:3]) ** 2, jnp.sin(z[3]) ** 2, z[4:] ** 2

def render(z):
    base, metallic, tint = unpack(z)
    return ff.schlick_f82(cos[:, None], ff.metallic_f0(base, metallic), tint)

start_f0 = ff.rgb_f0(gold.wavelength_nm, gold.n, gold.k, colourspace="ACEScg")
z0 = jnp.concatenate([jnp.arcsin(jnp.sqrt(start_f0)), jnp.array([jnp.pi / 2]), jnp.ones(3)])  # Schlick: tint 1
fit = optx.least_squares(lambda z, _: (render(z) - exact).ravel(), optx.LevenbergMarquardt(rtol=1e-10, atol=1e-10), z0, max_steps=500)
print("solver:", fit.result == optx.RESULTS.successful and "converged", "in", int(fit.stats["num_steps"]), "steps")
base, metallic, tint = unpack(fit.value)
def rms(z):
    return float(jnp.sqrt(jnp.mean((render(z) - exact) ** 2)))

before, after = rms(z0), rms(fit.value)
worst = float(jnp.max(jnp.abs(render(fit.value) - exact)))
print(f"base colour {np.round(base, 4)}, metallic {float(metallic):.4f}, F82 tint {np.round(tint, 4)}")
start_worst = float(jnp.max(jnp.abs(render(z0) - exact)))
print(f"rms error over angle: {before:.5f} (Schlick with F0 = rgb_f0) -> {after:.5f} fitted; "
      f"largest single error {start_worst:.4f} -> {worst:.4f}")""",
    ),
    (
        "code",
        """fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
for ax, (label, z) in zip(axes, (("before: Schlick, F0 = rgb_f0", z0), ("after: fitted F82-tint", fit.value))):
    for i, colour in enumerate("rgb"):
        ax.plot(theta, exact[:, i], color=colour, lw=2, alpha=0.4)
        ax.plot(theta, render(z)[:, i], "--", color=colour)
    ax.set(title=label, xlabel="angle (degrees)")
axes[0].set_ylabel("linear ACEScg reflectance (solid: exact gold)")
plt.show()""",
    ),
    (
        "md",
        """## (c) A hypothetical metal

Find n(λ), k(λ) (nine knots from 380 to 780 nm, softplus so both stay positive) whose F0 is
the target colour (0.95, 0.64, 0.54) — the renderer table's copper — and whose edge is neutral:
at 80° the three channels are equal. A small smoothness term keeps the spectra physical-looking.""",
    ),
    (
        "code",
        """knots = jnp.linspace(380.0, 780.0, 9)
target_f0 = jnp.array([0.95, 0.64, 0.54])

def spectra(z):
    return jax.nn.softplus(z[:9]), jax.nn.softplus(z[9:])

def residuals(z, _):
    n, k = spectra(z)
    f0 = ff.rgb_f0(knots, n, k)
    edge = ff.rgb_reflectance(knots, n, k, 80.0)
    smooth = 0.005 * jnp.concatenate([jnp.diff(jnp.log(n)), jnp.diff(jnp.log(k))])
    return jnp.concatenate([f0 - target_f0, edge - edge.mean(), smooth])

z0 = jnp.concatenate([jnp.full(9, 0.5), jnp.full(9, 3.0)])
design = optx.least_squares(residuals, optx.LevenbergMarquardt(rtol=1e-10, atol=1e-10), z0, max_steps=500)
n, k = spectra(design.value)
f0 = ff.rgb_f0(knots, n, k); edge = ff.rgb_reflectance(knots, n, k, 80.0)
print("n:", np.round(n, 3)); print("k:", np.round(k, 3))
print(f"F0 = {np.round(f0, 4)} (target {target_f0.tolist()}); edge at 80 deg = {np.round(edge, 4)}, spread {float(edge.max() - edge.min()):.2e}")""",
    ),
    (
        "code",
        """# physical plausibility: k >= 0 everywhere, and 0 <= R <= 1 at every angle and wavelength
angles = jnp.linspace(0.0, 90.0, 181)
spectral = ff.spectral_reflectance(knots, n, k, jnp.cos(jnp.radians(angles)))
print(f"min k = {float(k.min()):.3f} >= 0: {bool(k.min() >= 0)}; R in [{float(spectral.min()):.4f}, {float(spectral.max()):.4f}]: "
      f"within [0, 1]: {bool((spectral >= 0).all() and (spectral <= 1).all())}")
plt.figure(figsize=(6, 3.5))
plt.plot(knots, n, "o-", label="n"); plt.plot(knots, k, "s-", label="k")
plt.xlabel("wavelength (nm)"); plt.legend(); plt.title("designed metal"); plt.show()""",
    ),
    (
        "md",
        """## (d) The same metal, causal by construction

Nine free knots of n and k need not belong to any real material: a real ε(λ) = (n + ik)² obeys
the Kramers–Kronig relations (ε₁ follows from ε₂ at all wavelengths). Designing instead the
coefficients of a Drude–Lorentz model (`ff.dispersion.DrudeLorentz(2)`: a free-electron term
and two bound oscillators, every strength and width kept positive by `exp`) gives spectra that
obey them, and are passive (ε₂ ≥ 0), whatever the optimiser does. `ff.kramers_kronig_residual`
measures how far each design is from a causal spectrum.""",
    ),
    (
        "code",
        """model = ff.dispersion.DrudeLorentz(2)
names = [name for name in model.names if name != "wp_eV"]  # wp_eV is held: only f_j wp**2 matter
wavelengths = jnp.linspace(380.0, 780.0, 41)
start = {"eps_inf": 1.5, "f0": 0.8, "gamma0_eV": 0.05, "f1": 0.05, "omega1_eV": 2.2, "gamma1_eV": 0.6,
         "f2": 0.4, "omega2_eV": 4.0, "gamma2_eV": 2.0}

def coefficients(z):
    return {"wp_eV": 9.0} | {name: start[name] * jnp.exp(z[i]) for i, name in enumerate(names)}

def dl_residuals(z, _):
    n_dl, k_dl = model.nk(wavelengths, coefficients(z))
    f0 = ff.rgb_f0(wavelengths, n_dl, k_dl)
    edge = ff.rgb_reflectance(wavelengths, n_dl, k_dl, 80.0)
    return jnp.concatenate([f0 - target_f0, edge - edge.mean(), 1e-3 * z])

dl = optx.least_squares(dl_residuals, optx.LevenbergMarquardt(rtol=1e-10, atol=1e-10), jnp.zeros(len(names)), max_steps=500)
n_dl, k_dl = model.nk(wavelengths, coefficients(dl.value))
f0_dl = ff.rgb_f0(wavelengths, n_dl, k_dl); edge_dl = ff.rgb_reflectance(wavelengths, n_dl, k_dl, 80.0)
print({name: round(float(v), 4) for name, v in coefficients(dl.value).items()})
print(f"F0 = {np.round(f0_dl, 4)}; edge at 80 deg = {np.round(edge_dl, 4)}, spread {float(edge_dl.max() - edge_dl.min()):.2e}")""",
    ),
    (
        "code",
        """# the knots' spectrum is what rgb_f0 integrates: linear between them, on the model's grid
knot_n, knot_k = (np.interp(wavelengths, knots, np.asarray(x)) for x in (n, k))
kk_knots = ff.kramers_kronig_residual(np.asarray(wavelengths), knot_n, knot_k).relative
kk_dl = ff.kramers_kronig_residual(np.asarray(wavelengths), np.asarray(n_dl), np.asarray(k_dl)).relative
print(f"Kramers-Kronig residual (RMS of eps_1 - KK(eps_2) over RMS |eps|): nine knots {kk_knots:.3g}, "
      f"Drude-Lorentz {kk_dl:.2g}")
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.plot(knots, n, "o", label="n, knots"); ax.plot(knots, k, "s", label="k, knots")
ax.plot(wavelengths, n_dl, "-", label="n, Drude-Lorentz"); ax.plot(wavelengths, k_dl, "-", label="k, Drude-Lorentz")
ax.set(xlabel="wavelength (nm)", title="two designs of the same F0"); ax.legend(); plt.show()""",
    ),
    ("md", "## Conclusion"),
    (
        "code",
        """print(f"(a) n = {n_design:.4f} gives R(60 deg) = 0.10; (b) the fitted F82-tint gold has an rms colour error of "
      f"{after:.4f} over angle, {before / after:.1f}x less than Schlick with F0 = rgb_f0 ({before:.4f}); "
      f"(c) the designed metal reaches F0 ({', '.join(f'{x:.3f}' for x in f0)}) with an edge spread of "
      f"{float(edge.max() - edge.min()):.1e}, k >= 0 and R <= 1 everywhere; "
      f"(d) through a Drude-Lorentz model it reaches F0 ({', '.join(f'{x:.3f}' for x in f0_dl)}) with an edge spread of "
      f"{float(edge_dl.max() - edge_dl.min()):.1e} and a Kramers-Kronig residual of {kk_dl:.1g}, against {kk_knots:.2g} for the free knots.")""",
    ),
]

NOTEBOOKS["04_total_internal_reflection.ipynb"] = [
    (
        "md",
        """# Total internal reflection and refraction

**Question:** when light goes from glass or water into air, where does total internal
reflection start, what does a diver see looking up (Snell's window), and do gradients stay
usable near the critical angle?""",
    ),
    (
        "code",
        """import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import fresnel_fit as ff

jax.config.update("jax_enable_x64", True)  # this notebook's choice; the package never sets it""",
    ),
    ("md", "## Critical angles"),
    (
        "code",
        """water = ff.materials.load("water").at(550)[0]
glass = ff.materials.load("bk7").at(550)[0]
for name, n_i in (("water", water), ("glass", glass)):
    print(f"{name} -> air: critical angle {np.degrees(float(ff.critical_angle(n_i, 1.0))):.3f} degrees (n = {n_i:.4f})")
print("air -> glass:", float(ff.critical_angle(1.0, glass)), "(NaN: there is none)")""",
    ),
    (
        "md",
        """## Refraction with `refract`

GLSL's convention: `refract(I, N, eta)` with `eta = n_i / n_t`; beyond the critical angle it
returns the zero vector.""",
    ),
    (
        "code",
        """# Light under water travelling up to the surface; the normal faces the incoming light.
normal = jnp.array([0.0, 0.0, -1.0])
for angle in (30.0, 48.0, 49.0, 70.0):
    t = np.radians(angle)
    up = jnp.array([np.sin(t), 0.0, np.cos(t)])
    out = np.asarray(ff.refract(up, normal, water / 1.0))
    note = "zero vector: total internal reflection" if not out.any() else f"leaves at {np.degrees(np.arcsin(out[0])):.1f} deg"
    print(f"{angle:4.0f} deg under water -> {np.round(out, 4)}  {note}")""",
    ),
    (
        "md",
        """## Snell's window

From below, the whole sky above the water is squeezed into a cone of half-angle equal to the
critical angle; outside it the surface is a mirror.""",
    ),
    (
        "code",
        """theta = np.linspace(0, 90, 901)
cos = jnp.cos(jnp.radians(theta))
from_below = ff.dielectric(cos, 1.0, n_i=water)
critical = np.degrees(float(ff.critical_angle(water, 1.0)))
plt.figure(figsize=(7, 3.5))
plt.plot(theta, from_below, label="water -> air (looking up)")
plt.plot(theta, ff.dielectric(cos, water), label="air -> water")
plt.axvline(critical, color="k", ls=":", label=f"critical {critical:.1f} deg")
plt.xlabel("angle from the normal (degrees)"); plt.ylabel("R"); plt.legend(); plt.show()
print(f"Snell's window: a cone {2 * critical:.1f} degrees across holds the whole 180-degree sky")""",
    ),
    ("md", "## Glass to air, s and p"),
    (
        "code",
        """plt.figure(figsize=(7, 3.5))
for pol in ("s", "p", "unpolarized"):
    plt.plot(theta, ff.dielectric(cos, 1.0, n_i=glass, polarization=pol), label=pol)
brewster = np.degrees(np.arctan(1.0 / glass))
plt.axvline(brewster, color="0.5", ls="--", label=f"Brewster {brewster:.1f} deg")
plt.xlabel("angle (degrees)"); plt.ylabel("R"); plt.legend(); plt.show()
print(f"R_p at Brewster's angle: {float(ff.dielectric(jnp.cos(jnp.radians(brewster)), 1.0, n_i=glass, polarization='p')):.2e}")""",
    ),
    (
        "md",
        """## Gradients near the critical angle

Approaching the critical angle from below, dR/dcosθ grows like 1/sqrt(distance) (R rises to 1
with a vertical tangent); at and beyond it R = 1 and the gradient is exactly 0. No NaN anywhere.""",
    ),
    (
        "code",
        """c_crit = float(jnp.cos(ff.critical_angle(glass, 1.0)))
grad = jax.grad(lambda c: ff.dielectric(c, 1.0, n_i=glass))
for offset in (1e-2, 1e-4, 1e-6, 1e-9, 0.0, -1e-9, -1e-3):
    g = float(grad(c_crit + offset))
    print(f"cos = critical {offset:+.0e}: dR/dcos = {g: .4e}  finite: {np.isfinite(g)}")
gradients = [float(grad(c_crit + o)) for o in (1e-2, 1e-4, 1e-6, 1e-9, 0.0, -1e-9, -1e-3)]""",
    ),
    ("md", "## Conclusion"),
    (
        "code",
        """print(f"Total internal reflection starts at {critical:.2f} degrees from water and "
      f"{np.degrees(float(ff.critical_angle(glass, 1.0))):.2f} from BK7; the diver's window is {2 * critical:.1f} degrees "
      f"wide; every gradient near the critical angle is finite (largest {max(abs(g) for g in gradients):.3g}).")""",
    ),
]


NOTEBOOKS["05_dispersion_fits.ipynb"] = [
    (
        "md",
        """# One dispersion model for a whole spectrum

**Question:** a file holds reflectance over angle at 21 wavelengths. Fitting each wavelength
alone gives 21 independent (n, k) pairs, each with its own noise and nothing tying neighbours
together. How much better is one Drude–Lorentz model fitted to every wavelength and angle at
once, and is it consistent with causality (Kramers–Kronig) where the per-wavelength spectrum is
not? The file, `data/synthetic/gold_rakic_spectral_noisy.csv`, was generated from Rakić's
five-oscillator model of gold with noise σ = 0.001, so the truth is known.""",
    ),
    (
        "code",
        """from pathlib import Path

import jax
import matplotlib.pyplot as plt
import numpy as np

import fresnel_fit as ff

DATA = Path("..") / "data" / "synthetic"
gold = ff.read_measurements(DATA / "gold_rakic_spectral_noisy.csv")
w = np.array([curve.wavelength_nm for curve in gold.curves])
print(f"{len(gold.curves)} wavelengths from {w.min():g} to {w.max():g} nm, {gold.curves[0].theta_deg.size} angles each")
with jax.enable_x64(True):
    truth = np.asarray(ff.dispersion.DrudeLorentz(5)(w, ff.dispersion.RAKIC["gold"]))""",
    ),
    (
        "md",
        """## The fit

`ff.fit_dispersion` first fits each wavelength's (n, k) alone (kept as `fit.spectrum`), fits
the model to that spectrum from automatic starts, then refines the model's coefficients on the
reflectances themselves: one least-squares problem over all 945 points, whose covariance gives
the coefficients' error bars and the 1σ bands of n(λ) and k(λ). A two-oscillator Drude–Lorentz
model has nine free coefficients here (`wp_eV` is held: only the products f_j·ωp² matter).""",
    ),
    (
        "code",
        """fit = ff.fit_dispersion(gold, "drude-lorentz:2")
print(f"chi2/dof = {fit.chi2_dof:.3f}, AIC = {fit.aic:.1f}, BIC = {fit.bic:.1f}, converged: {fit.converged}")
print(f"flags: {fit.reason or 'none'}")
for name in fit.free:
    print(f"  {name:10} = {fit.coefficients[name]:.4f} ± {fit.stderr[name]:.4f}")""",
    ),
    (
        "md",
        """The coefficients trade off (the condition-number flag): several oscillator shapes describe
these data equally well, so single coefficients are loosely determined even where n(λ) and k(λ)
are tight. n(λ) and k(λ) are what the data pin down: compare those with the truth.""",
    ),
    (
        "code",
        """alone = fit.spectrum
rms = lambda x: float(np.sqrt(np.mean(x**2)))
n_alone, n_model = rms(alone["n"] - truth.real), rms(fit.n - truth.real)
k_alone, k_model = rms(alone["k"] - truth.imag), rms(fit.k - truth.imag)
print(f"rms error of n: per wavelength {n_alone:.4f}, dispersion model {n_model:.4f} ({n_alone / n_model:.1f}x smaller)")
print(f"rms error of k: per wavelength {k_alone:.4f}, dispersion model {k_model:.4f} ({k_alone / k_model:.1f}x smaller)")
pull_n = (fit.n - truth.real) / fit.n_stderr
print(f"model n within its 1-sigma band at {np.mean(np.abs(pull_n) < 1):.0%} of the wavelengths, within 3 sigma at {np.mean(np.abs(pull_n) < 3):.0%}")
kk_alone = ff.kramers_kronig_residual(w, alone["n"], alone["k"]).relative
kk_model = ff.kramers_kronig_residual(w, fit.n, fit.k).relative
print(f"Kramers-Kronig residual: per wavelength {kk_alone:.3g}, dispersion model {kk_model:.2g}")""",
    ),
    (
        "code",
        """dense = np.linspace(w.min(), w.max(), 301)
n, n_err, k, k_err = fit.nk(dense)
with jax.enable_x64(True):
    exact = np.asarray(ff.dispersion.DrudeLorentz(5)(dense, ff.dispersion.RAKIC["gold"]))
fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
for ax, value, err, points, points_err, true, label in (
    (axes[0], n, n_err, alone["n"], alone["n_stderr"], exact.real, "n"),
    (axes[1], k, k_err, alone["k"], alone["k_stderr"], exact.imag, "k"),
):
    ax.fill_between(dense, value - 3 * err, value + 3 * err, alpha=0.3, label="dispersion fit ± 3σ")
    ax.plot(dense, value, label="dispersion fit")
    ax.errorbar(w, points, points_err, fmt="o", ms=3, label="each wavelength alone")
    ax.plot(dense, true, "k--", lw=1, label="truth (Rakić)")
    ax.set(xlabel="wavelength (nm)", ylabel=label)
axes[0].legend(fontsize=8)
plt.show()""",
    ),
    ("md", "## Conclusion"),
    (
        "code",
        """print(f"One Drude-Lorentz fit of all {len(w)} wavelengths (chi2/dof {fit.chi2_dof:.2f}) recovers n(lambda) with an rms "
      f"error of {n_model:.4f}, {n_alone / n_model:.1f}x smaller than fitting each wavelength alone ({n_alone:.4f}), and k with "
      f"{k_model:.3f} against {k_alone:.3f}; its spectrum is Kramers-Kronig consistent (residual {kk_model:.1g}, against "
      f"{kk_alone:.2g} for the per-wavelength spectrum).")""",
    ),
]


NOTEBOOKS["06_coating_design.ipynb"] = [
    (
        "md",
        """# Thin-film coatings designed by gradient

**Question:** can the layer thicknesses of a coating be found by differentiating through the
stack model? Two designs: (a) a broadband anti-reflection coating on glass, two and four layers
thick, minimising the mean reflectance over 400–700 nm and 0–60°, against bare glass and a
single quarter-wave layer; (b) the thickness of an oxide film on titanium that gives it a chosen
colour, where the colour repeats with thickness and one start is not enough.""",
    ),
    (
        "code",
        """import colour
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
import optimistix as optx

import fresnel_fit as ff

jax.config.update("jax_enable_x64", True)  # this notebook's choice; the package never sets it""",
    ),
    (
        "md",
        """## (a) A broadband anti-reflection coating

The substrate is N-BK7 from the library (its fitted dispersion model); the layers are a low
index, MgF2 with a constant n = 1.38, and a high index, ZrO2 by Cauchy's formula
n = 1.98 + 0.0185/λ² (λ in µm; 2.04 at 550 nm, the coefficients of `data/stacks/ar_coating.toml`).
The figure of merit is the mean unpolarised R over 31 wavelengths from 400 to 700 nm and 13
angles from 0 to 60°. Every coating here is one four-layer stack, MgF2 / ZrO2 / MgF2 / ZrO2 from
the air side down, with unused layers at zero thickness (a zero-thickness layer equals no layer
exactly): bare glass, one quarter wave and the two-layer design are that stack with layers
switched off, and one compiled objective serves them all.""",
    ),
    (
        "code",
        """fine = np.linspace(400.0, 700.0, 151)  # for the figures; every fifth wavelength for the design
w = fine[::5]
cos = jnp.cos(jnp.radians(jnp.linspace(0.0, 60.0, 13)))[:, None]
LOW = 1.38

def high(wavelength):
    return 1.98 + 0.0185 / (wavelength / 1000) ** 2

bk7 = ff.materials.load("bk7").dispersion(fine)
# (wavelengths, 6): air, MgF2, ZrO2, MgF2, ZrO2, glass
media_fine = jnp.asarray(np.stack([np.ones(fine.shape), np.full(fine.shape, LOW), high(fine),
                                   np.full(fine.shape, LOW), high(fine), bk7], axis=-1))
media = media_fine[::5]

@jax.jit
def mean_r(thickness):
    return jnp.mean(ff.stack_reflectance(cos, w, media, thickness))

quarter = np.array([550 / (4 * LOW), 550 / (4 * high(550.0))] * 2)  # quarter waves at 550 nm, per layer
bare = float(mean_r(jnp.zeros(4)))
single = float(mean_r(jnp.array([quarter[0], 0.0, 0.0, 0.0])))
print(f"quarter waves at 550 nm: MgF2 {quarter[0]:.1f} nm, ZrO2 {quarter[1]:.1f} nm (n = {high(550.0):.4f})")
print(f"mean R over 400-700 nm and 0-60 deg: bare BK7 {bare:.4%}, one quarter-wave MgF2 layer {single:.4%}")""",
    ),
    (
        "md",
        """## The gradient through the stack

The thicknesses are optimised as `d = mask · exp(z)`: `exp` keeps them positive and the mask
(1 for a layer in use, 0 for one switched off) selects the design. `jax.grad` of the mean
reflectance with respect to `z` goes through the transfer-matrix recursion; here it is checked
against a central finite difference at a four-layer starting point.""",
    ),
    (
        "code",
        """def objective(z, mask):
    return mean_r(mask * jnp.exp(z))

gradient_of = jax.jit(jax.grad(objective))
four = jnp.ones(4)
z_check = np.log(quarter * np.array([1, 2, 0.3, 0.2]))
gradient = gradient_of(z_check, four)
h = 1e-5
step = h * np.eye(4)
finite = np.array([(float(mean_r(np.exp(z_check + e))) - float(mean_r(np.exp(z_check - e)))) / (2 * h) for e in step])
gradient_error = float(np.max(np.abs(gradient - finite)) / np.max(np.abs(gradient)))
print("jax.grad:          ", np.array2string(np.asarray(gradient), precision=8))
print("central difference:", np.array2string(finite, precision=8))
print(f"largest difference relative to the gradient: {gradient_error:.1e}")
assert gradient_error < 1e-6""",
    ),
    (
        "md",
        """## Two and four layers by BFGS

`optx.minimise` with BFGS, jitted once, from a few starts given in quarter waves at 550 nm: for
two layers the quarter–half design (a quarter of MgF2 over a half of ZrO2) and a quarter–quarter
one; for four, the quarter–half with a pair of quarters or a thin pair underneath, and a thinner
start. The landscape has several local minima, so each start's result is printed and the best
kept.""",
    ),
    (
        "code",
        """solver = optx.BFGS(rtol=1e-8, atol=1e-10)

@jax.jit
def solve(z0, mask):
    solution = optx.minimise(objective, solver, z0, args=mask, max_steps=200, throw=False)
    return mask * jnp.exp(solution.value), objective(solution.value, mask), solution.result == optx.RESULTS.successful

def design(layers, starts):
    mask = jnp.asarray(np.arange(4) < layers, float)
    results = []
    for start in starts:
        d0 = quarter * np.array(start + (1.0,) * (4 - len(start)))
        d, value, converged = solve(jnp.log(d0), mask)
        assert converged, (layers, start)
        results.append((float(value), np.asarray(d)))
        print(f"{layers} layers: start {np.round(d0[:layers], 1)} nm -> {np.round(d[:layers], 1)} nm, mean R {float(value):.4%}")
    return min(results, key=lambda r: r[0])

two_r, two_d = design(2, [(1, 2), (1, 1)])
four_r, four_d = design(4, [(1, 2, 1, 1), (1, 2, 0.3, 0.2), (1.2, 0.5, 0.4, 0.4)])
assert four_r < two_r < single < bare""",
    ),
    (
        "code",
        """coatings = {"bare BK7": np.zeros(4), "quarter-wave MgF2": np.array([quarter[0], 0, 0, 0]), "2 layers": two_d, "4 layers": four_d}
angles = np.array([0.0, 45.0])
spectra = 100 * ff.stack_reflectance(np.cos(np.radians(angles))[:, None, None], fine, media_fine,
                                     np.stack(list(coatings.values()))[:, None, :])  # (angle, coating, wavelength)
fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
for ax, angle, rows in zip(axes, angles, spectra):
    for label, row in zip(coatings, rows):
        ax.plot(fine, row, label=label)
    ax.set(title=f"{angle:g} degrees, unpolarised", xlabel="wavelength (nm)", ylim=(0, 6))
axes[0].set_ylabel("R (%)"); axes[0].legend()
plt.show()""",
    ),
    (
        "md",
        """## (b) The colour of an oxide film on titanium

Anodised titanium gets its colours from the interference of a transparent oxide film on the
metal. The metal is the library's titanium (Johnson & Christy, through its fitted dispersion
model); the oxide a TiO2-like film by Cauchy's formula n = 2.2 + 0.03/λ² (λ in µm; 2.39 at
400 nm, 2.30 at 550 nm; coefficients chosen to be typical of anodic titania, not a published fit). The colour
is that of the normal-incidence reflection of D65 light: the reflectance on a 5 nm grid from 380
to 780 nm, integrated with the CIE 1931 2° observer into XYZ (the matrix built with colour-science,
the integration `ff.rgb_f0` uses), then CIELAB, all in JAX so that the colour is differentiable in the
thickness.""",
    ),
    (
        "code",
        """grid = np.arange(380.0, 781.0, 5.0)
observer = "CIE 1931 2 Degree Standard Observer"
shape = colour.SpectralShape(380, 780, 5)
cmfs = colour.MSDS_CMFS[observer].copy().align(shape).values
d65 = colour.SDS_ILLUMINANTS["D65"].copy().align(shape).values
to_xyz = jnp.asarray((cmfs * d65[:, None]).T / np.sum(cmfs[:, 1] * d65))  # (3, 81): a perfect reflector has Y = 1
white_xy = colour.CCS_ILLUMINANTS[observer]["D65"]
white = jnp.asarray(colour.xy_to_XYZ(white_xy))
film = jnp.asarray(np.stack([np.ones(grid.shape), 2.2 + 0.03 / (grid / 1000) ** 2,
                             ff.materials.load("titanium").dispersion(grid)], axis=-1), complex)

@jax.jit
def xyz(thickness):
    # thickness of any shape -> XYZ of shape thickness.shape + (3,)
    return ff.stack_reflectance(1.0, grid, film, jnp.asarray(thickness)[..., None, None]) @ to_xyz.T

@jax.jit
def lab(x):
    t, e = x / white, (6 / 29) ** 3
    f = jnp.where(t > e, jnp.cbrt(jnp.maximum(t, e)), t / (3 * (6 / 29) ** 2) + 4 / 29)
    return jnp.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], axis=-1)

def srgb(x):
    return np.clip(colour.XYZ_to_sRGB(np.asarray(x)), 0, 1)  # encoded, for display

thickness = np.linspace(0.0, 300.0, 301)
strip = np.asarray(xyz(thickness))
lab_error = float(np.max(np.abs(np.asarray(lab(strip)) - colour.XYZ_to_Lab(strip, white_xy))))
print(f"CIELAB in JAX against colour-science's XYZ_to_Lab, 0-300 nm of oxide: largest difference {lab_error:.1e}")
assert lab_error < 1e-9""",
    ),
    (
        "md",
        """The target is a light blue, sRGB (0.35, 0.50, 0.80). The colour is nearly periodic in the
thickness (each order of interference runs through a similar sequence of hues), so the CIELAB
distance has a minimum in every order: a least-squares solve (Levenberg–Marquardt on the three
CIELAB differences, `d = softplus(z)`) from one start finds the minimum of the order it starts
in. Fifteen starts from 10 to 290 nm, each solved by the one compiled solver, find each of them;
a start below the first minimum may slide to the bare metal instead.""",
    ),
    (
        "code",
        """target_srgb = np.array([0.35, 0.50, 0.80])
target_lab = jnp.asarray(colour.XYZ_to_Lab(colour.sRGB_to_XYZ(target_srgb), white_xy))

def residuals(z, _):
    return lab(xyz(jax.nn.softplus(z))) - target_lab

@jax.jit
def solve_colour(z0):
    solution = optx.least_squares(residuals, optx.LevenbergMarquardt(rtol=1e-10, atol=1e-10), z0, max_steps=100, throw=False)
    d = jax.nn.softplus(solution.value)
    return d, jnp.linalg.norm(residuals(solution.value, None)), xyz(d)

starts = np.arange(10.0, 300.0, 20.0)
solutions = [solve_colour(np.log(np.expm1(start))) for start in starts]
found, distance = (np.array([float(s[i]) for s in solutions]) for i in (0, 1))
minima = []  # (thickness, distance), one per distinct end point
for start, d, de in zip(starts, found, distance):
    print(f"start {start:5.0f} nm -> {float(d):7.2f} nm, CIELAB distance {float(de):6.2f}")
    if not any(abs(d - m) < 0.5 for m, _ in minima):
        minima.append((float(d), float(de)))
orders = [(d, de) for d, de in minima if d > 1]  # below 1 nm: a start that slid to the bare metal
best, best_xyz = float(found[np.argmin(distance)]), np.asarray(solutions[np.argmin(distance)][2])
delta_e76 = float(distance.min())
delta_e2000 = float(colour.delta_E(colour.XYZ_to_Lab(best_xyz, white_xy), np.asarray(target_lab), method="CIE 2000"))
print("local minima:", ", ".join(f"{d:.1f} nm (distance {de:.2f})" for d, de in orders))
print(f"best: {best:.1f} nm of oxide, sRGB {np.round(srgb(best_xyz), 3)} against the target {target_srgb}: "
      f"Delta E 1976 {delta_e76:.2f}, CIEDE2000 {delta_e2000:.2f}")
assert len(orders) >= 2 and delta_e2000 < 2""",
    ),
    (
        "code",
        """fig, (ax, swatches) = plt.subplots(2, 1, figsize=(10, 3.8), gridspec_kw={"height_ratios": [1, 1.2]})
ax.imshow(srgb(strip)[None], extent=(0, 300, 0, 1), aspect="auto")
for d, _ in orders:
    ax.axvline(d, color="k", lw=1, ls="-" if abs(d - best) < 0.5 else "--")
ax.set(xlabel="oxide thickness on titanium (nm)", yticks=[], title="colour at normal incidence, D65 (lines: the local minima; solid: the best)")
swatches.imshow(np.stack([target_srgb, srgb(best_xyz)])[None], extent=(0, 2, 0, 1))
swatches.set(xticks=[0.5, 1.5], xticklabels=["target", f"{best:.1f} nm"], yticks=[])
fig.tight_layout(); plt.show()""",
    ),
    ("md", "## Conclusion"),
    (
        "code",
        """print(f"(a) Mean R over 400-700 nm and 0-60 deg: bare BK7 {bare:.2%}, one quarter-wave MgF2 layer {single:.2%}, "
      f"two layers by BFGS {two_r:.2%} ({', '.join(f'{d:.1f}' for d in two_d[:2])} nm), four layers {four_r:.2%} "
      f"({', '.join(f'{d:.1f}' for d in four_d)} nm), {bare / four_r:.1f}x less than bare glass; jax.grad through the stack "
      f"agrees with a central difference to {gradient_error:.0e}. (b) {best:.1f} nm of oxide colours titanium sRGB "
      f"({', '.join(f'{c:.2f}' for c in srgb(best_xyz))}) against the target ({', '.join(f'{c:.2f}' for c in target_srgb)}), "
      f"CIEDE2000 {delta_e2000:.2f}; {len(orders)} orders of interference gave local minima.")""",
    ),
]


def build(folder: Path = HERE) -> list[Path]:
    """Write every notebook into ``folder``; returns the paths."""
    written = []
    for name, cells in NOTEBOOKS.items():
        notebook = new_notebook(
            cells=[
                new_markdown_cell(src) if kind == "md" else new_code_cell(src)
                for kind, src in cells
            ],
            metadata={
                "kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
                "language_info": {"name": "python"},
            },
        )
        for i, cell in enumerate(notebook.cells):
            cell["id"] = f"cell-{i:02d}"
        nbformat.write(notebook, folder / name)
        written.append(folder / name)
    return written


def main() -> None:
    for path in build():
        print(f"wrote {path.name}")


if __name__ == "__main__":
    main()
