"""The simulation procedure of section 3.5, as functions a script can call one by one.

1. :func:`build_scene`: the bowl, the impeller and the block of particles above the blades.
2. :func:`settle`: fall under gravity until the kinetic energy is below the preset's threshold
   (1/2 M settle_speed^2) or the time limit passes (then a :class:`SettleWarning`).
3. :func:`jog`: the impeller turns +jog_angle then -jog_angle at jog_rpm (paper: 360 deg, 60 RPM).
4. :func:`main_run`: the impeller at ``rpm`` for ``duration`` s, a frame saved every
   ``save_every`` s (the first at t = 0, when the impeller starts), checkpoints as it goes.

:func:`run_mipro` does all of it in a run directory (and resumes one); :func:`dry_run` only
resolves and checks the parameters.  Times are s, lengths m, speeds RPM.
"""
import json
import math
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import openmm

from .. import __version__
from ..materials import Material
from ..motion import Rotation, angular_velocity_vector
from ..scene import Scene
from .disk import SAVE_FIELDS, estimate_disk
from .checkpoint import CHECKPOINT_STATE, Checkpointer, ResumeError, load_state
from .fill import FillRegion
from .granulator import CavityWatch
from .guards import InstabilityError, StabilityMonitor, guarded_step, pair_overlaps
from .output import (DCD, FRAMES, SUMMARY, TOPOLOGY, DcdWriter, FramesWriter, read_frame,
                     write_json, write_topology)
from .presets import TABLE2_KEYS, MiproParameters
from .progress import Progress
from .signals import Terminated, sigterm_as_interrupt
from .results import run_results

__all__ = ["RunOptions", "SettleWarning", "build_scene", "make_simulation", "settle", "jog",
           "main_run", "run_mipro", "dry_run", "BOWL", "IMPELLER"]

BOWL, IMPELLER = 0, 1                      # mesh indices in the scene
REGION = FillRegion()                      # the Mi-Pro's fill block (36 x 65 mm, 18 mm blades)


class SettleWarning(UserWarning):
    """The settle reached its time limit before the kinetic energy fell below the threshold."""


@dataclass
class RunOptions:
    """How (not what) to run.

    Parameters
    ----------
    platform : {"CPU", "Reference"}
        The OpenMM platform.
    threads : int or None
        CPU threads (CPU platform only; None: the platform's default).
    checkpoint_every : float
        Simulated time of the main run between checkpoints (s).
    monitor_every : int
        Steps between stability checks.
    max_overlap : float
        Overlap, as a fraction of the diameter, that counts as unstable.
    progress : bool or None
        Show progress bars (None: on a terminal only).
    save_fields : tuple of str
        The per-particle datasets of frames.h5 (positions always).
    float32 : bool
        Store them in single precision.
    """
    platform: str = "Reference"
    threads: int = None
    checkpoint_every: float = 0.1
    monitor_every: int = 100
    max_overlap: float = 0.2
    progress: bool = None
    save_fields: tuple = SAVE_FIELDS
    float32: bool = False


# ------------------------------------------------------------------------------ the scene

def _geometry(params, geometry):
    """``geometry``, or the built-in Mi-Pro one for ``params``."""
    from .granulator import mipro_geometry

    return mipro_geometry(params) if geometry is None else geometry


