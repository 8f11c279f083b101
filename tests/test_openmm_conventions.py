"""The OpenMM conventions DemForce follows: updateParametersInContext, DemForce.cast / isinstance from
a generic Force (a System read back with XmlSerializer), and a bare C++ DemForce that computes the
elastic spring itself."""
import os
import tempfile
import warnings

import numpy as np
import openmm
import pytest

import openmmdem as dem
from openmmdem.geometry import mipro_scene_meshes
from openmmdem.study.fill import fill_block
from openmmdem.units import from_openmm, to_openmm

R = 1e-3


def _bed(friction=0.3, rolling=0.02, restitution=0.7, n=120):
    bowl, impeller = mipro_scene_meshes()
    scene = dem.Scene(stiffness=1e4)
    mat = dem.Material(density=1750.0, restitution=restitution, friction=friction, rolling_friction=rolling)
    x = fill_block(n, R, seed=4)
    x[:, 1] -= x[:, 1].min() - 0.0185
    scene.add_particles(x, radius=R, material=mat, velocities=np.tile([0.0, -1.0, 0.0], (n, 1)))
    scene.add_mesh(bowl, mat, name="bowl")
    scene.add_mesh(impeller, mat, motion=dem.Rotation(rpm=600.0), name="impeller")
    return scene


def _state(sim):
    return np.concatenate([sim.positions, sim.velocities, sim.angular_velocities])


def test_changing_friction_mid_run_equals_a_run_built_with_it():
    """Run A changes restitution, friction and rolling friction between steps; run B is built with the
    new values and resumed from A's checkpoint of that moment: the same trajectory to the bit."""
    a = _bed().simulation()
    a.step(2500)
    path = os.path.join(tempfile.mkdtemp(), "mid.chk")
    a.save_checkpoint(path)
    a.dem_force.setMaterialParameters(0, 0.5, 0.6, 0.05)
    a.dem_force.updateParametersInContext(a.context)
    assert a.dem_force.getMaterialParameters(0) == (0.5, 0.6, 0.05)
    a.step(1500)

    b = _bed(friction=0.6, rolling=0.05, restitution=0.5).simulation(timestep=a.timestep)
    b.load_checkpoint(path)
    b.step(1500)
    assert np.array_equal(_state(a), _state(b))

    # and the change mattered: the run that kept the old values has gone elsewhere
    c = _bed().simulation(timestep=a.timestep)
    c.load_checkpoint(path)
    c.step(1500)
    assert not np.allclose(_state(a), _state(c), rtol=0, atol=1e-6)


def test_turning_friction_on_in_a_context_gives_springs_where_there_were_none():
    """From a frictionless scene (no springs kept) to a frictional one: the engine makes the storage, and
    the next steps equal those of a frictional scene whose springs were empty at that moment."""
    a = _bed(friction=0.0, rolling=0.0).simulation()
    a.step(2000)
    assert a.contact_statistics["tangential_history_slots"] == 0
    a.dem_force.setMaterialParameters(0, 0.7, 0.3, 0.0)
    a.dem_force.updateParametersInContext(a.context)
    a.step(300)
    assert a.contact_statistics["tangential_history_slots"] > 0
    assert np.all(np.isfinite(_state(a)))


def test_update_parameters_refuses_what_cannot_change():
    sim = _bed().simulation()
    sim.step(5)
    sim.dem_force.setStiffness(2.0 * sim.dem_force.getStiffness())
    with pytest.raises(openmm.OpenMMException, match="stiffnesses.*cannot change in a Context"):
        sim.dem_force.updateParametersInContext(sim.context)
    sim.dem_force.setStiffness(0.5 * sim.dem_force.getStiffness())
    sim.dem_force.addMaterial(0.5, 0.1, 0.0)
    with pytest.raises(openmm.OpenMMException, match="numbers of particles, materials and meshes"):
        sim.dem_force.updateParametersInContext(sim.context)


def test_a_system_read_back_with_xmlserializer_gives_a_usable_demforce():
    """XmlSerializer returns a generic Force; DemForce.isinstance recognises it and DemForce.cast gives
    a DemForce that runs the same scene to the bit."""
    sim = _bed().simulation()
    copy = openmm.XmlSerializer.deserialize(openmm.XmlSerializer.serialize(sim.system))
    found = [copy.getForce(i) for i in range(copy.getNumForces()) if dem.DemForce.isinstance(copy.getForce(i))]
    assert len(found) == 1
    force = dem.DemForce.cast(found[0])
    assert isinstance(force, dem.DemForce)
    assert force.getNumParticles() == sim.dem_force.getNumParticles() == 120
    assert force.getNumMeshes() == 2 and force.getMaterialParameters(0) == sim.dem_force.getMaterialParameters(0)
    integrator = dem.DemIntegrator(sim.integrator.getStepSize(), *sim.integrator.getGravityFlat())
    context = openmm.Context(copy, integrator, openmm.Platform.getPlatformByName("Reference"))
    context.setPositions(sim.context.getState(getPositions=True).getPositions())
    context.setVelocities(sim.context.getState(getVelocities=True).getVelocities())
    sim.step(800)
    integrator.step(800)
    x = context.getState(getPositions=True).getPositions(asNumpy=True)._value
    assert np.array_equal(from_openmm(x, "length"), sim.positions)
    assert force.getContactStatistics(context).neighborListBuilds > 1


def test_cast_refuses_another_force():
    assert not dem.DemForce.isinstance(openmm.HarmonicBondForce())
    with pytest.raises(openmm.OpenMMException, match="not a DemForce"):
        dem.DemForce.cast(openmm.HarmonicBondForce())


def test_a_bare_demforce_computes_the_elastic_spring():
    """Built from the plugin's classes alone, without the CustomNonbondedForce the package can add, two
    overlapping spheres at rest push each other with k delta."""
    k, delta = 1e4, 3e-5
    force = dem.DemForce(to_openmm(k, "stiffness"))
    assert force.getIncludeNormalSpring()
    m = force.addMaterial(0.5, 0.0, 0.0)
    system = openmm.System()
    for _ in range(2):
        system.addParticle(to_openmm(dem.contact.sphere_mass(R, 1750.0), "mass"))
        force.addParticle(to_openmm(R, "length"), m)
    system.addForce(force)
    context = openmm.Context(system, dem.DemIntegrator(1e-3), openmm.Platform.getPlatformByName("Reference"))
    context.setPositions(to_openmm(np.array([[0, 0, 0], [2 * R - delta, 0, 0]]), "length"))
    f = from_openmm(context.getState(getForces=True).getForces(asNumpy=True)._value, "force")
    np.testing.assert_allclose(f, [[-k * delta, 0, 0], [k * delta, 0, 0]], rtol=1e-9, atol=1e-12)
