"""Write the renderer-parameter tables of docs/renderer.md from the material library.

    python data/renderer/renderer_table.py [--check]

For every library metal: F0 and the F82 tint (linear sRGB and 8-bit sRGB), matched (F0 at
normal incidence, the tint exact at cos = 1/7) and fitted (``ff.fit_renderer_params``,
CIEDE2000 metric); the largest CIEDE2000 of Schlick, F82-tint matched and F82-tint fitted
against the exact colour over 0-90 degrees, with the cosine-weighted means; and, beside them,
Adobe's published table (adobe_f82.csv) with the differences in 8-bit sRGB. ``--check``
compares the tables in the docs with freshly computed ones instead of writing (:func:`agree`).
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
from pathlib import Path

import colour
import numpy as np

import fresnel_fit as ff

HERE = Path(__file__).resolve().parent
DOC = HERE.parents[1] / "docs" / "renderer.md"
START, END = "<!-- renderer-table:start -->", "<!-- renderer-table:end -->"
SYMBOLS = {
    "aluminium": "Al", "chromium": "Cr", "copper": "Cu", "gold": "Au", "iron": "Fe",
    "nickel": "Ni", "platinum": "Pt", "silver": "Ag", "titanium": "Ti",
}  # fmt: skip


def eight_bit(linear: np.ndarray) -> np.ndarray:
    """Linear sRGB to 8-bit sRGB (the sRGB transfer function, clipped to [0, 1])."""
    encoded = colour.cctf_encoding(np.clip(np.asarray(linear, float), 0.0, 1.0), "sRGB")
    return np.asarray(np.round(255 * encoded), int)


def metal_rows(names: list[str]) -> list[dict]:
    rows = []
    for name in names:
        m = ff.materials.load(name)
        spectrum = (m.wavelength_nm, m.n, m.k)
        schlick = ff.appearance_error(*spectrum, model="schlick")
        matched = ff.appearance_error(*spectrum, model="f82")
        fitted = ff.fit_renderer_params(*spectrum, model="f82", metric="delta_e")
        rows.append(
            {
                "name": name,
                "reference": m.reference,
                "f0": matched.params["f0"],
                "tint": matched.params["f82_tint"],
                "fit_f0": fitted.params["f0"],
                "fit_tint": fitted.params["f82_tint"],
                "schlick": schlick,
                "matched": matched,
                "fitted": fitted.error,
            }
        )
    return rows


_NUMBER = re.compile(r"-?\d+(?:\.\d+)?")
#: Relative agreement asked of the fitted columns. The angle-integrated CIEDE2000 is flat
#: near its minimum (parameters 0.004 apart differ by under 0.001 in mean ΔE00), so where a
#: fit stops there depends on rounding that differs between machines.
FITTED_RTOL = 0.01


def agree(doc: str, fresh: str) -> bool:
    """Whether two renderings of the tables agree: the same text around the numbers, each
    number within one unit of its last printed digit (a rounding boundary), and in a column
    headed "fitted" also within FITTED_RTOL."""
    doc_lines, fresh_lines = doc.strip().splitlines(), fresh.strip().splitlines()
    if len(doc_lines) != len(fresh_lines):
        return False
    loose: set[int] = set()
    for a, b in zip(doc_lines, fresh_lines, strict=True):
        if _NUMBER.sub("#", a) != _NUMBER.sub("#", b):
            return False
        cells_a, cells_b = a.split("|"), b.split("|")
        if a.startswith("| metal"):
            loose = {i for i, cell in enumerate(cells_a) if "fitted" in cell}
        for i, (x, y) in enumerate(zip(cells_a, cells_b, strict=True)):
            rtol = FITTED_RTOL if i in loose else 0.0
            for u, v in zip(_NUMBER.findall(x), _NUMBER.findall(y), strict=True):
                unit = 10.0 ** -len(u.partition(".")[2])
                if abs(float(u) - float(v)) > 1.5 * unit + rtol * abs(float(u)):
                    return False
    return True


def _triple(x: np.ndarray, digits: int = 4) -> str:
    return "(" + ", ".join(f"{v:.{digits}f}" for v in x) + ")"


def _bits(x: np.ndarray) -> str:
    return "(" + ", ".join(str(v) for v in eight_bit(x)) + ")"


def _adobe() -> list[dict]:
    with open(HERE / "adobe_f82.csv", newline="") as f:
        return list(csv.DictReader(line for line in f if not line.startswith("#")))


def tables(rows: list[dict]) -> str:
    out = [
        "| metal | F0, linear sRGB | F0, 8-bit | F82 tint matched | tint matched, 8-bit "
        "| F82 tint fitted | F0 fitted, 8-bit | tint fitted, 8-bit |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['name']} | {_triple(r['f0'])} | {_bits(r['f0'])} | {_triple(r['tint'])} "
            f"| {_bits(r['tint'])} | {_triple(r['fit_tint'])} | {_bits(r['fit_f0'])} "
            f"| {_bits(r['fit_tint'])} |"
        )
    out += [
        "",
        "| metal | max ΔE00 Schlick | max ΔE00 F82 matched | max ΔE00 F82 fitted "
        "| mean ΔE00 Schlick | mean F82 matched | mean F82 fitted |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        s, m, f = r["schlick"], r["matched"], r["fitted"]
        out.append(
            f"| {r['name']} | {s.max_delta_e:.2f} at {s.max_delta_e_theta_deg:g}° "
            f"| {m.max_delta_e:.2f} at {m.max_delta_e_theta_deg:g}° "
            f"| {f.max_delta_e:.2f} at {f.max_delta_e_theta_deg:g}° "
            f"| {s.mean_delta_e:.3f} | {m.mean_delta_e:.3f} | {f.mean_delta_e:.3f} |"
        )
    adobe = {r["metal"]: r for r in _adobe()}
    out += [
        "",
        "| metal | Adobe F0, 8-bit | ours | difference | Adobe F82 tint, 8-bit | ours (matched) "
        "| difference |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        a = adobe[SYMBOLS[r["name"]]]
        a_f0 = np.array([int(a[f"f0_{c}8"]) for c in "rgb"])
        a_tint = np.array([int(a[f"tint_{c}8"]) for c in "rgb"])
        ours_f0, ours_tint = eight_bit(r["f0"]), eight_bit(r["tint"])
        out.append(
            f"| {SYMBOLS[r['name']]} | {tuple(a_f0.tolist())} | {tuple(ours_f0.tolist())} "
            f"| {tuple((ours_f0 - a_f0).tolist())} | {tuple(a_tint.tolist())} "
            f"| {tuple(ours_tint.tolist())} | {tuple((ours_tint - a_tint).tolist())} |"
        )
    missing = sorted(set(adobe) - set(SYMBOLS.values()))
    out += ["", f"Adobe's table also lists {', '.join(missing)}, which the library does not hold."]
    return "\n".join(out)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args()
    names = [n for n in ff.materials.names() if ff.materials.load(n).kind == "metal"]
    block = f"{START}\n{tables(metal_rows(names))}\n{END}"
    text = DOC.read_text()
    before, _, rest = text.partition(START)
    _, _, after = rest.partition(END)
    if args.check:
        current = START + rest.partition(END)[0] + END
        if not agree(current, block):
            print("docs/renderer.md: the tables differ from the library's; rerun this script")
            return 1
        return 0
    DOC.write_text(before + block + after)
    return 0


if __name__ == "__main__":
    sys.exit(main())
