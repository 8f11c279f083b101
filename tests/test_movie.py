"""openmmdem movie: an animation of a run, frame count checked with Pillow."""
import os
import sys

import pytest
from PIL import Image

sys.path.insert(0, os.path.dirname(__file__))
import synthetic_run as syn  # noqa: E402

from openmmdem.cli import main  # noqa: E402


def test_movie_has_one_frame_per_drawn_save_point(tmp_path, capsys):
    syn.write_run(tmp_path / "run", "solid_body", n_particles=300, n_frames=11)
    out = tmp_path / "m.gif"
    assert main(["movie", str(tmp_path / "run"), "--every", "3", "--out", str(out), "--quiet"]) == 0
    assert "4 frames" in capsys.readouterr().out          # save points 0, 3, 6, 9
    with Image.open(out) as im:
        assert im.n_frames == 4
        assert im.size[0] > 400
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.gif", "run"]   # no partial file left


@pytest.mark.parametrize("args, message", [([], "frames.h5 not found"),
                                           (["--every", "0"], "--every must be a positive"),
                                           (["--out", "x.avi"], "unknown movie format")])
def test_movie_bad_input_is_one_line_and_status_2(tmp_path, capsys, args, message):
    run = tmp_path / "run"
    if args:
        syn.write_run(run, "solid_body", n_particles=50, n_frames=3)
    else:
        run.mkdir()
    assert main(["movie", str(run)] + args + ["--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not list(run.glob("*.gif")) and not list(run.glob(".*partial*"))


def _ffmpeg_frames(path):
    """Frames in a video, counted by decoding it with the ffmpeg matplotlib writes through."""
    import re
    import subprocess

    from matplotlib import rcParams
    proc = subprocess.run([rcParams["animation.ffmpeg_path"], "-nostdin", "-i", str(path), "-map", "0:v:0",
                           "-f", "null", "-"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return int(re.findall(r"frame=\s*(\d+)", proc.stderr)[-1])


@pytest.mark.skipif(not __import__("matplotlib.animation").animation.writers.is_available("ffmpeg"),
                    reason="ffmpeg is not installed: matplotlib writes MP4 through it (the GIF test "
                           "covers the drawing and the frame count)")
def test_mp4_movie_has_one_frame_per_drawn_save_point(tmp_path, capsys):
    syn.write_run(tmp_path / "run", "solid_body", n_particles=300, n_frames=11)
    out = tmp_path / "m.mp4"
    assert main(["movie", str(tmp_path / "run"), "--every", "2", "--out", str(out), "--quiet"]) == 0
    assert "6 frames" in capsys.readouterr().out          # save points 0, 2, 4, 6, 8, 10
    assert _ffmpeg_frames(out) == 6
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.mp4", "run"]


def test_mp4_without_ffmpeg_is_one_line_and_status_2(tmp_path, capsys, monkeypatch):
    from matplotlib import animation
    monkeypatch.setattr(animation.writers, "is_available", lambda name: name != "ffmpeg")
    run = tmp_path / "run"
    syn.write_run(run, "solid_body", n_particles=50, n_frames=3)
    assert main(["movie", str(run), "--out", str(tmp_path / "m.mp4"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs ffmpeg" in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    from openmmdem.analysis.movie import default_movie_path
    assert default_movie_path(run).name == "movie.gif"     # the default falls back to GIF
