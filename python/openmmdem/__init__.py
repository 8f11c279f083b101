"""openmm-dem: the Discrete Element Method for granular flow in moving CAD geometry, on OpenMM.

Granules are OpenMM particles; a ``CustomNonbondedForce`` carries the elastic normal spring between
them, the C++ ``DemForce`` carries damping, friction with history, rolling friction and triangle-mesh
walls, and ``DemIntegrator`` integrates translation and rotation and turns moving meshes.  Build scenes
in SI units with :class:`Scene`; every OpenMM object underneath stays reachable.
"""
from . import platforms as _platforms

# The platforms with DemForce/DemIntegrator kernels here: Reference and CPU always, OpenCL and CUDA
# where they were built and OpenMM has the platform.
KERNEL_PLATFORMS = _platforms.load()

from .plugin import DemContactStatistics, DemForce, DemIntegrator  # noqa: E402
from . import contact, units  # noqa: E402
from .bridges import LiquidBridge  # noqa: E402
from .materials import Material  # noqa: E402
from .motion import Rotation, rotate_about_axis  # noqa: E402
from .scene import Scene  # noqa: E402
from .simulation import Simulation  # noqa: E402

__version__ = "0.1.0"
__all__ = ["KERNEL_PLATFORMS", "DemForce", "DemIntegrator", "DemContactStatistics", "LiquidBridge", "Material", "Rotation", "Scene",
           "Simulation", "contact", "units", "rotate_about_axis", "geometry", "analysis", "study"]

# The larger subpackages load on first use (``dem.geometry.mipro_bowl()``, ``dem.analysis``,
# ``dem.study``), so that ``import openmmdem`` stays quick (the analysis pulls in matplotlib).
_SUBPACKAGES = ("geometry", "analysis", "study")


def __getattr__(name):
    if name in _SUBPACKAGES:
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'openmmdem' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_SUBPACKAGES))
