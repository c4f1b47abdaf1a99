"""Dispersion models: n(lambda) + ik(lambda) of a whole spectrum from a few coefficients.

``_base`` (the interface, epsilon to n + ik, sums), ``_transparent`` (Cauchy, Sellmeier),
``_oscillators`` (Drude, Lorentz, Rakić's Drude–Lorentz), ``_tauc_lorentz``
(Jellison–Modine), ``_tabulated``, ``_kramers_kronig`` (the KK residual of any
spectrum); ``_model`` (a dispersion as the engine's spectral model), ``_starts`` and
``_fit`` (:func:`fit_dispersion`).
docs/dispersion.md gives the formulas, units and citations.
"""

from ._base import HC_EV_NM as HC_EV_NM
from ._base import Dispersion as Dispersion
from ._base import DispersionSum as DispersionSum
from ._base import energy_ev as energy_ev
from ._base import nk_from_epsilon as nk_from_epsilon
from ._fit import AUTO_CANDIDATES as AUTO_CANDIDATES
from ._fit import AUTO_SIMPLER as AUTO_SIMPLER
from ._fit import DispersionFit as DispersionFit
from ._fit import fit_dispersion as fit_dispersion
from ._kramers_kronig import KramersKronigResidual as KramersKronigResidual
from ._kramers_kronig import kramers_kronig_residual as kramers_kronig_residual
from ._model import as_model as as_model
from ._model import from_spec as from_spec
from ._oscillators import RAKIC as RAKIC
from ._oscillators import Drude as Drude
from ._oscillators import DrudeLorentz as DrudeLorentz
from ._oscillators import Lorentz as Lorentz
from ._tabulated import Tabulated as Tabulated
from ._tauc_lorentz import TaucLorentz as TaucLorentz
from ._transparent import Cauchy as Cauchy
from ._transparent import Sellmeier as Sellmeier

__all__ = [
    "AUTO_CANDIDATES",
    "AUTO_SIMPLER",
    "HC_EV_NM",
    "RAKIC",
    "Cauchy",
    "Dispersion",
    "DispersionFit",
    "DispersionSum",
    "Drude",
    "DrudeLorentz",
    "KramersKronigResidual",
    "Lorentz",
    "Sellmeier",
    "Tabulated",
    "TaucLorentz",
    "as_model",
    "energy_ev",
    "fit_dispersion",
    "from_spec",
    "kramers_kronig_residual",
    "nk_from_epsilon",
]
