"""The GPU kernels (OpenMM's common compute layer) on the OpenCL platform, against the Reference platform.

Where no OpenCL device exists these tests are skipped; in CI, PoCL (OpenCL on the CPU) provides one.

Tolerances: the GPU kernels evaluate every contact in double precision (ContactLawSource.h, as on the
CPU) and sum forces and torques in 64-bit fixed point; positions are OpenMM's mixed-precision pair
posq + posqCorrection (about 48 bits).  So trajectories agree with Reference to about 1e-12 of their
scale over the few hundred steps here.  State.getForces() on OpenCL in mixed precision is OpenMM's single-
precision force array: forces read through it agree to 1e-6 of the largest force, torques (read through
the DEM kernels) to 1e-12.
"""
import math
import os

import numpy as np
import openmm
import pytest

import openmmdem as dem
from openmmdem import DemForce, DemIntegrator


# The GPU platform under test: OpenCL (PoCL in CI); examples/gpu_device_check.sh runs the same tests on CUDA.
GPU = os.environ.get("OPENMMDEM_TEST_GPU_PLATFORM", "OpenCL")


def _opencl_device():
    """None when the GPU platform can run a Context here, else why not."""
    if GPU not in dem.KERNEL_PLATFORMS:
        return f"openmmdem was built without the {GPU} kernels, or OpenMM has no {GPU} platform"
    try:
        system = openmm.System()
        system.addParticle(1.0)
        openmm.Context(system, openmm.VerletIntegrator(0.001), openmm.Platform.getPlatformByName(GPU))
    except Exception as exc:   # no device, no driver
        return f"no {GPU} device: {str(exc).strip()}"
    return None


_WHY = _opencl_device()
pytestmark = pytest.mark.skipif(_WHY is not None, reason=str(_WHY))

MIXED = {"Precision": "mixed"}
R = 1e6            # nm (1 mm)
MASS = 4e15        # Da; with the stiffness below: contact period about 1e7 ps, forces below 1e9 kJ/mol/nm
STIFFNESS = 6.0e2  # kJ/mol/nm^2
DT = 5e5           # ps: about 20 steps per contact


def cluster(platform, n_side=4, friction=0.3, rolling=0.05, hertz=False, fixed_arm=False, seed=1, properties=None,
            damping=DemIntegrator.DampingPredicted, state=None):
    """A compressing cluster of n_side^3 polydisperse spheres of two materials, spinning, under gravity;
    with `state` (positions, velocities, spins), set to that state instead."""
    rng = np.random.default_rng(seed)
    system = openmm.System()
    force = DemForce(STIFFNESS)
    a = force.addMaterial(0.8, friction, rolling)
    b = force.addMaterial(0.6, 0.5 * friction, rolling)
    if hertz:
        force.setContactModel(DemForce.ContactHertzMindlin)
        force.setMaterialElasticity(a, 1e-3, 0.3)
        force.setMaterialElasticity(b, 2e-3, 0.25)
    if fixed_arm:
        force.setRollingModel(DemForce.RollingFixedArm)
    force.setNeighborListFactor(1.05)   # a thin skin, so that the list is rebuilt within a few hundred steps
    positions = []
    for i in range(n_side):
        for j in range(n_side):
            for k in range(n_side):
                r = R * (0.9 + 0.1 * rng.random())
                system.addParticle(MASS * (r / R) ** 3)
                force.addParticle(r, int(rng.integers(2)))
                positions.append(np.array([i, j, k]) * 2.0 * R + rng.normal(0, 0.01 * R, 3))
    system.addForce(force)
    positions = np.array(positions)
    integrator = DemIntegrator(DT, 0, -9.81e-15, 0)
    integrator.setDampingScheme(damping)
    context = openmm.Context(system, integrator, openmm.Platform.getPlatformByName(platform), properties or {})
    context.setPositions(positions)
    centre = positions.mean(axis=0)
    context.setVelocities(-(positions - centre) * 3e-9 + rng.normal(0, 2e-5, positions.shape))
    integrator.setAngularVelocitiesFlat(rng.normal(0, 2e-10, positions.size))
    if state is not None:
        context.setPositions(state[0])
        context.setVelocities(state[1])
        integrator.setAngularVelocitiesFlat(np.ravel(state[2]))
    return context, integrator, force


