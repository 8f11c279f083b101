"""Energy balance of a stirred bed: the impeller's work -integral(tau . omega) dt equals the change
of kinetic (translational and rotational), gravitational and stored elastic energy, plus what the
contacts dissipate.  Small bed (200 particles on the blades), Reference platform."""
import warnings

import numpy as np
import pytest
from openmm import unit

from openmmdem.motion import angular_velocity_vector
from openmmdem.study import RunOptions, preset
from openmmdem.study.procedure import IMPELLER, make_simulation
from openmmdem.units import from_openmm

RPM = 250.0


def _energies(sim, g):
    """(kinetic incl. rotational, gravitational potential, stored elastic) in J."""
    st = sim.context.getState(getEnergy=True)
    elastic = from_openmm(st.getPotentialEnergy().value_in_unit(unit.kilojoule_per_mole), "energy")
    kinetic = sim.kinetic_energy + sim.rotational_kinetic_energy
    return np.array([kinetic, float(np.sum(sim.masses * g * sim.positions[:, 1])), elastic])


def _stir(**physics):
    """Drop 200 particles onto the resting impeller for 0.05 s, then turn it at 250 RPM for 0.02 s.
    Returns the impeller's work (J), the energy gained (J) and the energy dissipated by term (J),
    all over the stirred window."""
    p = preset("quick", n_particles=200, **physics)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = make_simulation(p, RunOptions(platform="Reference"))
    sim.step(sim.steps_for(0.05))
    sim.set_rpm(IMPELLER, RPM)
    sim.mean_mesh_loads(reset=True)
    before, d0 = _energies(sim, p.gravity), sim.contact_statistics["dissipated_energy"]
    sim.step(sim.steps_for(0.02))
    loads = sim.mean_mesh_loads(reset=True)
    after, d1 = _energies(sim, p.gravity), sim.contact_statistics["dissipated_energy"]
    omega = angular_velocity_vector(RPM, sim.scene.meshes[IMPELLER].motion.axis)
    # the impeller is the only wall that moves: its work on the particles is
    # sum F_wall->particle . (omega x (x - o)) dt = -tau . omega dt, tau the particles' torque on it
    work = float(-loads["torques"][IMPELLER] @ omega) * loads["steps"] * sim.timestep
    return work, float(np.sum(after - before)), {k: d1[k] - d0[k] for k in d1}


def test_without_dissipation_the_impeller_work_is_the_energy_gained():
    # e = 1 (no dashpot) and no friction: nothing dissipates, so W = delta(KE + PE + elastic)
    work, gained, dissipated = _stir(restitution=1.0, friction_particle_particle=0.0,
                                     friction_particle_geometry=0.0, rolling_friction=0.0)
    assert work > 1e-5                           # the blades push the bed: ~1.8e-4 J here
    assert abs(dissipated["total"]) < 1e-6 * work
    # tolerance: 1% of the work (the time integration's energy error; measured ~0.1%)
    assert gained == pytest.approx(work, rel=0.01)


@pytest.mark.parametrize("rolling", [0.0, 0.05])
def test_with_damping_and_friction_the_work_is_the_energy_gained_plus_the_dissipated(rolling):
    # Table 2's e = 0.9 and mu = 0.3 (and a rolling friction): the engine's account of what its
    # dashpots, sliding and rolling friction took closes the balance
    work, gained, dissipated = _stir(restitution=0.9, friction_particle_particle=0.3,
                                     friction_particle_geometry=0.3, rolling_friction=rolling)
    assert dissipated["normal_damping"] > 0 and dissipated["sliding"] > 0
    assert (dissipated["rolling"] > 0) == (rolling > 0)
    assert dissipated["total"] > 0.3 * work               # a damped bed loses much of the work
    # tolerance: 1% of the work (measured 0.5%; 0.1% without dissipation)
    assert gained + dissipated["total"] == pytest.approx(work, rel=0.01), (work, gained, dissipated)


def test_a_wet_bed_closes_the_balance_with_the_work_of_its_liquid_bridges():
    # Water bridges (V = 1e-11 m^3, gamma = 0.072 N/m, theta = 0, viscosity 1e-3 Pa s) on Table 2's bed: the
    # capillary pull's work against the motion (returned while the bodies approach, lost at each rupture)
    # and the liquid's viscous work join the dissipated terms, and the balance closes as for the dry bed.
    # The walls' velocity is taken at the contact point: at the element's reference point (the paper's
    # choice) the work of a wall's normal force is counted with the reference point's velocity, and the
    # bridges' pull on the blades makes that mismatch 4 % of the work here (0.6 % at the contact point,
    # the dry bed's 0.5 % with either).
    work, gained, dissipated = _stir(restitution=0.9, friction_particle_particle=0.3, friction_particle_geometry=0.3,
                                     bridge_volume=1e-11, surface_tension=0.072, liquid_viscosity=1e-3,
                                     wall_velocity="contact_point")
    print(f"\nwet bed: impeller work {work:.4e} J, gained {gained:.4e} J, dissipated {dissipated}")
    assert dissipated["capillary"] != 0 and dissipated["liquid_viscous"] > 0
    assert gained + dissipated["total"] == pytest.approx(work, rel=0.01), (work, gained, dissipated)
