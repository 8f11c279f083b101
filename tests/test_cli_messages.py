"""What the command line says: the trade-offs of the options actually given, one-line warnings,
and only the platforms that have kernels."""
import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(__file__))
import synthetic_run as syn  # noqa: E402

from openmmdem import cli  # noqa: E402
from openmmdem.simulation import SUPPORTED_PLATFORMS  # noqa: E402
from openmmdem.study import PAPER, QUICK, preset  # noqa: E402


def test_trades_away_follows_the_options_given():
    lines = preset("quick", n_particles=800).trades_away
    assert lines[0].startswith("800 particles instead of 18,000")
    assert not any("4,000" in t for t in lines)
    assert any(t.startswith("4,000 particles") for t in QUICK.trades_away)
    assert any("not reached" in t for t in QUICK.trades_away)
    assert preset("quick", duration=10.0).trades_away != QUICK.trades_away
    assert not any("main run" in t for t in preset("quick", duration=10.0).trades_away)
    assert any("300 RPM instead of 250" in t for t in preset("paper", rpm=300.0).trades_away)
    assert PAPER.trades_away == ()


def test_warnings_are_one_clean_line(tmp_path):
    import subprocess
    run = tmp_path / "run"
    syn.write_run(run, "solid_body", n_particles=200, n_frames=6)   # ends before 5 s: the analysis warns
    p = subprocess.run([sys.executable, "-m", "openmmdem", "analyze", str(run)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    err = p.stderr.splitlines()
    noted = [line for line in err if "warning:" in line]
    assert noted and all(line.startswith("openmmdem analyze: warning: ") for line in noted), err
    assert len(noted) == len(err), err                     # nothing else: no file, no source line


def test_help_names_the_kernel_platforms_and_a_build_without_them_is_a_clear_error(capsys, monkeypatch):
    from openmmdem import simulation

    # --help lists exactly the platforms this build has kernels for, CPU first
    assert set(cli.SUPPORTED_PLATFORMS) == set(SUPPORTED_PLATFORMS) >= {"CPU", "Reference"}
    assert cli.main(["mipro", "--help"]) == 0
    text = capsys.readouterr().out
    assert "--platform " + "|".join(cli.SUPPORTED_PLATFORMS) + "\n" in text
    assert cli.SUPPORTED_PLATFORMS[0] == "CPU"
    assert "50x" not in text and "Hours" not in text
    if "OpenCL" in cli._platforms():
        # OpenMM has the platform but (pretended here) this build has no kernels for it
        monkeypatch.setattr(simulation, "SUPPORTED_PLATFORMS", ("Reference", "CPU"))
        assert cli.main(["mipro", "--platform", "OpenCL", "--dry-run"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "kernels for the Reference and CPU platforms only, not OpenCL" in err[0]