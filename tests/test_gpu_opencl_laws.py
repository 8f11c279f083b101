"""A user's normal law, liquid bridges and fixed particles on the GPU kernels (OpenCL; PoCL in CI),
against the Reference platform.

Tolerances, as in test_gpu_opencl.py: the kernels evaluate every contact in double precision (the laws
of ContactLawSource.h, the user's expression as double-precision code) and sum forces in 64-bit fixed
point; positions are OpenMM's mixed-precision posq + posqCorrection (about 48 bits).  Forces read through
the DEM kernels (``Simulation.forces``) then agree with Reference to about 1e-12 of their scale, and
trajectories of small scenes to about 1e-10 over a few hundred steps.

Cost on PoCL (two shared cores): about 15 s for the whole file; every scene but the wet Mi-Pro bed (300
particles, 150 steps) has at most 27 particles.
"""
import math
import warnings

import numpy as np
import openmm
import pytest
import trimesh
from scipy.integrate import quad

import openmmdem as dem
from helpers import square_floor
from test_gpu_opencl import GPU, _WHY

pytestmark = pytest.mark.skipif(_WHY is not None, reason=str(_WHY))

R = 1e-3                 # m
GAMMA = 0.072            # N/m, water
DENSITY = 2500.0
# the built-in Hertz-Mindlin normal force (elastic + dashpot), in SI, as a user writes it
HERTZ_MINDLIN = "4/3*E*sqrt(R)*delta^1.5 - 2*sqrt(5/6)*beta*sqrt(2*E*sqrt(R*delta)*m)*ddelta"


def relative(a, b):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(np.asarray(b))), 1e-300)


def _state(sim):
    return dict(x=sim.positions, v=sim.velocities, w=sim.angular_velocities)


def _set_state(sim, state):
    sim.positions = state["x"]
    sim.velocities = state["v"]
    sim.angular_velocities = state["w"]


# ------------------------------------------------------------------ a user's normal law

def _glass(restitution=0.5, friction=0.3, rolling=0.0):
    return dem.Material(density=DENSITY, restitution=restitution, friction=friction, rolling_friction=rolling,
                        youngs_modulus=1e7, poisson_ratio=0.3, name="glass")


def _bed(law, platform):
    """27 spheres thrown down into a box (pairs and walls), Hertz-Mindlin with friction and rolling friction,
    the normal force built in (law None) or the user's expression."""
    mat = _glass(rolling=0.05)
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


_PACKED = {}


def _packed_state():
    """The bed after 100 Reference steps, at its first impacts: pair and wall contacts, spinning spheres."""
    if not _PACKED:
        sim = _bed(HERTZ_MINDLIN, "Reference")
        sim.step(100)
        _PACKED.update(_state(sim))
    return _PACKED


def test_a_custom_normal_law_gives_reference_forces_and_torques_on_a_frozen_bed():
    """Fresh contexts (no tangential history) set to one state: the forces and torques of every pair and
    wall contact, the user's law evaluated as generated device code."""
    state = _packed_state()
    sims = {}
    for platform in ("Reference", GPU):
        sims[platform] = _bed(HERTZ_MINDLIN, platform)
        _set_state(sims[platform], state)
    ref, gpu = sims["Reference"], sims[GPU]
    forces = {p: sims[p].forces for p in sims}     # an evaluation; the statistics are its own
    stats = ref.contact_statistics
    assert stats["pair_contacts"] >= 5 and stats["wall_face_contacts"] >= 3
    for key in ("pair_contacts", "wall_face_contacts", "wall_edge_contacts", "wall_vertex_contacts"):
        assert gpu.contact_statistics[key] == stats[key], key
    print(f"\n{stats['pair_contacts']} pair and {stats['wall_face_contacts']} wall contacts: forces "
          f"{relative(forces[GPU], forces['Reference']):.1e}, torques {relative(gpu.torques, ref.torques):.1e} (relative)")
    # the state set on the GPU is rounded to mixed precision's 48 bits (3.5e-9 nm at 1e6 nm): about 1e-12 of
    # an overlap of 1e4 nm, more of the dashpots' velocity terms
    assert relative(forces[GPU], forces["Reference"]) < 1e-11
    assert relative(gpu.torques, ref.torques) < 1e-11


