"""The right-hand rule for rotations, recorded in the files, and Eq. 17 in the impeller's own sense."""
import json
import math
import os
import shutil
import sys
import warnings

import h5py
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation as ScipyRotation

sys.path.insert(0, os.path.dirname(__file__))
import synthetic_run as syn  # noqa: E402

import openmmdem as dem  # noqa: E402
from openmmdem.analysis import analyze_run, load_run  # noqa: E402
from openmmdem.motion import angular_velocity_vector, rotate_about_axis  # noqa: E402
from openmmdem.simulation import CheckpointError  # noqa: E402


@pytest.mark.parametrize("axis", [(0, 1, 0), (0, -1, 0), (1, 2, -0.5)])
def test_rotate_about_axis_is_scipy_and_trimesh(axis):
    rng = np.random.default_rng(0)
    p = rng.normal(size=(20, 3))
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    for angle in (0.3, -2.0, 4.0):
        want = ScipyRotation.from_rotvec(angle * a).apply(p)
        np.testing.assert_allclose(rotate_about_axis(p, angle, axis), want, atol=1e-14)
        m = trimesh.transformations.rotation_matrix(angle, a)[:3, :3]
        np.testing.assert_allclose(rotate_about_axis(p, angle, axis), p @ m.T, atol=1e-14)
    # omega x r is the velocity of the turn: d/dt rotate(p, omega t) at t = 0
    w = angular_velocity_vector(60.0, axis)
    dt = 1e-7
    np.testing.assert_allclose((rotate_about_axis(p, w @ a * dt, axis) - p) / dt, np.cross(w, p), atol=1e-5)


