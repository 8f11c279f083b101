"""Fig. 3: the spring constant Eq. 8 suggests, against impeller speed, for several allowed
overlaps.  k = f^2 m v0^2 / d^2 with f = d / overlap and v0 the tip speed (Eq. 7) at the
impeller radius; the paper's chart uses r = 1 mm, rho = 641 kg/m^3 (the APG beads) and
marks nothing; the chosen k = 1e4 N/m (Table 2) is drawn for comparison.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure

from ..contact import spring_constant, sphere_mass, tip_speed

__all__ = ["SpringConstantChart", "spring_constant_chart", "plot_spring_constant_chart"]


@dataclass
class SpringConstantChart:
    """The arrays of Fig. 3: the spring constant that keeps the overlap at a fraction of d.

    Parameters
    ----------
    rpm : (S,) numpy.ndarray
        Impeller speeds (revolutions per minute).
    tip_speed : (S,) numpy.ndarray
        The blade tip's speed at each (m/s).
    overlaps : (O,) numpy.ndarray
        Overlaps as fractions of the particle diameter.
    k : (O, S) numpy.ndarray
        Spring constant (N/m) for each overlap and speed.
    radius : float
        Particle radius (m).
    density : float
        Particle density (kg/m^3).
    impeller_radius : float
        Tip radius (m).
    """
    rpm: np.ndarray
    tip_speed: np.ndarray
    overlaps: np.ndarray
    k: np.ndarray
    radius: float
    density: float
    impeller_radius: float


def spring_constant_chart(rpm=np.linspace(50, 1000, 96), overlaps=(0.001, 0.005, 0.01, 0.05),
                          radius=1e-3, density=641.0, impeller_radius=0.033):
    """Compute the arrays of Fig. 3 (the linear spring that stops a particle hit at tip speed).

    Parameters
    ----------
    rpm : array_like, optional
        Impeller speeds (revolutions per minute).
    overlaps : array_like, optional
        Allowed overlaps as fractions of the particle diameter.
    radius : float, optional
        Particle radius (m).
    density : float, optional
        Particle density (kg/m^3).
    impeller_radius : float, optional
        Tip radius (m).

    Returns
    -------
    SpringConstantChart
        The chart's arrays (SI).
    """
    rpm = np.asarray(rpm, float)
    m = sphere_mass(radius, density)
    v0 = np.array([tip_speed(s, impeller_radius) for s in rpm])
    k = np.array([[spring_constant(m, v, 2.0 * radius, f) for v in v0] for f in overlaps])
    return SpringConstantChart(rpm, v0, np.asarray(overlaps, float), k, radius, density,
                               impeller_radius)


def plot_spring_constant_chart(path, chart=None, chosen_k=1e4, chosen_rpm=250.0):
    """Write Fig. 3 (spring constant against impeller speed) as a PNG.

    Parameters
    ----------
    path : str or Path
        The PNG file to write.
    chart : SpringConstantChart, optional
        Default :func:`spring_constant_chart` with its defaults.
    chosen_k : float, optional
        The spring constant chosen (N/m), marked.
    chosen_rpm : float, optional
        The speed it was chosen for (revolutions per minute).

    Returns
    -------
    str or Path
        ``path``.
    """
    chart = chart or spring_constant_chart()
    fig = Figure(figsize=(6.5, 4.5), layout="constrained")
    ax = fig.subplots()
    for f, k in zip(chart.overlaps, chart.k):
        ax.semilogy(chart.rpm, k, label=f"overlap {100 * f:g} % of d")
    ax.axhline(chosen_k, color="k", ls="--", lw=0.8, label=f"chosen k = {chosen_k:g} N/m")
    ax.axvline(chosen_rpm, color="0.5", ls=":", lw=0.8, label=f"{chosen_rpm:g} RPM")
    ax.set_xlabel("impeller speed (RPM)")
    ax.set_ylabel("spring constant k (N/m)")
    ax.set_title(f"Eq. 8, r = {chart.radius * 1e3:g} mm, rho = {chart.density:g} kg/m$^3$, "
                 f"tip at {chart.impeller_radius * 1e3:g} mm", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.savefig(path, dpi=110)
    return path
