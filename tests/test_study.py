"""The Mi-Pro study as a product: presets, fill, procedure, output files, checkpoints, guards and
the validation runs, on tiny versions of the quick preset (Reference platform, seconds each)."""
import json
import math
import signal
import subprocess
import sys
import textwrap
import warnings

import h5py
import numpy as np
import pytest
from scipy.spatial import cKDTree

import openmmdem as dem
from openmmdem.study import (PAPER, QUICK, TABLE2_KEYS, FillError, InstabilityError, RunOptions,
                             SettleWarning, StabilityMonitor, fill_block, make_simulation, preset,
                             run_mipro, settle)
from openmmdem.study.fill import FillRegion
from openmmdem.study.guards import guarded_step
from openmmdem.study.procedure import _Stepper, jog
from openmmdem.study import validation

# Table 2 of Watson et al., SI.
TABLE2 = {"particle_radius": 1e-3, "n_particles": 18000, "friction_particle_particle": 0.3,
          "friction_particle_geometry": 0.3, "particle_density": 1750.0, "restitution": 0.9,
          "timestep": 5.41e-6, "stiffness": 1e4, "rpm": 250.0}
PER_SAVE = ("time", "step", "positions", "velocities", "angular_velocities", "forces", "mesh_angles",
            "mesh_forces", "mesh_torques", "impeller_power")


def tiny(**kw):
    """The quick preset cut to tens of particles and a few thousand steps."""
    base = dict(n_particles=60, settle_max=0.02, settle_check=0.002, jog_angle_deg=5.0, duration=0.01,
                save_every=1e-3)
    base.update(kw)
    return preset("quick", **base)


def quiet(**kw):
    return RunOptions(progress=False, **kw)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny") / "run"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SettleWarning)
        summary = run_mipro(tiny(), out, quiet(checkpoint_every=0.002), log=None)
    return out, summary


# ------------------------------------------------------------------------------ presets

def test_paper_preset_is_table2():
    for key, value in TABLE2.items():
        assert getattr(PAPER, key) == value, key
    assert set(TABLE2) == set(TABLE2_KEYS)
    assert (PAPER.duration, PAPER.save_every, PAPER.jog_angle_deg, PAPER.jog_rpm) == (10.0, 1e-3, 360.0, 60.0)
    assert PAPER.C == pytest.approx(0.2, abs=0.002)   # Table 2's step is C = 0.2 of Eq. 14


def test_quick_preset_keeps_table2_but_n_and_states_what_it_trades():
    for key in TABLE2:
        if key != "n_particles":
            assert getattr(QUICK, key) == TABLE2[key], key
    assert QUICK.n_particles < PAPER.n_particles and QUICK.duration < PAPER.duration
    assert len(QUICK.trades_away) >= 3 and any("steady" in t for t in QUICK.trades_away)
    assert QUICK.jog_rpm == 60.0 and QUICK.rpm == 250.0


@pytest.mark.parametrize("bad", [dict(duration=-1.0), dict(save_every=0.0), dict(restitution=1.5),
                                 dict(n_particles=0), dict(timestep=-1e-6)])
def test_bad_parameters_are_refused(bad):
    with pytest.raises(ValueError):
        preset("quick", **bad)
    with pytest.raises(ValueError, match="unknown preset"):
        preset("fast")


# ------------------------------------------------------------------------------ fill

@pytest.mark.parametrize("footprint", ["circle", "square"])
def test_fill_block_above_blades_with_shaft_hole_and_no_overlap(footprint):
    r, region = 1e-3, FillRegion()
    p = fill_block(3000, r, region, footprint=footprint, seed=3)
    assert p.shape == (3000, 3)
    d, _ = cKDTree(p).query(p, k=2)
    assert d[:, 1].min() >= 2 * r
    assert p[:, 1].min() - r > region.floor and p[:, 1].max() + r < region.bowl_height
    assert np.hypot(p[:, 0], p[:, 2]).max() + r < region.bowl_radius
    assert np.max(np.abs(p[:, [0, 2]]), axis=1).min() - r > region.hub_radius   # the square hole
    assert not np.array_equal(p, fill_block(3000, r, region, footprint=footprint, seed=4))  # jitter


def test_fill_paper_fits_and_too_many_is_a_clear_error():
    assert fill_block(18000, 1e-3).shape == (18000, 3)
    with pytest.raises(FillError, match="do not fit"):
        fill_block(50000, 1e-3)


# ------------------------------------------------------------------------------ procedure steps

def test_settle_warns_at_time_limit_and_jog_returns_to_start():
    p = tiny(n_particles=30, settle_max=0.002, settle_speed=1e-6)
    sim = make_simulation(p)
    stepper = _Stepper(sim, StabilityMonitor(every=50))
    with pytest.warns(SettleWarning, match="limit"):
        info = settle(sim, p, stepper)
    assert not info["reached"] and info["steps"] == p.steps(0.002)
    j = jog(sim, p, stepper)
    assert j["steps_each_way"] == p.jog_steps > 0
    assert abs(j["final_angle"]) < 1e-12 and sim.rpm(1) == 0.0


