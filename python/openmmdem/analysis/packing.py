"""Packing density, Eq. 18, per cell and time averaged (Figs. 12 and 13).

PD = 1 - (V_c - n V_p) / V_c = n V_p / V_c, with n the particles whose centre is in the cell
at a save point and V_c the cell's *free* volume (the bowl wall and the impeller removed,
:mod:`.cutcell`).  Averaging over save points with a fixed V_c (the blade frame keeps the
impeller still) is the particle volume summed over samples / (save points x V_c).
Particle volumes come from each particle's own radius, so polydisperse beds work too.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cutcell import CutCellVolumes
from .sections import SectionAverages

__all__ = ["PackingDensity", "packing_density"]


@dataclass
class PackingDensity:
    """density: time-averaged Eq. 18 per cell (dimensionless), NaN where the free volume is
    below ``min_free_fraction`` of the cell; volumes: the CutCellVolumes used; mean: the
    free-volume weighted mean over cells with at least ``min_samples`` samples (the cells
    whose velocities are shown), i.e. mean particle volume / free volume of the bed."""
    density: np.ndarray
    volumes: CutCellVolumes
    mean: float
    min_free_fraction: float


def packing_density(sections: SectionAverages, volumes: CutCellVolumes, min_free_fraction=0.05):
    """Eq. 18 on the cells of ``sections`` with the free volumes ``volumes`` (same shape)."""
    if sections.count.shape != volumes.free.shape:
        raise ValueError("sections and cut-cell volumes are on different grids")
    if sections.n_frames == 0:
        raise ValueError("no save points accumulated")
    mean_volume = sections.volume_sum / sections.n_frames  # m^3 of particles per save point
    ok = volumes.free > min_free_fraction * volumes.volume
    with np.errstate(invalid="ignore", divide="ignore"):
        pd = np.where(ok, mean_volume / volumes.free, np.nan)
    bed = ok & (sections.count >= max(sections.min_samples, 1))
    mean = float(mean_volume[bed].sum() / volumes.free[bed].sum()) if bed.any() else float("nan")
    return PackingDensity(pd, volumes, mean, float(min_free_fraction))
