"""The near-wall "camera cell" of section 3.6 (Figs. 6 and 7).

The camera looked through the transparent bowl wall at a 20 mm x 20 mm square and timed the
coloured beads crossing it (Eq. 16: v_b = CL / dt, the arc length over the crossing time),
then averaged over beads: 0.432 m/s measured, 0.446 m/s simulated.  Here the window is
fixed in the lab (the camera does not turn with the impeller): an arc of ``width`` m of the
wall centred at polar angle ``centre_angle``, ``height`` m tall centred at ``centre_height``,
holding centres within ``depth`` m of the wall.

Defaults: centre height 10 mm, so the window spans the lowest 20 mm of the wall.  The paper
gives no height; the bed of 18,000 beads of 2 mm fills the 36 mm bowl to about 30 mm at rest,
so the lowest 20 mm are always covered (a camera sees beads there at every instant) and span
the blades (18 mm) that drive the near-wall flow.  Depth 2 mm (one diameter): the beads the
camera sees through the wall.

Two means are returned: over every (particle, save point) sample in the window (time
weighted), and over crossings, the camera's measure: each visit of a particle (consecutive
save points inside the window) gives its mean v_t, and those are averaged.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .cylindrical import polar_angle, radial_distance, tangential_component
from .grids import BOWL_RADIUS

__all__ = ["NearWallWindow", "NearWallVelocity", "NearWallAccumulator",
           "PAPER_NEAR_WALL_SIMULATED", "PAPER_NEAR_WALL_MEASURED"]

PAPER_NEAR_WALL_SIMULATED = 0.446  # m/s
PAPER_NEAR_WALL_MEASURED = 0.432   # m/s


@dataclass(frozen=True)
class NearWallWindow:
    """The camera cell (lab frame): an arc of the wall, a height band and a depth.

    Parameters
    ----------
    centre_angle : float
        Polar angle of the window's centre (rad).
    centre_height : float
        Height of its centre above the floor (m).
    width : float
        Arc length of the window along the wall (m).
    height : float
        Its height (m).
    depth : float
        Centres within this distance of the wall are seen (m).
    bowl_radius : float
        The wall's radius where the window is (m).
    """
    centre_angle: float = 0.0
    centre_height: float = 0.010
    width: float = 0.020
    height: float = 0.020
    depth: float = 0.002
    bowl_radius: float = BOWL_RADIUS

    def contains(self, positions):
        """Which centres are inside the window.

        Parameters
        ----------
        positions : (..., 3) array_like
            Particle centres in the lab frame (m).

        Returns
        -------
        numpy.ndarray
            (...,) bool.
        """
        p = np.asarray(positions)
        half_angle = 0.5 * self.width / self.bowl_radius  # the window's arc on the wall
        da = np.angle(np.exp(1j * (polar_angle(p) - self.centre_angle)))
        return ((np.abs(da) <= half_angle) & (np.abs(p[..., 1] - self.centre_height) <= 0.5 * self.height)
                & (self.bowl_radius - radial_distance(p) <= self.depth))


@dataclass
class NearWallVelocity:
    """The camera cell's tangential velocity (Eq. 16/17 averaged, m/s).

    Parameters
    ----------
    window : NearWallWindow
        The window used.
    mean : float
        Mean over every (particle, save point) sample in the window (m/s; NaN when none).
    crossing_mean : float
        Mean over crossings, the camera's measure: each visit's mean, averaged (m/s).
    std : float
        Standard deviation of the samples (m/s).
    n_samples, n_crossings : int
        Samples and crossings counted.
    time : (F,) numpy.ndarray
        Save-point times (s).
    frame_mean : (F,) numpy.ndarray
        Mean per save point (m/s; NaN for a save point with nobody in the window).
    """
    window: NearWallWindow
    mean: float
    crossing_mean: float
    std: float
    n_samples: int
    n_crossings: int
    time: np.ndarray
    frame_mean: np.ndarray


class NearWallAccumulator:
    """Streams consecutive lab-frame chunks into the camera cell; crossings may span chunks.

    Parameters
    ----------
    n_particles : int
        Particles in the run.
    window : NearWallWindow, optional
        The camera cell.
    sense : float, optional
        The impeller's :attr:`~openmmdem.analysis.ImpellerMotion.sense`: tangential velocities are
        positive in its direction of turning.
    """

    def __init__(self, n_particles, window=NearWallWindow(), sense=1.0):
        self.window = window
        self.sense = float(sense)   # the impeller's ImpellerMotion.sense
        self.open_sum = np.zeros(n_particles)
        self.open_n = np.zeros(n_particles, np.int64)
        self.crossings = []
        self.s1 = self.s2 = 0.0
        self.n = 0
        self.times, self.frame_means = [], []

    def add(self, time, positions, velocities):
        """Add a chunk of consecutive lab-frame save points.

        Parameters
        ----------
        time : (F,) array_like
            Their times (s).
        positions : (F, N, 3) array_like
            Particle centres (m).
        velocities : (F, N, 3) array_like
            Velocities (m/s).
        """
        inside = self.window.contains(positions)
        vt = tangential_component(positions, velocities, self.sense)
        for k in range(len(time)):
            i, v = inside[k], vt[k]
            ended = (self.open_n > 0) & ~i
            if ended.any():
                self.crossings.append(self.open_sum[ended] / self.open_n[ended])
                self.open_sum[ended] = 0.0
                self.open_n[ended] = 0
            self.open_sum[i] += v[i]
            self.open_n[i] += 1
            vi = v[i]
            self.s1 += vi.sum()
            self.s2 += (vi ** 2).sum()
            self.n += len(vi)
            self.times.append(time[k])
            self.frame_means.append(vi.mean() if len(vi) else math.nan)

    def result(self) -> NearWallVelocity:
        """The camera cell's velocities so far (visits still open at the last save point count).

        Returns
        -------
        NearWallVelocity
            Means over samples and over crossings (m/s).
        """
        still = self.open_n > 0  # visits still open at the last save point count too
        cross = np.concatenate(self.crossings + [self.open_sum[still] / self.open_n[still]])
        mean = self.s1 / self.n if self.n else math.nan
        std = math.sqrt(max(self.s2 / self.n - mean ** 2, 0.0)) if self.n else math.nan
        return NearWallVelocity(self.window, float(mean),
                                float(cross.mean()) if len(cross) else math.nan, float(std),
                                int(self.n), int(len(cross)), np.asarray(self.times),
                                np.asarray(self.frame_means))