# ------------------------------------------------------------------------------ output files

def test_tiny_quick_run_writes_every_file(tiny_run):
    out, summary = tiny_run
    for name in ("trajectory.dcd", "topology.cif", "frames.h5", "summary.json", "checkpoint.json"):
        assert (out / name).is_file(), name
    p = tiny()
    F, N = p.n_saves + 1, p.n_particles
    with h5py.File(out / "frames.h5", "r") as f:
        for name, shape, units in [("time", (F,), "s"), ("positions", (F, N, 3), "m"),
                                   ("velocities", (F, N, 3), "m/s"), ("angular_velocities", (F, N, 3), "rad/s"),
                                   ("forces", (F, N, 3), "N"), ("mesh_angles", (F, 2), "rad"),
                                   ("radii", (N,), "m"), ("masses", (N,), "kg"), ("materials", (N,), "1")]:
            assert f[name].shape == shape, name
            assert f[name].attrs["units"] == units, name
        assert f["positions"].compression == "gzip" and f["positions"].maxshape[0] is None
        np.testing.assert_allclose(np.diff(f["time"][:]), p.save_steps * p.timestep, rtol=1e-12)
        assert f["time"][0] == 0.0
        assert np.allclose(f["masses"][:], 4 / 3 * math.pi * 1e-9 * 1750)
        # the impeller turns at 250 RPM in the main run
        omega = np.diff(f["mesh_angles"][:, 1]) / np.diff(f["time"][:])
        np.testing.assert_allclose(omega, 2 * math.pi * 250 / 60, rtol=1e-9)
        assert np.all(f["mesh_angles"][:, 0] == 0.0)
        names = {f["meshes"][k].attrs["name"]: f["meshes"][k] for k in f["meshes"]}
        assert set(names) == {"bowl", "impeller"}
        assert bool(names["impeller"].attrs["rotating"]) and not bool(names["bowl"].attrs["rotating"])
        # the paper's sense, recorded by the right-hand rule: a positive angle about -y
        np.testing.assert_allclose(names["impeller"].attrs["axis"], [0, -1, 0])
        assert f.attrs["rotation_convention"] == "right-hand rule"
        nodes = names["impeller"]["nodes"]   # the impeller's vertices at every save
        assert nodes.shape == (F,) + names["impeller"]["vertices"].shape and "nodes" not in names["bowl"]
        k = F - 1
        a = f["mesh_angles"][k, 1]
        v0 = names["impeller"]["vertices"][...]
        # +x carried towards +z: the polar angle atan2(z, x) of every blade node grew by the angle
        turned = np.angle(np.exp(1j * (np.arctan2(nodes[k][:, 2], nodes[k][:, 0]) - np.arctan2(v0[:, 2], v0[:, 0]))))
        far = np.hypot(v0[:, 0], v0[:, 2]) > 1e-3
        np.testing.assert_allclose(turned[far], np.angle(np.exp(1j * a)), atol=1e-9)
        assert names["bowl"]["vertices"].attrs["units"] == "m" and names["bowl"]["triangles"].shape[1] == 3
        params = json.loads(f.attrs["parameters"])
    for key in list(TABLE2) + ["save_every"]:
        assert params[key] == getattr(p, key), key
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["status"] == "complete"
    assert on_disk["particles_outside_bowl"] == 0 and on_disk["max_particles_outside_bowl"] == 0
    for key in ("wall_time_s", "particle_steps_per_second", "max_overlap_fraction", "mean_overlap_fraction",
                "final_kinetic_energy_J"):
        assert on_disk[key] is not None and on_disk[key] >= 0, key
    assert on_disk["parameters"]["rpm"] == 250.0


def test_dcd_through_mdtraj_equals_frames_h5(tiny_run):
    import mdtraj

    out, _ = tiny_run
    traj = mdtraj.load(str(out / "trajectory.dcd"), top=str(out / "topology.cif"))
    with h5py.File(out / "frames.h5", "r") as f:
        pos = f["positions"][:]
    assert traj.n_frames == len(pos) and traj.n_atoms == pos.shape[1]
    # float32 Angstrom of ~3e8: a few nm of round-off at most
    np.testing.assert_allclose(traj.xyz * 1e-9, pos, rtol=0, atol=1e-8)
    top = mdtraj.load(str(out / "topology.cif"))       # the topology carries real first positions
    np.testing.assert_allclose(top.xyz[0] * 1e-9, pos[0], atol=1e-8)


