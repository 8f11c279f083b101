"""Tangential velocity against radial distance at chosen heights (Fig. 11, Eq. 17).

The velocity is the absolute one (not blade-relative), so no frame turning is needed: Eq. 17
is unchanged when position and velocity are turned together about the axis.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cylindrical import radial_distance, tangential_component
from .grids import BOWL_RADIUS

__all__ = ["TangentialProfile", "ProfileAccumulator", "PAPER_HEIGHTS", "profile_heights"]

PAPER_HEIGHTS = (0.006, 0.018, 0.030, 0.042, 0.054)  # m, the heights of Fig. 11
PAPER_BLADE_TOP = 0.018   # m, the Mi-Pro blades' top: the paper's heights are 1/3, 1, 5/3, 7/3, 3 of it


def profile_heights(blade_top, cavity_height):
    """The heights of the tangential-velocity profiles for a granulator (Fig. 11's, scaled).

    The paper's heights on the Mi-Pro, 6, 18, 30, 42 and 54 mm, are 1/3, 1, 5/3, 7/3 and 3 times
    its 18 mm blade top: one band half-way up the blades, one at their top and three above,
    evenly spaced.  Another granulator gets the same fractions of its own blade top, rounded to
    0.1 mm (so the Mi-Pro's are the paper's exactly), leaving out those at or above the cavity's top.

    Parameters
    ----------
    blade_top : float
        Height of the blades' highest point above the floor (m).
    cavity_height : float
        Height of the cavity, floor to lid or rim (m).

    Returns
    -------
    tuple of float
        Band centres (m), increasing.
    """
    heights = (round((2 * k + 1) * float(blade_top) / 3.0, 4) for k in range(len(PAPER_HEIGHTS)))
    return tuple(h for h in heights if 0.0 < h < cavity_height)


@dataclass
class TangentialProfile:
    """Mean tangential velocity against radius at chosen heights (Fig. 11).

    Parameters
    ----------
    heights : (H,) numpy.ndarray
        Band centres (m); each band is ``[h - band/2, h + band/2)``.
    band : float
        Band height (m).
    r_edges : (R+1,) numpy.ndarray
        Radial bin edges (m).
    r_centres : (R,) numpy.ndarray
        Radial bin centres (m).
    count : (H, R) numpy.ndarray
        Samples (particle x save point) per bin.
    v_t : (H, R) numpy.ndarray
        Mean tangential velocity (m/s, positive in the impeller's sense), NaN where count < min_samples.
    mean_radius : (H, R) numpy.ndarray
        Mean radius of those samples (m), NaN likewise.
    min_samples : int
        Least samples for a bin to be given.
    """
    heights: np.ndarray
    band: float
    r_edges: np.ndarray
    r_centres: np.ndarray
    count: np.ndarray
    v_t: np.ndarray
    mean_radius: np.ndarray
    min_samples: int


class ProfileAccumulator:
    """Streams absolute (lab or blade frame) positions and velocities into radial bins.

    Parameters
    ----------
    heights : array_like, optional
        Band centres (m); default the paper's (:func:`profile_heights` scales them to other blades).
    band : float, optional
        Band height (m, default one cell, 4.5 mm).
    dr : float, optional
        Radial bin width (m, default 2 mm, one particle diameter).
    radius : float, optional
        The bowl's radius (m): the bins cover 0 to it.
    min_samples : int, optional
        Bins with fewer samples (particle x save point) are left NaN, as the paper leaves out radii
        "where either no or too few particles were located".
    sense : float, optional
        The impeller's :attr:`~openmmdem.analysis.ImpellerMotion.sense` (v_t positive its way).
    """

    def __init__(self, heights=PAPER_HEIGHTS, band=4.5e-3, dr=2e-3, radius=BOWL_RADIUS,
                 min_samples=10, sense=1.0):
        self.heights = np.asarray(heights, float)
        self.band = float(band)
        n_r = max(1, int(np.ceil(radius / dr - 1e-9)))
        self.r_edges = np.arange(n_r + 1) * dr
        self.min_samples = int(min_samples)
        self.sense = float(sense)   # the impeller's ImpellerMotion.sense
        shape = (len(self.heights), n_r)
        self.count = np.zeros(shape)
        self.sum_vt = np.zeros(shape)
        self.sum_r = np.zeros(shape)

    def add(self, positions, velocities):
        """Add a chunk of save points.

        Parameters
        ----------
        positions : (F, N, 3) array_like
            Particle centres (m).
        velocities : (F, N, 3) array_like
            Absolute velocities (m/s).
        """
        y = positions[..., 1].ravel()
        r = radial_distance(positions).ravel()
        vt = tangential_component(positions, velocities, self.sense).ravel()
        n_r = len(self.r_edges) - 1
        ir = np.floor(r / (self.r_edges[1] - self.r_edges[0])).astype(np.int64)
        inr = ir < n_r
        for k, h in enumerate(self.heights):
            sel = inr & (y >= h - self.band / 2) & (y < h + self.band / 2)
            self.count[k] += np.bincount(ir[sel], minlength=n_r)
            self.sum_vt[k] += np.bincount(ir[sel], weights=vt[sel], minlength=n_r)
            self.sum_r[k] += np.bincount(ir[sel], weights=r[sel], minlength=n_r)

    def result(self) -> TangentialProfile:
        """The profiles so far.

        Returns
        -------
        TangentialProfile
            Mean tangential velocity (m/s) per height and radius.
        """
        ok = self.count >= max(self.min_samples, 1)
        with np.errstate(invalid="ignore", divide="ignore"):
            vt = np.where(ok, self.sum_vt / self.count, np.nan)
            rm = np.where(ok, self.sum_r / self.count, np.nan)
        e = self.r_edges
        return TangentialProfile(self.heights.copy(), self.band, e.copy(), 0.5 * (e[1:] + e[:-1]),
                                 self.count.astype(np.int64), vt, rm, self.min_samples)
