"""analyze_run, the command line, bad input, and the DCD path."""
import json
import os
import sys
import warnings

import h5py
import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
import synthetic_run as syn  # noqa: E402

from openmmdem.analysis import AnalysisError, analyze_run, load_run, main  # noqa: E402

FIGURES = ["fig07_near_wall", "fig08_snapshots", "fig09_horizontal_sections",
           "fig10_vertical_sections", "fig11_tangential_profile", "fig12_packing_horizontal",
           "fig13_packing_vertical", "mixing_index"]
ARRAYS = ["horizontal_sections", "vertical_sections", "tangential_profile", "near_wall"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    truth = syn.write_run(d, "solid_body", n_particles=1500, n_frames=30, t0=4.99, dcd=True)
    return d, truth


def test_analyze_run_writes_everything(run_dir):
    d, truth = run_dir
    rep = analyze_run(d)
    for name in FIGURES:
        p = d / f"{name}.png"
        assert p.is_file() and p.stat().st_size > 5000, name
    for name in ARRAYS:
        with np.load(d / f"{name}.npz") as z:
            assert "units" in z.files
    s = json.loads((d / "analysis.json").read_text())
    assert s["time_window"]["t_min"] == pytest.approx(5.0) and s["time_window"]["n_save_points"] == 20
    assert s["impeller"]["omega_source"] == "mesh_angles"
    assert s["impeller"]["rpm_mean"] == pytest.approx(250.0)
    # solid-body rotation: the camera cell sees omega * r of its particles (r in 34..36 mm)
    w = truth["omega"]
    assert w * 0.034 <= s["near_wall_tangential_velocity"] <= w * 0.036
    assert 0.0 < s["mean_packing_density"] < 0.74
    prof = s["tangential_profile"]
    assert [p["height"] for p in prof] == pytest.approx([0.006, 0.018, 0.030, 0.042, 0.054])
    for p in prof[:4]:
        v, r = np.array(p["velocities"], float), np.array(p["radii"])
        ok = ~np.isnan(v)  # null in JSON where too few samples
        assert ok.sum() > 10
        np.testing.assert_allclose(v[ok], w * r[ok], atol=w * 1e-3)
    ref = s["paper_reference"]
    assert ref["near_wall_tangential_velocity_simulated"] == 0.446
    assert ref["near_wall_tangential_velocity_measured"] == 0.432
    assert s["near_wall"]["window"]["width"] == 0.02
    with np.load(d / "horizontal_sections.npz") as z:
        assert z["v_t"].shape == (12, 16, 16) and np.nanmax(np.abs(z["v_t"])) < 1e-12
        assert z["packing_density"].shape == (12, 16, 16)
    assert set(rep.files) >= set(FIGURES + ARRAYS + ["analysis"])
    mix = s["mixing_index"]
    assert mix["time"][0] == pytest.approx(4.99) and len(mix["time"]) == 30  # the whole main run
    assert abs(mix["plane"]["M"][0]) < 0.05 and mix["cell_size"] == 9e-3 and mix["n_min"] == 10


def test_main_and_out_folder(run_dir, tmp_path, capsys):
    d, _ = run_dir
    assert main([str(d), "--t-min", "5.01", "--out", str(tmp_path / "o")]) == 0
    s = json.loads((tmp_path / "o" / "analysis.json").read_text())
    assert s["time_window"]["t_min"] == pytest.approx(5.01)
    assert "near-wall" in capsys.readouterr().out


def test_bad_input_gives_clear_errors(run_dir, tmp_path, capsys):
    d, _ = run_dir
    assert main([str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err
    assert "run directory not found" in err and "Traceback" not in err
    assert main([str(d), "--t-min", "100"]) == 2
    assert "no save point in the time window" in capsys.readouterr().err
    bad = tmp_path / "bad"
    syn.write_run(bad, n_particles=10, n_frames=3)
    with h5py.File(bad / "frames.h5", "a") as f:
        del f["positions"]
    with pytest.raises(AnalysisError, match="positions"):
        load_run(bad, source="h5")
    with pytest.raises(AnalysisError, match="DCD file not found"):
        load_run(bad)
    with h5py.File(bad / "frames.h5", "a") as f:
        del f["time"]
    assert main([str(bad)]) == 2
    assert "lacks the dataset 'time'" in capsys.readouterr().err
    assert issubclass(AnalysisError, ValueError)


def test_dcd_loads_the_same_positions(run_dir):
    import mdtraj as md
    d, truth = run_dir
    h5 = load_run(d, source="h5")
    dc = load_run(d, source="dcd")
    a, b = h5.read_frames(3, 17), dc.read_frames(3, 17)
    np.testing.assert_allclose(b.positions, a.positions, rtol=0, atol=2e-8)  # float32 DCD, nm
    np.testing.assert_array_equal(b.velocities, a.velocities)  # velocities still from frames.h5
    direct = md.load(str(d / "trajectory.dcd"), top=str(d / "topology.pdb")).xyz.astype(float) * 1e-9
    np.testing.assert_allclose(b.positions, direct[3:17], rtol=1e-6)


def test_dcd_without_velocities_uses_finite_differences(tmp_path):
    d = tmp_path / "novel"
    truth = syn.write_run(d, n_particles=200, n_frames=12, dcd=True, with_velocities=False)
    with pytest.warns(UserWarning, match="finite differences"):
        run = load_run(d, source="dcd")
    fr = run.read_frames(1, 11)
    # central differences of a rotation: relative error (omega dt)^2 / 6 ~ 1e-4
    np.testing.assert_allclose(fr.velocities, truth["velocities"][1:11], rtol=0, atol=2e-4 * 0.9)
    whole = np.concatenate([c.velocities for c in run.iter_frames(chunk_size=3)])
    np.testing.assert_allclose(whole, np.concatenate([run.read_frames(0, 12).velocities]), atol=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rep = analyze_run(d, source="dcd", figures_too=False)
    assert rep.summary["source"] == "dcd"