def test_a_custom_normal_law_follows_the_reference_trajectory_and_equals_the_built_in_law_on_the_gpu():
    """300 steps of the bed from its packed state, with springs made and carried across list rebuilds:
    the user's law on the GPU against the same law on Reference, and against the GPU's built-in law."""
    runs = {}
    for name, law, platform in (("reference", HERTZ_MINDLIN, "Reference"), ("custom", HERTZ_MINDLIN, GPU),
                                ("built-in", None, GPU)):
        sim = _bed(law, platform)
        _set_state(sim, _packed_state())
        sim.step(300)
        runs[name] = sim
    ref = _state(runs["reference"])
    for name in ("custom", "built-in"):
        got = _state(runs[name])
        d = {k: relative(got[k], ref[k]) for k in got}
        print(f"\n{name} on {GPU} against the law on Reference after 300 steps: " +
              ", ".join(f"{k} {v:.1e}" for k, v in d.items()))
        for k in d:
            assert d[k] < 1e-9, (name, k)
    assert runs["custom"].contact_statistics["pair_contacts"] == runs["reference"].contact_statistics["pair_contacts"]
    a, b = runs["custom"].contact_statistics["dissipated_energy"], runs["reference"].contact_statistics["dissipated_energy"]
    for key in ("tangential_damping", "sliding", "rolling"):
        assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-300), key


def _two_body(law, platform, dt=2e-7):
    """A head-on impact of two glass spheres at 0.5 m/s: duration, restitution and largest overlap."""
    mat = _glass(friction=0.0)
    scene = dem.Scene(contact_model="hertz_mindlin", gravity=(0, 0, 0), normal_law=law)
    scene.add_particles([[-R - 1e-6, 0, 0], [R + 1e-6, 0, 0]], R, mat, velocities=[[0.25, 0, 0], [-0.25, 0, 0]])
    sim = scene.simulation(timestep=dt, impact_speed=0.5, platform=platform)
    overlaps = []
    for _ in range(1600):
        sim.step(1)
        x = sim.positions
        overlaps.append(2 * R - (x[1, 0] - x[0, 0]))
    d = np.array(overlaps)
    inside = np.flatnonzero(d > 0)
    a, b = inside[0], inside[-1]
    assert b + 1 < len(d)     # the contact ended within the run
    duration = (b + d[b] / (d[b] - d[b + 1]) - (a - 1) - (-d[a - 1]) / (d[a] - d[a - 1])) * dt
    return duration, (sim.velocities[1, 0] - sim.velocities[0, 0]) / 0.5, d.max()


def test_a_custom_normal_law_reproduces_a_two_body_impact_on_the_gpu():
    ref = _two_body(HERTZ_MINDLIN, "Reference")
    custom = _two_body(HERTZ_MINDLIN, GPU)
    built_in = _two_body(None, GPU)
    print(f"\nReference, user's law: duration {ref[0]:.9e} s, e {ref[1]:.9f}, max overlap {ref[2]:.9e} m")
    print(f"{GPU}, user's law:    duration {custom[0]:.9e} s, e {custom[1]:.9f}, max overlap {custom[2]:.9e} m")
    print(f"{GPU}, built-in law:  duration {built_in[0]:.9e} s, e {built_in[1]:.9f}, max overlap {built_in[2]:.9e} m")
    for a, b, c in zip(ref, custom, built_in):
        assert b == pytest.approx(a, rel=1e-9)
        assert c == pytest.approx(b, rel=1e-9)


def test_a_custom_normal_law_that_gives_nan_is_a_clear_error_on_the_gpu():
    mat = _glass(friction=0.0)
    scene = dem.Scene(contact_model="hertz_mindlin", gravity=(0, 0, 0), normal_law="sqrt(-delta)")
    scene.add_particles([[-R + 1e-6, 0, 0], [R - 1e-6, 0, 0]], R, mat)
    sim = scene.simulation(timestep=1e-7, platform=GPU)
    with pytest.raises(openmm.OpenMMException, match="normal law .*sqrt.*gave NaN at a contact: delta = [0-9.e+]+, ddelta"):
        sim.step(1)     # (the message names the contact's inputs, as on the CPU)


# ------------------------------------------------------------------ liquid bridges

def willett(S, R_star, V, gamma, theta):
    """Willett's simple closed form, written out independently of the package: R = 2 R*, F at contact
    for S <= 0, and 0 beyond Lian's rupture distance (1 + theta/2) V^(1/3)."""
    if S > (1.0 + theta / 2.0) * V ** (1.0 / 3.0):
        return 0.0
    S_hat = max(S, 0.0) / 2.0 * math.sqrt(2.0 * R_star / V)
    return 2.0 * math.pi * (2.0 * R_star) * gamma * math.cos(theta) / (1.0 + 2.1 * S_hat + 10.0 * S_hat ** 2)