def test_a_positive_rpm_about_z_turns_x_towards_y():
    """The LIGGGHTS/EDEM sense: a sphere resting on a turntable about +z is carried from +x to +y."""
    floor = trimesh.creation.box(extents=[0.08, 0.08, 0.004])
    floor.apply_translation([0, 0, -0.002])
    mat = dem.Material(density=1750.0, restitution=0.5, friction=0.5, rolling_friction=1.0)
    scene = dem.Scene(gravity=(0, 0, -9.81), rolling_model="fixed_arm", wall_velocity="contact_point")
    scene.add_mesh(floor, mat, motion=dem.Rotation(rpm=30.0, axis=(0, 0, 1)), name="table")
    scene.add_particles([0.02, 0.0, 1e-3 - dem.contact.sphere_mass(1e-3, 1750.0) * 9.81 / 1e4], 1e-3, mat)
    sim = scene.simulation(C=0.2)
    sim.run(0.2)
    x = sim.positions[0]
    assert sim.mesh_angle(0) > 0
    assert 0.5 < math.atan2(x[1], x[0]) < math.pi / 2    # 0.2 s at 30 rpm: ~0.63 rad towards +y
    np.testing.assert_allclose(sim.velocities[0][:2], np.cross(angular_velocity_vector(30.0, (0, 0, 1)), x)[:2],
                               atol=0.02 * math.pi * 0.02)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A paper-sense run whose particles lag the impeller, and its mirror image (z -> -z): the same
    flow turning the other way, right-handed about +y."""
    base = tmp_path_factory.mktemp("sense")
    paper, mirror = base / "paper", base / "mirror"
    syn.write_run(paper, "solid_body", n_particles=1500, n_frames=30, t0=4.99)
    with h5py.File(paper / "frames.h5", "r+") as f:
        f["velocities"][...] = 0.6 * f["velocities"][...]   # slower than the blades
    shutil.copytree(paper, mirror)
    flip = np.array([1.0, 1.0, -1.0])
    with h5py.File(mirror / "frames.h5", "r+") as f:
        for name in ("positions", "velocities"):
            f[name][...] = f[name][...] * flip
        for key in f["meshes"]:
            g = f["meshes"][key]
            g["vertices"][...] = g["vertices"][...] * flip
            t = g["triangles"][...]
            g["triangles"][...] = t[:, ::-1]        # the mirror turns the triangles inside out
            g.attrs["axis"] = np.array([0.0, 1.0, 0.0])
    return paper, mirror


def test_eq17_is_positive_in_the_impellers_own_sense(runs, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = analyze_run(runs[0], out=tmp_path / "a", figures_too=False)
        b = analyze_run(runs[1], out=tmp_path / "b", figures_too=False)
    assert a.summary["impeller"]["sense"].startswith("+x towards +z")
    assert b.summary["impeller"]["sense"].startswith("+z towards +x")
    near_a, near_b = a.summary["near_wall_tangential_velocity"], b.summary["near_wall_tangential_velocity"]
    assert near_a > 0.5 and near_b == pytest.approx(near_a, rel=1e-12)
    pa, pb = a.results["profile"], b.results["profile"]
    ok = np.isfinite(pa.v_t)
    assert ok.sum() > 20 and np.all(pa.v_t[ok] > 0)
    np.testing.assert_allclose(pb.v_t[ok], pa.v_t[ok], rtol=1e-12)
    va, vb = a.results["vertical"], b.results["vertical"]
    np.testing.assert_array_equal(va.count, vb.count)     # the same wedges behind the blade
    ok = np.isfinite(va.mean["v_t"])
    assert np.all(va.mean["v_t"][ok] < 0)                  # lagging the blades: backwards relative to them
    np.testing.assert_allclose(vb.mean["v_t"][ok], va.mean["v_t"][ok], rtol=1e-9, atol=1e-12)


def test_older_frames_are_read_with_reversed_axes(runs, tmp_path):
    old = tmp_path / "old"
    shutil.copytree(runs[0], old)
    with h5py.File(old / "frames.h5", "r+") as f:
        del f.attrs["rotation_convention"]
        f["meshes/1"].attrs["axis"] = np.array([0.0, 1.0, 0.0])   # as the left-handed writer recorded it
    with pytest.warns(UserWarning, match="right-hand rule.*reversed"):
        run = load_run(old)
    np.testing.assert_array_equal(run.impeller.axis, [0.0, -1.0, 0.0])
    np.testing.assert_array_equal(run.impeller.vertices_at(0.7), load_run(runs[0]).impeller.vertices_at(0.7))
    from openmmdem.study.xdmf import main
    with pytest.warns(UserWarning, match="now records"):
        assert main([str(old)]) == 0                                # converts the file in place
    with h5py.File(old / "frames.h5", "r") as f:
        assert f.attrs["rotation_convention"] == "right-hand rule"
        np.testing.assert_array_equal(f["meshes/1"].attrs["axis"], [0.0, -1.0, 0.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_run(old)


def test_checkpoints_record_the_convention_and_older_ones_are_refused(tmp_path):
    scene = dem.Scene()
    mat = dem.Material(density=1750.0)
    scene.add_particles([[0, 0.01, 0]], 1e-3, mat)
    sim = scene.simulation(C=0.1)
    sim.save_checkpoint(tmp_path / "new.chk")
    assert (tmp_path / "new.chk").read_bytes().startswith(b"openmmdem checkpoint; rotation: right-hand rule\n")
    sim.load_checkpoint(tmp_path / "new.chk")
    (tmp_path / "old.chk").write_bytes(sim.context.createCheckpoint())   # what older versions wrote
    with pytest.raises(CheckpointError, match="right-hand rule"):
        sim.load_checkpoint(tmp_path / "old.chk")
    (tmp_path / "other.chk").write_bytes(b"openmmdem checkpoint; rotation: left-handed\n")
    with pytest.raises(CheckpointError, match="another rotation convention"):
        sim.load_checkpoint(tmp_path / "other.chk")


def test_resuming_a_run_of_the_older_convention_is_refused(tmp_path):
    from openmmdem.study import ResumeError
    from openmmdem.study.checkpoint import CHECKPOINT_STATE, Checkpointer

    (tmp_path / "checkpoint-0000001.chk").write_bytes(b"")
    (tmp_path / CHECKPOINT_STATE).write_text(json.dumps({"file": "checkpoint-0000001.chk"}))
    with pytest.raises(ResumeError, match="right-hand rule"):
        Checkpointer.restore(None, tmp_path, json.loads((tmp_path / CHECKPOINT_STATE).read_text()))


def test_subpackages_are_attributes_of_the_package():
    import subprocess
    code = ("import openmmdem as dem; assert len(dem.geometry.mipro_bowl().faces) > 0; "
            "assert callable(dem.analysis.analyze_run) and callable(dem.study.run_mipro); "
            "assert {'geometry', 'analysis', 'study'} <= set(dir(dem))")
    subprocess.run([sys.executable, "-c", code], check=True)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        dem.nothing
