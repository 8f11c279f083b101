"""What a bowl mesh and an impeller mesh say about a granulator: the cavity and the blades.

Everything here works on meshes already placed in the package's frame (metres, the impeller's
axis along +y through x = z = 0, see :func:`place_meshes`), so that the procedure and the
analysis measure the same things the same way.

The cavity is the space the particles are filled into.  It is found from the bowl alone, on the
axis: from a point half-way up the bowl's bounding box, the nearest bowl surface below is the
floor and the nearest above is the lid (beside the axis where a shaft's hole leaves nothing on
it); with nothing above, the bowl is open at the top and the cavity ends at the rim (the bowl's
highest point).  This reads the three kinds of CAD bowl alike:
a closed surface around the particles (a lidded container, as the built-in Mi-Pro bowl), a
thick-walled solid (the cavity is the pocket of the solid: its inner surface is the wall) and an
open single surface (no lid).  At a set of heights the wall is the first surface a horizontal
ray from the axis meets.  Its radius is that of the wall triangles' corners (the built-in bowl's
36 mm: a polygon's corners lie on the circle it stands for): the largest distance from the axis
of the corners near each height and of the wall's cross-section there; its closest point is the
smallest ray distance (the polygon's flats).
"""
import math
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

__all__ = ["Cavity", "ImpellerShape", "WallProfile", "measure_cavity", "measure_impeller", "rotation_to_y",
           "place_meshes", "swept_clash", "wall_profile"]

_N_HEIGHTS = 24      # heights at which the wall is measured
_N_RAYS = 48         # horizontal rays per height
_BLADE_R = 0.6       # faces reaching beyond this fraction of the tip radius belong to blades
CYLINDER_TOLERANCE = 1e-6   # a wall whose radius varies by less than this fraction is a cylinder


def rotation_to_y(axis):
    """The rotation that takes ``axis`` to +y (the smallest turn; a half turn about x for -y).

    Parameters
    ----------
    axis : (3,) array_like
        The direction to turn up (any length but zero).

    Returns
    -------
    numpy.ndarray
        (3, 3) rotation matrix.

    Raises
    ------
    ValueError
        For a zero-length or non-finite axis.
    """
    a = np.asarray(axis, dtype=float).reshape(-1)
    n = float(np.linalg.norm(a)) if a.shape == (3,) else 0.0
    if a.shape != (3,) or not math.isfinite(n) or n == 0.0:
        raise ValueError(f"the axis must be a non-zero 3-vector, got {np.asarray(axis).tolist()}")
    a = a / n
    y = np.array([0.0, 1.0, 0.0])
    c = float(a @ y)
    if c > 1.0 - 1e-15:
        return np.eye(3)
    if c < -1.0 + 1e-15:
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross(a, y)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def place_meshes(bowl, impeller, axis=(0.0, 1.0, 0.0), origin=(0.0, 0.0, 0.0)):
    """Turn and shift a bowl and an impeller into the package's frame.

    ``axis`` comes to point along +y, the line through ``origin`` along it becomes the y axis, and
    the cavity floor comes to y = 0.  Copies are changed, not the arguments.

    Parameters
    ----------
    bowl, impeller : trimesh.Trimesh
        The meshes (m).
    axis : (3,) array_like, optional
        The impeller's axis, pointing up (any length but zero).
    origin : (3,) array_like, optional
        A point on that axis (m).

    Returns
    -------
    bowl, impeller : trimesh.Trimesh
        The placed copies (m).
    rotation : (3, 3) numpy.ndarray
        The turn applied.
    shift : (3,) numpy.ndarray
        The shift applied (m): a point p of the files goes to ``rotation @ p + shift``.
    """
    rot = rotation_to_y(axis)
    o = np.asarray(origin, dtype=float).reshape(3)
    if not np.all(np.isfinite(o)):
        raise ValueError(f"the origin must be a finite 3-vector, got {o.tolist()}")
    shift = -rot @ o
    placed = []
    for m in (bowl, impeller):
        m = m.copy()
        if not np.allclose(rot, np.eye(3)) or np.any(shift != 0.0):
            m.vertices = np.asarray(m.vertices) @ rot.T + shift
        placed.append(m)
    floor = _axis_hits(placed[0])[0]
    if floor != 0.0:
        lift = np.array([0.0, -floor, 0.0])
        for m in placed:
            m.vertices = np.asarray(m.vertices) + lift
        shift = shift + lift
    return placed[0], placed[1], rot, shift


