"""The CPU platform's multithreaded DemForce/DemIntegrator kernels against the Reference ones (the oracle).

Measured here (2-core machine): CPU and Reference native forces and torques agree to ~1e-15 relative (the
same double-precision engine; two threads only reorder sums); the custom path on CPU carries the elastic
spring in a single-precision CustomNonbondedForce, whose total forces differ from the native path by
~1e-6 of the largest contact force in this scene (float positions: ~2 nm resolution at 30 mm).
"""
import os
import subprocess
import sys

import numpy as np
import pytest

import openmmdem as dem
from openmmdem.geometry import MIPRO_AXIS, mipro_scene_meshes

R = 1e-3
HERE = os.path.dirname(os.path.abspath(__file__))


def against_the_walls(n=200, seed=3):
    """Particles touching the impeller's blades, the bowl's wall and floor, and each other (SI)."""
    rng = np.random.default_rng(seed)
    bowl, impeller = mipro_scene_meshes()
    centres, normals = impeller.triangles_center, impeller.face_normals
    blade = np.flatnonzero((np.hypot(centres[:, 0], centres[:, 2]) > 0.008) & (centres[:, 1] < 0.017))
    picks = rng.choice(blade, n // 4, replace=False)
    x = [centres[picks] + normals[picks] * 0.9 * R]                       # on the blades
    a = rng.uniform(0, 2 * np.pi, n // 4)
    h = rng.uniform(0.003, 0.03, n // 4)
    x.append(np.column_stack([(0.036 - 0.9 * R) * np.cos(a), h, (0.036 - 0.9 * R) * np.sin(a)]))  # bowl wall
    a = rng.uniform(0, 2 * np.pi, n // 4)
    rr = rng.uniform(0.01, 0.03, n // 4)
    x.append(np.column_stack([rr * np.cos(a), np.full(n // 4, 0.9 * R), rr * np.sin(a)]))         # floor
    x = np.concatenate(x)
    # a neighbour for each of them, overlapping it by 2-8 % of a radius
    d = rng.normal(size=(n - len(x), 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    base = x[rng.choice(len(x), n - len(x), replace=False)]
    x = np.concatenate([x, base + d * R * rng.uniform(1.92, 1.98, (n - len(x), 1))])
    v = rng.normal(scale=0.1, size=x.shape)
    w = rng.normal(scale=100.0, size=x.shape)
    return x, v, w, bowl, impeller


def build(x, v, w, bowl, impeller, normal_force="native", friction=0.3, rolling=0.01, rpm=250.0, neighbor_list_factor=1.5):
    scene = dem.Scene(stiffness=1e4, normal_force=normal_force, neighbor_list_factor=neighbor_list_factor)
    mat = dem.Material(density=1750.0, restitution=0.9, friction=friction, rolling_friction=rolling)
    scene.add_particles(x, radius=R, material=mat, velocities=v, angular_velocities=w)
    scene.add_mesh(bowl, mat, name="bowl")
    scene.add_mesh(impeller, mat, motion=dem.Rotation(rpm=rpm, axis=MIPRO_AXIS), name="impeller")
    return scene


def simulation(scene, platform, threads=None, angle=0.3):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # initial overlaps are intended here
        # the particles touch the blades at ``angle``, set below: at angle 0 some are inside them
        sim = scene.simulation(timestep=5.41e-6, platform=platform, threads=threads, check_placement=False)
    sim.integrator.setMeshAngle(1, angle)
    return sim


def rel(a, b):
    return float(np.max(np.linalg.norm(a - b, axis=1)) / np.max(np.linalg.norm(a, axis=1)))


@pytest.fixture(scope="module")
def frozen():
    return against_the_walls()


def test_cpu_kernels_are_the_ones_running(frozen, tmp_path, monkeypatch):
    """The engine reports its thread count through its profile (OPENMMDEM_PROFILE): 2 on CPU, 1 on Reference."""
    import gc
    import json

    log = tmp_path / "profile.jsonl"
    monkeypatch.setenv("OPENMMDEM_PROFILE", str(log))
    for platform, threads in (("CPU", 2), ("Reference", None)):
        sim = simulation(build(*frozen), platform, threads=threads)
        sim.step(3)
        s = sim.contact_statistics
        assert s["pair_contacts"] > 30 and s["wall_face_contacts"] + s["wall_edge_contacts"] > 60
        del sim
        gc.collect()
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    assert [entry["threads"] for entry in lines] == [2, 1]


@pytest.mark.parametrize("threads", [1, 2])
def test_frozen_forces_and_torques_match_reference(frozen, threads):
    scene = build(*frozen)
    ref, cpu = simulation(scene, "Reference"), simulation(scene, "CPU", threads=threads)
    assert rel(ref.forces, cpu.forces) < 1e-6
    assert rel(ref.torques, cpu.torques) < 1e-6
    # in fact the same double-precision engine: round-off only
    assert rel(ref.forces, cpu.forces) < 1e-12 and rel(ref.torques, cpu.torques) < 1e-12


def test_one_and_two_threads_agree_to_round_off(frozen):
    scene = build(*frozen)
    one, two = simulation(scene, "CPU", threads=1), simulation(scene, "CPU", threads=2)
    assert rel(one.forces, two.forces) < 1e-13
    one.step(200)
    two.step(200)
    assert np.max(np.abs(one.positions - two.positions)) < 1e-12
    assert rel(one.angular_velocities, two.angular_velocities) < 1e-8


def test_more_threads_than_cores_agree_and_repeat_exactly(frozen):
    """Three threads on this 2-core machine (the workers spin, then sleep): the same trajectory as one thread
    to round-off, and bit for bit the same on a second run (the blocks are dealt to threads in a fixed way)."""
    scene = build(*frozen)
    one = simulation(scene, "CPU", threads=1)
    three = [simulation(scene, "CPU", threads=3) for _ in range(2)]
    for sim in [one] + three:
        sim.step(200)
    assert np.max(np.abs(one.positions - three[0].positions)) < 1e-12
    assert np.array_equal(three[0].positions, three[1].positions)
    assert np.array_equal(three[0].angular_velocities, three[1].angular_velocities)


@pytest.mark.parametrize("platform, threads", [("Reference", None), ("CPU", 2)])
def test_particles_far_away_leave_every_contact_in_place(frozen, platform, threads):
    """Two touching particles 1 km off and a lone one 1 km the other way stretch the cell grid to a few
    hundred metres per cell (it keeps O(N) cells): every contact near the impeller is still found, and
    the far pair feels its spring k*delta."""
    x, v, w, bowl, impeller = frozen
    delta = 0.05 * R
    far = np.array([[1000.0, 0.0, 0.0], [1000.0, 2 * R - delta, 0.0], [-1000.0, 500.0, 300.0]])
    near_only = simulation(build(x, v, w, bowl, impeller), platform, threads=threads)
    n = len(x)
    with_far = simulation(build(np.concatenate([x, far]), np.concatenate([v, np.zeros((3, 3))]),
                                np.concatenate([w, np.zeros((3, 3))]), bowl, impeller), platform, threads=threads)
    assert rel(near_only.forces, with_far.forces[:n]) < 1e-12
    assert rel(near_only.torques, with_far.torques[:n]) < 1e-12
    assert near_only.contact_statistics["pair_contacts"] + 1 == with_far.contact_statistics["pair_contacts"]
    spring = 1e4 * delta
    np.testing.assert_allclose(with_far.forces[n:n + 2, 1], [-spring, spring], rtol=1e-9)
    assert np.all(with_far.forces[n + 2] == 0.0)


@pytest.mark.parametrize("platform, threads", [("Reference", None), ("CPU", 2)])
def test_a_sparse_gas_in_a_huge_box_finds_its_one_contact(frozen, platform, threads):
    """300 particles scattered through a 100 m box (too sparse for cutoff-sized cells, so the cells grow)
    and one touching pair among them: one contact, its spring k*delta, nothing on the others."""
    _, _, _, bowl, impeller = frozen
    rng = np.random.default_rng(5)
    x = rng.uniform(-50.0, 50.0, (300, 3)) + np.array([0.0, 100.0, 0.0])   # well above the bowl
    delta = 0.03 * R
    x[1] = x[0] + np.array([0.0, 0.0, 2 * R - delta])
    sim = simulation(build(x, np.zeros_like(x), np.zeros_like(x), bowl, impeller), platform, threads=threads)
    forces = sim.forces   # (an evaluation; the statistics are those of the last one)
    assert sim.contact_statistics["pair_contacts"] == 1
    np.testing.assert_allclose(forces[:2, 2], [-1e4 * delta, 1e4 * delta], rtol=1e-9)
    assert np.all(forces[2:] == 0.0)


def test_trajectory_of_200_frictional_particles_follows_reference(frozen):
    """1,000 steps with a turning impeller: CPU (2 threads) stays within 1e-9 m (1e-6 radii) of Reference."""
    scene = build(*frozen)
    ref, cpu = simulation(scene, "Reference"), simulation(scene, "CPU", threads=2)
    ref.step(1000)
    cpu.step(1000)
    assert np.max(np.abs(ref.positions - cpu.positions)) < 1e-9
    assert rel(ref.velocities, cpu.velocities) < 1e-6
    assert ref.mesh_angle(1) == pytest.approx(cpu.mesh_angle(1), abs=1e-12)


def test_native_and_custom_normal_forces_agree_within_single_precision(frozen):
    """Frictionless, so that the difference is the elastic spring alone."""
    x, v, w, bowl, impeller = frozen
    native = simulation(build(x, v, w, bowl, impeller, "native", friction=0.0, rolling=0.0), "CPU", threads=2)
    custom = simulation(build(x, v, w, bowl, impeller, "custom", friction=0.0, rolling=0.0), "CPU", threads=2)
    ref_custom = simulation(build(x, v, w, bowl, impeller, "custom", friction=0.0, rolling=0.0), "Reference")
    f = native.forces
    assert rel(f, ref_custom.forces) < 1e-12        # double precision both: the same spring
    error = rel(f, custom.forces)                   # float positions and accumulation in the custom force
    assert 0.0 < error < 1e-4, error


def test_quick_benchmark_runs(tmp_path):
    out = subprocess.run([sys.executable, os.path.join(HERE, "..", "examples", "benchmark.py"), "--quick",
                          "--cache", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "particle" in out.stdout or "p-steps/s" in out.stdout
    rows = [line for line in out.stdout.splitlines() if line.startswith("mipro")]
    # two states (briefly stirred, and stirred longer as --stirred times it), five cases each
    assert len(rows) == 10 and any(" CPU " in r and " native " in r for r in rows)
    assert "stirred for 0.001 s" in out.stdout and "stirred for 0.003 s" in out.stdout
    tiles = [line for line in out.stdout.splitlines() if " particles: " in line and " ns " in line]
    # the bed alone, two copies in a row and 2 x 2 copies
    assert len(tiles) == 3 and "2000 particles" in tiles[1] and "4000 particles" in tiles[2]
    assert "x 1.00 (chunks 1.00, 1.00-1.00)" in tiles[0]
    models = [line for line in out.stdout.splitlines() if "cost x" in line and "(chunks " in line]
    assert len(models) == 3 and "cost x 1.00 (chunks 1.00, 1.00-1.00)" in models[0]


@pytest.mark.parametrize("platform,threads", [("Reference", None), ("CPU", 2)])
def test_steps_taken_one_call_at_a_time_equal_one_call(frozen, platform, threads):
    """Within one step(n) call the integrator fuses a step's last half kick with the next step's first;
    the trajectory must not depend on how the steps are grouped into calls (nor on a torque query)."""
    scene = build(*frozen)
    together, apart = simulation(scene, platform, threads), simulation(scene, platform, threads)
    together.step(60)
    for _ in range(60):
        apart.step(1)
    assert together.contact_statistics["pair_contacts"] > 0
    for a, b in [(together.positions, apart.positions), (together.velocities, apart.velocities),
                 (together.angular_velocities, apart.angular_velocities), (together.torques, apart.torques)]:
        np.testing.assert_array_equal(a, b)
    assert together.mesh_angle(1) == apart.mesh_angle(1)


@pytest.mark.parametrize("platform,threads,damping", [("Reference", None, "predicted"), ("CPU", 2, "predicted"),
                                                      ("CPU", 2, "half_step")])
def test_list_rebuilds_inside_one_call_equal_steps_one_call_at_a_time(frozen, platform, threads, damping, tmp_path,
                                                                     monkeypatch):
    """Within a call of several steps the state is kept in the engine's row order, and a list rebuild in the
    middle of the call renumbers the rows and permutes that state: the particles here move fast enough
    (v ~ 2 m/s) for several rebuilds in 150 steps, which must give the bits of 150 separate step(1) calls
    (those evaluate from OpenMM's particle order).  Between the steps of one call the engine also skips
    measuring the displacements while the integrator's bounds on the travel show that no list is due
    (the profile counts those evaluations): the step(1) calls always measure, so a wrong skip would show."""
    import gc
    import json
    import warnings

    x, v, w, bowl, impeller = frozen
    scene = build(x, 20.0 * v, w, bowl, impeller)

    def make():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            sim = scene.simulation(timestep=5.41e-6, platform=platform, threads=threads, damping=damping,
                                   check_placement=False)
        sim.integrator.setMeshAngle(1, 0.3)
        return sim

    profile = tmp_path / "profile.jsonl"
    monkeypatch.setenv("OPENMMDEM_PROFILE", str(profile))
    together = make()
    monkeypatch.delenv("OPENMMDEM_PROFILE")
    apart = make()
    together.step(1)   # the lists exist from here on: the next call runs in row order
    apart.step(1)
    before = together.contact_statistics["neighbor_list_builds"]
    together.step(150)
    for _ in range(150):
        apart.step(1)
    assert together.contact_statistics["neighbor_list_builds"] - before >= 2
    assert together.contact_statistics["pair_contacts"] > 0
    for a, b in [(together.positions, apart.positions), (together.velocities, apart.velocities),
                 (together.angular_velocities, apart.angular_velocities), (together.torques, apart.torques)]:
        np.testing.assert_array_equal(a, b)
    loads_together, loads_apart = together.mean_mesh_loads(), apart.mean_mesh_loads()
    np.testing.assert_array_equal(loads_together["forces"], loads_apart["forces"])
    np.testing.assert_array_equal(loads_together["torques"], loads_apart["torques"])
    del together
    gc.collect()
    counts = json.loads(profile.read_text().splitlines()[-1])
    assert 0 < counts["unmeasured"] < counts["evaluations"]


@pytest.mark.parametrize("platform,threads", [("Reference", None), ("CPU", 2)])
def test_impeller_turned_only_where_particles_reach_equals_turned_whole(platform, threads):
    """Between list builds the engine turns, at each step, only the impeller's triangles that a contact
    search can read: each particle's wall candidates, the triangles across their edges and those around
    their vertices.  With a skin so small that the lists are built at every step, every triangle is turned
    at every step.  The contacts found do not depend on the skin; a build renumbers the rows, which in a
    dense bed changes the order in which a particle's pair forces are summed, but these particles start
    apart and meet the blades and the floor one by one.  While the blades sweep into them, the two runs
    must agree bit for bit, wall contacts and loads included."""
    import warnings

    state = beside_the_blades()
    runs = []
    for factor in (1.5, 1.0001):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            runs.append(build(*state, neighbor_list_factor=factor).simulation(
                timestep=5.41e-6, platform=platform, threads=threads, check_placement=False))
    lazy, whole = runs

    def walls(s):
        return [s.contact_statistics[k] for k in ("wall_face_contacts", "wall_edge_contacts", "wall_vertex_contacts")]

    counts_lazy, counts_whole = [], []
    for _ in range(150):
        lazy.step(1)
        whole.step(1)
        counts_lazy.append(walls(lazy))
        counts_whole.append(walls(whole))
    assert counts_lazy == counts_whole
    assert sum(map(sum, counts_lazy[75:])) > 50   # the blades keep meeting particles
    assert lazy.contact_statistics["neighbor_list_builds"] < 10
    assert whole.contact_statistics["neighbor_list_builds"] > 140
    for a, b in [(lazy.positions, whole.positions), (lazy.velocities, whole.velocities),
                 (lazy.angular_velocities, whole.angular_velocities), (lazy.forces, whole.forces),
                 (lazy.torques, whole.torques)]:
        np.testing.assert_array_equal(a, b)
    for key in ("forces", "torques"):
        a, b = lazy.mean_mesh_loads()[key], whole.mean_mesh_loads()[key]
        if threads is None:
            np.testing.assert_array_equal(a, b)
        else:
            # the threads' shares of the wall loop follow the lists, and so the skin: the loads on a mesh are
            # the same contacts' forces summed in another order
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.max(np.abs(a)))


def beside_the_blades(n=80, seed=5):
    """Particles a little way off the impeller's blades (up to 0.3 mm) and falling onto the bowl's floor from
    up to 0.5 mm above it, apart from each other and from every triangle (SI): the turning blades reach the
    first one after another, the others land within 200 steps."""
    import trimesh

    rng = np.random.default_rng(seed)
    bowl, impeller = mipro_scene_meshes()
    centres, normals = impeller.triangles_center, impeller.face_normals
    blade = np.flatnonzero((np.hypot(centres[:, 0], centres[:, 2]) > 0.008) & (centres[:, 1] < 0.017))
    picks = rng.choice(blade, n, replace=False)
    a, rr = rng.uniform(0, 2 * np.pi, n // 2), rng.uniform(0.01, 0.03, n // 2)
    x = np.concatenate([centres[picks] + normals[picks] * (R + rng.uniform(0.0, 0.3e-3, (n, 1))),
                        np.column_stack([rr * np.cos(a), R + rng.uniform(0.15e-3, 0.5e-3, n // 2), rr * np.sin(a)])])
    v = rng.normal(scale=0.02, size=x.shape)
    v[n:, 1] = -rng.uniform(0.3, 0.6, n // 2)
    clear = np.minimum(np.abs(trimesh.proximity.signed_distance(impeller, x)),
                       np.abs(trimesh.proximity.signed_distance(bowl, x))) >= R
    keep = []
    for k in np.flatnonzero(clear):
        if all(np.linalg.norm(x[k] - x[j]) > 2.05 * R for j in keep):
            keep.append(k)
    return x[keep], v[keep], rng.normal(scale=10.0, size=(len(keep), 3)), bowl, impeller


@pytest.mark.parametrize("platform,threads", [("Reference", None), ("CPU", 2)])
def test_near_wall_lists_remade_as_the_impeller_turns_miss_no_contact(platform, threads, tmp_path, monkeypatch):
    """The wall loop reads, per particle, only the wall candidates within a small skin of touching, a list the
    particle remakes once its own travel plus the impeller's turn could have used that skin up.  A checkpoint
    loaded before every step makes every particle remake its list at every step, as if there were none.  Here
    the blades sweep into particles that wait beside them (their tips cross that skin in about twenty steps,
    the pair list's in about two hundred): the two runs must agree bit for bit, wall contacts and loads on
    the meshes included, while the uninterrupted one remakes far fewer lists."""
    import gc
    import json
    import warnings

    scene = build(*beside_the_blades())
    profile = tmp_path / "profile.jsonl"
    monkeypatch.setenv("OPENMMDEM_PROFILE", str(profile))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        kept, remade = (scene.simulation(timestep=5.41e-6, platform=platform, threads=threads, check_placement=False)
                        for _ in range(2))
    monkeypatch.delenv("OPENMMDEM_PROFILE")

    def walls(s):
        return [s.contact_statistics[k] for k in ("wall_face_contacts", "wall_edge_contacts", "wall_vertex_contacts")]

    counts_kept, counts_remade = [], []
    for _ in range(200):
        kept.step(1)
        counts_kept.append(walls(kept))
        remade.context.loadCheckpoint(remade.context.createCheckpoint())
        remade.step(1)
        counts_remade.append(walls(remade))
    assert counts_kept == counts_remade
    assert sum(map(sum, counts_kept[100:])) > 100   # the blades keep meeting particles
    for a, b in [(kept.positions, remade.positions), (kept.velocities, remade.velocities),
                 (kept.angular_velocities, remade.angular_velocities), (kept.forces, remade.forces)]:
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(kept.mean_mesh_loads()["torques"], remade.mean_mesh_loads()["torques"])
    assert kept.contact_statistics["neighbor_list_builds"] < 10
    del kept, remade
    gc.collect()
    remakes = sorted(json.loads(line)["near_wall_remakes"] for line in profile.read_text().splitlines())
    assert len(remakes) == 2 and 0 < remakes[0] < 0.3 * remakes[1]
