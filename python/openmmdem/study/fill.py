"""The initial fill of section 3.5: a block of particles above the impeller blades, with a
rectangular hole for the shaft.

The block is a stack of close-packed (triangular) layers in alternating A/B registry, each
particle displaced by a small random jitter.  The lattice spacing ``a`` is ``gap`` times the
diameter and a jitter vector is never longer than ``(a - 2 r) / 2``, so no two particles can
overlap; a k-d tree check confirms it anyway.  Lengths are metres, y is vertical, the bowl's
axis is the y axis.

Footprint.  The paper's bowl must hold 18,000 spheres of 1 mm as a block above 18 mm blades.
A square prism inscribed in our lidded 36 mm x 65 mm bowl cannot (it would need ~47 mm of a
~46 mm space even close-packed), so by default the block's horizontal section is the bowl's
circle less a clearance ("circle"); ``footprint="square"`` gives the literal square prism for
smaller fills.  Either way the shaft's hole is a square of side ``2 (hub_radius + clearance)``.
"""
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["FillError", "FillRegion", "fill_block", "fill_capacity"]


class FillError(ValueError):
    """The requested particles do not fit the block the bowl leaves above the blades."""


@dataclass(frozen=True)
class FillRegion:
    """Where the initial block of particles may be (lengths in m).

    Parameters
    ----------
    bowl_radius : float
        The block stays inside this radius (m).
    bowl_height : float
        And below this height (m).
    floor : float
        And above this height: the blades' top edge (m).
    hub_radius : float
        And outside the shaft of this radius (m).
    """
    bowl_radius: float = 0.036
    bowl_height: float = 0.065
    floor: float = 0.018
    hub_radius: float = 0.005


def _layer(a, half_width, offset):
    """Triangular lattice points (x, z) of spacing ``a`` covering the square |x|, |z| <= half_width;
    ``offset`` 0 or 1 shifts to the B registry (the hollows of the A layer)."""
    dz = a * math.sqrt(3.0) / 2.0
    shift = np.array([0.5 * a, dz / 3.0]) * offset
    nz = int(math.ceil(half_width / dz)) + 2
    nx = int(math.ceil(half_width / a)) + 2
    rows = []
    for j in range(-nz, nz + 1):
        x = a * (np.arange(-nx, nx + 1) + 0.5 * (j % 2)) + shift[0]
        rows.append(np.column_stack([x, np.full(x.size, j * dz + shift[1])]))
    return np.vstack(rows)


def fill_block(n, radius, region=FillRegion(), gap=1.05, jitter=0.5, clearance=None,
               footprint="circle", seed=0):
    """Positions of ``n`` spheres stacked as a block above the blades.

    The lowest layers fill first, and each layer from the centre outwards, so the block is as low
    and as compact as the lattice allows.

    Parameters
    ----------
    n : int
        Number of spheres.
    radius : float
        Their radius (m).
    region : FillRegion, optional
        Where the block may be.
    gap : float, optional
        Lattice spacing as a multiple of the diameter (> 1; 1.05 leaves 5 % between spheres).
    jitter : float, optional
        Random displacement as a fraction (0..1) of the free space ``(a - 2r) / 2``.
    clearance : float, optional
        Space (m) kept free from the bowl wall, lid, blades and shaft (default r / 2).
    footprint : {"circle", "square"}, optional
        The bowl's section, or the inscribed square prism.
    seed : int, optional
        Seed of the jitter (numpy's default_rng).

    Returns
    -------
    numpy.ndarray
        (n, 3) centres (m).

    Raises
    ------
    FillError
        If ``n`` does not fit.
    """
    n = int(n)
    if n < 1:
        raise FillError(f"the number of particles must be at least 1, got {n}")
    if not (radius > 0 and math.isfinite(radius)):
        raise FillError(f"particle radius must be positive (m), got {radius}")
    if not gap > 1.0:
        raise FillError(f"gap must be > 1 (lattice spacing / diameter), got {gap}")
    if not 0.0 <= jitter <= 1.0:
        raise FillError(f"jitter must be between 0 and 1, got {jitter}")
    if footprint not in ("circle", "square"):
        raise FillError(f"footprint must be 'circle' or 'square', got {footprint!r}")
    sites, a, y0, y_top = _sites(radius, region, gap, clearance, footprint, n)
    if len(sites) < n:
        raise FillError(
            f"{n} particles of radius {radius * 1e3:g} mm do not fit the block above the blades "
            f"(at most {len(sites)} in a {footprint} block from y = {y0 * 1e3:.1f} to "
            f"{y_top * 1e3:.1f} mm with spacing {a * 1e3:.2f} mm): use fewer particles")
    pos = sites[:n].copy()
    rng = np.random.default_rng(seed)
    # Jitter: a random direction times a length up to the free space, so |d| <= (a - 2r)/2 and
    # any two centres stay at least a - 2 |d|max = 2r apart.  Shrunk a hair against round-off.
    free = 0.5 * (a - 2.0 * radius) * jitter * (1.0 - 1e-9)
    d = rng.normal(size=(n, 3))
    d *= (free * rng.random(n) ** (1.0 / 3.0) / np.maximum(np.linalg.norm(d, axis=1), 1e-300))[:, None]
    pos += d
    if n > 1:
        dist, _ = cKDTree(pos).query(pos, k=2)
        if dist[:, 1].min() < 2.0 * radius:
            raise FillError("internal error: the jittered block has overlapping particles")
    return pos