def _ray(mesh):
    return trimesh.ray.ray_triangle.RayMeshIntersector(mesh)


def _snap_y(mesh, tri, y):
    """A horizontal triangle's own y (exact, as written), else the hit's ``y``."""
    v = np.asarray(mesh.vertices)[np.asarray(mesh.faces)[tri]]
    return float(v[0, 1]) if np.all(v[:, 1] == v[0, 1]) else float(y)


def _vertical_hits(mesh, points, d):
    """For each start point, (y, triangle) of the nearest hit along (0, d, 0), or None."""
    loc, ray_i, tri = _ray(mesh).intersects_location(points, np.tile([0.0, d, 0.0], (len(points), 1)),
                                                     multiple_hits=True)
    out = []
    for i, p in enumerate(points):
        k = np.flatnonzero(ray_i == i)
        if len(k) == 0:
            out.append(None)
            continue
        j = k[np.argmin(np.abs(loc[k, 1] - p[1]))]
        out.append(_snap_y(mesh, tri[j], loc[j, 1]))
    return out


def _axis_hits(mesh):
    """(floor y, lid y or None) of the cavity, seen from the bounding box's mid-height.

    On the axis first; where the axis passes through a hole (a drive shaft through the floor or
    the lid), on rings of 8 points at a fifth, a third and a half of the bowl's half-width: the
    first ring whose eight rays all meet a surface gives the lowest floor (or lowest lid) there.
    """
    lo, hi = np.asarray(mesh.bounds)[:, 1]
    mid = 0.5 * (lo + hi)
    half = 0.5 * float(np.max(np.ptp(np.asarray(mesh.vertices)[:, [0, 2]], axis=0)))
    phi = np.arange(8) * math.pi / 4
    found = []
    for d in (-1.0, 1.0):
        hit = _vertical_hits(mesh, [[0.0, mid, 0.0]], d)[0]
        for frac in (0.2, 1.0 / 3.0, 0.5):
            if hit is not None:
                break
            ring = np.column_stack([frac * half * np.cos(phi), np.full(8, mid), frac * half * np.sin(phi)])
            ys = _vertical_hits(mesh, ring, d)
            if all(y is not None for y in ys):
                hit = min(ys)
        found.append(hit)
    if found[0] is None:
        raise ValueError("the bowl has no floor: seen from half-way up, nothing lies below on or "
                         "near the axis (is --axis the bowl's axis pointing up, and --origin on it?)")
    return found[0], found[1]


