"""Starts for a dispersion fit: coefficients that reproduce a per-wavelength spectrum
roughly, from which a least-squares fit to that spectrum, and then to the reflectances,
proceeds. One or a few per model, from the spectrum's own numbers where a formula allows;
for oscillator models (Drude–Lorentz, Tauc–Lorentz), which are linear in their strengths,
the strengths by nonnegative least squares on epsilon over a grid of energies and widths
(a beam search over the grid's combinations), the best few kept."""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize

from ._base import HC_EV_NM, Dispersion, DispersionSum
from ._oscillators import Drude, DrudeLorentz
from ._tauc_lorentz import TaucLorentz, tauc_lorentz_parts
from ._transparent import Cauchy, Sellmeier

__all__ = ["starts"]

Start = dict[str, float]


def starts(
    model: Dispersion,
    w: np.ndarray,
    n: np.ndarray,
    k: np.ndarray,
    held: Mapping[str, float] | None = None,
) -> list[Start]:
    """Candidate coefficient sets for ``model`` and the spectrum ``(w, n, k)`` (finite);
    ``held``: the coefficients not fitted, at their values."""
    held = dict(held or {})
    base = model.typical() | held
    if isinstance(model, Cauchy):
        return [base | _cauchy(w, n, k, model.urbach)]
    if isinstance(model, Sellmeier):
        return [base | s for s in _sellmeier(model.n_terms, w, n)]
    if isinstance(model, Drude):
        return [base | _drude(w, n, k, eps_inf, 1.0, "wp_eV", "gamma_eV") for eps_inf in (1.0, 4.0)]
    if isinstance(model, DrudeLorentz):
        linear = _drude_lorentz_linear(model, base, held, w, n, k)
        return linear + [s | held for s in _drude_lorentz(model, base, w, n, k)]
    if isinstance(model, TaucLorentz):
        linear = _tauc_lorentz_linear(model, base, held, w, n, k)
        return linear + [s | held for s in _tauc_lorentz(model, base, w, n, k)]
    if isinstance(model, DispersionSum):
        return [base]
    return [base]


def _cauchy(w: np.ndarray, n: np.ndarray, k: np.ndarray, urbach: bool) -> Start:
    inv2 = (1000.0 / w) ** 2
    (a, b, c), *_ = np.linalg.lstsq(np.stack([np.ones_like(w), inv2, inv2**2], -1), n)
    out = {"A": float(max(a, 0.1)), "B": float(b), "C": float(c)}
    if urbach:
        out["k0"] = float(max(np.max(k), 1e-6))
    return out


def _sellmeier(terms: int, w: np.ndarray, n: np.ndarray) -> list[Start]:
    """For UV resonances at a few wavelengths, B1 chosen so that n at mid-range matches
    (the other terms at their typical values)."""
    lam2 = (np.median(w) / 1000.0) ** 2
    target = float(np.median(n)) ** 2 - 1
    out = []
    for c1 in (0.003, 0.01, 0.02):
        # two terms: a UV and an IR resonance; three: two UV and one IR (fused silica's)
        rest = (
            {"B2": 0.9, "C2": 98.0}
            if terms == 2
            else {"B2": 0.4, "C2": 0.0135, "B3": 0.9, "C3": 98.0}
        )
        others = sum(rest[f"B{j}"] * lam2 / (lam2 - rest[f"C{j}"]) for j in range(2, terms + 1))
        b1 = max((target - others) * (lam2 - c1) / lam2, 0.05)
        start = {"B1": b1, "C1": c1}
        start |= {key: rest[key] for j in range(2, terms + 1) for key in (f"B{j}", f"C{j}")}
        out.append(start)
    return out


def _drude(
    w: np.ndarray, n: np.ndarray, k: np.ndarray, eps_inf: float, wp2_per: float, wp: str, gamma: str
) -> Start:
    """Drude strength and damping from the longest wavelength, where free electrons
    dominate: ``eps1 = eps_inf - S / E**2``, ``eps2 = S gamma / E**3`` (``S = wp**2``)."""
    i = int(np.argmax(w))
    e = HC_EV_NM / w[i]
    eps1, eps2 = n[i] ** 2 - k[i] ** 2, 2 * n[i] * k[i]
    strength = max((eps_inf - eps1) * e * e, 1.0)
    damping = float(np.clip(eps2 * e**3 / strength, 1e-3, 5.0))
    return {wp: float(np.sqrt(strength / wp2_per)), gamma: damping, "eps_inf": eps_inf}


