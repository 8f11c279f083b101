"""Particle-particle contact physics on the Reference platform, against theory."""
import math

import numpy as np
import pytest

import openmmdem as dem
from helpers import pair_apart, run_until_separated, two_sphere_collision

# The error against Eq. 12 is a sawtooth in the phase with a narrow spike where the contact end
# crosses a step boundary: 40 phases resolve its mean (11 can miss the spike).
PHASES = np.arange(40) / 40.0


def measured_restitution(e, density2=1750.0, C=0.05, phase=0.0, damping="predicted"):
    sim, m1, m2, dt = two_sphere_collision(e, density2=density2, C=C, phase=phase, damping=damping)
    v0 = sim.velocities
    run_until_separated(sim, pair_apart)
    v = sim.velocities
    return -(v[1, 0] - v[0, 0]) / (v0[1, 0] - v0[0, 0])


def elastic_energy_error(C, phase):
    sim, m1, m2, dt = two_sphere_collision(1.0, density2=3000.0, C=C, phase=phase)
    masses = sim.masses
    e0 = sim.kinetic_energy
    p0 = (masses[:, None] * sim.velocities).sum(axis=0)
    run_until_separated(sim, pair_apart, chunk=max(1, int(0.5 / C)))
    p1 = (masses[:, None] * sim.velocities).sum(axis=0)
    np.testing.assert_allclose(p1, p0, rtol=0, atol=1e-13 * np.abs(masses[0] * 0.2))
    return sim.kinetic_energy / e0 - 1.0


def test_elastic_impact_conserves_energy_and_momentum():
    """Velocity Verlet loses or gains O(C^2) of the energy where the spring switches on and off (the
    force's slope jumps there), depending on where in a step that happens; measured here: the worst
    phase is about 0.15 C^2.  So 1e-6 needs C of order 1e-3."""
    worst = {}
    for C in (0.05, 0.02, 0.005):
        worst[C] = max(abs(elastic_energy_error(C, p)) for p in np.arange(5) / 5)
        print(f"C = {C}: worst energy error over 5 phases {worst[C]:.2e} = {worst[C] / C**2:.3f} C^2")
        assert worst[C] < 0.3 * C**2
    assert abs(elastic_energy_error(0.001, 0.3)) < 1e-6


@pytest.mark.parametrize("density2", [1750.0, 5250.0], ids=["equal-masses", "mass-ratio-3"])
@pytest.mark.parametrize("e", [0.1, 0.5, 0.9])
def test_restitution_matches_eq12_averaged_over_contact_phases(e, density2):
    values = np.array([measured_restitution(e, density2=density2, phase=p) for p in PHASES])
    errors = values / e - 1.0
    print(f"e={e} m2/m1={density2 / 1750:.0f}: mean error {errors.mean():+.3%}, worst {np.abs(errors).max():.3%}")
    assert abs(errors.mean()) < 0.005


def test_predicted_damping_velocity_removes_the_half_step_bias():
    """LIGGGHTS' half-step dashpot velocity under-damps... over-damps: it is biased low at e = 0.1."""
    table = []
    for C in (0.02, 0.05, 0.1, 0.2):
        row = [C]
        for scheme in ("half_step", "predicted"):
            vals = np.array([measured_restitution(0.1, C=C, phase=p, damping=scheme) for p in PHASES[::4]])
            row += [vals.mean() / 0.1 - 1, np.abs(vals / 0.1 - 1).max()]
        table.append(row)
    print("\n   C   half-step mean/worst   predicted mean/worst (e = 0.1)")
    for C, hm, hw, pm, pw in table:
        print(f"{C:5.2f}   {hm:+8.2%} {hw:7.2%}        {pm:+8.2%} {pw:7.2%}")
    half_mean_at_01 = table[2][1]
    pred_mean_at_01 = table[2][3]
    assert half_mean_at_01 < -0.05          # the known bias of the half-step scheme
    assert abs(pred_mean_at_01) < abs(half_mean_at_01) / 3


