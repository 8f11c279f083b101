"""SI at the package's surface, OpenMM's units (nm, ps, Da, kJ/mol) inside: the one place that converts.

Every factor below is derived from three base factors, so that a quantity converted in and back out
is unchanged and the physics is the same in both systems.  OpenMM treats kJ/mol as Da nm^2/ps^2; the
difference from the SI kilojoule per mole (3.5e-10 relative, from the 2019 redefinition of the mole)
is below every tolerance here.
"""
import numpy as np

try:  # openmm.unit quantities are accepted wherever a plain SI number is
    from openmm import unit as _unit
except ImportError:  # pragma: no cover - openmm is a hard dependency
    _unit = None

NM_PER_M = 1e9
PS_PER_S = 1e12
DA_PER_KG = 1.0 / 1.66053906660e-27

# quantity name -> factor that turns an SI value into OpenMM units
FACTORS = {
    "length": NM_PER_M,
    "time": PS_PER_S,
    "mass": DA_PER_KG,
    "velocity": NM_PER_M / PS_PER_S,
    "acceleration": NM_PER_M / PS_PER_S**2,
    "angular_velocity": 1.0 / PS_PER_S,
    "force": DA_PER_KG * NM_PER_M / PS_PER_S**2,
    "stiffness": DA_PER_KG / PS_PER_S**2,
    "energy": DA_PER_KG * NM_PER_M**2 / PS_PER_S**2,
    "torque": DA_PER_KG * NM_PER_M**2 / PS_PER_S**2,
    "damping": DA_PER_KG / PS_PER_S,
    "inertia": DA_PER_KG * NM_PER_M**2,
    "density": DA_PER_KG / NM_PER_M**3,
    "pressure": DA_PER_KG / (NM_PER_M * PS_PER_S**2),
}

# the SI unit of each quantity, to strip openmm.unit quantities
_SI_UNITS = {
    "length": "meter", "time": "second", "mass": "kilogram", "velocity": ("meter", "second", -1),
    "acceleration": ("meter", "second", -2), "angular_velocity": ("radian", "second", -1),
    "force": "newton", "stiffness": ("newton", "meter", -1), "energy": "joule",
    "torque": ("newton", "meter", 1), "damping": ("newton", "second", 1, "meter", -1),
    "density": ("kilogram", "meter", -3), "pressure": "pascal",
}


def _si_unit(kind):
    spec = _SI_UNITS[kind]
    if isinstance(spec, str):
        return getattr(_unit, spec)
    u = getattr(_unit, spec[0])
    rest = spec[1:]
    for k in range(0, len(rest), 2):
        u = u * getattr(_unit, rest[k]) ** rest[k + 1]
    return u


def si(value, kind):
    """Return ``value`` as a plain SI float or array; an openmm.unit Quantity is converted."""
    if _unit is not None and _unit.is_quantity(value):
        value = value.value_in_unit(_si_unit(kind))
    return value


def to_openmm(value, kind):
    """SI (or a Quantity) to OpenMM's units, as float or ndarray."""
    value = si(value, kind)
    if np.isscalar(value):
        return float(value) * FACTORS[kind]
    return np.asarray(value, dtype=float) * FACTORS[kind]


def from_openmm(value, kind):
    """OpenMM's units to SI, as float or ndarray."""
    if np.isscalar(value):
        return float(value) / FACTORS[kind]
    return np.asarray(value, dtype=float) / FACTORS[kind]


class InputTypeError(TypeError, ValueError):
    """An input of the wrong type or dimension (both a TypeError and a ValueError)."""


def quantity(value, name, kind="dimensionless", *, positive=False, minimum=None, maximum=None,
             exclusive_min=False, exclusive_max=False, finite=True):
    """The SI float of a physical scalar input: int/float, numpy scalars, or an openmm.unit Quantity of
    the right dimension; bool, strings and other dimensions are refused, bounds checked, the input named."""
    import math
    import numbers

    if _unit is not None and _unit.is_quantity(value):
        try:
            value = value.value_in_unit(_si_unit(kind)) if kind != "dimensionless" else value.value_in_unit(_unit.dimensionless)
        except TypeError:
            raise InputTypeError(f"{name} must be a quantity of {kind}, got {value}") from None
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.integer, np.floating)):
        raise InputTypeError(f"{name} must be a number or an openmm.unit quantity, got {value!r} ({type(value).__name__})")
    x = float(value)
    if math.isnan(x) or (finite and not math.isfinite(x)):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if positive:
        minimum, exclusive_min = 0.0, True
    if minimum is not None and (x < minimum or (exclusive_min and x == minimum)):
        raise ValueError(f"{name} must be {'greater than' if exclusive_min else 'at least'} {minimum:g}, got {value!r}")
    if maximum is not None and (x > maximum or (exclusive_max and x == maximum)):
        raise ValueError(f"{name} must be {'less than' if exclusive_max else 'at most'} {maximum:g}, got {value!r}")
    return x
