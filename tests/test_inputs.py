"""The one input rule (openmmdem.units): counts are integers, quantities are numbers or openmm.unit
quantities of the right dimension, and every refusal names the input and the value."""
import math
import warnings

import numpy as np
import pytest
from openmm import unit

import openmmdem as dem
from openmmdem import units as U


@pytest.mark.parametrize("good", [3, np.int64(3), np.int32(3), np.uint8(3), np.array(3)])
def test_count_accepts_python_and_numpy_integers(good):
    assert U.count(good, "n") == 3 and type(U.count(good, "n")) is int


@pytest.mark.parametrize("bad", [True, np.bool_(False), 2.9, 3.0, np.float64(3.0), "3", None, [3], 3j])
def test_count_refuses_bool_float_and_text(bad):
    with pytest.raises(TypeError, match=r"n must be an integer, got ") as info:
        U.count(bad, "n")
    assert isinstance(info.value, ValueError)   # InputTypeError is both


def test_count_bounds_name_the_value():
    with pytest.raises(ValueError, match="n must not be negative, got -1"):
        U.count(-1, "n")
    with pytest.raises(ValueError, match="n must be at most 5, got 6"):
        U.count(6, "n", maximum=5)


@pytest.mark.parametrize("value, kind, si", [
    (2, "length", 2.0), (np.float32(0.5), "length", 0.5), (np.array(0.25), "time", 0.25),
    (3 * unit.millimeter, "length", 3e-3), (1.75 * unit.gram / unit.centimeter**3, "density", 1750.0),
    (2 * unit.gigapascal, "pressure", 2e9), (250 / unit.minute, "rpm", 250.0),
    (2 * math.pi * unit.radian / unit.second, "rpm", 60.0), (0.3 * unit.dimensionless, "dimensionless", 0.3),
])
def test_quantity_accepts_numbers_and_quantities_of_the_right_dimension(value, kind, si):
    assert U.quantity(value, "x", kind) == pytest.approx(si, rel=1e-12)


def test_quantity_of_the_wrong_dimension_names_both_dimensions():
    with pytest.raises(TypeError, match=r"density must be a density .*mass length\*\*-3.*got 3 m "
                                         r"\(dimension length\)"):
        U.quantity(3 * unit.meter, "density", "density")


@pytest.mark.parametrize("bad", [True, "1.0", None, 1j, [1.0], np.array([1.0, 2.0])])
def test_quantity_refuses_what_is_not_a_real_number(bad):
    with pytest.raises(TypeError, match=r"x must be a number in m"):
        U.quantity(bad, "x", "length")


@pytest.mark.parametrize("bad, match", [
    (math.nan, "x must be a finite number .m., got nan"), (math.inf, "finite"),
    (-1.0, r"x must be positive \(m\), got -1.0"), (0, "positive"),
])
def test_quantity_bounds(bad, match):
    with pytest.raises(ValueError, match=match):
        U.quantity(bad, "x", "length", positive=True)


def test_quantity_inclusive_and_exclusive_bounds():
    assert U.quantity(0.5, "nu", maximum=0.5) == 0.5
    with pytest.raises(ValueError, match="nu must be less than 0.5, got 0.5"):
        U.quantity(0.5, "nu", maximum=0.5, exclusive_max=True)
    with pytest.raises(ValueError, match="nu must be at least 0, got -0.1"):
        U.quantity(-0.1, "nu", minimum=0.0)


def test_arrays_and_vectors():
    a = U.array(np.ones((2, 3)) * unit.millimeter, "positions", "length")
    assert a.shape == (2, 3) and np.allclose(a, 1e-3)
    with pytest.raises(ValueError, match=r"positions must have shape \(N, 3\), got \(2, 2\)"):
        U.array(np.ones((2, 2)), "positions", "length")
    with pytest.raises(ValueError, match=r"positions of particle 1 is not finite: \[0.0, nan, 0.0\]"):
        U.array([[0, 0, 0], [0, np.nan, 0]], "positions", "length", row="particle")
    for bad in ([[1, 2], [3]], "abc", [[True, False, True]], [1 * unit.meter] * 3):
        with pytest.raises(TypeError, match="positions must be an array of numbers"):
            U.array(bad, "positions", "length")
    with pytest.raises(ValueError, match="axis must not be the zero vector"):
        U.vector([0, 0, 0], "axis", nonzero=True)
    with pytest.raises(TypeError, match="gravity must be an acceleration"):
        U.vector([0, -9.81, 0] * unit.meter, "gravity", "acceleration")


def test_choice():
    assert U.choice("a", "mode", ("a", "b")) == "a"
    with pytest.raises(ValueError, match="mode must be one of 'a', 'b', got 'c'"):
        U.choice("c", "mode", ("a", "b"))
    with pytest.raises(TypeError, match="got 1 "):
        U.choice(1, "mode", ("a", "b"))


def test_thread_count_bounds(monkeypatch):
    monkeypatch.setattr(U, "usable_cores", lambda: 2)
    assert U.thread_count(2) == 2
    with pytest.warns(RuntimeWarning, match=r"threads = 3 is more than the 2 cores this process may use"):
        assert U.thread_count(3) == 3
    with pytest.raises(ValueError, match=r"threads = 9 is more than 4 times the 2 cores"):
        U.thread_count(9)
    with pytest.raises(TypeError, match="threads must be an integer, got 1.9"):
        U.thread_count(1.9)


def test_usable_cores_is_the_affinity():
    import os
    assert U.usable_cores() == len(os.sched_getaffinity(0))


# ------------------------------------------------------------------ the public API follows it

def test_material_and_rotation_accept_quantities_and_refuse_wrong_dimensions():
    m = dem.Material(density=1.75 * unit.gram / unit.centimeter**3)
    assert m.density == pytest.approx(1750.0)
    with pytest.raises(TypeError, match=r"density must be a density.*got 1.75 g/\(cm\*\*2\) "
                                         r"\(dimension mass length\*\*-2\)"):
        dem.Material(density=1.75 * unit.gram / unit.centimeter**2)
    with pytest.raises(TypeError, match="restitution must be a number"):
        dem.Material(restitution="0.9")
    r = dem.Rotation(rpm=250 / unit.minute, origin=[0, 1, 0] * unit.millimeter)
    assert r.rpm == pytest.approx(250.0) and np.allclose(r.origin, [0, 1e-3, 0])
    with pytest.raises(TypeError, match=r"rpm must be a rotation speed .*got 3 m"):
        dem.Rotation(rpm=3 * unit.meter)
    with pytest.raises(TypeError, match="rpm must be a number"):
        dem.Rotation(rpm=True)