def compressive_impulse_fraction(e):
    """(integral of max(F_n, 0)) / (integral of F_n) over one linear spring-dashpot contact that ends
    when the overlap returns to zero: the dashpot makes the last part of the contact tensile."""
    zeta = dem.contact.damping_ratio(e)
    wd = math.sqrt(1 - zeta**2)
    t = np.linspace(0, math.pi / wd, 200001)
    delta = np.exp(-zeta * t) * np.sin(wd * t) / wd
    rate = np.exp(-zeta * t) * (np.cos(wd * t) - zeta * np.sin(wd * t) / wd)
    force = delta + 2 * zeta * rate
    return np.trapezoid(np.maximum(force, 0), t) / np.trapezoid(force, t)


@pytest.mark.parametrize("e", [0.9, 0.5])
def test_oblique_impact_in_gross_sliding(e):
    """Tangential impulse = mu x normal impulse, and the spin matches the friction torque.

    The Coulomb limit acts on the compressive part of the normal force only, so the friction impulse
    is mu times the compressive normal impulse, which exceeds the net normal impulse by the tensile
    dashpot tail at the end of the contact: 0.4 % at e = 0.9, 3.4 % at e = 0.5 (computed here)."""
    mu, r = 0.3, 1e-3
    # gross sliding needs a tangential speed above 7/2 mu (1 + e) v_n = 0.32 m/s here
    sim, m1, m2, dt = two_sphere_collision(e, friction=mu, tangential=1.0, C=0.02)
    v0 = sim.velocities
    while pair_apart(sim):
        sim.step(1)
    # The line of centres turns while the spheres slide past each other: split each step's impulse
    # along the normal of that step, so that no normal impulse is counted as tangential.
    jn, jt_vec = 0.0, np.zeros(3)
    x, v_prev = sim.positions, sim.velocities
    n_prev = (x[0] - x[1]) / np.linalg.norm(x[0] - x[1])
    first_n = n_prev
    while True:
        sim.step(1)
        x, v_now = sim.positions, sim.velocities
        n_now = (x[0] - x[1]) / np.linalg.norm(x[0] - x[1])
        n = (n_prev + n_now) / np.linalg.norm(n_prev + n_now)
        dJ = m1 * (v_now[0] - v_prev[0])
        jn += dJ @ n
        jt_vec += dJ - (dJ @ n) * n
        v_prev, n_prev = v_now, n_now
        if pair_apart(sim):
            break
    v = sim.velocities
    w = sim.angular_velocities
    jt = np.linalg.norm(jt_vec)
    print(f"e={e}: J_t / (mu J_n) = {jt / (mu * jn):.4f} (theory {compressive_impulse_fraction(e):.4f}), "
          f"line of centres turned {np.degrees(np.arccos(first_n @ n_now)):.2f} deg")
    expected = compressive_impulse_fraction(e)
    assert jt / (mu * jn) == pytest.approx(expected, abs=0.01)
    if e == 0.9:
        assert jt / (mu * jn) == pytest.approx(1.0, abs=0.01)
    # solid sphere: I dw = arm * J_t with arm = r - delta/2, i.e. dw = 5 J_t / (2 m r) to O(delta/r)
    dw_expected = 5.0 * jt / (2.0 * m1 * r)
    assert abs(w[0, 2]) == pytest.approx(dw_expected, rel=0.01)
    assert w[0, 2] == pytest.approx(w[1, 2], rel=1e-9)   # equal spheres spin alike
    # still sliding at the end: the contact point's relative velocity never reversed
    slip = (v[1, 1] - v[0, 1]) - r * (w[0, 2] + w[1, 2])
    assert slip * (v0[1, 1] - v0[0, 1]) > 0


