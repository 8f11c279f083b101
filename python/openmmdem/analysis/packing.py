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
    """The time-averaged packing density of Eq. 18 on a grid.

    Parameters
    ----------
    density : numpy.ndarray
        Eq. 18 per cell (dimensionless), NaN where the free volume is below ``min_free_fraction``
        of the cell.
    volumes : CutCellVolumes
        The free volumes used (m^3).
    mean : float
        The free-volume weighted mean over the cells with samples: the bed's particle volume over
        its free volume (dimensionless).
    min_free_fraction : float
        The least free fraction of a cell given a density.
    """
    density: np.ndarray
    volumes: CutCellVolumes
    mean: float
    min_free_fraction: float


def packing_density(sections: SectionAverages, volumes: CutCellVolumes, min_free_fraction=0.05):
    """Eq. 18 on the cells of ``sections`` with the free volumes ``volumes``.

    Parameters
    ----------
    sections : SectionAverages
        Accumulated sections (their ``volume_sum`` in m^3).
    volumes : CutCellVolumes
        The free volumes of the same grid (m^3).
    min_free_fraction : float, optional
        Cells with less free volume than this fraction of the cell get NaN (too little to average).

    Returns
    -------
    PackingDensity
        Per cell and the bed's mean (dimensionless).

    Raises
    ------
    ValueError
        For grids of other shapes, or no save point accumulated.
    """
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
