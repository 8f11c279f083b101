"""One run of a sweep: the Dask task (:func:`run_task`) and the process it starts (:func:`main`).

Each run is the base command's own command line (``openmmdem mipro ... --out RUN_DIR``) in a
child process of the Dask worker, not a call inside the worker, because:

- a crash of the engine or a memory kill takes down the child, not the worker: the task sees
  the exit status and Dask retries it (resuming from the run's last checkpoint);
- a worker that dies takes its child with it (on Linux the child asks for SIGTERM when its
  parent dies), so no orphan goes on writing into the run directory that the retry resumes;
- the child holds an exclusive lock on ``RUN_DIR/sweep.lock`` (``flock``, released by the
  kernel when the process ends, however it ends) for as long as it writes, so two attempts
  never write one run directory at the same time;
- an interrupt reaches the run as it does on a terminal (SIGINT): the run flushes its files,
  writes the "interrupted" status and exits, and the next sweep resumes it;
- the run gets exactly the threads it is given and a clean process (no state left over from
  the previous run on that worker).

The cost is one interpreter start per run (about a second), small beside a run.

The run directory gains three files beside the run's own: ``sweep-run.json`` (the command
line and the sweep's values), ``sweep-attempts.jsonl`` (one line per start and end of an
attempt: pid, host, time, exit status) and ``run.log`` (the run's output).
"""
import ctypes
import datetime
import errno
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from .sweep_metrics import read_metrics

__all__ = ["run_task", "run_state", "interrupt_runs", "RunLock", "LockBusy", "RunProcessDied",
           "main", "LOCK", "RUN_RECORD", "ATTEMPTS", "LOG", "TEST_KILL_ENV"]

LOCK, RUN_RECORD, ATTEMPTS, LOG = "sweep.lock", "sweep-run.json", "sweep-attempts.jsonl", "run.log"
EXIT_LOCKED = 75            # EX_TEMPFAIL: another process holds the run directory
# Test-only: "RUN_NAME:FRAME" makes the first attempt of that run kill its Dask worker (and
# itself) with SIGKILL right after saving main-run frame FRAME, to test recovery from a dead worker.
TEST_KILL_ENV = "OPENMMDEM_SWEEP_TEST_KILL_WORKER"
FINISHED = ("complete", "unstable", "failed")    # summary.json statuses of a run that ended

_children = {}              # pid -> run directory, for interrupt_runs (one dict per worker process)
_interrupted = set()        # the pids interrupt_runs has sent SIGINT (once each)


class RunProcessDied(RuntimeError):
    """The run's process was killed (a signal, not an exit): Dask retries the task."""


class LockBusy(RuntimeError):
    """Another process holds the run directory's lock."""


# ------------------------------------------------------------------------------ lock

class RunLock:
    """An exclusive ``flock`` on ``RUN_DIR/sweep.lock``.

    The file keeps the holder's pid and host (for messages); the lock itself is the kernel's.

    Parameters
    ----------
    run_dir : str or Path
        The run directory.
    timeout : float, optional
        Seconds to wait for the lock (then :class:`LockBusy`).
    """

    def __init__(self, run_dir, timeout=30.0):
        self.path = Path(run_dir) / LOCK
        self.timeout = float(timeout)
        self._fd = None

    def __enter__(self):
        import fcntl

        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        deadline = time.monotonic() + self.timeout
        while True:
            try:
                fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError as exc:
                if exc.errno not in (errno.EAGAIN, errno.EACCES):
                    raise
                if time.monotonic() >= deadline:
                    holder = self.path.read_text().strip() or "another process"
                    os.close(self._fd)
                    raise LockBusy(f"{self.path.parent} is being written by {holder}") from None
                time.sleep(0.2)
        os.ftruncate(self._fd, 0)
        os.write(self._fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode())
        return self

    def __exit__(self, *exc):
        os.ftruncate(self._fd, 0)
        os.close(self._fd)          # closing releases the lock


# ------------------------------------------------------------------------------ state

def _read_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def run_state(run_dir, argv):
    """What a run directory holds for a command line.

    Parameters
    ----------
    run_dir : str or Path
        The run directory.
    argv : list of str
        The command line the run is made with.

    Returns
    -------
    str
        "new", "complete", "unstable", "failed" (a run that ended), "partial" (started: resumable or
        to start over) or "mismatch" (made with another command line).
    """
    run_dir = Path(run_dir)
    record = _read_json(run_dir / RUN_RECORD)
    if record is None:
        return "new" if not (run_dir / "summary.json").exists() else "mismatch"
    if record.get("argv") != list(argv):
        return "mismatch"
    status = (_read_json(run_dir / "summary.json") or {}).get("status")
    if status in FINISHED:
        return status
    return "partial"


