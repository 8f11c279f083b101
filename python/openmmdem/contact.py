"""The paper's parameter relations (Watson et al., section 3.4), in SI units.

>>> m = sphere_mass(1e-3, 1750.0)
>>> round(timestep(m, 1e4, 0.2) * 1e6, 2)   # Table 2's time step, in microseconds
5.41
"""
import math

import numpy as np

__all__ = ["sphere_mass", "tip_speed", "spring_constant", "damping_coefficient", "damping_ratio",
           "restitution", "critical_timestep", "timestep", "effective_mass"]


def _positive(name, value):
    value = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(value)) or np.any(value <= 0):
        raise ValueError(f"{name} must be positive and finite, got {value.tolist()}")
    return value if value.ndim else float(value)


def sphere_mass(radius, density):
    """Mass (kg) of a solid sphere of ``radius`` (m) and ``density`` (kg/m^3)."""
    radius = _positive("radius", radius)
    density = _positive("density", density)
    m = 4.0 / 3.0 * math.pi * np.power(radius, 3) * density
    return m if np.ndim(m) else float(m)


def effective_mass(m1, m2=None):
    """The contact's effective mass m* = m1 m2/(m1 + m2); ``m2=None`` means a wall (m* = m1)."""
    if m2 is None:
        return _positive("mass", m1)
    m = _positive("mass", m1) * _positive("mass", m2) / (np.asarray(m1) + np.asarray(m2))
    return m if np.ndim(m) else float(m)


def tip_speed(rpm, radius):
    """Eq. 7: speed (m/s) of a point at ``radius`` (m) on a body turning at ``rpm``."""
    v = 2.0 * math.pi * np.asarray(rpm, dtype=float) * np.asarray(radius, dtype=float) / 60.0
    return v if v.ndim else float(v)


def spring_constant(mass, velocity, diameter, overlap_fraction):
    """Eq. 8 (Mishra & Murty 2001): k = f^2 m v0^2 / d^2 with the penetration factor f = d / overlap.

    ``overlap_fraction`` is the largest allowed overlap as a fraction of the diameter (0.01 = 1 %),
    so f = 1 / overlap_fraction and k = m v0^2 / (overlap_fraction d)^2: the spring that stores the
    kinetic energy m v0^2 / 2 at that overlap.  Returns N/m.
    """
    mass = _positive("mass", mass)
    diameter = _positive("diameter", diameter)
    overlap_fraction = _positive("overlap_fraction", overlap_fraction)
    f = 1.0 / np.asarray(overlap_fraction)
    k = f**2 * mass * np.asarray(velocity, dtype=float) ** 2 / diameter**2
    return k if np.ndim(k) else float(k)


def damping_ratio(restitution):
    """zeta = -ln e / sqrt(pi^2 + ln^2 e): the damping ratio that gives restitution ``e``."""
    e = np.asarray(restitution, dtype=float)
    if np.any(~np.isfinite(e)) or np.any(e <= 0) or np.any(e > 1):
        raise ValueError(f"restitution must be in (0, 1], got {e.tolist()}")
    lne = np.log(e)
    z = -lne / np.sqrt(math.pi**2 + lne**2)
    return z if z.ndim else float(z)


def damping_coefficient(restitution, mass, stiffness):
    """Eq. 12 (Ting et al. 1989): dashpot coefficient eta (N s/m) for restitution e.

    The paper writes eta = 2 ln(e) sqrt(m k) / sqrt(ln^2 e + pi^2), which is negative because its
    dashpot force is written +eta v; this returns the positive magnitude (force = -eta v_n).  Use the
    contact's effective mass (``effective_mass``).  It assumes the contact ends when the overlap
    returns to zero, with the small tensile dashpot force at the end allowed.
    """
    mass = _positive("mass", mass)
    stiffness = _positive("stiffness", stiffness)
    eta = 2.0 * damping_ratio(restitution) * np.sqrt(mass * stiffness)
    return eta if np.ndim(eta) else float(eta)


def restitution(damping, mass, stiffness):
    """Inverse of Eq. 12: restitution of a linear spring-dashpot with coefficient ``damping`` (N s/m).

    Returns 0 for critical or over-damping (the spheres do not separate).
    """
    mass = _positive("mass", mass)
    stiffness = _positive("stiffness", stiffness)
    damping = np.asarray(damping, dtype=float)
    if np.any(damping < 0) or not np.all(np.isfinite(damping)):
        raise ValueError(f"damping must be >= 0, got {damping.tolist()}")
    zeta = damping / (2.0 * np.sqrt(mass * stiffness))
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.where(zeta < 1.0, np.exp(-math.pi * zeta / np.sqrt(np.abs(1.0 - zeta**2))), 0.0)
    return e if e.ndim else float(e)


def critical_timestep(mass, stiffness):
    """Eq. 13 (Cundall & Strack 1979): dt_crit = 2 sqrt(m / k), the stability limit of the explicit
    scheme for one spring; use the smallest effective mass and the stiffest contact of a scene."""
    dt = 2.0 * np.sqrt(_positive("mass", mass) / _positive("stiffness", stiffness))
    return dt if np.ndim(dt) else float(dt)


def timestep(mass, stiffness, C=0.1):
    """Eq. 14: dt = C sqrt(m / k).

    The paper's text says C = 0.1 was chosen (Fig. 5), but its Table 2 step, 5.41e-6 s, is C = 0.2 for
    r = 1 mm, rho = 1750 kg/m^3, k = 1e4 N/m with m the particle mass.  Both are available; the
    ``paper`` preset uses Table 2's value and says so.  Restitution is most accurate when C is counted
    on the contact's effective mass (m* = m/2 for equal spheres), which makes the same step C*sqrt(2).
    """
    C = _positive("C", C)
    dt = C * np.sqrt(_positive("mass", mass) / _positive("stiffness", stiffness))
    return dt if np.ndim(dt) else float(dt)