def _place_pair(sim, S):
    sim.positions = np.array([[-R - S / 2, 0, 0], [R + S / 2, 0, 0]])
    sim.velocities = np.zeros((2, 3))
    return sim.forces[0, 0]    # on the left sphere: + x is towards the other


def test_two_spheres_pulled_apart_follow_willetts_law_and_break_at_the_rupture_distance_on_the_gpu():
    V, theta = 1e-2 * R ** 3, math.radians(20)
    Sc = (1 + theta / 2) * V ** (1 / 3)
    mat = dem.Material(density=DENSITY, restitution=0.5, friction=0.3, liquid_bridge=dem.LiquidBridge(V, GAMMA, theta))
    scene = dem.Scene(gravity=(0, 0, 0))
    scene.add_particles([[-R + 1e-8, 0, 0], [R - 1e-8, 0, 0]], R, mat)
    sim = scene.simulation(platform=GPU)
    sim.step(1)                 # the touch forms the bridge
    assert sim.contact_statistics["liquid_bridges"] == 1
    worst = 0.0
    for fraction in (0.0, 0.01, 0.1, 0.3, 0.5, 0.9, 1 - 1e-9):
        S = fraction * Sc
        got, want = _place_pair(sim, S), willett(S, R / 2, V, GAMMA, theta)
        worst = max(worst, abs(got / want - 1))
    print(f"\nS_c = {Sc:.6e} m: largest relative difference from the closed form {worst:.1e}")
    assert worst < 1e-9
    assert _place_pair(sim, (1 + 1e-9) * Sc) == 0.0
    sim.step(1)                 # a step beyond S_c breaks it for good
    assert _place_pair(sim, 0.5 * Sc) == 0.0
    assert sim.contact_statistics["liquid_bridges"] == 0
    sim.positions = np.array([[-R + 1e-8, 0, 0], [R - 1e-8, 0, 0]])
    sim.step(1)                 # ... until the spheres touch again
    assert _place_pair(sim, 0.5 * Sc) == pytest.approx(willett(0.5 * Sc, R / 2, V, GAMMA, theta), rel=1e-9)


def _pull_off(platform):
    """Two spheres leave a touch at opposite velocities with a list skin (0.04 r) shorter than S_c (0.22 r):
    the kinetic energy lost, the capillary work counted, the list builds, the bridges at the end, and the
    integral of the law from contact to S_c."""
    V = 1e-2 * R ** 3
    Sc = V ** (1 / 3)
    work = quad(lambda S: willett(S, R / 2, V, GAMMA, 0.0), 0.0, Sc, epsabs=0, epsrel=1e-12)[0]
    mat = dem.Material(density=DENSITY, restitution=0.5, friction=0.0, liquid_bridge=dem.LiquidBridge(V, GAMMA, 0.0))
    scene = dem.Scene(gravity=(0, 0, 0), neighbor_list_factor=1.02)
    scene.add_particles([[-R + 1e-9, 0, 0], [R - 1e-9, 0, 0]], R, mat)
    sim = scene.simulation(platform=platform, timestep=1e-6)
    sim.step(1)
    sim.positions = np.array([[-R, 0, 0], [R, 0, 0]])
    v = 1.2 * math.sqrt(work / dem.contact.sphere_mass(R, DENSITY))    # enough to escape
    sim.velocities = np.array([[-v, 0, 0], [v, 0, 0]])
    before = sim.kinetic_energy
    for _ in range(100):      # (about 20 x 100 steps)
        if np.linalg.norm(sim.positions[1] - sim.positions[0]) - 2 * R > 1.5 * Sc:
            break
        sim.step(100)
    stats = sim.contact_statistics
    return (before - sim.kinetic_energy, stats["dissipated_energy"]["capillary"], stats["neighbor_list_builds"],
            stats["liquid_bridges"], work)


def test_the_pull_off_work_and_the_bridge_across_list_rebuilds_match_reference():
    ref, gpu = _pull_off("Reference"), _pull_off(GPU)
    print(f"\nReference: kinetic energy lost {ref[0]:.9e} J, capillary work {ref[1]:.9e} J, list builds {ref[2]}")
    print(f"{GPU}:    kinetic energy lost {gpu[0]:.9e} J, capillary work {gpu[1]:.9e} J, list builds {gpu[2]}")
    assert ref[3] == gpu[3] == 0           # broken at the end
    assert gpu[2] > 3                      # the bridge lived across list rebuilds
    assert gpu[0] == pytest.approx(ref[0], rel=1e-9)
    assert gpu[1] == pytest.approx(ref[1], rel=1e-9)
    assert gpu[0] == pytest.approx(gpu[4], rel=2e-3)   # the energy lost is the integral of the law
    assert gpu[1] == pytest.approx(gpu[4], rel=2e-3)


