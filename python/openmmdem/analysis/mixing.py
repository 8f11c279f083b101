"""The Lacey mixing index of two labelled kinds of particle, over time.

Particles are labelled once, at the first save point of the main run (the impeller starting at
its speed), and keep their labels: by default the two halves on either side of a vertical plane
through the impeller axis (``split="plane"``: x > 0 after turning by ``plane_angle``), or the
lower and upper halves of the bed (``split="height"``: centre above the median height).

At each save point the bowl is cut into cubic sampling cells of side ``cell_size`` m (edges at
whole multiples of the cell size from the axis and from the floor, so the default plane x = 0 is
a cell boundary), and

    M = (sigma0^2 - sigma^2) / (sigma0^2 - sigmaR^2)

with sigma^2 = sum_i n_i (c_i - p)^2 / sum_i n_i the particle-count weighted variance of the
cells' fraction c_i of label 1 over the cells holding at least ``n_min`` particles, p the
fraction of label 1 among all particles, sigma0^2 = p (1 - p) (fully segregated) and
sigmaR^2 = p (1 - p) / n_bar (random), n_bar the mean number of particles per counted cell.
M is 0 for a segregated bed (every cell pure) and 1 in expectation for a random one: for
independent labels n_i (c_i - p)^2 / (p (1 - p)) is about chi^2 with one degree of freedom, so
sigma^2 / sigmaR^2 is chi^2_K / K over the K counted cells and M scatters about 1 with standard
deviation sqrt(2 / K) / (n_bar - 1) (``random_sd``, returned with every value).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .io import AnalysisError

__all__ = ["MixingIndex", "lacey_index", "label_particles", "mixing_over_time",
           "DEFAULT_CELL_SIZE", "DEFAULT_N_MIN", "SPLITS"]

# 9 mm cells: two of the section-3.7 cells; a packed cell of 2 mm beads holds ~100 of them,
# well above n_min, while the 36 mm bowl still has 8 cells across.
DEFAULT_CELL_SIZE = 9e-3   # m
DEFAULT_N_MIN = 10
SPLITS = ("plane", "height")


def label_particles(positions, split="plane", plane_angle=0.0, axis_origin=(0.0, 0.0, 0.0)):
    """Label particle centres as kind 1 or kind 0 for the mixing index.

    Parameters
    ----------
    positions : (N, 3) array_like
        Particle centres (m).
    split : {"plane", "height"}
        "plane": the side x' > 0 of the vertical plane through the axis at ``plane_angle`` (x' the
        coordinate along the plane's normal, cos(a) x - sin(a) z, so 0 is the plane x = 0);
        "height": centres above the median height.
    plane_angle : float, optional
        Angle of the plane (rad).
    axis_origin : (3,) array_like, optional
        A point of the vertical axis the plane goes through (m).

    Returns
    -------
    numpy.ndarray
        (N,) bool, True for kind 1.
    """
    p = np.asarray(positions, float) - np.asarray(axis_origin, float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise AnalysisError(f"positions must be (N, 3), got {p.shape}")
    if split == "plane":
        return math.cos(plane_angle) * p[:, 0] - math.sin(plane_angle) * p[:, 2] > 0.0
    if split == "height":
        return p[:, 1] > np.median(p[:, 1])
    raise AnalysisError(f"split must be one of {SPLITS}, not {split!r}")


@dataclass
class MixingIndex:
    """One Lacey index and what it is made of.

    Parameters
    ----------
    M : float
        The Lacey index (0 segregated, 1 random; NaN when no cell holds ``n_min`` particles).
    sigma2, sigma0_2, sigmaR_2 : float
        The variance of the kind-1 fraction over cells, and its fully segregated and random values
        (dimensionless).
    p : float
        The kind-1 fraction of all particles.
    n_cells : int
        Cells counted.
    n_bar : float
        Mean particles per counted cell.
    n_counted : int
        Particles in counted cells.
    random_sd : float
        The standard deviation of M for a random bed with these cells, sqrt(2 / n_cells) / (n_bar - 1).
    """
    M: float
    sigma2: float
    sigma0_2: float
    sigmaR_2: float
    p: float
    n_cells: int
    n_bar: float
    n_counted: int
    random_sd: float


def lacey_index(positions, labels, cell_size=DEFAULT_CELL_SIZE, n_min=DEFAULT_N_MIN,
                origin=(0.0, 0.0, 0.0)):
    """The Lacey mixing index of labelled particle centres on cubic cells.

    Parameters
    ----------
    positions : (N, 3) array_like
        Particle centres (m).
    labels : (N,) array_like
        bool, True for kind 1 (:func:`label_particles`).
    cell_size : float, optional
        Edge of the cubic cells (m).
    n_min : int, optional
        Least particles for a cell to count.
    origin : (3,) array_like, optional
        Cell edges lie at whole multiples of the cell size from this point (m).

    Returns
    -------
    MixingIndex
        The index and its parts.
    """
    pos = np.asarray(positions, float)
    lab = np.asarray(labels, bool)
    if pos.shape != (len(lab), 3):
        raise AnalysisError(f"positions {pos.shape} and labels {lab.shape} do not match")
    if not cell_size > 0:
        raise AnalysisError(f"cell_size must be positive, got {cell_size}")
    if len(lab) == 0:
        raise AnalysisError("no particles to label")
    p = float(lab.mean())
    sigma0 = p * (1.0 - p)
    if sigma0 == 0.0:
        raise AnalysisError("every particle has the same label: the mixing index is undefined")
    ijk = np.floor((pos - np.asarray(origin, float)) / cell_size).astype(np.int64)
    _, cell = np.unique(ijk, axis=0, return_inverse=True)
    cell = cell.ravel()
    n = np.bincount(cell)
    n1 = np.bincount(cell, weights=lab.astype(float), minlength=len(n))
    keep = n >= int(n_min)
    nan = float("nan")
    if not keep.any():
        return MixingIndex(nan, nan, sigma0, nan, p, 0, nan, 0, nan)
    n, c = n[keep].astype(float), n1[keep] / n[keep]
    sigma2 = float(np.sum(n * (c - p) ** 2) / n.sum())
    n_bar = float(n.mean())
    sigmaR = sigma0 / n_bar
    M = (sigma0 - sigma2) / (sigma0 - sigmaR) if n_bar > 1 else nan
    sd = math.sqrt(2.0 / len(n)) / (n_bar - 1.0) if n_bar > 1 else nan
    return MixingIndex(float(M), sigma2, sigma0, sigmaR, p, int(len(n)), n_bar, int(n.sum()), sd)


def mixing_over_time(run, splits=SPLITS, cell_size=DEFAULT_CELL_SIZE, n_min=DEFAULT_N_MIN,
                     max_points=500, plane_angle=0.0):
    """The Lacey index of each split at evenly spread save points of a run.

    Labels come from the first save point; the first and the last save points are always used.

    Parameters
    ----------
    run : Run
        The run (:func:`~openmmdem.analysis.io.load_run`).
    splits : tuple of str, optional
        Labellings (:func:`label_particles`).
    cell_size : float, optional
        Edge of the cubic cells (m).
    n_min : int, optional
        Least particles for a cell to count.
    max_points : int, optional
        Most save points used.
    plane_angle : float, optional
        Angle of the "plane" split (rad).

    Returns
    -------
    dict
        For analysis.json: time (s), one list of M per split (dimensionless), the random-bed
        standard deviation and counted cells per split, and the settings.
    """
    if run.n_frames == 0:
        raise AnalysisError("the run has no save points")
    origin = run.impeller.origin if run.impeller is not None else np.zeros(3)
    idx = np.unique(np.linspace(0, run.n_frames - 1, min(max_points, run.n_frames)).round().astype(int))
    first = run.read_frames(0, 1).positions[0]
    labels = {s: label_particles(first, s, plane_angle, origin) for s in splits}
    out = {s: [] for s in splits}
    times = []
    for i in idx:
        pos = first if i == 0 else run.read_frames(int(i), int(i) + 1).positions[0]
        times.append(float(run.time[i]))
        for s in splits:
            out[s].append(lacey_index(pos, labels[s], cell_size, n_min, origin))
    return {
        "definition": "Lacey M = (sigma0^2 - sigma^2) / (sigma0^2 - sigmaR^2): 0 segregated, "
                      "1 random; labels fixed at the first save point of the main run",
        "cell_size": float(cell_size), "n_min": int(n_min), "plane_angle": float(plane_angle),
        "splits": {"plane": "x > 0 side of the vertical plane through the axis at plane_angle",
                   "height": "centres above the median height"},
        "time": times,
        **{s: {"M": [m.M for m in out[s]], "random_sd": [m.random_sd for m in out[s]],
               "n_cells": [m.n_cells for m in out[s]], "p": out[s][0].p,
               "final": out[s][-1].M} for s in splits},
        "units": {"time": "s", "cell_size": "m", "plane_angle": "rad", "M": "1"},
    }