_COMPRESSED = {}


def compressed(**kw):
    """The cluster's state at its densest (about 70 contacts), from a Reference run."""
    key = tuple(sorted(kw.items()))
    if key not in _COMPRESSED:
        context, integrator, force = cluster("Reference", **kw)
        integrator.step(30)
        s = snapshot(context, integrator, force)
        _COMPRESSED[key] = (s["x"], s["v"], s["w"])
    return _COMPRESSED[key]


def snapshot(context, integrator, force):
    st = context.getState(getPositions=True, getVelocities=True, getForces=True, getEnergy=True)
    return dict(x=st.getPositions(asNumpy=True)._value, v=st.getVelocities(asNumpy=True)._value,
                f=st.getForces(asNumpy=True)._value, e=st.getPotentialEnergy()._value,
                t=np.array(force.getTorquesFlat(context)).reshape(-1, 3),
                w=np.array(integrator.getAngularVelocitiesFlat()).reshape(-1, 3))


def relative(a, b):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(np.asarray(b))), 1e-300)


def test_the_gpu_kernels_are_loaded():
    assert GPU in dem.KERNEL_PLATFORMS
    assert GPU in dem.simulation.SUPPORTED_PLATFORMS


@pytest.mark.parametrize("model", ["linear", "hertz_fixed_arm"])
def test_forces_and_torques_on_a_frozen_configuration_match_reference(model):
    kw = dict(hertz=model != "linear", fixed_arm=model != "linear")
    state = compressed(**kw)
    ref = snapshot(*cluster("Reference", state=state, **kw))
    gpu = snapshot(*cluster(GPU, properties=MIXED, state=state, **kw))
    assert np.count_nonzero(np.abs(ref["f"]).sum(axis=1)) > 30   # contacts do exist
    assert relative(gpu["f"], ref["f"]) < 1e-6                   # OpenMM's single-precision State forces
    assert relative(gpu["t"], ref["t"]) < 1e-12
    assert gpu["e"] == pytest.approx(ref["e"], rel=1e-12)


@pytest.mark.parametrize("precision", ["mixed", "double"])
def test_a_short_trajectory_matches_reference(precision):
    """30 steps from the densest state: contacts made and broken, springs carried across list rebuilds."""
    runs = {}
    for platform in ("Reference", GPU):
        context, integrator, force = cluster(platform, properties={"Precision": precision} if platform == GPU else None,
                                             state=compressed())
        integrator.step(30)
        runs[platform] = snapshot(context, integrator, force), force.getContactStatistics(context)
    (ref, sref), (gpu, sgpu) = runs["Reference"], runs[GPU]
    assert sref.neighborListBuilds >= 3 and sref.pairContacts > 20
    assert sgpu.pairContacts == sref.pairContacts
    for key in ("x", "v", "w", "t"):
        assert relative(gpu[key], ref[key]) < 1e-10, key
    for name in ("dissipatedNormalDamping", "dissipatedTangentialDamping", "dissipatedSliding", "dissipatedRolling"):
        assert getattr(sgpu, name) == pytest.approx(getattr(sref, name), rel=1e-9, abs=1e-300), name
    assert sgpu.maxOverlap == pytest.approx(sref.maxOverlap, rel=1e-9)


def test_steps_in_one_call_equal_single_steps_exactly():
    a = cluster(GPU, properties=MIXED)
    b = cluster(GPU, properties=MIXED)
    a[1].step(40)
    for _ in range(40):
        b[1].step(1)
    sa, sb = snapshot(*a), snapshot(*b)
    for key in ("x", "v", "w", "t"):
        np.testing.assert_array_equal(sa[key], sb[key])


