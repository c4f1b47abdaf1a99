"""Fit records as reported (table, ``--json``, ``--out``): the same keys for every fit of a
model, F0 for every model, the n-k correlation, and the flags in words."""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ._pbr import f0_from_ior

__all__ = ["FLAG_WORDS", "advice", "complete_record", "flags"]

#: A record's flag fields and the words the table and the plot show for them.
FLAG_WORDS = {
    "poorly_determined": "poorly determined",
    "ambiguous": "ambiguous",
    "misfit": "misfit",
    "warnings": "read with warnings",
}


def flags(record: dict[str, Any]) -> list[str]:
    """The flags of a fit in words; ``not converged`` first where it did not converge."""
    words = [] if record["converged"] else ["not converged"]
    return words + [word for key, word in FLAG_WORDS.items() if record.get(key)]


#: Angles spanning less than this (degrees) cannot separate n from k or from a scale: only
#: away from normal incidence do s and p, and the index's effects, part.
NARROW_SPAN_DEG = 45.0


def advice(record: dict[str, Any], theta_deg: np.ndarray) -> str:
    """What would determine a poorly determined fit better, from the reasons it gives and the
    angles it was measured at (the advice must not ask for a range that is already there)."""
    reason, tips = record["reason"], []
    if "points per free parameter" in reason or "no degrees of freedom" in reason:
        tips.append("measure at more angles")
    vague = (
        "trade off",
        "larger than its value",
        "wider than its parameter's bounds",
        "not quadratic",
    )
    narrow = float(np.ptp(theta_deg)) < NARROW_SPAN_DEG
    if narrow and any(words in reason for words in vague):
        tips.append("measure over a wider range of angles")
    elif "trade off" in reason or "not quadratic" in reason:
        fixed = record.get("fixed", ())
        free = [n for n in ("scale", "theta_offset_deg") if n in record and n not in fixed]
        if free:
            tips.append(f"hold {' and '.join(free)} at a calibrated value if one is known")
        if record["polarization"] == "unpolarized":
            tips.append("measure R_s and R_p apart")
        elif record["polarization"] in ("s", "p"):
            tips.append("measure the other polarisation as well")
    if "rests on a bound" in reason:
        tips.append("check the model and its bounds: the data pull a parameter beyond them")
    return "; ".join(tips)


def complete_record(record: dict[str, Any], chosen: str) -> dict[str, Any]:
    """``record`` with the keys every fit of the model ``chosen`` (``"auto"`` included) has.

    A dielectric chosen by ``auto`` gets ``k = 0.0`` (held by the choice, so no error);
    models with k get ``k_upper_95`` (None unless k is consistent with 0) and
    ``nk_correlation`` (the fit's; None where undefined: k held, or a singular fit); all
    get ``f0`` and ``f0_stderr`` (from n's error alone for a dielectric, from n, k and
    their correlation for a conductor).
    """
    out = dict(record)
    has_k = chosen in ("conductor", "auto")
    if has_k:
        out.setdefault("k", 0.0)
        out.setdefault("k_stderr", None)
        out.setdefault("k_upper_95", None)
        out.setdefault("nk_correlation", None)
    if record["model"] != "schlick":
        out["f0"], out["f0_stderr"] = _f0(out)
    return out


def _f0(record: dict[str, Any]) -> tuple[float | None, float | None]:
    n, k, n_i = record["n"], record.get("k", 0.0), record["n_i"]
    with jax.enable_x64(True):
        value, (d_n, d_k) = jax.value_and_grad(
            lambda n_, k_: f0_from_ior(n_, k_, n_i=n_i), argnums=(0, 1)
        )(jnp.float64(n), jnp.float64(k))
    if not math.isfinite(float(value)):  # a fit that did not converge: JSON has no NaN
        return None, None
    s_n, s_k = record.get("n_stderr"), record.get("k_stderr")
    if s_n is None:
        return float(value), None
    variance = (float(d_n) * s_n) ** 2
    if record["model"] == "conductor":
        rho = record.get("nk_correlation")
        if s_k is None or rho is None:
            return float(value), None
        variance += (float(d_k) * s_k) ** 2 + 2 * rho * float(d_n) * float(d_k) * s_n * s_k
    return float(value), math.sqrt(max(variance, 0.0))
