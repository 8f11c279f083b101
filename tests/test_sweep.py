"""Sweeps on Dask: a 2 x 2 sweep of tiny runs (a few hundred particles, 10 ms, one CPU thread
each) on a LocalCluster and on a scheduler and two workers started as separate processes,
resume and skip, a worker killed in the middle of a run, failures recorded, bad specs refused."""
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed")

from openmmdem import cli
from openmmdem.study.sweep import SpecError, sweep
from openmmdem.study.sweep_metrics import METRICS, read_metrics
from openmmdem.study.sweep_run import ATTEMPTS, LockBusy, RunLock, run_task
from openmmdem.study.sweep_spec import load_spec, plan_runs

TINY = {"particles": 200, "duration": 0.01, "save-every": 0.001, "settle-max": 0.01, "jog-angle": 2.0,
        "threads": 1, "checkpoint-every": 0.002, "no-analysis": True}
# physics columns: everything the runs compute, not how fast
PHYSICS = ("max_overlap", "mean_overlap", "torque", "power", "lacey_final", "summary.json:final_kinetic_energy_J",
           "summary.json:final_time_s")
METRIC_NAMES = [*PHYSICS, "wall_time", "particle_steps_per_second"]
KILLED = "rpm=400_particles=300"


def spec(**kw):
    d = {"options": dict(TINY), "vary": {"rpm": [100, 400], "particles": [200, 300]},
         "metrics": METRIC_NAMES}
    d.update(kw)
    return d


def physics(result):
    return {r["run"]: [r["values"][c.split(":")[-1]] for c in PHYSICS] for r in result.rows}


def same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(np.array(a[k], float), np.array(b[k], float), equal_nan=True), k


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "local"
    return sweep(spec(), out=out, workers=2, log=None)


def test_local_cluster_sweep_writes_runs_tables_and_plots(local):
    out = local.out
    assert local.complete and len(local.rows) == 4 and sorted(local.launched) == sorted(r["run"] for r in local.rows)
    names = {r["run"] for r in local.rows}
    assert names == {"rpm=100_particles=200", "rpm=100_particles=300", "rpm=400_particles=200", KILLED}
    for r in local.rows:
        run = out / "runs" / r["run"]
        summary = json.loads((run / "summary.json").read_text())
        assert summary["status"] == "complete" and summary["parameters"]["rpm"] == r["parameters"]["rpm"]
        assert summary["parameters"]["n_particles"] == r["parameters"]["particles"]
        assert summary["run"]["threads"] == 1 and r["values"]["max_overlap"] == summary["max_overlap_fraction"]
        assert r["values"]["max_overlap"] > 0            # the particles touch: a real run
        for col, key in (("torque", "torque_Nm"), ("power", "power_W")):   # the documented keys
            assert r["values"][col] == summary["impeller"][key]["mean"] and math.isfinite(r["values"][col])
            assert r["values"][col + "_sem"] == summary["impeller"][key]["sem"]
    rows = (out / "sweep.csv").read_text().splitlines()
    assert len(rows) == 5 and rows[0].startswith("run,status,rpm,particles,max_overlap")
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["varied"] == ["rpm", "particles"] and len(doc["runs"]) == 4
    assert (out / "plots" / "max_overlap_vs_rpm.png").stat().st_size > 0
    assert (out / "plots" / "max_overlap_vs_particles.png").stat().st_size > 0
    # faster impeller, harder contacts: the 400 RPM runs overlap more than the 100 RPM ones
    mo = {r["run"]: r["values"]["max_overlap"] for r in local.rows}
    assert mo[KILLED] > mo["rpm=100_particles=300"]


