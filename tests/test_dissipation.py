"""The engine's account of dissipated energy (``contact_statistics["dissipated_energy"]``): each step's work
of the normal dashpots, tangential forces and rolling friction, counted once per committed step."""
import math
import warnings

import numpy as np
import pytest

import openmmdem as dem
from helpers import square_floor

G = 9.81


def _impact(friction, rolling_friction, angle_deg, e=0.5):
    mat = dem.Material(density=2500.0, restitution=e, friction=friction, rolling_friction=rolling_friction)
    scene = dem.Scene(stiffness=1e4, gravity=(0, 0, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_mesh(square_floor(0.1), mat)
    th = math.radians(angle_deg)
    r = 1e-3
    scene.add_particles([[0, r + 1e-5, 0]], r, mat, velocities=[[0.5 * math.sin(th), -0.5 * math.cos(th), 0]],
                        angular_velocities=[[0, 0, 30.0]])
    sim = scene.simulation(C=0.05)
    kinetic = lambda: sim.kinetic_energy + sim.rotational_kinetic_energy
    before = kinetic()
    sim.step(3000)
    assert sim.contact_statistics["wall_face_contacts"] == 0     # the sphere has left the floor
    return before - kinetic(), sim.contact_statistics["dissipated_energy"]


@pytest.mark.parametrize("friction, rolling, angle", [(0.0, 0.0, 0.0), (0.3, 0.0, 40.0), (0.3, 0.1, 10.0)])
def test_a_sphere_plane_impact_dissipates_the_kinetic_energy_it_loses(friction, rolling, angle):
    lost, d = _impact(friction, rolling, angle)
    print(f"\nmu {friction} mu_r {rolling} angle {angle}: lost {lost:.6e} J, dissipated {d['total']:.6e} J {d}")
    assert d["total"] == pytest.approx(lost, rel=2e-3)
    assert d["total"] == pytest.approx(sum(v for k, v in d.items() if k != "total"), rel=1e-12)
    assert d["normal_damping"] > 0
    assert (d["sliding"] + d["tangential_damping"] > 0) == (friction > 0)
    assert (d["rolling"] > 0) == (rolling > 0)


def _settling_bed(layers=5, seed=2, C=0.05):
    """Spheres dropped into a square box 7.5 mm wide (the linear model with friction and rolling friction)."""
    import trimesh

    mat = dem.Material(density=2500.0, restitution=0.3, friction=0.4, rolling_friction=0.05, name="glass")
    scene = dem.Scene(stiffness=1e4, gravity=(0, -G, 0))
    box = trimesh.creation.box(extents=[7.5e-3, 0.03, 7.5e-3]).apply_translation([0, 0.015, 0])
    scene.add_mesh(box, mat, check=False)
    rng = np.random.default_rng(seed)
    r = 1e-3
    # 3 x 3 columns, 2.3 mm apart, jittered so that the bed does not stay a lattice
    grid = np.array([(a, b, c) for b in range(layers) for a in range(3) for c in range(3)], float)
    x = (grid - [1, 0, 1]) * 2.3e-3 + [0, 1.5e-3, 0] + rng.uniform(-1e-4, 1e-4, grid.shape)
    scene.add_particles(x, r, mat)
    return scene.simulation(C=C)


def _energy(sim):
    """Kinetic (both kinds) + gravitational + the normal springs' elastic energy, in J."""
    state = sim.context.getState(getEnergy=True)
    elastic = state.getPotentialEnergy().value_in_unit(state.getPotentialEnergy().unit) / dem.units.FACTORS["energy"]
    gravitational = float(np.sum(sim.masses * G * sim.positions[:, 1]))
    return sim.kinetic_energy + sim.rotational_kinetic_energy + gravitational + elastic


def test_a_settling_bed_balances_its_energy():
    """Delta(kinetic + gravitational + elastic) + dissipated = 0 over a bed falling into a box and coming to
    rest, within 0.5 % of the energy released at C = 0.05.  The imbalance is the integrator's error: it
    falls as the step squared (measured: 0.75 % at C = 0.1, 0.18 % at C = 0.05)."""
    sim = _settling_bed()
    e0 = _energy(sim)
    print("\n  steps  released J   dissipated J   imbalance / released")
    for _ in range(6):
        sim.step(10000)
        d = sim.contact_statistics["dissipated_energy"]
        released = e0 - _energy(sim)
        print(f"  {sim.step_count:5d}  {released:.5e}  {d['total']:.5e}  {(released - d['total']) / released:+.2e}")
    assert sim.contact_statistics["pair_contacts"] > 40           # a bed, not a gas
    assert sim.kinetic_energy < 1e-3 * released                    # at rest
    assert d["sliding"] > 0 and d["rolling"] > 0 and d["normal_damping"] > 0
    assert d["total"] == pytest.approx(released, rel=0.005)


def test_dissipation_is_counted_once_per_step_and_carried_by_checkpoints(tmp_path):
    sim = _settling_bed(layers=2)
    sim.step(8000)
    d1 = sim.contact_statistics["dissipated_energy"]
    # looking at the state (forces, energy) evaluates the contacts again but dissipates nothing
    for _ in range(3):
        sim.forces, sim.context.getState(getEnergy=True)
    assert sim.contact_statistics["dissipated_energy"] == d1
    assert d1["total"] > 0
    sim.save_checkpoint(tmp_path / "c.chk")
    sim.step(2000)
    d2 = sim.contact_statistics["dissipated_energy"]
    assert d2["total"] > d1["total"]
    sim.load_checkpoint(tmp_path / "c.chk")
    assert sim.contact_statistics["dissipated_energy"] == d1
    sim.step(2000)
    assert sim.contact_statistics["dissipated_energy"] == d2