def build_scene(params: MiproParameters, geometry=None):
    """The scene of a run: bowl (mesh 0, static), impeller (mesh 1, at rest) and the particles above the blades.

    Parameters
    ----------
    params : MiproParameters
        The run's parameters (SI).
    geometry : GranulatorGeometry, optional
        The granulator (default the built-in Mi-Pro).

    Returns
    -------
    Scene
        The scene, ``params.n_particles`` particles filled above the blades.

    Raises
    ------
    FillError
        When the particles do not fit.
    """
    from .granulator import fill_positions

    geometry = _geometry(params, geometry)
    positions = fill_positions(params, geometry)
    # the binder wets the granules; a granule's bridge also forms with the (dry) walls
    granule = Material(params.particle_density, params.restitution, params.friction_particle_particle,
                       params.rolling_friction, name="granule", liquid_bridge=params.liquid_bridge)
    wall = Material(params.particle_density, params.restitution, params.friction_particle_geometry,
                    params.rolling_friction, name="wall")
    scene = Scene(stiffness=params.stiffness, gravity=tuple(params.gravity * geometry.gravity_direction),
                  normal_force=params.normal_force, wall_velocity=params.wall_velocity)
    scene.add_particles(positions, params.particle_radius, granule)
    # Table 2 gives the particle-geometry friction on its own: set the pair, not a geometric mean.
    scene.set_pair(granule, wall, restitution=params.restitution,
                   friction=params.friction_particle_geometry, rolling_friction=params.rolling_friction)
    # the mesh test has run on both already (granulator.load_geometry / mipro_geometry)
    scene.add_mesh(geometry.bowl, wall, name="bowl", check=False)
    # geometry.impeller_axis names the sense of turning: MIPRO_AXIS (-y) for the built-in Mi-Pro, the
    # paper's sense (+x towards +z); +y for a user's granulator (--rpm right-handed about --axis)
    scene.add_mesh(geometry.impeller, wall, motion=Rotation(0.0, axis=geometry.impeller_axis), name="impeller",
                   check=False)
    return scene


def make_simulation(params, options=RunOptions(), geometry=None):
    """The scene and Simulation of a run, with Table 2's time step.

    Parameters
    ----------
    params : MiproParameters
        The run's parameters (SI).
    options : RunOptions, optional
        The platform and threads.
    geometry : GranulatorGeometry, optional
        The granulator (default the built-in Mi-Pro).

    Returns
    -------
    Simulation
        Ready to step, on ``options.platform``.
    """
    scene = build_scene(params, geometry)
    return scene.simulation(timestep=params.timestep, platform=options.platform,
                            threads=options.threads, damping=params.damping)


# ------------------------------------------------------------------------------ stepping

class _Stepper:
    """Steps a simulation in chunks, checking stability and updating a progress bar."""

    def __init__(self, sim, monitor, flush=None):
        self.sim, self.monitor, self.flush = sim, monitor, flush
        self.steps = 0
        self.wall = 0.0

    def advance(self, n, progress=None, done0=0.0, steps0=0):
        """Advance ``n`` steps; ``progress`` shows ``done0`` + the simulated time of these."""
        left = int(n)
        k = 0
        while left > 0:
            chunk = min(left, self.monitor.every)
            t0 = time.perf_counter()
            guarded_step(self.sim, chunk, flush=self.flush)
            self.wall += time.perf_counter() - t0
            self.monitor.check(self.sim)
            left -= chunk
            k += chunk
            self.steps += chunk
            if progress is not None:
                progress.update(done0 + k * self.sim.timestep, steps0 + k)


def settle(sim, params, stepper, progress=None):
    """Let the particles fall with the impeller at rest until the bed is at rest.

    The settle ends when the kinetic energy is below 1/2 M settle_speed^2 or ``settle_max`` has
    passed (then a :class:`SettleWarning`).  Particles released at rest start below any threshold, so
    the energy only counts once the highest one has had time to fall freely to the floor
    (sqrt(2 h / g), h its lowest point's height).

    Parameters
    ----------
    sim : Simulation
        The simulation.
    params : MiproParameters
        Its parameters (settle_speed m/s, settle_max s, settle_check s).
    stepper : _Stepper
        Steps ``sim`` under the stability monitor (counts steps and wall time).
    progress : bool, optional
        Show a progress bar (None: only on a terminal).

    Returns
    -------
    dict
        time (s), kinetic_energy and threshold (J), reached (bool), steps and min_time (s).
    """
    sim.set_rpm(IMPELLER, 0.0)
    threshold = 0.5 * float(np.sum(sim.masses)) * params.settle_speed ** 2
    y = sim.positions[:, 1] - sim.radii
    min_time = math.sqrt(2.0 * max(float(y.max()), 0.0) / params.gravity)
    check = max(1, params.steps(params.settle_check))
    limit = params.steps(params.settle_max)
    done = 0
    ke = sim.kinetic_energy
    reached = False
    with Progress(params.settle_max, "settle", len(sim.radii), progress) as bar:
        while done < limit:
            n = min(check, limit - done)
            stepper.advance(n, bar, done * sim.timestep, done)
            done += n
            ke = sim.kinetic_energy
            if ke < threshold and done * sim.timestep >= min_time:
                reached = True
                break
    if not reached and limit > 0:
        warnings.warn(f"the settle stopped at its {params.settle_max:g} s limit with kinetic energy "
                      f"{ke:.3g} J, above the threshold {threshold:.3g} J (RMS speed "
                      f"{params.settle_speed:g} m/s)", SettleWarning, stacklevel=2)
    return {"time": done * sim.timestep, "steps": done, "kinetic_energy": ke, "threshold": threshold,
            "reached": bool(reached or limit == 0), "min_time": min_time}


