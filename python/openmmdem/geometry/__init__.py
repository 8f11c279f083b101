"""Wall geometry: the parametric Mi-Pro bowl and impeller, and mesh import with the mesh test.

All lengths are in metres; y is vertical (floor at y = 0), the bowl axis is the y axis.
"""
from .meshcheck import MeshError, MeshReport, MeshWarning, check_mesh, load_mesh
from .mipro import MIPRO_AXIS, mipro_bowl, mipro_impeller, mipro_scene_meshes

__all__ = ["MIPRO_AXIS", "mipro_bowl", "mipro_impeller", "mipro_scene_meshes", "load_mesh", "check_mesh",
           "MeshError", "MeshReport", "MeshWarning"]