@dataclass(frozen=True)
class Cavity:
    """The space the particles fill, in the package's frame (lengths in m).

    Parameters
    ----------
    floor : float
        Height of the cavity's floor (m).
    top : float
        Height of its top: the lid, or the rim when ``open_top`` (m).
    open_top : bool
        True when nothing lies above the cavity on the axis.
    kind : str
        "closed container", "closed solid" or "open surface" (see the module's text).
    heights : tuple of float
        Heights (m) at which the wall was measured.
    wall_radius : tuple of float
        The wall's radius at each (its polygon corners, m).
    wall_clearance : tuple of float
        The wall's closest distance from the axis at each (m).
    corner_y, corner_r : tuple of float
        Height and distance from the axis (m) of every corner of the wall's triangles.
    """
    floor: float
    top: float
    open_top: bool
    kind: str
    heights: tuple
    wall_radius: tuple
    wall_clearance: tuple
    corner_y: tuple = ()
    corner_r: tuple = ()

    @property
    def radius(self):
        """Largest distance (m) of the wall's corners from the axis."""
        return float(max(self.corner_r)) if self.corner_r else float(max(self.wall_radius))

    def corner_radius(self, y0, y1):
        """The largest distance from the axis of the wall's corners in a height band.

        Parameters
        ----------
        y0, y1 : float
            The band's ends (m).

        Returns
        -------
        float
            The radius (m); the profile at the middle when no corner lies in the band.
        """
        y, r = np.asarray(self.corner_y), np.asarray(self.corner_r)
        sel = (y >= y0) & (y <= y1)
        return float(r[sel].max()) if sel.any() else float(self.radius_at(0.5 * (y0 + y1)))

    @property
    def height(self):
        """Floor to top (m)."""
        return float(self.top - self.floor)

    def radius_at(self, y):
        """The wall's radius (its corners) at some heights, interpolated.

        Parameters
        ----------
        y : float or array_like
            Heights (m, package frame); beyond the measured heights the end values hold.

        Returns
        -------
        float or numpy.ndarray
            Radius (m).
        """
        return np.interp(y, self.heights, self.wall_radius)

    def clearance_at(self, y):
        """The closest distance of the wall from the axis at some heights, interpolated.

        Parameters
        ----------
        y : float or array_like
            Heights (m, package frame); beyond the measured heights the end values hold.

        Returns
        -------
        float or numpy.ndarray
            Distance (m).
        """
        return np.interp(y, self.heights, self.wall_clearance)

    def outside(self, positions):
        """Centres outside the cavity: beyond the wall, below the floor, or above a lid.

        Above an open top counts as :meth:`above_top`, not here.

        Parameters
        ----------
        positions : (N, 3) array_like
            Particle centres (m, package frame).

        Returns
        -------
        numpy.ndarray
            Their indices.
        """
        p = np.asarray(positions)
        r = np.hypot(p[:, 0], p[:, 2])
        ok = (r <= self.radius_at(p[:, 1])) & (p[:, 1] >= self.floor)
        if not self.open_top:
            ok &= p[:, 1] <= self.top
        else:
            ok |= p[:, 1] > self.top      # those left through the open top: see above_top
        return np.flatnonzero(~ok)

    def above_top(self, positions):
        """Centres above an open top (none for a lidded bowl).

        Parameters
        ----------
        positions : (N, 3) array_like
            Particle centres (m, package frame).

        Returns
        -------
        numpy.ndarray
            Their indices.
        """
        if not self.open_top:
            return np.zeros(0, dtype=np.int64)
        return np.flatnonzero(np.asarray(positions)[:, 1] > self.top)

    def to_dict(self):
        """The cavity as plain JSON for summary.json (kind, floor, top, radius, height in m).

        Returns
        -------
        dict
            The record.
        """
        return {"kind": self.kind, "floor_y": self.floor, "top_y": self.top, "open_top": self.open_top,
                "radius": self.radius, "height": self.height,
                "min_wall_clearance": float(min(self.wall_clearance)),
                "units": "m (package frame: axis along +y, floor at y = 0)"}


