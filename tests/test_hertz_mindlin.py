"""The Hertz-Mindlin contact model against the single-impact benchmarks of Chung & Ooi (2011): analytic
Hertz impacts, restitution, and oblique impacts against an independent solution of the same equations.

Run with ``pytest -s`` to see the numbers (docs/contact_models.md has them as tables)."""
import math

import numpy as np
import pytest

import openmmdem as dem
from openmmdem.study import impacts as hb

SPEED = 3.9     # m/s
FRICTION = 0.092


def test_two_sphere_elastic_impact_matches_hertz_theory():
    """Duration 2.868 (m*^2/(R* E*^2 v))^(1/5), largest overlap (15 m* v^2/(16 E* sqrt R*))^(2/5) and largest
    force 4/3 E* sqrt(R*) delta_max^(3/2) within 1 % at small steps; the error shrinks with the step."""
    print("\nsteps/contact  duration err  max overlap err  max force err")
    errors = []
    for n in (20, 50, 200, 1000):
        duration, overlap, force, (t_theory, d_theory, f_theory) = hb.two_sphere_impact(10.0, n)
        err = (duration / t_theory - 1, overlap / d_theory - 1, force / f_theory - 1)
        errors.append(err)
        print(f"{n:13d}  {err[0]:+12.2e}  {err[1]:+15.2e}  {err[2]:+13.2e}")
    assert all(abs(x) < 0.01 for x in errors[-1])
    assert all(abs(x) < 1e-3 for x in errors[-1])
    # converges: the error at 1000 steps per contact is well below that at 20
    assert max(abs(x) for x in errors[-1]) < 0.2 * max(abs(x) for x in errors[0])


@pytest.mark.parametrize("restitution", [0.1, 0.3, 0.5, 0.7, 0.9])
def test_sphere_plane_restitution(restitution):
    """The Hertz-Mindlin dashpot, fed d(delta)/dt positive approaching, returns the requested e."""
    vn, vt, w, dissipated, lost = hb.sphere_plane_impact(SPEED, 0.0, restitution, 0.0, steps_per_contact=400)
    e = vn / SPEED
    print(f"\ne requested {restitution:.1f}  obtained {e:.4f}  ({e / restitution - 1:+.2%})")
    assert e == pytest.approx(restitution, rel=0.005)


def test_normal_impact_dissipation_equals_kinetic_energy_lost():
    vn, vt, w, dissipated, lost = hb.sphere_plane_impact(SPEED, 0.0, 0.5, 0.0, steps_per_contact=400)
    print(f"\ndissipated {dissipated['total']:.6g} J, kinetic energy lost {lost:.6g} J")
    assert dissipated["normal_damping"] == pytest.approx(lost, rel=1e-3)
    assert dissipated["sliding"] == dissipated["tangential_damping"] == dissipated["rolling"] == 0.0


ANGLES = [5, 15, 25, 35, 45, 55, 65, 75, 85]


def test_oblique_impacts_match_an_independent_solution_and_the_sliding_limit():
    """Rebound tangential velocity and spin at incidence angles 5-85 degrees (from the normal), e = 0.5,
    mu = 0.092: within 1 % of the same single-contact equations integrated by solve_ivp (stick and slip as
    event-switched phases), for sticking and sliding contacts alike.  Where the contact slides throughout
    (tan(theta) > 3.5 mu (1 + e)) the rigid-body limit v_t' = v_t - mu (1 + e) v_n is approached from
    below, not reached: the Mindlin spring, with the dashpot inside the Coulomb limit as LIGGGHTS has
    it, keeps the tangential force under the limit for part of a sliding contact (the friction impulse
    over mu times the normal impulse is printed: 0.88 at 35 degrees, 0.97 at 85)."""
    e = 0.5
    print("\nangle  vt engine   vt ode     vt sliding  w engine   w ode      impulse ratio")
    ratios = []
    for angle in ANGLES:
        th = math.radians(angle)
        vn0, vt0 = SPEED * math.cos(th), SPEED * math.sin(th)
        vn, vt, w, dissipated, lost = hb.sphere_plane_impact(SPEED, angle, e, FRICTION, steps_per_contact=1000)
        ode_vt, ode_w, ratio = hb.oblique_ode(SPEED, angle, e, FRICTION)
        sliding_vt = vt0 - FRICTION * (1 + vn / vn0) * vn0
        print(f"{angle:5d}  {vt:9.5f}  {ode_vt:9.5f}  {sliding_vt:10.5f}  {w:9.4f}  {ode_w:9.4f}  {ratio:.4f}")
        assert vt == pytest.approx(ode_vt, rel=0.01)
        assert w == pytest.approx(ode_w, rel=0.01)
        # the spin is the torque of the friction impulse: 5 (vt0 - vt) / (2 R) up to the arm R - delta
        assert -w * hb.R == pytest.approx(2.5 * (vt0 - vt), rel=0.01)
        assert dissipated["total"] == pytest.approx(lost, rel=1e-3)
        if math.tan(th) > 3.5 * FRICTION * (1 + e):
            # sliding: less friction than the rigid-body limit, never more, nearer to it the more it slides
            assert vt >= sliding_vt
            assert ratio < 1.0
            ratios.append(ratio)
    assert len(ratios) >= 5 and all(b > a for a, b in zip(ratios, ratios[1:])) and ratios[-1] > 0.95


