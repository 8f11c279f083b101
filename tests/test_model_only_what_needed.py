"""The Scene builder adds a term only when something in the scene needs it."""
import warnings

import numpy as np

import openmmdem as dem
from helpers import square_floor


def resting_pile(friction, rolling_friction=0.0, normal_force="native", walls=True):
    mat = dem.Material(density=1750.0, restitution=0.5, friction=friction, rolling_friction=rolling_friction)
    scene = dem.Scene(normal_force=normal_force)
    if walls:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scene.add_mesh(square_floor(0.02, 2), material=mat)
    g = np.stack(np.meshgrid(np.arange(3), np.arange(2), np.arange(3), indexing="ij"), -1).reshape(-1, 3)
    scene.add_particles(g * 2.0e-3 + [0, 1e-3, 0], radius=1e-3, material=mat,
                        velocities=np.random.default_rng(0).normal(0, 0.01, g.shape))
    sim = scene.simulation(C=0.1)
    sim.step(300)
    return sim


def test_a_frictionless_scene_keeps_no_contact_history():
    frictional = resting_pile(0.3)
    frictionless = resting_pile(0.0)
    assert frictional.contact_statistics["pair_contacts"] > 0
    assert frictional.contact_statistics["tangential_history_slots"] > 0
    assert frictionless.contact_statistics["pair_contacts"] > 0
    assert frictionless.contact_statistics["tangential_history_slots"] == 0
    # and no friction torque: without friction and rolling friction the spheres never spin
    np.testing.assert_array_equal(frictionless.angular_velocities, 0.0)


def test_no_rolling_friction_means_no_rolling_torque():
    # a lone sphere spinning on the floor about the vertical: only rolling friction could slow it
    mat = dem.Material(density=1750.0, restitution=0.5, friction=0.0)
    scene = dem.Scene()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_mesh(square_floor(0.02, 1), material=mat)
    m = dem.contact.sphere_mass(1e-3, 1750.0)
    scene.add_particles([[0, 1e-3 - m * 9.81 / 1e4, 0]], radius=1e-3, material=mat, angular_velocities=[[30.0, 0, 0]])
    sim = scene.simulation(C=0.1)
    sim.step(500)
    assert sim.angular_velocities[0, 0] == 30.0


def test_the_native_path_builds_no_custom_force_and_the_custom_path_one():
    for path, expected in (("native", 0), ("custom", 1)):
        sim = resting_pile(0.3, normal_force=path)
        kinds = [type(sim.system.getForce(i)).__name__ for i in range(sim.system.getNumForces())]
        assert kinds.count("CustomNonbondedForce") == expected, kinds
        assert sim.dem_force.getIncludeNormalSpring() == (path == "native")


def test_static_meshes_do_not_turn_and_a_scene_without_walls_has_none():
    sim = resting_pile(0.3)
    assert sim.mesh_angle(0) == 0.0
    assert sim.dem_force.getMeshIsRotating(0) is False
    params = list(sim.context.getParameters())
    assert not any(name.startswith("DemMeshRpm") for name in params)   # no speed to read each step
    free = resting_pile(0.3, walls=False)
    assert free.dem_force.getNumMeshes() == 0
    s = free.contact_statistics
    assert s["wall_face_contacts"] == s["wall_edge_contacts"] == s["wall_vertex_contacts"] == 0
