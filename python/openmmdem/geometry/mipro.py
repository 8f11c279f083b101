"""Parametric surface meshes of the 250 ml Mi-Pro granulator (docs/design.md, "The Mi-Pro scene").

Units are metres.  The bowl floor is the plane y = 0, the bowl axis is the y axis, gravity is
along -y.  Angles here are polar angles atan2(z, x), positive from +x towards +z (the paper's
sense of turning, a right-handed turn about :data:`MIPRO_AXIS` = -y); a point at angle ``theta`` on a circle of radius ``r`` is ``(r cos theta, y, r sin theta)``.

Both meshes are closed, consistently wound and have outward normals (trimesh's convention; the
bowl's "outside" is away from the space the particles fill).  Their triangle counts follow a
request: the builders search their few integer resolution parameters for the count nearest to it.

The impeller is one closed 2-manifold *by construction* (no boolean backend is needed): the hub's
side is a structured grid whose rows follow the blade roots, the root cells are left out, and each
blade is a tube lofted outwards from the rim of that hole.
"""
import math

import numpy as np
import trimesh

from ..motion import rotate_about_axis

__all__ = ["MIPRO_AXIS", "mipro_bowl", "mipro_impeller", "mipro_scene_meshes"]

_SIN60 = math.sqrt(3.0) / 2.0
_TWO_PI = 2.0 * math.pi

# The paper's impeller turns +x towards +z with y up (clockwise seen from above): by the right-hand
# rule that is a positive turn about -y.  The study gives the impeller this axis, so its positive
# RPM is the paper's sense of turning.
MIPRO_AXIS = (0.0, -1.0, 0.0)


class _Builder:
    """Accumulates vertices and triangles; vertices are added once and shared by index."""

    def __init__(self):
        self.points = []
        self.n = 0
        self.faces = []
        self._cache = None

    def add(self, pts):
        pts = np.asarray(pts, dtype=float).reshape(-1, 3)
        idx = np.arange(self.n, self.n + len(pts))
        self.points.append(pts)
        self.n += len(pts)
        self._cache = None
        return idx

    def xyz(self, idx):
        if self._cache is None:
            self._cache = np.vstack(self.points)
        return self._cache[np.asarray(idx)]

    def tri(self, a, b, c):
        self.faces.append((int(a), int(b), int(c)))

    def arrays(self):
        return np.vstack(self.points), np.asarray(self.faces, dtype=np.int64)


def _ring(radius, y, angles):
    angles = np.asarray(angles, dtype=float)
    y = np.broadcast_to(np.asarray(y, dtype=float), angles.shape)
    return np.column_stack([radius * np.cos(angles), y, radius * np.sin(angles)])


def _wrap(a):
    return (a + math.pi) % _TWO_PI - math.pi


def _stitch(b, a_idx, a_ang, b_idx, b_ang):
    """Triangulate the band between two closed loops A and B, each given in increasing angle.

    A is the lower loop of a side band (or the outer loop of a cap), B the upper (or inner) one;
    the triangles then face outwards on a side band and +y on a cap.  The loops may have
    different numbers of vertices: each step adds the shorter of the two possible diagonals
    (the classic loop-to-loop tiling), giving n_A + n_B triangles.
    """
    n, m = len(a_idx), len(b_idx)
    j0 = int(np.argmin(np.abs(_wrap(np.asarray(b_ang, dtype=float) - a_ang[0]))))
    a_idx = np.asarray(a_idx)
    b_idx = np.roll(np.asarray(b_idx), -j0)
    pa, pb = b.xyz(a_idx), b.xyz(b_idx)
    i = j = 0
    while i < n or j < m:
        ai, ai1, bj, bj1 = i % n, (i + 1) % n, j % m, (j + 1) % m
        advance_a = j == m or (i < n and np.linalg.norm(pa[ai1] - pb[bj])
                               <= np.linalg.norm(pb[bj1] - pa[ai]))
        if advance_a:
            b.tri(a_idx[ai], b_idx[bj], a_idx[ai1])
            i += 1
        else:
            b.tri(a_idx[ai], b_idx[bj], b_idx[bj1])
            j += 1


