"""Numerical stability at the extremes: each case passes within a stated tolerance or fails with a
clear, specific error."""
import math
import warnings

import numpy as np
import openmm
import pytest
import trimesh

import openmmdem as dem
from helpers import pair_apart, run_until_separated, square_floor, two_sphere_collision
from openmmdem.geometry import MIPRO_AXIS, mipro_bowl, mipro_impeller


def restitution_of(sim, C=0.02):
    v0 = sim.velocities
    run_until_separated(sim, pair_apart, chunk=max(1, int(1.0 / C)))
    v = sim.velocities
    return -(v[1, 0] - v[0, 0]) / (v0[1, 0] - v0[0, 0])


@pytest.mark.parametrize("C", [0.5, 1.0, 1.5, 1.9])
def test_steps_between_accurate_and_critical_are_stable_but_inaccurate(C):
    """Below Eq. 13's limit (C = 2 on the effective mass) a contact stays bounded; its restitution error
    grows with C (documented in the README's table).  Elastic contacts must not gain energy without bound."""
    sim, *_ = two_sphere_collision(0.9, C=C)
    e = restitution_of(sim, C)
    print(f"C = {C}: e = {e:.3f} for 0.9")
    assert np.isfinite(e) and 0 < e < 1.6


def test_step_above_critical_is_refused_with_the_step_to_use():
    with pytest.raises(ValueError, match=r"exceeds the critical step .* use at most"):
        two_sphere_collision(0.9, C=2.05)


@pytest.mark.parametrize("e", [0.01, 1.0])
def test_extreme_restitution(e):
    values = [restitution_of(two_sphere_collision(e, C=0.02, phase=p)[0]) for p in np.arange(10) / 10]
    err = abs(np.mean(values) - e)
    print(f"e = {e}: mean measured {np.mean(values):.5f}")
    assert err < (0.002 if e == 1.0 else 0.2 * e)


@pytest.mark.parametrize("mu", [0.0, 10.0])
def test_extreme_friction(mu):
    sim, m1, m2, dt = two_sphere_collision(0.5, friction=mu, tangential=0.5, C=0.02)
    v0 = sim.velocities.copy()
    run_until_separated(sim, pair_apart)
    w = sim.angular_velocities
    if mu == 0:
        np.testing.assert_array_equal(w, 0.0)             # no tangential force, so no torque at all
    else:
        # no sliding at all: the undamped tangential spring (k_t = 2/7 k, the normal period) stores the
        # tangential motion and gives it back reversed, like a rough elastic sphere; it creates no energy
        v = sim.velocities
        slip = (v[1, 1] - v[0, 1]) - 1e-3 * (w[0, 2] + w[1, 2])
        slip0 = v0[1, 1] - v0[0, 1]
        assert slip * slip0 < 0 and abs(slip) <= abs(slip0)
        assert sim.kinetic_energy + sim.rotational_kinetic_energy < 0.5 * (sim.masses[:, None] * v0**2).sum()


def test_rolling_friction_stops_a_rolling_sphere_without_reversing_it():
    r, v0 = 1e-3, 0.05
    mat = dem.Material(density=1750.0, restitution=0.5, friction=0.5, rolling_friction=0.05)
    scene = dem.Scene(rolling_model="fixed_arm")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_mesh(square_floor(0.2, 1), material=mat)
    m = dem.contact.sphere_mass(r, 1750.0)
    scene.add_particles([[0, r - m * 9.81 / 1e4, 0]], radius=r, material=mat, velocities=[[v0, 0, 0]],
                        angular_velocities=[[0, 0, -v0 / r]])
    sim = scene.simulation(C=0.2)
    # torque mu_r r m g decelerates a rolling sphere at 5/7 mu_r g: stopping time 7 v0 / (5 mu_r g)
    t_stop = 7 * v0 / (5 * 0.05 * 9.81)
    speeds = []
    for _ in range(30):
        sim.run(t_stop / 20)
        speeds.append(sim.velocities[0, 0])
    speeds = np.array(speeds)
    assert abs(speeds[-1]) < 1e-3 * v0
    assert np.all(speeds > -1e-3 * v0)     # it stops, it does not roll back
    assert speeds[9] == pytest.approx(v0 * (1 - 10 / 20), abs=0.05 * v0)


