"""Free volume of cells cut by the bowl wall or the impeller (the V_c of Eq. 18).

A particle centre can only be inside the bowl (r <= R(y), 0 <= y <= H, with R(y) the bowl
wall's own radius against height, :func:`openmmdem.geometry.granulator.wall_profile`: analytic,
a cylinder for the Mi-Pro) and outside the impeller (its triangle mesh, at the blade-frame reference angle, so the impeller
stands still for the whole average).  Cells wholly inside the bowl and clear of the
impeller's bounding box keep their full volume; cells wholly outside get 0; every other
cell is measured by stratified (jittered) sampling: n_sub^3 sub-cells of edge h = L/n_sub,
one uniform random point in each, tested with the analytic wall and, for the impeller,
an exact point-in-solid test on each watertight body (trimesh splits the mesh into bodies,
so overlapping bodies do not cancel): the parity of a vertical ray's crossings, with the
triangles binned in x-z (:class:`VerticalRayTester`; it agrees with ``trimesh``'s
``contains`` but is ~20x faster on the ~1e6 samples of the Mi-Pro impeller's cut cells,
where trimesh's per-ray rtree queries take tens of seconds).

Sampling error (stated and tested): the estimate is unbiased, and only sub-cells that a
boundary passes through contribute variance, each at most h^6/4.  A smooth surface of area
S inside a cell crosses at most sqrt(3) S / h^2 sub-cells, so one standard deviation of the
free volume is at most 0.5 h^2 (sqrt(3) S)^0.5.  With S at most sqrt(2) L^2 (the largest
plane section of a cube) this is

    sigma_V <= 0.78 / n_sub^2 * V_cell     (1.2 % of the cell at n_sub = 8, 0.3 % at 16)

per cutting surface; a cell cut by k faces of the impeller is within sqrt(k) times that.

The wedge cells of the vertical sections are annular sectors, so the bowl cuts them exactly: their
free volume (bowl only) is the integral over height of the annulus inside R(y), piecewise
quadratic in y and integrated exactly; only cells the impeller may touch are sampled.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from .grids import BOWL_HEIGHT, BOWL_RADIUS

__all__ = ["ExcludedRegion", "CutCellVolumes", "box_free_volumes", "wedge_free_volumes",
           "SIGMA_COEFFICIENT"]

SIGMA_COEFFICIENT = 0.78  # sigma_V <= SIGMA_COEFFICIENT / n_sub**2 * V_cell per cut surface


class ExcludedRegion:
    """Where no particle centre can be: outside the bowl's wall, or inside the impeller.

    Parameters
    ----------
    bowl_radius : float
        The bowl's radius (m): the wall when ``wall`` is None (a cylinder).
    bowl_height : float
        The cavity's height above the floor at y = 0 (m).
    impeller_vertices : (V, 3) array_like or None
        The impeller's vertices (m), already placed at the blade-frame reference angle; None
        for no impeller.
    impeller_triangles : (T, 3) array_like or None
        Its triangles (vertex indices).
    wall : WallProfile or None
        The wall's radius against height (:func:`openmmdem.geometry.granulator.wall_profile`);
        None, or a profile that is a cylinder, for the cylinder of ``bowl_radius``.
    """

    def __init__(self, bowl_radius=BOWL_RADIUS, bowl_height=BOWL_HEIGHT,
                 impeller_vertices=None, impeller_triangles=None, wall=None):
        self.bowl_radius = float(bowl_radius)
        self.bowl_height = float(bowl_height)
        # A cylinder keeps the analytic radius itself (the same numbers as before profiles).
        self.wall = None if wall is None or wall.cylinder else wall
        self.bodies = []
        self.lo = self.hi = None
        if impeller_vertices is not None and len(impeller_triangles):
            import trimesh
            mesh = trimesh.Trimesh(np.asarray(impeller_vertices, float),
                                   np.asarray(impeller_triangles, np.int64), process=True)
            for body in mesh.split(only_watertight=False):
                if not body.is_watertight:
                    warnings.warn("an impeller body is not watertight: its inside is taken by "
                                  "winding number (slow but robust)")
                self.bodies.append(body)
            self._testers = {id(b): VerticalRayTester(b.triangles) for b in self.bodies}
            self.lo, self.hi = mesh.bounds
            self.r_max = float(np.max(np.hypot(mesh.vertices[:, 0], mesh.vertices[:, 2])))

    def wall_radius(self, y):
        """The wall's radius at heights ``y``.

        Parameters
        ----------
        y : array_like
            Heights above the floor (m).

        Returns
        -------
        numpy.ndarray or float
            Radius (m): ``bowl_radius`` for a cylinder, else the profile's.
        """
        return self.bowl_radius if self.wall is None else self.wall.radius_at(y)

    def wall_range(self, y0, y1):
        """The smallest and largest wall radius over height intervals.

        Parameters
        ----------
        y0, y1 : array_like
            Lower and upper ends (m) of the intervals (clipped to the cavity).

        Returns
        -------
        (numpy.ndarray, numpy.ndarray)
            Smallest and largest radius (m) over each interval.
        """
        y0 = np.clip(y0, 0.0, self.bowl_height)
        y1 = np.clip(y1, 0.0, self.bowl_height)
        if self.wall is None:
            r = np.full(np.shape(y0), self.bowl_radius)
            return r, r
        return self.wall.range(y0, y1)

    def in_impeller(self, points):
        """Which points lie inside the impeller.

        Parameters
        ----------
        points : (P, 3) array_like
            Points (m).

        Returns
        -------
        numpy.ndarray
            (P,) bool: inside any impeller body.
        """
        p = np.asarray(points, float).reshape(-1, 3)
        out = np.zeros(len(p), bool)
        for body in self.bodies:
            lo, hi = body.bounds
            near = np.flatnonzero(np.all((p >= lo) & (p <= hi), axis=1))
            if len(near) == 0:
                continue
            if body.is_watertight:
                out[near] |= self._testers[id(body)](p[near])
            else:
                out[near] |= _winding_number(p[near], body.triangles) > 0.5
        return out

    def excluded(self, points):
        """Which points no particle centre can reach.

        Parameters
        ----------
        points : (P, 3) array_like
            Points (m).

        Returns
        -------
        numpy.ndarray
            (P,) bool: outside the bowl or inside the impeller.
        """
        p = np.asarray(points, float).reshape(-1, 3)
        out = ((np.hypot(p[:, 0], p[:, 2]) > self.wall_radius(p[:, 1])) | (p[:, 1] < 0.0)
               | (p[:, 1] > self.bowl_height))
        if self.bodies:
            inner = ~out
            out[inner] = self.in_impeller(p[inner])
        return out

    def may_touch_impeller(self, lo, hi):
        """Which boxes overlap the impeller's bounding box.

        Parameters
        ----------
        lo, hi : (C, 3) array_like
            Lower and upper corners of the boxes (m).

        Returns
        -------
        numpy.ndarray
            (C,) bool (all False without an impeller).
        """
        if self.lo is None:
            return np.zeros(len(lo), bool)
        return np.all((hi >= self.lo) & (lo <= self.hi), axis=1)


class VerticalRayTester:
    """Inside test for one closed triangle surface by the parity of a vertical ray's crossings.

    A point is inside when a ray from it towards +y crosses the surface an odd number of times.
    Triangles are binned by their x-z bounding boxes so that each point meets only the few
    triangles above or below it.  A ray through an edge or vertex exactly is ambiguous; jittered
    sample points meet that with probability zero.  Call it on points (P, 3) in m; it returns (P,)
    bool, True inside.

    Parameters
    ----------
    tri : (T, 3, 3) array_like
        The surface's triangles (corner coordinates in m).
    bin_size : float, optional
        Side of the x-z bins (m); default 1/64 of the surface's larger horizontal extent.
    max_pairs : int, optional
        Most (point, triangle) pairs tested at once (bounds the memory, ~100 bytes a pair).
    """

    def __init__(self, tri, bin_size=None, max_pairs=4_000_000):
        tri = np.asarray(tri, float)
        xz = tri[:, :, [0, 2]]
        e1, e2 = xz[:, 1] - xz[:, 0], xz[:, 2] - xz[:, 0]
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        keep = np.abs(det) > 1e-30  # faces seen edge-on by a vertical ray never count
        self.xz0, self.e1, self.e2, self.det = xz[keep, 0], e1[keep], e2[keep], det[keep]
        self.y = tri[keep][:, :, 1]
        lo, hi = xz[keep].min(axis=1), xz[keep].max(axis=1)
        self.lo = lo.min(axis=0) if len(lo) else np.zeros(2)
        span = (hi.max(axis=0) - self.lo) if len(lo) else np.ones(2)
        self.bin = float(bin_size or max(span.max() / 64.0, 1e-9))
        self.n = np.maximum(np.ceil(span / self.bin).astype(int), 1)
        i0 = np.clip(((lo - self.lo) // self.bin).astype(int), 0, self.n - 1)
        i1 = np.clip(((hi - self.lo) // self.bin).astype(int), 0, self.n - 1)
        # Every (bin, triangle) pair of each triangle's bounding box, sorted by bin (CSR).
        nx, nz = i1[:, 0] - i0[:, 0] + 1, i1[:, 1] - i0[:, 1] + 1
        t = np.repeat(np.arange(len(lo)), nx * nz)
        k = np.arange(len(t)) - np.repeat(np.cumsum(nx * nz) - nx * nz, nx * nz)
        bx, bz = i0[t, 0] + k // nz[t], i0[t, 1] + k % nz[t]
        b = bx * self.n[1] + bz
        order = np.argsort(b, kind="stable")
        self.tri_of = t[order]
        self.start = np.searchsorted(b[order], np.arange(self.n[0] * self.n[1] + 1))
        self.max_pairs = int(max_pairs)

    def __call__(self, points):
        p = np.asarray(points, float).reshape(-1, 3)
        out = np.zeros(len(p), bool)
        if len(self.det) == 0:
            return out
        q = p[:, [0, 2]] - self.lo
        ij = np.floor(q / self.bin).astype(int)
        ok = np.all((ij >= 0) & (ij < self.n), axis=1)
        idx = np.flatnonzero(ok)
        b = ij[idx, 0] * self.n[1] + ij[idx, 1]
        cnt = self.start[b + 1] - self.start[b]
        step = max(1, int(self.max_pairs / max(cnt.mean() if len(cnt) else 1, 1)))
        for s in range(0, len(idx), step):
            pi, bi, ci = idx[s:s + step], b[s:s + step], cnt[s:s + step]
            pt = np.repeat(pi, ci)
            k = np.arange(len(pt)) - np.repeat(np.cumsum(ci) - ci, ci)
            t = self.tri_of[np.repeat(self.start[bi], ci) + k]
            d = p[pt][:, [0, 2]] - self.xz0[t]
            u = (d[:, 0] * self.e2[t, 1] - d[:, 1] * self.e2[t, 0]) / self.det[t]
            v = (self.e1[t, 0] * d[:, 1] - self.e1[t, 1] * d[:, 0]) / self.det[t]
            hit = (u >= 0) & (v >= 0) & (u + v <= 1)
            yt = self.y[t, 0] + u * (self.y[t, 1] - self.y[t, 0]) + v * (self.y[t, 2] - self.y[t, 0])
            hit &= yt > p[pt, 1]
            out[pi] = np.bincount(np.searchsorted(pi, pt[hit]), minlength=len(pi)) % 2 == 1
        return out


def _winding_number(points, tri):
    """Generalised winding number of closed-ish triangle soup ``tri`` (T, 3, 3) at points."""
    out = np.empty(len(points))
    step = max(1, 2_000_000 // max(len(tri), 1))
    for s in range(0, len(points), step):
        a, b, c = (tri[None, :, k, :] - points[s:s + step, None, :] for k in range(3))
        la, lb, lc = (np.linalg.norm(v, axis=-1) for v in (a, b, c))
        det = np.einsum("ptk,ptk->pt", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("ptk,ptk->pt", a, b) * lc
               + np.einsum("ptk,ptk->pt", b, c) * la + np.einsum("ptk,ptk->pt", c, a) * lb)
        out[s:s + step] = np.abs(np.arctan2(det, den).sum(axis=1)) / (2.0 * math.pi)
    return out


def _annulus_fraction(region, r0, r1, y0, y1):
    """Fraction of each annular cell r0..r1 x y0..y1 (m, arrays) inside the wall r <= R(y) and
    0 <= y <= H, exactly: split at the profile's heights and where R(y) crosses r0 or r1, the
    area min(max(R, r0), r1)^2 - r0^2 is a quadratic in y on every piece (Simpson's rule is exact)."""
    h, rw = np.asarray(region.wall.heights), np.asarray(region.wall.radii)
    out = np.zeros(len(r0))
    for i in range(len(r0)):
        a, b = max(y0[i], 0.0), min(y1[i], region.bowl_height)
        if b <= a:
            continue
        cuts = [a, b, *h[(h > a) & (h < b)]]
        for c in (r0[i], r1[i]):   # where the linear pieces of R(y) cross c
            d0, d1 = rw[:-1] - c, rw[1:] - c
            k = np.flatnonzero(d0 * d1 < 0.0)
            y = h[k] + d0[k] / (d0[k] - d1[k]) * (h[k + 1] - h[k])
            cuts.extend(y[(y > a) & (y < b)])
        ys = np.unique(cuts)
        mids = 0.5 * (ys[1:] + ys[:-1])

        def area(y):
            return np.clip(region.wall.radius_at(y), r0[i], r1[i]) ** 2 - r0[i] ** 2

        out[i] = np.sum((ys[1:] - ys[:-1]) * (area(ys[:-1]) + 4.0 * area(mids) + area(ys[1:])) / 6.0)
    return out / ((r1 ** 2 - r0 ** 2) * (y1 - y0))


@dataclass
class CutCellVolumes:
    """The free volumes of a grid's cells (all arrays of the grid's shape).

    Parameters
    ----------
    volume : numpy.ndarray
        Geometric volume of each cell (m^3).
    free : numpy.ndarray
        Volume open to particle centres (m^3): inside the bowl's wall, outside the impeller.
    sigma : numpy.ndarray
        The stated one-sigma sampling bound of ``free`` (m^3; 0 where exact, not sampled).
    sampled : numpy.ndarray
        bool: the cells measured by sampling.
    """
    volume: np.ndarray
    free: np.ndarray
    sigma: np.ndarray
    sampled: np.ndarray

    @property
    def free_fraction(self):
        """Free volume over cell volume (dimensionless, NaN for an empty cell)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.free / self.volume


def _unit_strata(n_sub, rng, n_cells):
    """(n_cells, n_sub^3, 3) jittered points in the unit cube."""
    g = (np.stack(np.meshgrid(*(np.arange(n_sub),) * 3, indexing="ij"), -1).reshape(-1, 3))
    return (g[None] + rng.random((n_cells, len(g), 3))) / n_sub


def _sample(region, todo, make_points, n_sub, rng, chunk):
    """Free fraction of each cell in ``todo`` (indices), points from make_points(idx, unit)."""
    frac = np.empty(len(todo))
    for s in range(0, len(todo), chunk):
        idx = todo[s:s + chunk]
        pts = make_points(idx, _unit_strata(n_sub, rng, len(idx)))
        ex = region.excluded(pts.reshape(-1, 3)).reshape(len(idx), -1)
        frac[s:s + chunk] = 1.0 - ex.mean(axis=1)
    return frac


def box_free_volumes(lo, hi, region, n_sub=8, seed=0, chunk=128):
    """Free volumes of axis-aligned boxes (the horizontal sections' cells).

    Boxes wholly inside the wall over their heights and clear of the impeller's bounding box keep
    their volume, boxes wholly outside get 0, and the rest are sampled (the module's text).

    Parameters
    ----------
    lo, hi : (..., 3) array_like
        Lower and upper corners of the boxes (m).
    region : ExcludedRegion
        The bowl's wall and the impeller.
    n_sub : int, optional
        Sub-cells per edge of a sampled box (``n_sub**3`` sample points).
    seed : int, optional
        Seed of the jitter (the volumes are reproducible).
    chunk : int, optional
        Boxes sampled at once (memory).

    Returns
    -------
    CutCellVolumes
        Of the boxes' shape (``lo.shape[:-1]``), volumes in m^3.
    """
    shape = np.shape(lo)[:-1]
    lo = np.asarray(lo, float).reshape(-1, 3)
    hi = np.asarray(hi, float).reshape(-1, 3)
    vol = np.prod(hi - lo, axis=1)
    # Nearest and farthest horizontal distance of each box from the axis.
    nx = np.clip(0.0, lo[:, 0], hi[:, 0])
    nz = np.clip(0.0, lo[:, 2], hi[:, 2])
    r_near = np.hypot(nx, nz)
    r_far = np.hypot(np.maximum(abs(lo[:, 0]), abs(hi[:, 0])), np.maximum(abs(lo[:, 2]), abs(hi[:, 2])))
    y_in = (lo[:, 1] >= 0.0) & (hi[:, 1] <= region.bowl_height)
    y_out = (hi[:, 1] <= 0.0) | (lo[:, 1] >= region.bowl_height)
    r_min, r_max = region.wall_range(lo[:, 1], hi[:, 1])   # the wall over each box's heights
    inside = (r_far <= r_min) & y_in & ~region.may_touch_impeller(lo, hi)
    outside = (r_near >= r_max) | y_out
    free = np.where(inside, vol, 0.0)
    todo = np.flatnonzero(~inside & ~outside)
    rng = np.random.default_rng(seed)
    frac = _sample(region, todo, lambda i, u: lo[i, None] + u * (hi[i] - lo[i])[:, None],
                   n_sub, rng, chunk)
    free[todo] = frac * vol[todo]
    sampled = np.zeros(len(vol), bool)
    sampled[todo] = True
    sigma = np.where(sampled, SIGMA_COEFFICIENT / n_sub ** 2 * vol, 0.0)
    return CutCellVolumes(vol.reshape(shape), free.reshape(shape), sigma.reshape(shape),
                          sampled.reshape(shape))


def wedge_free_volumes(grid, region, n_sub=8, seed=0, chunk=128):
    """Free volumes of a VerticalGrid's folded cells, each summed over its symmetric copies.

    The bowl's wall cuts these annular cells exactly (an integral over height); only cells the
    impeller may touch are sampled.

    Parameters
    ----------
    grid : VerticalGrid
        The wedge sections (their ``n_copies`` symmetric copies are pooled).
    region : ExcludedRegion
        The bowl's wall and the impeller (at the blade-frame reference angle).
    n_sub : int, optional
        Sub-cells per edge of a sampled cell (``n_sub**3`` points in each copy).
    seed : int, optional
        Seed of the jitter.
    chunk : int, optional
        Cells sampled at once (memory).

    Returns
    -------
    CutCellVolumes
        Of ``grid.shape``, volumes in m^3.
    """
    w, nr, ny = grid.shape
    dpsi, fold = math.radians(grid.wedge_deg), math.radians(grid.fold_deg)
    iw, ir, iy = (a.ravel() for a in np.meshgrid(np.arange(w), np.arange(nr), np.arange(ny), indexing="ij"))
    r0, r1 = grid.r_edges[ir], grid.r_edges[ir + 1]
    y0, y1 = grid.y_edges[iy], grid.y_edges[iy + 1]
    one = 0.5 * dpsi * (r1 ** 2 - r0 ** 2) * (y1 - y0)
    vol = one * grid.n_copies
    y_lo, y_hi = np.maximum(y0, 0.0), np.minimum(y1, region.bowl_height)
    clip = np.clip((y_hi - y_lo) / (y1 - y0), 0.0, 1.0) * np.clip(
        (np.minimum(r1, region.bowl_radius) ** 2 - np.minimum(r0, region.bowl_radius) ** 2)
        / (r1 ** 2 - r0 ** 2), 0.0, 1.0)
    if region.wall is not None:   # a wall that is not a cylinder: the integral over height
        clip = _annulus_fraction(region, r0, r1, y0, y1)
    exact = clip * vol  # the bowl cuts wedge cells along their own edges: analytic
    touch = np.zeros(len(vol), bool)
    if region.lo is not None:
        touch = (r0 < region.r_max) & (y0 < region.hi[1]) & (y1 > region.lo[1]) & (exact > 0)
    free = exact.copy()
    todo = np.flatnonzero(touch)
    rng = np.random.default_rng(seed)

    def points(i, u):
        out = []
        for c in range(grid.n_copies):
            psi = (iw[i, None] + u[..., 0]) * dpsi + c * fold
            theta = grid.blade_angle - psi
            r = np.sqrt(r0[i, None] ** 2 + u[..., 1] * (r1[i, None] ** 2 - r0[i, None] ** 2))
            y = y0[i, None] + u[..., 2] * (y1 - y0)[i, None]
            out.append(np.stack([r * np.cos(theta), y, r * np.sin(theta)], -1))
        return np.concatenate(out, axis=1)

    frac = _sample(region, todo, points, n_sub, rng, chunk) if len(todo) else np.empty(0)
    free[todo] = frac * vol[todo]
    sampled = np.zeros(len(vol), bool)
    sampled[todo] = True
    # The copies share their jitter, so their errors may add: bound on the sum of copies.
    sigma = np.where(sampled, SIGMA_COEFFICIENT / n_sub ** 2 * vol, 0.0)
    return CutCellVolumes(vol.reshape(w, nr, ny), free.reshape(w, nr, ny), sigma.reshape(w, nr, ny),
                          sampled.reshape(w, nr, ny))