def _n_rings(n0):
    # Ring spacing about the height of an equilateral triangle on the outer edge length.
    return max(1, int(round(n0 / (_TWO_PI * _SIN60))))


def _cap_rings(n0, multiple=1):
    """Vertex counts of the inner rings of a cap whose outer loop has n0 vertices.

    Counts shrink in proportion to radius, rounded to ``multiple`` (to keep a 3-fold symmetry);
    the innermost ring (at least 5 vertices, or ``multiple``) is fanned to the centre.
    """
    n_rings = _n_rings(n0)
    counts = []
    for k in range(1, n_rings):
        nk = int(round(n0 * (1.0 - k / n_rings) / multiple)) * multiple
        if nk < max(5, multiple):
            break
        counts.append(nk)
    return counts


def _cap_count(n0, multiple=1):
    rings = [n0] + _cap_rings(n0, multiple)
    return sum(a + b for a, b in zip(rings[:-1], rings[1:])) + rings[-1]


def _cap(b, outer_idx, outer_ang, radius, y, up, multiple=1):
    """Close a horizontal circular loop with concentric rings (not one fan of slivers).

    Each ring is turned by half a step from the one outside it so the triangles between rings
    are close to equilateral.  ``up`` selects a +y normal (lid) or -y (floor).
    """
    start = len(b.faces)
    idx, ang = np.asarray(outer_idx), np.asarray(outer_ang, dtype=float)
    n_rings = _n_rings(len(idx))
    for k, nk in enumerate(_cap_rings(len(idx), multiple), start=1):
        new_ang = ang[0] + (np.arange(nk) + 0.5 * k) * _TWO_PI / nk
        new_idx = b.add(_ring(radius * (1.0 - k / n_rings), y, new_ang))
        _stitch(b, idx, ang, new_idx, new_ang)
        idx, ang = new_idx, new_ang
    centre = b.add([[0.0, y, 0.0]])[0]
    for i in range(len(idx)):
        b.tri(idx[i], centre, idx[(i + 1) % len(idx)])
    if not up:
        b.faces[start:] = [(f[0], f[2], f[1]) for f in b.faces[start:]]


def _to_trimesh(builder, what, closed=True):
    verts, faces = builder.arrays()
    mesh = trimesh.Trimesh(verts, faces, process=False)
    # These are construction checks of this module, not a repair: a failure here is a bug.
    if not mesh.is_winding_consistent or (closed and not mesh.is_watertight):
        raise RuntimeError(f"internal error: {what} mesh is not closed and consistently wound")
    if closed and mesh.volume <= 0.0:
        raise RuntimeError(f"internal error: {what} mesh normals point inwards")
    return mesh


# ----------------------------------------------------------------------------------------- bowl

def _bowl_builder(radius, height, n_around, n_rows, lid):
    b = _Builder()
    step = _TWO_PI / n_around
    rows = []
    for j in range(n_rows + 1):
        # Alternate rows are turned by half a segment: near-equilateral side triangles.
        ang = (np.arange(n_around) + 0.5 * j) * step
        rows.append((b.add(_ring(radius, height * j / n_rows, ang)), ang))
    for (ia, aa), (ib, ab) in zip(rows[:-1], rows[1:]):
        _stitch(b, ia, aa, ib, ab)
    _cap(b, rows[0][0], rows[0][1], radius, 0.0, up=False)
    if lid:
        _cap(b, rows[-1][0], rows[-1][1], radius, height, up=True)
    return b


