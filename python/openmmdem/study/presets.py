"""Parameters of the Mi-Pro study (Watson et al., Table 2 and section 3.5), in SI units.

``PAPER`` is Table 2 exactly plus the procedure of section 3.5.  ``QUICK`` is the default of
``openmmdem mipro``: the same particles, contact law, time step and speeds, made small enough to
finish in about two minutes on two cores (CPU platform).  What it trades away:

- 4,000 particles instead of 18,000, so the settled bed is about 1 cm deep (measured: median
  particle height 4 mm, 99 % below 11 mm) instead of about 3 cm: it lies below the 18 mm blade
  tops, so the blades plough through it rather than lift a deep bed over themselves, and the
  roping of the paper's bed is weaker (at 250 RPM the quick bed still climbs the wall, to ~2 cm);
- the jog turns one blade pitch (+120 deg, then -120 deg) at 60 RPM instead of a full turn each
  way: every point of the bed is still swept once by a blade in each direction;
- a 1 s main run (about four impeller turns at 250 RPM) instead of 10 s, so the paper's 5 s
  steady-state window is never reached: the analysis then averages over the whole run;
- a save every 5 ms instead of 1 ms (files about five times smaller) and a shorter settle
  (a looser kinetic-energy threshold and a 0.4 s limit).

Everything else (r, rho, e, mu, k, time step, 250 RPM) is Table 2's.  Time step: Table 2's
5.41e-6 s is C = 0.2 in Eq. 14 on the particle mass (the paper's text says C = 0.1; see
:func:`openmmdem.contact.timestep`); both presets use Table 2's value.
"""
import dataclasses
import math
from dataclasses import dataclass

from ..units import choice, count, quantity

__all__ = ["MiproParameters", "PAPER", "QUICK", "PRESETS", "TABLE2_KEYS", "preset"]

# Every Table 2 entry and the key it has in the parameters (and in summary.json / frames.h5).
TABLE2_KEYS = {
    "particle_radius": "Particle radius r_p (m)",
    "n_particles": "Number of particles",
    "friction_particle_particle": "Particle-particle friction coefficient",
    "friction_particle_geometry": "Particle-geometry friction coefficient",
    "particle_density": "Particle density rho_p (kg/m^3)",
    "restitution": "Coefficient of restitution e",
    "timestep": "Simulation time step (s)",
    "stiffness": "Spring constant k (N/m)",
    "rpm": "Impeller speed (RPM)",
}


