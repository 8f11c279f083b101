"""The cells of section 3.7: horizontal slabs of square cells, and vertical wedges.

Both grids map particle centres (..., 3) in the blade frame to a flat cell number, -1 for a
centre outside every cell, and give each cell's bounds for the cut-cell volumes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .cylindrical import polar_angle, radial_distance

__all__ = ["HorizontalGrid", "VerticalGrid"]

BOWL_RADIUS = 0.036   # m
BOWL_HEIGHT = 0.065   # m


def _n_cells(length, size):
    return max(1, int(math.ceil(length / size - 1e-9)))


@dataclass(frozen=True)
class HorizontalGrid:
    """Horizontal slabs of square x-z cells covering the bowl (Figs. 9 and 12).

    Paper: 12 slabs of 4.5 mm, 4.5 mm cells (3 and 6 mm were also tried).

    Parameters
    ----------
    cell_size : float
        Side of the square cells (m).
    slab_height : float
        Height of each slab (m), from the floor at y = 0.
    n_slabs : int
        Number of slabs.
    radius : float
        The cells cover ``|x|, |z| <= radius`` (m), centred on the axis.
    """
    cell_size: float = 4.5e-3
    slab_height: float = 4.5e-3
    n_slabs: int = 12
    radius: float = BOWL_RADIUS

    @property
    def n_xz(self):
        """Cells along x and along z."""
        return _n_cells(2.0 * self.radius, self.cell_size)

    @property
    def shape(self):
        """(slabs, x cells, z cells)."""
        return (self.n_slabs, self.n_xz, self.n_xz)

    @property
    def x_edges(self):
        """Cell edges along x (and z), m, centred on the axis."""
        return (np.arange(self.n_xz + 1) - self.n_xz / 2.0) * self.cell_size

    z_edges = x_edges

    @property
    def y_edges(self):
        """Slab edges (m) from the floor."""
        return np.arange(self.n_slabs + 1) * self.slab_height

    @staticmethod
    def _centres(edges):
        return 0.5 * (edges[1:] + edges[:-1])

    @property
    def x_centres(self):
        """Cell centres along x (and z), m."""
        return self._centres(self.x_edges)

    z_centres = x_centres

    @property
    def y_centres(self):
        """Slab centres (m)."""
        return self._centres(self.y_edges)

    def flat_index(self, positions):
        """The cell number of each centre.

        Parameters
        ----------
        positions : (..., 3) array_like
            Particle centres in the blade frame (m).

        Returns
        -------
        numpy.ndarray
            (...,) int64 flat cell numbers into :attr:`shape`, -1 outside the grid.
        """
        p = np.asarray(positions)
        n = self.n_xz
        ix = np.floor(p[..., 0] / self.cell_size + n / 2.0).astype(np.int64)
        iz = np.floor(p[..., 2] / self.cell_size + n / 2.0).astype(np.int64)
        iy = np.floor(p[..., 1] / self.slab_height).astype(np.int64)
        ok = (ix >= 0) & (ix < n) & (iz >= 0) & (iz < n) & (iy >= 0) & (iy < self.n_slabs)
        return np.where(ok, (iy * n + ix) * n + iz, -1)

    def cell_bounds(self):
        """Lower and upper corners of every cell.

        Returns
        -------
        lo, hi : numpy.ndarray
            (S, X, Z, 3) corners (m).
        """
        y, x, z = np.meshgrid(self.y_edges[:-1], self.x_edges[:-1], self.z_edges[:-1], indexing="ij")
        lo = np.stack([x, y, z], axis=-1)
        return lo, lo + np.array([self.cell_size, self.slab_height, self.cell_size])


@dataclass(frozen=True)
class VerticalGrid:
    """Wedge sections, each a grid of (radius, height) cells (Figs. 10 and 13).

    The paper cuts the bowl into 36 wedges of 10 degrees and, by the impeller's three-fold
    symmetry, shows one third of them.  Here the blade-frame angle is folded modulo ``fold_deg``,
    so each of the ``fold_deg / wedge_deg`` wedges pools its symmetric copies; ``fold_deg=360``
    keeps all of them apart.  Wedge k holds centres between ``k*wedge_deg`` and
    ``(k+1)*wedge_deg`` degrees *behind* the blade (against the rotation, as the paper's "0-10
    degrees behind one of the impeller's blades").

    Parameters
    ----------
    wedge_deg : float
        Angle of each wedge (degrees).
    fold_deg : float
        The angle folded over (degrees; one blade pitch, 360 / blades).
    radial_size, height_size : float
        Radial and vertical size of the cells (m).
    radius, height : float
        The bowl's radius and height the cells cover (m).
    blade_angle : float
        Blade-frame polar angle (rad) of the blade the wedges are measured from.
    sense : float
        The impeller's :attr:`~openmmdem.analysis.ImpellerMotion.sense`: which side is "behind".
    """
    wedge_deg: float = 10.0
    fold_deg: float = 120.0
    radial_size: float = 4.5e-3
    height_size: float = 4.5e-3
    radius: float = BOWL_RADIUS
    height: float = BOWL_HEIGHT
    blade_angle: float = 0.0
    sense: float = 1.0   # the impeller's ImpellerMotion.sense: which side is "behind" the blade

    @property
    def n_wedges(self):
        """Wedges in one fold, ``fold_deg / wedge_deg`` (a ValueError unless whole)."""
        n = self.fold_deg / self.wedge_deg
        if abs(n - round(n)) > 1e-9:
            raise ValueError("fold_deg must be a whole number of wedges")
        return int(round(n))

    @property
    def n_copies(self):
        """How many physical wedges each folded wedge pools (3 for a 120-degree fold)."""
        return int(round(360.0 / self.fold_deg))

    @property
    def shape(self):
        """(wedges, radial cells, height cells)."""
        return (self.n_wedges, _n_cells(self.radius, self.radial_size),
                _n_cells(self.height, self.height_size))

    @property
    def r_edges(self):
        """Radial cell edges (m) from the axis."""
        return np.arange(self.shape[1] + 1) * self.radial_size

    @property
    def y_edges(self):
        """Cell edges in height (m) from the floor."""
        return np.arange(self.shape[2] + 1) * self.height_size

    @property
    def wedge_edges_deg(self):
        """Degrees behind the blade bounding each wedge."""
        return np.arange(self.n_wedges + 1) * self.wedge_deg

    @property
    def r_centres(self):
        """Radial cell centres (m)."""
        e = self.r_edges
        return 0.5 * (e[1:] + e[:-1])

    @property
    def y_centres(self):
        """Cell centres in height (m)."""
        e = self.y_edges
        return 0.5 * (e[1:] + e[:-1])

    def angle_behind(self, positions):
        """The angle of each centre behind the blade, folded into [0, fold).

        Parameters
        ----------
        positions : (..., 3) array_like
            Particle centres in the blade frame (m).

        Returns
        -------
        numpy.ndarray
            (...,) angles (rad).
        """
        fold = math.radians(self.fold_deg)
        return np.mod(self.sense * (self.blade_angle - polar_angle(positions)), fold)

    def flat_index(self, positions):
        """The cell number of each centre.

        Parameters
        ----------
        positions : (..., 3) array_like
            Particle centres in the blade frame (m).

        Returns
        -------
        numpy.ndarray
            (...,) int64 flat cell numbers into :attr:`shape`, -1 outside the grid.
        """
        w, nr, ny = self.shape
        iw = np.floor(self.angle_behind(positions) / math.radians(self.wedge_deg)).astype(np.int64)
        iw = np.minimum(iw, w - 1)  # guards the fold's rounding at exactly 120 degrees
        ir = np.floor(radial_distance(positions) / self.radial_size).astype(np.int64)
        iy = np.floor(np.asarray(positions)[..., 1] / self.height_size).astype(np.int64)
        ok = (ir < nr) & (iy >= 0) & (iy < ny)
        return np.where(ok, (iw * nr + ir) * ny + iy, -1)