def measure_cavity(bowl):
    """Measure the cavity of a placed bowl mesh (see the module's text for how).

    Parameters
    ----------
    bowl : trimesh.Trimesh
        The bowl in the package's frame (:func:`place_meshes`).

    Returns
    -------
    Cavity
        Floor, top and wall (m).

    Raises
    ------
    ValueError
        When the axis does not run through a cavity (no floor below, or no wall around it).
    """
    floor, lid = _axis_hits(bowl)
    open_top = lid is None
    top = float(np.asarray(bowl.bounds)[1, 1]) if open_top else lid
    if not top > floor:
        raise ValueError(f"the bowl's cavity has no height on the axis (floor y = {floor:g} m, "
                         f"top y = {top:g} m)")
    k = np.arange(_N_HEIGHTS)
    heights = floor + (k + 0.5) / _N_HEIGHTS * (top - floor)
    ray = _ray(bowl)
    phi = 2.0 * math.pi * (np.arange(_N_RAYS) + 0.5) / _N_RAYS
    dirs = np.column_stack([np.cos(phi), np.zeros_like(phi), np.sin(phi)])
    radius, clearance, walls = [], [], []
    verts, faces = np.asarray(bowl.vertices), np.asarray(bowl.faces)
    half = 0.5 * (top - floor) / _N_HEIGHTS
    for y in heights:
        origins = np.tile([0.0, y, 0.0], (_N_RAYS, 1))
        tri, idx, loc = ray.intersects_id(origins, dirs, multiple_hits=True, return_locations=True)
        if len(tri) == 0 or len(set(idx.tolist())) < _N_RAYS:
            raise ValueError(f"the bowl has no wall all round the axis at y = {y:.4g} m (package "
                             "frame): is --axis the bowl's axis, and --origin on it?")
        dist = np.hypot(loc[:, 0], loc[:, 2])
        first = {}
        for t, i, d in zip(tri.tolist(), idx.tolist(), dist.tolist()):
            if i not in first or d < first[i][1]:
                first[i] = (t, d)
        wall = np.unique([t for t, _ in first.values()])
        walls.append(wall)
        clearance.append(min(d for _, d in first.values()))
        # The cross-section of those wall triangles at y, and their corners near y.
        seg = trimesh.intersections.mesh_plane(trimesh.Trimesh(verts, faces[wall], process=False),
                                               [0.0, 1.0, 0.0], [0.0, y, 0.0])
        pts = verts[faces[wall]].reshape(-1, 3)
        pts = np.vstack([seg.reshape(-1, 3), pts[np.abs(pts[:, 1] - y) <= half]])
        radius.append(float(np.max(np.hypot(pts[:, 0], pts[:, 2]))))
    corners = verts[np.unique(faces[np.unique(np.concatenate(walls))])]
    closed = bool(bowl.is_watertight)
    if not closed:
        kind = "open surface"
    else:
        inside = bool(bowl.contains([[0.0, 0.5 * (floor + top), 0.0]])[0])
        kind = "closed container" if inside else "closed solid"
    return Cavity(floor=float(floor), top=float(top), open_top=open_top, kind=kind,
                  heights=tuple(float(h) for h in heights), wall_radius=tuple(radius),
                  wall_clearance=tuple(float(c) for c in clearance),
                  corner_y=tuple(corners[:, 1].tolist()),
                  corner_r=tuple(np.hypot(corners[:, 0], corners[:, 2]).tolist()))


@dataclass(frozen=True)
class ImpellerShape:
    """The impeller's dimensions in the package's frame.

    Parameters
    ----------
    tip_radius : float
        The farthest vertex from the axis (m).
    blade_top, blade_bottom : float
        The blades' highest and lowest points (m).
    shaft_radius : float
        The widest part above the blades (m; 0 if nothing is there).
    n_blades : int
        The number of blades.
    blades_source : str
        Whether ``n_blades`` was detected from the mesh or given.
    """
    tip_radius: float
    blade_top: float
    blade_bottom: float
    shaft_radius: float
    n_blades: int
    blades_source: str

    def to_dict(self):
        """The impeller's dimensions as plain JSON (m) for summary.json.

        Returns
        -------
        dict
            The record.
        """
        d = {k: getattr(self, k) for k in ("tip_radius", "blade_top", "blade_bottom", "shaft_radius",
                                           "n_blades", "blades_source")}
        d["units"] = "m (package frame)"
        return d


def _blade_groups(mesh, tip):
    """Connected groups (through shared corners) of the triangles reaching past _BLADE_R * tip."""
    v = np.asarray(mesh.vertices)
    f = np.asarray(mesh.faces)
    # corners at the same place count as shared (an STL is a triangle soup)
    _, corner = np.unique(np.round(v / (1e-9 * max(tip, 1e-300))), axis=0, return_inverse=True)
    corner = corner.reshape(-1)[f]
    r = np.hypot(v[:, 0], v[:, 2])[f]
    sel = np.flatnonzero(np.any(r > _BLADE_R * tip, axis=1))
    if len(sel) == 0:
        return sel, np.zeros(0, int), np.zeros(0)
    rows = np.repeat(np.arange(len(sel)), 3)
    g = coo_matrix((np.ones(rows.size), (rows, corner[sel].reshape(-1))),
                   shape=(len(sel), int(corner.max()) + 1)).tocsr()
    n, labels = connected_components(g @ g.T, directed=False)
    area = np.bincount(labels, weights=mesh.area_faces[sel], minlength=n)
    return sel, labels, area