def _drude_lorentz(
    model: DrudeLorentz, base: Start, w: np.ndarray, n: np.ndarray, k: np.ndarray
) -> list[Start]:
    wp2 = base["wp_eV"] ** 2
    energies = HC_EV_NM / w
    lo, hi = float(energies.min()), float(energies.max())
    out = []
    for eps_inf in (1.0, 3.0):
        drude = _drude(w, n, k, eps_inf, 1.0, "strength", "gamma0_eV")
        core = {
            "eps_inf": eps_inf,
            "f0": drude["strength"] ** 2 / wp2,
            "gamma0_eV": drude["gamma0_eV"],
        }
        for spread in ((0.9, 1.6), (0.6, 2.5)):
            start = base | core
            m = model.n_oscillators
            centres = np.geomspace(lo * spread[0], hi * spread[1], m) if m > 1 else [hi]
            for j, centre in enumerate(centres, start=1):
                start |= {
                    f"f{j}": 0.3,
                    f"omega{j}_eV": float(centre),
                    f"gamma{j}_eV": 0.5 * float(centre),
                }
            out.append(start)
    return out


def _tauc_lorentz(
    model: TaucLorentz, base: Start, w: np.ndarray, n: np.ndarray, k: np.ndarray
) -> list[Start]:
    energies = HC_EV_NM / w
    absorbing = k > 0.02 * max(float(np.max(k)), 1e-12)
    lo, hi = float(energies.min()), float(energies.max())
    gap = float(energies[absorbing].min()) * 0.9 if absorbing.any() else 0.9 * lo
    eps2 = 2 * n * k
    peak = float(energies[int(np.argmax(eps2))]) if np.max(eps2) > 0 else hi
    out = []
    for e0 in sorted({max(peak, gap * 1.3), 1.3 * hi}):
        for eps_inf in (1.0, 2.0):
            start = base | {"eps_inf": eps_inf, "Eg_eV": min(gap, 0.9 * e0)}
            m = model.n_oscillators
            for j, centre in enumerate(np.geomspace(e0, 2 * e0, m) if m > 1 else [e0], start=1):
                start |= {
                    f"A{j}_eV": 100.0 / m,
                    f"E0{j}_eV": float(centre),
                    f"C{j}_eV": min(2.0, float(centre)),
                }
            out.append(start)
    return out


# --- oscillator strengths by linear least squares over a grid of energies and widths --------
def _linear_search(
    target: np.ndarray,
    weight: np.ndarray,
    known: np.ndarray,
    fixed_columns: np.ndarray,
    option_columns: np.ndarray,
    m: int,
    beam: int = 16,
    keep: int = 6,
) -> list[tuple[float, int, tuple[int, ...], np.ndarray]]:
    """Beam search for ``m`` oscillators of the grid: per base state ``b`` (a Drude damping,
    a Tauc gap) the columns ``fixed_columns[b]`` (P, N) and the grid's ``option_columns[b]``
    (O, N) of epsilon per unit strength, ``known[b]`` (N,) the held part. The strengths
    (the model is linear in them) are nonnegative least squares on (Re, Im) of epsilon,
    weighted; returns the ``keep`` best ``(cost, b, options, strengths)``."""

    def solve(b: int, options: tuple[int, ...]) -> tuple[float, np.ndarray]:
        columns = np.concatenate([fixed_columns[b], option_columns[b][list(options)]])
        if columns.shape[0] == 0:
            residual = (target - known[b]) * weight
            return float(np.sum(np.abs(residual) ** 2)), np.zeros(0)
        a = np.concatenate([columns.real, columns.imag], axis=1).T * np.tile(weight, 2)[:, None]
        rhs = np.concatenate([(target - known[b]).real, (target - known[b]).imag])
        rhs = rhs * np.tile(weight, 2)
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(rhs))):
            return np.inf, np.zeros(a.shape[1])  # an option outside the model's domain
        try:
            x, norm = scipy.optimize.nnls(a, rhs, maxiter=50 * a.shape[1])
        except RuntimeError:
            return np.inf, np.zeros(a.shape[1])
        return float(norm**2), x

    states: list[tuple[float, np.ndarray, int, tuple[int, ...]]] = [
        (*solve(b, ()), b, ()) for b in range(len(known))
    ]
    states.sort(key=lambda s: s[0])
    states = states[:beam]
    n_options = option_columns.shape[1]
    for _ in range(m):
        grown: dict[tuple[int, tuple[int, ...]], tuple[float, np.ndarray]] = {}
        for _, _, b, options in states:
            for o in range(options[-1] + 1 if options else 0, n_options):
                key = (b, (*options, o))
                if key not in grown:
                    grown[key] = solve(*key)
        ranked = sorted(grown.items(), key=lambda item: item[1][0])
        states = [(cost, x, b, options) for (b, options), (cost, x) in ranked[:beam]]
    return [(cost, b, options, x) for cost, x, b, options in states[:keep] if np.isfinite(cost)]