def _momenta(sim):
    m = sim.masses
    inertia = 0.4 * m * sim.radii**2
    x, v, w = sim.positions, sim.velocities, sim.angular_velocities
    p = (m[:, None] * v).sum(axis=0)
    L = (np.cross(x, m[:, None] * v) + inertia[:, None] * w).sum(axis=0)
    return p, L


def test_newtons_third_law_in_a_frictional_rolling_cloud():
    rng = np.random.default_rng(7)
    mat = dem.Material(density=1750.0, restitution=0.6, friction=0.5, rolling_friction=0.2)
    scene = dem.Scene(gravity=(0, 0, 0))
    # 50 spheres of mixed size on a jittered lattice, pushed together
    grid = np.stack(np.meshgrid(np.arange(5), np.arange(5), np.arange(2), indexing="ij"), -1).reshape(-1, 3)
    pos = grid * 2.05e-3 + rng.uniform(-1e-4, 1e-4, (50, 3))
    radii = rng.uniform(0.9e-3, 1.1e-3, 50)
    vel = -(pos - pos.mean(axis=0)) * 200.0 + rng.normal(0, 0.05, (50, 3))
    spin = rng.normal(0, 100.0, (50, 3))
    scene.add_particles(pos, radius=radii, material=mat, velocities=vel, angular_velocities=spin)
    sim = scene.simulation(C=0.05)
    p0, L0 = _momenta(sim)
    sim.step(2000)
    stats = sim.contact_statistics
    p1, L1 = _momenta(sim)
    scale_p = np.linalg.norm((sim.masses[:, None] * np.abs(vel)).sum(axis=0))
    scale_L = np.abs(np.cross(pos, sim.masses[:, None] * vel)).sum()
    assert np.linalg.norm(p1 - p0) / scale_p < 1e-9
    assert np.linalg.norm(L1 - L0) / scale_L < 1e-9
    assert stats["neighbor_list_builds"] >= 1


def test_rolling_friction_decelerates_and_never_reverses():
    """Two spheres pressed together, counter-rotating: rolling friction brings the relative spin to rest."""
    import openmm

    r, k = 1e-3, 1e4
    mat = dem.Material(density=1750.0, restitution=0.3, friction=0.0, rolling_friction=1.0)
    scene = dem.Scene(stiffness=k, gravity=(0, 0, 0), rolling_model="fixed_arm")
    press = 0.005  # N, pushing the spheres together
    delta = press / k
    scene.add_particles([[-r + delta / 2, 0, 0], [r - delta / 2, 0, 0]], radius=r, material=mat,
                        angular_velocities=[[0, 0, 5000.0], [0, 0, -5000.0]])
    sim = scene.simulation(C=0.05)
    # the plain OpenMM System underneath takes any extra force: a constant press on each sphere
    push = openmm.CustomExternalForce("-fx*x")
    push.addPerParticleParameter("fx")
    f = dem.units.to_openmm(press, "force")
    push.addParticle(0, [f])
    push.addParticle(1, [-f])
    sim.system.addForce(push)
    sim.context.reinitialize(preserveState=True)
    inertia = 0.4 * sim.masses[0] * r**2
    arm = 1.0 * r / 2  # fixed_arm: coefficient x effective radius
    rate = 2 * press * arm / inertia  # d(w1 - w2)/dt while rolling
    history = []
    for _ in range(400):
        sim.step(25)
        w = sim.angular_velocities
        history.append(w[0, 2] - w[1, 2])
    history = np.array(history)
    t_stop = 10000.0 / rate
    assert t_stop < 0.8 * 400 * 25 * sim.timestep
    assert history[-1] == pytest.approx(0.0, abs=1e-9 * 10000)
    assert np.all(history >= -1e-9 * 10000)              # never reversed
    # the early deceleration follows F_n * arm / I (within the settling of the press)
    t = np.arange(1, 401) * 25 * sim.timestep
    early = t < 0.5 * t_stop
    slope = np.polyfit(t[early], history[early], 1)[0]
    assert slope == pytest.approx(-rate, rel=0.05)
