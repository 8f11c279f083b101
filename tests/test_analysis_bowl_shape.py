"""The analysis takes the bowl's wall from its mesh: a conical bowl (tests/granulator_shapes.py,
radius 22 mm at the floor to 30 mm at the 40 mm rim) gets cut-cell volumes equal to the cone's
analytic volumes, the tangential-velocity heights follow the blades, and the Mi-Pro keeps the
paper's cylinder and heights."""
import math
import os
import sys

import h5py
import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
import granulator_shapes as gs  # noqa: E402
import synthetic_run as syn  # noqa: E402

from openmmdem.analysis import analyze_run  # noqa: E402
from openmmdem.analysis.cutcell import ExcludedRegion, box_free_volumes, wedge_free_volumes  # noqa: E402
from openmmdem.analysis.grids import HorizontalGrid, VerticalGrid  # noqa: E402
from openmmdem.analysis.profiles import PAPER_HEIGHTS, profile_heights  # noqa: E402
from openmmdem.geometry import mipro_bowl  # noqa: E402
from openmmdem.geometry.granulator import measure_cavity, wall_profile  # noqa: E402
from openmmdem.study.granulator import load_geometry  # noqa: E402

MM = 1e-3
R0, R1, H = gs.CONE_BOTTOM * MM, gs.CONE_TOP * MM, gs.H_BOWL * MM


def cone_radius(y):
    return R0 + (R1 - R0) * np.asarray(y) / H


def frustum(y0, y1):
    """Volume (m^3) of the cone's cavity between heights y0 and y1 (m)."""
    a, b = cone_radius(y0), cone_radius(y1)
    return math.pi / 3.0 * (y1 - y0) * (a * a + a * b + b * b)


@pytest.fixture(scope="module")
def cone():
    g = load_geometry(gs.bowl("conical"), gs.impeller(2), units="mm", axis=(0, 0, 1))
    return g, wall_profile(g.cavity)


def test_the_wall_profile_is_the_cone_and_a_cylinder_stays_a_cylinder(cone):
    g, wall = cone
    assert not wall.cylinder and g.cavity.open_top
    y = np.linspace(0.0, H, 41)
    np.testing.assert_allclose(wall.radius_at(y), cone_radius(y), rtol=0, atol=1e-12)
    lo, hi = wall.range(np.array([0.01]), np.array([0.02]))
    assert lo[0] == pytest.approx(cone_radius(0.01), abs=1e-12) and hi[0] == pytest.approx(cone_radius(0.02), abs=1e-12)
    flat = load_geometry(gs.bowl("open"), gs.impeller(2), units="mm", axis=(0, 0, 1))
    assert wall_profile(flat.cavity).cylinder
    mipro = measure_cavity(mipro_bowl())
    assert wall_profile(mipro).cylinder and wall_profile(mipro).radii == (mipro.radius, mipro.radius)


def test_box_cut_cells_of_the_cone_hold_its_volume_slab_by_slab(cone):
    g, wall = cone
    grid = HorizontalGrid(cell_size=4.5 * MM, slab_height=4.5 * MM, n_slabs=8, radius=g.cavity.radius)
    vol = box_free_volumes(*grid.cell_bounds(), ExcludedRegion(g.cavity.radius, H, wall=wall), n_sub=8)
    slabs = vol.free.sum(axis=(1, 2))
    sigma = np.sqrt((vol.sigma ** 2).sum(axis=(1, 2)))   # the cells' stated bounds, independent jitter
    want = np.array([frustum(y0, min(y0 + 4.5 * MM, H)) for y0 in grid.y_edges[:-1]])
    assert np.all(np.abs(slabs - want) <= 4.0 * sigma), (slabs - want) / sigma
    # the test can fail: the bowl read as the cylinder of its rim radius is far outside that bound
    as_cylinder = box_free_volumes(*grid.cell_bounds(), ExcludedRegion(g.cavity.radius, H), n_sub=8)
    assert np.all(np.abs(as_cylinder.free.sum(axis=(1, 2)) - want)[:4] > 40.0 * sigma[:4])


