"""Tests of the parametric Mi-Pro geometry and of the mesh import checks (pure Python, fast)."""
import math
import warnings

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from openmmdem.geometry import (MeshError, MeshReport, check_mesh, load_mesh, mipro_bowl,
                                mipro_impeller, mipro_scene_meshes)
from openmmdem.geometry.meshcheck import MeshWarning
from openmmdem.motion import rotate_about_axis

MM = 1e-3


@pytest.fixture(scope="module")
def scene():
    return mipro_scene_meshes()


def _radius(points):
    return np.hypot(points[:, 0], points[:, 2])


def _assert_good_closed(mesh):
    assert mesh.is_watertight
    assert mesh.is_winding_consistent
    assert mesh.is_volume
    assert mesh.volume > 0          # outward normals
    check_mesh(mesh, require_closed=True)


# ------------------------------------------------------------------------------------ bowl

def test_bowl_closed_outward_and_count(scene):
    bowl, _ = scene
    _assert_good_closed(bowl)
    assert abs(len(bowl.faces) - 428) <= 0.15 * 428


def test_bowl_dimensions(scene):
    bowl, _ = scene
    v = bowl.vertices
    assert np.allclose(_radius(v[_radius(v) > 0.03]), 0.036)   # all wall vertices on r = 36 mm
    assert np.isclose(v[:, 1].min(), 0.0) and np.isclose(v[:, 1].max(), 0.065)
    assert np.isclose(_radius(v).max(), 0.036)
    # Volume close to the cylinder's (the polygonal wall is inscribed).
    assert bowl.volume == pytest.approx(math.pi * 0.036 ** 2 * 0.065, rel=0.03)


def test_bowl_floor_normals_point_down(scene):
    bowl, _ = scene
    floor = bowl.triangles_center[:, 1] < 1e-9
    assert floor.any() and np.allclose(bowl.face_normals[floor], [0, -1, 0])


def test_open_bowl_warns():
    bowl = mipro_bowl(lid=False)
    with pytest.warns(MeshWarning, match="open"):
        check_mesh(bowl, name="open bowl")


# -------------------------------------------------------------------------------- impeller

def test_impeller_closed_outward_and_count(scene):
    _, imp = scene
    _assert_good_closed(imp)
    assert abs(len(imp.faces) - 868) <= 0.15 * 868
    assert len(imp.split(only_watertight=False)) == 1      # one body, not several


def test_impeller_dimensions(scene):
    _, imp = scene
    v = imp.vertices
    r = _radius(v)
    assert r.max() == pytest.approx(33 * MM)
    blade = r > 5.1 * MM
    assert v[blade, 1].max() == pytest.approx(18 * MM)
    assert v[:, 1].min() == pytest.approx(0.5 * MM)         # floor clearance < particle diameter
    shaft = v[:, 1] > 19 * MM
    assert np.allclose(r[shaft & (r > 1e-9)], 5 * MM)
    assert v[:, 1].max() < 0.065


def test_impeller_three_fold_symmetric(scene):
    _, imp = scene
    tree = cKDTree(imp.vertices)
    for k in (1, 2):
        turned = rotate_about_axis(imp.vertices, k * 2 * math.pi / 3)
        dist, _ = tree.query(turned)
        assert dist.max() < 1e-9


def test_impeller_fits_inside_bowl(scene):
    bowl, imp = scene
    n_around = np.sum((np.abs(bowl.vertices[:, 1]) < 1e-12) & (_radius(bowl.vertices) > 0.035))
    apothem = 0.036 * math.cos(math.pi / n_around)           # nearest point of the facetted wall
    assert apothem - _radius(imp.vertices).max() > 2 * MM
    assert 0.065 - imp.vertices[:, 1].max() > 2 * MM          # clear of the lid
    assert bowl.contains(imp.vertices).all()
    _, dist, _ = trimesh.proximity.closest_point(bowl, imp.vertices)
    assert dist.min() == pytest.approx(0.5 * MM)            # only the floor is that close


def test_blade_inclined_backwards(scene):
    """The blade on +x moves towards +z; its leading face looks forward (+z) and up (+y)."""
    _, imp = scene
    origin = np.array([[0.025, 0.05, 0.0]])
    locs, _, tri = imp.ray.intersects_location(origin, np.array([[0.0, -1.0, 0.0]]))
    top_hit = tri[np.argmax(locs[:, 1])]                    # first surface met from above
    n = imp.face_normals[top_hit]
    assert n[1] > 0 and n[2] > 0
    assert math.degrees(math.atan2(n[2], n[1])) == pytest.approx(45.0, abs=1e-6)
    # Lower edge leads, upper edge trails.
    v = imp.vertices
    blade = (_radius(v) > 20 * MM) & (v[:, 0] > 0) & (np.abs(v[:, 2]) < 15 * MM)
    low = blade & (v[:, 1] < 1.0 * MM)
    high = blade & (v[:, 1] > 17.0 * MM)
    assert low.any() and high.any()
    assert v[low, 2].min() > 0 and v[high, 2].max() < 0


