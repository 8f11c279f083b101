"""The disk a run needs: said by --dry-run and before a run, a run the disk cannot hold refused,
and --save-fields / --float32 cutting frames.h5 (tiny runs, Reference platform)."""
import shutil
import warnings
from collections import namedtuple

import h5py
import pytest

from openmmdem import cli
from openmmdem.analysis import load_run
from openmmdem.study import RunOptions, SettleWarning, preset, run_mipro
from openmmdem.study.disk import SAVE_FIELDS, estimate_disk, parse_save_fields
from openmmdem.study.procedure import disk_needed


def tiny(**kw):
    base = dict(n_particles=40, settle_max=0.01, settle_check=0.002, jog_angle_deg=3.0,
                duration=0.005, save_every=1e-3)
    base.update(kw)
    return preset("quick", **base)


def _run(out, **opts):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SettleWarning)
        return run_mipro(tiny(), out, RunOptions(progress=False, **opts), log=None)


@pytest.mark.parametrize("fields,float32", [(SAVE_FIELDS, False), (("positions",), True),
                                            (("positions", "velocities"), False)])
def test_estimate_bounds_the_files_and_counts_the_particle_data_exactly(tmp_path, fields, float32):
    out = tmp_path / "run"
    _run(out, save_fields=fields, float32=float32)
    need = disk_needed(tiny(), RunOptions(save_fields=fields, float32=float32))
    with h5py.File(out / "frames.h5", "r") as f:
        held = [k for k in SAVE_FIELDS if k in f]
        assert held == list(fields) and f.attrs["saved_fields"] == ",".join(fields)
        raw = sum(f[k].size * f[k].dtype.itemsize for k in held)
        assert all(f[k].dtype.itemsize == (4 if float32 else 8) for k in held)
        n_frames = len(f["time"])
    assert n_frames == need["n_frames"] == 6
    assert raw == n_frames * 40 * 3 * (4 if float32 else 8) * len(fields)
    assert (out / "trajectory.dcd").stat().st_size == need["dcd"]
    assert (out / "frames.h5").stat().st_size <= need["frames_h5"]


def test_positions_only_still_analyses_with_finite_differences(tmp_path):
    out = tmp_path / "run"
    _run(out, save_fields=("positions",), float32=True)
    with pytest.warns(UserWarning, match="finite differences"):
        run = load_run(out)
    assert run.read_frames(0, 3).velocities.shape == (3, 40, 3)


def test_paper_estimate_and_the_cuts():
    full = estimate_disk(18000, 10001)
    cut = estimate_disk(18000, 10001, fields=("positions",), float32=True)
    assert 17e9 < full["frames_h5"] < 17.5e9            # 4 float64 fields, uncompressed
    assert full["dcd"] == 276 + 10001 * 3 * (8 + 4 * 18000)
    assert cut["frames_h5"] < full["frames_h5"] / 7


def test_save_fields_parse():
    assert parse_save_fields("forces, velocities") == ("positions", "velocities", "forces")
    assert parse_save_fields("positions") == ("positions",)
    with pytest.raises(ValueError, match="unknown --save-fields spins"):
        parse_save_fields("positions,spins")


def test_dry_run_says_the_disk_and_a_full_disk_refuses_the_run(tmp_path, capsys, monkeypatch):
    out = tmp_path / "dry"
    assert cli.main(["mipro", "--preset", "paper", "--dry-run", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    # 19.6 GB: 18,000 particles x 4 fields x 10,001 frames, plus the impeller's nodes at every frame
    assert "disk: up to 19.6 GB" in text and "free" in text
    assert cli.main(["mipro", "--preset", "paper", "--dry-run", "--float32", "--save-fields",
                     "positions", "--out", str(tmp_path / "dry2")]) == 0
    assert "disk: up to 4.47 GB" in capsys.readouterr().out
    Usage = namedtuple("Usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: Usage(10**9, 10**9 - 10**5, 10**5))
    run = tmp_path / "full"
    assert cli.main(["mipro", "--particles", "40", "--out", str(run)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the run needs up to" in err and "100 kB free" in err
    assert "--save-fields" in err and not run.exists()
    assert cli.main(["mipro", "--preset", "paper", "--dry-run", "--out", str(tmp_path / "d3")]) == 0
    assert "not enough" in capsys.readouterr().out
    assert cli.main(["mipro", "--save-fields", "spins", "--out", str(run)]) == 2
    assert "unknown --save-fields" in capsys.readouterr().err
