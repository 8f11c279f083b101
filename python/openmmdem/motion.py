"""Prescribed motion of meshes, and the one rotation convention the whole package uses.

Sense of rotation (the paper's, DESIGN.md section 3): a positive angle, or a positive RPM, turns
the geometry so that, for ``axis=(0, 1, 0)``, the +x direction is carried towards +z.  That is a
*left-handed* turn about ``axis`` (a right-handed turn about ``-axis``).  With this sense the
paper's Eq. 17, ``v_t = v_z cos(a) - v_x sin(a)``, is positive in the impeller's direction.
"""
import math

import numpy as np

from .units import quantity, vector

__all__ = ["Rotation", "rotate_about_axis", "angular_velocity_vector"]


def _unit(axis):
    axis = vector(axis, "rotation axis", nonzero=True)
    norm = np.linalg.norm(axis)
    if not np.isfinite(norm) or norm == 0.0:  # finite entries whose norm overflows or underflows
        raise ValueError(f"rotation axis must be a finite non-zero 3-vector, got {axis.tolist()}")
    return axis / norm


def rotate_about_axis(points, angle, axis=(0.0, 1.0, 0.0), origin=(0.0, 0.0, 0.0)):
    """Rotate ``points`` (..., 3) by ``angle`` radians in the package's sense about a line.

    For ``axis=(0, 1, 0)`` this is ``x' = x cos(angle) - z sin(angle)``,
    ``z' = x sin(angle) + z cos(angle)``: +x goes towards +z for a positive angle.
    Use ``-angle`` to rotate back.
    """
    a = _unit(axis)
    o = np.asarray(origin, dtype=float).reshape(3)
    p = np.asarray(points, dtype=float) - o
    # Rodrigues' formula for a right-handed turn by -angle about a.
    c, s = math.cos(angle), -math.sin(angle)
    cross = np.cross(a, p)
    dot = p @ a
    return o + p * c + cross * s + np.multiply.outer(dot, a) * (1.0 - c)


def angular_velocity_vector(rpm, axis=(0.0, 1.0, 0.0)):
    """The angular velocity (rad/s, a 3-vector) of a turn at ``rpm`` in the package's sense."""
    return -_unit(axis) * (2.0 * math.pi * quantity(rpm, "rpm", "rpm") / 60.0)


class Rotation:
    """Rotation of a mesh about a fixed line at a speed that a script may change between steps.

    Parameters
    ----------
    rpm : float or openmm.unit.Quantity
        Initial speed in revolutions per minute (positive: +x towards +z for axis +y); a Quantity
        may be an angular speed (``2 * unit.radian / unit.second``) or a rate read as revolutions
        per time (``250 / unit.minute``).
    axis : 3-vector
        Direction of the rotation axis (normalised here).
    origin : 3-vector or openmm.unit.Quantity
        A point on the axis, in metres.
    """

    def __init__(self, rpm=0.0, axis=(0.0, 1.0, 0.0), origin=(0.0, 0.0, 0.0)):
        self.rpm = quantity(rpm, "rpm", "rpm")
        self.axis = _unit(axis)
        self.origin = vector(origin, "rotation origin", "length")

    @property
    def omega(self):
        """Angular speed in rad/s (signed, the package's sense)."""
        return 2.0 * math.pi * self.rpm / 60.0

    def __repr__(self):
        return f"Rotation(rpm={self.rpm}, axis={tuple(self.axis)}, origin={tuple(self.origin)})"
