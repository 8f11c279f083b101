"""Parameter sweeps on Dask: many ordinary runs, one table of results.

:func:`sweep` checks the whole spec first (:mod:`.sweep_spec`), skips the runs that already
ended, sends the others to a Dask cluster as one task each (:func:`.sweep_run.run_task`),
collects the small per-run rows as they finish, and writes ``sweep.csv``, ``sweep.json`` and the
plots (:mod:`.sweep_results`).  The sweep directory holds::

    SWEEP_DIR/sweep-plan.json      the checked spec and every run's command line
    SWEEP_DIR/runs/NAME/           one ordinary run directory per run (analyze, movie, ParaView)
    SWEEP_DIR/sweep.csv, sweep.json, plots/METRIC_vs_PARAMETER.png

The cluster: a ``dask.distributed.Client`` you pass, or the scheduler at ``scheduler``
("tcp://HOST:PORT"), or else a ``LocalCluster`` of ``workers`` processes (default: the cores
divided by the threads per run) with one run at a time each.  The run directories must be on a
file system that the workers and this process share.
"""
import contextlib
import json
import os
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from .sweep_metrics import resolve_metrics
from .sweep_run import FINISHED, RunProcessDied, interrupt_runs, run_state, run_task
from .sweep_spec import SpecError, load_spec, plan_runs

__all__ = ["sweep", "SweepResult", "SpecError", "SweepInterrupted"]


class SweepInterrupted(KeyboardInterrupt):
    """The sweep was interrupted; its tables hold the runs that had ended.

    Parameters
    ----------
    result : SweepResult
        What the sweep had when it was interrupted.
    """

    def __init__(self, result):
        super().__init__("sweep interrupted")
        self.result = result


@dataclass
class SweepResult:
    """What a sweep did.

    Parameters
    ----------
    out : Path
        The sweep directory.
    rows : list of dict
        One per run (see :mod:`.sweep_results`; metrics in their stated units).
    launched : list of str
        The names of the runs this call started or resumed (the others were skipped).
    files : dict
        Name -> path of sweep.csv, sweep.json and each plot.
    """
    out: Path
    rows: list
    launched: list
    files: dict = field(default_factory=dict)

    @property
    def complete(self):
        """True when every run's status is "complete"."""
        return all(r["status"] == "complete" for r in self.rows)


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise SpecError("sweeps run on Dask: pip install 'openmmdem[sweep]' (dask[distributed])") from None
    return distributed


@contextlib.contextmanager
def _client(client, scheduler, workers, threads, timeout, log):
    """The Client to use: ``client``, one connected to ``scheduler``, or a LocalCluster's."""
    if client is not None:
        yield client
        return
    distributed = _import_distributed()
    if scheduler:
        try:
            c = distributed.Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError, ValueError) as exc:
            raise SpecError(f"no Dask scheduler answered at {scheduler} within {timeout:g} s ({exc})") from None
        try:
            if not c.scheduler_info().get("workers"):
                log(f"the scheduler at {scheduler} has no workers yet: the runs wait for them")
            yield c
        finally:
            c.close()
        return
    from ..units import usable_cores

    n = workers or max(1, usable_cores() // threads)
    log(f"starting a local Dask cluster: {n} worker process(es), one run of {threads} thread(s) each")
    cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=None)
    try:
        with distributed.Client(cluster) as c:
            yield c
    finally:
        cluster.close()


def _platform_and_threads(base, argv):
    from ..cli import command_parser

    args = command_parser(base).parse_args(argv)
    return getattr(args, "platform", "CPU"), getattr(args, "threads", None), not getattr(args, "no_analysis", False)


def _check_existing(runs, out):
    for r in runs:
        if run_state(out / "runs" / r.name, r.argv) == "mismatch":
            raise SpecError(f"{out / 'runs' / r.name} holds a run made with other options than this "
                            f"sweep's ({' '.join(r.argv)}); use another out, or remove it")