def measure_impeller(impeller, n_blades=None):
    """Measure a placed impeller mesh.

    Blades are the groups of triangles beyond 60 % of the tip radius, each at least a tenth of the
    largest by area.

    Parameters
    ----------
    impeller : trimesh.Trimesh
        The impeller in the package's frame (m).
    n_blades : int, optional
        A blade count that overrides the one detected.

    Returns
    -------
    ImpellerShape
        Its dimensions (m) and blade count.
    """
    v = np.asarray(impeller.vertices)
    r = np.hypot(v[:, 0], v[:, 2])
    tip = float(r.max())
    if not tip > 0.0:
        raise ValueError("the impeller has no extent away from its axis")
    sel, labels, area = _blade_groups(impeller, tip)
    big = np.flatnonzero(area >= 0.1 * area.max()) if len(area) else np.zeros(0, int)
    detected = len(big)
    blade_faces = sel[np.isin(labels, big)]
    by = v[np.asarray(impeller.faces)[blade_faces].reshape(-1), 1]
    outer_top = float(by.max())
    above = r[v[:, 1] > outer_top]
    shaft = float(above.max()) if above.size else 0.0
    # the blades' top: their highest point anywhere beyond the shaft (roots included)
    wide = v[r > shaft * (1.0 + 1e-9), 1] if shaft > 0 else v[:, 1]
    blade_top = max(outer_top, float(wide.max()))
    if n_blades is None:
        if detected < 1:
            raise ValueError("could not find the impeller's blades: give their number with --blades")
        n, source = detected, "detected from the impeller mesh"
    else:
        n = int(n_blades)
        if n < 1:
            raise ValueError(f"the number of blades must be at least 1, got {n_blades}")
        source = f"given (the mesh shows {detected})"
    return ImpellerShape(tip_radius=tip, blade_top=blade_top, blade_bottom=float(by.min()),
                         shaft_radius=shaft, n_blades=n, blades_source=source)


def swept_clash(cavity, impeller, tolerance=0.0):
    """Check that the turning impeller stays inside the cavity.

    Parameters
    ----------
    cavity : Cavity
        The bowl's cavity.
    impeller : trimesh.Trimesh
        The placed impeller (m).
    tolerance : float, optional
        Clearance the swept impeller may lack before it counts (m).

    Returns
    -------
    str or None
        Why the turning impeller would cut the bowl (a vertex whose circle about the axis reaches
        the wall's closest point at its height, lies below the floor, or above a lid), or None.
    """
    v = np.asarray(impeller.vertices)
    r = np.hypot(v[:, 0], v[:, 2])
    y = v[:, 1]
    low = np.flatnonzero(y < cavity.floor - tolerance)
    if low.size:
        i = low[np.argmin(y[low])]
        return f"the impeller reaches {1e3 * (cavity.floor - y[i]):.3g} mm below the bowl's floor"
    if not cavity.open_top:
        high = np.flatnonzero(y > cavity.top + tolerance)
        if high.size:
            return f"the impeller reaches {1e3 * (y[high].max() - cavity.top):.3g} mm through the lid"
    inside = (y >= cavity.floor) & (y <= cavity.top)
    gap = cavity.clearance_at(y) - r
    bad = np.flatnonzero(inside & (gap < -tolerance))
    if bad.size:
        i = bad[np.argmin(gap[bad])]
        return (f"turning, the impeller (radius {1e3 * r[i]:.4g} mm at height {1e3 * y[i]:.4g} mm) "
                f"cuts the bowl wall (closest point {1e3 * cavity.clearance_at(y[i]):.4g} mm from the axis)")
    return None