@pytest.mark.parametrize("k", [1e2, 1e4, 1e6, 1e8])
def test_stiffness_range(k):
    sim, m1, m2, dt = two_sphere_collision(0.9, C=0.02, stiffness=k)
    assert restitution_of(sim) == pytest.approx(0.9, rel=0.01)


@pytest.mark.parametrize("radius", [1e-5, 1e-3, 1e-1])
def test_radius_range_in_openmm_units(radius):
    """10 um to 10 cm: nm positions of 1e4 to 1e8 and masses of 1e15 to 1e27 Da stay accurate in double."""
    sim, m1, m2, dt = two_sphere_collision(0.5, C=0.02, radius=radius, v_rel=0.2)
    assert restitution_of(sim) == pytest.approx(0.5, rel=0.01)


def test_polydisperse_ten_to_one():
    mat_small = dem.Material(density=1750.0, restitution=0.7, friction=0.3)
    scene = dem.Scene(gravity=(0, 0, 0))
    scene.add_particles([[-2e-3, 0, 0]], radius=1e-3, material=mat_small, velocities=[[0.1, 0, 0]])
    scene.add_particles([[-0.85e-3, 0, 0]], radius=1e-4, material=mat_small, velocities=[[-0.1, 0, 0]])
    sim = scene.simulation(C=0.05)   # the step is set by the small sphere's mass
    m = sim.masses
    assert sim.timestep == pytest.approx(0.05 * math.sqrt(m.min() / 1e4))
    p0 = (m[:, None] * sim.velocities).sum(axis=0)
    e = restitution_of(sim, 0.05)
    assert e == pytest.approx(0.7, rel=0.03)
    np.testing.assert_allclose((m[:, None] * sim.velocities).sum(axis=0), p0, atol=1e-12 * abs(p0).max() + 1e-20)


def test_polydisperse_bed_settles():
    rng = np.random.default_rng(4)
    mat = dem.Material(density=1750.0, restitution=0.5, friction=0.3)
    scene = dem.Scene(normal_force="native")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_mesh(square_floor(0.02, 2), material=mat)
    big = np.array([[x, 1.2e-3, z] for x in (-3e-3, 0, 3e-3) for z in (-3e-3, 0, 3e-3)])
    small = rng.uniform([-4e-3, 2.3e-3, -4e-3], [4e-3, 3e-3, 4e-3], (60, 3))
    scene.add_particles(big, radius=1e-3, material=mat)
    scene.add_particles(small, radius=1e-4, material=mat)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")     # the random small ones may overlap a little
        sim = scene.simulation(C=0.1)
    sim.run(0.004)
    x = sim.positions
    assert np.all(np.isfinite(x))
    assert sim.contact_statistics["max_overlap"] < 0.1 * 2e-4
    assert x[:, 1].min() > 0


