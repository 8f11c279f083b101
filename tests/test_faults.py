"""Bad input and faults a demanding new user finds: one test for each, asserting the error type and
that the message names the value, the warning's text, the exit status or the files after a signal."""
import json
import subprocess
import sys
import textwrap
import warnings

import h5py
import numpy as np
import pytest
import trimesh
from openmm import unit

import openmmdem as dem
from openmmdem import cli, units
from openmmdem.geometry import MeshError, load_mesh
from openmmdem.study import preset, presets, run_mipro, RunOptions
from openmmdem.study.procedure import ThreadCountWarning
from helpers import square_floor


def two_apart(radius=1e-3, density=1000.0):
    scene = dem.Scene(gravity=(0, 0, 0))
    scene.add_particles([[0, 0, 0], [0.01, 0, 0]], radius=radius, material=dem.Material(density=density))
    return scene


def tiny(**kw):
    base = dict(n_particles=30, settle_max=0.002, jog_angle_deg=1.0, duration=0.004, save_every=1e-3)
    base.update(kw)
    return preset("quick", **base)


# 1 ------------------------------------------------------------------ threads

def test_threads_are_bounded_by_the_usable_cores_and_must_be_integers(monkeypatch):
    monkeypatch.setattr(units, "usable_cores", lambda: 2)
    scene = two_apart()
    with pytest.raises(ValueError, match=r"threads = 100000 is more than 4 times the 2 cores"):
        scene.simulation(platform="CPU", threads=100000)
    with pytest.raises(TypeError, match=r"threads must be an integer, got 1.9"):
        scene.simulation(platform="CPU", threads=1.9)
    with pytest.raises(ValueError, match=r"properties\['Threads'\] must be a positive whole number, got '-3'"):
        scene.simulation(platform="CPU", properties={"Threads": "-3"})
    with pytest.raises(ValueError, match=r"properties\['Threads'\] = 9 is more than 4 times"):
        scene.simulation(platform="CPU", properties={"Threads": "9"})
    with pytest.warns(RuntimeWarning, match=r"threads = 3 is more than the 2 cores this process may use"):
        sim = scene.simulation(platform="CPU", threads=3)
    assert sim.cpu_threads == 3


# 2 ------------------------------------------------------------------ particles in walls

def test_particle_wall_overlap_warns_and_a_centre_inside_a_solid_is_refused():
    mat = dem.Material()
    scene = dem.Scene()
    scene.add_mesh(square_floor(0.05), mat, name="floor")
    scene.add_particles([[0, 5e-4, 0], [0.01, 2e-3, 0]], radius=1e-3, material=mat)
    with pytest.warns(RuntimeWarning, match=r"1 particle\(s\) overlap mesh 'floor' initially .* particle 0, "
                                            r"by 25.0% \(0.0005 m\)"):
        scene.simulation()

    block = trimesh.creation.box(extents=(0.01, 0.01, 0.01))
    scene = dem.Scene()
    scene.add_mesh(block, mat, name="block")
    outside = [[0.02 + 3e-3 * k, 0, 0] for k in range(5)]
    scene.add_particles(outside + [[0.001, 0.0, 0.002]], radius=1e-3, material=mat)
    with pytest.raises(ValueError, match=r"1 particle\(s\) have their centre inside the closed mesh 'block' "
                                         r"\(a solid body.*particle 5 at \[0.001, 0.0, 0.002\]"):
        scene.simulation()

    # the same closed box holding the particles is their container: nothing to refuse
    box = dem.Scene()
    box.add_mesh(trimesh.creation.box(extents=(0.05, 0.05, 0.05)), mat, name="box")
    box.add_particles([[0, 0, 0], [0.005, 0, 0]], radius=1e-3, material=mat)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        box.simulation()


# 3 ------------------------------------------------------------------ CLI errors

