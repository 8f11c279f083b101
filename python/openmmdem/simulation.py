"""A running DEM scene: an OpenMM Context with SI views of its state."""
import json
import os
import warnings

import numpy as np
import openmm
from openmm import unit

from . import platforms as _platforms
from .motion import ROTATION_CONVENTION
from .plugin import DemForce, DemIntegrator
from .units import InputTypeError, choice, count, from_openmm, quantity, thread_count, to_openmm

__all__ = ["Simulation", "CheckpointError"]

# First line of every checkpoint file: what wrote it and how its mesh angles turn the meshes.  The
# Context's own checkpoint follows unchanged.
_CHECKPOINT_HEADER = f"openmmdem checkpoint; rotation: {ROTATION_CONVENTION}\n".encode()
_CHECKPOINT_MAGIC = b"openmmdem checkpoint"


class CheckpointError(ValueError):
    """A checkpoint file this version cannot restore (older convention, or not a checkpoint)."""

_DAMPING = {"predicted": DemIntegrator.DampingPredicted, "half_step": DemIntegrator.DampingHalfStep}


# Platforms with DemForce/DemIntegrator kernels here (plugin/platforms: Reference and CPU always, OpenCL
# and CUDA where they were built and OpenMM has the platform).
SUPPORTED_PLATFORMS = tuple(_platforms.KERNEL_PLATFORMS)


def _platform(name):
    names = [openmm.Platform.getPlatform(i).getName() for i in range(openmm.Platform.getNumPlatforms())]
    if not isinstance(name, str):
        raise InputTypeError(f"platform must be the name of an OpenMM platform ({', '.join(names)}), got {name!r}")
    if name not in names:
        raise ValueError(f"unknown OpenMM platform {name!r}; the installed ones are {names}")
    if name not in SUPPORTED_PLATFORMS:
        raise ValueError(f"openmmdem has kernels for the {' and '.join(SUPPORTED_PLATFORMS)} platforms only, "
                         f"not {name!r}" + (" (this build has no kernels for it)" if name in _platforms.GPU_PLATFORMS else ""))
    return openmm.Platform.getPlatformByName(name)


def _check_initial_placement(scene, tolerance=0.01):
    """Refuse coincident centres and centres inside a closed solid mesh; warn when spheres start
    overlapping each other or a wall by more than ``tolerance`` of the (smaller) diameter: the
    springs then push them apart, releasing energy the user probably did not mean to put in."""
    from scipy.spatial import cKDTree

    from .geometry.placement import wall_placement

    x, r = scene.positions, scene.radii
    if len(r) >= 2:
        tree = cKDTree(x)
        same = tree.query_pairs(1e-9 * float(r.min()), output_type="ndarray")
        if len(same):
            a, b = (int(k) for k in same[0])
            raise ValueError(f"particles {a} and {b} are at the same position {x[a].tolist()} m "
                             f"({len(same)} coincident pairs in all): the contact between them has no "
                             "direction; place every particle at its own position")
        pairs = tree.query_pairs(2.0 * float(r.max()), output_type="ndarray")
        if len(pairs):
            i, j = pairs[:, 0], pairs[:, 1]
            overlap = r[i] + r[j] - np.linalg.norm(x[i] - x[j], axis=1)
            fraction = overlap / (2.0 * np.minimum(r[i], r[j]))
            bad = fraction > tolerance
            if np.any(bad):
                worst = int(np.argmax(fraction))
                warnings.warn(
                    f"{int(bad.sum())} pairs of particles overlap initially by more than {tolerance:.0%} of the "
                    f"smaller diameter; the largest, particles {int(i[worst])} and {int(j[worst])}, by "
                    f"{fraction[worst]:.1%}: their springs will push them apart (the fill functions of "
                    "openmmdem.study place spheres without overlap)", RuntimeWarning, stacklevel=4)
    for entry in scene.meshes:
        found = wall_placement(x, r, entry.mesh)
        name = entry.name
        if len(found.inside):
            k = int(found.inside[0])
            raise ValueError(
                f"{len(found.inside)} particle(s) have their centre inside the closed mesh {name!r} (a solid "
                f"body: it holds fewer than half of the particles), e.g. particle {k} at {x[k].tolist()} m; "
                "the wall would throw them out at the first steps: move them out of the solid")
        fraction = found.overlaps / (2.0 * r[found.particles])
        bad = fraction > tolerance
        if np.any(bad):
            worst = int(np.argmax(fraction))
            warnings.warn(
                f"{int(bad.sum())} particle(s) overlap mesh {name!r} initially by more than {tolerance:.0%} of "
                f"their diameter; the largest, particle {int(found.particles[worst])}, by {fraction[worst]:.1%} "
                f"({found.overlaps[worst]:.3g} m): the wall's spring will throw it out at the first steps",
                RuntimeWarning, stacklevel=4)


