"""SI at the package's surface, OpenMM's units (nm, ps, Da, kJ/mol) inside: the one place that
converts, and the one place that checks an input number.

Conversion.  Every factor below is derived from three base factors, so that a quantity converted in
and back out is unchanged and the physics is the same in both systems.  OpenMM treats kJ/mol as
Da nm^2/ps^2; the difference from the SI kilojoule per mole (3.5e-10 relative, from the 2019
redefinition of the mole) is below every tolerance here.

Validation (use these for every public input, so that every input follows the same rule):

- :func:`count` -- a number of things (steps, particles, threads, triangles): Python and numpy
  integers; ``bool``, floats (``2.9``, even ``3.0``) and strings are refused with a TypeError, so
  nothing is silently truncated.
- :func:`quantity` -- a physical scalar: ``int``/``float``, numpy scalars (and 0-d arrays) taken as
  SI, or an ``openmm.unit`` Quantity of the right dimension (converted to SI).  ``bool``, strings,
  ``None`` and complex numbers are refused; a Quantity of another dimension is refused with a
  message naming both dimensions.  NaN and inf are refused unless ``finite=False``; bounds are
  keyword arguments (``positive=True``, ``minimum=``, ``maximum=``).
- :func:`vector` and :func:`array` -- the same for 3-vectors and (N, 3) arrays (shape checked, the
  first non-finite row named).
- :func:`choice` -- one of a few strings.
- :func:`thread_count` -- CPU threads, bounded by the cores this process may use.

Every refusal names the input and the value it got.  Wrong types and wrong dimensions raise
:class:`InputTypeError`, which is both a TypeError and a ValueError (so code that turns the
ValueErrors of bad input into a one-line message catches it too); wrong values raise ValueError.

Example::

    from openmmdem.units import count, quantity
    n = count(n, "n_particles", minimum=1)
    E = quantity(E, "youngs_modulus", "pressure", positive=True)       # Pa, or 1*unit.gigapascal...
    nu = quantity(nu, "poisson_ratio", minimum=0.0, maximum=0.5, exclusive_max=True)
"""
import math
import numbers
import operator
import os
import warnings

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
    "surface_tension": DA_PER_KG / PS_PER_S**2,
    "viscosity": DA_PER_KG / (NM_PER_M * PS_PER_S),
    "volume": NM_PER_M**3,
    "angle": 1.0,
    "dimensionless": 1.0,
}

# the SI unit of each quantity, to strip openmm.unit quantities
_SI_UNITS = {
    "length": "meter", "time": "second", "mass": "kilogram", "velocity": ("meter", "second", -1),
    "acceleration": ("meter", "second", -2), "angular_velocity": ("radian", "second", -1),
    "force": "newton", "stiffness": ("newton", "meter", -1), "energy": "joule",
    "torque": ("newton", "meter", 1), "damping": ("newton", "second", 1, "meter", -1),
    "inertia": ("kilogram", "meter", 2), "density": ("kilogram", "meter", -3), "pressure": "pascal",
    "angle": "radian",
    "surface_tension": ("newton", "meter", -1), "viscosity": ("pascal", "second", 1),
    "volume": ("meter", "meter", 2),
}