def test_cli_errors_are_one_line_and_status_2(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("not a directory")
    cases = [(["--out", str(a_file)], "is a file, not a directory"),
             (["--out", str(a_file / "sub")], "cannot be created"),
             (["--threads", "100000"], "more than 4 times")]
    if "OpenCL" in cli._platforms():
        # the GPU kernels have no custom spring force: refused in one line
        cases.append((["--platform", "OpenCL", "--normal-force", "custom"], "the GPU kernels do not run"))
    for argv, words in cases:
        assert cli.main(["mipro", "--particles", "30", *argv] +
                        ([] if "--out" in argv else ["--out", str(tmp_path / "run")])) == 2, argv
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and words in err and "Traceback" not in err, err
    assert cli.main(["drop", "--out", str(a_file)]) == 2
    assert "is a file" in capsys.readouterr().err


# 4 ------------------------------------------------------------------ resume of a finished run

def test_resume_of_a_complete_run_says_so_and_changes_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(presets.PRESETS, "quick", presets.QUICK.replace(n_particles=30, settle_max=0.002,
                                                                        jog_angle_deg=1.0))
    out = tmp_path / "run"
    argv = ["mipro", "--duration", "0.003", "--save-every", "0.001", "--platform", "Reference",
            "--out", str(out), "--no-analysis", "--quiet"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert cli.main(argv) == 0
        before = {p.name: p.read_bytes() for p in out.iterdir()}
        capsys.readouterr()
        assert cli.main(argv + ["--resume"]) == 0
    assert "is already complete (4 frames, 0.003 s): nothing to do" in capsys.readouterr().out
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    with pytest.raises(dem.study.checkpoint.ResumeError, match="holds 4 frames, more than the 3"):
        run_mipro(tiny(duration=0.002), out, RunOptions(), resume=True, log=None)


# 5 ------------------------------------------------------------------ SIGTERM

def test_sigterm_flushes_writes_the_interrupted_summary_and_exits_143(tmp_path):
    out = tmp_path / "run"
    script = textwrap.dedent(f"""
        import os, signal, sys, warnings
        warnings.simplefilter("ignore")
        from openmmdem import cli
        from openmmdem.study import output, presets
        presets.PRESETS["quick"] = presets.QUICK.replace(n_particles=30, settle_max=0.002, jog_angle_deg=1.0)
        append = output.FramesWriter.append
        def append_then_term(self, frame):   # what a batch scheduler does when the job's time is up
            append(self, frame)
            if self.count == 3:
                os.kill(os.getpid(), signal.SIGTERM)
        output.FramesWriter.append = append_then_term
        sys.exit(cli.main(["mipro", "--duration", "0.01", "--save-every", "0.001", "--platform",
                           "Reference", "--out", {str(out)!r}, "--no-analysis", "--quiet",
                           "--checkpoint-every", "0.001"]))
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 143, proc.stderr
    assert "terminated (SIGTERM)" in proc.stderr and "--resume" in proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["signal"] == "SIGTERM"
    assert "--resume" in summary["resume_command"] and str(out) in summary["resume_command"]
    with h5py.File(out / "frames.h5", "r") as f:
        n = len(f["time"])
        assert n >= 3 and np.all(np.isfinite(f["positions"][:n]))
    resumed = run_mipro(tiny(duration=0.01), out, RunOptions(progress=False, checkpoint_every=0.001),
                        resume=True, log=None)
    assert resumed["status"] == "complete" and resumed["resumed_from_frame"] >= 2   # the last checkpoint
    with h5py.File(out / "frames.h5", "r") as f:
        assert len(f["time"]) == 11


# 6 ------------------------------------------------------------------ checkpoints and threads

def test_checkpoint_of_another_scene_is_refused_and_thread_counts_are_recorded(tmp_path):
    a, b = two_apart(radius=1e-3), two_apart(radius=1.2e-3)
    sim = a.simulation()
    sim.save_checkpoint(tmp_path / "a.chk")
    with pytest.raises(ValueError, match=r"is from another scene: the checkpoint holds 2 particles \(radius "
                                         r"0.001 m\).*this simulation holds 2 particles \(radius 0.0012 m\)"):
        b.simulation().load_checkpoint(tmp_path / "a.chk")
    other_material = two_apart(density=2000.0).simulation()
    with pytest.raises(ValueError, match=r"materials \[0: 1000 kg/m\^3\].*materials \[0: 2000 kg/m\^3\]"):
        other_material.load_checkpoint(tmp_path / "a.chk")
    a.simulation().load_checkpoint(tmp_path / "a.chk")          # the same scene loads

    out = tmp_path / "run"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        summary = run_mipro(tiny(), out, RunOptions(platform="CPU", threads=1, progress=False,
                                                    checkpoint_every=0.001), log=None)
    assert summary["run"]["cpu_threads"] == 1
    import trimesh
    assert summary["run"]["packages"]["trimesh"] == trimesh.__version__   # the meshes' triangle order follows it
    with pytest.warns(ThreadCountWarning, match=r"run with 1 CPU threads and is resumed with 2: .*not bit "
                                                r"for bit"):
        run_mipro(tiny(duration=0.006), out, RunOptions(platform="CPU", threads=2, progress=False,
                                                        checkpoint_every=0.001), resume=True, log=None)


# 7 ------------------------------------------------------------------ messages that mislead

def test_messages_name_the_real_cause(tmp_path):
    bad = tmp_path / "corrupt.stl"
    bad.write_bytes(np.random.default_rng(0).bytes(3000))
    with pytest.raises(MeshError, match="corrupt.stl is not a readable mesh file") as info:
        load_mesh(bad)
    assert "charset" not in str(info.value) and "module" not in str(info.value)

    scene = dem.Scene()
    scene.add_particles([[0, 0, 0], [0.01, 0, 0], [0, 0, 0]], radius=1e-3, material=dem.Material())
    with pytest.raises(ValueError, match=r"particles 0 and 2 are at the same position \[0.0, 0.0, 0.0\]"):
        scene.simulation()

    scene = two_apart()
    scene.add_mesh(square_floor(0.05, y=-0.01), dem.Material(), motion=dem.Rotation(10.0))
    sim = scene.simulation()
    with pytest.raises(TypeError, match="mesh index must be an integer, got 0.7"):
        sim.set_rpm(0.7, 100.0)
    with pytest.raises(IndexError, match="mesh index 3 out of range"):
        sim.set_rpm(3, 100.0)
    sim.set_rpm(np.int64(0), 100.0)
    assert sim.rpm(0) == 100.0


# 8 ------------------------------------------------------------------ no silent coercion

def test_values_are_not_coerced_and_quantities_are_accepted_everywhere():
    sim = two_apart().simulation()
    for n in (2.9, "3", True):
        with pytest.raises(TypeError, match=f"the number of steps must be an integer, got {n!r}"):
            sim.step(n)
    sim.step(np.int64(3))
    assert sim.step_count == 3
    m = dem.Material(density=1.75 * unit.gram / unit.centimeter**3)
    assert m.density == pytest.approx(1750.0)
    assert dem.Rotation(rpm=250 / unit.minute).rpm == pytest.approx(250.0)
    with pytest.raises(TypeError, match=r"density must be a density \(kg/m\^3.*got 1.75 g/cm \(dimension "
                                         r"mass length\*\*-1\)"):
        dem.Material(density=1.75 * unit.gram / unit.centimeter)
    with pytest.raises(TypeError, match=r"rpm must be a rotation speed .*got 250 m/s"):
        dem.Rotation(rpm=250 * unit.meter / unit.second)
    with pytest.raises(TypeError, match=r"stiffness must be a stiffness .*got 10000.0 N \(dimension mass length time\*\*-2\)"):
        dem.Scene(stiffness=1e4 * unit.newton)


# 9 ------------------------------------------------------------------ save-every longer than duration

def test_save_every_longer_than_the_run_is_refused(capsys, tmp_path):
    with pytest.raises(ValueError, match=r"save_every \(0.5 s\) is longer than the main run's duration "
                                         r"\(0.1 s\): the run would save only its first frame"):
        preset("quick", duration=0.1, save_every=0.5)
    assert cli.main(["mipro", "--duration", "0.1", "--save-every", "0.5", "--dry-run",
                     "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "longer than the main run's duration" in err


# 10 ----------------------------------------------------------------- a damaged checkpoint

def test_resume_from_a_damaged_checkpoint_is_one_line_exit_2_and_touches_nothing(tmp_path, monkeypatch,
                                                                                  capsys):
    monkeypatch.setitem(presets.PRESETS, "quick", presets.QUICK.replace(n_particles=30, settle_max=0.002,
                                                                        jog_angle_deg=1.0))
    out = tmp_path / "run"
    argv = ["mipro", "--save-every", "0.001", "--checkpoint-every", "0.001", "--platform", "Reference",
            "--out", str(out), "--no-analysis", "--quiet"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert cli.main(argv + ["--duration", "0.003"]) == 0
    state_path = out / "checkpoint.json"
    good = json.loads(state_path.read_text())
    chk = out / good["file"]
    chk_bytes = chk.read_bytes()
    damage = {   # what is damaged -> the words the one-line message must hold
        "truncated json": (lambda: state_path.write_text(state_path.read_text()[:40]), "is unreadable"),
        "a list": (lambda: state_path.write_text("[1, 2]"), "not a checkpoint record"),
        "no file": (lambda: state_path.write_text(json.dumps({k: v for k, v in good.items() if k != "file"})),
                    "no valid 'file'"),
        "frames as text": (lambda: state_path.write_text(json.dumps(dict(good, frames_written="3"))),
                           "no valid 'frames_written'"),
        "truncated chk": (lambda: chk.write_bytes(chk_bytes[:len(chk_bytes) // 2]), "cannot be loaded"),
    }
    capsys.readouterr()
    for what, (spoil, words) in damage.items():
        state_path.write_text(json.dumps(good))
        chk.write_bytes(chk_bytes)
        spoil()
        before = {p.name: p.read_bytes() for p in out.iterdir()}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            assert cli.main(argv + ["--duration", "0.005", "--resume"]) == 2, what
        captured = capsys.readouterr()
        err = captured.err.strip()
        assert len(err.splitlines()) == 1 and words in err and "Traceback" not in err, (what, err)
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before, what   # nothing half-written
