"""A DEM scene in SI units, turned into an OpenMM System with the terms the scene needs and no more."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import openmm

from . import contact
from .bridges import LiquidBridge
from .materials import Material
from .motion import Rotation
from .plugin import DemForce
from .units import InputTypeError, array, choice, quantity, to_openmm, vector

__all__ = ["Scene", "SceneMesh"]

_ROLLING_MODELS = {"contact_circle": DemForce.RollingContactCircle, "fixed_arm": DemForce.RollingFixedArm}
_NORMAL_FORCE = ("custom", "native")
_WALL_VELOCITY = ("reference_point", "contact_point")
_CONTACT_MODELS = {"linear": DemForce.ContactLinear, "hertz_mindlin": DemForce.ContactHertzMindlin}
DEFAULT_STIFFNESS = 1e4   # N/m, Table 2's k

# Energy of the elastic normal spring between particles; k is a global parameter so a script can
# change it, and the law itself is one expression a user can replace (e.g. a Hertzian one).
SPRING_ENERGY = "0.5*dem_k*delta^2*step(delta); delta = radius1 + radius2 - r"
# The same for the Hertz-Mindlin model: 8/15 E* sqrt(R*) delta^(5/2), with c = (1 - nu^2)/E per particle.
HERTZ_SPRING_ENERGY = ("(8/15)/(c1 + c2)*sqrt(radius1*radius2/(radius1 + radius2))*delta^2.5*step(delta); "
                       "delta = radius1 + radius2 - r")


# The variables of a normal law and their SI kinds (the user writes SI; the engine evaluates OpenMM units).
_LAW_VARIABLES = {"delta": "length", "ddelta": "velocity", "R": "length", "E": "pressure", "G": "pressure",
                  "m": "mass", "e": None, "beta": None}


def _normal_law_in_openmm_units(expression):
    """The user's SI normal law as the engine evaluates it: each variable given in SI from the engine's
    OpenMM-unit value, and the force returned in kJ/mol/nm."""
    import re

    pattern = re.compile(r"(?<![\w.])(" + "|".join(sorted(_LAW_VARIABLES, key=len, reverse=True)) + r")(?!\w)")
    body = pattern.sub(lambda match: "dem_si_" + match.group(1), expression)
    definitions = []
    for name, kind in _LAW_VARIABLES.items():
        scale = 1.0 if kind is None else 1.0 / to_openmm(1.0, kind)
        definitions.append(f"dem_si_{name} = {name}*{scale!r}")
    return f"{to_openmm(1.0, 'force')!r}*({body}); " + "; ".join(definitions)


def _bridge_in_openmm_units(bridge):
    """(volume, surface tension, contact angle, viscosity) of a LiquidBridge as DemForce takes them."""
    return (to_openmm(bridge.volume, "volume"), to_openmm(bridge.surface_tension, "surface_tension"),
            bridge.contact_angle, to_openmm(bridge.viscosity, "viscosity"))


def _array3(name, values, n, kind):
    """An (n, 3) SI array of per-particle vectors (one 3-vector is taken as one particle)."""
    try:
        single = np.shape(getattr(values, "_value", values)) == (3,)
    except ValueError:  # ragged: array() says so
        single = False
    if n in (None, 1) and single:
        return array(values, name, kind, shape=(3,), row="component").reshape(1, 3)
    return array(values, name, kind, shape=(n, 3), row="particle")


@dataclass
class SceneMesh:
    """One triangle-mesh wall of a :class:`Scene` (an entry of ``Scene.meshes``).

    Attributes
    ----------
    mesh : trimesh.Trimesh
        The triangles at their reference position (angle 0), vertices in metres.
    material : Material
        The wall's material.
    motion : Rotation or None
        Its prescribed motion (None: static).
    stiffness : float or None
        Its own normal spring constant in N/m (None: the scene's).
    name : str
        Its label in messages and output files.
    """
    mesh: object
    material: Material
    motion: Rotation | None
    stiffness: float | None
    name: str


class Scene:
    """Particles, materials and meshes of a DEM simulation, in SI units.

    Parameters
    ----------
    stiffness : float, optional
        Normal spring constant k in N/m of the linear model (default 1e4, Table 2's), for particle pairs
        and (unless a mesh sets its own) walls.  Not with ``contact_model="hertz_mindlin"``, whose
        stiffness comes from the materials' E and nu.
    gravity : 3-vector
        Body acceleration in m/s^2 (y is vertical: (0, -9.81, 0)).
    tangential_stiffness : float, optional
        k_t in N/m; default 2/7 k (the ratio that makes tangential and normal oscillations of a solid
        sphere share one period).
    tangential_damping_ratio : float
        Tangential dashpot as a fraction of the normal one (default 0: a pure spring-slider, as the paper).
    rolling_model : {"contact_circle", "fixed_arm"}
        Lever of the rolling-friction torque; see :class:`Material`.
    normal_force : {"native", "custom"}
        Who computes the particle-particle elastic spring.  "native" (default): DemForce, in the same
        pass and neighbour search as the other terms, in double precision on every platform.
        "custom": a ``CustomNonbondedForce`` with the law as one editable expression (``SPRING_ENERGY``),
        for users who want another elastic law; it costs OpenMM's own neighbour search and pair loop on
        top of everything else and is single precision on the CPU platform.  Measured
        (examples/benchmark.py, 18,000 particles in the stirred Mi-Pro bed, CPU platform, 2 threads):
        native 2.0e7-2.5e7 particle-steps/s, custom 5.7e6-6.9e6 (OpenMM's CustomNonbondedForce alone
        costs more than the whole native step); on Reference the custom path is about 30x slower.
    neighbor_list_factor : float
        The paper's k_ab: neighbour lists hold pairs closer than k_ab * 2 r_max (default 1.5).
    wall_velocity : {"reference_point", "contact_point"}
        Where a moving element's velocity is taken (the paper: its reference point).
    contact_model : {"linear", "hertz_mindlin"}
        "linear" (default, the paper's): spring k, the Eq. 12 dashpot, a linear spring-slider.
        "hertz_mindlin" (EDEM's and LIGGGHTS' default): F_n = 4/3 E* sqrt(R*) delta^(3/2) with the dashpot
        -2 sqrt(5/6) beta sqrt(S_n m*) d(delta)/dt, S_n = 2 E* sqrt(R* delta), and Mindlin's tangential
        spring k_t = 8 G* sqrt(R* delta) with the dashpot -2 sqrt(5/6) beta sqrt(k_t m*) v_t, from each
        material's ``youngs_modulus`` and ``poisson_ratio`` (every material needs both).  Its default time
        step is 0.2 of the Rayleigh step (:func:`openmmdem.contact.rayleigh_timestep`).
    normal_law : str, optional
        The whole normal force in N (elastic and damping), positive repulsive, as an expression of
        ``delta`` (overlap, m), ``ddelta`` (d delta/dt, m/s, positive approaching), ``R`` (effective
        radius, m), ``E`` and ``G`` (E*, G*, Pa), ``m`` (effective mass, kg), ``e`` (restitution) and
        ``beta`` (ln e / sqrt(ln^2 e + pi^2)), in OpenMM's expression syntax, e.g. Hertz's elastic force
        ``"4/3*E*sqrt(R)*delta^1.5"``.  The ``contact_model`` still gives the tangential and rolling laws,
        and the Coulomb and rolling limits use this law's compressive value.  Evaluated inside the
        engine's contact passes (not with ``normal_force="custom"``).
    """

    def __init__(self, stiffness=None, gravity=(0.0, -9.81, 0.0), tangential_stiffness=None,
                 tangential_damping_ratio=0.0, rolling_model="contact_circle", normal_force="native",
                 neighbor_list_factor=1.5, wall_velocity="reference_point", contact_model="linear",
                 normal_law=None):
        self.contact_model = choice(contact_model, "contact_model", tuple(_CONTACT_MODELS))
        hertz = contact_model == "hertz_mindlin"
        for label, value in (("stiffness", stiffness), ("tangential_stiffness", tangential_stiffness)):
            if hertz and value is not None:
                raise ValueError(f"{label}={value!r} was given, but with contact_model='hertz_mindlin' the contact "
                                 f"stiffness comes from the materials' youngs_modulus and poisson_ratio")
        if hertz and tangential_damping_ratio:
            raise ValueError(f"tangential_damping_ratio={tangential_damping_ratio!r} was given, but with "
                             f"contact_model='hertz_mindlin' the tangential dashpot comes from the restitution")
        if stiffness is None:
            stiffness = None if hertz else DEFAULT_STIFFNESS
        else:
            stiffness = quantity(stiffness, "stiffness", "stiffness", positive=True)
        self.stiffness = stiffness
        self.gravity = vector(gravity, "gravity", "acceleration")
        if tangential_stiffness is not None:
            tangential_stiffness = quantity(tangential_stiffness, "tangential_stiffness", "stiffness",
                                            positive=True)
        self.tangential_stiffness = tangential_stiffness
        self.tangential_damping_ratio = quantity(tangential_damping_ratio, "tangential_damping_ratio",
                                                 minimum=0.0)
        self.rolling_model = choice(rolling_model, "rolling_model", sorted(_ROLLING_MODELS))
        self.normal_force = choice(normal_force, "normal_force", _NORMAL_FORCE)
        self.neighbor_list_factor = quantity(neighbor_list_factor, "neighbor_list_factor (k_ab)",
                                             minimum=1.0, exclusive_min=True)
        self.wall_velocity = choice(wall_velocity, "wall_velocity", _WALL_VELOCITY)
        if normal_law is not None:
            if not isinstance(normal_law, str):
                raise InputTypeError(f"normal_law must be an expression string, got {normal_law!r}")
            if not normal_law.strip():
                raise ValueError(f"normal_law must be a non-empty expression string, got {normal_law!r}")
            if normal_force == "custom":
                raise ValueError(f"normal_law={normal_law!r} is the whole normal force, computed by the engine; it "
                                 f"cannot be combined with normal_force='custom' (a CustomNonbondedForce spring)")
            try:
                DemForce().setNormalLaw(_normal_law_in_openmm_units(normal_law))
            except openmm.OpenMMException as e:
                raise ValueError(f"normal_law {normal_law!r}: {str(e).split(': ', 1)[-1]}") from None
        self.normal_law = normal_law
        self.materials = []
        self._pairs = {}
        self._positions, self._radii, self._material_ids = [], [], []
        self._velocities, self._spins = [], []
        self._fixed = []
        self._pair_bridges = {}
        self.meshes = []  # SceneMesh entries, in the order of add_mesh

    # ------------------------------------------------------------------ contents
    def _material_index(self, material):
        if not isinstance(material, Material):
            raise TypeError(f"material must be an openmmdem.Material, got {type(material).__name__}")
        for i, m in enumerate(self.materials):
            if m is material:
                return i
        if self.contact_model == "hertz_mindlin" and (material.youngs_modulus is None or material.poisson_ratio is None):
            label = repr(material.name) if material.name else repr(material)
            raise ValueError(f"material {label} has no youngs_modulus and poisson_ratio, which "
                             f"contact_model='hertz_mindlin' needs: Material(..., youngs_modulus=E, poisson_ratio=nu)")
        self.materials.append(material)
        return len(self.materials) - 1

    def add_particles(self, positions, radius, material, velocities=None, angular_velocities=None, fixed=False):
        """Add spheres of one material.

        Parameters
        ----------
        positions : array_like, shape (N, 3)
            Centres in m (or an ``openmm.unit`` length quantity).
        radius : float or array_like, shape (N,)
            Radii in m, one for all or one each.
        material : Material
            Their material.
        velocities : array_like, shape (N, 3), optional
            Initial velocities in m/s (default at rest).
        angular_velocities : array_like, shape (N, 3), optional
            Initial spins in rad/s (default none).
        fixed : bool
            True: the spheres take forces but never move or turn (a rough wall, a fixed bed, a sphere
            held in place).  They have mass 0 in the OpenMM System (OpenMM's fixed particle); a contact
            with one uses the moving particle's mass as its effective mass, as a wall does, and two fixed
            spheres never interact.  Their contacts do not load the meshes.

        Returns
        -------
        numpy.ndarray of int, shape (N,)
            The new particles' indices.
        """
        positions = _array3("positions", positions, None, "length")
        n = positions.shape[0]
        if np.ndim(getattr(radius, "_value", radius)) == 0:
            radius = np.full(n, quantity(radius, "radius", "length", positive=True))
        else:
            try:
                shape = np.shape(getattr(radius, "_value", radius))
            except ValueError:  # ragged
                shape = "ragged"
            if shape != (n,):
                raise ValueError(f"radius must be a scalar or have shape ({n},), got {shape}")
            radius = array(radius, "radius", "length", shape=(n,), row="particle")
        bad = np.flatnonzero(~(radius > 0))
        if bad.size:
            raise ValueError(f"radius of particle {int(bad[0])} must be positive, got {radius[bad[0]]}")
        if not isinstance(fixed, (bool, np.bool_)):
            raise InputTypeError(f"fixed must be True or False, got {fixed!r}")
        if fixed and (velocities is not None or angular_velocities is not None):
            raise ValueError("fixed particles do not move: give them no velocities or angular_velocities")
        mat = self._material_index(material)
        v = np.zeros((n, 3)) if velocities is None else _array3("velocities", velocities, n, "velocity")
        w = np.zeros((n, 3)) if angular_velocities is None else _array3(
            "angular_velocities", angular_velocities, n, "angular_velocity")
        start = self.num_particles
        self._positions.append(positions)
        self._radii.append(radius)
        self._material_ids.append(np.full(n, mat, dtype=int))
        self._velocities.append(v)
        self._spins.append(w)
        self._fixed.append(np.full(n, bool(fixed)))
        return np.arange(start, start + n)

    def set_pair(self, material1, material2, restitution=None, friction=None, rolling_friction=None,
                 liquid_bridge=None):
        """Override the contact parameters between two materials.

        Parameters
        ----------
        material1, material2 : Material
            The pair (either order).
        restitution : float, optional
            Coefficient of restitution e in (0, 1] of their contacts.
        friction : float, optional
            Sliding friction coefficient mu (dimensionless).
        rolling_friction : float, optional
            Rolling friction coefficient (dimensionless, see :class:`Material`).
        liquid_bridge : LiquidBridge or False, optional
            The liquid bridge between them (False: none, whatever the materials carry).

        Unset values are the geometric means of the two materials' own; an unset bridge follows the
        materials' (see :class:`Material`).
        """
        a, b = self._material_index(material1), self._material_index(material2)
        if liquid_bridge is not None:
            if liquid_bridge is not False and not isinstance(liquid_bridge, LiquidBridge):
                raise TypeError(f"liquid_bridge must be an openmmdem.LiquidBridge, False (no bridge) or None, "
                                f"got {liquid_bridge!r}")
            self._pair_bridges[(min(a, b), max(a, b))] = liquid_bridge
        if restitution is None and friction is None and rolling_friction is None and liquid_bridge is not None:
            return
        base = [math.sqrt(getattr(material1, f) * getattr(material2, f))
                for f in ("restitution", "friction", "rolling_friction")]
        values = [base[k] if v is None else quantity(v, label)
                  for k, (label, v) in enumerate((("restitution", restitution), ("friction", friction),
                                                  ("rolling_friction", rolling_friction)))]
        Material(restitution=values[0], friction=values[1], rolling_friction=values[2])  # validates
        self._pairs[(min(a, b), max(a, b))] = tuple(values)

    def add_mesh(self, mesh, material, motion=None, stiffness=None, name=None, check=True):
        """Add a triangle-mesh wall.

        Parameters
        ----------
        mesh : trimesh.Trimesh or str or Path
            The triangles, or a file trimesh reads (STL, OBJ, PLY), vertices in metres.
        material : Material
            The wall's material.
        motion : Rotation, optional
            Its prescribed motion (default None: static).
        stiffness : float, optional
            Its own normal spring constant in N/m (default: the scene's).
        name : str, optional
            Its label in messages and output files (default "mesh <index>").
        check : bool
            Run the mesh test first: errors for degenerate, duplicate or flipped triangles, a
            warning for an open mesh.

        Returns
        -------
        int
            The mesh's index (for ``Simulation.set_rpm`` and ``mesh_angle``); the entry itself is
            ``scene.meshes[index]``, a :class:`SceneMesh`.
        """
        from .geometry import check_mesh, load_mesh

        mesh = load_mesh(mesh)
        label = name or f"mesh {len(self.meshes)}"
        if check:
            check_mesh(mesh, name=label)
        if motion is not None and not isinstance(motion, Rotation):
            raise TypeError(f"motion must be None or an openmmdem.Rotation, got {type(motion).__name__}")
        if stiffness is not None:
            if self.contact_model == "hertz_mindlin":
                raise ValueError(f"stiffness={stiffness!r} was given for {label}, but with contact_model='hertz_mindlin' "
                                 f"a wall's stiffness comes from its material's youngs_modulus and poisson_ratio")
            stiffness = quantity(stiffness, "mesh stiffness", "stiffness", positive=True)
        self._material_index(material)
        self.meshes.append(SceneMesh(mesh=mesh, material=material, motion=motion, stiffness=stiffness,
                                     name=label))
        return len(self.meshes) - 1

    # ------------------------------------------------------------------ arrays
    @property
    def num_particles(self):
        """Number of particles added so far."""
        return int(sum(len(r) for r in self._radii))

    def _cat(self, parts, shape):
        return np.concatenate(parts) if parts else np.zeros(shape)

    @property
    def positions(self):
        """Initial centres, (N, 3) m."""
        return self._cat(self._positions, (0, 3))

    @property
    def velocities(self):
        """Initial velocities, (N, 3) m/s."""
        return self._cat(self._velocities, (0, 3))

    @property
    def angular_velocities(self):
        """Initial spins, (N, 3) rad/s."""
        return self._cat(self._spins, (0, 3))

    @property
    def radii(self):
        """Radii, (N,) m."""
        return self._cat(self._radii, (0,))

    @property
    def fixed(self):
        """Which particles are fixed (``add_particles(..., fixed=True)``), (N,) bool."""
        return self._cat(self._fixed, (0,)).astype(bool)

    @property
    def has_liquid_bridges(self):
        """Whether any material or pair of materials carries a liquid bridge."""
        return any(m.liquid_bridge is not None for m in self.materials) or any(
            b is not False for b in self._pair_bridges.values())

    @property
    def material_indices(self):
        """Each particle's index into :attr:`materials`, (N,) int."""
        return self._cat(self._material_ids, (0,)).astype(int)

    @property
    def masses(self):
        """Particle masses in kg."""
        dens = np.array([m.density for m in self.materials])
        return contact.sphere_mass(self.radii, dens[self.material_indices]) if self.num_particles else np.zeros(0)

    def expected_impact_speed(self):
        """The largest normal speed a contact is expected to see, for the Hertz stability guard.

        Returns
        -------
        float
            The fastest of the fastest mesh node (Eq. 7's tip speed), the fastest initial particle and a
            free fall through the scene's height (m/s).
        """
        speeds = [0.0]
        for entry in self.meshes:
            motion = entry.motion
            if motion is not None:
                v = np.asarray(entry.mesh.vertices, float) - motion.origin
                radial = v - np.outer(v @ motion.axis, motion.axis)
                speeds.append(contact.tip_speed(abs(motion.rpm), float(np.max(np.linalg.norm(radial, axis=1)))))
        if self.num_particles:
            speeds.append(float(np.max(np.linalg.norm(self.velocities, axis=1))))
            points = [self.positions] + [np.asarray(e.mesh.vertices, float) for e in self.meshes]
            g = float(np.linalg.norm(self.gravity))
            if g > 0:
                heights = np.concatenate(points) @ (self.gravity / g)
                speeds.append(math.sqrt(2.0 * g * float(np.ptp(heights))))
        return max(speeds)

    def _hertz_extremes(self):
        """(smallest m*, smallest R*, largest E*) of particle pairs, and the same against walls."""
        r, m = self.radii, self.masses
        particle_materials = sorted(set(self.material_indices.tolist()))
        wall_materials = sorted({self._material_index(e.material) for e in self.meshes})

        def largest_modulus(others):
            return max(contact.effective_youngs_modulus(self.materials[a].youngs_modulus, self.materials[a].poisson_ratio,
                                                        self.materials[b].youngs_modulus, self.materials[b].poisson_ratio)
                       for a in particle_materials for b in others)
        pair = (float(np.min(m)) / 2.0, float(np.min(r)) / 2.0, largest_modulus(particle_materials))
        wall = (float(np.min(m)), float(np.min(r)), largest_modulus(wall_materials)) if wall_materials else None
        return pair, wall

    def critical_timestep(self, impact_speed=None):
        """Eq. 13 for the stiffest contact of the scene: 2 sqrt(m*/k).

        m* is the smallest effective mass (half the lightest particle between particles, the lightest
        particle against a wall).  With the Hertz-Mindlin model the stiffness grows with the overlap: k is
        then the contact's stiffness at the largest overlap of an impact at ``impact_speed``, with the
        smallest m* and R* and the largest E*.

        Parameters
        ----------
        impact_speed : float, optional
            Impact speed (m/s) for the Hertz-Mindlin stiffness (default :meth:`expected_impact_speed`).

        Returns
        -------
        float
            The critical step (s; inf for a single particle with nothing to touch).

        Raises
        ------
        ValueError
            For a scene without particles.
        """
        if self.num_particles == 0:
            raise ValueError("the scene has no particles")
        if self.num_particles == 1 and not self.meshes:
            return math.inf   # nothing to touch
        if self.contact_model == "hertz_mindlin":
            v = self.expected_impact_speed() if impact_speed is None else quantity(
                impact_speed, "impact_speed", "velocity", positive=True)
            if v <= 0.0:
                return math.inf  # nothing moves
            pair, wall = self._hertz_extremes()
            limits = [contact.hertz_critical_timestep(*pair, v)] if self.num_particles > 1 else []
            if wall is not None:
                limits.append(contact.hertz_critical_timestep(*wall, v))
            return min(limits)
        m = float(np.min(self.masses))
        limits = [contact.critical_timestep(m / 2.0, self.stiffness)] if self.num_particles > 1 else []
        for entry in self.meshes:
            limits.append(contact.critical_timestep(m, entry.stiffness or self.stiffness))
        return min(limits)

    def default_timestep(self, C=0.1, rayleigh_fraction=0.2):
        """Eq. 14 with the lightest particle and the stiffest spring: C sqrt(m/k).

        Parameters
        ----------
        C : float, optional
            Eq. 14's factor (0.1, the paper's text).
        rayleigh_fraction : float, optional
            With the Hertz-Mindlin model: this fraction of the smallest particle Rayleigh step instead.

        Returns
        -------
        float
            The step (s).

        Raises
        ------
        ValueError
            For a scene without particles.
        """
        if self.num_particles == 0:
            raise ValueError("the scene has no particles")
        if self.contact_model == "hertz_mindlin":
            fraction = quantity(rayleigh_fraction, "rayleigh_fraction", positive=True)
            steps = [contact.rayleigh_timestep(float(np.min(self.radii[self.material_indices == a])), mat.density,
                                               mat.youngs_modulus, mat.poisson_ratio)
                     for a, mat in enumerate(self.materials) if np.any(self.material_indices == a)]
            return fraction * min(steps)
        k = max([self.stiffness] + [e.stiffness or self.stiffness for e in self.meshes])
        return contact.timestep(float(np.min(self.masses)), k, C)

    def description(self):
        """What makes this scene this scene, for refusing a checkpoint of another one.

        The contact coefficients (restitution, friction) are left out: a script may change them between
        steps (``DemForce.updateParametersInContext``) and continue from a checkpoint.

        Returns
        -------
        dict
            ``text`` (a line for messages) and ``digest`` (a hash of every particle's radius, material
            and mass, and of the meshes' triangles; equal for equal scenes).
        """
        import hashlib

        h = hashlib.sha256()
        for arr in (self.radii, self.material_indices):
            h.update(np.ascontiguousarray(arr, dtype=float).tobytes())
        h.update(repr([m.density for m in self.materials]).encode())
        for entry in self.meshes:
            h.update(np.ascontiguousarray(entry.mesh.vertices, dtype=float).tobytes())
            h.update(np.ascontiguousarray(entry.mesh.faces, dtype=np.int64).tobytes())
        r = self.radii
        radii = (f"radius {r[0]:.6g} m" if len(r) and np.all(r == r[0]) else
                 f"radii {r.min():.6g}-{r.max():.6g} m" if len(r) else "no radii")
        materials = ", ".join(f"{m.name or i}: {m.density:g} kg/m^3" for i, m in enumerate(self.materials))
        meshes = ", ".join(f"{e.name} ({len(e.mesh.faces)} triangles)" for e in self.meshes) or "none"
        digest = h.hexdigest()[:16]
        return {"digest": digest,
                "text": f"{self.num_particles} particles ({radii}), materials [{materials}], meshes [{meshes}], "
                        f"digest {digest}"}

    # ------------------------------------------------------------------ OpenMM objects
    def create_system(self):
        """Build the OpenMM objects of this scene.

        Returns
        -------
        tuple of (openmm.System, DemForce, openmm.CustomNonbondedForce or None)
            The System (masses in Da), its ``DemForce``, and the ``CustomNonbondedForce`` carrying
            the elastic normal spring (None with ``normal_force="native"``).
        """
        n = self.num_particles
        if n == 0:
            raise ValueError("the scene has no particles: add some with add_particles() first")
        radii_nm = to_openmm(self.radii, "length")
        masses_da = to_openmm(self.masses, "mass")
        k = to_openmm(self.stiffness if self.stiffness is not None else DEFAULT_STIFFNESS, "stiffness")
        system = openmm.System()
        # a fixed particle has mass 0 (OpenMM's convention: integrators never move it)
        for m, fixed in zip(masses_da, self.fixed):
            system.addParticle(0.0 if fixed else float(m))
        dem = DemForce(k)
        if self.tangential_stiffness is not None:
            dem.setTangentialStiffness(to_openmm(self.tangential_stiffness, "stiffness"))
        dem.setTangentialDampingRatio(self.tangential_damping_ratio)
        dem.setRollingModel(_ROLLING_MODELS[self.rolling_model])
        dem.setNeighborListFactor(self.neighbor_list_factor)
        dem.setWallVelocityAtContactPoint(self.wall_velocity == "contact_point")
        dem.setIncludeNormalSpring(self.normal_force == "native")
        dem.setContactModel(_CONTACT_MODELS[self.contact_model])
        if self.normal_law is not None:
            dem.setNormalLaw(_normal_law_in_openmm_units(self.normal_law))
        for mat in self.materials:
            index = dem.addMaterial(mat.restitution, mat.friction, mat.rolling_friction)
            if mat.youngs_modulus is not None and mat.poisson_ratio is not None:
                dem.setMaterialElasticity(index, to_openmm(mat.youngs_modulus, "pressure"), mat.poisson_ratio)
        for (a, b), (e, mu, mur) in self._pairs.items():
            dem.setPairParameters(a, b, e, mu, mur)
        for index, mat in enumerate(self.materials):
            if mat.liquid_bridge is not None:
                dem.setMaterialLiquidBridge(index, *_bridge_in_openmm_units(mat.liquid_bridge))
        for (a, b), bridge in self._pair_bridges.items():
            dem.setPairLiquidBridge(a, b, *(_bridge_in_openmm_units(bridge) if bridge is not False else (0.0, 0.0, 0.0, 0.0)))
        for r, mat in zip(radii_nm, self.material_indices):
            dem.addParticle(float(r), int(mat))
        for entry in self.meshes:
            mesh = entry.mesh
            stiffness = to_openmm(entry.stiffness, "stiffness") if entry.stiffness else 0.0
            index = dem.addMeshFlat(to_openmm(np.asarray(mesh.vertices, float), "length").ravel().tolist(),
                                    np.asarray(mesh.faces, dtype=float).ravel().tolist(),
                                    self._material_index(entry.material), stiffness)
            motion = entry.motion
            if motion is not None:
                o = to_openmm(motion.origin, "length")
                dem.setMeshRotationXYZ(index, *o.tolist(), *motion.engine_axis.tolist(), motion.rpm)
        system.addForce(dem)
        spring = None
        if self.normal_force == "custom":
            hertz = self.contact_model == "hertz_mindlin"
            spring = openmm.CustomNonbondedForce(HERTZ_SPRING_ENERGY if hertz else SPRING_ENERGY)
            spring.setName("DemNormalSpring")
            spring.addPerParticleParameter("radius")
            if hertz:
                # the engine's Hertz law, for the limits, is the derivative of this energy
                spring.addPerParticleParameter("c")
                c = [(1.0 - m.poisson_ratio**2) / to_openmm(m.youngs_modulus, "pressure") for m in self.materials]
                for r, mat in zip(radii_nm, self.material_indices):
                    spring.addParticle([float(r), c[mat]])
            else:
                spring.addGlobalParameter("dem_k", k)
                for r in radii_nm:
                    spring.addParticle([float(r)])
            spring.setNonbondedMethod(openmm.CustomNonbondedForce.CutoffNonPeriodic)
            spring.setCutoffDistance(2.0 * float(np.max(radii_nm)))
            system.addForce(spring)
        return system, dem, spring

    def simulation(self, timestep=None, platform="Reference", threads=None, C=0.1, damping="predicted",
                   properties=None, impact_speed=None, check_placement=True):
        """Build the System and a Context.

        Parameters
        ----------
        timestep : float, optional
            Time step (s), or None for Eq. 14 with ``C`` on the lightest particle and the stiffest
            spring.  A step above Eq. 13's critical step is an error.
        platform : str, optional
            An OpenMM platform name ("Reference", "CPU"); always named, never guessed.
        threads : int, optional
            CPU threads (CPU platform).
        C : float, optional
            Eq. 14's factor (0.1, the paper's text).
        damping : {"predicted", "half_step"}, optional
            The velocity the dashpots are fed.
        properties : dict, optional
            Further OpenMM platform properties.
        impact_speed : float, optional
            The largest impact speed (m/s) the Hertz-Mindlin stability guard assumes (default
            :meth:`expected_impact_speed`).
        check_placement : bool, optional
            Refuse coincident particles and centres inside a closed solid mesh, and warn about initial
            overlaps (default).  False skips this, for a script that moves the walls or the particles
            before the first step.

        Returns
        -------
        Simulation
            Ready to step.
        """
        from .simulation import Simulation

        return Simulation(self, timestep=timestep, platform=platform, threads=threads, C=C, damping=damping,
                          properties=properties, impact_speed=impact_speed, check_placement=check_placement)
