"""A DEM scene in SI units, turned into an OpenMM System with the terms the scene needs and no more."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import openmm

from . import contact
from .materials import Material
from .motion import Rotation
from .plugin import DemForce
from .units import array, choice, quantity, to_openmm, vector

__all__ = ["Scene", "SceneMesh"]

_ROLLING_MODELS = {"contact_circle": DemForce.RollingContactCircle, "fixed_arm": DemForce.RollingFixedArm}
_NORMAL_FORCE = ("custom", "native")
_WALL_VELOCITY = ("reference_point", "contact_point")

# Energy of the elastic normal spring between particles; k is a global parameter so a script can
# change it, and the law itself is one expression a user can replace (e.g. a Hertzian one).
SPRING_ENERGY = "0.5*dem_k*delta^2*step(delta); delta = radius1 + radius2 - r"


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
    stiffness : float
        Normal spring constant k in N/m (Table 2: 1e4), for particle pairs and (unless a mesh sets its
        own) walls.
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
    """

    def __init__(self, stiffness=1e4, gravity=(0.0, -9.81, 0.0), tangential_stiffness=None,
                 tangential_damping_ratio=0.0, rolling_model="contact_circle", normal_force="native",
                 neighbor_list_factor=1.5, wall_velocity="reference_point"):
        self.stiffness = quantity(stiffness, "stiffness", "stiffness", positive=True)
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
        self.materials = []
        self._pairs = {}
        self._positions, self._radii, self._material_ids = [], [], []
        self._velocities, self._spins = [], []
        self.meshes = []  # SceneMesh entries, in the order of add_mesh

    # ------------------------------------------------------------------ contents
    def _material_index(self, material):
        if not isinstance(material, Material):
            raise TypeError(f"material must be an openmmdem.Material, got {type(material).__name__}")
        for i, m in enumerate(self.materials):
            if m is material:
                return i
        self.materials.append(material)
        return len(self.materials) - 1

    def add_particles(self, positions, radius, material, velocities=None, angular_velocities=None):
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
        return np.arange(start, start + n)

    def set_pair(self, material1, material2, restitution=None, friction=None, rolling_friction=None):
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

        Unset values are the geometric means of the two materials' own.
        """
        a, b = self._material_index(material1), self._material_index(material2)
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
    def material_indices(self):
        """Each particle's index into :attr:`materials`, (N,) int."""
        return self._cat(self._material_ids, (0,)).astype(int)

    @property
    def masses(self):
        """Particle masses in kg."""
        dens = np.array([m.density for m in self.materials])
        return contact.sphere_mass(self.radii, dens[self.material_indices]) if self.num_particles else np.zeros(0)

    def critical_timestep(self):
        """Eq. 13's critical time step of the stiffest contact the scene can have.

        Returns
        -------
        float
            2 sqrt(m*/k) in s, m* the smallest effective mass (half the lightest particle between
            particles, the lightest particle against a wall); ``inf`` for one particle and no walls.
        """
        if self.num_particles == 0:
            raise ValueError("the scene has no particles")
        if self.num_particles == 1 and not self.meshes:
            return math.inf   # nothing to touch
        m = float(np.min(self.masses))
        limits = [contact.critical_timestep(m / 2.0, self.stiffness)] if self.num_particles > 1 else []
        for entry in self.meshes:
            limits.append(contact.critical_timestep(m, entry.stiffness or self.stiffness))
        return min(limits)

    def default_timestep(self, C=0.1):
        """Eq. 14's time step for the lightest particle and the stiffest spring.

        Parameters
        ----------
        C : float
            The dimensionless factor (default 0.1, the paper's text; Table 2's step is C = 0.2).

        Returns
        -------
        float
            C sqrt(m/k) in s.
        """
        if self.num_particles == 0:
            raise ValueError("the scene has no particles")
        k = max([self.stiffness] + [e.stiffness or self.stiffness for e in self.meshes])
        return contact.timestep(float(np.min(self.masses)), k, C)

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
        k = to_openmm(self.stiffness, "stiffness")
        system = openmm.System()
        for m in masses_da:
            system.addParticle(float(m))
        dem = DemForce(k)
        if self.tangential_stiffness is not None:
            dem.setTangentialStiffness(to_openmm(self.tangential_stiffness, "stiffness"))
        dem.setTangentialDampingRatio(self.tangential_damping_ratio)
        dem.setRollingModel(_ROLLING_MODELS[self.rolling_model])
        dem.setNeighborListFactor(self.neighbor_list_factor)
        dem.setWallVelocityAtContactPoint(self.wall_velocity == "contact_point")
        dem.setIncludeNormalSpring(self.normal_force == "native")
        for mat in self.materials:
            dem.addMaterial(mat.restitution, mat.friction, mat.rolling_friction)
        for (a, b), (e, mu, mur) in self._pairs.items():
            dem.setPairParameters(a, b, e, mu, mur)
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
            spring = openmm.CustomNonbondedForce(SPRING_ENERGY)
            spring.setName("DemNormalSpring")
            spring.addGlobalParameter("dem_k", k)
            spring.addPerParticleParameter("radius")
            for r in radii_nm:
                spring.addParticle([float(r)])
            spring.setNonbondedMethod(openmm.CustomNonbondedForce.CutoffNonPeriodic)
            spring.setCutoffDistance(2.0 * float(np.max(radii_nm)))
            system.addForce(spring)
        return system, dem, spring

    def simulation(self, timestep=None, platform="Reference", threads=None, C=0.1, damping="predicted",
                   properties=None):
        """Build the System and a Context.

        Parameters
        ----------
        timestep : float, optional
            Time step in s; None: Eq. 14 with ``C`` on the lightest particle and the stiffest spring.
            A step above Eq. 13's critical step is an error.
        platform : {"Reference", "CPU"}
            The OpenMM platform (those with openmmdem kernels); always named, never guessed.
        threads : int, optional
            CPU threads (CPU platform only; default all cores).
        C : float
            Eq. 14's factor when ``timestep`` is None (default 0.1, the paper's text).
        damping : {"predicted", "half_step"}
            The velocity the dashpots are fed (see docs/design.md).
        properties : dict, optional
            Further OpenMM platform properties.

        Returns
        -------
        Simulation
        """
        from .simulation import Simulation

        return Simulation(self, timestep=timestep, platform=platform, threads=threads, C=C, damping=damping,
                          properties=properties)