def _dissipated(stats, wet=False):
    """Energy (J) dissipated since the start, by term, from the engine's statistics.  A wet scene adds the
    liquid bridges' terms: ``capillary``, the pull's work against the relative motion (over one bridge's
    life, its pull-off work: the integral of the law up to the rupture distance), and ``liquid_viscous``."""
    parts = {"normal_damping": stats.dissipatedNormalDamping, "tangential_damping": stats.dissipatedTangentialDamping,
             "sliding": stats.dissipatedSliding, "rolling": stats.dissipatedRolling}
    if wet:
        parts["capillary"] = stats.dissipatedCapillary
        parts["liquid_viscous"] = stats.dissipatedBridgeViscous
    out = {name: from_openmm(value, "energy") for name, value in parts.items()}
    out["total"] = sum(out.values())
    return out


def _properties(properties, platform):
    """OpenMM platform properties as str -> str, with "Threads" held to :func:`thread_count`'s
    rule (OpenMM itself takes any string, and a huge count stalls the machine)."""
    if properties is None:
        return {}
    if not isinstance(properties, dict):
        raise InputTypeError(f"properties must be a dict of OpenMM platform properties, got {properties!r}")
    props = {}
    for key, value in properties.items():
        if not isinstance(key, str) or not isinstance(value, (str, int)) or isinstance(value, bool):
            raise InputTypeError(f"properties must map names to strings, got {key!r}: {value!r}")
        props[key] = str(value)
    if "Threads" in props:
        text = props["Threads"].strip()
        if not text.isdigit():
            raise ValueError(f"properties['Threads'] must be a positive whole number, got {props['Threads']!r}")
        if platform != "CPU":
            raise ValueError(f"the Threads property applies to the CPU platform, not {platform!r}")
        props["Threads"] = str(thread_count(int(text), "properties['Threads']"))
    return props


_SCENE_LINE = b"openmmdem scene "   # the second line of a checkpoint (Scene.description as JSON)


