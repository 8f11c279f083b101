"""The blade-relative frame of section 3.7.

Each save point is turned back about the impeller axis by the impeller's turn since the
reference save point (the first one analysed), positions *and* velocity vectors, so the
impeller stands still in the result.  The blade-relative velocity then subtracts the
impeller's own velocity omega x r at the particle (Eq. 7: speed omega*r, tangential).

omega comes from the recorded mesh angles (central differences in time of the unwrapped
impeller angle, so a speed schedule such as the paper's jog is followed); only when a run
has no impeller angles (or a single save point) does it fall back on the ``rpm`` parameter.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..motion import angular_velocity_vector, rotate_about_axis
from .io import AnalysisError, Frames

__all__ = ["ImpellerMotion", "BladeFrames", "impeller_motion", "to_blade_frame", "blade_centre_angle"]


@dataclass
class ImpellerMotion:
    """How the impeller turned at every save point of a run (the right-hand rule about ``axis``).

    Parameters
    ----------
    time : (F,) numpy.ndarray
        Save-point times (s).
    angle : (F,) numpy.ndarray
        Impeller angle (rad, unwrapped), right-handed about ``axis``.
    omega : (F,) numpy.ndarray
        Angular speed (rad/s), signed the same way.
    axis : (3,) numpy.ndarray
        Unit vector of the rotation axis.
    origin : (3,) numpy.ndarray
        A point on the axis (m).
    source : str
        Where omega came from: "mesh_angles" or "rpm parameter".
    """
    time: np.ndarray
    angle: np.ndarray
    omega: np.ndarray
    axis: np.ndarray
    origin: np.ndarray
    source: str

    @property
    def sense(self):
        """+1.0 when the impeller carries +x towards +z about the vertical y axis (the paper's
        sense: clockwise seen from above), -1.0 when it turns the other way.  Eq. 17 is reported
        as ``sense * (v_z cos a - v_x sin a)``, positive in the impeller's own direction.  Taken
        from the median speed; an impeller at rest counts as turning at a positive speed."""
        omega = float(np.median(self.omega)) if len(self.omega) else 0.0
        spin_y = (omega if omega != 0.0 else 1.0) * float(self.axis[1])
        return 1.0 if spin_y < 0.0 else -1.0


def impeller_motion(run):
    """How the impeller of a run turned.

    Parameters
    ----------
    run : openmmdem.analysis.io.Run
        The run.

    Returns
    -------
    ImpellerMotion
        Angles (rad) and speeds (rad/s) at every save point, from the recorded mesh angles (or the
        ``rpm`` parameter when there are none).

    Raises
    ------
    AnalysisError
        When neither is there.
    """
    imp = run.impeller
    axis = np.array([0.0, 1.0, 0.0]) if imp is None else imp.axis
    origin = np.zeros(3) if imp is None else imp.origin
    if imp is not None and run.n_frames > 1:
        angle = np.unwrap(run.mesh_angles[:, run.impeller_index])
        omega = np.gradient(angle, run.time)
        return ImpellerMotion(run.time, angle, omega, axis, origin, "mesh_angles")
    if run.rpm is None:
        raise AnalysisError("cannot find the impeller's speed: no rotating mesh with recorded "
                            "angles and no 'rpm' run parameter")
    omega = np.full(run.n_frames, 2.0 * math.pi * run.rpm / 60.0)
    if imp is not None:
        angle = run.mesh_angles[:, run.impeller_index].astype(float)
    else:
        angle = omega * (run.time - run.time[0])
    return ImpellerMotion(run.time, angle, omega, axis, origin, "rpm parameter")


@dataclass
class BladeFrames:
    """Save points seen from the impeller at ``reference_angle`` (the blade frame).

    Parameters
    ----------
    time : (F,) numpy.ndarray
        Save-point times (s).
    positions : (F, N, 3) numpy.ndarray
        Particle centres turned into the blade frame (m).
    velocities : (F, N, 3) numpy.ndarray
        Velocities turned the same way (m/s).
    relative_velocities : (F, N, 3) numpy.ndarray
        Velocities relative to the turning blades, ``velocities - omega x r`` (m/s).
    omega : (F,) numpy.ndarray
        The impeller's angular speed (rad/s).
    reference_angle : float
        The impeller angle (rad) the frame stands still at.
    sense : float
        The impeller's :attr:`ImpellerMotion.sense` (+1 or -1).
    """
    time: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    relative_velocities: np.ndarray
    omega: np.ndarray
    reference_angle: float
    sense: float = 1.0


def to_blade_frame(frames: Frames, motion: ImpellerMotion, reference_angle: float) -> BladeFrames:
    """Turn a chunk of save points into the blade frame.

    Parameters
    ----------
    frames : Frames
        Consecutive save points of the run.
    motion : ImpellerMotion
        The run's :func:`impeller_motion`.
    reference_angle : float
        Impeller angle (rad) the frame stands still at (the first save point analysed).

    Returns
    -------
    BladeFrames
        Positions (m), velocities and blade-relative velocities (m/s) in that frame.
    """
    pos = np.empty_like(frames.positions)
    vel = np.empty_like(frames.velocities)
    rel = np.empty_like(frames.velocities)
    angle = motion.angle[frames.index]
    omega = motion.omega[frames.index]
    for k in range(len(frames)):
        back = reference_angle - angle[k]
        pos[k] = rotate_about_axis(frames.positions[k], back, motion.axis, motion.origin)
        vel[k] = rotate_about_axis(frames.velocities[k], back, motion.axis, (0.0, 0.0, 0.0))
        # omega x r is the same vector field in every frame turned about the axis.
        w = angular_velocity_vector(omega[k] * 60.0 / (2.0 * math.pi), motion.axis)
        rel[k] = vel[k] - np.cross(w, pos[k] - motion.origin)
    return BladeFrames(frames.time, pos, vel, rel, omega, float(reference_angle), motion.sense)


def blade_centre_angle(vertices, triangles, n_blades=3):
    """Polar angle of a blade of an ``n_blades``-fold impeller mesh.

    The triangle-area weighted circular mean of ``n_blades * angle`` of the triangle centroids,
    divided by ``n_blades``.  An axisymmetric hub adds nothing to that mean, so this is the angle of
    the blades' surface "centre of area".

    Parameters
    ----------
    vertices : (V, 3) array_like
        The impeller's vertices at the angle wanted (m).
    triangles : (T, 3) array_like
        Its triangles (vertex indices).
    n_blades : int, optional
        The number of blades.

    Returns
    -------
    float
        The angle (rad, polar angle atan2(z, x)), in (-pi/n, pi/n]; 0 for a mesh without blades.
    """
    v = np.asarray(vertices, float)[np.asarray(triangles)]
    area = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    c = v.mean(axis=1)
    s = np.sum(area * np.exp(1j * n_blades * np.arctan2(c[:, 2], c[:, 0])))
    return float(np.angle(s) / n_blades) if abs(s) > 0 else 0.0