def _hanging(platform, ratio, fixed_sphere=False):
    """A wet sphere with m g = ratio x the capillary contact force, hanging under a ceiling of two
    triangles (normal -y) or under a fixed sphere."""
    V, g = 1e-3 * R ** 3, 9.81
    pull = (2 if fixed_sphere else 4) * math.pi * R * GAMMA
    m = ratio * pull / g
    mat = dem.Material(density=m / (4 / 3 * math.pi * R ** 3), restitution=0.3, friction=0.3,
                       liquid_bridge=dem.LiquidBridge(V, GAMMA, 0.0))
    scene = dem.Scene(gravity=(0, -g, 0))
    if fixed_sphere:
        scene.add_particles([[0, 0, 0]], R, mat, fixed=True)
        scene.add_particles([[0, -2 * R + 1e-7, 0]], R, mat)
    else:
        ceiling = square_floor(0.02, n=1)
        ceiling.faces = ceiling.faces[:, ::-1]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scene.add_mesh(ceiling, dem.Material(density=1000.0, restitution=0.3, friction=0.3))
        scene.add_particles([[0.0, -R + 1e-7, 0.0013]], R, mat)
    return scene.simulation(platform=platform), m * g


@pytest.mark.parametrize("ratio, holds", [(0.8, True), (1.2, False)])
def test_a_sphere_hangs_under_a_ceiling_triangle_as_on_reference(ratio, holds):
    """0.015 s (about 1,500 steps): held by its bridge at 0.8 of the pull, falling away at 1.2."""
    runs = {p: _hanging(p, ratio)[0] for p in ("Reference", GPU)}
    for sim in runs.values():
        sim.run(0.015)
    ref, gpu = runs["Reference"], runs[GPU]
    gap = -R - gpu.positions[0, 1]
    print(f"\nm g / F_cap = {ratio}: gap {gap:.3e} m on {GPU}, {-R - ref.positions[0, 1]:.3e} m on Reference")
    assert gpu.contact_statistics["liquid_bridges"] == ref.contact_statistics["liquid_bridges"] == (1 if holds else 0)
    assert (gap < 0) == holds
    np.testing.assert_allclose(gpu.positions, ref.positions, rtol=0, atol=1e-12 * 0.02)
    np.testing.assert_allclose(gpu.velocities, ref.velocities, rtol=1e-9, atol=1e-12)   # m/s (held: about 0)