class Simulation:
    """The OpenMM objects of a :class:`Scene` and SI views of their state.

    ``sim.context``, ``sim.system``, ``sim.integrator``, ``sim.dem_force`` and ``sim.spring_force`` are
    the plain OpenMM objects; everything else here is in SI units.  Usually made by
    :meth:`Scene.simulation`, whose parameters these are.

    Parameters
    ----------
    scene : Scene
        What to simulate.
    timestep : float, optional
        Time step in s (None: Eq. 14 with ``C``).
    platform : {"Reference", "CPU", "OpenCL", "CUDA"}
        The OpenMM platform (OpenCL and CUDA where openmmdem was built with their kernels:
        ``openmmdem.KERNEL_PLATFORMS``; they run in mixed precision unless the ``Precision``
        property says "double", and do not yet support a custom normal law or
        ``normal_force="custom"``).
    threads : int, optional
        CPU threads (CPU platform only).
    C : float
        Eq. 14's factor when ``timestep`` is None.
    damping : {"predicted", "half_step"}
        The velocity the dashpots are fed.
    properties : dict, optional
        Further OpenMM platform properties.
    impact_speed : float, optional
        The largest normal impact speed (m/s) the Hertz-Mindlin stability guard assumes
        (default :meth:`Scene.expected_impact_speed`).
    check_placement : bool
        Check the initial placement: coincident centres and centres inside a closed solid mesh
        are refused, spheres overlapping by more than 1 % of the diameter are a warning.
    """

    def __init__(self, scene, timestep=None, platform="Reference", threads=None, C=0.1, damping="predicted",
                 properties=None, impact_speed=None, check_placement=True):
        self.scene = scene
        choice(damping, "damping", sorted(_DAMPING))
        openmm_platform = _platform(platform)
        critical = scene.critical_timestep(impact_speed)
        if timestep is None:
            timestep = scene.default_timestep(quantity(C, "C", positive=True))
        timestep = quantity(timestep, "timestep", "time", positive=True)
        if timestep > critical and scene.contact_model == "hertz_mindlin":
            raise ValueError(
                f"timestep {timestep:.4g} s exceeds the critical step {critical:.4g} s of the stiffest Hertz contact "
                f"(2 sqrt(m*/S) with S its stiffness at the largest overlap of an impact at "
                f"{impact_speed or scene.expected_impact_speed():.3g} m/s): the integration would be unstable; "
                f"the default, 0.2 of the Rayleigh step, is {scene.default_timestep():.4g} s")
        if timestep > critical:
            raise ValueError(
                f"timestep {timestep:.4g} s exceeds the critical step 2*sqrt(m*/k) = {critical:.4g} s of the "
                f"stiffest contact (Eq. 13): the integration would be unstable; use at most "
                f"{0.1 * critical / 2:.4g} s (C = 0.1 of sqrt(m*/k)) for accurate contacts")
        self.timestep = timestep
        if check_placement:
            _check_initial_placement(scene)
        self.system, self.dem_force, self.spring_force = scene.create_system()
        g = to_openmm(scene.gravity, "acceleration")
        self.integrator = DemIntegrator(to_openmm(timestep, "time"), *g.tolist())
        self.integrator.setDampingScheme(_DAMPING[damping])
        props = _properties(properties, platform)
        if threads is not None:
            threads = thread_count(threads)
            if platform != "CPU":
                raise ValueError(f"threads applies to the CPU platform, not {platform!r}")
            if "Threads" in props and int(props["Threads"]) != threads:
                raise ValueError(f"threads = {threads} and properties['Threads'] = {props['Threads']!r} disagree")
            props["Threads"] = str(threads)
        if platform in _platforms.GPU_PLATFORMS:
            # Single precision loses the overlaps (differences of positions of order 1e7 nm): the GPU
            # kernels run in mixed precision unless asked for double.
            props.setdefault("Precision", "mixed")
        self.platform_name = platform
        try:
            self.context = openmm.Context(self.system, self.integrator, openmm_platform, props)
        except openmm.OpenMMException as exc:
            if platform not in _platforms.GPU_PLATFORMS:
                raise
            if "GPU" in str(exc):   # a scene the GPU kernels do not run (yet): a bad choice of platform
                raise ValueError(str(exc).strip()) from None
            if "DemForce" in str(exc) or "DemIntegrator" in str(exc):
                raise
            raise RuntimeError(f"no usable {platform} device: OpenMM could not create a Context on the {platform} "
                               f"platform ({str(exc).strip()})") from None
        self.context.setPositions(to_openmm(scene.positions, "length"))
        self.context.setVelocities(to_openmm(scene.velocities, "velocity"))
        self.integrator.setAngularVelocitiesFlat(to_openmm(scene.angular_velocities, "angular_velocity").ravel())
        self.radii = scene.radii
        self.masses = scene.masses
        self.description = scene.description()   # the scene as created (for checkpoints)

    @property
    def cpu_threads(self):
        """Threads the CPU platform runs on (None on other platforms)."""
        if self.platform_name != "CPU":
            return None
        return int(self.context.getPlatform().getPropertyValue(self.context, "Threads"))

    # ------------------------------------------------------------------ running
    def step(self, n):
        """Advance a number of steps.

        Parameters
        ----------
        n : int
            Steps (an integer: ``step(2.9)`` and ``step("3")`` are refused).
        """
        n = count(n, "the number of steps", minimum=0, maximum=2**31 - 1)
        self.integrator.step(n)

    def steps_for(self, seconds):
        """The whole number of steps nearest to a duration.

        Parameters
        ----------
        seconds : float or openmm.unit.Quantity
            The duration (s, or a Quantity of time).

        Returns
        -------
        int
            Steps of :attr:`timestep`.
        """
        seconds = quantity(seconds, "duration", "time", minimum=0.0)
        steps = round(seconds / self.timestep)
        if steps > 2**31 - 1:
            raise ValueError(f"duration {seconds:g} s is {steps:.3g} steps of {self.timestep:.3g} s, more than "
                             "one call can take (2^31 - 1); run it in parts")
        return int(steps)

    def run(self, seconds):
        """Advance by a simulated duration (rounded to whole steps).

        Parameters
        ----------
        seconds : float or openmm.unit.Quantity
            The duration (s, or a Quantity of time).
        """
        self.step(self.steps_for(seconds))

    # ------------------------------------------------------------------ state, SI
    def _state(self, **kw):
        return self.context.getState(**kw)

    @property
    def time(self):
        """Simulated time in s."""
        return self._state().getTime().value_in_unit(unit.picosecond) / 1e12

    @property
    def step_count(self):
        """Steps taken by the Context since it was made (or as restored from a checkpoint)."""
        return self._state().getStepCount()

    @property
    def positions(self):
        """(N, 3) m."""
        return from_openmm(self._state(getPositions=True).getPositions(asNumpy=True).value_in_unit(unit.nanometer), "length")

    @positions.setter
    def positions(self, values):
        self.context.setPositions(to_openmm(np.asarray(values, float).reshape(-1, 3), "length"))

    @property
    def velocities(self):
        """(N, 3) m/s."""
        v = self._state(getVelocities=True).getVelocities(asNumpy=True)
        return from_openmm(v.value_in_unit(unit.nanometer / unit.picosecond), "velocity")

    @velocities.setter
    def velocities(self, values):
        self.context.setVelocities(to_openmm(np.asarray(values, float).reshape(-1, 3), "velocity"))

    @property
    def angular_velocities(self):
        """(N, 3) rad/s."""
        return from_openmm(np.asarray(self.integrator.getAngularVelocitiesFlat()).reshape(-1, 3), "angular_velocity")

    @angular_velocities.setter
    def angular_velocities(self, values):
        w = to_openmm(np.asarray(values, float).reshape(-1, 3), "angular_velocity")
        self.integrator.setAngularVelocitiesFlat(w.ravel())

    @property
    def forces(self):
        """(N, 3) N: all forces on each particle at the current state (gravity excluded)."""
        return from_openmm(self.forces_openmm(), "force")

    def forces_openmm(self, state=None):
        """:attr:`forces` in OpenMM's units.

        On the GPU platforms the DemForce is the only force and its forces come from the DEM kernels'
        own double-precision sums (OpenMM's GPU force buffer holds at most 2.1e9 kJ/mol/nm, far less than
        the contact forces of millimetre granules), so `state` is not used there.

        Parameters
        ----------
        state : openmm.State, optional
            A State of the current positions made with ``getForces=True`` (Reference and CPU); without
            it one is made.

        Returns
        -------
        numpy.ndarray
            (N, 3) kJ/mol/nm.
        """
        if self.platform_name in _platforms.GPU_PLATFORMS:
            return np.asarray(self.dem_force.getContactForcesFlat(self.context)).reshape(-1, 3)
        f = (state if state is not None else self._state(getForces=True)).getForces(asNumpy=True)
        return np.asarray(f.value_in_unit(unit.kilojoule_per_mole / unit.nanometer))

    @property
    def torques(self):
        """(N, 3) N m: contact torques of the last force evaluation."""
        return from_openmm(np.asarray(self.dem_force.getTorquesFlat(self.context)).reshape(-1, 3), "torque")

    @property
    def kinetic_energy(self):
        """Translational kinetic energy in J."""
        return 0.5 * float(np.sum(self.masses[:, None] * self.velocities**2))

    @property
    def rotational_kinetic_energy(self):
        """Rotational kinetic energy in J (I = 2/5 m r^2)."""
        inertia = 0.4 * self.masses * self.radii**2
        return 0.5 * float(np.sum(inertia[:, None] * self.angular_velocities**2))

    @property
    def contact_statistics(self):
        """Counts of the last evaluation; ``max_overlap`` in m."""
        s = self.dem_force.getContactStatistics(self.context)
        return {"pair_contacts": s.pairContacts, "wall_face_contacts": s.wallFaceContacts,
                "wall_edge_contacts": s.wallEdgeContacts, "wall_vertex_contacts": s.wallVertexContacts,
                "duplicate_wall_contacts_removed": s.duplicateWallContactsRemoved,
                "neighbor_list_builds": s.neighborListBuilds,
                "max_overlap": from_openmm(s.maxOverlap, "length"),
                "dissipated_energy": _dissipated(s, self.scene.has_liquid_bridges),
                "tangential_history_slots": s.tangentialHistorySlots,
                **({"liquid_bridges": s.liquidBridges} if self.scene.has_liquid_bridges else {})}

    @property
    def device_counters(self):
        """What the GPU kernels asked of the device since the Context was made (None on the CPU platforms).

        Returns
        -------
        dict or None
            ``"steps"`` (integrator steps), ``"launches"`` (kernel launches), ``"clears"`` (buffer clears),
            ``"uploads"`` and ``"downloads"`` (copies between host and device): counts, from which the
            launches and transfers per step follow.
        """
        if self.platform_name not in _platforms.GPU_PLATFORMS:
            return None
        s = self.dem_force.getContactStatistics(self.context)
        return {"steps": s.deviceSteps, "launches": s.deviceLaunches, "clears": s.deviceClears,
                "uploads": s.deviceUploads, "downloads": s.deviceDownloads}

    # ------------------------------------------------------------------ meshes
    def _mesh(self, mesh_index):
        n = self.dem_force.getNumMeshes()
        index = count(mesh_index, "mesh index", minimum=None)
        if not 0 <= index < n:
            raise IndexError(f"mesh index {index} out of range (the scene has {n} meshes)")
        return index

    def _rotating(self, mesh_index):
        mesh_index = self._mesh(mesh_index)
        if not self.dem_force.getMeshIsRotating(mesh_index):
            raise ValueError(f"mesh {mesh_index} has no motion; give it motion=Rotation(...) in add_mesh")
        return mesh_index

    def set_rpm(self, mesh_index, rpm):
        """Change a rotating mesh's speed from the next step on.

        Parameters
        ----------
        mesh_index : int
            The mesh, in the order of ``Scene.add_mesh``; it must have a :class:`Rotation`.
        rpm : float or openmm.unit.Quantity
            Revolutions per minute, right-handed about the rotation's axis (or a Quantity as for
            :class:`Rotation`).
        """
        mesh_index = self._rotating(mesh_index)
        rpm = quantity(rpm, "rpm", "rpm")
        self.context.setParameter(DemForce.getMeshRpmParameterName(mesh_index), rpm)

    def rpm(self, mesh_index):
        """A rotating mesh's current speed.

        Parameters
        ----------
        mesh_index : int
            The mesh, in the order of ``Scene.add_mesh``.

        Returns
        -------
        float
            Revolutions per minute, right-handed about the rotation's axis.
        """
        mesh_index = self._rotating(mesh_index)
        return self.context.getParameter(DemForce.getMeshRpmParameterName(mesh_index))

    def mesh_angle(self, mesh_index):
        """The angle a mesh has turned through.

        Parameters
        ----------
        mesh_index : int
            The mesh, in the order of ``Scene.add_mesh``.

        Returns
        -------
        float
            Radians, right-handed about the rotation's axis (0 for a static mesh).
        """
        mesh_index = self._mesh(mesh_index)
        return self.integrator.getMeshAngle(mesh_index)

    @property
    def mesh_angles(self):
        """Every mesh's :meth:`mesh_angle`, (M,) rad."""
        return np.array([self.integrator.getMeshAngle(i) for i in range(self.dem_force.getNumMeshes())])

    # ------------------------------------------------------------------ loads on the meshes
    def _mesh_loads(self):
        """(forces (M, 3) N, torques (M, 3) N m) on the meshes, evaluated at the current state."""
        self.forces_openmm()   # one evaluation of the current state, as for `forces`
        f, t = self.dem_force.getMeshLoadsFlat(self.context)
        return (from_openmm(np.asarray(f).reshape(-1, 3), "force"),
                from_openmm(np.asarray(t).reshape(-1, 3), "torque"))

    def mesh_force(self, mesh_index):
        """Force the particles exert on a mesh in the current state.

        Parameters
        ----------
        mesh_index : int
            The mesh, in the order of ``Scene.add_mesh``.

        Returns
        -------
        ndarray, shape (3,)
            The force in N, world axes: minus the sum of the mesh's contact forces on the particles,
            evaluated at the current positions and velocities (as :attr:`forces` is).
        """
        return self._mesh_loads()[0][self._mesh(mesh_index)]

    def mesh_torque(self, mesh_index):
        """Torque the particles exert on a mesh in the current state.

        Parameters
        ----------
        mesh_index : int
            The mesh, in the order of ``Scene.add_mesh``.

        Returns
        -------
        ndarray, shape (3,)
            The torque in N m, world axes, about the mesh's rotation origin (the world origin for a
            static mesh): the sum over its contacts of (contact point - origin) x (force on the mesh),
            plus the reactions of the rolling-friction couples.  For an impeller turning at angular
            velocity w (rad/s) the power it delivers to the bed is ``-mesh_torque(i) @ w`` (W).
        """
        return self._mesh_loads()[1][self._mesh(mesh_index)]

    def mean_mesh_loads(self, reset=True):
        """Mean loads on every mesh over the steps taken since the last reset.

        Each step contributes the loads of its own force evaluation, so the means are exact time
        averages over the window (checkpoints carry the sums behind them).

        Parameters
        ----------
        reset : bool
            Start a new window after reading this one (the default).

        Returns
        -------
        dict
            ``"forces"``: ndarray (M, 3), N; ``"torques"``: ndarray (M, 3), N m, about each mesh's
            rotation origin (the world origin for a static mesh); ``"steps"``: int, the number of steps
            averaged.  With no step since the last reset the means are NaN and ``"steps"`` is 0.
        """
        f, t, steps = self.dem_force.getMeshLoadSumsFlat(self.context)
        f = np.asarray(f, float).reshape(-1, 3)
        t = np.asarray(t, float).reshape(-1, 3)
        if steps > 0:
            f, t = f / steps, t / steps
        else:
            f, t = np.full_like(f, np.nan), np.full_like(t, np.nan)
        if reset:
            self.dem_force.resetMeshLoadSums(self.context)
        return {"forces": from_openmm(f, "force"), "torques": from_openmm(t, "torque"), "steps": int(steps)}

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self, path):
        """Write a checkpoint (positions, velocities, spins, friction history, mesh angles, speeds).

        The file is written under a temporary name and renamed, so a crash never leaves half a
        checkpoint.  Its first line records the rotation convention (the right-hand rule), its second
        the scene (:meth:`Scene.description`), so that :meth:`load_checkpoint` can refuse a checkpoint
        of another scene; OpenMM's own checkpoint follows.

        Parameters
        ----------
        path : str or Path
            The file to write.
        """
        scene = _SCENE_LINE + json.dumps(self.description).encode() + b"\n"
        data = self.context.createCheckpoint()
        tmp = f"{path}.tmp"
        with open(tmp, "wb") as f:
            f.write(_CHECKPOINT_HEADER)
            f.write(scene)
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)

    def load_checkpoint(self, path):
        """Restore a checkpoint written by :meth:`save_checkpoint` for the same scene.

        Parameters
        ----------
        path : str or Path
            A file written by :meth:`save_checkpoint`.

        Raises
        ------
        CheckpointError
            For a file without the header (written before rotations followed the right-hand rule,
            or not a checkpoint of openmmdem), with another rotation convention, or of another scene
            (other radii, materials or meshes, even with the same number of particles: the message
            names both scenes).
        """
        with open(path, "rb") as f:
            data = f.read()
        if not data.startswith(_CHECKPOINT_HEADER):
            line = data.split(b"\n", 1)[0][:80]
            if data.startswith(_CHECKPOINT_MAGIC):
                raise CheckpointError(f"{path} was written with another rotation convention "
                                      f"({line.decode(errors='replace')!r}); this version expects "
                                      f"{ROTATION_CONVENTION!r}")
            raise CheckpointError(
                f"{path} is not an openmmdem checkpoint of this version: it lacks the line recording "
                f"the rotation convention ({ROTATION_CONVENTION}), as checkpoints written before "
                "rotations followed the right-hand rule do; their mesh angles would turn the meshes of "
                "a current script the other way, so restart the run rather than resume it")
        data = data[len(_CHECKPOINT_HEADER):]
        if data.startswith(_SCENE_LINE):
            line, _, data = data[len(_SCENE_LINE):].partition(b"\n")
            try:
                theirs = json.loads(line)
                digest, text = theirs["digest"], theirs["text"]
            except (ValueError, KeyError, TypeError):
                raise CheckpointError(f"checkpoint {path} has an unreadable scene line: {line[:80]!r}") from None
            if digest != self.description["digest"]:
                raise CheckpointError(f"checkpoint {path} is from another scene: the checkpoint holds {text}; "
                                      f"this simulation holds {self.description['text']}")
        self.context.loadCheckpoint(data)