def jog(sim, params, stepper, progress=None):
    """Turn the impeller +jog_angle_deg then -jog_angle_deg at jog_rpm, then stop it.

    The same number of steps each way, so that it ends at its starting angle.

    Parameters
    ----------
    sim : Simulation
        The simulation.
    params : MiproParameters
        Its parameters (jog_angle_deg degrees, jog_rpm revolutions per minute).
    stepper : _Stepper
        Steps ``sim`` under the stability monitor (counts steps and wall time).
    progress : bool, optional
        Show a progress bar (None: only on a terminal).

    Returns
    -------
    dict
        angle_deg, rpm, steps_each_way, time (s) and the final angle (rad).
    """
    n = params.jog_steps
    with Progress(2 * n * sim.timestep, "jog", len(sim.radii), progress) as bar:
        for leg, sign in enumerate((1.0, -1.0)):
            sim.set_rpm(IMPELLER, sign * params.jog_rpm)
            stepper.advance(n, bar, leg * n * sim.timestep, leg * n)
    sim.set_rpm(IMPELLER, 0.0)
    return {"angle_deg": params.jog_angle_deg, "rpm": params.jog_rpm, "steps_each_way": n,
            "time": 2 * n * sim.timestep, "final_angle": float(sim.mesh_angle(IMPELLER))}


# ------------------------------------------------------------------------------ main run

class _Stats:
    """Running statistics of the saved frames (kept in checkpoints so a resume continues them)."""

    def __init__(self, watch, d=None):
        d = d or {}
        self.watch = watch
        watch.gone[np.asarray(d.get("gone_over_top", []), dtype=np.int64)] = True
        self.max_overlap = d.get("max_overlap", 0.0)           # plugin, pairs and walls, fraction of d
        self.max_pair_overlap = d.get("max_pair_overlap", 0.0)
        self.pair_overlap_sum = d.get("pair_overlap_sum", 0.0)  # sum of fractions over contacts
        self.pair_contacts = d.get("pair_contacts", 0)
        self.max_outside = d.get("max_outside", 0)
        self.max_above_top = d.get("max_above_top", 0)       # open-top bowls: not leaks

    def add(self, sim, frame):
        diameter = 2.0 * float(np.min(sim.radii))
        self.max_overlap = max(self.max_overlap, sim.contact_statistics["max_overlap"] / diameter)
        _, depth = pair_overlaps(frame.positions, sim.radii)
        if depth.size:
            frac = depth / diameter
            self.max_pair_overlap = max(self.max_pair_overlap, float(frac.max()))
            self.pair_overlap_sum += float(frac.sum())
            self.pair_contacts += int(frac.size)
        out = self.watch.outside(frame.positions).size
        self.max_outside = max(self.max_outside, int(out))
        self.max_above_top = max(self.max_above_top, int(self.watch.above_top(frame.positions).size))

    def to_dict(self):
        d = {k: v for k, v in vars(self).items() if k != "watch"}
        d["gone_over_top"] = self.watch.state()
        return d


