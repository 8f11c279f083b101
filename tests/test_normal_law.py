"""A user's normal law (``Scene(normal_law=...)``), evaluated inside the engine's pair and wall passes: the
built-in Hertz-Mindlin normal force written as an expression reproduces the built-in law."""
import warnings

import numpy as np
import pytest
import trimesh

import openmmdem as dem

# the built-in Hertz-Mindlin normal force (elastic + dashpot), in SI, as a user writes it
HERTZ_MINDLIN = "4/3*E*sqrt(R)*delta^1.5 - 2*sqrt(5/6)*beta*sqrt(2*E*sqrt(R*delta)*m)*ddelta"


def _material(restitution=0.5, friction=0.3, rolling=0.0):
    return dem.Material(density=2500.0, restitution=restitution, friction=friction, rolling_friction=rolling,
                        youngs_modulus=1e7, poisson_ratio=0.3, name="glass")


def _two_body(law, dt=2e-7):
    mat = _material(friction=0.0)
    scene = dem.Scene(contact_model="hertz_mindlin", gravity=(0, 0, 0), normal_law=law)
    r = 1e-3
    scene.add_particles([[-r - 1e-6, 0, 0], [r + 1e-6, 0, 0]], r, mat, velocities=[[0.25, 0, 0], [-0.25, 0, 0]])
    sim = scene.simulation(timestep=dt, impact_speed=0.5)
    overlaps = []
    for _ in range(1600):
        sim.step(1)
        x = sim.positions
        overlaps.append(2 * r - (x[1, 0] - x[0, 0]))
    d = np.array(overlaps)
    inside = np.flatnonzero(d > 0)
    a, b = inside[0], inside[-1]
    duration = (b + d[b] / (d[b] - d[b + 1]) - (a - 1) - (-d[a - 1]) / (d[a] - d[a - 1])) * dt
    restitution = (sim.velocities[1, 0] - sim.velocities[0, 0]) / 0.5
    return duration, restitution, d.max(), b + 1 < len(d)


def test_an_expression_of_the_built_in_law_reproduces_a_two_body_impact():
    built_in = _two_body(None)
    custom = _two_body(HERTZ_MINDLIN)
    assert built_in[3] and custom[3]           # both contacts ended within the run
    print(f"\nbuilt-in: duration {built_in[0]:.9e} s, e {built_in[1]:.9f}, max overlap {built_in[2]:.9e} m")
    print(f"custom:   duration {custom[0]:.9e} s, e {custom[1]:.9f}, max overlap {custom[2]:.9e} m")
    for a, b in zip(built_in[:3], custom[:3]):
        assert b == pytest.approx(a, rel=1e-9)


def _bed(law, platform="Reference"):
    """27 spheres thrown down into a box, friction and rolling friction on (Hertz-Mindlin)."""
    mat = _material(rolling=0.05)
    scene = dem.Scene(contact_model="hertz_mindlin", normal_law=law)
    box = trimesh.creation.box(extents=[7.5e-3, 0.02, 7.5e-3]).apply_translation([0, 0.01, 0])
    scene.add_mesh(box, mat, check=False)
    rng = np.random.default_rng(4)
    grid = np.array([(a, b, c) for b in range(3) for a in range(3) for c in range(3)], float)
    x = (grid - [1, 0, 1]) * 2.1e-3 + [0, 1.05e-3, 0] + rng.uniform(-5e-5, 5e-5, grid.shape)
    v = np.tile([0.0, -0.3, 0.0], (len(x), 1)) + rng.uniform(-0.05, 0.05, grid.shape)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_particles(x, 1e-3, mat, velocities=v)
    return scene.simulation(platform=platform)


def test_an_expression_of_the_built_in_law_reproduces_a_bed_for_1000_steps():
    """To 1e-9 relative over the first 1,000 steps (later, round-off differences grow chaotically, as they
    do between any two builds of a bed)."""
    a, b = _bed(None), _bed(HERTZ_MINDLIN)
    x0 = a.positions
    pairs = walls = 0
    for _ in range(10):
        a.step(100)
        b.step(100)
        pairs = max(pairs, a.contact_statistics["pair_contacts"])
        walls = max(walls, a.contact_statistics["wall_face_contacts"])
    assert pairs >= 5 and walls >= 3   # (sampled every 100 steps)
    moved = np.abs(a.positions - x0).max()
    dx = np.abs(a.positions - b.positions).max() / moved
    dv = np.abs(a.velocities - b.velocities).max() / np.abs(a.velocities).max()
    dw = np.abs(a.angular_velocities - b.angular_velocities).max() / np.abs(a.angular_velocities).max()
    print(f"\nup to {pairs} pair and {walls} wall contacts; after 1000 steps: positions {dx:.2e}, velocities {dv:.2e}, spins {dw:.2e} (relative)")
    assert max(dx, dv, dw) < 1e-9
