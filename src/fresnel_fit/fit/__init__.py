"""The fitting engine: any :class:`Model` fitted to reflectance curves, one or a million.

``_model`` (parameters, domains, the built-in models), ``_one`` (one curve: starts, solve,
summary), ``_solver`` (Levenberg-Marquardt for a few parameters), ``_batch`` (chunks,
rounds, devices, the search of other basins), ``_result`` (:class:`FitResult`), ``_api``
(the entry points).
"""

from ._api import fit as fit
from ._api import fit_f0 as fit_f0
from ._api import fit_ior as fit_ior
from ._api import fit_nk as fit_nk
from ._api import solve as solve
from ._measurements import fit_measurements as fit_measurements
from ._model import CONDUCTOR as CONDUCTOR
from ._model import DIELECTRIC as DIELECTRIC
from ._model import SCHLICK as SCHLICK
from ._model import Model as Model
from ._model import Parameter as Parameter
from ._one import CONDITION_LIMIT as CONDITION_LIMIT
from ._one import Solution as Solution
from ._result import FitResult as FitResult
from ._solver import SmallLevenbergMarquardt as SmallLevenbergMarquardt

__all__ = [
    "CONDITION_LIMIT",
    "CONDUCTOR",
    "DIELECTRIC",
    "SCHLICK",
    "FitResult",
    "Model",
    "Parameter",
    "SmallLevenbergMarquardt",
    "Solution",
    "fit",
    "fit_f0",
    "fit_ior",
    "fit_measurements",
    "fit_nk",
    "solve",
]
