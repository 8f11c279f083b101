"""The GPU kernels' steps run on the device with no host round trip per step (OpenCL; PoCL in CI).

The host reads the device's status once every CommonDemEngine::StepTableSize (64) steps, or at the end of
a step(n) call: the list rebuilds are decided on the device, the loads on the meshes are summed there, and
after a failed check the device turns the rest of the group of steps into no-ops.  These tests check that
what a user sees is what it was when the host read the status after every step: step(n) is n x step(1)
to the bit across groups, the running mesh-load sums are the sums of each step's loads to the bit, and an
instability is raised at the same step, for the same particle, with the same state left behind.
"""
import numpy as np
import openmm
import pytest

from openmmdem import DemForce, DemIntegrator
from test_gpu_opencl import _WHY, DT, GPU, MASS, MIXED, R, STIFFNESS, cluster, snapshot, wall_scene, _pyramid

pytestmark = pytest.mark.skipif(_WHY is not None, reason=str(_WHY))

GROUP = 64   # CommonDemEngine::StepTableSize


def _counters(force, context):
    s = force.getContactStatistics(context)
    return dict(steps=s.deviceSteps, launches=s.deviceLaunches, clears=s.deviceClears, uploads=s.deviceUploads,
                downloads=s.deviceDownloads)


def _mesh_sums(force, context):
    f, t, steps = force.getMeshLoadSumsFlat(context)
    return np.array(f), np.array(t), steps


def test_many_groups_in_one_call_equal_single_steps_exactly():
    """150 steps (three groups) in one call and one at a time: the cluster (list rebuilds) and the turning
    and static meshes (loads, angles, wall springs) end in the same state, to the bit."""
    for make in (lambda: cluster(GPU, properties=MIXED), lambda: wall_scene(GPU, properties=MIXED)):
        a, b = make(), make()
        a[1].step(150)
        for _ in range(150):
            b[1].step(1)
        sa, sb = snapshot(*a), snapshot(*b)
        for key in ("x", "v", "w", "t"):
            np.testing.assert_array_equal(sa[key], sb[key])
        stats_a, stats_b = a[2].getContactStatistics(a[0]), b[2].getContactStatistics(b[0])
        assert stats_a.neighborListBuilds == stats_b.neighborListBuilds > 1
        assert stats_a.dissipatedNormalDamping == stats_b.dissipatedNormalDamping
        assert stats_a.deviceSteps == stats_b.deviceSteps == 150
        if a[2].getNumMeshes() > 0:
            assert a[1].getMeshAngle(0) == b[1].getMeshAngle(0)
            for x, y in zip(_mesh_sums(a[2], a[0]), _mesh_sums(b[2], b[0])):
                np.testing.assert_array_equal(x, y)


def test_mesh_load_sums_on_the_device_are_the_sums_of_each_steps_loads():
    """The running sums kept on the device (for mean_mesh_loads and the impeller's torque) are the sums,
    in step order in double precision, of each step's own loads, as the host made them before."""
    context, integrator, force = wall_scene(GPU, properties=MIXED)
    total_f = total_t = 0.0
    for _ in range(130):
        integrator.step(1)
        f, t = force.getMeshLoadsFlat(context)   # the loads of this step's own evaluation
        total_f = total_f + np.array(f)
        total_t = total_t + np.array(t)
    f, t, steps = _mesh_sums(force, context)
    assert steps == 130 and np.abs(total_t).max() > 0
    np.testing.assert_array_equal(f, total_f)
    np.testing.assert_array_equal(t, total_t)
    force.resetMeshLoadSums(context)
    integrator.step(70)
    f, t, steps = _mesh_sums(force, context)
    assert steps == 70 and np.abs(t).max() > 0


