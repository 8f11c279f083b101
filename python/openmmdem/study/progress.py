"""A progress bar for long runs: simulated time done and to go, speed, ETA.

It writes to stderr through tqdm, and only when stderr is a terminal (``enabled=None``), so
logs and CI output stay clean.
"""
import sys
import time

__all__ = ["Progress"]

_FORMAT = ("{desc}: {percentage:3.0f}%|{bar}| {n:.4g}/{total:.4g} s simulated "
           "[{elapsed}<{remaining}{postfix}]")


class Progress:
    """Progress of one phase in simulated seconds (a tqdm bar).

    Use as a context manager, and call :meth:`update` with the simulated time done so far (s) and
    the steps done so far.

    Parameters
    ----------
    total : float
        Simulated seconds of the phase.
    desc : str
        The bar's label.
    n_particles : int
        For the particle-steps rate.
    enabled : bool or None, optional
        Show the bar (None: only on a terminal).
    """

    def __init__(self, total, desc, n_particles, enabled=None):
        self.total = float(total)
        self.n_particles = int(n_particles)
        self.enabled = sys.stderr.isatty() if enabled is None else bool(enabled)
        self._t0 = time.perf_counter()
        self._bar = None
        if self.enabled:
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, desc=desc, bar_format=_FORMAT, file=sys.stderr,
                             leave=True, dynamic_ncols=True, mininterval=0.5)

    def update(self, done, steps):
        """Show the progress so far.

        Parameters
        ----------
        done : float
            Simulated seconds of this phase so far.
        steps : int
            Steps so far (for the particle-steps rate).
        """
        if self._bar is None:
            return
        wall = max(time.perf_counter() - self._t0, 1e-9)
        self._bar.n = min(float(done), self.total)
        self._bar.set_postfix_str(f"{self.n_particles * steps / wall:.3g} particle-steps/s, "
                                  f"{done / wall:.3g} s/s", refresh=False)
        self._bar.refresh()

    def close(self):
        """Close the bar (nothing when it is not shown)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
