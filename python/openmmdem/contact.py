"""The paper's parameter relations (Watson et al., section 3.4), in SI units.

>>> m = sphere_mass(1e-3, 1750.0)
>>> round(timestep(m, 1e4, 0.2) * 1e6, 2)   # Table 2's time step, in microseconds
5.41
"""
import math

import numpy as np

__all__ = ["sphere_mass", "tip_speed", "spring_constant", "damping_coefficient", "damping_ratio",
           "restitution", "critical_timestep", "timestep", "effective_mass", "effective_radius", "beta",
           "effective_youngs_modulus", "effective_shear_modulus", "rayleigh_timestep", "hertz_contact_time",
           "hertz_max_overlap", "hertz_max_force", "hertz_critical_timestep"]


def _positive(name, value):
    value = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(value)) or np.any(value <= 0):
        raise ValueError(f"{name} must be positive and finite, got {value.tolist()}")
    return value if value.ndim else float(value)


def sphere_mass(radius, density):
    """Mass of a solid sphere.

    Parameters
    ----------
    radius : float or array_like
        m.
    density : float or array_like
        kg/m^3.

    Returns
    -------
    float or numpy.ndarray
        4/3 pi r^3 rho, kg.
    """
    radius = _positive("radius", radius)
    density = _positive("density", density)
    m = 4.0 / 3.0 * math.pi * np.power(radius, 3) * density
    return m if np.ndim(m) else float(m)


def effective_mass(m1, m2=None):
    """The contact's effective mass.

    Parameters
    ----------
    m1, m2 : float or array_like
        The two masses, kg; ``m2=None`` means a wall.

    Returns
    -------
    float or numpy.ndarray
        m* = m1 m2/(m1 + m2) (m1 against a wall), kg.
    """
    if m2 is None:
        return _positive("mass", m1)
    m = _positive("mass", m1) * _positive("mass", m2) / (np.asarray(m1) + np.asarray(m2))
    return m if np.ndim(m) else float(m)


def tip_speed(rpm, radius):
    """Eq. 7: the speed of a point on a turning body.

    Parameters
    ----------
    rpm : float or array_like
        Revolutions per minute.
    radius : float or array_like
        Distance from the axis, m.

    Returns
    -------
    float or numpy.ndarray
        2 pi rpm r / 60, m/s (signed like ``rpm``).
    """
    v = 2.0 * math.pi * np.asarray(rpm, dtype=float) * np.asarray(radius, dtype=float) / 60.0
    return v if v.ndim else float(v)


def spring_constant(mass, velocity, diameter, overlap_fraction):
    """Eq. 8 (Mishra & Murty 2001): k = f^2 m v0^2 / d^2 with the penetration factor f = d / overlap.

    ``overlap_fraction`` is the largest allowed overlap as a fraction of the diameter (0.01 = 1 %),
    so f = 1 / overlap_fraction and k = m v0^2 / (overlap_fraction d)^2: the spring that stores the
    kinetic energy m v0^2 / 2 at that overlap.

    Parameters
    ----------
    mass : float
        The particle mass, kg.
    velocity : float
        The impact speed v0, m/s (e.g. Eq. 7's tip speed).
    diameter : float
        Particle diameter d, m.
    overlap_fraction : float
        Largest allowed overlap as a fraction of d.

    Returns
    -------
    float
        k, N/m.
    """
    mass = _positive("mass", mass)
    diameter = _positive("diameter", diameter)
    overlap_fraction = _positive("overlap_fraction", overlap_fraction)
    f = 1.0 / np.asarray(overlap_fraction)
    k = f**2 * mass * np.asarray(velocity, dtype=float) ** 2 / diameter**2
    return k if np.ndim(k) else float(k)


