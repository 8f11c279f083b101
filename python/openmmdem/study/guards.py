"""Stability guards: stop an unstable run early, with a message that says what to change.

An explicit DEM step that is too large for the stiffest contact shows up as growing overlaps,
absurd speeds, then non-finite positions.  :class:`StabilityMonitor` looks at all three every so
many steps; :func:`guarded_step` turns the plugin's "non-finite position" exception into the same
:class:`InstabilityError`.  Both call a ``flush`` callback first, so the run's files hold every
completed frame when the error propagates.
"""
import math
import re

import numpy as np
import openmm
from scipy.spatial import cKDTree

__all__ = ["InstabilityError", "StabilityMonitor", "guarded_step", "suggest_timestep", "pair_overlaps",
           "outside_container"]


class InstabilityError(RuntimeError):
    """The run became unstable.

    Parameters
    ----------
    reason : str
        What was seen (the message).
    step : int, optional
        The Context's step count.
    time : float, optional
        Simulated time (s).
    particle : int, optional
        The particle concerned.
    overlap : float, optional
        Largest overlap as a fraction of the diameter.
    speed : float, optional
        The particle's speed (m/s).
    timestep : float, optional
        The step in use (s).
    suggested_timestep : float, optional
        A safer step (s, :func:`suggest_timestep`).
    """

    def __init__(self, reason, step=None, time=None, particle=None, overlap=None, speed=None,
                 timestep=None, suggested_timestep=None):
        self.reason, self.step, self.time, self.particle = reason, step, time, particle
        self.overlap, self.speed = overlap, speed
        self.timestep, self.suggested_timestep = timestep, suggested_timestep
        where = f"at step {step}" if step is not None else "during the run"
        if time is not None:
            where += f" (t = {time:.6g} s)"
        parts = [f"unstable {where}: {reason}"]
        if particle is not None:
            parts.append(f"particle {particle}")
        if overlap is not None:
            parts.append(f"overlap {100 * overlap:.3g}% of its diameter")
        if speed is not None:
            parts.append(f"speed {speed:.3g} m/s")
        if suggested_timestep is not None:
            now = f" (now {timestep:.3g} s)" if timestep else ""
            parts.append(f"try a time step of {suggested_timestep:.3g} s or less{now}")
        super().__init__("; ".join(parts))


def suggest_timestep(timestep, mass, stiffness):
    """A safer time step: Eq. 14 with C = 0.1 (the paper's text), and at most half the current one.

    Parameters
    ----------
    timestep : float
        The step in use (s).
    mass : float
        The smallest effective mass (kg).
    stiffness : float
        The spring constant (N/m).

    Returns
    -------
    float
        The step (s).
    """
    return min(0.5 * timestep, 0.1 * math.sqrt(mass / stiffness))


def guarded_step(sim, n, flush=None):
    """Step a simulation; a "non-finite position" from the plugin becomes :class:`InstabilityError`.

    Parameters
    ----------
    sim : Simulation
        The simulation.
    n : int
        Steps to take.
    flush : callable, optional
        Called before raising, so the run's files are complete.
    """
    try:
        sim.step(n)
    except openmm.OpenMMException as exc:
        text = str(exc)
        if "non-finite" not in text and "not finite" not in text and "NaN" not in text:
            raise
        if flush is not None:
            flush()
        match = re.search(r"particle (\d+)", text)
        what = re.search(r"non-finite (angular velocity|position|velocity)", text)
        raise InstabilityError(
            f"the plugin found a non-finite {what.group(1) if what else 'value'}", step=_step(sim), time=_time(sim),
            particle=int(match.group(1)) if match else None, timestep=sim.timestep,
            suggested_timestep=_suggest(sim)) from exc


def _step(sim):
    try:
        return sim.step_count
    except Exception:  # the state may be unreadable after a failure
        return None


def _time(sim):
    try:
        return sim.time
    except Exception:
        return None


def _suggest(sim):
    if getattr(sim.scene, "contact_model", "linear") == "hertz_mindlin":
        # no constant stiffness: half the step, and no more than the scene's default (0.2 Rayleigh)
        return min(0.5 * sim.timestep, sim.scene.default_timestep())
    return suggest_timestep(sim.timestep, float(np.min(sim.masses)), sim.scene.stiffness)


