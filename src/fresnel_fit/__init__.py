"""fresnel-fit: exact, differentiable Fresnel reflectance and material fitting in JAX.

Importing this package never changes JAX's global configuration: precision follows the
inputs (float32 unless the caller enables x64 and passes float64).
"""

from ._conductor import conductor as conductor
from ._dielectric import critical_angle as critical_angle
from ._dielectric import dielectric as dielectric
from ._dielectric import refract as refract
from ._pbr import diffuse_color as diffuse_color
from ._pbr import energy_split as energy_split
from ._pbr import f0_from_ior as f0_from_ior
from ._pbr import ior_from_f0 as ior_from_f0
from ._pbr import metallic_f0 as metallic_f0
from ._schlick import schlick as schlick

__version__ = "0.1.0"

__all__ = [
    "conductor",
    "critical_angle",
    "dielectric",
    "diffuse_color",
    "energy_split",
    "f0_from_ior",
    "ior_from_f0",
    "metallic_f0",
    "refract",
    "schlick",
]
