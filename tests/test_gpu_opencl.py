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

import numpy as np
import openmm
import pytest

import openmmdem as dem
from openmmdem import DemForce, DemIntegrator


def _opencl_device():
    """None when the OpenCL platform can run a Context here, else why not."""
    if "OpenCL" not in dem.KERNEL_PLATFORMS:
        return "openmmdem was built without the OpenCL kernels, or OpenMM has no OpenCL platform"
    try:
        system = openmm.System()
        system.addParticle(1.0)
        openmm.Context(system, openmm.VerletIntegrator(0.001), openmm.Platform.getPlatformByName("OpenCL"))
    except Exception as exc:   # no device, no driver
        return f"no OpenCL device: {str(exc).strip()}"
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


def test_the_opencl_kernels_are_loaded():
    assert "OpenCL" in dem.KERNEL_PLATFORMS
    assert "OpenCL" in dem.simulation.SUPPORTED_PLATFORMS


@pytest.mark.parametrize("model", ["linear", "hertz_fixed_arm"])
def test_forces_and_torques_on_a_frozen_configuration_match_reference(model):
    kw = dict(hertz=model != "linear", fixed_arm=model != "linear")
    state = compressed(**kw)
    ref = snapshot(*cluster("Reference", state=state, **kw))
    gpu = snapshot(*cluster("OpenCL", properties=MIXED, state=state, **kw))
    assert np.count_nonzero(np.abs(ref["f"]).sum(axis=1)) > 30   # contacts do exist
    assert relative(gpu["f"], ref["f"]) < 1e-6                   # OpenMM's single-precision State forces
    assert relative(gpu["t"], ref["t"]) < 1e-12
    assert gpu["e"] == pytest.approx(ref["e"], rel=1e-12)


@pytest.mark.parametrize("precision", ["mixed", "double"])
def test_a_short_trajectory_matches_reference(precision):
    """30 steps from the densest state: contacts made and broken, springs carried across list rebuilds."""
    runs = {}
    for platform in ("Reference", "OpenCL"):
        context, integrator, force = cluster(platform, properties={"Precision": precision} if platform == "OpenCL" else None,
                                             state=compressed())
        integrator.step(30)
        runs[platform] = snapshot(context, integrator, force), force.getContactStatistics(context)
    (ref, sref), (gpu, sgpu) = runs["Reference"], runs["OpenCL"]
    assert sref.neighborListBuilds >= 3 and sref.pairContacts > 20
    assert sgpu.pairContacts == sref.pairContacts
    for key in ("x", "v", "w", "t"):
        assert relative(gpu[key], ref[key]) < 1e-10, key
    for name in ("dissipatedNormalDamping", "dissipatedTangentialDamping", "dissipatedSliding", "dissipatedRolling"):
        assert getattr(sgpu, name) == pytest.approx(getattr(sref, name), rel=1e-9, abs=1e-300), name
    assert sgpu.maxOverlap == pytest.approx(sref.maxOverlap, rel=1e-9)


def test_steps_in_one_call_equal_single_steps_exactly():
    a = cluster("OpenCL", properties=MIXED)
    b = cluster("OpenCL", properties=MIXED)
    a[1].step(40)
    for _ in range(40):
        b[1].step(1)
    sa, sb = snapshot(*a), snapshot(*b)
    for key in ("x", "v", "w", "t"):
        np.testing.assert_array_equal(sa[key], sb[key])


def test_checkpoint_round_trip_continues_exactly():
    context, integrator, force = cluster("OpenCL", properties=MIXED)
    integrator.step(60)
    saved = context.createCheckpoint()
    integrator.step(90)
    straight = snapshot(context, integrator, force)
    stats = force.getContactStatistics(context)
    other = cluster("OpenCL", properties=MIXED, state=compressed())   # another state, overwritten by the checkpoint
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
    gpu = cluster("OpenCL", properties=MIXED)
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


@pytest.mark.parametrize("platform", ["Reference", "OpenCL"])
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
                             MIXED if platform == "OpenCL" else {})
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
        return openmm.Context(system, DemIntegrator(DT), openmm.Platform.getPlatformByName("OpenCL"), properties)

    with pytest.raises(openmm.OpenMMException, match="Precision 'mixed' or 'double'"):
        context_with(lambda s, f: None, {"Precision": "single"})
    with pytest.raises(openmm.OpenMMException, match="triangle-mesh walls are not implemented in the GPU kernels"):
        context_with(lambda s, f: f.addMeshFlat([0, 0, 0, 1e7, 0, 0, 0, 0, 1e7], [0, 1, 2], 0, STIFFNESS))
    with pytest.raises(openmm.OpenMMException, match="custom normal law"):
        context_with(lambda s, f: f.setNormalLaw("1e3*delta"))
    with pytest.raises(openmm.OpenMMException, match="only force"):
        context_with(lambda s, f: s.addForce(openmm.CustomExternalForce("0")))


def test_simulation_runs_on_opencl_in_mixed_precision():
    scene = dem.Scene(gravity=(0, -9.81, 0))
    material = dem.Material(density=1750.0, restitution=0.5, friction=0.3)
    scene.add_particles([[0, 0.0, 0], [0, 2.05e-3, 0]], radius=1e-3, material=material)
    sim = scene.simulation(timestep=1e-5, platform="OpenCL")
    assert sim.context.getPlatform().getPropertyValue(sim.context, "Precision") == "mixed"
    ref = scene.simulation(timestep=1e-5, platform="Reference")
    sim.step(200)
    ref.step(200)
    np.testing.assert_allclose(sim.positions, ref.positions, rtol=0, atol=1e-12 * 2e-3)