def test_oblique_impact_near_the_stick_slip_change_needs_small_steps():
    """Near 10 degrees the contact passes from slip to stick late, and the rebound is sensitive to when: at
    1000 steps per contact the engine is 7 % (v_t) and 11 % (spin) from the ODE, at 10,000 within 1 %."""
    ode_vt, ode_w, _ = hb.oblique_ode(SPEED, 10, 0.5, FRICTION)
    coarse = hb.sphere_plane_impact(SPEED, 10, 0.5, FRICTION, steps_per_contact=1000)
    fine = hb.sphere_plane_impact(SPEED, 10, 0.5, FRICTION, steps_per_contact=10000)
    print(f"\n10 deg: ODE vt {ode_vt:.5f} w {ode_w:.4f}; 1000 steps {coarse[1]:.5f} {coarse[2]:.4f}; "
          f"10000 steps {fine[1]:.5f} {fine[2]:.4f}")
    assert abs(fine[1] - ode_vt) < abs(coarse[1] - ode_vt)
    assert fine[1] == pytest.approx(ode_vt, rel=0.01)
    assert fine[2] == pytest.approx(ode_w, rel=0.01)


# ---------------------------------------------------------------------------------- inputs

def test_hertz_scene_needs_elastic_materials_and_refuses_stiffness():
    plain = dem.Material(density=2700.0, name="plain")
    scene = dem.Scene(contact_model="hertz_mindlin")
    with pytest.raises(ValueError, match="'plain' has no youngs_modulus"):
        scene.add_particles([[0, 0, 0]], 1e-3, plain)
    for kw in ({"stiffness": 1e4}, {"tangential_stiffness": 1e3}):
        with pytest.raises(ValueError, match="comes from the materials' youngs_modulus"):
            dem.Scene(contact_model="hertz_mindlin", **kw)
    steel = dem.Material(youngs_modulus=2e11, poisson_ratio=0.3)
    with pytest.raises(ValueError, match="wall's stiffness comes from its material"):
        scene.add_mesh(hb.floor(), steel, stiffness=1e5, check=False)
    with pytest.raises(ValueError, match="contact_model must be one of"):
        dem.Scene(contact_model="hertz")


@pytest.mark.parametrize("kw, match", [
    ({"youngs_modulus": 0.0}, "youngs_modulus must be (positive|greater than 0)"),
    ({"youngs_modulus": -1e7}, "youngs_modulus must be (positive|greater than 0)"),
    ({"youngs_modulus": True}, "youngs_modulus must be a number"),
    ({"poisson_ratio": 0.5}, "poisson_ratio must be less than 0.5"),
    ({"poisson_ratio": -1.0}, "poisson_ratio must be greater than -1"),
    ({"poisson_ratio": float("nan")}, "poisson_ratio must be a finite number"),
])
def test_bad_elastic_constants_are_refused_by_name(kw, match):
    with pytest.raises(ValueError, match=match):
        dem.Material(**kw)


def test_elastic_constants_accept_quantities_and_numpy_scalars():
    from openmm import unit

    a = dem.Material(youngs_modulus=70 * unit.gigapascal if hasattr(unit, "gigapascal") else 7e10 * unit.pascal,
                     poisson_ratio=np.float32(0.25))
    assert a.youngs_modulus == pytest.approx(7e10)
    assert a.poisson_ratio == pytest.approx(0.25)
    with pytest.raises(TypeError):
        dem.Material(youngs_modulus=1.0 * unit.meter)


def test_rayleigh_timestep_and_the_default_step():
    # pi r sqrt(rho/G)/(0.1631 nu + 0.8766) by hand, G = E/(2(1 + nu))
    r, rho, E, nu = 1e-3, 2500.0, 1e7, 0.3
    G = E / 2.6
    expected = math.pi * r * math.sqrt(rho / G) / (0.1631 * nu + 0.8766)
    assert dem.contact.rayleigh_timestep(r, rho, E, nu) == pytest.approx(expected, rel=1e-12)
    mat = dem.Material(density=rho, youngs_modulus=E, poisson_ratio=nu)
    scene = dem.Scene(contact_model="hertz_mindlin")
    scene.add_particles([[0, 0, 0], [0, 3e-3, 0]], r, mat)
    sim = scene.simulation()
    assert sim.timestep == pytest.approx(0.2 * expected, rel=1e-12)