def damping_ratio(restitution):
    """The damping ratio of a linear spring-dashpot that gives a restitution.

    Parameters
    ----------
    restitution : float or array_like
        e in (0, 1].

    Returns
    -------
    float or numpy.ndarray
        zeta = -ln e / sqrt(pi^2 + ln^2 e), dimensionless.
    """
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

    Parameters
    ----------
    restitution : float or array_like
        e in (0, 1].
    mass : float or array_like
        The contact's effective mass, kg.
    stiffness : float or array_like
        k, N/m.

    Returns
    -------
    float or numpy.ndarray
        eta = 2 zeta sqrt(m k), N s/m.
    """
    mass = _positive("mass", mass)
    stiffness = _positive("stiffness", stiffness)
    eta = 2.0 * damping_ratio(restitution) * np.sqrt(mass * stiffness)
    return eta if np.ndim(eta) else float(eta)


def restitution(damping, mass, stiffness):
    """Inverse of Eq. 12: restitution of a linear spring-dashpot with coefficient ``damping`` (N s/m).

    Parameters
    ----------
    damping : float or array_like
        eta, N s/m.
    mass : float or array_like
        The contact's effective mass, kg.
    stiffness : float or array_like
        k, N/m.

    Returns
    -------
    float or numpy.ndarray
        e in [0, 1]; 0 for critical or over-damping (the spheres do not separate).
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
    scheme for one spring; use the smallest effective mass and the stiffest contact of a scene.

    Parameters
    ----------
    mass : float or array_like
        Effective mass, kg.
    stiffness : float or array_like
        k, N/m.

    Returns
    -------
    float or numpy.ndarray
        dt_crit, s.
    """
    dt = 2.0 * np.sqrt(_positive("mass", mass) / _positive("stiffness", stiffness))
    return dt if np.ndim(dt) else float(dt)


def timestep(mass, stiffness, C=0.1):
    """Eq. 14: dt = C sqrt(m / k).

    The paper's text says C = 0.1 was chosen (Fig. 5), but its Table 2 step, 5.41e-6 s, is C = 0.2 for
    r = 1 mm, rho = 1750 kg/m^3, k = 1e4 N/m with m the particle mass.  Both are available; the
    ``paper`` preset uses Table 2's value and says so.  Restitution is most accurate when C is counted
    on the contact's effective mass (m* = m/2 for equal spheres), which makes the same step C*sqrt(2).

    Parameters
    ----------
    mass : float or array_like
        kg.
    stiffness : float or array_like
        k, N/m.
    C : float
        The dimensionless factor.

    Returns
    -------
    float or numpy.ndarray
        dt, s.
    """
    C = _positive("C", C)
    dt = C * np.sqrt(_positive("mass", mass) / _positive("stiffness", stiffness))
    return dt if np.ndim(dt) else float(dt)


# ---------------------------------------------------------------------------------- Hertz-Mindlin

def effective_radius(r1, r2=None):
    """The contact's effective radius R* = r1 r2/(r1 + r2).

    Parameters
    ----------
    r1, r2 : float or array_like
        The two radii (m); ``r2=None`` means a wall (R* = r1).

    Returns
    -------
    float or numpy.ndarray
        R* (m).
    """
    if r2 is None:
        return _positive("radius", r1)
    r = _positive("radius", r1) * _positive("radius", r2) / (np.asarray(r1) + np.asarray(r2))
    return r if np.ndim(r) else float(r)


def beta(restitution):
    """The Hertz-Mindlin dashpot's factor beta = ln e / sqrt(ln^2 e + pi^2).

    Parameters
    ----------
    restitution : float or array_like
        e in (0, 1].

    Returns
    -------
    float or numpy.ndarray
        beta (dimensionless; negative for e < 1).
    """
    return -damping_ratio(restitution)


def _moduli(youngs_modulus, poisson_ratio):
    E = _positive("youngs_modulus", youngs_modulus)
    nu = np.asarray(poisson_ratio, dtype=float)
    if not np.all((nu > -1.0) & (nu < 0.5)):
        raise ValueError(f"poisson_ratio must be in (-1, 0.5), got {nu.tolist()}")
    return E, nu


def effective_youngs_modulus(E1, nu1, E2, nu2):
    """The contact's effective Young's modulus E* = 1/((1 - nu1^2)/E1 + (1 - nu2^2)/E2) (EDEM, LIGGGHTS).

    Parameters
    ----------
    E1, E2 : float or array_like
        Young's moduli of the two bodies (Pa); a wall enters with its own.
    nu1, nu2 : float or array_like
        Their Poisson ratios (dimensionless).

    Returns
    -------
    float or numpy.ndarray
        E* (Pa).
    """
    E1, nu1 = _moduli(E1, nu1)
    E2, nu2 = _moduli(E2, nu2)
    e = 1.0 / ((1.0 - nu1**2) / E1 + (1.0 - nu2**2) / E2)
    return e if np.ndim(e) else float(e)


def effective_shear_modulus(E1, nu1, E2, nu2):
    """The contact's effective shear modulus G* = 1/(2 (2 - nu1)(1 + nu1)/E1 + 2 (2 - nu2)(1 + nu2)/E2).

    Parameters
    ----------
    E1, E2 : float or array_like
        Young's moduli of the two bodies (Pa); a wall enters with its own.
    nu1, nu2 : float or array_like
        Their Poisson ratios (dimensionless).

    Returns
    -------
    float or numpy.ndarray
        G* (Pa).
    """
    E1, nu1 = _moduli(E1, nu1)
    E2, nu2 = _moduli(E2, nu2)
    g = 1.0 / (2.0 * (2.0 - nu1) * (1.0 + nu1) / E1 + 2.0 * (2.0 - nu2) * (1.0 + nu2) / E2)
    return g if np.ndim(g) else float(g)


def rayleigh_timestep(radius, density, youngs_modulus, poisson_ratio):
    """The Rayleigh time step: the time a Rayleigh surface wave takes to cross a particle.

    dt_R = pi r sqrt(rho/G) / (0.1631 nu + 0.8766), G = E/(2(1 + nu)).  EDEM advises 20-40 % of it; a
    Hertz-Mindlin scene uses 0.2 of it by default.

    Parameters
    ----------
    radius : float or array_like
        Particle radius (m).
    density : float or array_like
        Particle density (kg/m^3).
    youngs_modulus : float or array_like
        Young's modulus E (Pa).
    poisson_ratio : float or array_like
        Poisson ratio nu (dimensionless).

    Returns
    -------
    float or numpy.ndarray
        dt_R (s).
    """
    r = _positive("radius", radius)
    rho = _positive("density", density)
    E, nu = _moduli(youngs_modulus, poisson_ratio)
    G = E / (2.0 * (1.0 + nu))
    dt = math.pi * r * np.sqrt(rho / G) / (0.1631 * nu + 0.8766)
    return dt if np.ndim(dt) else float(dt)


def hertz_contact_time(mass, radius, youngs_modulus, speed):
    """Duration of an elastic Hertz impact: 2.868 (m*^2/(R* E*^2 v))^(1/5) (Chung & Ooi 2011, after Timoshenko).

    Parameters
    ----------
    mass : float or array_like
        The contact's effective mass m* (kg; :func:`effective_mass`).
    radius : float or array_like
        The effective radius R* (m; :func:`effective_radius`).
    youngs_modulus : float or array_like
        The effective Young's modulus E* (Pa; :func:`effective_youngs_modulus`).
    speed : float or array_like
        The normal impact speed v (m/s).

    Returns
    -------
    float or numpy.ndarray
        The contact time (s).
    """
    m, R, E, v = (_positive(n, x) for n, x in (("mass", mass), ("radius", radius), ("youngs_modulus", youngs_modulus),
                                                 ("speed", speed)))
    t = 2.868 * (m**2 / (R * E**2 * v)) ** 0.2
    return t if np.ndim(t) else float(t)


def hertz_max_overlap(mass, radius, youngs_modulus, speed):
    """Largest overlap of an elastic Hertz impact: (15 m* v^2 / (16 E* sqrt(R*)))^(2/5).

    Parameters
    ----------
    mass : float or array_like
        The contact's effective mass m* (kg; :func:`effective_mass`).
    radius : float or array_like
        The effective radius R* (m; :func:`effective_radius`).
    youngs_modulus : float or array_like
        The effective Young's modulus E* (Pa; :func:`effective_youngs_modulus`).
    speed : float or array_like
        The normal impact speed v (m/s).

    Returns
    -------
    float or numpy.ndarray
        delta_max (m).
    """
    m, R, E, v = (_positive(n, x) for n, x in (("mass", mass), ("radius", radius), ("youngs_modulus", youngs_modulus),
                                                 ("speed", speed)))
    d = (15.0 * m * v**2 / (16.0 * E * np.sqrt(R))) ** 0.4
    return d if np.ndim(d) else float(d)


def hertz_max_force(mass, radius, youngs_modulus, speed):
    """Largest normal force of an elastic Hertz impact: 4/3 E* sqrt(R*) delta_max^(3/2).

    Parameters
    ----------
    mass : float or array_like
        The contact's effective mass m* (kg; :func:`effective_mass`).
    radius : float or array_like
        The effective radius R* (m; :func:`effective_radius`).
    youngs_modulus : float or array_like
        The effective Young's modulus E* (Pa; :func:`effective_youngs_modulus`).
    speed : float or array_like
        The normal impact speed v (m/s).

    Returns
    -------
    float or numpy.ndarray
        The force (N).
    """
    d = hertz_max_overlap(mass, radius, youngs_modulus, speed)
    f = 4.0 / 3.0 * youngs_modulus * np.sqrt(radius) * np.power(d, 1.5)
    return f if np.ndim(f) else float(f)


def hertz_critical_timestep(mass, radius, youngs_modulus, speed):
    """Eq. 13 for a Hertz contact: 2 sqrt(m*/S), S = 2 E* sqrt(R* delta_max).

    S is the contact's stiffness at the largest overlap of an impact at ``speed``, the stiffest the
    contact gets.

    Parameters
    ----------
    mass : float or array_like
        The contact's effective mass m* (kg; :func:`effective_mass`).
    radius : float or array_like
        The effective radius R* (m; :func:`effective_radius`).
    youngs_modulus : float or array_like
        The effective Young's modulus E* (Pa; :func:`effective_youngs_modulus`).
    speed : float or array_like
        The normal impact speed v (m/s).

    Returns
    -------
    float or numpy.ndarray
        The critical time step (s).
    """
    d = hertz_max_overlap(mass, radius, youngs_modulus, speed)
    s = 2.0 * youngs_modulus * np.sqrt(radius * d)
    dt = 2.0 * np.sqrt(mass / s)
    return dt if np.ndim(dt) else float(dt)