def mipro_bowl(triangles=428, radius=0.036, height=0.065, lid=True):
    """The Mi-Pro bowl: a flat-bottomed cylinder (metres), floor at y = 0, axis along y.

    Parameters
    ----------
    triangles : int
        Requested number of triangles (paper: 428); the nearest count the ring/segment
        parameters can give is used.
    radius, height : float
        Inner radius and height in metres (vertices lie on the cylinder of this radius).
    lid : bool
        Close the top (default) so the mesh is closed; without it the mesh is open.

    Returns
    -------
    trimesh.Trimesh
        The bowl, vertices in metres, normals pointing away from the space the particles fill.
    """
    if triangles < 20 or radius <= 0 or height <= 0:
        raise ValueError("mipro_bowl needs triangles >= 20 and positive radius and height")
    best = None
    for n_around in range(6, 400):
        h = _TWO_PI * radius / n_around
        ideal = height / (_SIN60 * h)
        for n_rows in {max(1, int(math.floor(ideal))), max(1, int(math.ceil(ideal)))}:
            count = 2 * n_around * n_rows + _cap_count(n_around) * (2 if lid else 1)
            key = (abs(count - triangles), abs(n_rows - ideal))
            if best is None or key < best[0]:
                best = (key, (n_around, n_rows))
        if 2 * n_around * max(1.0, ideal - 1.0) > 2 * triangles:
            break
    return _to_trimesh(_bowl_builder(radius, height, *best[1], lid), "bowl", closed=lid)


# ------------------------------------------------------------------------------------- impeller