def _constant(column: np.ndarray, _: float) -> np.ndarray:
    return column


def _target(n: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """epsilon of the spectrum and a relative weight (1 / |epsilon|)."""
    eps = (n + 1j * k) ** 2
    return eps, 1.0 / np.maximum(np.abs(eps), 1e-3)


def _drude_lorentz_linear(
    model: DrudeLorentz, base: Start, held: Mapping[str, float], w: np.ndarray, n: np.ndarray,
    k: np.ndarray,
) -> list[Start]:  # fmt: skip
    """Starts of a Drude–Lorentz model: the free oscillators' energies and widths from a grid
    spanning (and beyond) the data's energies, the Drude damping from a few values, every
    strength (and eps_inf) by nonnegative least squares on epsilon."""
    values = base | dict(held)
    e = HC_EV_NM / w
    eps, weight = _target(n, k)
    wp2 = values["wp_eV"] ** 2
    lo, hi = float(e.min()), float(e.max())

    def lorentz(omega: float, gamma: float) -> np.ndarray:
        out: np.ndarray = wp2 / (omega**2 - e**2 - 1j * gamma * e)
        return out

    def drude(gamma: float) -> np.ndarray:
        out: np.ndarray = -wp2 / (e**2 + 1j * gamma * e)
        return out

    searched, fixed_terms, known_terms = [], [], []
    for j in range(1, model.n_oscillators + 1):
        shape = (f"omega{j}_eV", f"gamma{j}_eV")
        if f"f{j}" in held:
            known_terms.append(values[f"f{j}"] * lorentz(values[shape[0]], values[shape[1]]))
        elif any(s in held for s in shape):
            fixed_terms.append((j, lorentz(values[shape[0]], values[shape[1]])))
        else:
            searched.append(j)
    known = np.sum(known_terms, axis=0) if known_terms else np.zeros_like(eps)
    linear: list[str] = []  # names of the fixed columns, in order
    columns_of: list[Callable[[float], np.ndarray]] = []
    if "eps_inf" in held:
        known = known + values["eps_inf"]
    else:
        linear.append("eps_inf")
        columns_of.append(lambda g: np.ones_like(eps))  # eps_inf's
    dampings = [values["gamma0_eV"]] if "gamma0_eV" in held else [0.01, 0.03, 0.1, 0.3, 1.0]
    if "f0" in held:
        knowns = np.stack([known + values["f0"] * drude(g) for g in dampings])
    else:
        knowns = np.stack([known] * len(dampings))
        linear.append("f0")
        columns_of.append(drude)
    for j, column in fixed_terms:
        linear.append(f"f{j}")
        columns_of.append(functools.partial(_constant, column))
    fixed = np.stack(
        [np.stack([c(g) for c in columns_of]) if columns_of else np.zeros((0, e.size))
         for g in dampings]
    )  # fmt: skip
    grid = [
        (float(omega), float(gamma))
        for omega in np.geomspace(0.5 * lo, 2.5 * hi, 9)
        for gamma in np.geomspace(0.1, 5.0, 5)
    ]
    options = np.stack([np.stack([lorentz(*o) for o in grid])] * len(dampings))
    out = []
    for _, b, chosen, x in _linear_search(eps, weight, knowns, fixed, options, len(searched)):
        start = dict(base)
        if "gamma0_eV" not in held:
            start["gamma0_eV"] = dampings[b]
        strengths = dict(zip(linear, x[: len(linear)], strict=True))
        for j, o, f in zip(searched, chosen, x[len(linear) :], strict=True):
            start |= {f"omega{j}_eV": grid[o][0], f"gamma{j}_eV": grid[o][1]}
            strengths[f"f{j}"] = f
        start |= {name: float(max(v, 1e-3 if name == "eps_inf" else 1e-6))
                  for name, v in strengths.items()}  # fmt: skip
        out.append(start)
    return out


def _tauc_lorentz_linear(
    model: TaucLorentz, base: Start, held: Mapping[str, float], w: np.ndarray, n: np.ndarray,
    k: np.ndarray,
) -> list[Start]:  # fmt: skip
    """Starts of a Tauc–Lorentz model: the gap from a few values about the absorption onset,
    each free oscillator's peak and width from a grid over (and beyond) the data's energies,
    every amplitude (and eps_inf) by nonnegative least squares on epsilon (epsilon_1 and
    epsilon_2 are both proportional to the amplitude)."""
    values = base | dict(held)
    e = HC_EV_NM / w
    eps, weight = _target(n, k)
    lo, hi = float(e.min()), float(e.max())
    absorbing = k > 0.02 * max(float(np.max(k)), 1e-12)
    onset = float(e[absorbing].min()) if absorbing.any() else lo
    gaps = [values["Eg_eV"]] if "Eg_eV" in held else [0.5 * onset, 0.75 * onset, 0.95 * onset]

    def column(a: float, e0: float, c: float, eg: float) -> np.ndarray:
        if not (c < 2 * e0 and eg < e0):
            return np.full(e.shape, np.nan + 0j)
        with jax.enable_x64(True):
            e1, e2 = tauc_lorentz_parts(
                jnp.asarray(e), *(jnp.asarray(v, jnp.float64) for v in (a, e0, c, eg))
            )
        eps: np.ndarray = np.asarray(e1) + 1j * np.asarray(e2)
        return eps

    searched, linear = [], []
    knowns, fixed = [], []
    for eg in gaps:
        known = np.full(e.shape, values["eps_inf"] + 0j) if "eps_inf" in held else 0 * eps
        columns = [] if "eps_inf" in held else [np.ones_like(eps)]
        for j in range(1, model.n_oscillators + 1):
            shape = (values[f"E0{j}_eV"], values[f"C{j}_eV"])
            if f"A{j}_eV" in held:
                known = known + column(values[f"A{j}_eV"], *shape, eg)
            elif f"E0{j}_eV" in held or f"C{j}_eV" in held:
                columns.append(column(1.0, *shape, eg))
                linear.append(f"A{j}_eV") if eg == gaps[0] else None
            elif eg == gaps[0]:
                searched.append(j)
        knowns.append(known)
        fixed.append(np.stack(columns) if columns else np.zeros((0, e.size), complex))
    linear = ([] if "eps_inf" in held else ["eps_inf"]) + linear
    grid = [
        (float(e0), float(c)) for e0 in np.geomspace(lo, 2.5 * hi, 8) for c in (0.5, 1.0, 2.0, 4.0)
    ]
    options = np.stack([np.stack([column(1.0, *o, eg) for o in grid]) for eg in gaps])
    found = _linear_search(eps, weight, np.stack(knowns), np.stack(fixed), options, len(searched))
    out = []
    for _, b, chosen, x in found:
        start = dict(base)
        if "Eg_eV" not in held:
            start["Eg_eV"] = gaps[b]
        strengths = dict(zip(linear, x[: len(linear)], strict=True))
        for j, o, a in zip(searched, chosen, x[len(linear) :], strict=True):
            start |= {f"E0{j}_eV": grid[o][0], f"C{j}_eV": grid[o][1]}
            strengths[f"A{j}_eV"] = a
        start |= {name: float(max(v, 1e-3)) for name, v in strengths.items()}
        out.append(start)
    return out