def test_analysis_loader_reads_the_dcd_too(tiny_run):
    from openmmdem.analysis import io
    out, _ = tiny_run
    run = io.load_run(out, source="dcd")
    with h5py.File(out / "frames.h5", "r") as f:
        np.testing.assert_allclose(run.read_frames(0, run.n_frames).positions, f["positions"][:], atol=1e-8)


# ------------------------------------------------------------------------------ checkpoints

def _arrays(path):
    with h5py.File(path, "r") as f:
        return {k: f[k][:] for k in PER_SAVE}


def test_resumed_run_equals_uninterrupted_bit_for_bit(tmp_path):
    # 150 particles, e = 0.5 and 0.09 s of settle: on the floor, ~30 damped contacts at every frame
    p = tiny(n_particles=150, restitution=0.5, settle_max=0.09, duration=0.012)
    opts = quiet(checkpoint_every=0.003)          # a checkpoint every 3 frames
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SettleWarning)
        whole = run_mipro(p, tmp_path / "whole", opts, log=None)

        def crash(index, sim):
            if index == 7:
                raise RuntimeError("simulated crash")

        with pytest.raises(RuntimeError, match="simulated crash"):
            run_mipro(p, tmp_path / "cut", opts, on_frame=crash, log=None)
        state = json.loads((tmp_path / "cut" / "checkpoint.json").read_text())
        assert state["frames_written"] == 7            # the checkpoint after frame 6
        resumed = run_mipro(p, tmp_path / "cut", opts, resume=True, log=None)
    assert resumed["resumed_from_frame"] == 7
    a, b = _arrays(tmp_path / "whole" / "frames.h5"), _arrays(tmp_path / "cut" / "frames.h5")
    for k in PER_SAVE:
        assert a[k].shape == b[k].shape and np.array_equal(a[k], b[k], equal_nan=True), k
    assert np.abs(a["velocities"]).max() > 0 and whole["max_overlap_fraction"] > 0   # moving, in contact
    assert (tmp_path / "whole" / "trajectory.dcd").read_bytes()[276:] == \
        (tmp_path / "cut" / "trajectory.dcd").read_bytes()[276:]   # same frames after the header
    for k in ("max_overlap_fraction", "mean_overlap_fraction", "final_kinetic_energy_J"):
        assert whole[k] == resumed[k], k


def test_resume_refuses_other_parameters(tmp_path, tiny_run):
    import shutil

    from openmmdem.study import ResumeError

    out, _ = tiny_run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    with pytest.raises(ResumeError, match="rpm"):
        run_mipro(tiny(rpm=100.0), copy, quiet(), resume=True, log=None)
    with pytest.raises(ResumeError, match="already holds a run"):
        run_mipro(tiny(), copy, quiet(), log=None)


# ------------------------------------------------------------------------------ failures

def test_exception_mid_run_leaves_readable_frames(tmp_path):
    def boom(index, sim):
        if index == 3:
            raise KeyboardInterrupt

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SettleWarning)
        with pytest.raises(KeyboardInterrupt):
            run_mipro(tiny(), tmp_path, quiet(), on_frame=boom, log=None)
    data = _arrays(tmp_path / "frames.h5")
    assert all(len(v) == 4 for v in data.values())
    assert np.all(np.isfinite(data["positions"]))
    assert json.loads((tmp_path / "summary.json").read_text())["status"] == "interrupted"


