"""The result of a batch of fits, with the flags that say how far to trust each one."""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import numpy as np

__all__ = ["FitResult"]

#: p-value below which the model does not describe the data.
MISFIT_P = 1e-3
#: delta chi2 within which another minimum cannot be told apart from the best.
AMBIGUOUS_DELTA = 4.0

_ARRAYS = (
    "values",
    "stderr",
    "covariance",
    "correlation",
    "rms",
    "chi2_dof",
    "p_value",
    "misfit",
    "condition",
    "num_points",
    "num_steps",
    "converged",
    "poorly_determined",
    "ambiguous",
    "alternatives",
    "upper_95",
    "message",
    "reason",
)


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=list(_ARRAYS),
    meta_fields=["model", "names", "fixed", "shared"],
)
@dataclasses.dataclass(frozen=True)
class FitResult:
    """Fits of a batch of curves (a single curve is a batch of shape ``()``).

    Attributes
    ----------
    model, names
        The model's name and its parameters' names, in the order of the last axis of
        ``values`` (nuisance parameters ``scale`` and ``theta_offset_deg`` last, if fitted).
    fixed
        The names of the parameters held at given values (their ``stderr`` is NaN).
    shared
        The names of the parameters fitted to one value per group of curves (a global
        fit); their values and errors repeat over the group's curves.
    values, stderr
        Shape ``batch + (p,)``. For ``k`` the error is the rise of k for a one-sigma rise of
        ``k**2`` (in which the reflectance is regular); near 0, read ``upper_95`` instead.
    covariance, correlation
        Shape ``batch + (p, p)`` (NaN rows for fixed parameters).
    rms
        Root-mean-square residual (unweighted, in reflectance).
    chi2_dof, p_value
        Chi-squared per degree of freedom and the probability of a larger one, with absolute
        ``sigma``; NaN without (chi-squared cannot be tested then).
    misfit
        The model does not describe the data: ``p_value < 1e-3``, residual signs in runs
        improbably long, or a free detector scale or angle offset that would fit improbably
        better (score tests, each at 1e-3; ``reason`` says which, and what to try). The
        values are the best of a wrong model.
    condition
        Condition number of the correlation matrix of the fitted parameters.
    num_points, num_steps
        Points fitted and solver steps taken.
    converged
        The solver met its tolerances and every output is finite.
    poorly_determined
        The data cannot pin the parameters down (``reason`` says why): do not read the
        values as precise.
    ambiguous, alternatives
        Other minima within delta chi2 < 4 of the best, which the data cannot tell apart
        from it: per curve a list of ``{name: value, ..., "chi2": chi2}`` (``chi2`` in units
        of sigma**2, or of the residual variance without absolute sigma); for one curve the
        list itself, for a batch an object array of lists.
    upper_95
        Shape ``batch + (p,)``: for ``k`` consistent with 0, its 95 % upper limit from the
        profile likelihood; NaN otherwise.
    message
        ``"converged"`` or what went wrong.
    reason
        Why a fit is flagged, in words ("" when it is not).
    """

    model: str
    names: tuple[str, ...]
    fixed: tuple[str, ...]
    values: np.ndarray
    stderr: np.ndarray
    covariance: np.ndarray
    correlation: np.ndarray
    rms: np.ndarray
    chi2_dof: np.ndarray
    p_value: np.ndarray
    misfit: np.ndarray
    condition: np.ndarray
    num_points: np.ndarray
    num_steps: np.ndarray
    converged: np.ndarray
    poorly_determined: np.ndarray
    ambiguous: np.ndarray
    alternatives: np.ndarray
    upper_95: np.ndarray
    message: np.ndarray
    reason: np.ndarray
    shared: tuple[str, ...] = ()

    @classmethod
    def _of(cls, **fields: Any) -> FitResult:
        """A result from every field by keyword: the frozen dataclass's ``__init__`` sets
        each field through ``object.__setattr__``, this fills its ``__dict__`` at once."""
        result = object.__new__(cls)
        result.__dict__.update(fields)
        return result

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return tuple(self.rms.shape)

    @property
    def flagged(self) -> np.ndarray:
        """Misfit, ambiguous, poorly determined or not converged: not a precise answer."""
        flagged: np.ndarray = np.asarray(
            self.misfit | self.ambiguous | self.poorly_determined | ~self.converged
        )
        return flagged

    def __getitem__(self, name: str) -> np.ndarray:
        """Fitted value of the named parameter: ``result["n"]``."""
        return np.asarray(self.values[..., self._index(name)])

    def error(self, name: str) -> np.ndarray:
        """Standard error of the named parameter (NaN where fixed)."""
        return np.asarray(self.stderr[..., self._index(name)])

    def upper_limit(self, name: str) -> np.ndarray:
        """95 % upper limit of the named parameter where it is consistent with 0, else NaN."""
        return np.asarray(self.upper_95[..., self._index(name)])

    @property
    def k_upper_95(self) -> np.ndarray:
        return self.upper_limit("k")

    def _index(self, name: str) -> int:
        if name not in self.names:
            raise KeyError(f"no parameter {name!r}; this {self.model} fit has {self.names}")
        return self.names.index(name)

    def records(self) -> list[dict[str, Any]]:
        """One flat dict per curve (row-major over the batch), as the CLI prints them."""
        out = []
        for index in np.ndindex(*self.batch_shape):
            row: dict[str, Any] = {"model": self.model}
            for j, name in enumerate(self.names):
                row[name] = float(self.values[index][j])
                row[f"{name}_stderr"] = _none_if_nan(float(self.stderr[index][j]))
                if not np.isnan(self.upper_95[index][j]):
                    row[f"{name}_upper_95"] = float(self.upper_95[index][j])
            if "n" in self.names and "k" in self.names:
                rho = self.correlation[index][self.names.index("n"), self.names.index("k")]
                row["nk_correlation"] = _none_if_nan(float(rho))
            row.update(
                fixed=list(self.fixed),
                shared=list(self.shared),
                rms=_none_if_nan(float(self.rms[index])),
                chi2_dof=_none_if_nan(float(self.chi2_dof[index])),
                p_value=_none_if_nan(float(self.p_value[index])),
                misfit=bool(self.misfit[index]),
                condition=_none_if_nan(float(self.condition[index])),
                num_points=int(self.num_points[index]),
                num_steps=int(self.num_steps[index]),
                converged=bool(self.converged[index]),
                poorly_determined=bool(self.poorly_determined[index]),
                ambiguous=bool(self.ambiguous[index]),
                alternatives=list(
                    self.alternatives if self.batch_shape == () else self.alternatives[index]
                ),
                reason=str(self.reason[index]),
                message=str(self.message[index]),
            )
            out.append(row)
        return out


def _none_if_nan(x: float) -> float | None:
    """JSON has no NaN or inf: None stands for "not available" (NaN) and "undetermined"."""
    return x if np.isfinite(x) else None
