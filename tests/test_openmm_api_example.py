"""examples/openmm_api.py builds by hand what Scene builds: both give the same results."""
import importlib.util
import os

import numpy as np
import pytest

import openmmdem as dem
from helpers import table1_drop
from openmmdem.geometry import mipro_bowl

EXAMPLE = os.path.join(os.path.dirname(__file__), "..", "examples", "openmm_api.py")


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("openmm_api_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_quick_mode_runs(example, capsys):
    assert example.main(["--quick"]) == 0
    assert "drop test" in capsys.readouterr().out


def test_drop_test_matches_the_scene_builder(example):
    by_hand = example.drop_test(restitution=0.5)
    import trimesh

    floor = np.array([[-0.01, 0, -0.01], [0.01, 0, -0.01], [0.01, 0, 0.01], [-0.01, 0, 0.01]])
    built = table1_drop(0.5, trimesh.Trimesh(floor, [[0, 2, 1], [0, 3, 2]], process=False))
    assert built == pytest.approx(by_hand, rel=1e-9)


def test_bowl_scene_matches_the_scene_builder(example, tmp_path):
    import mdtraj

    dcd = tmp_path / "bowl.dcd"
    by_hand = example.bowl_scene(steps=1000, dcd=str(dcd))
    rng = np.random.default_rng(0)
    grid = np.stack(np.meshgrid(np.arange(-2, 3), np.arange(3), np.arange(-2, 2), indexing="ij"), -1).reshape(-1, 3)
    positions = grid * 2.5e-3 + [5e-4, 0.01, 0] + rng.uniform(-1e-4, 1e-4, grid.shape)
    bead = dem.Material(density=1750.0, restitution=0.9, friction=0.3)
    wall = dem.Material(density=1750.0, restitution=0.9, friction=0.3)
    scene = dem.Scene()
    scene.add_mesh(mipro_bowl(), material=wall, name="bowl")
    scene.add_particles(positions, radius=1e-3, material=bead)
    sim = scene.simulation(timestep=5.41e-6)
    sim.step(1000)
    np.testing.assert_allclose(sim.positions, by_hand, rtol=0, atol=1e-12)
    assert by_hand[:, 1].min() < 0.01   # they fell
    top = mdtraj.Topology()
    chain = top.add_chain()
    for _ in positions:
        top.add_atom("G", mdtraj.element.carbon, top.add_residue("GRN", chain))
    frames = mdtraj.load_dcd(str(dcd), top=top)
    assert frames.n_frames == 2
