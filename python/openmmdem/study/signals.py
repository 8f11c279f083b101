"""SIGTERM handled like Ctrl-C, so that a batch scheduler's end-of-job signal leaves a resumable run.

A batch scheduler (Slurm, PBS, SGE) sends SIGTERM when a job's time is up, and SIGKILL some seconds
later.  Python's default for SIGTERM is to die at once, without the ``finally`` blocks that flush the
output files and write ``summary.json``.  After :func:`sigterm_as_interrupt` a SIGTERM raises
:class:`Terminated`, a KeyboardInterrupt, at the next Python instruction (after the current
``step()`` chunk): the run is wound down exactly as after Ctrl-C, and the command exits with 143
(128 + 15, the shell's status for SIGTERM) instead of 130.
"""
import contextlib
import signal
import threading

__all__ = ["Terminated", "sigterm_as_interrupt", "terminate_as_interrupt", "EXIT_INTERRUPTED", "EXIT_TERMINATED"]

EXIT_INTERRUPTED = 130   # 128 + SIGINT
EXIT_TERMINATED = 143    # 128 + SIGTERM


class Terminated(KeyboardInterrupt):
    """The process received SIGTERM (handled as an interrupt: files flushed, run resumable)."""


def _raise(signum, frame):
    # a second SIGTERM while the files are being flushed would cut that short: ignore it
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise Terminated(f"received signal {signal.Signals(signum).name}")


def sigterm_as_interrupt():
    """From now on SIGTERM raises :class:`Terminated`.

    Only the main thread can own signal handlers, and a handler a caller installed is left alone; in
    both cases nothing is changed (and the function returned does nothing).

    Returns
    -------
    callable
        The function that undoes this.
    """
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        return lambda: None
    signal.signal(signal.SIGTERM, _raise)
    return lambda: signal.signal(signal.SIGTERM, signal.SIG_DFL)


@contextlib.contextmanager
def terminate_as_interrupt():
    """Within the block, SIGTERM raises :class:`Terminated` (see :func:`sigterm_as_interrupt`).

    Yields
    ------
    None
    """
    undo = sigterm_as_interrupt()
    try:
        yield
    finally:
        undo()
