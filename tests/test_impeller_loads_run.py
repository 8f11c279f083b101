"""The impeller's loads in a run's files: frames.h5 datasets (means since the previous save),
summary.json and analysis.json (tiny stirred run, Reference platform)."""
import json
import warnings

import h5py
import numpy as np
import pytest

from openmmdem.analysis import analyze_run
from openmmdem.geometry import MIPRO_AXIS
from openmmdem.motion import angular_velocity_vector
from openmmdem.study import RunOptions, SettleWarning, preset, run_mipro


@pytest.fixture(scope="module")
def stirred(tmp_path_factory):
    out = tmp_path_factory.mktemp("stirred") / "run"
    # 200 particles settled on the blades for 0.06 s, then 20 ms at 250 RPM, a save every 1 ms
    p = preset("quick", n_particles=200, settle_max=0.06, settle_check=0.002, jog_angle_deg=2.0,
               duration=0.02, save_every=1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        summary = run_mipro(p, out, RunOptions(progress=False), log=None)
        rep = analyze_run(out, figures_too=False)
    return out, summary, rep.summary


def test_frames_h5_holds_the_mean_loads(stirred):
    out, _, _ = stirred
    with h5py.File(out / "frames.h5", "r") as f:
        n = len(f["time"])
        tq, fc, pw = f["mesh_torques"][:], f["mesh_forces"][:], f["impeller_power"][:]
        assert tq.shape == fc.shape == (n, 2, 3) and pw.shape == (n,)
        assert f["mesh_torques"].attrs["units"] == "N m" and f["impeller_power"].attrs["units"] == "W"
        for k in ("mesh_forces", "mesh_torques", "impeller_power"):
            assert "since the previous save" in f[k].attrs["averaging"]
    assert np.isnan(tq[0]).all() and np.isnan(pw[0])          # no main-run step before frame 0
    assert np.isfinite(tq[1:]).all() and np.isfinite(pw[1:]).all()
    # the power is -tau . omega of the impeller's own torque (omega along -y at +250 RPM)
    np.testing.assert_allclose(pw[1:], -tq[1:, 1] @ angular_velocity_vector(250.0, MIPRO_AXIS), rtol=1e-12)
    assert np.mean(pw[1:]) > 0                                  # stirring a bed takes work


def test_summary_and_analysis_agree_on_torque_power_and_mixing(stirred):
    out, summary, analysis = stirred
    on_disk = json.loads((out / "summary.json").read_text())
    imp = on_disk["impeller"]
    for key in ("torque_Nm", "power_W"):
        assert imp[key]["mean"] == pytest.approx(analysis["impeller"][key]["mean"], rel=1e-12)
        assert imp[key]["sem"] > 0 and imp[key]["n"] == 20
    with h5py.File(out / "frames.h5", "r") as f:
        pw = f["impeller_power"][1:]
        tq = f["mesh_torques"][1:, 1, 1]
    assert imp["power_W"]["mean"] == pytest.approx(pw.mean(), rel=1e-12)
    assert imp["torque_Nm"]["mean"] == pytest.approx(tq.mean(), rel=1e-12)   # -tau . e, e = -y
    assert imp["power_W"]["mean"] == pytest.approx(imp["torque_Nm"]["mean"] * 2 * np.pi * 250 / 60,
                                                   rel=1e-9)
    mix = on_disk["mixing"]
    assert mix["lacey_final"] == pytest.approx(analysis["mixing_index"]["plane"]["final"])
    assert 0 <= mix["cell_size_m"] and mix["n_min"] == 10