def test_checkpoint_round_trip_continues_exactly():
    context, integrator, force = cluster(GPU, properties=MIXED)
    integrator.step(60)
    saved = context.createCheckpoint()
    integrator.step(90)
    straight = snapshot(context, integrator, force)
    stats = force.getContactStatistics(context)
    other = cluster(GPU, properties=MIXED, state=compressed())   # another state, overwritten by the checkpoint
    other[0].loadCheckpoint(saved)
    other[1].step(90)
    resumed = snapshot(*other)
    for key in ("x", "v", "w", "t"):
        np.testing.assert_array_equal(resumed[key], straight[key])
    again = other[2].getContactStatistics(other[0])
    assert again.neighborListBuilds == stats.neighborListBuilds
    assert again.dissipatedNormalDamping == stats.dissipatedNormalDamping


def test_a_reference_checkpoint_is_refused_with_a_clear_error():
    ref = cluster("Reference")
    gpu = cluster(GPU, properties=MIXED)
    with pytest.raises(openmm.OpenMMException, match="[Pp]latform"):
        gpu[0].loadCheckpoint(ref[0].createCheckpoint())


def _restitution(context, integrator, e, phase, m, v_rel=2e-4):
    """Head-on collision of two equal spheres; the measured coefficient of restitution."""
    mstar = 0.5 * m
    gap = 0.05 * R + phase * v_rel * DT
    context.setPositions([[-R - gap / 2, 0, 0], [R + gap / 2, 0, 0]])
    context.setVelocities([[v_rel / 2, 0, 0], [-v_rel / 2, 0, 0]])
    integrator.setAngularVelocitiesFlat([0.0] * 6)
    touched = False
    for _ in range(2000):
        integrator.step(10)
        x = context.getState(getPositions=True).getPositions(asNumpy=True)._value
        apart = np.linalg.norm(x[1] - x[0]) > 2 * R
        touched |= not apart
        if touched and apart:
            v = context.getState(getVelocities=True).getVelocities(asNumpy=True)._value
            return -(v[1, 0] - v[0, 0]) / (-v_rel)
    raise RuntimeError("the contact did not end")


@pytest.mark.parametrize("platform", ["Reference", GPU])
def test_restitution_matches_the_requested_value_averaged_over_contact_phases(platform):
    """Phase-averaged over 40 contact phases at C = dt / sqrt(m*/k) = 0.05, as on Reference."""
    e = 0.5
    m = MASS
    k = STIFFNESS
    dt = 0.05 * math.sqrt(0.5 * m / k)
    system = openmm.System()
    force = DemForce(k)
    force.addMaterial(e, 0.0, 0.0)
    for _ in range(2):
        system.addParticle(m)
        force.addParticle(R, 0)
    system.addForce(force)
    integrator = DemIntegrator(dt)
    context = openmm.Context(system, integrator, openmm.Platform.getPlatformByName(platform),
                             MIXED if platform == GPU else {})
    global DT
    saved, DT = DT, dt
    try:
        values = np.array([_restitution(context, integrator, e, p, m) for p in np.arange(40) / 40.0])
    finally:
        DT = saved
    assert abs((values / e - 1.0).mean()) < 0.005


def test_unsupported_scenes_are_clear_errors():
    def context_with(setup, properties=MIXED):
        system = openmm.System()
        force = DemForce(STIFFNESS)
        force.addMaterial(0.5, 0.3, 0.0)
        for i in range(2):
            system.addParticle(MASS)
            force.addParticle(R, 0)
        setup(system, force)
        system.addForce(force)
        return openmm.Context(system, DemIntegrator(DT), openmm.Platform.getPlatformByName(GPU), properties)

    with pytest.raises(openmm.OpenMMException, match="Precision 'mixed' or 'double'"):
        context_with(lambda s, f: None, {"Precision": "single"})
    with pytest.raises(openmm.OpenMMException, match="only force"):
        context_with(lambda s, f: s.addForce(openmm.CustomExternalForce("0")))


