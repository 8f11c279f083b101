"""The paper's parameter relations (section 3.4) in openmmdem.contact."""
import math

import numpy as np
import pytest

from openmmdem import contact


def test_table2_timestep_is_C_0_2_of_the_particle_mass():
    m = contact.sphere_mass(1e-3, 1750.0)
    assert contact.timestep(m, 1e4, 0.2) == pytest.approx(5.41e-6, rel=1e-3)
    # the text's C = 0.1 is half of it
    assert contact.timestep(m, 1e4, 0.1) == pytest.approx(2.707e-6, rel=1e-3)
    assert contact.critical_timestep(m, 1e4) == pytest.approx(2 * math.sqrt(m / 1e4))


@pytest.mark.parametrize("e", [0.01, 0.1, 0.5, 0.9, 0.999])
def test_eq12_inverse_round_trip(e):
    m, k = 3.7e-6, 1e4
    eta = contact.damping_coefficient(e, m, k)
    assert eta > 0
    assert contact.restitution(eta, m, k) == pytest.approx(e, rel=1e-12)


def test_eq12_matches_the_paper_form():
    e, m, k = 0.9, 7.33e-6, 1e4
    paper = 2 * math.log(e) * math.sqrt(m * k) / math.sqrt(math.log(e) ** 2 + math.pi**2)
    assert contact.damping_coefficient(e, m, k) == pytest.approx(-paper)


def test_eq7_and_eq8():
    v = contact.tip_speed(250.0, 0.033)
    assert v == pytest.approx(2 * math.pi * 250 * 0.033 / 60)
    m = contact.sphere_mass(1e-3, 641.0)
    k = contact.spring_constant(m, v, 2e-3, 0.01)
    # the spring that stores m v^2 / 2 at an overlap of 1 % of d
    assert 0.5 * k * (0.01 * 2e-3) ** 2 == pytest.approx(0.5 * m * v**2)
    # the paper's Fig. 3 reading: 1 % overlap at 250 RPM needs k of order 1e3-1e4 N/m
    assert 1e3 < k < 1e4


def test_elementwise_and_errors():
    np.testing.assert_allclose(contact.sphere_mass(np.array([1e-3, 2e-3]), 1000.0),
                               [4 / 3 * math.pi * 1e-9 * 1000, 4 / 3 * math.pi * 8e-9 * 1000])
    with pytest.raises(ValueError, match="restitution"):
        contact.damping_coefficient(0.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="restitution"):
        contact.damping_coefficient(1.2, 1.0, 1.0)
    with pytest.raises(ValueError, match="radius"):
        contact.sphere_mass(-1.0, 1000.0)
    assert contact.restitution(2 * math.sqrt(1e4), 1.0, 1e4) == 0.0  # critically damped