def main_run(sim, params, stepper, frames, dcd, checkpointer, stats, start_frame, main_start_step,
             progress=None, on_frame=None, extra=None):
    """Run frames ``start_frame`` .. ``n_saves`` of the main run (the impeller at ``rpm``).

    Parameters
    ----------
    sim : Simulation
        The simulation.
    params : MiproParameters
        Its parameters (rpm, save_every s, duration s).
    stepper : _Stepper
        Steps ``sim`` under the stability monitor (counts steps and wall time).
    frames : FramesWriter
        frames.h5.
    dcd : DcdWriter
        trajectory.dcd.
    checkpointer : Checkpointer or None
        Writes the periodic checkpoints.
    stats : _Stats
        The running statistics of the saved frames (kept in checkpoints).
    start_frame : int
        The first frame to write (0, or where a resumed run continues).
    main_start_step : int
        The Context's step count when the main run started (times count from it).
    progress : bool, optional
        Show a progress bar (None: only on a terminal).
    on_frame : callable, optional
        ``on_frame(index, sim)``, called after each frame is written (and checkpointed).
    extra : dict, optional
        JSON-able values stored with every checkpoint.

    Returns
    -------
    int
        The number of frames written in all.
    """
    n_total = params.n_saves + 1
    step_s = params.save_steps * sim.timestep

    axis = sim.scene.meshes[IMPELLER].motion.axis

    def save(index):
        t = (sim.step_count - main_start_step) * sim.timestep
        frame = read_frame(sim, t)
        # the loads are means since the last reset; resetting here (before the checkpoint) makes
        # each frame's window the steps since the previous save, on a resumed run too
        loads = sim.mean_mesh_loads(reset=True)
        if index > 0:
            frame.mesh_forces, frame.mesh_torques = loads["forces"], loads["torques"]
            omega = angular_velocity_vector(sim.rpm(IMPELLER), axis)
            frame.impeller_power = float(-loads["torques"][IMPELLER] @ omega)
        frames.append(frame)
        dcd.append(frame)
        stats.add(sim, frame)
        written = index + 1
        if checkpointer is not None and ((index % checkpointer.every_frames) == 0 or written == n_total):
            checkpointer.save(sim, written, dict(extra or {}, stats=stats.to_dict(),
                                                 main_start_step=main_start_step))
        if on_frame is not None:
            on_frame(index, sim)

    if start_frame == 0:
        sim.set_rpm(IMPELLER, params.rpm)
        save(0)
        start_frame = 1
    with Progress(params.duration, "main run", len(sim.radii), progress) as bar:
        for index in range(start_frame, n_total):
            stepper.advance(params.save_steps, bar, (index - 1) * step_s, (index - 1) * params.save_steps)
            save(index)
    return n_total


# ------------------------------------------------------------------------------ run directory

def _parameters(params, geometry):
    return dict(params.to_dict(), geometry=geometry.record())


def _resume_check(old, new):
    """Refuse to resume with other physics; ``duration`` may grow (it extends the run)."""
    free = {"duration", "n_saves", "trades_away"}
    diff = sorted(k for k in set(old) | set(new) if k not in free and old.get(k) != new.get(k))
    if diff:
        raise ResumeError("cannot resume with other parameters: " +
                          ", ".join(f"{k} {old.get(k)!r} -> {new.get(k)!r}" for k in diff))


def _table2(params):
    return {k: getattr(params, k) for k in TABLE2_KEYS}


def _package_versions():
    """The versions of the packages besides OpenMM that a run's numbers depend on, by name.

    The round-off of a run follows the order of the meshes' triangles, which trimesh sets, and numpy and
    scipy make the fill; the same command with other versions gives another (equally valid) run.

    Returns
    -------
    dict
        Package name -> version string (None where the package is not installed).
    """
    from importlib.metadata import PackageNotFoundError, version

    versions = {}
    for name in ("numpy", "scipy", "trimesh", "h5py"):
        try:
            versions[name] = version(name)
        except PackageNotFoundError:
            versions[name] = None
    return versions


def _run_info(options, sim=None):
    info = {"platform": options.platform, "threads": options.threads,
            "save_fields": list(options.save_fields), "float32": bool(options.float32),
            "checkpoint_every": options.checkpoint_every, "monitor_every": options.monitor_every,
            "max_overlap": options.max_overlap, "openmm": openmm.__version__, "openmmdem": __version__,
            "packages": _package_versions()}
    if sim is not None:   # the thread count the CPU platform really uses (None elsewhere)
        info["cpu_threads"] = sim.cpu_threads
    return info


