"""The disk a run needs, said before it starts, and a refusal when the disk cannot hold it.

The estimate is an upper bound: frames.h5 is counted uncompressed (its gzip usually saves a
quarter to a third of float64 particle data, less of float32), plus the DCD (float32 positions,
its exact layout), plus an allowance for the two checkpoint files that exist for a moment while
one replaces the other.  ``--save-fields`` (positions are always kept: the DCD, the ParaView
output and the movie need them) and ``--float32`` cut frames.h5.
"""
import shutil
from pathlib import Path

__all__ = ["SAVE_FIELDS", "DiskSpaceError", "parse_save_fields", "estimate_disk", "check_disk",
           "format_bytes"]

SAVE_FIELDS = ("positions", "velocities", "angular_velocities", "forces")
_DCD_HEADER = 276                 # bytes, OpenMM's DCD header without a unit cell
_CHECKPOINT_PER_PARTICLE = 1024   # bytes: an allowance for state + contact history per particle


class DiskSpaceError(OSError):
    """The run directory's disk has less free space than the run needs."""


def parse_save_fields(text):
    """Read a ``--save-fields`` list.

    Parameters
    ----------
    text : str
        Comma-separated names, e.g. ``"velocities,forces"``.

    Returns
    -------
    tuple of str
        The fields in the file's order, positions always first: ("positions", "velocities", "forces").

    Raises
    ------
    ValueError
        For an unknown name.
    """
    names = [t.strip() for t in str(text).split(",") if t.strip()]
    bad = [n for n in names if n not in SAVE_FIELDS]
    if bad:
        raise ValueError(f"unknown --save-fields {', '.join(bad)}; choose from {', '.join(SAVE_FIELDS)}")
    return tuple(f for f in SAVE_FIELDS if f == "positions" or f in names)


def estimate_disk(n_particles, n_frames, n_meshes=2, fields=SAVE_FIELDS, float32=False, moving_vertices=0):
    """The bytes a main run writes (each an upper bound, see the module's note).

    Parameters
    ----------
    n_particles : int
        Particles.
    n_frames : int
        Save points.
    n_meshes : int, optional
        Meshes (their angles and loads are saved).
    fields : sequence of str, optional
        The per-particle datasets saved (:func:`parse_save_fields`).
    float32 : bool, optional
        Per-particle data in single precision.
    moving_vertices : int, optional
        Vertices of the moving meshes, whose nodes frames.h5 stores at every save (float64).

    Returns
    -------
    dict
        Bytes of frames_h5, dcd, checkpoints and total, with the settings.
    """
    n, f = int(n_particles), int(n_frames)
    per_value = 4 if float32 else 8
    per_frame = n * 3 * per_value * len(fields)
    # time, step, mesh angles; the meshes' mean forces and torques and the impeller power
    per_frame += 8 + 8 + 8 * n_meshes + 2 * 8 * 3 * n_meshes + 8
    per_frame += 8 * 3 * int(moving_vertices)
    static = n * (8 + 8 + 4) + 200_000   # radii, masses, materials; the meshes and metadata
    h5 = f * per_frame + static
    dcd = _DCD_HEADER + f * 3 * (4 + 4 * n + 4)
    chk = 2 * n * _CHECKPOINT_PER_PARTICLE
    return {"frames_h5": h5, "dcd": dcd, "checkpoints": chk, "total": h5 + dcd + chk,
            "fields": list(fields), "float32": bool(float32), "n_frames": f,
            "note": "upper bound: frames.h5 uncompressed (gzip saves some), DCD exact, "
                    "checkpoints an allowance"}


def _existing(path):
    p = Path(path).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def free_bytes(path):
    """Free bytes on the disk that holds ``path``.

    Parameters
    ----------
    path : str or Path
        A path (it need not exist: its nearest existing parent is asked).

    Returns
    -------
    int
        Free bytes.
    """
    return shutil.disk_usage(_existing(path)).free


def check_disk(path, need):
    """Check that a path's disk can hold a run.

    Parameters
    ----------
    path : str or Path
        The run directory (or where it will be made).
    need : int
        Bytes the run needs.

    Returns
    -------
    int
        The free bytes.

    Raises
    ------
    DiskSpaceError
        When the disk has fewer than ``need`` bytes free (one line).
    """
    free = free_bytes(path)
    if free < need:
        raise DiskSpaceError(f"the run needs up to {format_bytes(need)} but {_existing(path)} has "
                             f"{format_bytes(free)} free: free some space, choose another --out, or "
                             "cut frames.h5 with --save-fields positions and --float32")
    return free


def format_bytes(n):
    """Format a byte count as ``1.2 GB`` (powers of 1000).

    Parameters
    ----------
    n : int or float
        Bytes.

    Returns
    -------
    str
        The text.
    """
    n = float(n)
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if abs(n) < 1000 or unit == "TB":
            return f"{n:.3g} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1000.0