def test_forces_beyond_the_range_of_openmms_gpu_force_buffer_come_from_the_dem_kernels():
    """Millimetre granules at k = 1e4 N/m push with about 1e11 kJ/mol/nm, beyond the +-2.1e9 that OpenMM's
    fixed-point GPU force buffer holds: State.getForces() says so, DemForce.getContactForces() and
    Simulation.forces give them."""
    scene = dem.Scene(gravity=(0, -9.81, 0), stiffness=1e4)
    material = dem.Material(density=1750.0, restitution=0.5, friction=0.3)
    scene.add_particles([[0, 0.0, 0], [0, 1.95e-3, 0], [2.0e-3, 0.4e-3, 0]], radius=1e-3, material=material)
    sims = {p: scene.simulation(timestep=1e-6, platform=p) for p in ("Reference", GPU)}
    ref, gpu = sims["Reference"].forces, sims[GPU].forces
    assert np.abs(ref).max() * 6.02214076e11 > 1e10       # N -> kJ/mol/nm: beyond the buffer's range
    assert relative(gpu, ref) < 1e-12
    with pytest.raises(openmm.OpenMMException, match="range of the GPU platform's force buffer"):
        sims[GPU].context.getState(getForces=True)


def test_simulation_runs_on_opencl_in_mixed_precision():
    scene = dem.Scene(gravity=(0, -9.81, 0))
    material = dem.Material(density=1750.0, restitution=0.5, friction=0.3)
    scene.add_particles([[0, 0.0, 0], [0, 2.05e-3, 0]], radius=1e-3, material=material)
    sim = scene.simulation(timestep=1e-5, platform=GPU)
    assert sim.context.getPlatform().getPropertyValue(sim.context, "Precision") == "mixed"
    ref = scene.simulation(timestep=1e-5, platform="Reference")
    sim.step(200)
    ref.step(200)
    np.testing.assert_allclose(sim.positions, ref.positions, rtol=0, atol=1e-12 * 2e-3)


# ------------------------------------------------------------------ triangle-mesh walls

def _pyramid(W=20 * R, H=10 * R):
    """A square pyramid (convex edges and apex), normals out."""
    v = np.array([[-W, 0, -W], [W, 0, -W], [W, 0, W], [-W, 0, W], [0, H, 0]])
    return v, [[0, 4, 1], [1, 4, 2], [2, 4, 3], [3, 4, 0]]


def _fan(centre, radius=8 * R):
    """Six triangles around a vertex in a horizontal plane (normals +y): seams and a shared vertex."""
    a = np.arange(6) * np.pi / 3
    rim = np.column_stack([radius * np.cos(a), np.zeros(6), radius * np.sin(a)]) + centre
    return np.vstack([centre, rim]), [[0, 1 + (k + 1) % 6, 1 + k] for k in range(6)]


FAN_CENTRE = np.array([0.0, 0.0, 60 * R])


def _wall_centres():
    W, H = 20 * R, 10 * R
    n = np.array([1.0, 2.0, 0.0]) / np.sqrt(5.0)        # normal of the +x face
    en = np.array([1.0, 1.0, 1.0]) / np.sqrt(3.0)
    return np.array([[0, H + 0.999 * R, 0],                                 # the apex: a vertex contact
                     np.array([W / 2, H / 2, 0.3 * W]) + 0.999 * R * n,     # a face
                     np.array([W / 2, H / 2, W / 2]) + 0.999 * R * en,      # a convex edge
                     np.array([-W / 2, H / 2, -0.3 * W]) + 0.999 * R * np.array([-1.0, 2.0, 0.0]) / np.sqrt(5.0),
                     FAN_CENTRE + [0, 0.999 * R, 0],                        # the fan's shared vertex (one plane)
                     FAN_CENTRE + [4 * R * np.cos(np.pi / 3), 0.999 * R, 4 * R * np.sin(np.pi / 3)]])   # a seam


