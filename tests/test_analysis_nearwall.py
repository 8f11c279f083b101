"""The near-wall camera cell (section 3.6, Fig. 7)."""
import math

import numpy as np

from openmmdem.analysis import NearWallAccumulator, NearWallWindow

R = 0.036


def _at(angle, y, depth):
    r = R - depth
    return np.array([r * math.cos(angle), y, r * math.sin(angle)])


def _tangential(p, vt, vr=0.0, vy=0.0):
    a = math.atan2(p[2], p[0])
    return np.array([-vt * math.sin(a) + vr * math.cos(a), vy, vt * math.cos(a) + vr * math.sin(a)])


def test_window_geometry():
    w = NearWallWindow()
    half = 0.5 * 0.020 / R
    pts = np.array([_at(0.99 * half, 0.0101, 0.001), _at(1.01 * half, 0.010, 0.001),
                    _at(0.0, 0.0199, 0.0019), _at(0.0, 0.0201, 0.001), _at(0.0, 0.01, 0.0021),
                    _at(-0.99 * half, 0.0001, 0.0), _at(math.pi, 0.01, 0.001)])
    np.testing.assert_array_equal(w.contains(pts), [True, False, True, False, False, True, False])
    assert NearWallWindow(centre_angle=math.pi).contains(pts[-1:])[0]


def test_known_mean_of_a_synthetic_field():
    """Inside the window every particle moves at v_t = 0.446 m/s (plus radial and vertical
    noise that Eq. 17 must ignore); outside at 2 m/s: the window mean is 0.446 m/s."""
    rng = np.random.default_rng(0)
    n, f = 4000, 6
    a = rng.uniform(-0.5, 0.5, (f, n))
    y = rng.uniform(0.0, 0.03, (f, n))
    d = rng.uniform(0.0, 0.004, (f, n))
    pos = np.stack([(R - d) * np.cos(a), y, (R - d) * np.sin(a)], -1)
    w = NearWallWindow()
    vt = np.where(w.contains(pos), 0.446, 2.0)
    al = np.arctan2(pos[..., 2], pos[..., 0])
    vr, vy = rng.normal(0, 0.3, (f, n)), rng.normal(0, 0.3, (f, n))
    vel = np.stack([-vt * np.sin(al) + vr * np.cos(al), vy, vt * np.cos(al) + vr * np.sin(al)], -1)
    acc = NearWallAccumulator(n, w)
    acc.add(np.arange(3) * 1e-3, pos[:3], vel[:3])
    acc.add(np.arange(3, 6) * 1e-3, pos[3:], vel[3:])  # chunks stream
    res = acc.result()
    assert res.n_samples == w.contains(pos).sum() > 100
    assert abs(res.mean - 0.446) < 1e-12 and abs(res.crossing_mean - 0.446) < 1e-12
    assert res.std < 1e-7
    np.testing.assert_allclose(res.frame_mean, 0.446)


def test_crossings_are_averaged_like_the_camera():
    """One particle crosses twice: 2 save points at 1 m/s, out, 1 save point at 3 m/s.
    The camera averages the crossings ((1 + 3) / 2), the sample mean weights time (5 / 3)."""
    inside, outside = _at(0.0, 0.01, 0.001), _at(1.0, 0.01, 0.001)
    seq = [(inside, 1.0), (inside, 1.0), (outside, 9.0), (inside, 3.0)]
    pos = np.array([[p, outside] for p, _ in seq])
    vel = np.array([[_tangential(p, v, vr=0.2), _tangential(outside, 9.0)] for p, v in seq])
    acc = NearWallAccumulator(2)
    acc.add(np.arange(2.0), pos[:2], vel[:2])
    acc.add(np.arange(2.0, 4.0), pos[2:], vel[2:])
    res = acc.result()
    assert res.n_crossings == 2 and res.n_samples == 3
    assert abs(res.crossing_mean - 2.0) < 1e-12 and abs(res.mean - 5.0 / 3.0) < 1e-12
    assert np.isnan(res.frame_mean[2])
