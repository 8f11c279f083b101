"""A second granulator, not the Mi-Pro, made here and written to STL in millimetres with z up
(as CAD files usually are): a flat-bottomed bowl of radius 25 mm and height 40 mm (an open
single surface, a lidded closed surface, or a thick-walled open-top solid) and a two- or
four-bladed impeller (a shaft of radius 4 mm up to 30 mm, flat blades 1 to 10 mm above the
floor reaching 21 mm from the axis); and a conical open bowl whose wall widens from 22 mm at
the floor to 30 mm at its 40 mm rim, for the analysis of a wall that is not a cylinder."""
import math

import numpy as np
import trimesh

R_BOWL, H_BOWL = 25.0, 40.0          # mm
SHAFT, TIP, BLADE_BOTTOM, BLADE_TOP, BLADE_THICK, SHAFT_TOP = 4.0, 21.0, 1.0, 10.0, 3.0, 30.0
WALL = 3.0                            # mm, the thick-walled bowl's wall and bottom
CONE_BOTTOM, CONE_TOP = 22.0, 30.0    # mm, the conical bowl's radius at the floor and at the rim


def _z_cylinder(radius, z0, z1, sections=48):
    c = trimesh.creation.cylinder(radius=radius, height=z1 - z0, sections=sections)
    c.apply_translation([0.0, 0.0, 0.5 * (z0 + z1)])
    return c


def bowl(kind="open", radius=R_BOWL, height=H_BOWL):
    """The bowl (mm, z up): "open" (side and floor, no lid), "lidded" (closed surface),
    "holed" (lidded, with holes for a shaft in the floor and the lid), "solid" (a
    thick-walled open-top solid: its cavity has radius ``radius``, floor at z = 0) or
    "conical" (open top, radius CONE_BOTTOM at the floor to CONE_TOP at the rim)."""
    if kind == "conical":   # the floor and the wall: a profile (r, z) turned about the z axis
        return trimesh.creation.revolve(np.array([[0.0, 0.0], [CONE_BOTTOM, 0.0], [CONE_TOP, height]]),
                                        sections=48)
    if kind == "solid":   # the wall's cross-section (r, z) turned about the z axis
        outer = radius + WALL
        profile = [[0.0, -WALL], [outer, -WALL], [outer, height], [radius, height], [radius, 0.0],
                   [0.0, 0.0]]
        m = trimesh.creation.revolve(np.array(profile), sections=48)
        if m.volume < 0:
            m.invert()
        return m
    if kind == "holed":   # lidded, with a 5 mm hole round the axis in the floor and in the lid
        hole = SHAFT + 1.0
        return trimesh.creation.revolve(np.array([[hole, 0.0], [radius, 0.0], [radius, height],
                                                  [hole, height]]), sections=48)
    c = _z_cylinder(radius, 0.0, height)
    if kind == "open":
        top = np.all(np.isclose(c.vertices[c.faces][:, :, 2], height), axis=1)
        c = trimesh.Trimesh(c.vertices, c.faces[~top], process=False)
        c.remove_unreferenced_vertices()
    return c


def impeller(n_blades=2, tip=TIP):
    """The impeller (mm, z up): a shaft and ``n_blades`` flat blades (separate bodies)."""
    bodies = [_z_cylinder(SHAFT, BLADE_BOTTOM, SHAFT_TOP, sections=24)]
    length = tip - 0.5 * SHAFT
    for k in range(n_blades):
        b = trimesh.creation.box(extents=[length, BLADE_THICK, BLADE_TOP - BLADE_BOTTOM])
        b.apply_translation([0.5 * SHAFT + 0.5 * length, 0.0, 0.5 * (BLADE_BOTTOM + BLADE_TOP)])
        b.apply_transform(trimesh.transformations.rotation_matrix(2 * math.pi * k / n_blades, [0, 0, 1]))
        bodies.append(b)
    return trimesh.util.concatenate(bodies)


def write(path, mesh):
    """Write ``mesh`` to ``path`` (STL); returns the path as a string."""
    mesh.export(str(path))
    return str(path)