@dataclass(frozen=True)
class MiproParameters:
    """One Mi-Pro run, SI units throughout (m, kg, s, N/m, RPM, degrees for the jog angle).

    Not in the paper: the rolling friction (0: the paper gives none), the fill, the mesh
    resolutions, the force paths and the liquid bridges of a wet bed (the paper's bed is dry).

    Parameters
    ----------
    name : str
        The preset's name ("paper", "quick").
    particle_radius : float
        Table 2: particle radius (m).
    n_particles : int
        Table 2: number of particles.
    friction_particle_particle, friction_particle_geometry : float
        Table 2: Coulomb friction coefficients (dimensionless).
    particle_density : float
        Table 2: particle density (kg/m^3).
    restitution : float
        Table 2: coefficient of restitution (dimensionless).
    timestep : float
        Table 2: time step (s).
    stiffness : float
        Table 2: normal spring constant (N/m).
    rpm : float
        Table 2: impeller speed (revolutions per minute, positive in the paper's sense).
    duration : float
        Section 3.5: length of the main run (s).
    save_every : float
        Time between saved frames (s).
    jog_rpm : float
        Speed of the jog that settles the bed around the blades (revolutions per minute).
    jog_angle_deg : float
        Angle of the jog each way (degrees).
    settle_speed : float
        The settle ends when the kinetic energy falls below 1/2 M settle_speed^2 (m/s), M the
        total particle mass, i.e. when the RMS speed is below it.
    settle_max : float
        Time limit of the settle (s; reaching it is a warning).
    settle_check : float
        How often the settle looks at the energy (s).
    rolling_friction : float
        Rolling friction coefficient (dimensionless).
    gravity : float
        Gravitational acceleration (m/s^2).
    bowl_triangles, impeller_triangles : int
        Triangle counts asked of the built-in meshes.
    fill_gap : float
        Fill lattice spacing as a multiple of the diameter (> 1).
    fill_jitter : float
        Random displacement of the fill as a fraction (0..1) of the free space in each lattice cell.
    fill_footprint : {"circle", "square"}
        Shape of the fill block in plan.
    seed : int
        Seed of the fill's jitter.
    normal_force : {"native", "custom"}
        "native": DemForce computes the same linear spring as the editable CustomNonbondedForce,
        "custom", in one pass and about 30x faster on Reference.
    wall_velocity : {"reference_point", "contact_point"}
        Where a moving element's velocity is taken (the paper: its reference point).
    damping : {"predicted", "half_step"}
        The velocity the dashpots are fed.
    bridge_volume : float
        A wet bed: liquid volume of each pendular bridge, between granules and with the walls (m^3; 0:
        dry, the paper's).
    surface_tension : float
        The binder's surface tension (N/m; default water's 0.072).
    contact_angle_deg : float
        The binder's contact angle on the granules (degrees, in [0, 90); default 0).
    liquid_viscosity : float
        The binder's dynamic viscosity for the bridges' viscous force (Pa s; 0: none).
    """
    name: str = "paper"
    # --- Table 2
    particle_radius: float = 1e-3
    n_particles: int = 18_000
    friction_particle_particle: float = 0.3
    friction_particle_geometry: float = 0.3
    particle_density: float = 1750.0
    restitution: float = 0.9
    timestep: float = 5.41e-6
    stiffness: float = 1e4
    rpm: float = 250.0
    # --- section 3.5
    duration: float = 10.0
    save_every: float = 1e-3
    jog_rpm: float = 60.0
    jog_angle_deg: float = 360.0
    settle_speed: float = 0.005
    settle_max: float = 2.0
    settle_check: float = 0.005
    # --- not given by the paper
    rolling_friction: float = 0.0
    gravity: float = 9.81
    bowl_triangles: int = 428
    impeller_triangles: int = 868
    fill_gap: float = 1.05
    fill_jitter: float = 0.5
    fill_footprint: str = "circle"
    seed: int = 0
    normal_force: str = "native"
    wall_velocity: str = "reference_point"
    damping: str = "predicted"
    bridge_volume: float = 0.0
    surface_tension: float = 0.072
    contact_angle_deg: float = 0.0
    liquid_viscosity: float = 0.0

    def __post_init__(self):
        # One rule for every input (openmmdem.units): counts are integers, quantities are numbers
        # or openmm.unit quantities; each field is stored as the plain SI value it checked.
        def put(key, value):
            object.__setattr__(self, key, value)

        for key, kind in (("particle_radius", "length"), ("particle_density", "density"),
                          ("timestep", "time"), ("stiffness", "stiffness"), ("save_every", "time"),
                          ("settle_check", "time"), ("gravity", "acceleration")):
            put(key, quantity(getattr(self, key), key, kind, positive=True))
        for key, kind in (("duration", "time"), ("settle_max", "time"), ("settle_speed", "velocity"),
                          ("friction_particle_particle", "dimensionless"),
                          ("friction_particle_geometry", "dimensionless"),
                          ("rolling_friction", "dimensionless"), ("jog_angle_deg", "dimensionless"),
                          ("jog_rpm", "rpm")):
            put(key, quantity(getattr(self, key), key, kind, minimum=0.0))
        put("rpm", quantity(self.rpm, "rpm", "rpm"))
        put("bridge_volume", quantity(self.bridge_volume, "bridge_volume", "volume", minimum=0.0))
        put("surface_tension", quantity(self.surface_tension, "surface_tension", "surface_tension", positive=True))
        put("contact_angle_deg", quantity(self.contact_angle_deg, "contact_angle_deg (degrees)", minimum=0.0,
                                          maximum=90.0, exclusive_max=True))
        put("liquid_viscosity", quantity(self.liquid_viscosity, "liquid_viscosity", "viscosity", minimum=0.0))
        put("restitution", quantity(self.restitution, "restitution", minimum=0.0, exclusive_min=True,
                                    maximum=1.0))
        put("n_particles", count(self.n_particles, "n_particles", minimum=1))
        put("seed", count(self.seed, "seed", minimum=0))
        for key in ("bowl_triangles", "impeller_triangles"):
            put(key, count(getattr(self, key), key, minimum=1))
        choice(self.damping, "damping", ("predicted", "half_step"))
        choice(self.wall_velocity, "wall_velocity", ("reference_point", "contact_point"))
        choice(self.normal_force, "normal_force", ("native", "custom"))
        if self.save_every < self.timestep:
            raise ValueError(f"save_every ({self.save_every} s) is shorter than the time step "
                             f"({self.timestep} s)")
        if self.duration > 0 and self.save_every > self.duration:
            raise ValueError(f"save_every ({self.save_every:g} s) is longer than the main run's duration "
                             f"({self.duration:g} s): the run would save only its first frame; save at "
                             f"most every {self.duration:g} s")

    # ------------------------------------------------------------------ derived
    @property
    def trades_away(self):
        """What these parameters give up against the paper's run (:data:`PAPER`), one phrase each,
        worked out from the values themselves (so ``--particles 800`` says 800)."""
        p = PAPER
        out = []
        if self.n_particles != p.n_particles:
            out.append(f"{self.n_particles:,} particles instead of {p.n_particles:,}"
                       + (" (a shallower bed)" if self.n_particles < p.n_particles else " (a deeper bed)"))
        for key in TABLE2_KEYS:
            if key not in ("n_particles", "rpm") and getattr(self, key) != getattr(p, key):
                out.append(f"{key.replace('_', ' ')} {getattr(self, key):g} instead of {getattr(p, key):g}")
        if self.bridge_volume > 0:
            out.append(f"a wet bed (liquid bridges of {self.bridge_volume:g} m^3, gamma {self.surface_tension:g} N/m, "
                       f"contact angle {self.contact_angle_deg:g} deg) instead of the paper's dry one")
        if self.rpm != p.rpm:
            out.append(f"{self.rpm:g} RPM instead of {p.rpm:g}")
        if (self.jog_angle_deg, self.jog_rpm) != (p.jog_angle_deg, p.jog_rpm):
            out.append(f"a jog of +-{self.jog_angle_deg:g} deg at {self.jog_rpm:g} RPM instead of "
                       f"+-{p.jog_angle_deg:g} deg at {p.jog_rpm:g} RPM")
        if self.duration != p.duration:
            late = " (the paper's steady-state window from 5 s on is not reached)" if self.duration < 5.0 else ""
            out.append(f"a {self.duration:g} s main run instead of {p.duration:g} s{late}")
        if self.save_every != p.save_every:
            out.append(f"a save every {self.save_every * 1e3:g} ms instead of {p.save_every * 1e3:g} ms")
        if (self.settle_speed, self.settle_max) != (p.settle_speed, p.settle_max):
            out.append(f"settle until the RMS speed is below {self.settle_speed:g} m/s or {self.settle_max:g} s "
                       f"(paper preset: {p.settle_speed:g} m/s, {p.settle_max:g} s)")
        return tuple(out)

    @property
    def liquid_bridge(self):
        """The granules' :class:`~openmmdem.LiquidBridge`, or None for a dry bed."""
        if self.bridge_volume <= 0:
            return None
        from ..bridges import LiquidBridge

        return LiquidBridge(self.bridge_volume, self.surface_tension, math.radians(self.contact_angle_deg),
                            self.liquid_viscosity)

    def steps(self, seconds):
        """Whole time steps in a duration (rounded).

        Parameters
        ----------
        seconds : float
            The duration (s).

        Returns
        -------
        int
            Steps of :attr:`timestep`.
        """
        return int(round(seconds / self.timestep))

    @property
    def save_steps(self):
        """Time steps between saves."""
        return max(1, self.steps(self.save_every))

    @property
    def n_saves(self):
        """Save points of the main run after its first (which is at t = 0)."""
        return int(round(self.duration / (self.save_steps * self.timestep)))

    @property
    def jog_steps(self):
        """Steps of each jog leg: the angle at ``jog_rpm`` (0 if either is 0)."""
        if self.jog_rpm == 0 or self.jog_angle_deg == 0:
            return 0
        return self.steps(self.jog_angle_deg / (360.0 * self.jog_rpm / 60.0))

    @property
    def particle_mass(self):
        """Mass of one particle (kg)."""
        return 4.0 / 3.0 * math.pi * self.particle_radius ** 3 * self.particle_density

    @property
    def C(self):
        """Eq. 14's C of the time step on the particle mass."""
        return self.timestep / math.sqrt(self.particle_mass / self.stiffness)

    def replace(self, **changes):
        """A copy with some values changed.

        Parameters
        ----------
        **changes
            Fields to change, in this class's units (None values are ignored: "keep the preset's").

        Returns
        -------
        MiproParameters
            The copy (checked).
        """
        changes = {k: v for k, v in changes.items() if v is not None}
        return dataclasses.replace(self, **changes)

    def to_dict(self):
        """Every field plus the derived step counts and C, as plain JSON.

        Returns
        -------
        dict
            The fields, with a ``units`` entry naming each one's unit.
        """
        d = dataclasses.asdict(self)
        d["trades_away"] = list(self.trades_away)
        d.update(save_every_steps=self.save_steps, jog_steps=self.jog_steps, n_saves=self.n_saves,
                 C=self.C, particle_mass=self.particle_mass)
        d["units"] = {"particle_radius": "m", "particle_density": "kg/m^3", "timestep": "s",
                      "stiffness": "N/m", "rpm": "rev/min", "duration": "s", "save_every": "s",
                      "jog_rpm": "rev/min", "jog_angle_deg": "deg", "settle_speed": "m/s",
                      "settle_max": "s", "settle_check": "s", "gravity": "m/s^2",
                      "particle_mass": "kg", "bridge_volume": "m^3", "surface_tension": "N/m",
                      "contact_angle_deg": "deg", "liquid_viscosity": "Pa s"}
        return d


PAPER = MiproParameters()

QUICK = MiproParameters(
    name="quick", n_particles=4_000, jog_angle_deg=120.0, duration=1.0, save_every=5e-3,
    settle_speed=0.02, settle_max=0.4)

PRESETS = {"paper": PAPER, "quick": QUICK}


def preset(name, **overrides):
    """A preset with some values changed.

    Parameters
    ----------
    name : {"quick", "paper"}
        The preset.
    **overrides
        Fields of :class:`MiproParameters` to change, in its units (None: keep the preset's).

    Returns
    -------
    MiproParameters
    """
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")
    return PRESETS[name].replace(**overrides)