@pytest.mark.parametrize("scale", [0.5, 1, 2, 4])
def test_resolution_series(scale):
    for make, base in ((mipro_bowl, 428), (mipro_impeller, 868)):
        want = int(round(scale * base))
        mesh = make(want)
        assert abs(len(mesh.faces) - want) <= 0.15 * want, (make.__name__, want, len(mesh.faces))
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0


# ------------------------------------------------------------------------------ mesh test

def _tetra():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return trimesh.Trimesh(v, f, process=False)


def test_check_mesh_report():
    rep = check_mesh(_tetra(), name="tet", require_closed=True)
    assert isinstance(rep, MeshReport)
    assert rep.n_triangles == 4 and rep.n_vertices == 4 and rep.closed
    assert rep.volume == pytest.approx(1 / 6)
    assert rep.max_aspect == pytest.approx(rep.worst_aspect[0][1])
    assert min(a for _, a in rep.worst_aspect) >= 1.0 - 1e-12
    assert "tet" in str(rep) and "aspect" in str(rep)
    # An equilateral face has aspect ratio 1 (face 3 of the tetrahedron).
    asp = dict(check_mesh(_tetra()).worst_aspect)
    assert asp[3] == pytest.approx(1.0)


def test_check_mesh_empty():
    with pytest.raises(MeshError, match="empty"):
        check_mesh(trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int), process=False),
                   name="nothing")


def test_check_mesh_nan_vertex():
    m = _tetra()
    m.vertices[2] = [np.nan, 0, 0]
    with pytest.raises(MeshError, match=r"non-finite.*\[2\]"):
        check_mesh(m)


def test_check_mesh_degenerate():
    m = _tetra()
    v = np.vstack([m.vertices, [[0.5, 0.5, 0.0]]])            # on the edge 1-2: zero area
    f = np.vstack([m.faces, [[1, 2, 4]]])
    with pytest.raises(MeshError, match=r"degenerate triangles.*\[4\]"):
        check_mesh(trimesh.Trimesh(v, f, process=False), name="flat")


def test_check_mesh_duplicate():
    m = _tetra()
    f = np.vstack([m.faces, m.faces[[1]]])
    with pytest.raises(MeshError, match=r"duplicate.*\[1, 4\]"):
        check_mesh(trimesh.Trimesh(m.vertices, f, process=False), name="dup")


def test_check_mesh_flipped(scene):
    _, imp = scene
    f = imp.faces.copy()
    f[100] = f[100, ::-1]
    flipped = trimesh.Trimesh(imp.vertices, f, process=False)
    with pytest.raises(MeshError, match=r"flipped") as err:
        check_mesh(flipped, name="impeller")
    assert "[100]" in str(err.value) and "impeller" in str(err.value)


def test_check_mesh_does_not_modify(scene):
    bowl, _ = scene
    f = np.vstack([bowl.faces, bowl.faces[:1]])
    m = trimesh.Trimesh(bowl.vertices, f, process=False)
    before = (m.vertices.copy(), m.faces.copy())
    with pytest.raises(MeshError):
        check_mesh(m)
    assert np.array_equal(m.vertices, before[0]) and np.array_equal(m.faces, before[1])


def test_open_mesh_warns_or_raises():
    m = _tetra()
    open_mesh = trimesh.Trimesh(m.vertices, m.faces[:3], process=False)
    with pytest.warns(MeshWarning, match="open"):
        rep = check_mesh(open_mesh, name="open")
    assert not rep.closed and rep.volume is None
    with pytest.raises(MeshError, match="open"):
        check_mesh(open_mesh, name="open", require_closed=True)


def test_closed_meshes_do_not_warn(scene):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for mesh in scene:
            check_mesh(mesh)


# ------------------------------------------------------------------------------ load_mesh

def test_load_mesh_stl_roundtrip(scene, tmp_path):
    _, imp = scene
    path = tmp_path / "impeller.stl"
    imp.export(path)
    back = load_mesh(path)
    assert len(back.faces) == len(imp.faces) and len(back.vertices) == len(imp.vertices)
    assert np.allclose(np.sort(back.vertices, axis=0), np.sort(imp.vertices, axis=0), atol=1e-7)
    check_mesh(back, require_closed=True)
    mm = load_mesh(path, units="mm")
    assert np.allclose(mm.bounds, imp.bounds * 1e-3, atol=1e-10)


def test_load_mesh_keeps_defects_for_check(tmp_path):
    m = _tetra()
    f = np.vstack([m.faces, m.faces[[0]]])
    path = tmp_path / "dup.stl"
    trimesh.Trimesh(m.vertices, f, process=False).export(path)
    loaded = load_mesh(path)
    assert len(loaded.faces) == 5
    with pytest.raises(MeshError, match="duplicate"):
        check_mesh(loaded)


def test_load_mesh_errors(tmp_path):
    missing = tmp_path / "missing.stl"
    with pytest.raises(FileNotFoundError, match="missing.stl"):
        load_mesh(missing)
    junk = tmp_path / "junk.stl"
    junk.write_bytes(b"this is not a mesh at all")
    with pytest.raises(MeshError):
        load_mesh(junk)
    original = _tetra()
    copy = load_mesh(original)
    copy.vertices[0] = [5, 5, 5]
    assert np.allclose(original.vertices[0], 0)              # the input is not changed