def sweep(spec, client=None, *, out=None, scheduler=None, workers=None, timeout=None,
          retry_failed=False, lock_timeout=60.0, plots=True, progress=None, log=print):
    """Run a sweep of runs on Dask.

    Everything is checked before any run starts (:class:`SpecError`).  A run that fails is a row with
    its status and error, and the others go on.  Ctrl-C interrupts the running runs (each flushes its
    files and writes the "interrupted" status), writes the tables of the runs that ended and raises
    :class:`SweepInterrupted`; the same call resumes the sweep.

    Parameters
    ----------
    spec : str, Path, dict or SweepSpec
        The sweep (a TOML path, a dict or a :class:`~.sweep_spec.SweepSpec`).
    client : dask.distributed.Client, optional
        Run on its cluster.
    out : str or Path, optional
        Sweep directory (default: the spec's ``out``, else ``runs/sweep``).
    scheduler : str, optional
        "tcp://HOST:PORT" of a running Dask scheduler (default: the spec's, else a LocalCluster
        here).  One that does not answer within ``timeout`` is a :class:`SpecError`.
    workers : int, optional
        Worker processes of the LocalCluster (default: usable cores // threads per run).
    timeout : float, optional
        Seconds to wait for the scheduler (default: the spec's, 10).
    retry_failed : bool, optional
        Start the runs that ended unstable or failed over (default: keep their rows).
    lock_timeout : float, optional
        Seconds a run waits for another writer of its directory to finish.
    plots : bool, optional
        Draw plots/METRIC_vs_PARAMETER.png (matplotlib).
    progress : bool, optional
        A bar over runs (None: on a terminal only).
    log : callable or None, optional
        Where one-line messages go.

    Returns
    -------
    SweepResult
        The rows and files.
    """
    from .sweep_results import write_results

    log = log or (lambda *a, **k: None)
    spec = load_spec(spec)
    try:
        metrics = resolve_metrics(spec.metrics)
    except ValueError as exc:
        raise SpecError(str(exc)) from None
    runs = plan_runs(spec)
    out = Path(out or spec.out or "runs/sweep")
    scheduler = scheduler or spec.scheduler
    timeout = float(timeout if timeout is not None else spec.timeout)
    if client is None and not scheduler:
        _import_distributed()
    _check_existing(runs, out)
    platform, threads, analysis = _platform_and_threads(spec.base, runs[0].argv)
    cpu = platform == "CPU"
    out.mkdir(parents=True, exist_ok=True)
    _write_plan(out, spec, runs)

    if client is None and not scheduler and threads is None:   # a LocalCluster: cores // workers each
        from ..units import usable_cores
        threads = max(1, usable_cores() // workers) if workers else 1
    jobs = [{"name": r.name, "run_dir": str((out / "runs" / r.name).resolve()), "base": spec.base,
             "argv": r.argv, "values": r.values, "threads": threads,
             "cpu": cpu, "metrics": metrics, "lock_timeout": lock_timeout, "retry_failed": retry_failed,
             "analysis": analysis} for r in runs]
    rows, todo = {}, []
    for job in jobs:
        state = run_state(job["run_dir"], job["argv"])
        if state == "complete" or (state in FINISHED and not retry_failed):
            rows[job["name"]] = run_task(job)       # only reads the run directory (and may finish its analysis)
        else:
            todo.append(job)
    if rows:
        log(f"{len(rows)} of {len(jobs)} runs already ended: skipped")
    launched = [j["name"] for j in todo]
    interrupted = False
    if todo:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), initial=len(rows), desc="sweep", unit="run",
                   disable=None if progress is None else not progress)
        try:
            with _client(client, scheduler, workers, threads or 1, timeout, log) as c:
                interrupted = _run_on(c, todo, rows, bar, timeout, log)
        finally:
            bar.close()
    ordered = [_full_row(rows.get(j["name"]), j, runs[k]) for k, j in enumerate(jobs)]
    result = SweepResult(out, ordered, launched)
    result.files = write_results(out, ordered, spec, runs, metrics, plots)
    if interrupted:
        raise SweepInterrupted(result)
    return result


def _run_on(client, todo, rows, bar, timeout, log):
    """Submit ``todo`` to ``client`` and fill ``rows`` as they end; True when interrupted."""
    distributed = _import_distributed()
    tag = uuid.uuid4().hex[:8]
    futures = {client.submit(run_task, job, key=f"openmmdem-run-{job['name']}-{tag}", retries=2): job
               for job in todo}
    try:
        for future in distributed.as_completed(futures):
            job = futures[future]
            rows[job["name"]] = _collect(future, job)
            bar.update(1)
            bar.set_postfix_str(f"last: {job['name']} {rows[job['name']]['status']}")
        return False
    except KeyboardInterrupt:
        log("\ninterrupted: stopping the running runs (each flushes its files and can be resumed)")
        with contextlib.suppress(Exception):
            client.run(interrupt_runs)
        pending = [f for f in futures if not f.done()]
        deadline = time.monotonic() + max(timeout, 30.0)
        with contextlib.suppress(Exception, KeyboardInterrupt):
            distributed.wait(pending, timeout=max(1.0, deadline - time.monotonic()))
        for future, job in futures.items():
            if job["name"] not in rows and future.done():
                rows[job["name"]] = _collect(future, job)
        client.cancel([f for f in futures if not f.done()])
        return True


def _collect(future, job):
    """The row of a finished future; a task that failed for good is a row with its error."""
    try:
        return future.result()
    except (RunProcessDied, Exception) as exc:   # KilledWorker, LockBusy, an error in the task
        name = type(exc).__name__
        status = "worker died" if name == "KilledWorker" else "failed"
        return {"run": job["name"], "status": status, "error": f"{name}: {exc}", "values": {},
                "notes": [], "resumed_from_frame": None, "threads": None, "attempts": None}


def _full_row(row, job, run):
    if row is None:
        row = {"run": job["name"], "status": "not run", "error": "the sweep was interrupted before it ran",
               "values": {}, "notes": [], "resumed_from_frame": None, "threads": None, "attempts": None}
    return dict(row, parameters=dict(run.values), run_dir=os.path.join("runs", job["name"]))


def _write_plan(out, spec, runs):
    plan = {"base": spec.base, "options": spec.options, "vary": spec.vary, "combine": spec.combine,
            "repeats": spec.repeats, "metrics": spec.metrics,
            "runs": [{"name": r.name, "values": r.values, "argv": r.argv} for r in runs]}
    tmp = out / "sweep-plan.json.tmp"
    tmp.write_text(json.dumps(plan, indent=1, default=str))
    os.replace(tmp, out / "sweep-plan.json")

