"""`openmmdem granulator`: a second granulator (tests/granulator_shapes.py: a 25 mm flat-bottomed
bowl and a two- or four-bladed impeller, STL in millimetres, z up) through the whole study, what
is measured on its meshes, and the bad input that must be refused before anything is written."""
import json
import math
from dataclasses import replace

import h5py
import numpy as np
import pytest

import granulator_shapes as gs
from openmmdem import cli
from openmmdem.geometry import mipro_bowl, mipro_impeller
from openmmdem.geometry.granulator import measure_cavity, measure_impeller, rotation_to_y
from openmmdem.study import presets
from openmmdem.study.fill import FillError, FillRegion, fill_block
from openmmdem.study.granulator import load_geometry, mipro_geometry

MM = 1e-3


@pytest.fixture
def files(tmp_path):
    return {"open": gs.write(tmp_path / "bowl_open.stl", gs.bowl("open")),
            "lidded": gs.write(tmp_path / "bowl_lidded.stl", gs.bowl("lidded")),
            "solid": gs.write(tmp_path / "bowl_solid.stl", gs.bowl("solid")),
            "two": gs.write(tmp_path / "impeller2.stl", gs.impeller(2)),
            "four": gs.write(tmp_path / "impeller4.stl", gs.impeller(4))}


def _args(files, bowl="open", impeller="two"):
    return ["granulator", "--bowl", files[bowl], "--impeller", files[impeller], "--units", "mm",
            "--axis", "0,0,1"]


# ------------------------------------------------------------------------------ measuring

def test_rotation_takes_the_axis_up():
    for axis in ([0, 0, 1], [1, 2, 3], [0, -1, 0], [0, 1, 0], [-1, 0, 0]):
        rot = rotation_to_y(axis)
        np.testing.assert_allclose(rot @ (np.array(axis) / np.linalg.norm(axis)), [0, 1, 0], atol=1e-15)
        np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-15)
        assert np.linalg.det(rot) == pytest.approx(1.0)


def test_the_three_kinds_of_bowl(files):
    """Open surface, lidded closed surface and thick-walled open-top solid: the same cavity
    (radius 25 mm at the polygon's corners, floor at y = 0, 40 mm to the rim or lid)."""
    kinds = {"open": ("open surface", True), "lidded": ("closed container", False),
             "solid": ("closed solid", True)}
    for bowl, (kind, open_top) in kinds.items():
        g = load_geometry(files[bowl], files["four"], "mm", (0, 0, 1))
        c = g.cavity
        assert (c.kind, c.open_top) == (kind, open_top), bowl
        assert c.floor == 0.0 and c.top == pytest.approx(0.040, abs=1e-9)
        assert c.radius == pytest.approx(0.025, abs=1e-8)                   # not the 28 mm outside
        assert min(c.wall_clearance) == pytest.approx(0.025 * math.cos(math.pi / 48), abs=1e-8)
        assert g.bowl.bounds[0, 1] == pytest.approx(-gs.WALL * MM if bowl == "solid" else 0.0, abs=1e-9)
        s = g.impeller_shape
        assert s.n_blades == 4 and s.blade_top == pytest.approx(0.010) and s.shaft_radius == pytest.approx(0.004)
        assert s.tip_radius == pytest.approx(math.hypot(gs.TIP, 0.5 * gs.BLADE_THICK) * MM)
        assert g.fill_region.floor == pytest.approx(0.010) and g.fill_region.bowl_radius < 0.025
        assert g.section_slabs == math.ceil(40 / 4.5)