def _impeller_builder(p, nc, ng, j_below, m_blend, n_coarse, m_coarse, n1, n2, row_gap):
    """Hub + three blades from integer resolution parameters (see :func:`mipro_impeller`).

    nc: chord points across a blade (= hub columns in a root); ng: hub columns between roots;
    j_below: hub rows under the root; m_blend: rows flattening the wavy row over the root;
    n_coarse, m_coarse: columns/rows of the plain shaft above; n1, n2: blade stations inside and
    outside the flare radius; row_gap: height (m) of the flat ring above the highest root edge.
    """
    b = _Builder()
    rh, tan_a, c = p["rh"], p["tan_a"], p["c"]
    beta, zr, a_full, t_v, y0 = p["beta"], p["zr"], p["a_full"], p["t_v"], p["y_lead0"]
    sector = _TWO_PI / 3.0

    def y_lead(z):        # the leading (front, upper) face: y = y_lead0 - z tan(alpha)
        return y0 - z * tan_a

    # Hub columns, sector by sector: the root footprint, then the gap to the next blade.
    foot = beta * (-1.0 + 2.0 * np.arange(nc) / (nc - 1))
    gap = beta + (sector - 2.0 * beta) * (np.arange(1, ng + 1) / (ng + 1))
    theta, y_t, y_l, is_root_cell = [], [], [], []
    zfoot = rh * np.sin(foot)
    ygap_t = (y_lead(zr) - t_v) + ((y_lead(-zr) - t_v) - (y_lead(zr) - t_v)) * np.arange(1, ng + 1) / (ng + 1)
    for s in range(3):
        phi = s * sector
        theta += list(phi + foot) + list(phi + gap)
        y_t += list(y_lead(zfoot) - t_v) + list(ygap_t)
        y_l += list(y_lead(zfoot)) + list(ygap_t + t_v)
        is_root_cell += [True] * (nc - 1) + [False] * (ng + 1)
    theta, y_t, y_l = map(np.asarray, (theta, y_t, y_l))
    nf = len(theta)

    # Hub rows on the fine columns: floor clearance, rows up to the root's trailing edge, the
    # root's leading edge, then rows that blend the wavy edge into a flat ring at y_flat.
    y_flat = y_l.max() + row_gap
    rows = [np.full(nf, c)]
    rows += [c + (y_t - c) * j / j_below for j in range(1, j_below + 1)]
    rows += [y_l + (y_flat - y_l) * m / m_blend for m in range(0, m_blend + 1)]
    grid = np.array([b.add(_ring(rh, yr, theta)) for yr in rows])
    for j in range(len(rows) - 1):
        for i in range(nf):
            if j == j_below and is_root_cell[i]:
                continue          # the hole a blade root fills
            i2 = (i + 1) % nf
            b.tri(grid[j, i], grid[j + 1, i], grid[j, i2])
            b.tri(grid[j, i2], grid[j + 1, i], grid[j + 1, i2])
    _cap(b, grid[0], theta, rh, c, up=False, multiple=3)

    # Plain shaft above: coarser columns, staggered rows, lid.
    hc = _TWO_PI * rh / n_coarse
    y_c0 = y_flat + _SIN60 * hc
    prev_idx, prev_ang = grid[-1], theta
    for r in range(m_coarse + 1):
        ang = (np.arange(n_coarse) + 0.5 * r) * hc / rh
        idx = b.add(_ring(rh, y_c0 + (p["shaft_top"] - y_c0) * r / m_coarse, ang))
        _stitch(b, prev_idx, prev_ang, idx, ang)
        prev_idx, prev_ang = idx, ang
    _cap(b, prev_idx, prev_ang, rh, p["shaft_top"], up=True, multiple=3)

    # Blades: stations are cylinders r = R; a chord point keeps its fraction zeta of the local
    # half-chord z_lim(R), which widens from the root (zr) to the full chord at the flare radius.
    radii = _blade_radii(p, n1, n2)
    zeta = np.sin(foot) / math.sin(beta)
    for s in range(3):
        phi = s * sector
        cols = s * (nc + ng) + np.arange(nc)
        lead, trail = [grid[j_below + 1, cols]], [grid[j_below, cols]]
        for q, R in enumerate(radii[1:], start=1):
            zlim = zr + (a_full - zr) * min(1.0, (R - rh) / (p["r_flare"] - rh))
            z = zeta * zlim
            if q <= n1:       # flare: stations are cylinders r = R
                x = np.sqrt(R * R - z * z)
            else:             # outside: blend the flare-end cylinder into the tip cylinder, so
                w = (q - n1) / n2   # the front/back edges get even steps too
                x = ((1.0 - w) * np.sqrt(p["r_flare"] ** 2 - z * z)
                     + w * np.sqrt(p["rt"] ** 2 - z * z))
            for face, dy in ((lead, 0.0), (trail, -t_v)):
                local = np.column_stack([x, y_lead(z) + dy, z])
                face.append(b.add(rotate_about_axis(local, phi, MIPRO_AXIS)))
        for q in range(len(radii) - 1):
            L0, L1, T0, T1 = lead[q], lead[q + 1], trail[q], trail[q + 1]
            for k in range(nc - 1):
                b.tri(L0[k], L0[k + 1], L1[k])          # leading face: normal up and forward
                b.tri(L0[k + 1], L1[k + 1], L1[k])
                b.tri(T0[k], T1[k], T0[k + 1])          # trailing face: down and backward
                b.tri(T0[k + 1], T1[k], T1[k + 1])
            e = nc - 1                                   # front edge face (+z locally)
            b.tri(T0[e], T1[e], L0[e])
            b.tri(L0[e], T1[e], L1[e])
            b.tri(T0[0], L0[0], T1[0])                   # back edge face (-z locally)
            b.tri(L0[0], L1[0], T1[0])
        L, T = lead[-1], trail[-1]                      # tip, on the cylinder r = tip_radius
        for k in range(nc - 1):
            b.tri(T[k], L[k], T[k + 1])
            b.tri(L[k], L[k + 1], T[k + 1])
    return b


def _blade_radii(p, n1, n2):
    """Blade station radii (metres): graded in the flare so that the radial step follows the
    growing chord spacing (geometric in the half-chord); outside it only their count matters."""
    rh, rf, zr, a_full = p["rh"], p["r_flare"], p["zr"], p["a_full"]
    zlim = zr * (a_full / zr) ** (np.arange(n1 + 1) / n1)
    inner = rh + (zlim - zr) * (rf - rh) / (a_full - zr)
    return np.concatenate([inner, np.linspace(rf, p["rt"], n2 + 1)[1:]])


