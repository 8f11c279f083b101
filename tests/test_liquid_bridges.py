"""Pendular liquid bridges (Willett et al. 2000, rupture after Lian et al. 1993): the force law against its
closed form written out here on its own, the rupture distance, the pull-off work, spheres hanging by a
bridge under a ceiling and under a fixed sphere, the pull's share of the Coulomb limit, and history
(rebuilds, wall elements, checkpoints, step grouping, threads).  Numbers print with ``pytest -s``."""
import math
import warnings

import numpy as np
import openmm
import pytest
from scipy.integrate import quad

import openmmdem as dem
from helpers import square_floor

R = 1e-3                 # m
GAMMA = 0.072            # N/m, water
DENSITY = 2500.0


def willett(S, R_star, V, gamma, theta):
    """Willett's simple closed form, written out independently of the package: R = 2 R*, F at contact
    for S <= 0, and 0 beyond Lian's rupture distance (1 + theta/2) V^(1/3)."""
    if S > (1.0 + theta / 2.0) * V ** (1.0 / 3.0):
        return 0.0
    S_hat = max(S, 0.0) / 2.0 * math.sqrt(2.0 * R_star / V)
    return 2.0 * math.pi * (2.0 * R_star) * gamma * math.cos(theta) / (1.0 + 2.1 * S_hat + 10.0 * S_hat ** 2)


def _pair(V, theta, friction=0.3, **scene_kw):
    """Two equal wet spheres touching along x (a bridge forms at the first step), no gravity."""
    mat = dem.Material(density=DENSITY, restitution=0.5, friction=friction,
                       liquid_bridge=dem.LiquidBridge(V, GAMMA, theta))
    scene = dem.Scene(gravity=(0, 0, 0), **scene_kw)
    scene.add_particles([[-R + 1e-8, 0, 0], [R - 1e-8, 0, 0]], R, mat)
    sim = scene.simulation(platform="Reference")
    sim.step(1)
    assert sim.contact_statistics["liquid_bridges"] == 1
    return sim


def _place_pair(sim, S):
    sim.positions = np.array([[-R - S / 2, 0, 0], [R + S / 2, 0, 0]])
    sim.velocities = np.zeros((2, 3))    # so that a step there stays there
    return sim.forces[0, 0]    # on the left sphere: + x is towards the other


