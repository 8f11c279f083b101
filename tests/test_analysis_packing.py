"""Packing density, Eq. 18, with cut-cell volumes (Figs. 12, 13)."""
import math
import os
import sys

import numpy as np
import pytest
from scipy.integrate import quad

sys.path.insert(0, os.path.dirname(__file__))
import synthetic_run as syn  # noqa: E402

from openmmdem.analysis import (ExcludedRegion, HorizontalGrid, SectionAccumulator, VerticalGrid,  # noqa: E402
                                analyze_run, box_free_volumes, impeller_motion, load_run,
                                packing_density, to_blade_frame, wedge_free_volumes)
from openmmdem.analysis.cutcell import SIGMA_COEFFICIENT, VerticalRayTester, _winding_number  # noqa: E402

R = 0.036


def _square_in_disk(x0, x1, z0, z1, r=R):
    """Exact area of [x0, x1] x [z0, z1] inside the disk of radius r (1-D quadrature of chords)."""
    def chord(x):
        h = math.sqrt(max(r * r - x * x, 0.0))
        return max(min(z1, h) - max(z0, -h), 0.0)
    a, b = max(x0, -r), min(x1, r)
    return quad(chord, a, b, limit=200, points=[p for p in (-r, r) if a < p < b])[0] if b > a else 0.0


@pytest.mark.parametrize("n_sub", [8, 16])
def test_cut_cells_against_the_cylinder(n_sub):
    g = HorizontalGrid()
    lo, hi = g.cell_bounds()
    lo, hi = lo[6], hi[6]  # slab 27-31.5 mm: the bowl wall only
    vol = box_free_volumes(lo, hi, ExcludedRegion(), n_sub=n_sub, seed=3)
    exact = np.array([[_square_in_disk(l[0], h[0], l[2], h[2]) for l, h in zip(lr, hr)]
                      for lr, hr in zip(lo, hi)]) * g.slab_height
    cut = (exact > 0) & (exact < 0.999999 * g.cell_size ** 2 * g.slab_height)
    assert cut.sum() > 40 and np.all(vol.sampled[cut])
    np.testing.assert_allclose(vol.free[~cut], exact[~cut], rtol=1e-12, atol=1e-18)
    err = vol.free[cut] - exact[cut]
    sigma = SIGMA_COEFFICIENT / n_sub ** 2 * vol.volume[cut]
    np.testing.assert_allclose(vol.sigma[cut], sigma)
    assert np.all(np.abs(err) <= 4 * sigma)      # every cell within 4 stated sigmas
    assert np.sqrt(np.mean(err ** 2)) <= sigma.mean()  # and the spread within one
    assert abs(err.sum()) <= 4 * math.sqrt(np.sum(sigma ** 2))  # unbiased


def test_impeller_volume_is_removed():
    iv, it = syn.impeller_mesh()
    region = ExcludedRegion(impeller_vertices=iv, impeller_triangles=it)
    g = HorizontalGrid()
    lo, hi = g.cell_bounds()
    with_imp = box_free_volumes(lo[:4], hi[:4], region, n_sub=8)
    without = box_free_volumes(lo[:4], hi[:4], ExcludedRegion(), n_sub=8, seed=1)
    removed = without.free.sum() - with_imp.free.sum()
    sig = math.sqrt(np.sum(with_imp.sigma ** 2) + np.sum(without.sigma ** 2))
    assert abs(removed - syn.impeller_volume()) <= 4 * sig
    # vertical wedges: the three copies together hold the whole impeller below 18 mm
    vg = VerticalGrid()
    vw = wedge_free_volumes(vg, region, n_sub=8)
    v0 = wedge_free_volumes(vg, ExcludedRegion(), n_sub=8)
    np.testing.assert_allclose(v0.free.sum(), math.pi * R ** 2 * 0.065, rtol=1e-12)
    assert abs(v0.free.sum() - vw.free.sum() - syn.impeller_volume()) <= 4 * math.sqrt(np.sum(vw.sigma ** 2))


def test_vertical_ray_parity_matches_winding_number():
    bodies = syn.impeller_bodies()
    rng = np.random.default_rng(0)
    for b in bodies:
        lo, hi = b.bounds
        p = rng.uniform(lo - 1e-3, hi + 1e-3, (4000, 3))
        inside = VerticalRayTester(b.triangles)(p)
        assert 0 < inside.sum() < len(p)
        np.testing.assert_array_equal(inside, _winding_number(p, b.triangles) > 0.5)


@pytest.fixture(scope="module")
def random_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("random")
    truth = syn.write_run(d, "random", n_particles=20000, n_frames=8, seed=5)
    return d, truth


def test_random_particles_give_eq18_density(random_run):
    d, truth = random_run
    run = load_run(d)
    m = impeller_motion(run)
    ref = m.angle[0]
    acc = SectionAccumulator(HorizontalGrid(), run.radii)
    for c in run.iter_frames(chunk_size=4):
        acc.add(to_blade_frame(c, m, ref))
    sec = acc.result()
    imp = run.impeller
    region = ExcludedRegion(impeller_vertices=imp.vertices_at(ref), impeller_triangles=imp.triangles)
    vol = box_free_volumes(*HorizontalGrid().cell_bounds(), region)
    pd = packing_density(sec, vol)
    expected = truth["packing_density"]
    # Poisson counts: the expected count n = N_frames * rho_n * V_free per cell.
    vp = 4 / 3 * math.pi * 1e-3 ** 3
    n_exp = sec.n_frames * expected / vp * vol.free
    ok = np.isfinite(pd.density) & (n_exp > 20)
    z = (pd.density[ok] - expected) / (expected / np.sqrt(n_exp[ok]))
    assert ok.sum() > 1500 and np.abs(z).max() < 5.5 and abs(z.mean()) < 0.15
    cut = ok & vol.sampled & (vol.free < 0.95 * vol.volume)
    assert cut.sum() > 300
    # the cut cells on their own are right (without the cut-cell correction they would be low)
    zc = (pd.density[cut] - expected) / (expected / np.sqrt(n_exp[cut]))
    assert abs(zc.mean()) < 4 / math.sqrt(cut.sum())
    full = sec.volume_sum[cut] / sec.n_frames / vol.volume[cut]
    assert full.mean() < 0.85 * expected
    assert abs(pd.mean - expected) < 0.01 * expected


def test_analyze_run_packing_on_random_run(random_run, tmp_path):
    d, truth = random_run
    with pytest.warns(UserWarning, match="steady state"):
        rep = analyze_run(d, out=tmp_path, figures_too=False)
    s = rep.summary
    assert abs(s["mean_packing_density"] - truth["packing_density"]) < 0.01 * truth["packing_density"]
    assert abs(s["mean_packing_density_vertical"] - truth["packing_density"]) < 0.01 * truth["packing_density"]