def _wet_bed(platform, precision="mixed"):
    """27 wet spheres dropped onto a floor (friction, rolling friction, bridges with viscosity, also with the floor)."""
    bridge = dem.LiquidBridge(1e-2 * R ** 3, GAMMA, math.radians(10), viscosity=1e-3)
    mat = dem.Material(density=DENSITY, restitution=0.5, friction=0.3, rolling_friction=0.05, liquid_bridge=bridge)
    scene = dem.Scene(gravity=(0, -9.81, 0), neighbor_list_factor=1.1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_mesh(square_floor(0.02, n=4), mat)
    rng = np.random.default_rng(3)
    grid = np.array([(a, b, c) for b in range(3) for a in range(3) for c in range(3)], float)
    scene.add_particles((grid - [1, 0, 1]) * 2.05e-3 + [0, 1.2e-3, 0] + rng.uniform(-2e-4, 2e-4, grid.shape), R, mat)
    return scene.simulation(platform=platform, C=0.1, properties={"Precision": precision} if platform == GPU else None)


@pytest.mark.parametrize("precision", ["mixed", "double"])
def test_a_wet_bed_follows_the_reference_trajectory(precision):
    """400 steps: bridges formed at touches, held across gaps and list rebuilds, with the floor too."""
    runs = {p: _wet_bed(p, precision) for p in ("Reference", GPU)}
    most = dict(pair_contacts=0, wall_face_contacts=0)
    across = 0    # bridges across a gap (sampled every 50 steps)
    for _ in range(8):
        for sim in runs.values():
            sim.step(50)
        ref, gpu = runs["Reference"], runs[GPU]
        s, t = ref.contact_statistics, gpu.contact_statistics
        for key in ("liquid_bridges", "pair_contacts", "wall_face_contacts", "wall_edge_contacts", "wall_vertex_contacts"):
            assert t[key] == s[key], key
        for key in most:
            most[key] = max(most[key], s[key])
        across = max(across, s["liquid_bridges"] - s["pair_contacts"] - s["wall_face_contacts"])
    print(f"\n{precision}: up to {most['pair_contacts']} pair and {most['wall_face_contacts']} wall contacts and "
          f"{across} bridges across a gap; {s['neighbor_list_builds']} list builds; after 400 steps "
          + ", ".join(f"{k} {relative(_state(gpu)[k], _state(ref)[k]):.1e}" for k in ("x", "v", "w")))
    assert most["pair_contacts"] > 0 and most["wall_face_contacts"] > 0 and across > 0
    for k in ("x", "v", "w"):
        assert relative(_state(gpu)[k], _state(ref)[k]) < 1e-9, k
    for key in ("capillary", "liquid_viscous", "normal_damping", "tangential_damping", "sliding", "rolling"):
        assert t["dissipated_energy"][key] == pytest.approx(s["dissipated_energy"][key], rel=1e-8, abs=1e-300), key


def test_a_checkpoint_with_live_bridges_continues_exactly_on_the_gpu():
    a = _wet_bed(GPU)
    a.step(250)
    assert a.contact_statistics["liquid_bridges"] > 0
    data = a.context.createCheckpoint()
    a.step(150)
    b = _wet_bed(GPU)
    b.step(3)          # another state, overwritten by the checkpoint
    b.context.loadCheckpoint(data)
    for _ in range(3):
        b.step(50)
    for key in ("x", "v", "w"):
        np.testing.assert_array_equal(_state(b)[key], _state(a)[key])
    assert b.contact_statistics["dissipated_energy"] == a.contact_statistics["dissipated_energy"]
    assert b.contact_statistics["liquid_bridges"] == a.contact_statistics["liquid_bridges"]


# ------------------------------------------------------------------ fixed particles

@pytest.mark.parametrize("ratio, holds", [(0.8, True), (1.2, False)])
def test_a_sphere_hangs_under_a_fixed_sphere_as_on_reference(ratio, holds):
    runs = {}
    for platform in ("Reference", GPU):
        runs[platform], weight = _hanging(platform, ratio, fixed_sphere=True)
        runs[platform].run(0.015)
    ref, gpu = runs["Reference"], runs[GPU]
    assert np.all(gpu.positions[0] == 0.0) and np.all(gpu.velocities[0] == 0.0)     # it never moves
    assert np.all(gpu.angular_velocities[0] == 0.0)
    assert gpu.contact_statistics["liquid_bridges"] == ref.contact_statistics["liquid_bridges"] == (1 if holds else 0)
    np.testing.assert_allclose(gpu.positions, ref.positions, rtol=0, atol=1e-12 * 0.02)
    if holds:   # the fixed sphere takes the hanging one's weight
        assert gpu.forces[0, 1] == pytest.approx(-weight, rel=1e-3)
        assert relative(gpu.forces, ref.forces) < 1e-9


def test_a_sphere_bounces_off_a_fixed_sphere_with_the_restitution_of_a_wall_on_the_gpu():
    """m* is the moving sphere's mass (a fixed sphere is infinitely heavy): the dashpot returns e."""
    e = 0.5
    mat = dem.Material(density=DENSITY, restitution=e, friction=0.0)
    scene = dem.Scene(gravity=(0, 0, 0))
    scene.add_particles([[0, 0, 0]], R, mat, fixed=True)
    scene.add_particles([[2.1 * R, 0, 0]], R, mat, velocities=[[-0.2, 0, 0]])
    sims = {p: scene.simulation(platform=p, C=0.02) for p in ("Reference", GPU)}
    for sim in sims.values():
        sim.run(0.005)
    gpu = sims[GPU]
    print(f"\nrebound on {GPU} {gpu.velocities[1, 0]:.6f} m/s from 0.2 m/s (Reference {sims['Reference'].velocities[1, 0]:.6f})")
    assert gpu.velocities[1, 0] == pytest.approx(e * 0.2, rel=2e-3)
    assert gpu.velocities[1, 0] == pytest.approx(sims["Reference"].velocities[1, 0], rel=1e-9)
    assert np.all(gpu.positions[0] == 0.0)


def test_spheres_falling_onto_a_bed_of_fixed_spheres_follow_the_reference_trajectory():
    """A rough floor of 9 fixed spheres pressed into each other (their contacts are never evaluated: they
    cannot move) and 9 spheres thrown onto it with friction and rolling friction (500 steps of 3.2 us)."""
    mat = dem.Material(density=DENSITY, restitution=0.5, friction=0.3, rolling_friction=0.05)
    scene = dem.Scene(gravity=(0, -9.81, 0))
    grid = np.array([(a, 0.0, c) for a in range(3) for c in range(3)])
    scene.add_particles((grid - [1, 0, 1]) * 1.99 * R, R, mat, fixed=True)
    rng = np.random.default_rng(5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_particles((grid - [1, 0, 1]) * 2.2 * R + [0.5 * R, 2.3 * R, 0.3 * R] + rng.uniform(-1e-4, 1e-4, grid.shape),
                            R, mat, velocities=rng.uniform(-0.02, 0.02, grid.shape) + [0, -0.3, 0])
    sims = {p: scene.simulation(platform=p) for p in ("Reference", GPU)}
    most = 0
    for _ in range(10):
        for sim in sims.values():
            sim.step(50)
        ref, gpu = sims["Reference"], sims[GPU]
        assert gpu.contact_statistics["pair_contacts"] == ref.contact_statistics["pair_contacts"]
        most = max(most, ref.contact_statistics["pair_contacts"])
    print(f"\nup to {most} pair contacts; after 500 steps: "
          + ", ".join(f"{k} {relative(_state(gpu)[k], _state(ref)[k]):.1e}" for k in ("x", "v", "w")))
    assert most >= 3     # (sampled every 50 steps)
    np.testing.assert_array_equal(gpu.positions[:9], ref.positions[:9])    # the fixed ones, to the bit
    assert np.all(gpu.velocities[:9] == 0.0) and np.all(gpu.angular_velocities[:9] == 0.0)
    for k in ("x", "v", "w"):
        assert relative(_state(gpu)[k], _state(ref)[k]) < 1e-9, k
    assert relative(gpu.forces, ref.forces) < 1e-9     # the fixed ones take the falling ones' loads


def test_a_wet_stirred_mipro_bed_follows_the_reference_trajectory():
    """300 wet granules of the quick preset (water bridges of 1e-11 m^3, with each other and with the bowl
    and the impeller) settled for 0.1 s on the CPU platform, then 150 steps with the impeller at 250 RPM
    from that state on Reference and on the GPU kernels: bridges formed at touches on a turning mesh,
    passed between its elements and held across gaps.  About 4 s in all."""
    import dataclasses
    from openmmdem.study.presets import preset
    from openmmdem.study.procedure import build_scene
    params = dataclasses.replace(preset("quick"), n_particles=300, bridge_volume=1e-11)
    sim = build_scene(params).simulation(timestep=params.timestep, platform="CPU", damping=params.damping)
    sim.run(0.1)
    state = (sim.positions, sim.velocities, sim.angular_velocities)
    runs = {}
    for platform in ("Reference", GPU):
        s = build_scene(params).simulation(timestep=params.timestep, platform=platform, damping=params.damping)
        s.positions, s.velocities, s.angular_velocities = state
        s.set_rpm(1, 250.0)
        s.step(150)
        runs[platform] = s
    ref, gpu = runs["Reference"], runs[GPU]
    a, b = ref.contact_statistics, gpu.contact_statistics
    walls = a["wall_face_contacts"] + a["wall_edge_contacts"] + a["wall_vertex_contacts"]
    print(f"\n{a['liquid_bridges']} bridges, {a['pair_contacts']} pair and {walls} wall contacts after 150 steps; "
          + ", ".join(f"{k} {relative(_state(gpu)[k], _state(ref)[k]):.1e}" for k in ("x", "v", "w")))
    assert a["liquid_bridges"] > a["pair_contacts"] + walls > 0     # bridges across gaps too
    for key in ("liquid_bridges", "pair_contacts", "wall_face_contacts", "wall_edge_contacts", "wall_vertex_contacts"):
        assert b[key] == a[key], key
    for k in ("x", "v", "w"):
        assert relative(_state(gpu)[k], _state(ref)[k]) < 1e-9, k
    for m in (0, 1):
        np.testing.assert_allclose(gpu.mesh_force(m), ref.mesh_force(m), rtol=0, atol=1e-9 * np.abs(ref.mesh_force(m)).max())
    assert b["dissipated_energy"]["capillary"] == pytest.approx(a["dissipated_energy"]["capillary"], rel=1e-8)
