"""Materials of granules and walls."""
from .bridges import LiquidBridge
from .units import quantity


__all__ = ["Material"]


class Material:
    """Contact properties of a granule or wall material (SI units).

    Parameters
    ----------
    density : float or openmm.unit.Quantity
        kg/m^3 (used for granules' masses; ignored for walls); a Quantity of a density is converted
        (``1.75 * unit.gram / unit.centimeter**3``).
    restitution : float
        Normal coefficient of restitution e in (0, 1] (Eq. 10); sets the dashpot through Eq. 12.
    friction : float
        Coulomb sliding friction coefficient mu >= 0; 0 switches the tangential spring off.
    rolling_friction : float
        Rolling-friction coefficient >= 0; 0 switches rolling friction off.  With the scene's default
        ``rolling_model="contact_circle"`` the torque is ``rolling_friction * |F_n| * a`` where a is the
        radius of the contact circle of the overlap (the paper's Eq. 4 with its delta = a when the
        coefficient is 1); with ``"fixed_arm"`` it is ``rolling_friction * |F_n| * R_eff``, the usual
        dimensionless rolling-friction coefficient.
    name : str, optional
    youngs_modulus : float or openmm.unit.Quantity, optional
        Young's modulus E in Pa (> 0), for ``Scene(contact_model="hertz_mindlin")``; keyword only.
    poisson_ratio : float, optional
        Poisson ratio nu in (-1, 0.5), for the Hertz-Mindlin model; keyword only.
    liquid_bridge : LiquidBridge, optional
        Binder liquid on this material's surface: a bridge forms at each touch with a particle or wall
        (see :class:`~openmmdem.LiquidBridge`; two wet materials share the mean of their values, a wet and
        a dry one the wet one's; :meth:`Scene.set_pair` overrides).  Keyword only; default dry.
    """

    def __init__(self, density=1000.0, restitution=0.9, friction=0.3, rolling_friction=0.0, name=None, *,
                 youngs_modulus=None, poisson_ratio=None, liquid_bridge=None):
        density = quantity(density, "density", "density", positive=True)
        restitution = quantity(restitution, "restitution", minimum=0.0, exclusive_min=True, maximum=1.0)
        friction = quantity(friction, "friction", minimum=0.0)
        rolling_friction = quantity(rolling_friction, "rolling_friction", minimum=0.0)
        if name is not None and not isinstance(name, str):
            raise TypeError(f"name must be a string or None, got {name!r}")
        self.density = density
        self.restitution = restitution
        self.friction = friction
        self.rolling_friction = rolling_friction
        self.name = name
        label = f" of material {name!r}" if name else ""
        self.youngs_modulus = None if youngs_modulus is None else quantity(
            youngs_modulus, f"youngs_modulus{label}", "pressure", positive=True)
        self.poisson_ratio = None if poisson_ratio is None else quantity(
            poisson_ratio, f"poisson_ratio{label}", minimum=-1.0, exclusive_min=True, maximum=0.5, exclusive_max=True)
        if liquid_bridge is not None and not isinstance(liquid_bridge, LiquidBridge):
            raise TypeError(f"liquid_bridge{label} must be an openmmdem.LiquidBridge or None, got {liquid_bridge!r}")
        self.liquid_bridge = liquid_bridge

    @property
    def shear_modulus(self):
        """G = E / (2 (1 + nu)) in Pa, or None without E and nu."""
        if self.youngs_modulus is None or self.poisson_ratio is None:
            return None
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))

    def __repr__(self):
        label = f"{self.name!r}, " if self.name else ""
        return (f"Material({label}density={self.density}, restitution={self.restitution}, "
                f"friction={self.friction}, rolling_friction={self.rolling_friction}"
                + (f", youngs_modulus={self.youngs_modulus}" if self.youngs_modulus is not None else "")
                + (f", poisson_ratio={self.poisson_ratio}" if self.poisson_ratio is not None else "")
                + (f", liquid_bridge={self.liquid_bridge!r}" if self.liquid_bridge is not None else "") + ")")
