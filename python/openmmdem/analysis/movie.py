"""``openmmdem movie RUN_DIR``: an animation of a run, side and top views coloured by speed.

Each frame is a save point drawn as in the paper's Fig. 8 snapshots (:func:`.figures.draw_snapshot`),
with the impeller at its recorded angle.  matplotlib's own writers make the file: GIF through Pillow
(always there, it comes with matplotlib), MP4 through ffmpeg where ffmpeg is installed.  The file is
written under a temporary name and renamed at the end, so an error or Ctrl-C never leaves half a
movie behind.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from .io import AnalysisError, load_run

__all__ = ["make_movie", "main"]

_MAX_SPEED_SAMPLES = 20   # save points read to fix the colour scale before drawing


def _writer(path, fps):
    from matplotlib import animation

    suffix = path.suffix.lower()
    if suffix == ".gif":
        return animation.PillowWriter(fps=fps)
    if suffix == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise AnalysisError(f"writing {path.name} needs ffmpeg, which is not installed; "
                                "write a GIF instead (--out movie.gif)")
        return animation.FFMpegWriter(fps=fps, bitrate=-1)
    raise AnalysisError(f"unknown movie format {path.suffix!r}: use .gif or .mp4")


def default_movie_path(run_dir):
    """The movie file a run directory gets when ``--out`` is not given.

    Parameters
    ----------
    run_dir : str or Path
        The run directory.

    Returns
    -------
    Path
        ``RUN_DIR/movie.mp4`` where ffmpeg is installed, else ``RUN_DIR/movie.gif``.
    """
    from matplotlib import animation

    return Path(run_dir) / ("movie.mp4" if animation.writers.is_available("ffmpeg") else "movie.gif")


def make_movie(run_dir, out=None, every=1, fps=20, progress=None):
    """Write an animation of a run directory.

    Parameters
    ----------
    run_dir : str or Path
        A run directory holding ``frames.h5``.
    out : str or Path, optional
        The movie file, ``.gif`` or ``.mp4``; default :func:`default_movie_path`.
    every : int
        Draw every ``every``-th save point (1: all of them).
    fps : float
        Frames per second of the movie.
    progress : bool, optional
        Show a progress bar (tqdm); default: only on a terminal.

    Returns
    -------
    tuple of (Path, int)
        The file written and the number of frames in it.

    Raises
    ------
    AnalysisError
        For a directory without frames, a bad ``every`` or an unknown format.
    """
    from matplotlib import animation
    from matplotlib.figure import Figure
    from tqdm import tqdm

    from .figures import draw_snapshot
    from .report import run_geometry

    every = int(every)
    if every < 1:
        raise AnalysisError(f"--every must be a positive whole number, got {every}")
    run = load_run(run_dir, source="h5")
    if run.n_frames == 0:
        raise AnalysisError(f"{run.h5_path} holds no save points")
    out = Path(out) if out is not None else default_movie_path(run.path)
    writer = _writer(out, fps)
    picks = np.arange(0, run.n_frames, every)
    imp, imp_col = run.impeller, run.impeller_index
    geo = run_geometry(run)   # the bowl's radius and height, measured on its mesh
    bowl_r, bowl_h = geo.radius, geo.height
    sample = picks[np.linspace(0, len(picks) - 1, min(len(picks), _MAX_SPEED_SAMPLES)).round().astype(int)]
    vmax = max(float(np.linalg.norm(run.read_frames(int(i), int(i) + 1).velocities[0], axis=1).max())
               for i in sample) or 1.0

    fig = Figure(figsize=(8.0, 4.4))
    fig.subplots_adjust(left=0.08, right=0.86, bottom=0.12, top=0.88, wspace=0.35)
    side, top = fig.subplots(1, 2)
    cax = fig.add_axes([0.89, 0.15, 0.015, 0.7])

    def draw(k):
        i = int(picks[k])
        fr = run.read_frames(i, i + 1)
        side.clear()
        top.clear()
        angle = float(fr.mesh_angles[0, imp_col]) if imp is not None else 0.0
        sc = draw_snapshot(side, top, fr.positions[0], fr.velocities[0], imp, angle, vmax, bowl_r, bowl_h)
        if k == 0:
            fig.colorbar(sc, cax=cax, label="speed (m/s)")
        fig.suptitle(f"t = {fr.time[0]:.3f} s", fontsize=10)
        return ()

    anim = animation.FuncAnimation(fig, draw, frames=len(picks), blit=False, repeat=False)
    show = sys.stderr.isatty() if progress is None else bool(progress)
    tmp = out.with_name(f".{out.stem}.partial{out.suffix}")
    with tqdm(total=len(picks), unit="frame", desc=out.name, disable=not show) as bar:
        try:
            anim.save(str(tmp), writer=writer, progress_callback=lambda i, n: bar.update(1))
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    os.replace(tmp, out)
    return out, len(picks)


def main(argv=None):
    """``openmmdem movie RUN_DIR [--every K] [--out FILE] [--fps F]``.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``movie`` (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: 0 done, 2 bad input (one line on stderr).
    """
    from ..cli import _Parser   # one-line errors, exit status 2

    ap = _Parser(prog="openmmdem movie",
                 description="Animate a run: side and top views of the particles coloured by speed, "
                 "with the impeller, one frame per save point (as the paper's Fig. 8 snapshots). GIF "
                 "always; MP4 where ffmpeg is installed.")
    ap.add_argument("run_dir")
    ap.add_argument("--every", type=int, default=1, metavar="K", help="draw every K-th save point (default 1)")
    ap.add_argument("--out", default=None, metavar="FILE",
                    help="movie file, .gif or .mp4 (default RUN_DIR/movie.mp4 with ffmpeg, else movie.gif)")
    ap.add_argument("--fps", type=float, default=20.0, metavar="F", help="frames per second (default 20)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    a = ap.parse_args(argv)
    if not a.fps > 0:
        print(f"openmmdem movie: error: --fps must be positive, got {a.fps}", file=sys.stderr)
        return 2
    try:
        path, n = make_movie(a.run_dir, a.out, a.every, a.fps, progress=False if a.quiet else None)
    except AnalysisError as exc:
        print(f"openmmdem movie: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\nopenmmdem movie: interrupted; no movie written", file=sys.stderr)
        return 130
    print(f"wrote {path} ({n} frames)")
    return 0
