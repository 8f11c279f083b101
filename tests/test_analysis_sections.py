"""Horizontal and vertical sections (Figs. 9, 10) and the tangential profile (Fig. 11)."""
import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
import synthetic_run as syn  # noqa: E402

from openmmdem.analysis import (HorizontalGrid, ProfileAccumulator, SectionAccumulator,  # noqa: E402
                                VerticalGrid, impeller_motion, load_run, to_blade_frame)
from openmmdem.motion import rotate_about_axis  # noqa: E402


@pytest.fixture(scope="module")
def solid(tmp_path_factory):
    d = tmp_path_factory.mktemp("solid")
    truth = syn.write_run(d, "solid_body", n_particles=3000, n_frames=12)
    return load_run(d), truth


def _blade_chunks(run):
    m = impeller_motion(run)
    for c in run.iter_frames(chunk_size=5):
        yield c, to_blade_frame(c, m, m.angle[0])


def test_horizontal_grid_matches_paper():
    g = HorizontalGrid()
    assert g.shape == (12, 16, 16)
    np.testing.assert_allclose(g.y_edges[[0, -1]], [0.0, 0.054])
    np.testing.assert_allclose(g.x_edges[[0, -1]], [-0.036, 0.036])
    assert HorizontalGrid(cell_size=3e-3).shape == (12, 24, 24)
    assert HorizontalGrid(cell_size=6e-3).shape == (12, 12, 12)
    idx = g.flat_index(np.array([[0.001, 0.001, 0.001], [0.0, -0.001, 0.0], [0.0, 0.06, 0.0]]))
    assert idx[0] == (0 * 16 + 8) * 16 + 8 and idx[1] == -1 and idx[2] == -1


def test_solid_body_sections_are_at_rest_relative_to_blade(solid):
    run, _ = solid
    h = SectionAccumulator(HorizontalGrid(), run.radii)
    v = SectionAccumulator(VerticalGrid(), run.radii)
    for _, b in _blade_chunks(run):
        h.add(b)
        v.add(b)
    for res in (h.result(), v.result()):
        assert res.n_frames == run.n_frames
        assert res.count.sum() > 0.9 * run.n_particles * run.n_frames
        for k, mean in res.mean.items():
            assert np.nanmax(np.abs(mean)) < 1e-12, k


def test_known_radial_and_vertical_flow(solid):
    """Lab velocity omega x r + u_r r_hat + u_y y_hat: blade-relative v_r = u_r, v_y = u_y,
    v_t = 0 in every cell, and the quiver components are the cell means of u_r r_hat."""
    run, truth = solid
    u_r, u_y = 0.05, -0.02
    h = SectionAccumulator(HorizontalGrid(), run.radii)
    v = SectionAccumulator(VerticalGrid(), run.radii)
    ex, n = np.zeros(h.n_bins), np.zeros(h.n_bins)
    for c, _ in _blade_chunks(run):
        p = c.positions
        r_hat = p * [1, 0, 1] / np.hypot(p[..., 0], p[..., 2])[..., None]
        c.velocities = c.velocities + u_r * r_hat + [0.0, u_y, 0.0]
        b = to_blade_frame(c, impeller_motion(run), impeller_motion(run).angle[0])
        h.add(b)
        v.add(b)
        idx = HorizontalGrid().flat_index(b.positions).ravel()
        rb = b.positions * [1, 0, 1] / np.hypot(b.positions[..., 0], b.positions[..., 2])[..., None]
        ok = idx >= 0
        ex += np.bincount(idx[ok], weights=u_r * rb[..., 0].ravel()[ok], minlength=h.n_bins)
        n += np.bincount(idx[ok], minlength=h.n_bins)
    for res in (h.result(), v.result()):
        ok = res.count > 0
        np.testing.assert_allclose(res.mean["v_r"][ok], u_r, atol=1e-12)
        np.testing.assert_allclose(res.mean["v_y"][ok], u_y, atol=1e-12)
        np.testing.assert_allclose(res.mean["v_t"][ok], 0.0, atol=1e-12)
    hr = h.result()
    ok = n > 0
    np.testing.assert_allclose(hr.mean["v_x"].ravel()[ok], ex[ok] / n[ok], atol=1e-12)


def test_vertical_wedges_fold_three_copies():
    g = VerticalGrid(blade_angle=0.4)
    assert g.shape == (12, 8, 15) and g.n_copies == 3
    r, y = 0.02, 0.01
    for behind_deg, copy in [(5, 0), (15, 1), (45, 2), (115, 0)]:
        theta = 0.4 - math.radians(behind_deg) - copy * 2 * math.pi / 3
        p = np.array([[r * math.cos(theta), y, r * math.sin(theta)]])
        k = g.flat_index(p)[0]
        assert k // (8 * 15) == behind_deg // 10
        assert (k // 15) % 8 == 4 and k % 15 == 2
    assert VerticalGrid(fold_deg=360).n_wedges == 36


def test_blade_relative_sections_use_first_save_point_angle(solid):
    """A particle fixed in the lab shows up, in the blade frame, spread backwards over the
    wedges from its first-save-point position (the frame follows the impeller)."""
    run, _ = solid
    m = impeller_motion(run)
    c = run.read_frames(0, run.n_frames)
    c.positions[:] = rotate_about_axis(np.array([0.02, 0.01, 0.0]), m.angle[0] - m.angle[0])
    b = to_blade_frame(c, m, m.angle[0])
    psi = VerticalGrid(blade_angle=0.0).angle_behind(b.positions[:, 0])
    np.testing.assert_allclose(psi, np.mod(m.angle - m.angle[0], 2 * math.pi / 3), atol=1e-12)


def test_tangential_profile_of_solid_body_rotation(solid):
    run, truth = solid
    acc = ProfileAccumulator(min_samples=5)
    for c in run.iter_frames(chunk_size=5):
        acc.add(c.positions, c.velocities)
    prof = acc.result()
    np.testing.assert_allclose(prof.heights, [0.006, 0.018, 0.030, 0.042, 0.054])
    assert prof.count.shape == (5, 18)
    for k in range(4):  # the 54 mm band is half above the fill height: fewer samples, same law
        ok = np.isfinite(prof.v_t[k])
        assert ok.sum() >= 14
        np.testing.assert_allclose(prof.v_t[k][ok], truth["omega"] * prof.mean_radius[k][ok], rtol=1e-12)
        # the bin mean sits within half a bin of omega * bin centre
        assert np.all(np.abs(prof.v_t[k][ok] - truth["omega"] * prof.r_centres[ok]) <= truth["omega"] * 1e-3)
    few = (prof.count > 0) & (prof.count < 5)
    assert np.all(np.isnan(prof.v_t[few]))
