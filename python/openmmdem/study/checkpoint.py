"""Periodic checkpoints of the main run, and resuming from the last one.

A checkpoint is two files in the run directory: ``checkpoint-<frames>.chk`` (the Context's own
checkpoint: positions, velocities, spins, contact history, mesh angles and speeds, through
:meth:`Simulation.save_checkpoint`) and ``checkpoint.json`` (which ``.chk`` is current, how many
frames the output files held then, the run's parameters and the running statistics).  The
``.chk`` is written first and ``checkpoint.json`` replaced after it, both atomically, so a kill at
any moment leaves a consistent pair; the previous ``.chk`` is removed last.

Bit-for-bit resume.  A resumed run must continue exactly as the uninterrupted one would have.
The Reference integrator keeps its cached forces through a load when the state is unchanged, so
this holds as it is; as a guard for platforms whose integrator would recompute them after a load
(which changes the next step by round-off and, with the damping predictor, by ~1e-5 m/s), the
running simulation also loads every checkpoint right after writing it, so the continuing and the
resumed run always take the same path.  The cost is one load per checkpoint.
"""
import json
import os
from pathlib import Path

from ..motion import ROTATION_CONVENTION
from ..simulation import CheckpointError
from .output import write_json

__all__ = ["Checkpointer", "CHECKPOINT_STATE", "load_state", "ResumeError"]

CHECKPOINT_STATE = "checkpoint.json"


class ResumeError(ValueError):
    """A run directory cannot be resumed (no checkpoint, or other parameters)."""


def _read(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (FileNotFoundError, ValueError):
        return None


# The keys a resume reads, and their JSON types: a hand-edited or truncated checkpoint.json is a
# ResumeError naming what is wrong, not a KeyError deep inside the resume.
_STATE_KEYS = {"file": str, "frames_written": int, "parameters": dict, "run": dict, "phases": dict,
               "stats": dict, "main_start_step": int}


def load_state(run_dir):
    """Read the ``checkpoint.json`` of a run directory.

    Parameters
    ----------
    run_dir : str or Path
        The run directory.

    Returns
    -------
    dict or None
        The checkpoint's record (the ``.chk`` file's name, the frames written then, the run's
        parameters and running statistics), or None when the directory holds no checkpoint.

    Raises
    ------
    ResumeError
        When ``checkpoint.json`` is unreadable (truncated, not JSON, edited so that a key a resume
        needs is missing or of the wrong type) or names a ``.chk`` file that is missing.
    """
    path = Path(run_dir) / CHECKPOINT_STATE
    if not path.is_file():
        return None
    try:
        with open(path) as f:
            state = json.load(f)
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ResumeError(f"{path} is unreadable ({exc}); start the run again, or restore the file") from None
    if not isinstance(state, dict):
        raise ResumeError(f"{path} is not a checkpoint record (a JSON object); start the run again")
    for key, kind in _STATE_KEYS.items():
        if not isinstance(state.get(key), kind) or (kind is int and isinstance(state[key], bool)):
            raise ResumeError(f"{path} has no valid {key!r} (a JSON {kind.__name__} is expected); "
                              "the file is damaged: start the run again")
    if Path(state["file"]).name != state["file"] or not (Path(run_dir) / state["file"]).is_file():
        raise ResumeError(f"{path} names {state['file']}, which is missing")
    return state


class Checkpointer:
    """Writes checkpoints every ``every_frames`` saved frames of the main run.

    Parameters
    ----------
    run_dir : str or Path
        The run directory the checkpoint files go into.
    every_frames : int
        Saved frames between checkpoints (at least 1).
    """

    def __init__(self, run_dir, every_frames):
        self.run_dir = Path(run_dir)
        self.every_frames = max(1, int(every_frames))
        self.last = None

    def due(self, frames_written):
        """Whether a checkpoint is due after some frames.

        Parameters
        ----------
        frames_written : int
            Frames written so far.

        Returns
        -------
        bool
            True every ``every_frames`` frames.
        """
        return frames_written % self.every_frames == 0

    def save(self, sim, frames_written, extra):
        """Write a checkpoint for the state after some frames, then load it back (see the module's note).

        Parameters
        ----------
        sim : Simulation
            The running simulation.
        frames_written : int
            Frames written so far.
        extra : dict
            JSON-able values stored with it (parameters, run options, running statistics).
        """
        name = f"checkpoint-{int(frames_written):07d}.chk"
        sim.save_checkpoint(str(self.run_dir / name))
        sim.load_checkpoint(str(self.run_dir / name))
        previous = _read(self.run_dir / CHECKPOINT_STATE)
        write_json(self.run_dir / CHECKPOINT_STATE,
                   dict(extra, file=name, frames_written=int(frames_written), step=sim.step_count,
                        rotation_convention=ROTATION_CONVENTION))
        if previous is not None and previous["file"] != name:
            try:
                os.remove(self.run_dir / previous["file"])
            except FileNotFoundError:
                pass
        self.last = frames_written

    @staticmethod
    def restore(sim, run_dir, state):
        """Load the checkpoint a state names into a simulation.

        Parameters
        ----------
        sim : Simulation
            The simulation of the same scene.
        run_dir : str or Path
            The run directory.
        state : dict
            Its :func:`load_state`.

        Raises
        ------
        ResumeError
            For a checkpoint of an older rotation convention, of another scene, or a damaged file.
        """
        if state.get("rotation_convention") != ROTATION_CONVENTION:
            raise ResumeError(f"{Path(run_dir) / CHECKPOINT_STATE} was written before rotations followed the "
                              f"{ROTATION_CONVENTION} (or with another convention): its impeller angles would "
                              "turn the other way; start the run again instead of resuming it")
        path = Path(run_dir) / state["file"]
        try:
            sim.load_checkpoint(str(path))
        except CheckpointError as exc:
            raise ResumeError(str(exc)) from None
        except Exception as exc:   # OpenMM's own reader on a truncated or damaged file
            raise ResumeError(f"{path} cannot be loaded ({str(exc).strip() or type(exc).__name__}): the "
                              "checkpoint is damaged; start the run again") from None