class ThreadCountWarning(RuntimeWarning):
    """A run resumed with another CPU thread count than the one that wrote its checkpoint."""


def _resume_threads(state, sim, out):
    """Warn when the checkpoint's CPU thread count differs from this run's: threads add forces in
    another order, the round-off differs, and granular flow amplifies it (see docs/errors.md)."""
    before, now = state["run"].get("cpu_threads"), sim.cpu_threads
    if before is not None and now is not None and before != now:
        warnings.warn(f"{out} was run with {before} CPU threads and is resumed with {now}: the run "
                      f"continues correctly, but not bit for bit as it would have with {before} (the "
                      "forces are summed in another order and granular flow amplifies the round-off); "
                      f"use --threads {before} to continue it exactly", ThreadCountWarning, stacklevel=3)


def _complete(out, state, params):
    """The summary of a run in ``out`` that already holds all of ``params``' frames, or None.
    A checkpoint holding more frames than ``params`` asks for is refused (a shorter duration)."""
    n_total = params.n_saves + 1
    if state["frames_written"] > n_total:
        raise ResumeError(f"{out} holds {state['frames_written']} frames, more than the {n_total} of "
                          f"duration {params.duration:g} s: a resume can extend a run, not shorten it")
    if state["frames_written"] < n_total:
        return None
    try:
        with open(out / SUMMARY) as f:
            summary = json.load(f)
    except (OSError, ValueError):
        return None
    return summary if summary.get("status") == "complete" else None


def disk_needed(params, options=RunOptions(), frames_done=0):
    """The disk the main run still needs (:func:`~openmmdem.study.disk.estimate_disk`).

    Parameters
    ----------
    params : MiproParameters
        The run's parameters.
    options : RunOptions, optional
        Its saved fields and precision.
    frames_done : int, optional
        Frames already saved (a resumed run).

    Returns
    -------
    dict
        Bytes: frames_h5, dcd, checkpoints and total.
    """
    # The impeller is one closed genus-0 mesh: V = T/2 + 2 vertices; 10 % more allows for the
    # builder landing a few triangles above the count asked for (building it here would take seconds).
    return estimate_disk(params.n_particles, params.n_saves + 1 - int(frames_done), 2,
                         options.save_fields, options.float32,
                         moving_vertices=int(0.55 * params.impeller_triangles) + 2)


def dry_run(params, out, options=RunOptions(), geometry=None):
    """Resolve the parameters, check that the block fits, and write ``summary.json`` without simulating.

    Parameters
    ----------
    params : MiproParameters
        The run's parameters.
    out : str or Path
        The run directory.
    options : RunOptions, optional
        How it would run.
    geometry : GranulatorGeometry, optional
        The granulator (default the built-in Mi-Pro).

    Returns
    -------
    dict
        The summary written.
    """
    from .granulator import fill_positions

    out = Path(out)
    geometry = _geometry(params, geometry)
    fill_positions(params, geometry)
    settle_steps = params.steps(params.settle_max)
    main_steps = params.n_saves * params.save_steps
    summary = {"status": "dry run", "parameters": _parameters(params, geometry), "table2": _table2(params),
               "geometry": geometry.to_dict(),
               "run": _run_info(options),
               "planned_steps": {"settle_at_most": settle_steps, "jog": 2 * params.jog_steps,
                                 "main": main_steps},
               "planned_particle_steps_at_most":
                   params.n_particles * (settle_steps + 2 * params.jog_steps + main_steps),
               "disk_bytes_at_most": disk_needed(params, options)}
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / SUMMARY, summary)
    return summary