def test_wedge_cells_of_the_cone_are_exact(cone):
    g, wall = cone
    grid = VerticalGrid(wedge_deg=10.0, fold_deg=120.0, radial_size=4.5 * MM, height_size=4.5 * MM,
                        radius=g.cavity.radius, height=H)
    vol = wedge_free_volumes(grid, ExcludedRegion(g.cavity.radius, H, wall=wall))
    assert not vol.sampled.any()       # no impeller: the wall alone, integrated exactly
    assert vol.free.sum() == pytest.approx(frustum(0.0, H), rel=1e-12)
    # each cell against a fine midpoint rule over height (error below 1e-7 of the cell)
    r, y = grid.r_edges, grid.y_edges
    for ir in range(len(r) - 1):
        for iy in range(len(y) - 1):
            top = min(y[iy + 1], H)
            ys = y[iy] + (np.arange(4000) + 0.5) / 4000 * (top - y[iy])
            area = np.clip(cone_radius(ys), r[ir], r[ir + 1]) ** 2 - r[ir] ** 2
            want = (area.sum() * (top - y[iy]) / 4000) * math.pi   # the whole turn: 0.5 * 2 pi
            full = math.pi * (r[ir + 1] ** 2 - r[ir] ** 2) * (y[iy + 1] - y[iy])
            got = vol.free[:, ir, iy].sum()
            assert abs(got - want) <= 1e-7 * full, (ir, iy, got, want)


def test_profile_heights_follow_the_blades():
    assert profile_heights(0.018, 0.065) == PAPER_HEIGHTS      # the Mi-Pro: the paper's, exactly
    assert profile_heights(0.010, 0.040) == (0.0033, 0.01, 0.0167, 0.0233, 0.03)
    assert profile_heights(0.018, 0.040) == (0.006, 0.018, 0.03)   # none at or above the rim


def test_analysis_of_a_run_in_a_conical_bowl(tmp_path):
    """A synthetic run whose bowl is a cone (34 mm at the floor to 40 mm at the 65 mm lid, clear
    of the 33 mm impeller): the vertical sections' free volume is the cone's, less the impeller."""
    run = tmp_path / "run"
    syn.write_run(run, "random", n_particles=200, n_frames=4, fill_height=0.03)
    import trimesh
    b = trimesh.creation.revolve(np.array([[0.0, 0.0], [0.034, 0.0], [0.040, 0.065], [0.0, 0.065]]),
                                 sections=64)
    b.vertices = b.vertices[:, [0, 2, 1]]   # z up -> y up
    b.fix_normals()
    with h5py.File(run / "frames.h5", "a") as f:
        del f["meshes/0/vertices"], f["meshes/0/triangles"]
        f["meshes/0/vertices"] = b.vertices
        f["meshes/0/triangles"] = b.faces
    with pytest.warns(UserWarning, match="before the paper's"):
        rep = analyze_run(run, figures_too=False, n_sub=6)
    geo = rep.summary["geometry"]
    assert not geo["wall"]["cylinder"] and geo["radius"] == pytest.approx(0.040, abs=1e-12)
    np.testing.assert_allclose(np.interp([0.0, 0.0325, 0.065], geo["wall"]["heights"], geo["wall"]["radii"]),
                               [0.034, 0.037, 0.040], atol=1e-12)
    v = np.load(run / "vertical_sections.npz")
    want = math.pi / 3 * 0.065 * (0.034 ** 2 + 0.034 * 0.040 + 0.040 ** 2) - syn.impeller_volume()
    sigma = np.sqrt((v["free_volume_sigma"] ** 2).sum())
    assert abs(v["free_volume"].sum() - want) <= 4.0 * sigma + 1e-12 * want
    assert [p["height"] for p in rep.summary["tangential_profile"]] == list(PAPER_HEIGHTS)   # 18 mm blades