def test_rerun_skips_everything_without_a_cluster(local, monkeypatch):
    import distributed

    def no_cluster(*a, **k):
        raise AssertionError("a sweep with nothing to run started a cluster")

    monkeypatch.setattr(distributed, "LocalCluster", no_cluster)
    before = {p: p.stat().st_mtime_ns for p in local.out.glob("runs/*/summary.json")}
    csv = (local.out / "sweep.csv").read_text()
    again = sweep(spec(), out=local.out, log=None, plots=False)
    assert again.launched == [] and again.complete
    assert {p: p.stat().st_mtime_ns for p in local.out.glob("runs/*/summary.json")} == before
    assert (local.out / "sweep.csv").read_text() == csv
    assert cli.main(["sweep", "--out", str(local.out), "--vary", "rpm=100,400", "--vary", "particles=200,300",
                     "--metrics", ",".join(METRIC_NAMES), *_argv(TINY)]) == 0


def _argv(options):
    out = []
    for k, v in options.items():
        out += [f"--{k}"] if v is True else [f"--{k}", str(v)]
    return out


def _start(cmd, env=None):
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env,
                            start_new_session=True)


@pytest.fixture
def scheduler(tmp_path):
    """A scheduler and two workers as separate processes on 127.0.0.1; the workers kill their
    run KILLED at frame 5 (the test-only variable)."""
    dask = [sys.executable, "-m", "dask"]   # the `dask scheduler` / `dask worker` commands
    file = tmp_path / "scheduler.json"
    procs = [_start([*dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(file)])]
    env = dict(os.environ, OPENMMDEM_SWEEP_TEST_KILL_WORKER=f"{KILLED}:5")
    try:
        deadline = time.monotonic() + 60
        while not file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(file.read_text())["address"]
        for _ in range(2):
            procs.append(_start([*dask, "worker", address, "--nthreads", "1",
                                 "--host", "127.0.0.1", "--no-dashboard"], env))
        from distributed import Client

        with Client(address, timeout=30) as c:
            c.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)


def test_scheduler_and_two_workers_same_physics_and_a_killed_worker_resumes(local, scheduler, tmp_path):
    result = sweep(spec(), out=tmp_path / "remote", scheduler=scheduler, log=None, plots=False)
    assert result.complete, [(r["run"], r["error"]) for r in result.rows]
    same(physics(result), physics(local))             # bit for bit, timings excluded
    killed = next(r for r in result.rows if r["run"] == KILLED)
    assert killed["resumed_from_frame"] == 5 and killed["attempts"] == 2
    events = [json.loads(ln) for ln in (tmp_path / "remote" / "runs" / KILLED / ATTEMPTS).read_text().splitlines()]
    assert [e["event"] for e in events] == ["start", "test kill", "start", "end"]
    assert events[0]["pid"] != events[2]["pid"] and "--resume" in events[2]["argv"]
    assert events[1]["pid"] == events[0]["pid"]          # the first writer died before the second began
    for r in result.rows:
        if r["run"] != KILLED:
            assert r["attempts"] == 1 and r["resumed_from_frame"] is None