@dataclass(frozen=True)
class WallProfile:
    """The bowl wall's radius against height, read as a surface of revolution.

    Parameters
    ----------
    heights : tuple of float
        Increasing heights (m, package frame) from the cavity floor to its top.
    radii : tuple of float
        The wall's radius (m) at each height (:func:`wall_profile`); linear in between.
    cylinder : bool
        True when the radius varies by less than ``CYLINDER_TOLERANCE`` of itself over the
        height: the wall is then the cylinder of the bowl's radius (:attr:`Cavity.radius`).
    """
    heights: tuple
    radii: tuple
    cylinder: bool

    def radius_at(self, y):
        """The wall's radius at heights ``y``.

        Parameters
        ----------
        y : float or array_like
            Heights (m); beyond the ends the end radii hold.

        Returns
        -------
        numpy.ndarray or float
            Radius (m), the shape of ``y``.
        """
        return np.interp(y, self.heights, self.radii)

    def range(self, y0, y1):
        """The smallest and largest wall radius over each height interval.

        Parameters
        ----------
        y0, y1 : array_like
            Lower and upper ends (m) of the intervals, the same shape.

        Returns
        -------
        (numpy.ndarray, numpy.ndarray)
            Smallest and largest radius (m) over each ``[y0, y1]`` (the profile is linear between
            its heights, so its extremes are at the ends or at a height inside).
        """
        y0, y1 = np.asarray(y0, float), np.asarray(y1, float)
        h, r = np.asarray(self.heights), np.asarray(self.radii)
        ends = np.stack([self.radius_at(y0), self.radius_at(y1)], -1)
        inner = (h > y0[..., None]) & (h < y1[..., None])
        lo = np.minimum(ends.min(-1), np.where(inner, r, np.inf).min(-1))
        hi = np.maximum(ends.max(-1), np.where(inner, r, -np.inf).max(-1))
        return lo, hi

    def to_dict(self):
        """The profile as plain JSON (heights and radii in m).

        Returns
        -------
        dict
            heights, radii, cylinder and units.
        """
        return {"heights": list(self.heights), "radii": list(self.radii), "cylinder": self.cylinder,
                "units": "m"}


def wall_profile(cavity):
    """The bowl wall's radius against height, from the corners of the wall's triangles.

    At each height where wall triangles have corners (:attr:`Cavity.corner_y`), the wall's
    radius is the farthest of those corners from the axis; in between it is linear.  This is the
    surface of revolution through the mesh's corners (a polygon's corners lie on the circle it
    stands for, as for :attr:`Cavity.radius`), exact for a wall of straight pieces meshed as rings
    (a cylinder, a cone, a cone on a cylinder) and within the mesh's own faceting for a curved one.
    A bowl that is not a surface of revolution is read as the one through its farthest corners.

    Parameters
    ----------
    cavity : Cavity
        The cavity of the placed bowl (:func:`measure_cavity`).

    Returns
    -------
    WallProfile
        The profile (heights and radii in m), from the floor to the top.
    """
    floor, top = cavity.floor, cavity.top
    y = np.clip(np.asarray(cavity.corner_y, float), floor, top)
    r = np.asarray(cavity.corner_r, float)
    if len(y) == 0:        # no corners recorded: the measured wall radii at their heights
        y, r = np.asarray(cavity.heights, float), np.asarray(cavity.wall_radius, float)
    heights, inverse = np.unique(y, return_inverse=True)
    radii = np.full(len(heights), -np.inf)
    np.maximum.at(radii, inverse, r)
    if heights[0] > floor:
        heights, radii = np.concatenate([[floor], heights]), np.concatenate([radii[:1], radii])
    if heights[-1] < top:
        heights, radii = np.concatenate([heights, [top]]), np.concatenate([radii, radii[-1:]])
    cylinder = bool(np.ptp(radii) <= CYLINDER_TOLERANCE * np.max(radii))
    if cylinder or len(heights) < 2:
        heights, radii = np.array([floor, top]), np.full(2, cavity.radius)
    return WallProfile(tuple(float(h) for h in heights), tuple(float(x) for x in radii), cylinder)
