"""Fits of measurement files: ragged curves padded into batches, and the automatic choice
between a dielectric and a conductor."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..io import Measurements
from ._api import fit
from ._model import (
    CONDUCTOR,
    DIELECTRIC,
    NUISANCE,
    SCALE,
    SCHLICK,
    THETA_OFFSET,
    Model,
    incidence_cos,
    with_nuisance,
)
from ._result import AMBIGUOUS_DELTA

__all__ = ["MODELS", "fit_measurements", "predicted_reflectance"]

MODELS = {"schlick": SCHLICK, "dielectric": DIELECTRIC, "conductor": CONDUCTOR}
CHOICES = (*MODELS, "auto")


#: Why ``model="auto"`` takes no shared parameters (the CLI says it too).
AUTO_SHARED = (
    "auto chooses a model per curve, but a shared value ties a file's curves into one fit "
    "of one model; give the model: conductor (which fits k = 0 too) or dielectric"
)


def fit_measurements(
    measurements: Measurements | Sequence[Measurements],
    model: str | Model = "auto",
    *,
    n_i: float | None = None,
    free_scale: bool = False,
    free_theta_offset: bool = False,
    shared: Sequence[str] = (),
    fixed: Mapping[str, float] | None = None,
    max_steps: int = 256,
) -> list[dict[str, Any]]:
    """Fit every curve of one or more measurement files; one record per curve, in order.

    Curves of one polarisation layout are fitted in one batch, padded to a common number of
    angles (padding is dropped, and changes no curve's fit). Each record is
    :meth:`FitResult.records`'s, with ``file``, ``wavelength_nm``, ``n_i`` and
    ``polarization``. ``shared`` parameters take one value for all the curves of a file.

    ``model="auto"`` fits a dielectric and a conductor and reports the conductor where
    freeing k lowers chi-squared by more than 4 (a likelihood-ratio test of k = 0); the
    dielectric where k is consistent with 0 and bounded (``k_upper_95`` says how far);
    and, where the two fit alike but k is not bounded (n and k trade off), the conductor,
    flagged ambiguous with the dielectric among its alternatives. ``reason`` says which.
    With ``shared`` it is refused: its two fits would hold two shared values, and a curve's
    choice between them no one joint fit; so is ``fixed`` (``{name: value}`` held in every
    fit), whose names belong to one model.
    """
    files = [measurements] if isinstance(measurements, Measurements) else list(measurements)
    groups: dict[str, list[tuple[int, int, Measurements, Any]]] = {}
    order = 0
    for number, data in enumerate(files):
        for curve in data.curves:
            groups.setdefault(data.polarization, []).append((order, number, data, curve))
            order += 1
    if shared and model == "auto":
        raise ValueError(f"shared: {AUTO_SHARED}")
    if fixed and model == "auto":
        raise ValueError(
            "fixed: name a model (model='dielectric', 'conductor', ...) to hold its parameters"
        )
    records: list[dict[str, Any] | None] = [None] * order
    options: dict[str, Any] = {
        "free_scale": free_scale,
        "free_theta_offset": free_theta_offset,
        "max_steps": max_steps,
        "shared": tuple(shared),
        "fixed": dict(fixed or {}),
    }
    for polarization, entries in groups.items():
        members = [(index, data, curve) for index, _, data, curve in entries]
        batch = _padded(members, n_i, polarization)
        if shared:
            batch["groups"] = np.array([number for _, number, _, _ in entries])
        if model == "auto":
            fits = [
                _choose(d, c)
                for d, c in zip(
                    fit(DIELECTRIC, **batch, **options).records(),
                    fit(CONDUCTOR, **batch, **options).records(),
                    strict=True,
                )
            ]
        else:
            chosen = MODELS[model] if isinstance(model, str) else model
            fits = fit(chosen, **batch, **options).records()
        for (index, data, curve), record in zip(members, fits, strict=True):
            row: dict[str, Any] = {
                "file": data.path,
                "wavelength_nm": curve.wavelength_nm,
                "n_i": data.n_i if n_i is None else n_i,
                "polarization": data.polarization,
            }
            row.update(record)
            # what the reader doubted in the file (sigma in percent? two samples?) stays
            # with every fit of it, so that no reader of the results takes them for sure
            row["warnings"] = list(data.warnings)
            records[index] = row
    return [r for r in records if r is not None]


def _padded(
    members: list[tuple[int, Measurements, Any]], n_i: float | None, polarization: str
) -> dict[str, Any]:
    """The curves of one layout as one batch: angles padded, and points not measured (R
    NaN: an empty cell of an s/p file), given sigma = inf (dropped)."""
    length = max(c.theta_deg.shape[-1] for _, _, c in members)
    shape = (2, length) if polarization == "sp" else (length,)
    count = len(members)
    theta = np.zeros((count, length))
    r = np.zeros((count, *shape))
    sigma = np.full((count, *shape), np.inf)
    for i, (_, _, c) in enumerate(members):
        m = c.theta_deg.shape[-1]
        theta[i, :m] = c.theta_deg
        measured = ~np.isnan(c.R)
        r[i, ..., :m] = np.where(measured, c.R, 0.0)
        sigma[i, ..., :m] = np.where(measured, 1.0 if c.sigma is None else c.sigma, np.inf)
    return {
        "theta_deg": theta,
        "R": r,
        "sigma": sigma,
        "absolute_sigma": np.array([c.sigma is not None for _, _, c in members]),
        "n_i": np.array([d.n_i if n_i is None else n_i for _, d, _ in members]),
        "polarization": polarization,
    }


def _delta_chi2(dielectric: dict[str, Any], conductor: dict[str, Any]) -> float:
    """chi2(k = 0) - chi2(k free), in sigma**2 (or the conductor's residual variance)."""
    m = conductor["num_points"]
    p = 2 + sum(name in conductor and name not in conductor["shared"] for name in NUISANCE)
    if conductor["chi2_dof"] is not None and dielectric["chi2_dof"] is not None:
        return float(dielectric["chi2_dof"] * (m - p + 1) - conductor["chi2_dof"] * (m - p))
    variance = (conductor["rms"] or 0.0) ** 2 * m / max(m - p, 1)
    if not variance:
        return 0.0
    return float(((dielectric["rms"] or 0.0) ** 2 - conductor["rms"] ** 2) * m / variance)


def _choose(dielectric: dict[str, Any], conductor: dict[str, Any]) -> dict[str, Any]:
    """``model="auto"`` for one curve (see :func:`fit_measurements`)."""
    if not conductor["converged"]:
        return {
            **conductor,
            "reason": _join(conductor["reason"], "auto: the conductor fit did not converge"),
        }
    delta = _delta_chi2(dielectric, conductor)
    k = f"k = {conductor['k']:.4g}"
    if delta > AMBIGUOUS_DELTA:
        why = f"auto: {k}; fixing k = 0 raises chi-squared by {delta:.3g} (> 4): conductor"
        chosen = {**conductor, "reason": _join(conductor["reason"], why)}
        if chosen.get("k_upper_95") is not None:
            # the dielectric's fit is the exact profile at k = 0: where it excludes k = 0 no
            # limit is reported, whatever the conductor's check of its parabola concluded
            chosen["k_upper_95"] = None
        return chosen
    upper = conductor.get("k_upper_95")
    if upper is not None and not conductor["poorly_determined"]:
        why = (
            f"auto: k < {upper:.3g} (95 %); freeing k lowers chi-squared by only "
            f"{max(delta, 0):.3g} (<= 4): dielectric"
        )
        return {**dielectric, "k_upper_95": upper, "reason": _join(dielectric["reason"], why)}
    m = conductor["num_points"]
    dof = m - 2 - sum(name in conductor and name not in conductor["shared"] for name in NUISANCE)
    chi2 = conductor["chi2_dof"] * dof if conductor["chi2_dof"] is not None else dof
    alternative = {"n": dielectric["n"], "k": 0.0, "chi2": chi2 + delta}
    why = (
        f"auto: ambiguous: a dielectric n = {dielectric['n']:.4g} and a conductor "
        f"n = {conductor['n']:.4g}, {k} fit these data alike (delta chi2 = {delta:.3g} <= 4)"
    )
    return {
        **conductor,
        "ambiguous": True,
        "alternatives": [*conductor["alternatives"], alternative],
        "reason": _join(conductor["reason"], why),
    }


def _join(*parts: str) -> str:
    return "; ".join(p for p in parts if p)


def predicted_reflectance(record: dict[str, Any]) -> Callable[[np.ndarray], np.ndarray]:
    """The fitted reflectance of a record of :func:`fit_measurements` as a function of
    angle (degrees), in the layout of its data (``(2, angles)`` for s and p)."""
    base = MODELS[record["model"]]
    model = with_nuisance(
        base, scale=SCALE.name in record, theta_offset=THETA_OFFSET.name in record
    )
    params = {p.name: record[p.name] for p in model.parameters}
    polarization = record["polarization"]

    def evaluate(theta_deg: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta_deg, dtype=np.float64)
        with jax.enable_x64(True):
            cos = incidence_cos(jnp.asarray(theta), params.get(THETA_OFFSET.name, 0.0))
            model_params = {k: jnp.asarray(v) for k, v in params.items() if k not in NUISANCE}
            r = base.reflectance(cos, model_params, jnp.asarray(record["n_i"]), polarization)
            out: np.ndarray = np.asarray(r) * params.get(SCALE.name, 1.0)
            return out

    return evaluate
