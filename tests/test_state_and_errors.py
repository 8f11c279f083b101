"""Checkpoints, serialization, the custom/native split and clear errors for bad input."""
import math

import numpy as np
import openmm
import pytest

import openmmdem as dem
from helpers import square_floor


def frictional_bed(normal_force="custom", n_side=4, seed=3):
    rng = np.random.default_rng(seed)
    mat = dem.Material(density=1750.0, restitution=0.3, friction=0.4, rolling_friction=0.1)
    scene = dem.Scene(gravity=(0, -9.81, 0), normal_force=normal_force)
    g = np.stack(np.meshgrid(*[np.arange(n_side)] * 3, indexing="ij"), -1).reshape(-1, 3)
    # a small stack resting on a floor, so that contacts (and friction history) last the whole test
    pos = g * 2e-3 + rng.uniform(-1e-8, 1e-8, g.shape) + [0, 1e-3, 0]
    vel = rng.normal(0, 1e-4, g.shape)
    scene.add_mesh(square_floor(0.05), material=mat, check=False)
    scene.add_particles(pos, radius=1e-3, material=mat, velocities=vel,
                        angular_velocities=rng.normal(0, 5, g.shape))
    return scene


def test_checkpoint_then_continue_equals_uninterrupted_run(tmp_path):
    scene = frictional_bed()
    a = scene.simulation(C=0.1)
    a.step(150)
    path = tmp_path / "state.chk"
    a.save_checkpoint(path)
    a.step(250)
    b = scene.simulation(C=0.1)
    b.step(7)                      # some other state, to be overwritten
    b.load_checkpoint(path)
    b.step(250)
    assert a.contact_statistics["pair_contacts"] > 0
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.velocities, b.velocities)
    np.testing.assert_array_equal(a.angular_velocities, b.angular_velocities)
    assert a.time == b.time


def test_forces_queried_between_steps_do_not_change_the_trajectory():
    scene = frictional_bed()
    a, b = scene.simulation(C=0.1), scene.simulation(C=0.1)
    for _ in range(20):
        a.step(10)
        _ = a.forces, a.torques, a.context.getState(getEnergy=True)   # extra force evaluations
        b.step(10)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.angular_velocities, b.angular_velocities)


def test_native_and_custom_normal_springs_agree():
    custom = frictional_bed("custom").simulation(C=0.1)
    native = frictional_bed("native").simulation(C=0.1)
    assert native.spring_force is None
    f_c, f_n = custom.forces, native.forces
    assert np.abs(f_n).max() > 0
    np.testing.assert_allclose(f_c, f_n, rtol=0, atol=1e-9 * np.abs(f_n).max())
    custom.step(200)
    native.step(200)
    np.testing.assert_allclose(custom.positions, native.positions, rtol=0, atol=1e-12)


def test_xml_serialization_round_trip():
    scene = frictional_bed()
    scene.set_pair(scene.materials[0], scene.materials[0], restitution=0.5, friction=0.2)
    system, force, spring = scene.create_system()
    force.setTangentialDampingRatio(0.25)
    force.setRollingModel(dem.DemForce.RollingFixedArm)
    xml = openmm.XmlSerializer.serialize(force)
    assert 'DemForce' in xml
    copy = openmm.XmlSerializer.deserialize(xml)
    assert openmm.XmlSerializer.serialize(copy) == xml
    sys_xml = openmm.XmlSerializer.serialize(system)
    assert openmm.XmlSerializer.serialize(openmm.XmlSerializer.deserialize(sys_xml)) == sys_xml
    integrator = dem.DemIntegrator(1e5, 0.0, -9.81e-15, 0.0)
    integrator.setDampingScheme(dem.DemIntegrator.DampingHalfStep)
    ixml = openmm.XmlSerializer.serialize(integrator)
    assert openmm.XmlSerializer.serialize(openmm.XmlSerializer.deserialize(ixml)) == ixml
    assert "DemIntegrator" in ixml


def test_parameters_read_back():
    f = dem.DemForce(10.0)
    m = f.addMaterial(0.5, 0.2, 0.1)
    f.addParticle(2.0, m)
    assert f.getMaterialParameters(0) == (0.5, 0.2, 0.1)
    assert f.getParticleParameters(0) == (2.0, 0)
    assert f.getPairParameters(0, 0) == pytest.approx((0.5, 0.2, 0.1))