def test_any_axis_and_origin_give_the_same_granulator(tmp_path, files):
    """The same bowl and impeller lying along -x with the bottom's centre at (10, 20, 5) mm:
    after --axis and --origin the measured granulator is the same as the z-up one."""
    import trimesh

    turn = trimesh.transformations.rotation_matrix(-math.pi / 2, [0, 1, 0])   # z -> -x
    turn[:3, 3] = [10.0, 20.0, 5.0]
    paths = []
    for name, mesh in (("bowl", gs.bowl("lidded")), ("impeller", gs.impeller(4))):
        mesh.apply_transform(turn)
        paths.append(gs.write(tmp_path / f"{name}_x.stl", mesh))
    moved = load_geometry(*paths, "mm", (-1, 0, 0), (10, 20, 5))
    base = load_geometry(files["lidded"], files["four"], "mm", (0, 0, 1))
    for key in ("floor", "top", "open_top", "kind", "radius"):
        assert getattr(moved.cavity, key) == pytest.approx(getattr(base.cavity, key), abs=1e-8), key
    for key in ("tip_radius", "blade_top", "blade_bottom", "shaft_radius", "n_blades"):
        assert getattr(moved.impeller_shape, key) == pytest.approx(getattr(base.impeller_shape, key), abs=1e-8), key
    rot, shift = np.array(moved.source["rotation"]), np.array(moved.source["shift_m"])
    np.testing.assert_allclose(rot @ np.array([-1.0, 0, 0]), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(rot @ (np.array([10.0, 20.0, 5.0]) * MM) + shift, 0.0, atol=1e-12)


def test_open_top_is_no_warning_but_a_hole_in_the_floor_is(tmp_path, files):
    g = load_geometry(files["open"], files["two"], "mm", (0, 0, 1))
    assert g.warnings == [] and g.mesh_check["bowl"]["open_edges"].startswith("at the rim only")
    m = gs.bowl("open")
    floor = np.flatnonzero(np.all(np.isclose(m.vertices[m.faces][:, :, 2], 0.0), axis=1))
    holed = gs.write(tmp_path / "holed.stl", type(m)(m.vertices, np.delete(m.faces, floor[5], axis=0)))
    g = load_geometry(holed, files["two"], "mm", (0, 0, 1))
    assert any("is open" in w for w in g.warnings) and "open_edges" not in g.mesh_check["bowl"]


def test_a_shaft_hole_in_floor_and_lid(tmp_path, files):
    """The axis runs through holes (a drive shaft): the floor and lid are found beside it."""
    holed = gs.write(tmp_path / "holed.stl", gs.bowl("holed"))
    c = load_geometry(holed, files["two"], "mm", (0, 0, 1)).cavity
    assert (c.floor, c.open_top) == (0.0, False) and c.top == pytest.approx(0.040, abs=1e-9)
    assert c.radius == pytest.approx(0.025, abs=1e-8)


def test_blade_count_detected_and_overridden(files):
    assert load_geometry(files["open"], files["two"], "mm", (0, 0, 1)).impeller_shape.n_blades == 2
    g = load_geometry(files["open"], files["two"], "mm", (0, 0, 1), blades=4)
    assert g.impeller_shape.n_blades == 4 and "shows 2" in g.impeller_shape.blades_source
    assert g.record()["blades_override"] == 4


def test_the_built_in_mipro_measures_as_the_paper_builds_it():
    """The Mi-Pro through the same measurement: the constants the analysis used before."""
    b, imp = mipro_bowl(428), mipro_impeller(868)
    c, s = measure_cavity(b), measure_impeller(imp)
    assert c.radius == float(np.max(np.hypot(b.vertices[:, 0], b.vertices[:, 2])))   # bit for bit
    assert (c.floor, c.top, c.open_top, c.kind) == (0.0, 0.065, False, "closed container")
    assert (s.n_blades, s.tip_radius, s.blade_top, s.shaft_radius) == (3, 0.033, 0.018, 0.005)
    g = mipro_geometry(presets.QUICK)
    assert g.fill_region == FillRegion() and g.section_slabs == 12


def test_inward_normals_of_a_closed_bowl_are_fixed(tmp_path, files):
    m = gs.bowl("lidded")
    m.invert()
    g = load_geometry(gs.write(tmp_path / "inside_out.stl", m), files["two"], "mm", (0, 0, 1))
    assert g.mesh_check["bowl"]["normals"].startswith("pointed inward: fixed")
    assert g.bowl.volume > 0 and any("normals" in w for w in g.warnings)


def test_implausible_size_warns_with_both_readings(files, capsys, tmp_path):
    argv = _args(files)[:-4] + ["--units", "m", "--axis", "0,0,1", "--dry-run", "--out", str(tmp_path / "d")]
    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    assert "read in m" in err and "read in mm" in err and "0.05 m" in err


# ------------------------------------------------------------------------------ the whole study

@pytest.fixture
def tiny_preset(monkeypatch):
    tiny = presets.QUICK.replace(settle_max=0.01, jog_angle_deg=3.0)
    monkeypatch.setitem(presets.PRESETS, "quick", tiny)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_second_granulator_end_to_end(files, tmp_path, tiny_preset, capsys):
    """Two-bladed impeller in an open-top 25 mm bowl, from millimetre STL files with z up:
    the run, its summary and its analysis all use this geometry (not the Mi-Pro's)."""
    out = tmp_path / "run"
    argv = _args(files) + ["--particles", "200", "--duration", "0.02", "--save-every", "0.005",
                           "--out", str(out)]
    assert cli.main(argv) == 0
    text = capsys.readouterr().out
    assert "2 blades (detected" in text and "open top" in text and "points up (+y)" in text
    assert "left through its open top" in text
    summary = json.loads((out / "summary.json").read_text())
    geo = summary["geometry"]
    assert summary["status"] == "complete"
    assert geo["source"]["units"] == "mm" and "m" in geo["cavity"]["units"]
    assert geo["n_blades"] == 2 and geo["cavity"]["open_top"]
    assert geo["mesh_check"]["bowl"]["n_triangles"] == len(gs.bowl("open").faces)
    assert geo["mesh_check"]["impeller"]["watertight"]
    assert summary["particles_outside_bowl"] == 0 and summary["max_particles_outside_bowl"] == 0
    assert summary["parameters"]["geometry"]["n_blades"] == 2
    with h5py.File(out / "frames.h5", "r") as f:
        bowl_v = f["meshes/0/vertices"][...]
        pos = f["positions"][-1]
        assert len(f["time"]) == 5
    assert np.hypot(bowl_v[:, 0], bowl_v[:, 2]).max() == pytest.approx(0.025, abs=1e-8)  # in m, y up
    assert bowl_v[:, 1].min() == 0.0 and bowl_v[:, 1].max() == pytest.approx(0.040)
    assert np.all(np.hypot(pos[:, 0], pos[:, 2]) < 0.025) and np.all(pos[:, 1] > 0)
    a = json.loads((out / "analysis.json").read_text())
    assert a["geometry"]["n_blades"] == 2 and a["geometry"]["radius"] == pytest.approx(0.025, abs=1e-8)
    assert a["grids"]["vertical"]["fold_deg"] == 180.0 and a["grids"]["vertical"]["wedge_deg"] == 10.0
    assert a["grids"]["horizontal"]["n_slabs"] == math.ceil(40 / 4.5)
    assert a["grids"]["horizontal"]["radius"] == pytest.approx(0.025, abs=1e-8)
    assert a["near_wall"]["window"]["bowl_radius"] == pytest.approx(0.025, abs=1e-8)
    # the same command continues the run from its checkpoint (the geometry is part of the check)
    longer = [x if x != "0.02" else "0.03" for x in argv] + ["--resume", "--no-analysis"]
    assert cli.main(longer) == 0
    with h5py.File(out / "frames.h5", "r") as f:
        assert len(f["time"]) == 7
    other = longer.copy()
    other[other.index("--impeller") + 1] = files["four"]
    assert cli.main(other) == 2 and "geometry" in capsys.readouterr().err


def test_leaving_over_an_open_top_is_not_a_leak(files):
    """A centre that has been above the rim is gone, wherever it falls next; a centre beyond
    the wall that never was is a leak."""
    from openmmdem.study.granulator import CavityWatch

    g = load_geometry(files["open"], files["two"], "mm", (0, 0, 1))
    watch = CavityWatch(g.cavity, 3)
    inside = [0.0, 0.02, 0.0]
    frames = [[inside, [0.02, 0.039, 0.0], inside],
              [inside, [0.024, 0.045, 0.0], inside],          # particle 1 over the rim
              [inside, [0.030, 0.020, 0.0], [0.030, 0.010, 0.0]]]   # 1 falls outside; 2 goes through the wall
    seen = [(watch.outside(np.array(f)).tolist(), watch.above_top(np.array(f)).tolist()) for f in frames]
    assert seen == [([], []), ([], [1]), ([2], [1])]
    again = CavityWatch(g.cavity, 3, watch.state())                 # as a resume restores it
    assert again.outside(np.array(frames[-1])).tolist() == [2]
    lidded = load_geometry(files["lidded"], files["two"], "mm", (0, 0, 1)).cavity
    assert lidded.outside(np.array(frames[1])).tolist() == [1] and lidded.above_top(np.array(frames[1])).size == 0


def test_fill_height_and_blades_in_a_dry_run(files, tmp_path):
    out = tmp_path / "dry"
    assert cli.main(_args(files, "solid", "four") + ["--fill-height", "0.0125", "--blades", "2",
                                                     "--gravity", "0,0,-5", "--dry-run", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["parameters"]["gravity"] == 5.0 and s["geometry"]["gravity_direction"] == [0.0, -1.0, 0.0]
    n = s["parameters"]["n_particles"]
    # one layer of 1 mm spheres at 2.1 mm spacing: about pi 23.4^2 / (2.1^2 sqrt(3)/2) = 450 in
    # the wall's 23.4 mm less the 11 mm square round the shaft, 32: about 420
    assert 380 < n < 460
    g = load_geometry(files["solid"], files["four"], "mm", (0, 0, 1))
    top = replace(g.fill_region, bowl_height=0.0125 + 0.5e-3)      # the block's top at 12.5 mm
    assert fill_block(n, 1e-3, top)[:, 1].max() < 0.0125 - 1e-3 + 0.05e-3
    with pytest.raises(FillError):                                    # as many as fit
        fill_block(n + 1, 1e-3, top)
    assert s["geometry"]["n_blades"] == 2 and s["geometry"]["cavity"]["kind"] == "closed solid"


# ------------------------------------------------------------------------------ bad input

def _refused(argv, out, capsys):
    assert cli.main(argv + ["--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("openmmdem granulator: error:") and "\n" not in err, err
    assert "Traceback" not in err
    assert not out.exists()          # nothing half-written
    return err


def _ascii_stl(path, triangles):
    lines = ["solid t"]
    for tri in triangles:
        lines += ["facet normal 0 0 0", "outer loop"] + [f"vertex {x} {y} {z}" for x, y, z in tri]
        lines += ["endloop", "endfacet"]
    path.write_text("\n".join(lines + ["endsolid t", ""]))
    return str(path)


def test_bad_input_is_one_line_and_exit_2(files, tmp_path, capsys):
    out = tmp_path / "never"
    base = _args(files)
    missing = base.copy()
    missing[2] = str(tmp_path / "nope.stl")
    assert "not found" in _refused(missing, out, capsys)
    junk = tmp_path / "junk.stl"
    junk.write_bytes(b"\x00\x01 not a mesh at all" * 3)
    bad = base.copy()
    bad[2] = str(junk)
    _refused(bad, out, capsys)
    empty = base.copy()
    empty[4] = _ascii_stl(tmp_path / "empty.stl", [])
    _refused(empty, out, capsys)
    nan = base.copy()
    nan[4] = _ascii_stl(tmp_path / "nan.stl", [[(0, 0, 0), (1, 0, 0), ("nan", 1, 0)],
                                               [(0, 0, 1), (1, 0, 1), (0, 1, 1)]])
    assert "non-finite" in _refused(nan, out, capsys) or "nan" in capsys.readouterr().err.lower()
    wide = base.copy()
    wide[4] = gs.write(tmp_path / "wide.stl", gs.impeller(2, tip=30.0))
    assert "cuts the bowl wall" in _refused(wide, out, capsys)
    assert "zero length" in _refused(base[:-1] + ["0,0,0"], out, capsys)
    assert "do not fit" in _refused(base + ["--particles", "100000"], out, capsys)
    _refused(base + ["--particles", "10", "--fill-height", "0.02"], out, capsys)
    assert "above the blade tops" in _refused(base + ["--fill-height", "0.005"], out, capsys)
    # the bowl upside down: seen from half-way up there is no floor below on the axis
    assert "floor" in _refused(base[:-1] + ["0,0,-1"], out, capsys)
    a_dir = base.copy()
    a_dir[2] = str(tmp_path)
    assert "is a directory, not a mesh file" in _refused(a_dir, out, capsys)
    low = gs.impeller(2)
    low.apply_translation([0.0, 0.0, -3.0])     # its blades 2 mm below the floor
    sunk = base.copy()
    sunk[4] = gs.write(tmp_path / "sunk.stl", low)
    assert "below the bowl's floor" in _refused(sunk, out, capsys)
    # a run directory without frames: the analysis, the movie and ParaView's file refuse it alike
    (tmp_path / "no_frames").mkdir()
    for command in ("analyze", "movie", "paraview"):
        assert cli.main([command, str(tmp_path / "no_frames")]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "frames.h5 not found" in err, (command, err)
    assert not any((tmp_path / "no_frames").iterdir())
