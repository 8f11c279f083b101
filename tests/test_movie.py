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