@pytest.mark.parametrize("theta", [0.0, math.radians(30)])
def test_the_contact_force_is_2_pi_r_gamma_cos_theta_between_spheres_and_twice_that_against_a_plane(theta):
    V = 1e-3 * R ** 3         # a small bridge
    gap = 1e-9 * R            # just apart, so that no elastic force adds to it
    pair = _place_pair(_pair(V, theta), gap)
    expected_pair = 2 * math.pi * R * GAMMA * math.cos(theta)
    mat = dem.Material(density=DENSITY, restitution=0.5, friction=0.3, liquid_bridge=dem.LiquidBridge(V, GAMMA, theta))
    scene = dem.Scene(gravity=(0, 0, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_mesh(square_floor(0.02), mat)
    scene.add_particles([[0, R - 1e-8, 0]], R, mat)
    sim = scene.simulation(platform="Reference")
    sim.step(1)
    sim.positions = np.array([[0, R + gap, 0]])
    plane = -sim.forces[0, 1]
    expected_plane = 4 * math.pi * R * GAMMA * math.cos(theta)
    print(f"\ntheta {math.degrees(theta):.0f} deg: two spheres {pair:.6e} N (2 pi r gamma cos theta {expected_pair:.6e}), "
          f"sphere-plane {plane:.6e} N (4 pi r gamma cos theta {expected_plane:.6e})")
    assert pair == pytest.approx(expected_pair, rel=0.01)
    assert plane == pytest.approx(expected_plane, rel=0.01)


def test_the_force_follows_willetts_closed_form_and_the_bridge_breaks_exactly_at_the_rupture_distance():
    V, theta = 1e-2 * R ** 3, math.radians(20)
    Sc = (1 + theta / 2) * V ** (1 / 3)
    sim = _pair(V, theta)
    print(f"\nV = {V:.3g} m^3, theta = 20 deg, S_c = {Sc:.6e} m")
    print("| S / S_c | engine (N) | closed form (N) | relative difference |")
    print("| --- | --- | --- | --- |")
    worst = 0.0
    for fraction in (0.0, 0.01, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 0.99, 1 - 1e-9):
        S = fraction * Sc
        got, want = _place_pair(sim, S), willett(S, R / 2, V, GAMMA, theta)
        worst = max(worst, abs(got / want - 1))
        print(f"| {fraction:.9g} | {got:.9e} | {want:.9e} | {got / want - 1:+.1e} |")
    assert worst < 1e-9
    # just beyond S_c the bridge no longer pulls; a step there breaks it for good
    assert _place_pair(sim, (1 + 1e-9) * Sc) == 0.0
    sim.step(1)
    assert _place_pair(sim, 0.5 * Sc) == 0.0
    assert sim.contact_statistics["liquid_bridges"] == 0
    # ... until the spheres touch again
    sim.positions = np.array([[-R + 1e-8, 0, 0], [R - 1e-8, 0, 0]])
    sim.step(1)
    assert _place_pair(sim, 0.5 * Sc) == pytest.approx(willett(0.5 * Sc, R / 2, V, GAMMA, theta), rel=1e-9)


@pytest.mark.parametrize("list_factor", [1.5, 1.02])
def test_the_work_of_one_pull_off_is_the_integral_of_the_law(list_factor):
    """Two spheres leave a touch at opposite velocities: the kinetic energy they lose, and the capillary
    work the engine counts, equal the integral of the law from contact to the rupture distance.  With
    k_ab = 1.02 the list's skin (0.04 r) is shorter than S_c (0.22 r): only the list's extra reach keeps
    the bridge across its rebuilds."""
    V, theta = 1e-2 * R ** 3, 0.0
    Sc = V ** (1 / 3)
    work = quad(lambda S: willett(S, R / 2, V, GAMMA, theta), 0.0, Sc, epsabs=0, epsrel=1e-12)[0]
    mat = dem.Material(density=DENSITY, restitution=0.5, friction=0.0, liquid_bridge=dem.LiquidBridge(V, GAMMA, theta))
    scene = dem.Scene(gravity=(0, 0, 0), neighbor_list_factor=list_factor)
    m = dem.contact.sphere_mass(R, DENSITY)
    v = 1.2 * math.sqrt(work / m)         # enough to escape: each sphere carries m v^2 / 2 of 1.44 W
    # a touch at rest forms the bridge; then the spheres leave from S = 0
    scene.add_particles([[-R + 1e-9, 0, 0], [R - 1e-9, 0, 0]], R, mat)
    sim = scene.simulation(platform="Reference", timestep=2e-7)
    sim.step(1)
    sim.positions = np.array([[-R, 0, 0], [R, 0, 0]])
    sim.velocities = np.array([[-v, 0, 0], [v, 0, 0]])
    before, counted = sim.kinetic_energy, sim.contact_statistics["dissipated_energy"]["capillary"]
    steps = 0
    while np.linalg.norm(sim.positions[1] - sim.positions[0]) - 2 * R < 1.5 * Sc:
        sim.step(50)
        steps += 50
    lost = before - sim.kinetic_energy
    d = sim.contact_statistics["dissipated_energy"]
    d["capillary"] -= counted
    print(f"\nk_ab {list_factor}: integral {work:.6e} J, kinetic energy lost {lost:.6e} J, capillary work counted "
          f"{d['capillary']:.6e} J, list builds {sim.contact_statistics['neighbor_list_builds']}")
    assert sim.contact_statistics["liquid_bridges"] == 0
    assert lost == pytest.approx(work, rel=2e-3)
    assert d["capillary"] == pytest.approx(work, rel=2e-3)
    if list_factor < 1.1:
        assert sim.contact_statistics["neighbor_list_builds"] > 3


def _hang_under_ceiling(weight_ratio, n=1, slide=0.0):
    """A wet sphere hanging under a horizontal ceiling of 2 n^2 triangles (normal -y) with m g = ratio x the
    capillary contact force 4 pi r gamma; returns the gap after 0.05 s (m) and the bridge count."""
    V = 1e-3 * R ** 3
    g = 9.81
    m = weight_ratio * 4 * math.pi * R * GAMMA / g
    density = m / (4 / 3 * math.pi * R ** 3)
    mat = dem.Material(density=density, restitution=0.3, friction=0.3, liquid_bridge=dem.LiquidBridge(V, GAMMA, 0.0))
    ceiling = square_floor(0.02, n=n)
    ceiling.faces = ceiling.faces[:, ::-1]          # normal -y: the particles are below it
    scene = dem.Scene(gravity=(0, -g, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_mesh(ceiling, dem.Material(density=1000.0, restitution=0.3, friction=0.3))
    scene.add_particles([[-0.004 if slide else 0.0, -R + 1e-7, 0.0013]], R, mat, velocities=[[slide, 0, 0]])
    sim = scene.simulation(platform="Reference")
    sim.run(0.05)
    return -R - sim.positions[0, 1], sim.contact_statistics["liquid_bridges"], sim


@pytest.mark.parametrize("ratio, holds", [(0.8, True), (1.2, False)])
def test_a_sphere_hangs_under_a_ceiling_when_its_weight_is_below_the_capillary_force(ratio, holds):
    gap, bridges, _ = _hang_under_ceiling(ratio)
    print(f"\nm g / F_cap = {ratio}: gap after 0.05 s {gap:.3e} m, bridges {bridges}")
    if holds:
        assert bridges == 1 and gap < 0
    else:
        assert bridges == 0 and gap > 0.01


def test_a_hanging_sphere_keeps_its_bridge_as_it_slides_across_the_ceilings_elements():
    """The bridge passes from element to element as the tangential spring does (4 x 4 squares: the sphere
    slides over several edges while hanging at 0.8 of the pull)."""
    gap, bridges, sim = _hang_under_ceiling(0.8, n=8, slide=0.1)
    print(f"\nsliding under 128 triangles: x travelled {sim.positions[0, 0] + 0.004:.3e} m, gap {gap:.3e} m")
    assert sim.positions[0, 0] + 0.004 > 0.0035    # crossed at least one element (2.5 mm squares)
    assert bridges == 1 and gap < 0


@pytest.mark.parametrize("ratio, holds", [(0.8, True), (1.2, False)])
def test_a_sphere_hangs_under_a_fixed_sphere_when_its_weight_is_below_the_capillary_force(ratio, holds):
    V = 1e-3 * R ** 3
    g = 9.81
    m = ratio * 2 * math.pi * R * GAMMA / g
    mat = dem.Material(density=m / (4 / 3 * math.pi * R ** 3), restitution=0.3, friction=0.3,
                       liquid_bridge=dem.LiquidBridge(V, GAMMA, 0.0))
    scene = dem.Scene(gravity=(0, -g, 0))
    scene.add_particles([[0, 0, 0]], R, mat, fixed=True)
    scene.add_particles([[0, -2 * R + 1e-7, 0]], R, mat)
    sim = scene.simulation(platform="Reference")
    sim.run(0.05)
    x = sim.positions
    gap = -x[1, 1] - 2 * R
    print(f"\nm g / F_cap = {ratio}: gap after 0.05 s {gap:.3e} m; fixed sphere at {x[0]}, force on it {sim.forces[0]} N")
    assert np.all(x[0] == 0.0) and np.all(sim.velocities[0] == 0.0)     # the fixed sphere never moves
    if holds:
        assert gap < 0 and sim.contact_statistics["liquid_bridges"] == 1
        # it takes the hanging sphere's weight
        assert sim.forces[0, 1] == pytest.approx(-m * g, rel=1e-3)
    else:
        assert gap > 0.01 and sim.contact_statistics["liquid_bridges"] == 0


def test_a_sphere_bounces_off_a_fixed_sphere_with_the_restitution_of_a_wall():
    """A contact with a fixed sphere takes the moving sphere's mass as m* (as a wall's): the Eq. 12 dashpot
    then returns the requested restitution."""
    e = 0.5
    mat = dem.Material(density=DENSITY, restitution=e, friction=0.0)
    scene = dem.Scene(gravity=(0, 0, 0))
    scene.add_particles([[0, 0, 0]], R, mat, fixed=True)
    scene.add_particles([[2.1 * R, 0, 0]], R, mat, velocities=[[-0.2, 0, 0]])
    sim = scene.simulation(platform="Reference", C=0.02)
    sim.run(0.005)
    print(f"\nrebound {sim.velocities[1, 0]:.6f} m/s from 0.2 m/s")
    assert sim.velocities[1, 0] == pytest.approx(e * 0.2, rel=2e-3)
    assert np.all(sim.positions[0] == 0.0)


def _sliding_deceleration(wet):
    """A sphere launched along a floor without spin, under gravity; the contact point's slip speed falls
    at (7/2) mu N / m while it slides.  Returns the measured rate and N."""
    mu, V, g = 0.3, 1e-3 * R ** 3, 9.81
    bridge = dem.LiquidBridge(V, GAMMA, 0.0) if wet else None
    mat = dem.Material(density=DENSITY, restitution=0.3, friction=mu, liquid_bridge=bridge)
    scene = dem.Scene(gravity=(0, -g, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_mesh(square_floor(0.1), mat)
    m = dem.contact.sphere_mass(R, DENSITY)
    normal = m * g + (4 * math.pi * R * GAMMA if wet else 0.0)
    scene.add_particles([[0, R - normal / 1e4, 0]], R, mat)    # resting at its equilibrium overlap
    sim = scene.simulation(platform="Reference", C=0.05)
    sim.run(0.01)                                            # settle on the floor (and form the bridge)
    sim.velocities = np.array([[0.3, 0, 0]])
    slip = lambda: sim.velocities[0, 0] + sim.angular_velocities[0, 2] * R
    s0 = slip()
    t = 2e-3
    sim.run(t)
    return (s0 - slip()) / t, normal, mu, m


def test_the_capillary_pull_adds_to_the_normal_load_that_limits_sliding():
    """The pull presses the sphere onto the plate: the elastic force there is m g + F_cap, and the Coulomb
    limit, mu times the solids' compressive force, grows by mu F_cap."""
    for wet in (False, True):
        rate, normal, mu, m = _sliding_deceleration(wet)
        expected = 3.5 * mu * normal / m
        print(f"\n{'wet' if wet else 'dry'}: slip decelerates at {rate:.5g} m/s^2, (7/2) mu N / m = {expected:.5g} "
              f"(N = {normal:.4g} N)")
        assert rate == pytest.approx(expected, rel=0.02)


def _wet_bed(threads=None, platform="Reference"):
    """A few wet spheres dropped onto a floor (friction, rolling friction, bridges with the floor)."""
    bridge = dem.LiquidBridge(1e-2 * R ** 3, GAMMA, math.radians(10), viscosity=1e-3)
    mat = dem.Material(density=DENSITY, restitution=0.5, friction=0.3, rolling_friction=0.05, liquid_bridge=bridge)
    scene = dem.Scene(gravity=(0, -9.81, 0), neighbor_list_factor=1.1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_mesh(square_floor(0.02, n=4), mat)
    rng = np.random.default_rng(3)
    grid = np.array([(a, b, c) for b in range(3) for a in range(3) for c in range(3)], float)
    scene.add_particles((grid - [1, 0, 1]) * 2.05e-3 + [0, 1.2e-3, 0] + rng.uniform(-2e-4, 2e-4, grid.shape), R, mat)
    return scene.simulation(platform=platform, threads=threads, C=0.1)


def _state(sim):
    return np.concatenate([sim.positions, sim.velocities, sim.angular_velocities])


def test_wet_history_repeats_exactly_across_step_grouping_checkpoints_and_threads(tmp_path):
    a = _wet_bed()
    a.step(400)
    b = _wet_bed()
    for _ in range(400):
        b.step(1)
    assert np.array_equal(_state(a), _state(b))
    assert a.contact_statistics["liquid_bridges"] > 0
    data = a.context.createCheckpoint()
    a.step(300)
    c = _wet_bed()
    c.context.loadCheckpoint(data)
    c.step(300)
    assert np.array_equal(_state(a), _state(c))
    assert a.contact_statistics["dissipated_energy"] == c.contact_statistics["dissipated_energy"]
    cpu = _wet_bed(threads=1, platform="CPU")
    cpu.step(700)
    assert np.array_equal(_state(a), _state(cpu))
    print(f"\nwet bed after 700 steps: {a.contact_statistics['liquid_bridges']} bridges, "
          f"{a.contact_statistics['pair_contacts']} pair contacts, dissipated {a.contact_statistics['dissipated_energy']}")


def test_a_dry_checkpoint_is_refused_by_a_wet_scene_by_name():
    dry = dem.Material(density=DENSITY, restitution=0.5, friction=0.3)
    scene = dem.Scene(gravity=(0, 0, 0))
    scene.add_particles([[-R, 0, 0], [R + 1e-4, 0, 0]], R, dry)
    sim = scene.simulation(platform="Reference")
    sim.step(2)
    data = sim.context.createCheckpoint()
    wet = _pair(1e-2 * R ** 3, 0.0)
    with pytest.raises(openmm.OpenMMException, match="liquid bridges: the scene has them"):
        wet.context.loadCheckpoint(data)


def test_bridges_cannot_change_in_a_context():
    sim = _pair(1e-2 * R ** 3, 0.0)
    force = sim.dem_force
    force.setMaterialLiquidBridge(0, 2e-2 * (R * 1e9) ** 3, 1.0, 0.0)
    with pytest.raises(openmm.OpenMMException, match="liquid bridges cannot change in a Context"):
        force.updateParametersInContext(sim.context)
    assert _place_pair(sim, 0.0) == pytest.approx(2 * math.pi * R * GAMMA, rel=1e-12)


def test_a_pair_override_sets_or_removes_the_bridge():
    V = 1e-2 * R ** 3
    wet = dem.Material(density=DENSITY, restitution=0.5, friction=0.3, liquid_bridge=dem.LiquidBridge(V, GAMMA, 0.0))
    dry = dem.Material(density=DENSITY, restitution=0.5, friction=0.3)
    other = dem.Material(density=DENSITY, restitution=0.5, friction=0.3)
    scene = dem.Scene(gravity=(0, 0, 0))
    scene.add_particles([[-R + 1e-8, 0, 0]], R, wet)
    scene.add_particles([[R - 1e-8, 0, 0]], R, dry)
    scene.add_particles([[-R + 1e-8, 0.01, 0]], R, wet)
    scene.add_particles([[R - 1e-8, 0.01, 0]], R, other)
    scene.set_pair(wet, other, liquid_bridge=False)
    scene.set_pair(dry, other, liquid_bridge=dem.LiquidBridge(V, 2 * GAMMA, 0.0))
    sim = scene.simulation(platform="Reference")
    force = sim.dem_force
    assert force.getPairLiquidBridge(0, 1)[:2] == (True, pytest.approx(dem.units.to_openmm(V, "volume")))  # the wet one's
    assert force.getPairLiquidBridge(0, 2)[0] is False                                                  # removed
    assert force.getPairLiquidBridge(1, 2)[2] == pytest.approx(dem.units.to_openmm(2 * GAMMA, "surface_tension"))
    sim.step(1)
    assert sim.contact_statistics["liquid_bridges"] == 1        # wet-dry only


@pytest.mark.parametrize("kwargs, message", [
    (dict(volume=-1e-12), "liquid bridge volume must be positive (m^3), got -1e-12"),
    (dict(volume=0.0), "liquid bridge volume must be positive (m^3), got 0.0"),
    (dict(surface_tension=0.0), "surface_tension must be positive (N/m), got 0.0"),
    (dict(surface_tension=-0.07), "surface_tension must be positive (N/m), got -0.07"),
    (dict(contact_angle=math.pi / 2), f"contact_angle must be less than 1.5708 rad, got {math.pi / 2}"),
    (dict(contact_angle=-0.1), "contact_angle must be at least 0 rad, got -0.1"),
    (dict(viscosity=-1e-3), "viscosity must be at least 0 Pa s, got -0.001"),
    (dict(volume=float("nan")), "liquid bridge volume"),
])
def test_bad_bridge_input_is_an_error_naming_the_value(kwargs, message):
    values = dict(volume=1e-12, surface_tension=GAMMA, contact_angle=0.0) | kwargs
    with pytest.raises(ValueError) as info:
        dem.LiquidBridge(**values)
    print(f"\n{kwargs}: {info.value}")
    assert message in str(info.value)


def test_bad_bridge_input_to_the_engine_is_an_error_naming_the_value():
    force = dem.DemForce()
    force.addMaterial(0.5, 0.3, 0.0)
    for args, message in (((-1.0, 1.0, 0.0), "volume of material 0 must be >= 0 (0: no bridge) and finite, got -1"),
                          ((1.0, 0.0, 0.0), "surface tension of material 0 must be positive and finite, got 0"),
                          ((1.0, 1.0, 2.0), "contact angle of material 0 must be in [0, pi/2) rad, got 2")):
        with pytest.raises(openmm.OpenMMException, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
            force.setMaterialLiquidBridge(0, *args)


def test_fixed_particles_refuse_velocities_and_a_non_boolean():
    mat = dem.Material()
    scene = dem.Scene()
    with pytest.raises(ValueError, match="fixed particles do not move"):
        scene.add_particles([[0, 0, 0]], R, mat, velocities=[[1, 0, 0]], fixed=True)
    with pytest.raises(TypeError, match="fixed must be True or False, got 1"):
        scene.add_particles([[0, 0, 0]], R, mat, fixed=1)


def test_bridges_survive_xml_serialization():
    force = dem.DemForce()
    for _ in range(3):
        force.addMaterial(0.5, 0.3, 0.0)
    force.setMaterialLiquidBridge(0, 10.0, 2.0, 0.3, 0.01)
    force.setPairLiquidBridge(1, 2, 20.0, 3.0, 0.1, 0.0)
    force.setPairLiquidBridge(0, 2, 0.0, 0.0, 0.0)      # none between these
    restored = openmm.XmlSerializer.deserialize(openmm.XmlSerializer.serialize(force))   # keeps it alive
    copy = dem.DemForce.cast(restored)
    for a in range(3):
        assert copy.getMaterialLiquidBridge(a) == force.getMaterialLiquidBridge(a)
        for b in range(3):
            assert copy.getPairLiquidBridge(a, b) == force.getPairLiquidBridge(a, b)
    assert copy.getPairLiquidBridge(0, 1) == (True, 10.0, 2.0, 0.3, 0.01)   # the wet material's
    assert copy.getPairLiquidBridge(2, 1) == (True, 20.0, 3.0, 0.1, 0.0)
    assert copy.getPairLiquidBridge(0, 2)[0] is False and copy.getPairLiquidBridge(0, 0)[0] is True


def test_fixed_particles_hold_still_on_the_cpu_platform_too():
    mat = dem.Material(density=DENSITY, restitution=0.3, friction=0.3, liquid_bridge=dem.LiquidBridge(1e-3 * R ** 3, GAMMA, 0.0))
    scene = dem.Scene(gravity=(0, -9.81, 0))
    scene.add_particles([[0, 0, 0], [2.2e-3, 0, 0]], R, mat, fixed=True)
    scene.add_particles([[1.1e-3, 2 * R, 0]], R, mat)
    sim = scene.simulation(platform="CPU", threads=2)
    sim.run(0.02)
    assert np.all(sim.positions[:2] == [[0, 0, 0], [2.2e-3, 0, 0]]) and np.all(sim.angular_velocities[:2] == 0)
    assert sim.positions[2, 1] < 2 * R and sim.contact_statistics["pair_contacts"] == 2   # resting on both


def _pile(wet, duration=0.3):
    """A column of 222 spheres (r = 1 mm, 6 layers of a centre and three rings) collapses onto a plate;
    returns the pile's slope angle after 0.3 s in degrees, atan(height of the highest centre above the
    plate / the radius holding 95 % of the centres), and the simulation."""
    bridge = dem.LiquidBridge(1e-2 * R ** 3, GAMMA, 0.0) if wet else None
    mat = dem.Material(density=1000.0, restitution=0.3, friction=0.5, rolling_friction=0.3, liquid_bridge=bridge)
    scene = dem.Scene(stiffness=2e3, gravity=(0, -9.81, 0), rolling_model="fixed_arm")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_mesh(square_floor(0.06, n=2), mat)
    rng = np.random.default_rng(5)
    layer = [(0.0, 0.0)]
    for ring in (1, 2, 3):
        angles = (np.arange(6 * ring) + 0.5 * (ring % 2)) * 2 * math.pi / (6 * ring)
        layer += [(2.25e-3 * ring * math.cos(a), 2.25e-3 * ring * math.sin(a)) for a in angles]
    x = np.array([(px, R * 1.05 + 2.1e-3 * k, pz) for k in range(6) for px, pz in layer])
    x[:, [0, 2]] += rng.uniform(-1e-4, 1e-4, (len(x), 2))
    scene.add_particles(x, R, mat)
    sim = scene.simulation(platform="CPU", threads=1, C=0.2)
    sim.run(duration)
    p = sim.positions
    rho = np.hypot(p[:, 0], p[:, 2])
    height = float(np.max(p[:, 1])) - R
    return math.degrees(math.atan2(height, float(np.percentile(rho, 95)))), sim


def test_a_wet_pile_holds_a_steeper_slope_than_a_dry_one():
    dry, _ = _pile(False)
    wet, sim = _pile(True)
    print(f"\npile slope after 0.3 s: dry {dry:.1f} deg, wet {wet:.1f} deg "
          f"({sim.contact_statistics['liquid_bridges']} bridges among 222 spheres)")
    assert wet > dry + 10.0


@pytest.mark.parametrize("argv, words", [
    (["--surface-tension", "0.05"], "give its --bridge-volume too"),
    (["--bridge-volume", "1e-11", "--contact-angle", "90"], "contact_angle_deg (degrees) must be less than 90"),
    (["--bridge-volume=-1e-11"], "must not be negative, got -1e-11"),
    (["--bridge-volume", "-1e-11"], "must not be negative, got -1e-11"),   # not read as an option
    (["--bridge-volume", "1e-11", "--liquid-viscosity", "-2.5E-3"], "must not be negative, got -2.5E-3"),
    (["--bridge-volume", "1e-11", "--surface-tension", "0"], "must be positive"),
])
def test_bad_wet_arguments_give_one_line_and_status_2(argv, words, capsys):
    from openmmdem import cli

    assert cli.main(["mipro", *argv]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and words in err, err


def test_a_wet_dry_run_states_the_binder_and_builds_a_wet_scene(tmp_path):
    from openmmdem import cli
    from openmmdem.study import preset
    from openmmdem.study.procedure import build_scene

    assert cli.main(["mipro", "--bridge-volume", "1e-11", "--contact-angle", "10", "--dry-run", "--out", str(tmp_path)]) == 0
    import json

    p = json.loads((tmp_path / "summary.json").read_text())["parameters"]
    assert (p["bridge_volume"], p["surface_tension"], p["contact_angle_deg"]) == (1e-11, 0.072, 10.0)
    assert any("wet bed" in line for line in p["trades_away"])
    scene = build_scene(preset("quick", n_particles=50, bridge_volume=1e-11))
    granule = scene.materials[0]
    assert granule.liquid_bridge.volume == 1e-11 and scene.meshes[0].material.liquid_bridge is None
    assert build_scene(preset("quick", n_particles=50)).has_liquid_bridges is False