def run_mipro(params, out, options=RunOptions(), resume=False, overwrite=False, on_frame=None,
              log=print, geometry=None, resume_command=None):
    """Run the whole procedure (settle, jog, main run) in a run directory.

    The files are closed (and so complete) whatever happens, SIGTERM included (it is handled as
    Ctrl-C); ``summary.json`` records the status ("complete", "unstable", "interrupted" or "failed").

    Parameters
    ----------
    params : MiproParameters
        The run's parameters (SI).
    out : str or Path
        The run directory.
    options : RunOptions, optional
        How to run.
    resume : bool, optional
        Continue from the last checkpoint in ``out`` (the same parameters; ``duration`` may be
        longer: the run is extended); without a checkpoint the run starts over.  A run that is
        already complete is left unchanged and its summary returned.
    overwrite : bool, optional
        Allow a fresh run into a directory that already holds one.
    on_frame : callable, optional
        ``on_frame(index, sim)``, called after each saved frame (tests, live plots).
    log : callable or None, optional
        Where one-line messages go (None: nowhere).
    geometry : GranulatorGeometry, optional
        The granulator (default the built-in Mi-Pro bowl and impeller).
    resume_command : str, optional
        The command that continues this run, written into summary.json when it is interrupted
        (default: ``openmmdem mipro --resume --out OUT`` with the same options).

    Returns
    -------
    dict
        The summary (also in ``out/summary.json``).

    Raises
    ------
    ResumeError
        For a resume that cannot be done (other parameters or platform, a damaged checkpoint, a
        shorter duration) or a directory that already holds a run.
    InstabilityError
        When the run becomes unstable (the files hold every frame saved before).
    """
    log = log or (lambda *a, **k: None)
    out = Path(out)
    geometry = _geometry(params, geometry)
    new = _parameters(params, geometry)
    state = load_state(out) if resume else None
    if state is not None:
        _resume_check(state["parameters"], new)
        if state["run"].get("platform") != options.platform:
            raise ResumeError(f"the checkpoint was written on {state['run'].get('platform')}, "
                              f"not {options.platform}: resume on the same platform")
        done = _complete(out, state, params)
        if done is not None:
            log(f"{out} is already complete ({state['frames_written']} frames, {params.duration:g} s): "
                "nothing to do; give a longer duration to extend it")
            return done
    elif not resume and not overwrite and (out / FRAMES).exists():
        raise ResumeError(f"{out} already holds a run: use --resume to continue it, or another --out")
    if resume and state is None:
        log(f"no checkpoint in {out}: starting the run from the beginning")
    out.mkdir(parents=True, exist_ok=True)

    t_start = time.perf_counter()
    sim = make_simulation(params, options, geometry)
    if state is not None:   # a damaged checkpoint is refused before any file in out is touched
        Checkpointer.restore(sim, out, state)
    n = params.n_particles
    frames = dcd = None
    watch = CavityWatch(geometry.cavity, n)
    stats = _Stats(watch)

    def flush():
        for w in (frames, dcd):
            if w is not None:
                w.close()

    monitor = StabilityMonitor(every=options.monitor_every, max_overlap=options.max_overlap,
                               rpm=max(abs(params.rpm), abs(params.jog_rpm)),
                               tip_radius=geometry.impeller_shape.tip_radius, container=watch, flush=flush)
    stepper = _Stepper(sim, monitor, flush)
    summary = {"status": "failed", "parameters": new, "table2": _table2(params), "run": _run_info(options, sim),
               "geometry": geometry.to_dict(), "resumed_from_frame": None}
    status = "failed"
    undo_sigterm = sigterm_as_interrupt()
    try:
        if state is None:
            log(f"settling {n} particles (until RMS speed < {params.settle_speed:g} m/s, at most "
                f"{params.settle_max:g} s)")
            phases = {"settle": settle(sim, params, stepper, options.progress)}
            log(f"jogging the impeller +-{params.jog_angle_deg:g} deg at {params.jog_rpm:g} RPM")
            phases["jog"] = jog(sim, params, stepper, options.progress)
            main_start_step = sim.step_count
            write_topology(out / TOPOLOGY, sim.positions)
            stats, start = _Stats(watch), 0
            frames = FramesWriter(out / FRAMES, sim, new, fields=options.save_fields,
                                  float32=options.float32)
            dcd = DcdWriter(out / DCD, sim, params.save_steps)
        else:
            _resume_threads(state, sim, out)
            phases, main_start_step = state["phases"], state["main_start_step"]
            stats, start = _Stats(watch, state["stats"]), state["frames_written"]
            summary["resumed_from_frame"] = start
            log(f"resuming {out} at frame {start} (t = {(sim.step_count - main_start_step) * sim.timestep:.4g} s)")
            frames = FramesWriter(out / FRAMES, sim, new, append=True, keep=start)
            dcd = DcdWriter(out / DCD, sim, params.save_steps, append=True, keep=start)
            if not (out / TOPOLOGY).exists():
                write_topology(out / TOPOLOGY, sim.positions)
        every = max(1, int(round(options.checkpoint_every / (params.save_steps * params.timestep))))
        checkpointer = Checkpointer(out, every)
        extra = {"parameters": new, "run": _run_info(options, sim), "phases": phases}
        log(f"main run: {params.duration:g} s at {params.rpm:g} RPM, a frame every {params.save_every:g} s")
        t_main = time.perf_counter()
        steps_before = stepper.steps
        written = main_run(sim, params, stepper, frames, dcd, checkpointer, stats, start, main_start_step,
                           options.progress, on_frame, extra)
        phases = dict(phases, main={"frames": written, "wall_s": time.perf_counter() - t_main,
                                    "steps": stepper.steps - steps_before})
        summary["phases"] = phases
        status = "complete"
    except KeyboardInterrupt as exc:   # Ctrl-C, or SIGTERM (a Terminated)
        status = "interrupted"
        summary["signal"] = "SIGTERM" if isinstance(exc, Terminated) else "SIGINT"
        summary["resume_command"] = resume_command or f"openmmdem mipro --resume --out {out} (same options)"
        raise
    except Exception as exc:
        status = "unstable" if isinstance(exc, InstabilityError) else "failed"
        summary["error"] = str(exc)
        raise
    finally:
        flush()
        summary["status"] = status
        if status == "complete":
            try:
                summary.update(run_results(out))
            except Exception as exc:  # the run is done; its numbers can be had from the analysis
                summary["results_error"] = f"{type(exc).__name__}: {exc}"
        summary.update(_final(sim, stats, stepper, n,
                              time.perf_counter() - t_start, watch))
        summary["files"] = {k: str(out / v) for k, v in
                            (("frames", FRAMES), ("trajectory", DCD), ("topology", TOPOLOGY),
                             ("checkpoint", CHECKPOINT_STATE), ("summary", SUMMARY))}
        write_json(out / SUMMARY, summary)
        undo_sigterm()
    return summary