def _attempt(run_dir, **event):
    event.update(pid=os.getpid(), host=socket.gethostname(),
                 time=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="milliseconds"))
    with open(Path(run_dir) / ATTEMPTS, "a") as f:
        f.write(json.dumps(event) + "\n")
        f.flush()
        os.fsync(f.fileno())


# ------------------------------------------------------------------------------ the Dask task

def _worker_threads():
    """The CPU threads one run gets here: the cores of this process shared by every Dask worker
    thread on this host (each runs one run at a time), so that runs x threads fit the cores."""
    from ..units import usable_cores

    try:
        from distributed import get_worker

        worker = get_worker()
        host = worker.address.rsplit(":", 1)[0]
        infos = worker.client.scheduler_info(n_workers=-1)["workers"].values()
        n = sum(w["nthreads"] for w in infos if w["host"] == host.split("://")[-1]) or worker.state.nthreads
    except Exception:  # not on a worker, or an older distributed: one run per core
        n = 1
    return max(1, usable_cores() // max(1, int(n)))


def _row(job, status, error=None, attempts=None):
    values, notes = read_metrics(job["run_dir"], job["metrics"])
    summary = _read_json(Path(job["run_dir"]) / "summary.json") or {}
    return {"run": job["name"], "status": status, "error": error, "values": values, "notes": notes,
            "resumed_from_frame": summary.get("resumed_from_frame"),
            "threads": (summary.get("run") or {}).get("threads"), "attempts": attempts,
            "host": socket.gethostname()}


def _last_error(text):
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    for ln in reversed(lines):
        if "error" in ln.lower() or "unstable" in ln.lower():
            return ln
    return lines[-1] if lines else None


def _count_attempts(run_dir):
    try:
        return sum(1 for ln in open(Path(run_dir) / ATTEMPTS) if '"start"' in ln)
    except OSError:
        return 0


def run_task(job):
    """Run (or resume, or skip) one run of a sweep.

    A run that fails (bad parameters, unstable) is a row with its status and error; a run whose
    process is killed raises :class:`RunProcessDied`, so that Dask retries it.

    Parameters
    ----------
    job : dict
        name, run_dir, base, argv (the base command's options), threads (None: this worker's share
        of its cores), cpu (the run is on the CPU platform), metrics (Metric list), lock_timeout
        (s), retry_failed, analysis (the run's analysis is expected).

    Returns
    -------
    dict
        The run's row (status, metrics in their units, error, attempts).
    """
    run_dir = Path(job["run_dir"])
    run_dir.mkdir(parents=True, exist_ok=True)
    state = run_state(run_dir, job["argv"])
    if state == "mismatch":
        return _row(job, "failed", f"{run_dir} holds a run made with other options")
    if state == "complete" or (state in ("unstable", "failed") and not job["retry_failed"]):
        if state == "complete" and job["analysis"] and not (run_dir / "analysis.json").exists():
            _analyse(run_dir)
        summary = _read_json(run_dir / "summary.json") or {}
        return _row(job, state, summary.get("error"), _count_attempts(run_dir))
    argv = [job["base"], *job["argv"], "--out", str(run_dir), "--quiet"]
    if job["cpu"] and "--threads" not in argv:
        argv += ["--threads", str(job["threads"] or _worker_threads())]
    if state == "partial" and (run_dir / "checkpoint.json").exists():
        argv.append("--resume")
    elif (run_dir / "frames.h5").exists() or (run_dir / "summary.json").exists():
        argv.append("--overwrite")
    record = {"name": job["name"], "values": job["values"], "argv": job["argv"], "base": job["base"]}
    tmp = run_dir / (RUN_RECORD + ".tmp")
    tmp.write_text(json.dumps(record, indent=1))
    os.replace(tmp, run_dir / RUN_RECORD)
    rc, output = _launch(run_dir, argv, job["lock_timeout"])
    attempts = _count_attempts(run_dir)
    if rc == 0:
        return _row(job, "complete", None, attempts)
    if rc == 2:
        return _row(job, "bad parameters", _last_error(output), attempts)
    if rc == 3:
        summary = _read_json(run_dir / "summary.json") or {}
        return _row(job, "unstable", summary.get("error") or _last_error(output), attempts)
    if rc in (130, 143, -signal.SIGINT):
        return _row(job, "interrupted", "interrupted: the next sweep resumes it", attempts)
    if rc == EXIT_LOCKED:
        raise LockBusy(_last_error(output) or f"{run_dir} is locked")
    if rc < 0:
        raise RunProcessDied(f"run {job['name']}: its process was killed by signal {-rc}; "
                             "it resumes from its last checkpoint")
    summary = _read_json(run_dir / "summary.json") or {}
    return _row(job, "failed", summary.get("error") or _last_error(output) or f"exit status {rc}", attempts)


def _launch(run_dir, argv, lock_timeout):
    """Run ``argv`` in a child process (see the module's docstring); returns (exit status, its
    output of this attempt)."""
    cmd = [sys.executable, "-m", "openmmdem.study.sweep_run", str(run_dir), str(os.getpid()),
           str(lock_timeout), "--", *argv]
    log_path = run_dir / LOG
    with open(log_path, "ab") as log:
        start = log.tell()
        log.write(f"$ openmmdem {' '.join(argv)}\n".encode())
        log.flush()
        # its own session: a terminal's Ctrl-C reaches the sweep, which interrupts each run once
        # (interrupt_runs); a second SIGINT during the run's final flush could cut it short
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True)
        _children[proc.pid] = str(run_dir)
        try:
            rc = proc.wait()
        finally:
            _children.pop(proc.pid, None)
    with open(log_path, "rb") as f:
        f.seek(start)
        output = f.read().decode(errors="replace")
    return rc, output