def _sites(radius, region, gap, clearance, footprint, n=None):
    """Lattice sites (S, 3) m of the block, lowest layer first, each layer from the centre out;
    also the spacing a and the lowest and highest centre heights (m).  With ``n``, only the
    first ``n`` or more sites are made: the layers stop there, and each layer is cut to the
    disc that holds ``n`` (the first ``n`` sites are the same; a bowl of metres filled with
    millimetre spheres would not fit in memory otherwise)."""
    clearance = 0.5 * radius if clearance is None else float(clearance)
    a = 2.0 * radius * gap
    r_out = region.bowl_radius - radius - clearance          # farthest a centre may be from the axis
    hole = region.hub_radius + radius + clearance             # half side of the shaft's square hole
    y0 = region.floor + radius + clearance
    y_top = region.bowl_height - radius - clearance
    if r_out <= hole or y_top < y0:
        raise FillError("the bowl leaves no room above the blades for particles of radius "
                        f"{radius:g} m")
    half = r_out / math.sqrt(2.0) if footprint == "square" else r_out
    r_cut = r_out
    if n is not None:   # a disc of this radius holds more than n sites of the layer's lattice
        r_cut = min(r_out, a * math.sqrt(2.0 * n / (math.sqrt(3.0) * math.pi)) + hole + 3.0 * a)
        half = min(half, r_cut)
    dy = a * math.sqrt(2.0 / 3.0)
    layers = []
    held = 0
    for k in range(int(math.floor((y_top - y0) / dy)) + 1):
        if n is not None and held >= n:
            break
        xz = _layer(a, half, k % 2)
        inside = (np.hypot(xz[:, 0], xz[:, 1]) <= min(r_out, r_cut)) if footprint == "circle" else \
            np.all(np.abs(xz) <= half, axis=1)
        inside &= np.max(np.abs(xz), axis=1) > hole          # the rectangular hole for the shaft
        xz = xz[inside]
        xz = xz[np.argsort(np.hypot(xz[:, 0], xz[:, 1]), kind="stable")]
        layers.append(np.column_stack([xz[:, 0], np.full(len(xz), y0 + k * dy), xz[:, 1]]))
        held += len(xz)
    sites = np.vstack(layers) if layers else np.zeros((0, 3))
    return sites, a, y0, y_top


def fill_capacity(radius, region=FillRegion(), gap=1.05, clearance=None, footprint="circle",
                  limit=10_000_000):
    """How many spheres the block of a region holds.

    Parameters
    ----------
    radius : float
        Sphere radius (m).
    region, gap, clearance, footprint
        As in :func:`fill_block`.
    limit : int, optional
        Refuse to count beyond about this many sites (memory).

    Returns
    -------
    int
        The number of lattice sites.

    Raises
    ------
    FillError
        Above ``limit``.
    """
    a = 2.0 * radius * gap
    estimate = (math.pi * region.bowl_radius ** 2 / (a * a * math.sqrt(3.0) / 2.0)
                * max(region.bowl_height - region.floor, 0.0) / (a * math.sqrt(2.0 / 3.0)))
    if estimate > limit:
        raise FillError(f"the block would hold about {estimate:.3g} particles of radius {radius:g} m, "
                        f"more than {limit:.3g}: fill less (or check the units)")
    return len(_sites(radius, region, gap, clearance, footprint)[0])