def forces_at(mesh, centre, radius=1e-3):
    mat = dem.Material(density=1750.0, restitution=0.9, friction=0.0)
    scene = dem.Scene(gravity=(0, 0, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_mesh(mesh, material=mat, check=False)
    scene.add_particles([centre], radius=radius, material=mat)
    sim = scene.simulation(C=0.1)
    return sim.forces[0], sim.contact_statistics


def test_sphere_exactly_on_an_edge_and_a_vertex_of_one_triangle():
    tri = trimesh.Trimesh(vertices=[[0, 0, 0], [0.01, 0, 0], [0, 0, 0.01]], faces=[[0, 2, 1]], process=False)
    # centre above the edge z = 0: closest point on the edge, force along +y
    f, s = forces_at(tri, [0.005, 0.9e-3, 0.0])
    np.testing.assert_allclose(f, [0, 1e4 * 0.1e-3, 0], rtol=1e-12, atol=1e-16)
    assert s["wall_face_contacts"] + s["wall_edge_contacts"] == 1
    # centre right above the corner vertex
    f, s = forces_at(tri, [0.0, 0.9e-3, 0.0])
    np.testing.assert_allclose(f, [0, 1e4 * 0.1e-3, 0], rtol=1e-12, atol=1e-16)
    assert sum(s[k] for k in ("wall_face_contacts", "wall_edge_contacts", "wall_vertex_contacts")) == 1


def test_sphere_in_the_floor_wall_corner_touches_both():
    """The seam of two non-coplanar triangles (a concave 90 degree corner, like the bowl's floor and
    wall): two contacts, each k*delta along its face normal."""
    v = [[-0.01, 0, -0.01], [0.01, 0, -0.01], [0.01, 0, 0.01], [-0.01, 0, 0.01],
         [0.01, 0.02, -0.01], [0.01, 0.02, 0.01]]
    corner = trimesh.Trimesh(vertices=v, faces=[[0, 2, 1], [0, 3, 2], [1, 2, 5], [1, 5, 4]], process=False)
    f, s = forces_at(corner, [0.01 - 0.95e-3, 0.97e-3, 0.001])
    np.testing.assert_allclose(f, [-1e4 * 0.05e-3, 1e4 * 0.03e-3, 0], rtol=1e-9, atol=1e-15)
    assert s["wall_face_contacts"] == 2


def test_impeller_at_5000_rpm_keeps_every_particle_in_the_bowl():
    mat = dem.Material(density=1750.0, restitution=0.9, friction=0.3)
    scene = dem.Scene(normal_force="native")
    scene.add_mesh(mipro_bowl(), material=mat, name="bowl")
    scene.add_mesh(mipro_impeller(), material=mat, motion=dem.Rotation(rpm=5000.0, axis=MIPRO_AXIS), name="impeller")
    g = np.stack(np.meshgrid(np.arange(-10, 11), [0], np.arange(-10, 11), indexing="ij"), -1).reshape(-1, 3)
    pos = g * 2.6e-3 + [0, 0.01, 0]
    r = np.hypot(pos[:, 0], pos[:, 2])
    scene.add_particles(pos[(r > 0.008) & (r < 0.032)], radius=1e-3, material=mat)
    sim = scene.simulation(timestep=5.41e-6)
    sim.run(0.02)
    x = sim.positions
    assert np.all(np.hypot(x[:, 0], x[:, 2]) < 0.036) and np.all((x[:, 1] > 0) & (x[:, 1] < 0.065))
    overlap = sim.contact_statistics["max_overlap"] / 2e-3
    print(f"5000 RPM (tip 17 m/s): max overlap {overlap:.1%} of d in the last step")
    assert overlap < 0.5


def test_initially_overlapping_particles_warn():
    scene = dem.Scene(gravity=(0, 0, 0))
    scene.add_particles([[0, 0, 0], [1.5e-3, 0, 0]], radius=1e-3, material=dem.Material())
    with pytest.warns(RuntimeWarning, match=r"overlap initially .* particles 0 and 1, by 25.0%"):
        sim = scene.simulation(C=0.05)
    sim.step(200)
    assert np.linalg.norm(sim.positions[1] - sim.positions[0]) > 2e-3   # pushed apart, not exploded
    assert np.all(np.isfinite(sim.velocities))


def test_a_sphere_faster_than_half_its_radius_per_step_is_reported():
    """At 0.6 radius per step a sphere could cross a thin wall before its contact is resolved: the
    integrator stops with the particle, its speed and a time step to use."""
    mat = dem.Material(density=1750.0, restitution=0.5, friction=0.0)
    scene = dem.Scene(gravity=(0, 0, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_mesh(square_floor(0.02, 1), material=mat)
    m = dem.contact.sphere_mass(1e-3, 1750.0)
    dt = 0.1 * math.sqrt(m / 1e4)
    scene.add_particles([[0, 0.005, 0]], radius=1e-3, material=mat, velocities=[[0, -0.6e-3 / dt, 0]])
    sim = scene.simulation(timestep=dt)
    with pytest.raises(openmm.OpenMMException, match=r"particle 0 moves 0.6\d* of its radius per step .*tunnelling.*time step below"):
        sim.step(1)
    # a slower one is fine
    slow = dem.Scene(gravity=(0, 0, 0))
    slow.add_particles([[0, 0.005, 0]], radius=1e-3, material=mat, velocities=[[0, -0.4e-3 / dt, 0]])
    slow.simulation(timestep=dt).step(3)


def too_fast_in_one_call_and_a_step_per_call(make):
    """Two simulations from `make()` run until a step fails the too-fast check: one in a single call of
    step(1000), the other one step per call; both stop at the same time."""
    together, apart = make(), make()
    with pytest.raises(openmm.OpenMMException, match="of its radius per step"):
        together.step(1000)
    with pytest.raises(openmm.OpenMMException, match="of its radius per step"):
        for _ in range(1000):
            apart.step(1)
    assert together.time == apart.time
    return together, apart


def test_a_step_that_fails_its_check_mid_call_leaves_exactly_its_own_end_state():
    """step(n) takes the next step's first half kick in the same pass as a step's last one; when the end
    state of a step fails the check (here a sphere falling ever faster), that state is put back exactly,
    as if the steps had been taken one call at a time."""
    mat = dem.Material(density=1750.0, restitution=0.5, friction=0.0)
    m = dem.contact.sphere_mass(1e-3, 1750.0)
    dt = 0.1 * math.sqrt(m / 1e4)
    # reaches half a radius per step (the limit) after about 60 steps
    g = 0.5e-3 / dt / (60 * dt)

    def falling():
        scene = dem.Scene(gravity=(0, -g, 0))
        scene.add_particles([[0, 0.5, 0], [0.01, 0.5, 0]], radius=1e-3, material=mat)
        return scene.simulation(timestep=dt)

    together, apart = too_fast_in_one_call_and_a_step_per_call(falling)
    assert 50 < round(together.time / dt) < 70
    np.testing.assert_array_equal(together.positions, apart.positions)
    np.testing.assert_array_equal(together.velocities, apart.velocities)
    # and it goes on from there: a slower time step is the user's way out
    together.integrator.setStepSize(together.integrator.getStepSize() / 4)
    together.step(5)


@pytest.mark.parametrize("platform", ["Reference", "CPU"])
def test_a_failed_check_mid_call_puts_back_the_velocities_and_spins_of_touching_particles_exactly(platform):
    """As above, for a falling cluster whose particles touch, slide and spin when the first of them gets
    too fast.  A multi-step call keeps the state in the engine's row order and, when a step's end fails the
    check, recomputes that step's end velocities and spins from those before its second half kick: the
    forces and torques of the contacts must go into it as they went into the step, to the bit."""
    mat = dem.Material(density=1750.0, restitution=0.5, friction=0.5)
    m = dem.contact.sphere_mass(1e-3, 1750.0)
    dt = 0.1 * math.sqrt(m / 1e4)
    g = 0.5e-3 / dt / (60 * dt)
    rng = np.random.default_rng(7)
    lattice = np.stack(np.meshgrid(*[np.arange(4)] * 3, indexing="ij"), -1).reshape(-1, 3) * 2.1e-3
    # about 0.05 radius per step each way: many pairs collide within the call
    velocities = rng.uniform(-1, 1, lattice.shape) * 0.05e-3 / dt
    spins = rng.uniform(-1, 1, lattice.shape) * 0.05 / dt

    def falling():
        scene = dem.Scene(gravity=(0, -g, 0))
        scene.add_particles(lattice, radius=1e-3, material=mat, velocities=velocities, angular_velocities=spins)
        return scene.simulation(timestep=dt, platform=platform)

    together, apart = too_fast_in_one_call_and_a_step_per_call(falling)
    assert 20 < round(together.time / dt) < 70
    assert together.contact_statistics["pair_contacts"] > 0 and np.abs(together.torques).max() > 0
    for name in ("positions", "velocities", "angular_velocities", "torques"):
        np.testing.assert_array_equal(getattr(together, name), getattr(apart, name), err_msg=name)