def test_killed_run_leaves_readable_files_and_resumes(tmp_path):
    script = textwrap.dedent(f"""
        import os, signal, warnings
        warnings.simplefilter("ignore")
        from openmmdem.study import preset, run_mipro, RunOptions
        p = preset("quick", n_particles=30, settle_max=0.002, jog_angle_deg=1.0, duration=0.01,
                   save_every=1e-3)
        def kill(index, sim):
            if index == 3:
                os.kill(os.getpid(), signal.SIGKILL)
        run_mipro(p, {str(tmp_path)!r}, RunOptions(progress=False, checkpoint_every=0.002),
                  on_frame=kill, log=None)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    data = _arrays(tmp_path / "frames.h5")
    assert all(len(v) == 4 for v in data.values())      # frames 0..3, the last flushed before the kill
    import mdtraj
    assert len(mdtraj.load(str(tmp_path / "trajectory.dcd"), top=str(tmp_path / "topology.cif"))) == 4
    p = preset("quick", n_particles=30, settle_max=0.002, jog_angle_deg=1.0, duration=0.01, save_every=1e-3)
    summary = run_mipro(p, tmp_path, quiet(checkpoint_every=0.002), resume=True, log=None)
    assert summary["status"] == "complete" and summary["resumed_from_frame"] == 3
    assert len(_arrays(tmp_path / "frames.h5")["time"]) == p.n_saves + 1


def test_nan_velocity_raises_instability_error_after_flushing(tmp_path):
    def poison(index, sim):
        if index == 2:
            v = sim.velocities
            v[5] = np.nan
            sim.velocities = v

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SettleWarning)
        with pytest.raises(InstabilityError) as info:
            run_mipro(tiny(), tmp_path, quiet(), on_frame=poison, log=None)
    err = info.value
    assert err.step is not None and err.suggested_timestep < err.timestep
    assert "time step" in str(err) and "unstable at step" in str(err)
    assert len(_arrays(tmp_path / "frames.h5")["time"]) == 3
    assert json.loads((tmp_path / "summary.json").read_text())["status"] == "unstable"


def _two_spheres(gap):
    mat = dem.Material(1750, 0.9, 0.3, 0.0)
    scene = dem.Scene(stiffness=1e4, gravity=(0, 0, 0), normal_force="native")
    scene.add_particles([[0, 0.01, 0], [2e-3 - gap, 0.01, 0]], 1e-3, mat)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # the core warns of initial overlaps
        return scene.simulation(timestep=5.41e-6)


def test_large_overlap_raises_with_particle_and_fraction():
    sim = _two_spheres(gap=0.6e-3)             # 30 % of the diameter
    sim.forces                                 # a force evaluation, so the plugin's statistics are current
    with pytest.raises(InstabilityError, match="overlap") as info:
        StabilityMonitor(max_overlap=0.2).check(sim)
    assert info.value.particle in (0, 1)
    assert info.value.overlap == pytest.approx(0.3, abs=0.01)
    assert "30" in str(info.value) and "% of its diameter" in str(info.value)


def test_non_finite_position_from_plugin_becomes_instability_error():
    sim = _two_spheres(gap=-1e-3)
    pos = sim.positions
    pos[1] = np.nan
    sim.positions = pos
    flushed = []
    with pytest.raises(InstabilityError, match="non-finite") as info:
        guarded_step(sim, 10, flush=lambda: flushed.append(True))
    assert info.value.particle == 1 and flushed


def test_too_fast_particle_is_caught():
    sim = _two_spheres(gap=-1e-3)
    sim.velocities = [[0, 0, 0], [50.0, 0, 0]]
    with pytest.raises(InstabilityError, match="faster") as info:
        StabilityMonitor().check(sim)
    assert info.value.particle == 1 and info.value.speed == pytest.approx(50.0)


# ------------------------------------------------------------------------------ validation runs

def test_drop_test_matches_eq12_and_writes_plot(tmp_path):
    res = validation.drop_test(restitutions=(0.5, 0.9))
    for row in res["rows"]:
        assert row["e_theory"] == pytest.approx(row["e_requested"], rel=1e-9)
        for k in ("e_velocity", "e_height", "e_height_gravity_off"):
            assert row[k] == pytest.approx(row["e_requested"], abs=0.03), k
        assert abs(row["velocity_minus_height"]) < 1e-3 and abs(row["height_minus_gravity_off"]) < 1e-3
    assert res["parameters"]["timestep"] == 3.42e-6 and res["parameters"]["drop_height"] == 0.03
    png = validation.plot_drop_test(res, tmp_path / "drop.png")
    js, csv_path = validation.write_results(res, tmp_path, "drop")
    assert png.stat().st_size > 1000 and js.is_file() and len(csv_path.read_text().splitlines()) == 3


def test_timestep_study_error_small_at_small_C(tmp_path):
    res = validation.timestep_study(Cs=(0.05, 0.8))
    small, large = res["rows"]
    assert abs(small["error_percent"]) < 0.1 and abs(large["error_percent"]) > abs(small["error_percent"])
    assert res["parameters"]["drop_height"] == 0.042
    assert validation.plot_timestep_study(res, tmp_path / "ts.png").stat().st_size > 1000


def test_openmmdem_analyze_on_a_tiny_real_run(tiny_run, tmp_path):
    """The analysis of a real (tiny) run: every figure, every array and analysis.json."""
    import json
    import shutil

    from openmmdem import cli

    out, _ = tiny_run
    run = tmp_path / "run"
    shutil.copytree(out, run)
    assert cli.main(["analyze", str(run)]) == 0
    figures = ["fig07_near_wall", "fig08_snapshots", "fig09_horizontal_sections", "fig10_vertical_sections",
               "fig11_tangential_profile", "fig12_packing_horizontal", "fig13_packing_vertical"]
    for name in figures:
        assert (run / f"{name}.png").stat().st_size > 5000, name
    for name in ["horizontal_sections", "vertical_sections", "tangential_profile", "near_wall"]:
        assert (run / f"{name}.npz").is_file(), name
    summary = json.loads((run / "analysis.json").read_text())
    for key in ("near_wall_tangential_velocity", "mean_packing_density", "tangential_profile"):
        assert key in summary
    assert 0.0 < summary["mean_packing_density"] < 0.74