def test_one_read_of_the_status_per_group_of_steps():
    """A step of the stirred walls scene is seven launches (the element turning with the list build's cell
    count, then its scan, fill, and rows with the wall candidates: these return at once on the device
    unless a rebuild is due; the pair contacts, the wall contacts, the fused kicks) and no transfer: one
    upload of the group's mesh angles and one download of the status per 64 steps.  (Before, the host read 8 status words and the mesh loads after every
    step, and uploaded the mesh angles before it: 2 downloads, 1 upload and 1 clear per step.)"""
    context, integrator, force = wall_scene(GPU, properties=MIXED)
    integrator.step(5)
    before = _counters(force, context)
    integrator.step(10 * GROUP)
    after = _counters(force, context)
    d = {k: after[k] - before[k] for k in after}
    print("per step:", {k: v / d["steps"] for k, v in d.items()})
    assert d["steps"] == 10 * GROUP
    assert d["downloads"] == 10 and d["uploads"] == 10
    assert d["launches"] == 7 * 10 * GROUP + 1   # and the call's first half kick
    # the call's first step clears the forces the first kick used; a status with news is cleared once read
    assert d["clears"] <= 2 + 10


def _falling_scene(platform, meshes, gravity=-2e-8):
    """Two spheres far apart (and, with meshes, far from a turning pyramid), falling under a gravity strong
    enough that one of them moves more than half its radius per step at about step 100."""
    system = openmm.System()
    force = DemForce(STIFFNESS)
    mat = force.addMaterial(0.7, 0.3, 0.0)
    if meshes:
        v, f = _pyramid()
        force.addMeshFlat(np.ravel(v).tolist(), np.ravel(f).astype(float).tolist(), mat, 2 * STIFFNESS)
        force.setMeshRotationXYZ(0, 0, 0, 0, 0, 1, 0, 30.0)
    for _ in range(2):
        system.addParticle(MASS)
        force.addParticle(R, mat)
    system.addForce(force)
    integrator = DemIntegrator(DT, 0, gravity, 0)
    context = openmm.Context(system, integrator, openmm.Platform.getPlatformByName(platform), MIXED)
    context.setPositions(np.array([[0.0, 1e12, 0.0], [100 * R, 1e12, 0.0]]))
    context.setVelocities(np.array([[0.0, 0.0, 0.0], [0.0, -0.05, 0.0]]))   # particle 1 goes first
    return context, integrator, force


@pytest.mark.parametrize("meshes", [False, True])
def test_an_instability_in_a_group_is_raised_at_its_step_with_its_state(meshes):
    """Tunnelling detected in the middle of a group: the same error (step, particle, speed) as when the
    host read the status after every step, and the same state, step count and mesh angle left behind."""
    results = []
    for chunk in (1, 1000):
        context, integrator, force = _falling_scene(GPU, meshes)
        with pytest.raises(openmm.OpenMMException) as error:
            for _ in range(1000 // chunk):
                integrator.step(chunk)
        state = context.getState(getPositions=True, getVelocities=True)
        results.append(dict(message=str(error.value), steps=state.getStepCount(), time=state.getTime()._value,
                            x=state.getPositions(asNumpy=True)._value, v=state.getVelocities(asNumpy=True)._value,
                            angle=integrator.getMeshAngle(0) if meshes else 0.0,
                            sums=_mesh_sums(force, context)[2] if meshes else 0))
    one, many = results
    assert "particle 1 moves" in one["message"] and "tunnelling" in one["message"]
    assert 64 < one["steps"] < 1000 and one["steps"] % GROUP not in (0, GROUP - 1)   # inside a group
    assert f"at step {one['steps']} " in one["message"]
    assert many["message"] == one["message"]
    assert many["steps"] == one["steps"] and many["time"] == one["time"]
    np.testing.assert_array_equal(many["x"], one["x"])
    np.testing.assert_array_equal(many["v"], one["v"])
    assert many["angle"] == one["angle"] and many["sums"] == one["sums"]
    if meshes:
        assert one["angle"] > 0 and one["sums"] == one["steps"]