# the SI unit of each kind as users read it in messages
UNIT_TEXT = {
    "length": "m", "time": "s", "mass": "kg", "velocity": "m/s", "acceleration": "m/s^2",
    "angular_velocity": "rad/s", "force": "N", "stiffness": "N/m", "energy": "J", "torque": "N m",
    "damping": "N s/m", "inertia": "kg m^2", "density": "kg/m^3", "pressure": "Pa", "angle": "rad",
    "frequency": "1/s", "surface_tension": "N/m", "viscosity": "Pa s", "volume": "m^3", "rpm": "RPM",
    "dimensionless": "",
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


def si(value, kind, name=None):
    """Return ``value`` as a plain SI float or array; an openmm.unit Quantity is converted.

    Plain values are returned unchanged (see :func:`quantity` for the checks).

    Parameters
    ----------
    value : float, array_like or openmm.unit.Quantity
        The input; plain numbers are already SI.
    kind : str
        A key of ``UNIT_TEXT`` ("length", "density", "rpm", ...): the SI unit (``UNIT_TEXT[kind]``).
    name : str, optional
        The input's name in messages (default: the kind).

    Returns
    -------
    float or numpy.ndarray
        The value in ``kind``'s SI unit (RPM for "rpm").

    Raises
    ------
    InputTypeError
        For a Quantity of another dimension (the message names both dimensions).
    """
    if _unit is None or not _unit.is_quantity(value):
        return value
    target = _target_units(kind)
    for u, scale in target:
        if value.unit.is_compatible(u):
            return _scaled(value.value_in_unit(u), scale)
    want = " or ".join(_dimension(u) for u, _ in target)
    what = {"rpm": "rotation speed", "dimensionless": "dimensionless number"}.get(kind, kind.replace("_", " "))
    article = "an" if what[0] in "aeiou" else "a"
    raise InputTypeError(f"{name or kind} must be {article} {what} "
                         f"({UNIT_TEXT.get(kind) or 'dimensionless'}, dimension {want}), got {value} "
                         f"(dimension {_dimension(value.unit)})")


def _target_units(kind):
    """(openmm unit, scale to SI) pairs a Quantity of ``kind`` may be given in."""
    if kind == "dimensionless":
        return [(_unit.dimensionless, 1.0)]
    if kind == "rpm":  # an angular speed (rad/s, deg/min) or a rate read as revolutions per time
        return [(_unit.radian / _unit.minute, 1.0 / (2.0 * math.pi)), (_unit.minute ** -1, 1.0)]
    if kind == "frequency":
        return [(_unit.second ** -1, 1.0)]
    if kind not in _SI_UNITS:
        raise KeyError(f"unknown kind of quantity {kind!r}; known: {sorted(UNIT_TEXT)}")
    return [(_si_unit(kind), 1.0)]


def _scaled(value, scale):
    if scale == 1.0:
        return value
    return np.asarray(value, dtype=float) * scale if not np.isscalar(value) else value * scale


def _dimension(u):
    """'mass length**-3' for a unit; 'dimensionless' for none."""
    parts = []
    for dim, exponent in u.iter_base_dimensions():
        e = int(exponent) if float(exponent).is_integer() else exponent
        parts.append(dim.name if e == 1 else f"{dim.name}**{e}")
    return " ".join(parts) or "dimensionless"


def to_openmm(value, kind):
    """Convert SI (or a Quantity) to OpenMM's units (nm, ps, Da, kJ/mol, ...).

    Parameters
    ----------
    value : float, array_like or openmm.unit.Quantity
        In ``kind``'s SI unit.
    kind : str
        A key of ``FACTORS`` ("length", "time", "mass", ...).

    Returns
    -------
    float or numpy.ndarray
        The value in OpenMM's unit of that kind.
    """
    value = si(value, kind)
    if np.isscalar(value):
        return float(value) * FACTORS[kind]
    return np.asarray(value, dtype=float) * FACTORS[kind]


def from_openmm(value, kind):
    """Convert OpenMM's units (nm, ps, Da, kJ/mol, ...) to SI.

    Parameters
    ----------
    value : float or array_like
        In OpenMM's unit of ``kind``.
    kind : str
        A key of ``FACTORS`` ("length", "time", "mass", ...).

    Returns
    -------
    float or numpy.ndarray
        The value in ``kind``'s SI unit.
    """
    if np.isscalar(value):
        return float(value) / FACTORS[kind]
    return np.asarray(value, dtype=float) / FACTORS[kind]


# ------------------------------------------------------------------------------ validation

class InputTypeError(TypeError, ValueError):
    """An input of the wrong type or dimension.

    Both a TypeError (what it is) and a ValueError (so that code turning bad input into a one-line
    message catches it with the other refusals).
    """


def _show(value, limit=80):
    """repr of an input for a message, cut to ``limit`` characters (a bad array may be huge)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _is_bool(value):
    return isinstance(value, (bool, np.bool_)) or (isinstance(value, np.ndarray) and value.dtype == bool)


def count(value, name, minimum=0, maximum=None):
    """Return ``value`` as an int: a number of things (steps, particles, threads, ...).

    Accepts Python and numpy integers (and 0-d integer arrays).  Refuses ``bool``, floats (even
    integral ones: ``3.0`` may be the result of a computation that meant something else), strings
    and anything else.

    Parameters
    ----------
    value : int or numpy integer
        The input.
    name : str
        The input's name, used in messages.
    minimum, maximum : int, optional
        Inclusive bounds (None for no bound).

    Returns
    -------
    int
        The count.

    Raises
    ------
    InputTypeError
        For anything but an integer.
    ValueError
        Below ``minimum`` or above ``maximum``.
    """
    if _is_bool(value) or isinstance(value, (str, bytes)):
        raise InputTypeError(f"{name} must be an integer, got {_show(value)}")
    try:
        n = operator.index(value)
    except TypeError:
        raise InputTypeError(f"{name} must be an integer, got {_show(value)} ({type(value).__name__})") from None
    if minimum is not None and n < minimum:
        if minimum == 0:
            raise ValueError(f"{name} must not be negative, got {n}")
        raise ValueError(f"{name} must be at least {minimum}, got {n}")
    if maximum is not None and n > maximum:
        raise ValueError(f"{name} must be at most {maximum}, got {n}")
    return int(n)


def _real(value, name, kind):
    """The SI float of a scalar input, refusing what is not a real number."""
    text = UNIT_TEXT.get(kind, "")
    if _unit is not None and _unit.is_quantity(value):
        value = si(value, kind, name)
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if _is_bool(value) or not isinstance(value, (numbers.Real, np.integer, np.floating)):
        unit = f" in {text}" if text else ""
        raise InputTypeError(f"{name} must be a number{unit} or an openmm.unit quantity, got {_show(value)} "
                             f"({type(value).__name__})")
    return float(value)


def quantity(value, name, kind="dimensionless", *, positive=False, minimum=None, maximum=None,
             exclusive_min=False, exclusive_max=False, finite=True):
    """Return the SI float of a physical scalar input (see the module's rule).

    Parameters
    ----------
    value : int, float, numpy scalar or openmm.unit.Quantity
        Plain numbers are SI (``kind``'s unit, ``UNIT_TEXT``; RPM for ``kind="rpm"``).
    name : str
        The input's name, used in messages.
    kind : str
        "length", "time", "density", "pressure", "rpm", "dimensionless", ... (keys of ``UNIT_TEXT``).
    positive : bool
        Shorthand for ``minimum=0, exclusive_min=True``.
    minimum, maximum : float, optional
        Bounds in SI; inclusive unless ``exclusive_min`` / ``exclusive_max``.
    exclusive_min, exclusive_max : bool
        Make the bounds exclusive.
    finite : bool
        Refuse NaN and inf (default).  With False, inf passes (NaN never does).

    Returns
    -------
    float
        The value in ``kind``'s SI unit.

    Raises
    ------
    InputTypeError
        For a non-number or a Quantity of another dimension.
    ValueError
        For a value out of bounds or not finite.
    """
    x = _real(value, name, kind)
    text = UNIT_TEXT.get(kind, "")
    unit = f" {text}" if text else ""
    if math.isnan(x) or (finite and not math.isfinite(x)):
        raise ValueError(f"{name} must be a finite number{' (' + text + ')' if text else ''}, got {_show(value)}")
    if positive:
        minimum, exclusive_min = 0.0, True
    if minimum is not None and (x < minimum or (exclusive_min and x == minimum)):
        word = "greater than" if exclusive_min else "at least"
        if positive:
            raise ValueError(f"{name} must be positive{' (' + text + ')' if text else ''}, got {_show(value)}")
        raise ValueError(f"{name} must be {word} {minimum:g}{unit}, got {_show(value)}")
    if maximum is not None and (x > maximum or (exclusive_max and x == maximum)):
        word = "less than" if exclusive_max else "at most"
        raise ValueError(f"{name} must be {word} {maximum:g}{unit}, got {_show(value)}")
    return x


def array(value, name, kind="dimensionless", shape=(None, 3), finite=True, row="row"):
    """Return an SI float ndarray of a given shape from an input.

    Accepts nested sequences, numpy arrays and openmm.unit Quantities of them (right dimension).

    Parameters
    ----------
    value : array_like or openmm.unit.Quantity
        The input; plain numbers are SI.
    name : str
        The input's name, used in messages.
    kind : str
        A key of ``UNIT_TEXT``: the SI unit of the entries.
    shape : tuple
        The shape required (ints, or None for any length).
    finite : bool
        Refuse NaN and inf entries.
    row : str
        What one row is, for messages (e.g. "particle": "positions of particle 3 is not finite:
        [nan, 0.0, 0.0]").

    Returns
    -------
    numpy.ndarray
        float, in ``kind``'s SI unit.

    Raises
    ------
    InputTypeError
        For strings, booleans and ragged or non-numeric data.
    ValueError
        For another shape or non-finite entries (naming the first bad row).
    """
    raw = si(value, kind, name)
    if isinstance(raw, (str, bytes)) or raw is None:
        raise InputTypeError(f"{name} must be an array of numbers, got {_show(raw)}")
    try:
        arr = np.asarray(raw)
    except (TypeError, ValueError):  # ragged nesting
        raise InputTypeError(f"{name} must be an array of numbers, got {_show(raw)}") from None
    if arr.dtype == bool or arr.dtype.kind not in "iuf":
        hint = "" if arr.dtype.kind != "O" else " (a list of Quantities? give one Quantity of an array)"
        raise InputTypeError(f"{name} must be an array of numbers, got {type(raw).__name__} of "
                             f"{arr.dtype}{hint}")
    arr = arr.astype(float)
    if arr.ndim != len(shape) or any(w is not None and w != s for w, s in zip(shape, arr.shape)):
        want = "(" + ", ".join("N" if w is None else str(w) for w in shape) + (",)" if len(shape) == 1 else ")")
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if arr.size:
        ok = np.isfinite(arr) if finite else ~np.isnan(arr)
        if not np.all(ok):
            rows = ok.reshape(len(arr), -1).all(axis=1) if arr.ndim > 1 else ok
            first = int(np.flatnonzero(~rows)[0])
            raise ValueError(f"{name} of {row} {first} is not finite: {np.asarray(arr[first]).tolist()}")
    return arr


def vector(value, name, kind="dimensionless", size=3, finite=True, nonzero=False):
    """Return an SI float vector of ``size`` entries; see :func:`array`.

    Parameters
    ----------
    value : array_like or openmm.unit.Quantity
        The input; plain numbers are SI.
    name : str
        The input's name, used in messages.
    kind : str
        A key of ``UNIT_TEXT``: the SI unit of the entries.
    size : int
        The number of entries.
    finite : bool
        Refuse NaN and inf entries.
    nonzero : bool
        Refuse the zero vector (an axis, a direction).

    Returns
    -------
    numpy.ndarray
        Shape (``size``,), in ``kind``'s SI unit.
    """
    v = array(value, name, kind, shape=(size,), finite=finite, row="component")
    if nonzero and not np.any(v):
        raise ValueError(f"{name} must not be the zero vector, got {v.tolist()}")
    return v


def choice(value, name, options):
    """Return ``value`` if it is one of the strings ``options``; a clear error otherwise.

    Parameters
    ----------
    value : str
        The input.
    name : str
        The input's name, used in messages.
    options : sequence of str
        The accepted values.

    Returns
    -------
    str
        ``value``.

    Raises
    ------
    InputTypeError
        For a non-string.
    ValueError
        For a string not among ``options`` (the message lists them).
    """
    if not isinstance(value, str):
        raise InputTypeError(f"{name} must be one of {', '.join(map(repr, options))}, got {_show(value)} "
                             f"({type(value).__name__})")
    if value not in options:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, options))}, got {_show(value)}")
    return value


# ------------------------------------------------------------------------------ threads

THREADS_PER_CORE_LIMIT = 4


def usable_cores():
    """The number of cores this process may run on.

    Returns
    -------
    int
        Its CPU affinity's size (``os.cpu_count()`` where the platform has no affinity); at least 1.
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - macOS, Windows
        return max(1, os.cpu_count() or 1)


def thread_count(value, name="threads"):
    """Return a CPU thread count.

    A :func:`count` >= 1, at most ``THREADS_PER_CORE_LIMIT`` (4) times :func:`usable_cores` (an error:
    tens of thousands of threads stall the machine), with a RuntimeWarning above the cores (threads
    then share cores and each step waits for the slowest).

    Parameters
    ----------
    value : int
        The thread count asked for.
    name : str, optional
        The input's name, used in messages.

    Returns
    -------
    int
        The thread count.
    """
    n = count(value, name, minimum=1)
    cores = usable_cores()
    limit = THREADS_PER_CORE_LIMIT * cores
    if n > limit:
        raise ValueError(f"{name} = {n} is more than {THREADS_PER_CORE_LIMIT} times the {cores} cores this "
                         f"process may use; use at most {cores} (the limit is {limit})")
    if n > cores:
        warnings.warn(f"{name} = {n} is more than the {cores} cores this process may use: the threads "
                      "will share cores and each step will run slower than with "
                      f"{name} = {cores}", RuntimeWarning, stacklevel=2)
    return n
