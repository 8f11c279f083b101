"""frames.xdmf: a run read back by VTK's own XDMF reader (what ParaView uses) equals frames.h5."""
import shutil
import warnings

import h5py
import numpy as np
import pytest

from openmmdem.study import RunOptions, SettleWarning, preset, run_mipro
from openmmdem.study.xdmf import XDMF, add_mesh_nodes, main, write_xdmf

vtk = pytest.importorskip("vtk")
from vtk.util.numpy_support import vtk_to_numpy  # noqa: E402


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("xdmf") / "run"
    p = preset("quick", n_particles=40, settle_max=0.01, settle_check=0.002, jog_angle_deg=5.0, duration=0.004,
               save_every=1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SettleWarning)
        run_mipro(p, out, RunOptions(progress=False), log=None)
    return out


def _read(path):
    """Every time step of an XDMF file through vtkXdmfReader: {time: {block name: dataset}}."""
    reader = vtk.vtkXdmfReader()
    reader.SetFileName(str(path))
    reader.UpdateInformation()
    times = reader.GetOutputInformation(0).Get(vtk.vtkStreamingDemandDrivenPipeline.TIME_STEPS())
    out = {}
    for t in times:
        reader.UpdateTimeStep(t)
        data = reader.GetOutputDataObject(0)
        blocks = {}
        for b in range(data.GetNumberOfBlocks()):
            name = data.GetMetaData(b).Get(vtk.vtkCompositeDataSet.NAME()).rsplit("[", 1)[0]  # "bowl[3]"
            ds = data.GetBlock(b)
            copy = ds.NewInstance()
            copy.DeepCopy(ds)
            blocks[name] = copy
        out[t] = blocks
    return out


def test_the_run_writes_an_xdmf_that_vtk_reads_as_frames_h5(run_dir):
    assert (run_dir / XDMF).is_file()
    series = _read(run_dir / XDMF)
    with h5py.File(run_dir / "frames.h5", "r") as f:
        time = f["time"][:]
        np.testing.assert_allclose(sorted(series), time, rtol=0, atol=1e-15)
        k = len(time) - 1                      # one frame, the last (the impeller turned furthest)
        frame = series[sorted(series)[k]]
        particles = frame["particles"]
        assert particles.GetNumberOfPoints() == f["positions"].shape[1] == 40
        np.testing.assert_array_equal(vtk_to_numpy(particles.GetPoints().GetData()), f["positions"][k])
        pd = particles.GetPointData()
        np.testing.assert_array_equal(vtk_to_numpy(pd.GetArray("radius")), f["radii"][:])
        for name, dataset in (("velocity", "velocities"), ("spin", "angular_velocities"), ("force", "forces")):
            np.testing.assert_array_equal(vtk_to_numpy(pd.GetArray(name)), f[dataset][k])
        imp = frame["impeller"]
        g = f["meshes/1"]
        assert g.attrs["name"] == "impeller"
        np.testing.assert_array_equal(vtk_to_numpy(imp.GetPoints().GetData()), g["nodes"][k])
        assert imp.GetNumberOfCells() == len(g["triangles"])
        assert not np.allclose(g["nodes"][k], g["vertices"][:])   # it did turn
        bowl = frame["bowl"]
        np.testing.assert_array_equal(vtk_to_numpy(bowl.GetPoints().GetData()), f["meshes/0/vertices"][:])


def test_runs_without_nodes_get_them_added(run_dir, tmp_path):
    old = tmp_path / "old"
    shutil.copytree(run_dir, old)
    with h5py.File(old / "frames.h5", "r+") as f:
        want = f["meshes/1/nodes"][:]
        del f["meshes/1/nodes"]
    (old / XDMF).unlink()
    with pytest.raises(ValueError, match="no per-frame nodes"):
        write_xdmf(old / "frames.h5")
    assert add_mesh_nodes(old / "frames.h5") == 1
    with h5py.File(old / "frames.h5", "r") as f:
        np.testing.assert_allclose(f["meshes/1/nodes"][:], want, rtol=0, atol=1e-15)
    assert main([str(old)]) == 0 and (old / XDMF).is_file()


def test_paraview_command_on_a_folder_without_frames(tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "frames.h5 not found" in err[0]


def test_a_float32_run_with_positions_only_reads_back(tmp_path):
    """--float32 --save-fields positions: the XDMF follows the datasets the run has."""
    h5 = tmp_path / "frames.h5"
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(3, 10, 3)).astype(np.float32)
    with h5py.File(h5, "w") as f:
        f["time"] = np.array([0.0, 0.1, 0.2])
        f["positions"] = pos
        f["radii"] = np.full(10, 1e-3)
    series = _read(write_xdmf(h5))
    frame = series[sorted(series)[2]]["particles"]
    np.testing.assert_array_equal(vtk_to_numpy(frame.GetPoints().GetData()), pos[2])
    assert frame.GetPointData().GetArray("velocity") is None
