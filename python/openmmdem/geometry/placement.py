"""Where particles start relative to the walls: overlaps with a mesh, and centres inside a solid.

A sphere that starts overlapping a wall is pushed out by the wall's spring at the first step, at
tens of m/s for a deep overlap; a centre inside a closed solid (a blade, a shaft) is pushed through
the nearest face into the bed, or stays trapped.  Both are almost always a placement mistake.

Which side of a closed mesh is solid.  A closed mesh is either a container (the Mi-Pro bowl: the
particles are inside it) or a solid body (the impeller: the particles are outside it); the DEM
walls are two-sided, so the triangles' orientation does not say which.  The rule here: a closed
mesh is a container when it holds at least half of the particles, or when the particles inside it
fill at least 1 % of its volume (a bed, in one of several containers); any other closed mesh is a
solid, and a particle centre inside it is an error.  Open meshes (sheets) have no inside.

Cost.  Exact distances come from trimesh (``signed_distance``, rays only where a point's nearest
feature is an edge or a vertex).  They are only computed for particles that can matter: those whose
centre is within ``r + h`` of a vertex of the mesh subdivided to edges of at most ``h`` (a point
on a triangle is within ``h`` of one of the subdivided triangle's corners), and, for a solid, those
inside a coarse voxel fill of it (surface voxels count as filled, so a centre inside the solid is
always a suspect unless the voxel shell leaks).  For the Mi-Pro bed (18,000 particles, 418 + 870
triangles) the check takes about 0.8 s on one core.
"""
import numpy as np
import trimesh
from scipy.spatial import cKDTree

__all__ = ["WallPlacement", "wall_placement"]

_MAX_SUBDIVIDED = 400_000   # vertices of the subdivided mesh, at most (about)
_VOXELS = 32                # voxels along the longest side of a solid (coarse: it only picks suspects)
_SAMPLE = 64                # particles whose containment shows a container at once
_FILLED = 0.01              # fraction of a closed mesh's volume its particles fill when it holds them


class WallPlacement:
    """What :func:`wall_placement` found for one mesh.

    Parameters
    ----------
    particles : (K,) numpy.ndarray
        Indices of the particles whose sphere cuts the mesh.
    overlaps : (K,) numpy.ndarray
        By how much (m): radius minus the centre's distance, above the radius when the centre is
        inside a solid.
    inside : (J,) numpy.ndarray
        Indices of the particles whose centre is inside the mesh's solid.
    closed : bool
        The mesh is watertight.
    container : bool
        It holds most of the particles (its inside is free space).
    """

    def __init__(self, particles, overlaps, inside, closed, container):
        self.particles, self.overlaps, self.inside = particles, overlaps, inside
        self.closed, self.container = closed, container


def _oriented(mesh):
    """A copy whose normals point out of the enclosed volume, so that trimesh's signed distance
    (normals where a point projects onto a face, ray parity elsewhere) has one sign convention."""
    m = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    if m.volume < 0:
        m.invert()
    return m


def wall_placement(positions, radii, mesh):
    """Overlaps of spheres with a mesh, and the centres inside it when it is a closed solid.

    Parameters
    ----------
    positions : (N, 3) array_like
        Sphere centres (m).
    radii : (N,) array_like
        Sphere radii (m).
    mesh : trimesh.Trimesh
        The wall (m).

    Returns
    -------
    WallPlacement
        The particles that cut it, by how much, and those inside it.
    """
    positions = np.asarray(positions, float)
    radii = np.asarray(radii, float)
    none = np.zeros(0, dtype=int)
    if len(radii) == 0 or len(mesh.faces) == 0:
        return WallPlacement(none, np.zeros(0), none, False, False)
    closed = bool(mesh.is_watertight)
    r_max = float(radii.max())
    lo, hi = mesh.bounds
    # only spheres reaching into the mesh's bounding box can touch it or be inside it
    box = np.flatnonzero(np.all((positions >= lo - r_max) & (positions <= hi + r_max), axis=1))
    if len(box) == 0:
        return WallPlacement(none, np.zeros(0), none, closed, False)
    x, r = positions[box], radii[box]
    oriented = _oriented(mesh) if closed else mesh
    h = max(r_max, float(np.sqrt(mesh.area / _MAX_SUBDIVIDED)) * 2.0)
    vertices, _ = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=h)
    dv, _ = cKDTree(vertices).query(x, distance_upper_bound=r_max + h)
    near = np.flatnonzero(dv <= r + h)

    container, suspects = False, near
    if closed:
        volume = abs(float(oriented.volume))
        sphere = 4.0 / 3.0 * np.pi * r**3

        def holds(count, filled):
            return count >= 0.5 * len(radii) or filled >= _FILLED * volume

        step = max(1, len(box) // _SAMPLE)
        sampled = float(np.mean(oriented.contains(x[::step])))       # fraction of the box's particles
        container = holds(sampled * len(box), sampled * float(sphere.sum()))
        if not container:
            pitch = max(float(radii.min()), float((hi - lo).max()) / _VOXELS)
            in_box = np.flatnonzero(np.all((x >= lo) & (x <= hi), axis=1))
            filled = in_box[oriented.voxelized(pitch).fill().is_filled(x[in_box])]
            suspects = np.union1d(near, filled)
    if len(suspects) == 0:
        return WallPlacement(none, np.zeros(0), none, closed, container)
    sd = trimesh.proximity.signed_distance(oriented, x[suspects])   # > 0: enclosed
    if closed and not container:   # the sample may miss one container among many: count exactly
        enclosed = suspects[sd > 0]
        container = holds(len(enclosed), float(sphere[enclosed].sum()))
    in_solid = (sd > 0) & closed & (not container)
    overlap = r[suspects] - np.abs(sd)
    overlap[in_solid] = r[suspects][in_solid] + sd[in_solid]
    cut = overlap > 0
    return WallPlacement(box[suspects[cut]], overlap[cut], box[suspects[in_solid]], closed, container)