def test_ctrl_c_leaves_every_run_consistent_and_the_next_sweep_resumes(tmp_path):
    import h5py

    # long enough that the interrupt reaches the runs before they end, also on a loaded machine (at 0.3 s
    # both runs once finished first while another test suite shared the cores)
    opts = dict(TINY, duration=1.0)
    names = ["rpm=100", "rpm=400"]
    argv = ["sweep", "--vary", "rpm=100,400", *_argv(opts), "--out", str(tmp_path), "--metrics", "max_overlap",
            "--workers", "2"]
    # SIGINT as on a terminal, even when the tests run where it is ignored (a background job)
    proc = subprocess.Popen([sys.executable, "-m", "openmmdem", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not all((tmp_path / "runs" / n / "checkpoint.json").exists() for n in names):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)                 # what a terminal's Ctrl-C sends
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    statuses = {}
    for n in names:
        run = tmp_path / "runs" / n
        # interrupted; or, on a machine so loaded that the interrupt reached it late, complete
        statuses[n] = json.loads((run / "summary.json").read_text())["status"]
        assert statuses[n] in ("interrupted", "complete"), (n, (run / "run.log").read_text()[-2000:], err)
        done = json.loads((run / "checkpoint.json").read_text())["frames_written"]
        with h5py.File(run / "frames.h5", "r") as f:
            assert done <= len(f["time"]) <= 1001 and np.all(np.isfinite(f["positions"][:]))
    assert "interrupted" in statuses.values(), statuses
    again = sweep(spec(options=opts, vary={"rpm": [100, 400]}, metrics=["max_overlap"]), out=tmp_path,
                  workers=2, plots=False, log=None)
    assert again.complete
    for r in again.rows:
        if statuses[r["run"]] == "interrupted":
            assert r["resumed_from_frame"] > 0 and r["run"] in again.launched


def test_runs_share_the_cores_of_a_host():
    from distributed import Client

    from openmmdem.study.sweep_run import _worker_threads
    from openmmdem.units import usable_cores

    for threads in (1, 2):
        with Client(processes=False, n_workers=1, threads_per_worker=threads, dashboard_address=None) as c:
            assert c.submit(_worker_threads, pure=False).result() == max(1, usable_cores() // threads)


def test_second_writer_waits_for_the_lock_then_gives_up(tmp_path):
    run = plan_runs(spec(vary={"rpm": [100]}), check_runs=False)[0]
    job = {"name": run.name, "run_dir": str(tmp_path / run.name), "base": "mipro", "argv": run.argv,
           "values": run.values, "threads": 1, "cpu": True, "metrics": [METRICS["max_overlap"]],
           "lock_timeout": 0.5, "retry_failed": False, "analysis": False}
    (tmp_path / run.name).mkdir()
    with RunLock(tmp_path / run.name):
        with pytest.raises(LockBusy, match="being written by pid"):
            run_task(job)
    assert not (tmp_path / run.name / "frames.h5").exists()


def test_a_failing_run_is_recorded_and_the_others_go_on(tmp_path):
    from distributed import Client

    # a Client passed in (here an in-process cluster: each run is its own process anyway)
    with Client(processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None) as client:
        result = sweep(spec(vary={"rpm": [250, 200000]}, metrics=["max_overlap"]), client, out=tmp_path,
                       plots=False, log=None)
    status = {r["run"]: r for r in result.rows}
    assert status["rpm=250"]["status"] == "complete"
    assert status["rpm=200000"]["status"] == "unstable" and "overlap" in status["rpm=200000"]["error"]
    assert "unstable" in (tmp_path / "sweep.csv").read_text()
    again = sweep(spec(vary={"rpm": [250, 200000]}, metrics=["max_overlap"]), out=tmp_path, log=None, plots=False)
    assert again.launched == []                     # an unstable run has ended: not rerun by default


def test_any_option_of_the_granulator_command_passes_through(tmp_path):
    import granulator_shapes as gs
    from distributed import Client

    bowl = gs.write(tmp_path / "bowl.stl", gs.bowl("open"))
    imps = [gs.write(tmp_path / f"impeller{n}.stl", gs.impeller(n)) for n in (2, 4)]
    options = dict(TINY, bowl=bowl, units="mm", axis=[0, 0, 1])
    options.pop("checkpoint-every")
    d = {"base": "granulator", "options": options, "vary": {"impeller": imps}, "metrics": ["torque"]}
    with Client(processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None) as client:
        result = sweep(d, client, out=tmp_path / "sweep", plots=False, log=None)
    assert result.complete and [r["run"] for r in result.rows] == ["impeller=impeller2", "impeller=impeller4"]
    for r, n in zip(result.rows, (2, 4)):
        summary = json.loads((tmp_path / "sweep" / r["run_dir"] / "summary.json").read_text())
        assert summary["geometry"]["n_blades"] == n and summary["geometry"]["source"]["units"] == "mm"
        assert r["values"]["torque"] == summary["impeller"]["torque_Nm"]["mean"]


def test_metrics_read_the_analysis_keys_it_documents(local):
    from openmmdem.analysis import analyze_run

    run = local.out / "runs" / KILLED
    report = analyze_run(run, figures_too=False, n_sub=2)
    values, notes = read_metrics(run, [METRICS["packing_density"], METRICS["near_wall_velocity"],
                                       METRICS["lacey_final"]])
    assert values["packing_density"] == report.summary["mean_packing_density"] > 0
    summary = json.loads((run / "summary.json").read_text())
    lacey = (summary.get("mixing") or {}).get("lacey_final", report.summary["mixing_index"]["plane"]["final"])
    assert np.array_equal(values["lacey_final"], np.nan if lacey is None else lacey, equal_nan=True)
    nw = report.summary["near_wall_tangential_velocity"]
    assert (math.isnan(values["near_wall_velocity"]) and any("near_wall" in n for n in notes)) if nw is None \
        else values["near_wall_velocity"] == nw


@pytest.mark.parametrize("bad, words", [
    ({"vary": {"rpmm": [1, 2]}}, "unknown parameter 'rpmm'"),
    ({"vary": {"rpm": []}}, "empty"),
    ({"vary": {"rpm": ["fast"]}}, "rpm must be a number in RPM"),
    ({"vary": {"duration": ["5 ms"]}}, "duration must be a number in s"),
    ({"vary": {"particles": [2.5]}}, "particles must be an integer"),
    ({"vary": {"particles": [10 ** 8]}}, "do not fit"),
    ({"vary": {"rpm": [1, 1]}}, "listed twice"),
    ({"options": {"out": "x"}}, "--out cannot be set"),
    ({"combine": "zip", "vary": {"rpm": [1, 2], "particles": [200]}}, "one length"),
    ({"repeats": 0}, "repeats must be at least 1"),
    ({"metrics": ["torq"]}, "unknown metric"),
    ({"base": "drop"}, "unknown base command"),
    ({"colour": 1}, "unknown key"),
])
def test_bad_specs_are_refused_before_any_run(bad, words, tmp_path):
    d = spec()
    d.update(bad)
    with pytest.raises(SpecError, match=words.replace("(", r"\(")):
        sweep(d, out=tmp_path / "s", log=None)
    assert not (tmp_path / "s" / "runs").exists()


def test_a_scheduler_that_does_not_answer_is_an_error_within_its_timeout(tmp_path):
    t0 = time.monotonic()
    with pytest.raises(SpecError, match="no Dask scheduler answered"):
        sweep(spec(), out=tmp_path, scheduler="tcp://127.0.0.1:9", timeout=1.0, log=None)
    assert time.monotonic() - t0 < 15 and not (tmp_path / "runs").exists()


def test_cli_options_toml_and_repeats(tmp_path, capsys):
    toml = tmp_path / "s.toml"
    toml.write_text('base = "mipro"\nrepeats = 2\n[options]\nrpm = 250\nparticles = 200\n[vary]\n'
                    'duration = [0.01, 0.02]\n')
    runs = plan_runs(load_spec(toml), check_runs=False)
    assert [r.name for r in runs] == ["duration=0.01_seed=0", "duration=0.01_seed=1", "duration=0.02_seed=0",
                                      "duration=0.02_seed=1"]
    assert "--seed" in runs[1].argv and runs[1].argv[runs[1].argv.index("--seed") + 1] == "1"
    assert cli.main(["sweep", str(toml), "--vary", "rpm=1,2", "--particles", "x", "--out", str(tmp_path)]) == 2
    assert "particles must be an integer" in capsys.readouterr().err
    example = Path(__file__).parent.parent / "examples" / "power_curve.toml"
    assert [r.values["rpm"] for r in plan_runs(example)] == [100, 250, 500, 1000]   # checked by dry runs
    toml.write_text("[vary\n")
    assert cli.main(["sweep", str(toml)]) == 2
    assert "not valid TOML" in capsys.readouterr().err