# ---------------------------------------------------------------------- bad input

def one_sphere_scene(**kw):
    scene = dem.Scene(**kw)
    scene.add_particles([[0, 0, 0]], radius=1e-3, material=dem.Material(density=1000.0))
    return scene


@pytest.mark.parametrize("kwargs, match", [
    (dict(density=0.0), "density"), (dict(density=-5.0), "density"),
    (dict(restitution=0.0), "restitution"), (dict(restitution=1.5), "restitution"),
    (dict(friction=-0.1), "friction"), (dict(rolling_friction=-1.0), "rolling_friction"),
    (dict(friction=math.nan), "friction"),
])
def test_bad_material(kwargs, match):
    with pytest.raises(ValueError, match=match):
        dem.Material(**kwargs)


@pytest.mark.parametrize("radius", [0.0, -1e-3, math.nan, [1e-3, 0.0]])
def test_bad_radius(radius):
    scene = dem.Scene()
    with pytest.raises(ValueError, match="radius"):
        scene.add_particles([[0, 0, 0], [1, 0, 0]], radius=radius, material=dem.Material())


def test_wrong_shapes():
    scene = dem.Scene()
    with pytest.raises(ValueError, match=r"positions must have shape"):
        scene.add_particles(np.zeros((3, 2)), radius=1e-3, material=dem.Material())
    with pytest.raises(ValueError, match=r"velocities must have shape \(2, 3\)"):
        scene.add_particles(np.zeros((2, 3)), radius=1e-3, material=dem.Material(), velocities=np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"radius must be a scalar or have shape \(2,\)"):
        scene.add_particles(np.zeros((2, 3)), radius=[1e-3] * 3, material=dem.Material())


def test_non_finite_positions_and_velocities():
    scene = dem.Scene()
    with pytest.raises(ValueError, match="positions of particle 1 is not finite"):
        scene.add_particles([[0, 0, 0], [np.nan, 0, 0]], radius=1e-3, material=dem.Material())
    with pytest.raises(ValueError, match="velocities of particle 0 is not finite"):
        scene.add_particles([[0, 0, 0]], radius=1e-3, material=dem.Material(), velocities=[[np.inf, 0, 0]])


def test_timestep_above_the_critical_step():
    scene = one_sphere_scene()
    assert scene.critical_timestep() == math.inf        # a lone sphere touches nothing
    scene.add_particles([[0.01, 0, 0]], radius=1e-3, material=scene.materials[0])
    critical = scene.critical_timestep()
    m = dem.contact.sphere_mass(1e-3, 1000.0)
    assert critical == pytest.approx(2 * math.sqrt(m / 2 / 1e4))
    with pytest.raises(ValueError, match="exceeds the critical step"):
        scene.simulation(timestep=1.01 * critical)
    scene.simulation(timestep=0.99 * critical)   # allowed, if inaccurate


def test_unknown_material_and_platform():
    scene = dem.Scene()
    with pytest.raises(TypeError, match="Material"):
        scene.add_particles([[0, 0, 0]], radius=1e-3, material="glass")
    force = dem.DemForce(1.0)
    with pytest.raises(openmm.OpenMMException, match="unknown material index 3"):
        force.addParticle(1.0, 3)
    with pytest.raises(ValueError, match="unknown OpenMM platform"):
        one_sphere_scene().simulation(platform="Abacus")


def test_empty_scene_and_bad_steps():
    with pytest.raises(ValueError, match="no particles"):
        dem.Scene().simulation()
    sim = one_sphere_scene().simulation()
    with pytest.raises(ValueError, match="negative"):
        sim.step(-1)
    with pytest.raises(ValueError, match="duration"):
        sim.run(-1.0)


def test_dem_force_requires_dem_integrator():
    system, force, spring = one_sphere_scene().create_system()
    with pytest.raises(openmm.OpenMMException, match="needs a DemIntegrator"):
        openmm.Context(system, openmm.VerletIntegrator(1.0), openmm.Platform.getPlatformByName("Reference"))


