"""Particle-triangle contacts (finite wall method), moving meshes and the Mi-Pro bowl, on Reference."""
import math
import warnings

import numpy as np
import pytest
import trimesh

import openmmdem as dem
from helpers import leak_test_counts, leak_test_scene, square_floor, table1_drop
from openmmdem.geometry import MeshError

PHASES = np.arange(40) / 40.0


def sphere_on_mesh(mesh, centre, radius=1e-3, velocity=(0, 0, 0), material=None, gravity=(0, 0, 0), C=0.05,
                   motion=None, stiffness=1e4, wall=None, scene_kw=None):
    mat = material or dem.Material(density=1750.0, restitution=0.9, friction=0.0)
    scene = dem.Scene(stiffness=stiffness, gravity=gravity, **(scene_kw or {}))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # open test meshes
        scene.add_mesh(mesh, material=wall or mat, motion=motion)
    scene.add_particles([centre], radius=radius, material=mat, velocities=[velocity])
    m = dem.contact.sphere_mass(radius, mat.density)
    return scene.simulation(timestep=C * math.sqrt(m / stiffness))


def hexagon_fan(radius=0.01):
    """Six triangles around a vertex at the origin, in the plane y = 0, normals +y."""
    angles = np.arange(6) * np.pi / 3
    rim = np.column_stack([radius * np.cos(angles), np.zeros(6), radius * np.sin(angles)])
    vertices = np.vstack([[0, 0, 0], rim])
    faces = [[0, 1 + (k + 1) % 6, 1 + k] for k in range(6)]
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)


def big_triangle():
    return trimesh.Trimesh(vertices=[[-1, 0, -1], [1, 0, -1], [0, 0, 1]], faces=[[0, 2, 1]], process=False)


def wall_force(mesh, centre):
    sim = sphere_on_mesh(mesh, centre)
    f = sim.forces[0]
    s = sim.contact_statistics
    return f, s["wall_face_contacts"] + s["wall_edge_contacts"] + s["wall_vertex_contacts"]


