"""Small scenes shared by the physics tests (SI units)."""
import math

import numpy as np
import trimesh

import openmmdem as dem


def two_sphere_collision(restitution, density2=1750.0, friction=0.0, C=0.05, phase=0.0, v_rel=0.2,
                         tangential=0.0, damping="predicted", radius=1e-3, stiffness=1e4, normal_force="custom"):
    """Two spheres approaching along x (and sliding along y); returns (sim, m1, m2, dt).

    ``phase`` in [0, 1) shifts the initial gap by that fraction of one step's travel, so that the
    contact starts at a different point within a step.
    """
    a = dem.Material(density=1750.0, restitution=restitution, friction=friction)
    b = dem.Material(density=density2, restitution=restitution, friction=friction)
    scene = dem.Scene(stiffness=stiffness, gravity=(0, 0, 0), normal_force=normal_force)
    m1 = dem.contact.sphere_mass(radius, 1750.0)
    m2 = dem.contact.sphere_mass(radius, density2)
    mstar = m1 * m2 / (m1 + m2)
    dt = C * math.sqrt(mstar / stiffness)
    gap = 0.05 * radius + phase * v_rel * dt
    # centre-of-mass frame: momenta +p and -p
    v1 = v_rel * m2 / (m1 + m2)
    v2 = -v_rel * m1 / (m1 + m2)
    u1 = tangential * m2 / (m1 + m2)
    u2 = -tangential * m1 / (m1 + m2)
    # offset along y so that the spheres meet head-on although they also slide past each other
    t_meet = gap / v_rel
    scene.add_particles([[-radius - gap / 2, -u1 * t_meet, 0]], radius=radius, material=a, velocities=[[v1, u1, 0]])
    scene.add_particles([[radius + gap / 2, -u2 * t_meet, 0]], radius=radius, material=b, velocities=[[v2, u2, 0]])
    if a is not b:
        scene.set_pair(a, b, restitution=restitution, friction=friction)
    sim = scene.simulation(timestep=dt, damping=damping)
    return sim, m1, m2, dt


def run_until_separated(sim, separation_check, chunk=20, max_steps=200000):
    """Step until the contact has started and ended; returns the number of steps taken."""
    touched = False
    steps = 0
    while steps < max_steps:
        sim.step(chunk)
        steps += chunk
        apart = separation_check(sim)
        if not apart:
            touched = True
        elif touched:
            return steps
    raise RuntimeError("contact did not end")


def pair_apart(sim):
    x = sim.positions
    return np.linalg.norm(x[1] - x[0]) > sim.radii[0] + sim.radii[1]


def square_floor(size=0.1, n=1, y=0.0):
    """A flat square floor of 2*n*n triangles in the plane y (normal +y), centred on the origin."""
    s = np.linspace(-size / 2, size / 2, n + 1)
    xx, zz = np.meshgrid(s, s, indexing="ij")
    vertices = np.column_stack([xx.ravel(), np.full(xx.size, y), zz.ravel()])
    faces = []
    for i in range(n):
        for j in range(n):
            a, b, c, d = i * (n + 1) + j, (i + 1) * (n + 1) + j, (i + 1) * (n + 1) + j + 1, i * (n + 1) + j + 1
            faces += [[a, d, c], [a, c, b]]
    return trimesh.Trimesh(vertices=vertices, faces=np.array(faces), process=False)


def table1_drop(restitution, floor, fall_to=1.5e-3):
    """The paper's Table 1 drop (r = 1 mm, rho = 641, k = 1e4 N/m, dt = 3.42e-6 s, from 0.03 m) onto
    ``floor``; returns -v_after / v_before of the first contact (Eq. 10)."""
    import warnings

    mat = dem.Material(density=641.0, restitution=restitution, friction=0.0)
    scene = dem.Scene(stiffness=1e4, gravity=(0, -9.81, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_mesh(floor, material=mat)
    scene.add_particles([[1e-4, 0.03, 2e-4]], radius=1e-3, material=mat)
    sim = scene.simulation(timestep=3.42e-6)
    sim.step(int(math.sqrt(2 * (0.03 - fall_to) / 9.81) / 3.42e-6))
    while sim.positions[0, 1] > 1e-3:
        v_in = sim.velocities[0, 1]
        sim.step(1)
    while sim.positions[0, 1] < 1e-3:
        sim.step(1)
    return -sim.velocities[0, 1] / v_in


def leak_test_scene():
    """The leak test's scene: 200 particles in the Mi-Pro bowl, the impeller at 1,000 RPM.

    Returns
    -------
    scene : openmmdem.Scene
    impeller : trimesh.Trimesh
        The impeller at angle 0 (m), for `leak_test_counts`.
    """
    from openmmdem.geometry import MIPRO_AXIS, mipro_bowl, mipro_impeller

    mat = dem.Material(density=1750.0, restitution=0.9, friction=0.3)
    scene = dem.Scene(normal_force="native")
    scene.add_mesh(mipro_bowl(), material=mat, name="bowl")
    impeller = mipro_impeller()
    scene.add_mesh(impeller, material=mat, motion=dem.Rotation(rpm=1000.0, axis=MIPRO_AXIS), name="impeller")
    rng = np.random.default_rng(1)
    g = np.stack(np.meshgrid(np.arange(-12, 13), [0, 1], np.arange(-12, 13), indexing="ij"), -1).reshape(-1, 3)
    pos = g * [2.5e-3, 2.5e-3, 2.5e-3] + [0, 0.02, 0] + rng.uniform(-2e-4, 2e-4, g.shape)
    r = np.hypot(pos[:, 0], pos[:, 2])
    scene.add_particles(pos[(r > 0.008) & (r < 0.033)][:200], radius=1e-3, material=mat)
    return scene, impeller


def inside_bowl(x, radius=0.036, height=0.065):
    """Whether each centre ``x`` ((N, 3) m) is inside the Mi-Pro bowl's cylinder."""
    r = np.hypot(x[:, 0], x[:, 2])
    return (r < radius) & (x[:, 1] > 0) & (x[:, 1] < height)


def leak_test_counts(sim, impeller):
    """How many particles of `leak_test_scene`'s run are outside the bowl and inside the turned impeller.

    Returns
    -------
    outside, in_impeller : int
    """
    x = sim.positions
    turned = impeller.copy().apply_transform(trimesh.transformations.rotation_matrix(-sim.mesh_angle(1), [0, 1, 0]))
    return int((~inside_bowl(x)).sum()), int((trimesh.proximity.signed_distance(turned, x) > 0).sum())