def _final(sim, stats, stepper, n, wall, watch):
    """The end-of-run numbers of summary.json (guarded: the state may be broken)."""
    d = {"wall_time_s": wall, "steps": stepper.steps, "stepping_wall_time_s": stepper.wall,
         "particle_steps_per_second": n * stepper.steps / stepper.wall if stepper.wall > 0 else None,
         "max_overlap_fraction": stats.max_overlap,
         "max_pair_overlap_fraction": stats.max_pair_overlap,
         "mean_overlap_fraction": (stats.pair_overlap_sum / stats.pair_contacts
                                   if stats.pair_contacts else 0.0),
         "max_particles_outside_bowl": stats.max_outside,
         "max_particles_left_through_open_top": stats.max_above_top,
         "overlap_note": "fractions of the particle diameter at the saved frames: max_overlap_fraction "
                         "is the plugin's largest overlap (pairs and walls); mean_overlap_fraction and "
                         "max_pair_overlap_fraction are over touching particle pairs"}
    try:
        pos = sim.positions
        d["particles_outside_bowl"] = int(watch.outside(pos).size)
        # an open-top bowl: particles thrown out over the rim are not leaks through the wall
        d["particles_left_through_open_top"] = int(watch.above_top(pos).size)
        d["final_kinetic_energy_J"] = sim.kinetic_energy
        d["final_rotational_kinetic_energy_J"] = sim.rotational_kinetic_energy
        d["final_time_s"] = sim.time
        c = sim.contact_statistics
        d["final_pair_contacts"] = c["pair_contacts"]
        if "liquid_bridges" in c:   # a wet bed: its bridges (pairs and walls) and their energies
            d["final_liquid_bridges"] = c["liquid_bridges"]
            d["dissipated_energy_J"] = c["dissipated_energy"]
    except Exception as exc:  # pragma: no cover - a broken state still gets a summary
        d["final_state_error"] = str(exc)
    return d
