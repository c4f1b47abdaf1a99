"""The named table of layer stacks the stack tests compare against tmm, and tmm's answers.

Each case is evaluated at 16 points (angles or wavelengths), so that the comparisons compile
one program per number of media. Indices are n + ik with k >= 0, thicknesses in nm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import tmm

POINTS = 16
#: Every case is padded to this many media (the Bragg mirror's) with zero-thickness layers of
#: the substrate's index above the substrate, which are no layers (a test checks it unpadded),
#: so that the comparisons and gradients compile one program.
MEDIA = 22


@dataclass(frozen=True)
class Case:
    name: str
    n: tuple[complex, ...]  # ambient, layers, substrate
    d: tuple[float, ...]  # layer thicknesses, nm
    theta_deg: np.ndarray = field(default_factory=lambda: np.linspace(0.0, 85.0, POINTS))
    wavelength_nm: np.ndarray = field(default_factory=lambda: np.full(POINTS, 550.0))
    incoherent: tuple[bool, ...] | None = None

    @property
    def cos(self) -> np.ndarray:
        return np.cos(np.radians(self.theta_deg))

    def padded(self) -> tuple[np.ndarray, np.ndarray]:
        """``(n, d)`` of ``MEDIA`` media (module docstring), broadcast over the points."""
        extra = MEDIA - len(self.n)
        n = np.array((*self.n[:-1], *(self.n[-1],) * extra, self.n[-1]), complex)
        d = np.array((*self.d, *(0.0,) * extra))
        return np.broadcast_to(n, (POINTS, MEDIA)), np.broadcast_to(d, (POINTS, MEDIA - 2))

    def position(self, medium: int) -> int:
        """Where medium ``medium`` of the unpadded stack sits in the padded one."""
        return MEDIA - 1 if medium == len(self.n) - 1 else medium


def _quarter(n: float, at_nm: float) -> float:
    return at_nm / (4 * n)


def _bragg(pairs: int) -> Case:
    hi, lo = 2.35, 1.46  # TiO2, SiO2 (lossless)
    n = (1.0, *(hi, lo) * pairs, 1.52)
    d = (_quarter(hi, 600.0), _quarter(lo, 600.0)) * pairs
    return Case(
        f"bragg mirror, {pairs} pairs",
        n,
        d,
        theta_deg=np.full(POINTS, 10.0),
        wavelength_nm=np.linspace(450.0, 800.0, POINTS),
    )


GOLD_633 = 0.197 + 3.09j  # Johnson & Christy at 633 nm (approx.)
TUNGSTEN_400 = 3.4 + 2.7j

CASES = (
    Case("quarter-wave MgF2 on glass", (1.0, 1.38, 1.52), (_quarter(1.38, 550.0),)),
    Case(
        "broadband AR, 4 layers",
        (1.0, 1.38, 2.1, 1.46, 2.1, 1.52),
        (94.0, 115.0, 30.0, 14.0),
        wavelength_nm=np.linspace(400.0, 750.0, POINTS),
        theta_deg=np.full(POINTS, 8.0),
    ),
    _bragg(10),
    Case("native oxide on silicon", (1.0, 1.457, 3.882 + 0.019j), (2.0,)),
    Case(
        "Kretschmann: 50 nm gold, glass prism, air",
        (1.515, GOLD_633, 1.0),
        (50.0,),
        theta_deg=np.linspace(40.0, 48.0, POINTS),
        wavelength_nm=np.full(POINTS, 633.0),
    ),
    Case(
        "frustrated TIR: 300 nm air gap between glass",
        (1.5, 1.0, 1.5),
        (300.0,),
        theta_deg=np.linspace(30.0, 80.0, POINTS),
    ),
    Case(
        "1 um tungsten on glass at 400 nm",
        (1.0, TUNGSTEN_400, 1.52),
        (1000.0,),
        wavelength_nm=np.full(POINTS, 400.0),
    ),
    Case(
        "1 mm absorber (k = 0.01) on silicon",
        (1.0, 1.5 + 0.01j, 3.882 + 0.019j),
        (1e6,),
        wavelength_nm=np.full(POINTS, 633.0),
    ),
    Case("one interface: gold", (1.0, GOLD_633), (), wavelength_nm=np.full(POINTS, 633.0)),
)

INCOHERENT_CASES = (
    Case("1 mm glass slab in air", (1.0, 1.5, 1.0), (1e6,), incoherent=(True,)),
    Case(
        "1 mm glass slab, MgF2 coated, on silicon",
        (1.0, 1.38, 1.5, 3.882 + 0.019j),
        (_quarter(1.38, 550.0), 1e6),
        incoherent=(False, True),
    ),
    Case(
        "absorbing 1 mm slab between coatings",
        (1.0, 1.38, 1.5 + 2e-7j, 2.1, 1.52),
        (100.0, 1e6, 60.0),
        incoherent=(False, True, False),
    ),
)


def tmm_coherent(case: Case, pol: str) -> dict[str, np.ndarray]:
    """tmm's coh_tmm at each point: r, t, R, T."""
    out: dict[str, list[complex]] = {"r": [], "t": [], "R": [], "T": []}
    d = [np.inf, *case.d, np.inf]
    for th, wl in zip(np.radians(case.theta_deg), case.wavelength_nm, strict=True):
        data = tmm.coh_tmm(pol, np.array(case.n, complex), d, th, wl)
        for key in out:
            out[key].append(data[key])
    return {key: np.array(v) for key, v in out.items()}


def tmm_ellipsometry(case: Case) -> tuple[np.ndarray, np.ndarray]:
    """tmm's ellips (radians, Delta = angle(-r_p / r_s))."""
    d = [np.inf, *case.d, np.inf]
    psi, delta = [], []
    for th, wl in zip(np.radians(case.theta_deg), case.wavelength_nm, strict=True):
        e = tmm.ellips(np.array(case.n, complex), d, th, wl)
        psi.append(e["psi"])
        delta.append(e["Delta"])
    return np.array(psi), np.array(delta)


def tmm_incoherent(case: Case, pol: str) -> tuple[np.ndarray, np.ndarray]:
    """tmm's inc_tmm: R, T."""
    assert case.incoherent is not None
    d = [np.inf, *case.d, np.inf]
    c_list = ["i", *("i" if f else "c" for f in case.incoherent), "i"]
    r, t = [], []
    for th, wl in zip(np.radians(case.theta_deg), case.wavelength_nm, strict=True):
        data = tmm.inc_tmm(pol, np.array(case.n, complex), d, c_list, th, wl)
        r.append(data["R"])
        t.append(data["T"])
    return np.array(r), np.array(t)