def _impeller_params(h, p):
    """Integer resolution parameters for a target edge length h (metres)."""
    rh = p["rh"]
    nc = max(3, int(round(2.0 * p["a_full"] / p["cos_a"] / h)) + 1)
    ds = 2.0 * p["beta"] * rh / (nc - 1)                 # hub column spacing in a root
    ng = max(1, int(round((_TWO_PI / 3.0 - 2.0 * p["beta"]) * rh / ds)) - 1)
    # Hub rows near the roots are at most ~2.5 column spacings tall (aspect ratio), else h.
    h_row = min(h, 2.5 * ds)
    j_below = max(1, int(round((p["y_lead0"] - p["t_v"] - p["c"]) / h_row)))
    m_blend = max(1, int(round((p["zr"] * p["tan_a"] + h_row) / h_row)))
    n_coarse = 3 * max(2, int(round(_TWO_PI * rh / h / 3.0)))
    hc = _TWO_PI * rh / n_coarse
    m_coarse = max(1, int(round((p["shaft_top"] - p["y_top_root"]) / (_SIN60 * hc))))
    # Flare stations: a geometric grading whose steps match the local chord spacing
    # (a root chord point moves ~1.6x its z change per station; chord spacing ~ 1.4 z/(nc-1)).
    n1 = max(1, int(round(math.log(p["a_full"] / p["zr"]) / math.log(1.0 + 1.6 / (nc - 1)))))
    n2 = max(1, int(round((p["rt"] - p["r_flare"]) / h)))
    return nc, ng, j_below, m_blend, n_coarse, m_coarse, n1, n2, h_row


def _impeller_count(nc, ng, j_below, m_blend, n_coarse, m_coarse, n1, n2, row_gap=None):
    """Triangles :func:`_impeller_builder` makes for these parameters (without building)."""
    nf = 3 * (nc + ng)
    hub = 2 * nf * (j_below + m_blend + 1) - 6 * (nc - 1) + _cap_count(nf, 3)
    shaft = nf + n_coarse + 2 * n_coarse * m_coarse + _cap_count(n_coarse, 3)
    blades = 3 * ((n1 + n2) * 4 * nc + 2 * (nc - 1))
    return hub + shaft + blades