def test_nan_velocity_is_reported_not_propagated():
    scene = frictional_bed(n_side=2)
    sim = scene.simulation(C=0.1)
    v = sim.velocities
    v[1, 0] = np.nan
    sim.velocities = v
    with pytest.raises(openmm.OpenMMException, match="particle 1 has a non-finite velocity"):
        sim.step(5)


def test_one_particle_falls_freely():
    scene = one_sphere_scene()
    sim = scene.simulation()
    sim.run(0.01)
    t = sim.time
    np.testing.assert_allclose(sim.positions[0], [0, -0.5 * 9.81 * t**2, 0], rtol=1e-9)
    np.testing.assert_allclose(sim.velocities[0], [0, -9.81 * t, 0], rtol=1e-9)


def test_a_platform_without_dem_kernels_is_a_clear_error(monkeypatch):
    from openmmdem import simulation

    # pretend the CPU platform had no DEM kernels (as a platform this build has no library for)
    monkeypatch.setattr(simulation, "SUPPORTED_PLATFORMS", ("Reference",))
    with pytest.raises(ValueError, match="kernels for the Reference platforms only, not 'CPU'"):
        one_sphere_scene().simulation(platform="CPU")


@pytest.mark.parametrize("platform", ["Reference", "CPU"])
def test_other_forces_and_force_groups_are_honoured(platform):
    """With the DemForce as the only force the integrator evaluates it itself; another force in the System,
    or a DemForce outside the integration force groups, must send it back through OpenMM's evaluation."""
    from openmmdem import DemForce, DemIntegrator
    mass, push = 1e-3, 0.5   # Da, kJ/mol/nm: a constant push along x on a particle far from any other
    def velocity_after(steps, extra_force=False, dem_group=0):
        system = openmm.System()
        for _ in range(2):
            system.addParticle(mass)
        dem_force = DemForce(1e3)
        dem_force.setIncludeNormalSpring(True)   # the native path
        bead = dem_force.addMaterial(0.5, 0.0, 0.0)
        for _ in range(2):
            dem_force.addParticle(1.0, bead)
        dem_force.setForceGroup(dem_group)
        system.addForce(dem_force)
        if extra_force:
            f = openmm.CustomExternalForce("-push*x")
            f.addGlobalParameter("push", push)
            f.addParticle(0, [])
            system.addForce(f)
        integrator = DemIntegrator(1e-3, 0.0, 0.0, 0.0)
        integrator.setIntegrationForceGroups(1 << 0)
        context = openmm.Context(system, integrator, openmm.Platform.getPlatformByName(platform))
        # two spheres of radius 1 nm overlapping by 0.2 nm: the DEM spring pushes them apart along y
        context.setPositions([openmm.Vec3(0, 0, 0), openmm.Vec3(0, 1.8, 0)])
        integrator.step(steps)
        return context.getState(getVelocities=True).getVelocities(asNumpy=True)._value
    alone = velocity_after(3)
    assert alone[0][1] < 0 < alone[1][1] and alone[0][0] == 0.0
    pushed = velocity_after(3, extra_force=True)
    assert pushed[0][0] == pytest.approx(push / mass * 3e-3, rel=1e-9)   # the extra force acted
    assert pushed[0][1] == pytest.approx(alone[0][1], rel=1e-9)          # and the contact as before
    excluded = velocity_after(3, dem_group=1)
    assert np.all(excluded == 0.0)                                       # the DemForce is not integrated


def test_a_checkpoint_of_another_format_is_refused_by_name():
    """The engine's part of a checkpoint starts with its format tag; a file written by another version
    (here the tag changed from DEM6 to DEM4) is refused with both formats named, not misread; one of the
    format before liquid bridges (DEM5) is refused with a message that says so."""
    sim = frictional_bed().simulation(C=0.1)
    sim.step(5)
    data = sim.context.createCheckpoint()
    tag = b"6MED"   # "DEM6", stored least significant byte first
    assert data.count(tag) == 1
    with pytest.raises(openmm.OpenMMException, match="format 'DEM4', this build reads 'DEM6'"):
        sim.context.loadCheckpoint(data.replace(tag, b"4MED"))
    with pytest.raises(openmm.OpenMMException, match="format 'DEM5', written by an openmm-dem from before liquid bridges"):
        sim.context.loadCheckpoint(data.replace(tag, b"5MED"))