def _analyse(run_dir):
    """The analysis of a complete run whose analysis did not finish (its worker died in it)."""
    with open(Path(run_dir) / LOG, "ab") as log:
        subprocess.run([sys.executable, "-m", "openmmdem", "analyze", str(run_dir)], stdout=log,
                       stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, check=False)


def interrupt_runs():
    """Send SIGINT to the runs this worker process has started.

    ``client.run`` calls it on every worker when a sweep is interrupted.

    Returns
    -------
    list
        The run directories signalled.
    """
    sent = []
    for pid, run_dir in list(_children.items()):
        if pid in _interrupted:
            continue
        try:
            os.kill(pid, signal.SIGINT)
            _interrupted.add(pid)
            sent.append(run_dir)
        except ProcessLookupError:
            pass
    return sent


# ------------------------------------------------------------------------------ the child process

def _die_with_parent(parent):
    """Ask the kernel for SIGTERM when the worker dies (Linux), and stop if it already has."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGTERM)           # PR_SET_PDEATHSIG
        except (OSError, AttributeError):         # pragma: no cover - no prctl
            pass
    if os.getppid() != parent:
        sys.exit(f"the worker (pid {parent}) is gone; not starting")


def _clear_checkpoints(run_dir):
    """A run that starts over must not leave the old run's checkpoint for a later resume."""
    for path in Path(run_dir).glob("checkpoint*"):
        path.unlink()


def _install_test_kill(run_dir, argv, parent):
    spec = os.environ.get(TEST_KILL_ENV)
    if not spec or "--resume" in argv:
        return
    name, frame = spec.rsplit(":", 1)
    if Path(run_dir).name != name:
        return
    from . import procedure

    original = procedure.run_mipro

    def run_mipro(*args, on_frame=None, **kw):
        def hook(index, sim):
            if on_frame is not None:
                on_frame(index, sim)
            if index == int(frame):
                _attempt(run_dir, event="test kill", frame=index)
                # The parent's death sends this process SIGTERM (see _die_with_parent), which would
                # flush and end the run cleanly before the SIGKILL below: ignore it (process-wide;
                # a thread's mask would not do, the engine's threads would still take it) so the
                # run dies as a killed worker's run does.
                signal.signal(signal.SIGTERM, signal.SIG_IGN)
                os.kill(parent, signal.SIGKILL)
                os.kill(os.getpid(), signal.SIGKILL)
        return original(*args, on_frame=hook, **kw)

    procedure.run_mipro = run_mipro


def main(argv=None):
    """``python -m openmmdem.study.sweep_run RUN_DIR PARENT_PID LOCK_TIMEOUT -- COMMAND ...``.

    Takes the run directory's lock, then runs ``openmmdem COMMAND ...`` in this process.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The command's exit status, or 75 (EX_TEMPFAIL) when another process holds the lock.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    run_dir, parent, lock_timeout, sep, command = argv[0], int(argv[1]), float(argv[2]), argv[3], argv[4:]
    assert sep == "--"
    # Dask workers ignore SIGINT and a child inherits that: restore it, so that an interrupt
    # reaches the run as on a terminal (it flushes, writes "interrupted" and exits 130).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    _die_with_parent(parent)
    try:
        with RunLock(run_dir, lock_timeout):
            _attempt(run_dir, event="start", argv=command)
            if "--overwrite" in command:
                _clear_checkpoints(run_dir)
            _install_test_kill(run_dir, command, parent)
            from ..cli import main as cli_main

            rc = 130
            try:
                rc = cli_main(command)
            finally:
                _attempt(run_dir, event="end", status=rc)
    except LockBusy as exc:
        print(f"openmmdem sweep: error: {exc}", file=sys.stderr)
        return EXIT_LOCKED
    return rc


if __name__ == "__main__":
    sys.exit(main())