class StabilityMonitor:
    """Checks a running simulation every ``every`` steps.

    The plugin reports the largest overlap of its last force evaluation; the monitor also keeps the
    largest one it has seen (``max_overlap_seen``, fraction of the diameter).

    Parameters
    ----------
    every : int, optional
        Steps between checks.
    max_overlap : float, optional
        Largest allowed overlap as a fraction of the smaller diameter (default 0.2; Table 2's spring
        keeps them near 1 %, Cleary and Hoyer saw 15 % at most).
    max_speed : float, optional
        Largest allowed speed (m/s; default 10 m/s or 5 tip speeds at ``rpm``, whichever is larger).
    rpm : float, optional
        The impeller's speed (revolutions per minute).
    tip_radius : float, optional
        Its tip radius (m).
    container : (float, float) or object, optional
        (radius, height) of the bowl in m, or an object whose ``outside(positions)`` gives the
        indices of escaped particles (and whose boolean array ``gone``, if it has one, marks those
        that left through an open top: their speed is not checked).
    flush : callable, optional
        Called before raising, so the run's files are complete.
    """

    def __init__(self, every=100, max_overlap=0.2, max_speed=None, rpm=0.0, tip_radius=0.033,
                 container=None, flush=None):
        self.every = max(1, int(every))
        self.max_overlap = float(max_overlap)
        tip = 2.0 * math.pi * abs(rpm) / 60.0 * tip_radius
        self.max_speed = float(max_speed) if max_speed is not None else max(10.0, 5.0 * tip)
        self.container = container
        self.flush = flush
        self.max_overlap_seen = 0.0

    def _fail(self, sim, reason, **kw):
        if self.flush is not None:
            self.flush()
        raise InstabilityError(reason, step=_step(sim), time=_time(sim), timestep=sim.timestep,
                               suggested_timestep=_suggest(sim), **kw)

    def check(self, sim):
        """Check a simulation now.

        Parameters
        ----------
        sim : Simulation
            The running simulation.

        Returns
        -------
        float
            The largest overlap of the last force evaluation, as a fraction of the smallest diameter.

        Raises
        ------
        InstabilityError
            When a value is not finite, a particle is too fast or has left the container, or an overlap
            exceeds ``max_overlap`` (``flush`` is called first).
        """
        pos, vel = sim.positions, sim.velocities
        bad = np.flatnonzero(~np.all(np.isfinite(pos) & np.isfinite(vel), axis=1))
        if bad.size:
            self._fail(sim, "a position or velocity is not finite", particle=int(bad[0]))
        speed = np.linalg.norm(vel, axis=1)
        gone = getattr(self.container, "gone", None)   # thrown out over an open top: free fall
        if gone is not None:
            speed[gone] = 0.0
        fast = int(np.argmax(speed))
        if speed[fast] > self.max_speed:
            self._fail(sim, f"a particle moves faster than the limit of {self.max_speed:.3g} m/s",
                       particle=fast, speed=float(speed[fast]))
        d_min = 2.0 * float(np.min(sim.radii))
        overlap = sim.contact_statistics["max_overlap"] / d_min
        self.max_overlap_seen = max(self.max_overlap_seen, overlap)
        if overlap > self.max_overlap:
            self._fail(sim, f"an overlap exceeds {100 * self.max_overlap:.3g}% of the diameter",
                       particle=_deepest_pair_particle(pos, sim.radii), overlap=overlap)
        if self.container is not None:
            out = (self.container.outside(pos) if hasattr(self.container, "outside")
                   else outside_container(pos, *self.container))
            if out.size:
                self._fail(sim, f"{out.size} particle(s) left the bowl", particle=int(out[0]))
        return overlap


def outside_container(positions, radius, height):
    """Centres outside the cylinder r <= ``radius``, 0 <= y <= ``height``.

    Parameters
    ----------
    positions : (N, 3) array_like
        Particle centres (m).
    radius : float
        The cylinder's radius (m).
    height : float
        Its height above y = 0 (m).

    Returns
    -------
    numpy.ndarray
        Indices of the centres outside.
    """
    r = np.hypot(positions[:, 0], positions[:, 2])
    return np.flatnonzero(~((r <= radius) & (positions[:, 1] >= 0.0) & (positions[:, 1] <= height)))


def pair_overlaps(positions, radii):
    """Overlapping particle pairs, from a k-d tree.

    Parameters
    ----------
    positions : (N, 3) array_like
        Particle centres (m).
    radii : (N,) array_like
        Particle radii (m).

    Returns
    -------
    pairs : (P, 2) numpy.ndarray
        The overlapping pairs (indices).
    overlaps : (P,) numpy.ndarray
        Their overlaps (m).
    """
    tree = cKDTree(positions)
    pairs = tree.query_pairs(2.0 * float(np.max(radii)), output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros((0, 2), int), np.zeros(0)
    d = np.linalg.norm(positions[pairs[:, 0]] - positions[pairs[:, 1]], axis=1)
    depth = radii[pairs[:, 0]] + radii[pairs[:, 1]] - d
    keep = depth > 0
    return pairs[keep], depth[keep]


def _deepest_pair_particle(positions, radii):
    """The particle of the most overlapping pair (None if no pair overlaps: a wall contact)."""
    pairs, depth = pair_overlaps(positions, radii)
    if len(depth) == 0:
        return None
    return int(pairs[int(np.argmax(depth)), 0])