def wall_scene(platform, rpm=30.0, properties=None, friction=0.3, rolling=0.05):
    """Spheres on a turning pyramid (faces, convex edges, the apex) and on a static fan (seams, a shared
    vertex), with friction and rolling friction; the walls' velocity taken at the contact point."""
    system = openmm.System()
    force = DemForce(STIFFNESS)
    mat = force.addMaterial(0.7, friction, rolling)
    v, f = _pyramid()
    force.addMeshFlat(np.ravel(v).tolist(), np.ravel(f).astype(float).tolist(), mat, 2 * STIFFNESS)
    force.setMeshRotationXYZ(0, 0, 0, 0, 0, 1, 0, rpm)
    v, f = _fan(FAN_CENTRE)
    force.addMeshFlat(np.ravel(v).tolist(), np.ravel(f).astype(float).tolist(), mat, 0)
    # With the paper's choice (each element's velocity at its incentre) the wall velocity jumps across a
    # ridge, where which of the two elements keeps the contact is decided by round-off.
    force.setWallVelocityAtContactPoint(True)
    centres = _wall_centres()
    for _ in centres:
        system.addParticle(MASS)
        force.addParticle(R, mat)
    system.addForce(force)
    # strong gravity keeps the spheres pressed on the walls (each bounce lasts a few steps)
    integrator = DemIntegrator(DT, 0, -1e-10, 0)
    context = openmm.Context(system, integrator, openmm.Platform.getPlatformByName(platform), properties or {})
    context.setPositions(centres)
    integrator.setAngularVelocitiesFlat(np.tile([0.0, 1e-9, 0.0], len(centres)))
    return context, integrator, force


def _wall_state(context, integrator, force):
    s = snapshot(context, integrator, force)
    loads = force.getMeshLoadsFlat(context)
    stats = force.getContactStatistics(context)
    s.update(mesh_force=np.array(loads[0]), mesh_torque=np.array(loads[1]), angle=integrator.getMeshAngle(0),
             features=(stats.wallFaceContacts, stats.wallEdgeContacts, stats.wallVertexContacts),
             dissipated=stats.dissipatedNormalDamping + stats.dissipatedTangentialDamping + stats.dissipatedSliding)
    return s


def test_wall_contacts_at_faces_edges_and_vertices_match_reference():
    ref = _wall_state(*wall_scene("Reference"))
    gpu = _wall_state(*wall_scene(GPU, properties=MIXED))
    assert ref["features"] == (4, 1, 1)     # the fan's vertex and seam count as faces, as on Reference
    assert gpu["features"] == ref["features"]
    assert relative(gpu["f"], ref["f"]) < 1e-6
    for key in ("t", "mesh_force", "mesh_torque"):
        assert relative(gpu[key], ref[key]) < 1e-9, key


def test_a_trajectory_on_turning_and_static_meshes_matches_reference():
    runs = {}
    for platform in ("Reference", GPU):
        context, integrator, force = wall_scene(platform, properties=MIXED if platform == GPU else None)
        integrator.step(60)
        runs[platform] = _wall_state(context, integrator, force)
    ref, gpu = runs["Reference"], runs[GPU]
    assert ref["angle"] > 0 and gpu["angle"] == ref["angle"]    # n * omega * dt, counted alike
    assert sum(ref["features"]) > 0 and gpu["features"] == ref["features"]
    for key in ("x", "v"):
        assert relative(gpu[key], ref[key]) < 1e-10, key
    for key in ("w", "t", "mesh_force", "mesh_torque"):
        assert relative(gpu[key], ref[key]) < 1e-8, key
    assert gpu["dissipated"] == pytest.approx(ref["dissipated"], rel=1e-9)


def test_checkpoint_with_turning_meshes_continues_exactly():
    context, integrator, force = wall_scene(GPU, properties=MIXED)
    integrator.step(20)
    saved = context.createCheckpoint()
    integrator.step(30)
    straight = _wall_state(context, integrator, force)
    sums = force.getMeshLoadSumsFlat(context)
    other = wall_scene(GPU, properties=MIXED)
    other[0].loadCheckpoint(saved)
    other[1].step(30)
    resumed = _wall_state(*other)
    for key in ("x", "v", "w", "t", "mesh_force", "mesh_torque"):
        np.testing.assert_array_equal(resumed[key], straight[key])
    assert resumed["angle"] == straight["angle"]
    again = other[2].getMeshLoadSumsFlat(other[0])
    assert again[2] == sums[2] == 50
    np.testing.assert_array_equal(np.array(again[0]), np.array(sums[0]))
    np.testing.assert_array_equal(np.array(again[1]), np.array(sums[1]))
