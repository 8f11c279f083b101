"""Time-and-space averaged blade-relative velocities in horizontal (Fig. 9) and vertical
(Fig. 10) sections, section 3.7.

A cell's average is over every (particle, save point) whose centre lies in the cell, in the
blade frame.  The accumulator also sums the particles' volumes per cell, which is all Eq. 18
(:mod:`.packing`) needs.  Stream chunks through :meth:`SectionAccumulator.add`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .cylindrical import radial_component, tangential_component
from .frames import BladeFrames

__all__ = ["SectionAverages", "SectionAccumulator", "COMPONENTS"]

# Mean blade-relative velocity components kept per cell (m/s): Cartesian for quiver plots,
# tangential (Eq. 17) and radial (outward) for the paper's reading of the sections.
COMPONENTS = ("v_x", "v_y", "v_z", "v_t", "v_r")


@dataclass
class SectionAverages:
    """Per-cell results on a grid (arrays of ``grid.shape``).

    Parameters
    ----------
    grid : HorizontalGrid or VerticalGrid
        The cells.
    count : numpy.ndarray
        Samples (particle x save point) per cell.
    mean : dict
        Component name -> mean blade-relative velocity (m/s), NaN where count < min_samples.
    volume_sum : numpy.ndarray
        Particle volume summed over samples (m^3).
    n_frames : int
        Save points accumulated.
    min_samples : int
        Least samples for a cell's mean.
    """
    grid: object
    count: np.ndarray
    mean: dict
    volume_sum: np.ndarray
    n_frames: int
    min_samples: int

    def speed(self, keys=("v_x", "v_z")):
        """Magnitude of the mean vector made of some components.

        Parameters
        ----------
        keys : tuple of str, optional
            The components (keys of :attr:`mean`).

        Returns
        -------
        numpy.ndarray
            Per cell (m/s).
        """
        return np.sqrt(sum(self.mean[k] ** 2 for k in keys))


class SectionAccumulator:
    """Streams blade-frame chunks into per-cell sums on a grid.

    Parameters
    ----------
    grid : HorizontalGrid or VerticalGrid
        The cells.
    radii : (N,) array_like
        Particle radii (m), for the particle volume of each sample.
    min_samples : int, optional
        Least samples for a cell's mean velocity.
    """

    def __init__(self, grid, radii, min_samples=1):
        self.grid = grid
        self.n_bins = int(np.prod(grid.shape))
        self.particle_volume = 4.0 / 3.0 * math.pi * np.asarray(radii, float) ** 3
        self.min_samples = int(min_samples)
        self.count = np.zeros(self.n_bins)
        self.volume = np.zeros(self.n_bins)
        self.sums = {k: np.zeros(self.n_bins) for k in COMPONENTS}
        self.n_frames = 0

    def add(self, blade: BladeFrames):
        """Add a chunk of blade-frame save points.

        Parameters
        ----------
        blade : BladeFrames
            The chunk (:func:`~openmmdem.analysis.frames.to_blade_frame`).
        """
        pos, rel = blade.positions, blade.relative_velocities
        idx = self.grid.flat_index(pos).ravel()
        keep = idx >= 0
        idx = idx[keep]
        values = {"v_x": rel[..., 0], "v_y": rel[..., 1], "v_z": rel[..., 2],
                  "v_t": tangential_component(pos, rel, blade.sense), "v_r": radial_component(pos, rel)}
        self.count += np.bincount(idx, minlength=self.n_bins)
        vol = np.broadcast_to(self.particle_volume, pos.shape[:2]).ravel()[keep]
        self.volume += np.bincount(idx, weights=vol, minlength=self.n_bins)
        for k, v in values.items():
            self.sums[k] += np.bincount(idx, weights=v.ravel()[keep], minlength=self.n_bins)
        self.n_frames += pos.shape[0]

    def result(self) -> SectionAverages:
        """The per-cell averages so far.

        Returns
        -------
        SectionAverages
            Counts, mean velocities (m/s) and particle volumes (m^3).
        """
        shape = self.grid.shape
        ok = self.count >= max(self.min_samples, 1)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = {k: np.where(ok, s / self.count, np.nan).reshape(shape) for k, s in self.sums.items()}
        return SectionAverages(self.grid, self.count.reshape(shape).astype(np.int64), mean,
                               self.volume.reshape(shape), self.n_frames, self.min_samples)