def test_hertz_stability_guard_uses_the_impact_speed():
    mat = dem.Material(density=2700.0, youngs_modulus=hb.E, poisson_ratio=hb.NU)
    scene = dem.Scene(contact_model="hertz_mindlin", gravity=(0, 0, 0))
    scene.add_particles([[0, 0, 0], [0.25, 0, 0]], 0.1, mat, velocities=[[1.0, 0, 0], [-1.0, 0, 0]])
    critical = scene.critical_timestep()
    assert scene.expected_impact_speed() == pytest.approx(1.0)
    # faster impacts are stiffer: a smaller critical step
    assert scene.critical_timestep(impact_speed=10.0) < critical
    with pytest.raises(ValueError, match="stiffest Hertz contact"):
        scene.simulation(timestep=1.01 * critical)


@pytest.mark.parametrize("law, match", [
    ("4/3*E*sqrt(R)*delta^", "does not parse"),
    ("4/3*E*sqrt(R)*overlap^1.5", "unknown variable 'overlap'"),
    ("frob(delta)", "unknown function|does not parse"),
])
def test_bad_normal_laws_are_refused_by_name(law, match):
    with pytest.raises(ValueError, match=match):
        dem.Scene(normal_law=law)


def test_normal_law_with_a_custom_nonbonded_spring_is_refused():
    with pytest.raises(ValueError, match="cannot be combined with normal_force='custom'"):
        dem.Scene(normal_law="1e4*delta", normal_force="custom")


def test_a_normal_law_giving_nan_is_reported_with_its_inputs():
    import openmm

    mat = dem.Material(density=2700.0, restitution=0.5, friction=0.0)
    scene = dem.Scene(normal_law="1e4*delta*sqrt(delta - 1)", gravity=(0, 0, 0))   # NaN for delta < 1 m
    scene.add_particles([[0, 0, 0], [1.9e-3, 0, 0]], 1e-3, mat)
    sim = scene.simulation(timestep=1e-7)
    with pytest.raises(openmm.OpenMMException, match=r"gave NaN at delta = .*ddelta"):
        sim.step(1)


def test_the_custom_path_carries_the_hertz_spring_the_engine_limits_with():
    """normal_force="custom" in a Hertz-Mindlin scene: the CustomNonbondedForce carries 8/15 E* sqrt(R*)
    delta^(5/2), whose derivative is the Hertz force the engine uses for the dashpot and the limits, so an
    oblique frictional impact comes out as on the native path (Reference: both in double precision)."""
    def run(normal_force):
        mat = dem.Material(density=2700.0, restitution=0.5, friction=0.3, youngs_modulus=hb.E, poisson_ratio=hb.NU)
        scene = dem.Scene(contact_model="hertz_mindlin", gravity=(0, 0, 0), normal_force=normal_force)
        scene.add_particles([[-0.1 - 1e-6, 0, 0], [0.1 + 1e-6, 0, 0]], 0.1, mat,
                            velocities=[[1.0, 0.3, 0], [-1.0, -0.3, 0]])
        tc = dem.contact.hertz_contact_time(dem.contact.sphere_mass(0.1, 2700.0) / 2, 0.05,
                                            dem.contact.effective_youngs_modulus(hb.E, hb.NU, hb.E, hb.NU), 2.0)
        sim = scene.simulation(timestep=tc / 400, impact_speed=2.0)
        sim.step(700)
        return sim.velocities, sim.angular_velocities
    (v1, w1), (v2, w2) = run("native"), run("custom")
    print(f"\nnative v {v1[0]}, w {w1[0]}; custom v {v2[0]}, w {w2[0]}")
    assert np.abs(w1).max() > 1.0                 # the contact slid and spun the spheres
    assert np.allclose(v2, v1, rtol=1e-9, atol=1e-9 * np.abs(v1).max())
    assert np.allclose(w2, w1, rtol=1e-9, atol=1e-9 * np.abs(w1).max())


def test_the_contact_model_survives_xml_serialization():
    """contact model, normal law and every material's E and nu are written and read back by XmlSerializer."""
    import openmm

    mat = dem.Material(density=2700.0, youngs_modulus=hb.E, poisson_ratio=hb.NU, name="al")
    scene = dem.Scene(contact_model="hertz_mindlin", normal_law="4/3*E*sqrt(R)*delta^1.5")
    scene.add_particles([[0, 0, 0], [0.3, 0, 0]], 0.1, mat)
    system, force, _ = scene.create_system()
    force.addMaterial(0.5, 0.1, 0.0)   # one without E and nu stays without them
    copy = openmm.XmlSerializer.deserialize(openmm.XmlSerializer.serialize(force))
    back = dem.DemForce.cast(copy)
    assert back.getContactModel() == dem.DemForce.ContactHertzMindlin
    assert back.getNormalLaw() == force.getNormalLaw() != ""
    assert back.getMaterialElasticity(0) == force.getMaterialElasticity(0)
    assert back.getMaterialHasElasticity(0) and not back.getMaterialHasElasticity(1)