def mipro_impeller(triangles=868, hub_radius=0.005, tip_radius=0.033, blade_top=0.018,
                   blade_angle_deg=45.0, blade_thickness=0.002, floor_clearance=0.0005,
                   shaft_top=0.060, root_half_angle_deg=33.0):
    """The three-bladed Mi-Pro impeller at angle 0 (one blade centred on +x), metres.

    A hub/shaft cylinder from ``floor_clearance`` to ``shaft_top``, and three flat blades at 120
    degrees from the hub to ``tip_radius`` (the blade ends lie on that cylinder).  Each blade is a
    plate whose faces are inclined at ``blade_angle_deg`` to the horizontal, "backwards": the
    leading face looks forward (the direction of positive rotation, +z for the blade on +x) and
    upward, the bottom edge (at ``floor_clearance``) leads and the top edge (at ``blade_top``)
    trails, so a turning blade lifts the particles in front of it up and over itself.  The blade's
    front and back edges are vertical faces of height thickness / cos(angle).

    A 45-degree plate 17.5 mm high is 15 mm wide in plan, wider than the 10 mm hub, so near the hub
    the blade is narrowed: its root covers +-``root_half_angle_deg`` of the hub (half chord
    z_r = hub_radius sin(angle)) and the half chord grows linearly with radius to the full one at
    radius hub_radius + (full - z_r).

    Parameters
    ----------
    triangles : int, optional
        The requested triangle count (paper: 868), matched as closely as the integer resolution
        parameters allow.
    hub_radius : float, optional
        Radius of the hub and shaft (m).
    tip_radius : float, optional
        Radius of the blade tips (m).
    blade_top : float, optional
        Height of the blades' top edge above the floor (m).
    blade_angle_deg : float, optional
        Inclination of the blade faces to the horizontal (degrees).
    blade_thickness : float, optional
        Thickness of the blade plates (m).
    floor_clearance : float, optional
        Height of the blades' bottom edge and of the hub's bottom above the floor (m).
    shaft_top : float, optional
        Height of the shaft's top (m).
    root_half_angle_deg : float, optional
        Half the angle of the hub a blade root covers (degrees).

    Returns
    -------
    trimesh.Trimesh
        The impeller at angle 0, vertices in metres, one closed mesh with outward normals.  It
        turns in the paper's sense for a positive RPM about :data:`MIPRO_AXIS`.
    """
    alpha = math.radians(blade_angle_deg)
    if not 0.0 < alpha < 0.5 * math.pi:
        raise ValueError("blade_angle_deg must be between 0 and 90")
    height = blade_top - floor_clearance
    t_v = blade_thickness / math.cos(alpha)              # vertical thickness of the plate
    p = dict(rh=hub_radius, rt=tip_radius, c=floor_clearance, shaft_top=shaft_top,
             tan_a=math.tan(alpha), cos_a=math.cos(alpha), t_v=t_v,
             beta=math.radians(root_half_angle_deg))
    p["a_full"] = (height - t_v) / (2.0 * p["tan_a"])    # half chord in plan (z)
    p["zr"] = hub_radius * math.sin(p["beta"])
    p["r_flare"] = hub_radius + (p["a_full"] - p["zr"])
    p["y_lead0"] = floor_clearance + t_v + p["a_full"] * p["tan_a"]
    p["y_top_root"] = p["y_lead0"] + p["zr"] * p["tan_a"]
    if not (0 < floor_clearance < blade_top < shaft_top and 0 < hub_radius < tip_radius):
        raise ValueError("need 0 < floor_clearance < blade_top < shaft_top, 0 < hub < tip")
    if p["a_full"] <= p["zr"] or p["r_flare"] >= tip_radius or height <= t_v:
        raise ValueError("blade too thin/short for this hub: lower the angle or thickness")
    if p["y_top_root"] + 0.01 >= shaft_top:
        raise ValueError("shaft_top must be at least 10 mm above the blade roots")
    # Search the integer parameters by counting (cheap), then build the best once.  Besides the
    # edge-length scale, the shaft rows and outer blade stations may move by one for a finer
    # match; the penalty keeps those nudges for when they help.
    best = None
    for h in np.geomspace(2e-4, 3e-2, 400):
        base = _impeller_params(h, p)
        for dm in (-1, 0, 1):
            for dn in (-1, 0, 1):
                params = base[:5] + (max(1, base[5] + dm), base[6], max(1, base[7] + dn), base[8])
                key = (abs(_impeller_count(*params) - triangles) + 2 * (abs(dm) + abs(dn)), h)
                if best is None or key < best[0]:
                    best = (key, params)
    builder = _impeller_builder(p, *best[1])
    if len(builder.faces) != _impeller_count(*best[1]):
        raise RuntimeError("internal error: impeller triangle count formula is out of date")
    return _to_trimesh(builder, "impeller")


def mipro_scene_meshes(bowl_triangles=428, impeller_triangles=868):
    """The Mi-Pro scene's meshes with the default dimensions.

    Parameters
    ----------
    bowl_triangles, impeller_triangles : int
        Requested triangle counts (the paper's 428 and 868).

    Returns
    -------
    tuple of (trimesh.Trimesh, trimesh.Trimesh)
        (bowl, impeller), metres, the impeller at angle 0.
    """
    return mipro_bowl(bowl_triangles), mipro_impeller(impeller_triangles)