def test_face_contact_is_k_delta_along_the_normal():
    f, n = wall_force(big_triangle(), [0.0, 0.95e-3, 0.0])
    assert n == 1
    np.testing.assert_allclose(f, [0, 1e4 * 0.05e-3, 0], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("mesh_name", ["seam", "vertex-of-six"])
def test_seams_and_shared_vertices_feel_like_one_plane(mesh_name):
    mesh = square_floor(0.02, n=1) if mesh_name == "seam" else hexagon_fan()
    reference = big_triangle()
    offsets = np.linspace(-0.3e-3, 0.3e-3, 13)
    for dx in offsets:
        for dz in offsets:
            # the square's diagonal seam passes through the origin, as does the fan's centre vertex
            c = [dx, 0.95e-3, dz]
            f, n = wall_force(mesh, c)
            f_ref, n_ref = wall_force(reference, c)
            assert n == n_ref == 1, (c, n)
            np.testing.assert_allclose(f, f_ref, rtol=1e-12, atol=1e-14)


def measured_wall_restitution(e, phase, C=0.05, damping="predicted"):
    mat = dem.Material(density=1750.0, restitution=e, friction=0.0)
    v = 0.2
    m = dem.contact.sphere_mass(1e-3, 1750.0)
    dt = C * math.sqrt(m / 1e4)
    y0 = 1e-3 + 20 * v * dt + phase * v * dt
    sim = sphere_on_mesh(square_floor(0.02, n=4), [1e-4, y0, 2e-4], material=mat, velocity=(0, -v, 0), C=C)
    sim.integrator.setDampingScheme(dem.DemIntegrator.DampingPredicted if damping == "predicted"
                                    else dem.DemIntegrator.DampingHalfStep)
    while sim.positions[0, 1] > 1e-3:
        sim.step(5)
    while sim.positions[0, 1] < 1e-3:
        sim.step(5)
    return sim.velocities[0, 1] / v


@pytest.mark.parametrize("e", [0.1, 0.5, 0.9])
def test_restitution_off_a_mesh_wall(e):
    values = np.array([measured_wall_restitution(e, p) for p in PHASES])
    errors = values / e - 1
    print(f"wall e={e}: mean error {errors.mean():+.3%}, worst phase {np.abs(errors).max():.3%}")
    assert abs(errors.mean()) < 0.005


def test_paper_drop_test_table1():
    """The paper's Fig. 4 set-up (Table 1): r = 1 mm, rho = 641 kg/m^3, k = 1e4 N/m, dt = 3.42e-6 s
    (C = 0.21 of sqrt(m/k)), dropped from 0.03 m.  e from the normal velocities before and after (Eq. 10)."""
    results = {e: table1_drop(e, square_floor(0.02, n=2), fall_to=1.2e-3) for e in (0.1, 0.5, 0.9)}
    print("Table 1 drop test (one drop each): " + ", ".join(f"e={e}: {v:.4f} ({v / e - 1:+.2%})" for e, v in results.items()))
    # At C = 0.21 the result depends on where in a step the contact starts and ends: a single drop lies
    # within the spread of the phase scan at that C (gravity changes the rebound by < 0.1 %).
    m = dem.contact.sphere_mass(1e-3, 641.0)
    C = 3.42e-6 / math.sqrt(m / 1e4)
    for e, v in results.items():
        scan = np.array([measured_wall_restitution(e, p, C=C) for p in np.arange(20) / 20])
        print(f"  e={e}: phase scan at C={C:.3f}: mean {scan.mean() / e - 1:+.2%}, "
              f"range {scan.min() / e - 1:+.2%} .. {scan.max() / e - 1:+.2%}")
        assert scan.min() - 0.002 * e <= v <= scan.max() + 0.002 * e


@pytest.mark.parametrize("cells", [1, 25])
def test_sliding_sphere_reaches_five_sevenths_on_a_fine_mesh(cells):
    mu, v0, r = 0.3, 0.3, 1e-3
    mat = dem.Material(density=1750.0, restitution=0.5, friction=mu)
    m = dem.contact.sphere_mass(r, 1750.0)
    y = r - m * 9.81 / 1e4    # resting overlap, so that it does not bounce
    sim = sphere_on_mesh(square_floor(0.1, n=cells), [-0.02, y, 0.0013], velocity=(v0, 0, 0), material=mat,
                         gravity=(0, -9.81, 0), C=0.1)
    t_roll = 2 * v0 / (7 * mu * 9.81)
    sim.run(1.5 * t_roll)
    v = sim.velocities[0]
    w = sim.angular_velocities[0]
    assert v[0] == pytest.approx(5 / 7 * v0, rel=0.01)
    assert -w[2] * r == pytest.approx(v[0], rel=0.01)      # rolling: no slip at the contact
    test_sliding_sphere_reaches_five_sevenths_on_a_fine_mesh.results[cells] = v[0]
    if len(test_sliding_sphere_reaches_five_sevenths_on_a_fine_mesh.results) == 2:
        a, b = test_sliding_sphere_reaches_five_sevenths_on_a_fine_mesh.results.values()
        assert a == pytest.approx(b, rel=1e-6)   # 50 triangles crossed or none: the same motion


test_sliding_sphere_reaches_five_sevenths_on_a_fine_mesh.results = {}


@pytest.mark.parametrize("wall_velocity", ["contact_point", "reference_point"])
def test_rotating_disc_carries_a_particle_and_the_angle_does_not_drift(wall_velocity):
    """With the wall's velocity taken at the contact point the particle is carried at omega x r.  The
    paper's choice, one velocity per element taken at its incentre, drags it at the incentre's speed:
    on this disc of 24 long triangles that is 1.7 times too fast (a coarse mesh needs the contact point)."""
    rpm = 30.0
    omega = 2 * math.pi * rpm / 60
    angles = np.linspace(0, 2 * math.pi, 25)[:-1]
    rim = np.column_stack([0.03 * np.cos(angles), np.zeros(24), 0.03 * np.sin(angles)])
    disc = trimesh.Trimesh(vertices=np.vstack([[0, 0, 0], rim]),
                           faces=[[0, 1 + (k + 1) % 24, 1 + k] for k in range(24)], process=False)
    # rolling resistance keeps the sphere from rolling over the disc (a free ball on a turntable circles
    # at 2/7 of its rate instead)
    mat = dem.Material(density=1750.0, restitution=0.5, friction=0.5, rolling_friction=1.0)
    r = 1e-3
    m = dem.contact.sphere_mass(r, 1750.0)
    sim = sphere_on_mesh(disc, [0.015, r - m * 9.81 / 1e4, 0.0], material=mat, gravity=(0, -9.81, 0), C=0.2,
                         motion=dem.Rotation(rpm=rpm),
                         scene_kw=dict(rolling_model="fixed_arm", wall_velocity=wall_velocity))
    n = sim.steps_for(0.3)
    sim.step(n)
    x, v = sim.positions[0], sim.velocities[0]
    if wall_velocity == "contact_point":
        expected = np.cross(dem.motion.angular_velocity_vector(rpm), x)
    else:   # the velocity of the incentre of the triangle it sits on
        # right-hand rule about +y: the disc's polar angles atan2(z, x) fall by the mesh angle
        k = int(np.floor(((np.arctan2(x[2], x[0]) + sim.mesh_angle(0)) % (2 * np.pi)) / (2 * np.pi / 24)))
        a, b = -sim.mesh_angle(0) + 2 * np.pi / 24 * k, -sim.mesh_angle(0) + 2 * np.pi / 24 * (k + 1)
        tri = np.array([[0, 0, 0], [0.03 * np.cos(a), 0, 0.03 * np.sin(a)], [0.03 * np.cos(b), 0, 0.03 * np.sin(b)]])
        side = [np.linalg.norm(tri[1] - tri[2]), np.linalg.norm(tri[2] - tri[0]), np.linalg.norm(tri[0] - tri[1])]
        incentre = (np.array(side)[:, None] * tri).sum(axis=0) / sum(side)
        expected = np.cross(dem.motion.angular_velocity_vector(rpm), incentre)
    np.testing.assert_allclose(v, expected, atol=0.02 * omega * 0.015)
    assert sim.mesh_angle(0) == pytest.approx(n * omega * sim.timestep, rel=1e-12)
    # right-hand rule: a positive rpm about +y carried the particle from +x towards -z
    assert -np.pi < np.arctan2(x[2], x[0]) < 0


def test_no_leaks_from_the_mipro_bowl_at_1000_rpm():
    scene, impeller = leak_test_scene()
    sim = scene.simulation(timestep=5.41e-6)
    sim.run(0.2)
    x = sim.positions
    outside, in_impeller = leak_test_counts(sim, impeller)
    print(f"{len(x)} particles after 0.2 s at 1000 RPM: {outside} outside the bowl, {in_impeller} inside the impeller; "
          f"max overlap {sim.contact_statistics['max_overlap'] / 2e-3:.2%} of d")
    assert outside == 0 and in_impeller == 0
    assert sim.mesh_angle(1) == pytest.approx(1000 / 60 * 2 * math.pi * sim.step_count * sim.timestep, rel=1e-12)


def test_bad_meshes_are_rejected():
    mat = dem.Material()
    scene = dem.Scene()
    good = big_triangle()
    with pytest.raises(MeshError):
        scene.add_mesh(trimesh.Trimesh(vertices=np.zeros((0, 3)), faces=np.zeros((0, 3), int), process=False), material=mat)
    with pytest.raises(MeshError):
        scene.add_mesh(trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [2, 0, 0]], faces=[[0, 1, 2]], process=False), material=mat)
    with pytest.raises(MeshError):
        scene.add_mesh(trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, np.nan], [0, 0, 1]], faces=[[0, 2, 1]], process=False), material=mat)
    flipped = square_floor(0.02, n=2)
    faces = flipped.faces.copy()
    faces[3] = faces[3][::-1]
    with pytest.raises(MeshError):
        scene.add_mesh(trimesh.Trimesh(vertices=flipped.vertices, faces=faces, process=False), material=mat)
    with pytest.raises(FileNotFoundError):
        scene.add_mesh("/no/such/bowl.stl", material=mat)
    with pytest.raises(TypeError):
        scene.add_mesh(good, material=mat, motion="spin")
