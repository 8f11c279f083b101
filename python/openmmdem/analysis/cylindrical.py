"""Cylindrical components about the bowl axis (the y axis through the origin).

The paper's Eq. 17: with a = atan2(z, x), the tangential component of a horizontal vector is
v_t = v_z cos(a) - v_x sin(a), positive from +x towards +z, the paper's impeller's direction.
An impeller that turns the other way gets ``sense=-1`` (see
:attr:`openmmdem.analysis.ImpellerMotion.sense`), so v_t is always positive in the impeller's own
direction of turning.  The radial component is v_r = v_x cos(a) + v_z sin(a), positive away from
the axis.
"""
import numpy as np

__all__ = ["radial_distance", "polar_angle", "tangential_component", "radial_component"]


def radial_distance(positions):
    """Distance from the y axis.

    Parameters
    ----------
    positions : array_like, shape (..., 3)
        Points, m.

    Returns
    -------
    numpy.ndarray, shape (...,)
        sqrt(x^2 + z^2), m.
    """
    p = np.asarray(positions)
    return np.hypot(p[..., 0], p[..., 2])


def polar_angle(positions):
    """Polar angle about the y axis.

    Parameters
    ----------
    positions : array_like, shape (..., 3)
        Points, m.

    Returns
    -------
    numpy.ndarray, shape (...,)
        a = atan2(z, x) in (-pi, pi] rad, increasing from +x towards +z.
    """
    p = np.asarray(positions)
    return np.arctan2(p[..., 2], p[..., 0])


def tangential_component(positions, vectors, sense=1.0):
    """Eq. 17, positive in the impeller's direction of turning.

    Parameters
    ----------
    positions : array_like, shape (..., 3)
        Where the vectors are taken, m.
    vectors : array_like, shape (..., 3)
        Velocities (m/s) or any other vectors.
    sense : {1.0, -1.0}
        +1 for an impeller that carries +x towards +z (the paper's), -1 for one turning the
        other way.

    Returns
    -------
    numpy.ndarray, shape (...,)
        ``sense * (v_z cos(a) - v_x sin(a))`` in the units of ``vectors``.
    """
    a = polar_angle(positions)
    v = np.asarray(vectors)
    return sense * (v[..., 2] * np.cos(a) - v[..., 0] * np.sin(a))


def radial_component(positions, vectors):
    """Radial component, outward positive.

    Parameters
    ----------
    positions : array_like, shape (..., 3)
        Where the vectors are taken, m.
    vectors : array_like, shape (..., 3)
        Velocities (m/s) or any other vectors.

    Returns
    -------
    numpy.ndarray, shape (...,)
        v_r = v_x cos(a) + v_z sin(a), in the units of ``vectors``.
    """
    a = polar_angle(positions)
    v = np.asarray(vectors)
    return v[..., 0] * np.cos(a) + v[..., 2] * np.sin(a)
