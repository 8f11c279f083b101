"""Pendular liquid bridges between granules and with the walls (wet granulation).

A bridge of binder liquid forms when two granules (or a granule and a wall element) touch and pulls
them together with Willett et al.'s (2000) closed form

    F = 2 pi R gamma cos(theta) / (1 + 2.1 s + 10 s^2),   s = (S / 2) sqrt(R / V),   R = 2 R*,

(R* the effective radius: r for a sphere against a plane, r/2 between two equal spheres; S the surface
separation, F at contact for S <= 0) until S exceeds Lian et al.'s (1993) rupture distance
S_c = (1 + theta/2) V^(1/3); then it breaks and forms again only at the next touch.  Each bridge has
the volume V given: liquid is neither conserved nor moved between bridges.  With a viscosity the
liquid adds a squeeze-film force 6 pi mu_l R*^2 v_n / S against the normal relative velocity, its gap S
at least ``MINIMUM_SEPARATION_RATIO`` R*.
"""
import math

from .units import quantity

__all__ = ["LiquidBridge", "capillary_force", "rupture_distance", "MINIMUM_SEPARATION_RATIO"]

# the smallest gap (times R*) of the viscous force, which would diverge at contact (the engine's value)
MINIMUM_SEPARATION_RATIO = 0.01


class LiquidBridge:
    """A pendular liquid bridge (SI units), given to a :class:`~openmmdem.Material` or to a pair of
    materials (:meth:`Scene.set_pair`).

    Parameters
    ----------
    volume : float or openmm.unit.Quantity
        Liquid volume V of one bridge in m^3 (> 0).
    surface_tension : float or openmm.unit.Quantity
        Surface tension gamma in N/m (> 0; water 0.072).
    contact_angle : float or openmm.unit.Quantity
        Contact angle theta in rad, in [0, pi/2) (a Quantity in degrees is converted).
    viscosity : float or openmm.unit.Quantity
        Dynamic viscosity mu_l of the liquid in Pa s (>= 0; default 0, no viscous force; water 1e-3).
    """

    def __init__(self, volume, surface_tension, contact_angle, viscosity=0.0):
        self.volume = quantity(volume, "liquid bridge volume", "volume", positive=True)
        self.surface_tension = quantity(surface_tension, "surface_tension", "surface_tension", positive=True)
        self.contact_angle = quantity(contact_angle, "contact_angle", "angle", minimum=0.0,
                                      maximum=0.5 * math.pi, exclusive_max=True)
        self.viscosity = quantity(viscosity, "viscosity", "viscosity", minimum=0.0)

    @property
    def rupture_distance(self):
        """S_c = (1 + theta/2) V^(1/3) in m."""
        return rupture_distance(self.volume, self.contact_angle)

    def force(self, separation, effective_radius):
        """The capillary pull of this bridge.

        Parameters
        ----------
        separation : float
            Surface separation S in m (<= 0: the contact value).
        effective_radius : float
            R* in m (r/2 for two equal spheres, r for a sphere against a plane).

        Returns
        -------
        float
            The attractive force in N (:func:`capillary_force`; no rupture test).
        """
        return capillary_force(separation, effective_radius, self.volume, self.surface_tension, self.contact_angle)

    def __repr__(self):
        return (f"LiquidBridge(volume={self.volume!r}, surface_tension={self.surface_tension!r}, "
                f"contact_angle={self.contact_angle!r}, viscosity={self.viscosity!r})")


def rupture_distance(volume, contact_angle):
    """Lian et al.'s rupture distance of a liquid bridge.

    Parameters
    ----------
    volume : float
        Liquid volume V of the bridge in m^3.
    contact_angle : float
        Contact angle theta in rad.

    Returns
    -------
    float
        S_c = (1 + theta/2) V^(1/3) in m.
    """
    return (1.0 + 0.5 * contact_angle) * volume ** (1.0 / 3.0)


def capillary_force(separation, effective_radius, volume, surface_tension, contact_angle):
    """Willett's closed-form capillary force.

    Parameters
    ----------
    separation : float
        Surface separation S in m (<= 0: the contact value).
    effective_radius : float
        R* in m; R = 2 R* enters the law.
    volume : float
        Liquid volume V in m^3.
    surface_tension : float
        gamma in N/m.
    contact_angle : float
        theta in rad.

    Returns
    -------
    float
        2 pi R gamma cos(theta) / (1 + 2.1 s + 10 s^2) in N, s = (S/2) sqrt(R/V) (no rupture test).
    """
    R = 2.0 * effective_radius
    s = 0.5 * max(separation, 0.0) * math.sqrt(R / volume)
    return 2.0 * math.pi * R * surface_tension * math.cos(contact_angle) / (1.0 + 2.1 * s + 10.0 * s * s)
