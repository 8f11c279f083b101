"""Prescribed motion of meshes, and the one rotation convention the whole package uses.

Sense of rotation: the right-hand rule, as in LIGGGHTS (``fix move/mesh rotate``), EDEM, trimesh
and scipy.  A positive angle, or a positive RPM, about ``axis`` turns the geometry counter-clockwise
seen from the tip of ``axis`` looking back at the origin; for ``axis=(0, 1, 0)`` the +z direction is
carried towards +x.  The angular velocity vector is ``omega * axis``.

The Mi-Pro impeller of the paper turns the other way, +x towards +z seen with y up (clockwise seen
from above): :data:`openmmdem.geometry.MIPRO_AXIS` is ``(0, -1, 0)`` so that a positive RPM is
the paper's sense.  The analysis reports Eq. 17's tangential velocity positive in whatever sense the
impeller turns.

Files record the convention (:data:`ROTATION_CONVENTION`): frames.h5 in its attribute
``rotation_convention``, checkpoints in their header.  Files written before it (when a positive RPM
turned left-handed) are converted on reading (frames.h5: the same motion, right-handed about the
reversed axis) or refused (checkpoints: they depend on the script that reads them).
"""
import math

import numpy as np

from .units import quantity, vector

__all__ = ["Rotation", "rotate_about_axis", "angular_velocity_vector", "ROTATION_CONVENTION"]

ROTATION_CONVENTION = "right-hand rule"


def _unit(axis):
    axis = vector(axis, "rotation axis", nonzero=True)
    norm = np.linalg.norm(axis)
    if not np.isfinite(norm) or norm == 0.0:  # finite entries whose norm overflows or underflows
        raise ValueError(f"rotation axis must be a finite non-zero 3-vector, got {axis.tolist()}")
    return axis / norm


def rotate_about_axis(points, angle, axis=(0.0, 1.0, 0.0), origin=(0.0, 0.0, 0.0)):
    """Turn ``points`` by ``angle`` about a line, by the right-hand rule.

    Parameters
    ----------
    points : array_like, shape (..., 3)
        Points (or, with ``origin`` zero, vectors) in metres (any unit of length).
    angle : float
        Angle in radians; positive turns counter-clockwise seen from the tip of ``axis``
        (for ``axis=(0, 1, 0)``: ``x' = x cos(angle) + z sin(angle)``, ``z' = -x sin(angle) + z cos(angle)``).
        Use ``-angle`` to turn back.
    axis : array_like, shape (3,)
        Direction of the axis (normalised here; must not be zero).
    origin : array_like, shape (3,)
        A point on the axis, in the unit of ``points``.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        The turned points.
    """
    a = _unit(axis)
    o = np.asarray(origin, dtype=float).reshape(3)
    p = np.asarray(points, dtype=float) - o
    # Rodrigues' formula.
    c, s = math.cos(angle), math.sin(angle)
    cross = np.cross(a, p)
    dot = p @ a
    return o + p * c + cross * s + np.multiply.outer(dot, a) * (1.0 - c)


def angular_velocity_vector(rpm, axis=(0.0, 1.0, 0.0)):
    """The angular velocity vector of a turn at ``rpm`` about ``axis``.

    Parameters
    ----------
    rpm : float
        Speed in revolutions per minute (positive: right-handed about ``axis``).
    axis : array_like, shape (3,)
        Direction of the axis (normalised here).

    Returns
    -------
    numpy.ndarray, shape (3,)
        omega in rad/s.
    """
    return _unit(axis) * (2.0 * math.pi * quantity(rpm, "rpm", "rpm") / 60.0)


class Rotation:
    """Rotation of a mesh about a fixed line at a speed that a script may change between steps.

    Parameters
    ----------
    rpm : float or openmm.unit.Quantity
        Initial speed in revolutions per minute; positive turns right-handed about ``axis``
        (counter-clockwise seen from its tip).  A Quantity may be an angular speed
        (``2 * unit.radian / unit.second``) or a rate read as revolutions per time (``250 / unit.minute``).
    axis : array_like, shape (3,)
        Direction of the rotation axis (normalised here).
    origin : array_like, shape (3,), or openmm.unit.Quantity
        A point on the axis, in metres.
    """

    def __init__(self, rpm=0.0, axis=(0.0, 1.0, 0.0), origin=(0.0, 0.0, 0.0)):
        self.rpm = quantity(rpm, "rpm", "rpm")
        self.axis = _unit(axis)
        self.origin = vector(origin, "rotation origin", "length")

    @property
    def omega(self):
        """Angular speed in rad/s (signed: positive is right-handed about :attr:`axis`)."""
        return 2.0 * math.pi * self.rpm / 60.0

    @property
    def engine_axis(self):
        """The axis handed to the C++ engine, whose positive sense is a left-handed turn: ``-axis``
        (a left-handed turn about ``-axis`` is the right-handed turn about ``axis``)."""
        return -self.axis + 0.0   # + 0.0: no negative zeros

    def __repr__(self):
        return f"Rotation(rpm={self.rpm}, axis={tuple(self.axis)}, origin={tuple(self.origin)})"
