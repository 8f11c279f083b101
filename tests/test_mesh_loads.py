"""Loads the particles exert on the meshes (``Simulation.mesh_force``, ``mesh_torque``,
``mean_mesh_loads``): against the analytic spring and rolling couple of one contact, and against the
momentum balance of a stirred bed (the particles' linear and angular momentum change over a window
equals the impulse of gravity minus the meshes' reactions), which the torque code does not enter.
"""
import math
import os
import tempfile
import warnings

import numpy as np
import pytest

import openmmdem as dem
from openmmdem.geometry import mipro_scene_meshes
from openmmdem.study.fill import fill_block

from helpers import square_floor

R = 1e-3
K = 1e4


def _quiet(scene, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")    # open floor meshes, intended initial overlaps
        return scene.simulation(**kw)


def _sphere_on_floor(position, velocity=(0, 0, 0), spin=(0, 0, 0), friction=0.0, rolling=0.0,
                     rolling_model="contact_circle"):
    scene = dem.Scene(stiffness=K, gravity=(0, 0, 0), rolling_model=rolling_model)
    mat = dem.Material(density=1750.0, restitution=0.5, friction=friction, rolling_friction=rolling)
    scene.add_particles([position], radius=R, material=mat, velocities=[velocity], angular_velocities=[spin])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_mesh(square_floor(size=0.1), mat, name="floor")
    return _quiet(scene, C=0.05)


def test_a_sphere_pressed_on_a_static_triangle_gives_the_spring_reaction():
    """At rest with overlap delta, the floor feels -k delta along its normal, applied at the contact
    point: torque c x F about the world origin."""
    delta = 2e-5
    a, b = 0.012, -0.021
    sim = _sphere_on_floor((a, R - delta, b))
    f = sim.mesh_force(0)
    t = sim.mesh_torque(0)
    spring = K * delta
    np.testing.assert_allclose(f, [0.0, -spring, 0.0], rtol=0, atol=1e-12 * spring)
    np.testing.assert_allclose(t, np.cross([a, 0.0, b], [0.0, -spring, 0.0]), rtol=0, atol=1e-12 * spring * 0.03)
    # and it is minus the force on the sphere
    np.testing.assert_allclose(f, -sim.forces[0], rtol=1e-12, atol=0)


@pytest.mark.parametrize("model", ["contact_circle", "fixed_arm"])
def test_a_rolling_sphere_hands_its_rolling_couple_to_the_floor(model):
    """A sphere rolling without slip (no tangential force) on a frictionless floor, with rolling
    friction: the floor's torque is c x F plus the couple mu_r a F_n along the spin, the reaction of
    the couple that brakes the sphere (a the contact circle's radius, or r for the fixed arm)."""
    delta, mu_r, w = 2e-5, 0.05, 300.0
    c = np.array([0.004, 0.0, 0.007])
    spin = np.array([0.0, 0.0, w])
    v = (-w * (R - delta), 0.0, 0.0)       # contact point at rest: rolling
    sim = _sphere_on_floor(c + [0.0, R - delta, 0.0], v, spin, rolling=mu_r, rolling_model=model)
    fn = K * delta
    arm = math.sqrt(R**2 - (R - delta) ** 2) if model == "contact_circle" else R
    expected = np.cross(c, [0.0, -fn, 0.0]) + mu_r * arm * fn * spin / w
    np.testing.assert_allclose(sim.mesh_torque(0), expected, rtol=1e-10, atol=0)
    # the couple is really there: the sphere feels the opposite one (its torque about its centre)
    np.testing.assert_allclose(sim.torques[0], -mu_r * arm * fn * spin / w, rtol=1e-10)


def _stirred_bed(platform="Reference", threads=None, n=150, rpm=600.0):
    bowl, impeller = mipro_scene_meshes()
    scene = dem.Scene(stiffness=K)
    mat = dem.Material(density=1750.0, restitution=0.7, friction=0.3, rolling_friction=0.02)
    x = fill_block(n, R, seed=2)
    x[:, 1] -= x[:, 1].min() - 0.0185        # start just above the blades
    scene.add_particles(x, radius=R, material=mat, velocities=np.tile([0.0, -1.0, 0.0], (n, 1)))
    scene.add_mesh(bowl, mat, name="bowl")
    # the rotation axis through a point off the world origin: the torque's origin must be this point
    scene.add_mesh(impeller, mat, motion=dem.Rotation(rpm=rpm, origin=(0.0, 0.002, 0.0)), name="impeller")
    return _quiet(scene, platform=platform, threads=threads)


def _momenta(sim):
    m = sim.masses[:, None]
    x, v, w = sim.positions, sim.velocities, sim.angular_velocities
    inertia = 0.4 * sim.masses[:, None] * sim.radii[:, None] ** 2
    return (m * v).sum(axis=0), (m * np.cross(x, v)).sum(axis=0) + (inertia * w).sum(axis=0), (m * x).sum(axis=0)


def test_a_stirred_bed_changes_momentum_by_gravity_and_the_mesh_reactions():
    """Velocity Verlet kicks with the trapezoid of each step's forces, so over steps 1..N
    dP = dt (sum_k F_k - F_N/2 + F_0/2) + N dt M g exactly, F_k the total force on the particles at
    step k = minus the meshes' reactions (pair forces cancel); the same for the angular momentum about
    the world origin with the meshes' torques moved there and gravity's torque M X_cm(k) x g.  The
    step loads come from mean_mesh_loads over windows of 1, N-1 and 1 steps."""
    sim = _stirred_bed()
    sim.step(4000)                            # fallen onto the turning blades, flung about
    dt, g = sim.timestep, np.array([0.0, -9.81, 0.0])
    mass = sim.masses.sum()
    origins = np.zeros((2, 3))
    origins[1] = [0.0, 0.002, 0.0]

    def step_loads(steps, centres):
        # the mean loads over `steps` steps, reading the mass-weighted centre after each step
        sim.mean_mesh_loads(reset=True)
        for _ in range(steps):
            sim.step(1)
            centres.append(_momenta(sim)[2])
        means = sim.mean_mesh_loads(reset=True)
        assert means["steps"] == steps
        force = means["forces"].sum(axis=0)
        torque = (means["torques"] + np.cross(origins, means["forces"])).sum(axis=0)
        return force, torque

    first = []
    f0, t0 = step_loads(1, first)            # the loads of the window's first state, and its centre
    p0, l0, _ = _momenta(sim)
    centres = []
    n = 400
    f_mid, t_mid = step_loads(n - 1, centres)
    f_n, t_n = step_loads(1, centres)
    p1, l1, _ = _momenta(sim)
    # the meshes' reactions outweigh gravity in this window: the balance tests them
    assert np.linalg.norm(f_mid) > 3.0 * mass * 9.81

    # total contact force on the particles at step k = minus the reactions on the meshes
    sum_f = -((n - 1) * f_mid + f_n)
    impulse = dt * (sum_f - 0.5 * (-f_n) + 0.5 * (-f0)) + n * dt * mass * g
    centres = np.array(centres)                                   # m x summed, steps 1..N
    sum_gravity_torque = np.cross(centres, g).sum(axis=0)
    sum_t = -((n - 1) * t_mid + t_n) + sum_gravity_torque
    end_t = -t_n + np.cross(centres[-1], g)
    start_t = -t0 + np.cross(first[-1], g)
    angular_impulse = dt * (sum_t - 0.5 * end_t + 0.5 * start_t)
    dp, dl = p1 - p0, l1 - l0
    print(f"\n|dP| {np.linalg.norm(dp):.6e} N s, error {np.linalg.norm(dp - impulse):.3e}; "
          f"|dL| {np.linalg.norm(dl):.6e} N m s, error {np.linalg.norm(dl - angular_impulse):.3e}")
    scale_p = dt * np.abs((n - 1) * f_mid + f_n).max()
    scale_l = dt * np.abs((n - 1) * t_mid + t_n).max()
    np.testing.assert_allclose(dp, impulse, rtol=0, atol=1e-9 * scale_p)
    np.testing.assert_allclose(dl, angular_impulse, rtol=0, atol=1e-9 * scale_l)


def test_the_cpu_platform_gives_the_reference_loads():
    """One thread: the same sums in the same order, to the bit; two threads: the partial sums of each
    thread, reduced in thread order, equal to round-off (the trajectories agree over this short run)."""
    def run(platform, threads):
        sim = _stirred_bed(platform, threads)
        sim.step(3000)
        sim.mean_mesh_loads(reset=True)
        sim.step(20)
        means = sim.mean_mesh_loads(reset=False)
        return means, sim.mesh_force(1), sim.mesh_torque(1)

    ref, f_ref, t_ref = run("Reference", None)
    one, f_one, t_one = run("CPU", 1)
    two, f_two, t_two = run("CPU", 2)
    assert np.array_equal(one["forces"], ref["forces"]) and np.array_equal(one["torques"], ref["torques"])
    assert np.array_equal(f_one, f_ref) and np.array_equal(t_one, t_ref)
    assert ref["steps"] == two["steps"] == 20
    for key in ("forces", "torques"):
        scale = np.abs(ref[key]).max()
        assert scale > 0
        np.testing.assert_allclose(two[key], ref[key], rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(f_two, f_ref, rtol=0, atol=1e-9 * np.abs(f_ref).max())
    np.testing.assert_allclose(t_two, t_ref, rtol=0, atol=1e-9 * np.abs(t_ref).max())


def test_the_means_count_steps_only_and_survive_a_checkpoint():
    """Reading the current loads (an evaluation outside a step) adds nothing to the means; a checkpoint
    carries the sums, so a resumed run reports the same means as an uninterrupted one."""
    sim = _stirred_bed()
    sim.step(3000)
    sim.mean_mesh_loads(reset=True)
    sim.step(30)
    sim.mesh_force(1)
    sim.mesh_torque(0)
    path = os.path.join(tempfile.mkdtemp(), "loads.chk")
    sim.save_checkpoint(path)
    sim.step(30)
    straight = sim.mean_mesh_loads(reset=False)
    assert straight["steps"] == 60
    sim.load_checkpoint(path)
    assert sim.mean_mesh_loads(reset=False)["steps"] == 30
    sim.step(30)
    resumed = sim.mean_mesh_loads(reset=True)
    assert resumed["steps"] == 60
    assert np.array_equal(resumed["forces"], straight["forces"])
    assert np.array_equal(resumed["torques"], straight["torques"])
    empty = sim.mean_mesh_loads()
    assert empty["steps"] == 0 and np.all(np.isnan(empty["forces"])) and empty["forces"].shape == (2, 3)


def test_bad_mesh_indices_are_refused():
    sim = _sphere_on_floor((0.0, R, 0.0))
    for bad in (-1, 1):
        with pytest.raises(IndexError, match="out of range"):
            sim.mesh_force(bad)
        with pytest.raises(IndexError, match="out of range"):
            sim.mesh_torque(bad)
