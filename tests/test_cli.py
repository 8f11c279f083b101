"""The ``openmmdem`` command line: errors, help, dry runs, a tiny run end to end, validation runs."""
import json
import subprocess
import sys

import h5py
import pytest

from openmmdem import cli
from openmmdem.study import presets

TABLE2 = {"particle_radius": 1e-3, "n_particles": 18000, "friction_particle_particle": 0.3,
          "friction_particle_geometry": 0.3, "particle_density": 1750.0, "restitution": 0.9,
          "timestep": 5.41e-6, "stiffness": 1e4, "rpm": 250.0}


@pytest.mark.parametrize("argv, words", [
    (["mipro", "--duration", "-1"], "negative"),
    (["mipro", "--preset", "fast"], "unknown preset"),
    (["mipro", "--particles", "100000"], "do not fit"),
    (["mipro", "--platform", "NoSuchPlatform"], "unknown OpenMM platform"),
    (["mipro", "--platform", "Reference", "--threads", "2"], "CPU platform only"),
    (["mipro", "--resume"], "--out"),
    (["mipro", "--save-every", "0"], "positive"),
    (["mipro", "--particles", "many"], "not a number"),
    (["drop", "--restitution", "1.5"], "restitution"),
    (["nonsense"], "invalid choice"),
])
def test_bad_arguments_give_one_line_and_status_2(argv, words, capsys, tmp_path):
    assert cli.main(argv + (["--out", str(tmp_path / "x")] if argv[0] == "drop" else [])) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert "error" in err and words in err and "Traceback" not in err


def test_bad_arguments_through_python_m(tmp_path):
    for argv in (["mipro", "--duration", "-1"], ["mipro", "--preset", "fast"]):
        proc = subprocess.run([sys.executable, "-m", "openmmdem", *argv], capture_output=True, text=True,
                              cwd=tmp_path, timeout=120)
        assert proc.returncode == 2
        assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr


def test_help_explains_options_with_units(capsys):
    assert cli.main(["mipro", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())     # argparse wraps lines
    for option in ("--preset", "--particles", "--rpm", "--duration", "--save-every", "--platform",
                   "--threads", "--out", "--resume", "--dry-run", "--seed"):
        assert option in text
    for unit in ("seconds", "revolutions per minute", "kg/m^3", "N/m"):
        assert unit in text
    assert "trades away" in text
    assert cli.main(["--help"]) == 0
    assert "timestep-study" in capsys.readouterr().out


def test_paper_dry_run_summary_is_table2(tmp_path, capsys):
    assert cli.main(["mipro", "--preset", "paper", "--dry-run", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key, value in TABLE2.items():
        assert summary["parameters"][key] == value, key
        assert summary["table2"][key] == value, key
    assert summary["parameters"]["duration"] == 10.0 and summary["parameters"]["save_every"] == 1e-3
    assert summary["parameters"]["jog_angle_deg"] == 360.0 and summary["parameters"]["jog_rpm"] == 60.0
    assert summary["status"] == "dry run" and not (tmp_path / "frames.h5").exists()


def test_dry_run_applies_overrides(tmp_path):
    assert cli.main(["mipro", "--particles", "500", "--rpm", "100", "--duration", "0.5", "--save-every",
                     "0.002", "--seed", "7", "--dry-run", "--out", str(tmp_path)]) == 0
    p = json.loads((tmp_path / "summary.json").read_text())["parameters"]
    assert (p["n_particles"], p["rpm"], p["duration"], p["save_every"], p["seed"]) == (500, 100.0, 0.5, 0.002, 7)
    assert p["name"] == "quick"


def test_tiny_mipro_run_end_to_end(tmp_path, monkeypatch, capsys):
    tiny = presets.QUICK.replace(n_particles=40, settle_max=0.01, jog_angle_deg=3.0)
    monkeypatch.setitem(presets.PRESETS, "quick", tiny)
    out = tmp_path / "run"
    argv = ["mipro", "--duration", "0.004", "--save-every", "0.001", "--out", str(out), "--no-analysis"]
    with pytest.warns(UserWarning):          # the settle is cut short on purpose
        assert cli.main(argv) == 0
    text = capsys.readouterr().out
    assert str(out / "frames.h5") in text and "particles outside the bowl" in text
    with h5py.File(out / "frames.h5", "r") as f:
        assert len(f["time"]) == 5
    assert cli.main(argv) == 2                       # the directory holds a run now
    assert "--resume" in capsys.readouterr().err
    assert cli.main(argv[:2] + ["0.006"] + argv[3:] + ["--resume"]) == 0   # extend it
    with h5py.File(out / "frames.h5", "r") as f:
        assert len(f["time"]) == 7


def test_analyze_delegates(tmp_path, capsys):
    pytest.importorskip("openmmdem.analysis")
    assert cli.main(["analyze", str(tmp_path / "missing")]) == 2
    assert "Traceback" not in capsys.readouterr().err


def test_drop_and_timestep_study_commands(tmp_path, capsys):
    assert cli.main(["drop", "--restitution", "0.5,0.9", "--out", str(tmp_path)]) == 0
    assert cli.main(["timestep-study", "--C", "0.1,0.5", "--out", str(tmp_path)]) == 0
    for name in ("drop.png", "drop.csv", "drop.json", "timestep_study.png", "timestep_study.csv",
                 "timestep_study.json"):
        assert (tmp_path / name).is_file(), name
    rows = json.loads((tmp_path / "drop.json").read_text())["rows"]
    assert [r["e_requested"] for r in rows] == [0.5, 0.9]
