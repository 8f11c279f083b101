"""The cases of the input fuzz test (run by tests/test_fuzz_inputs.py, in child processes).

``python fuzz_inputs.py SEED START STOP`` runs cases START..STOP-1 of the seeded list and prints one
JSON line per case (a "start" line first, so that the parent can name the case that crashed or hung).

Each case feeds one value to one public input and says what must happen:

- "accept": the call works and stores the SI value (quantities converted, counts exact);
- "type": a TypeError (bool, float or text for a count; text, None, a wrong dimension for a quantity);
- "value": a ValueError or IndexError (NaN, inf, out of range, wrong shape);
- "either": works or raises a clear error (extreme but well-typed values; huge, tiny).

Every error message must name the input, and a scalar refused must be named in the message too.
"""
import json
import math
import os
import sys
import tempfile
import warnings

import numpy as np
import openmm
from openmm import unit

import openmmdem as dem
from openmmdem.study import preset

ACCEPT, TYPE, VALUE, EITHER = "accept", "type", "value", "either"


# ------------------------------------------------------------------ value pools

def count_pool(good, none=TYPE):
    """``none``: what None must give (EITHER where None is the documented default)."""
    return [(ACCEPT, good), (ACCEPT, np.int64(good)), (ACCEPT, np.int32(good)),
            (TYPE, True), (TYPE, np.bool_(False)), (TYPE, float(good)), (TYPE, good + 0.9),
            (TYPE, str(good)), (none, None), (TYPE, [good]), (TYPE, np.float64(good)),
            (TYPE, complex(good)), (TYPE, math.nan), (TYPE, math.inf),
            (VALUE, -1), (VALUE, np.int64(-5)), (EITHER, 0), (EITHER, 2**40), (EITHER, 2**64)]


def quantity_pool(typical, good_q, wrong_q, negative=VALUE, zero=VALUE, none=TYPE, listed=TYPE):
    """good_q is ``typical`` SI as an openmm.unit Quantity; wrong_q has another dimension.  ``none``,
    ``listed``: what None and ``[typical]`` must give (None may be a documented default, and an input
    that takes one value per particle refuses a list of the wrong length as a ValueError)."""
    return [(ACCEPT, typical), (ACCEPT, np.float64(typical)), (ACCEPT, np.float32(typical)),
            (ACCEPT, np.array(typical)), (ACCEPT, good_q),
            (TYPE, True), (TYPE, str(typical)), (none, None), (TYPE, complex(typical)), (listed, [typical]),
            (TYPE, wrong_q), (TYPE, {"value": typical}),
            (VALUE, math.nan), (VALUE, math.inf), (VALUE, -math.inf), (VALUE, np.float64("nan")),
            (negative, -typical), (zero, 0.0),
            (EITHER, 1e308), (EITHER, -1e308), (EITHER, 1e-308), (EITHER, 5e-324),
            (EITHER, typical * 1e30), (EITHER, typical * 1e-30)]


def array_pool(rows, good, good_q, wrong_q, none=TYPE):
    """Pools for an (N, 3) input (rows=N) or a 3-vector (rows=None)."""
    g = np.asarray(good, float)
    bad_shape = np.zeros((2, 2)) if rows else np.zeros(2)
    nan = g.copy()
    nan.flat[-1] = math.nan
    inf = g.copy()
    inf.flat[0] = -math.inf
    return [(ACCEPT, g.tolist()), (ACCEPT, g), (ACCEPT, g.astype(np.float32)), (ACCEPT, np.round(g).astype(int)),
            (ACCEPT, good_q),
            (TYPE, "abc"), (none, None), (TYPE, g.astype(bool)), (TYPE, g.astype(str)), (TYPE, g + 1j),
            (TYPE, [[1.0, 2.0], [3.0]] if rows else [1.0, [2.0, 3.0]]), (TYPE, wrong_q),
            (TYPE, [1.0 * unit.meter] * 3),
            (VALUE, bad_shape), (VALUE, g[..., None]), (VALUE, nan), (VALUE, inf),
            (EITHER, g * 1e300), (EITHER, g * 1e-300), (EITHER, np.zeros((0, 3)) if rows else np.zeros(3))]


def random_arrays(rng, rows, k=6):
    """Random arrays with an oracle: the right shape and finite -> accept, else value."""
    out = []
    for _ in range(k):
        right = (rows, 3) if rows else (3,)
        shape = right if rng.random() < 0.6 else tuple(int(s) for s in rng.integers(1, 4, rng.integers(1, 4)))
        a = rng.normal(size=shape) * 10.0 ** rng.uniform(-300, 300)
        if rng.random() < 0.3:
            a.flat[int(rng.integers(a.size))] = rng.choice([math.nan, math.inf, -math.inf])
        out.append((ACCEPT if shape == right and np.all(np.isfinite(a)) else VALUE, a))
    return out


def random_scalars(rng, k=6, gap=None):
    """Random magnitudes from 1e-320 to 1e308, either sign; ``gap`` (lo, hi) excludes the exponents
    in between (a duration of 1e-4..1e4 s would be a legitimate but long run)."""
    out = []
    while len(out) < k:
        e = rng.uniform(-320, 308)
        if gap is None or not gap[0] < e < gap[1]:
            out.append((EITHER, float(rng.choice([-1, 1]) * 10.0 ** e)))
    return out


# ------------------------------------------------------------------ the public API, one input at a time

def _two(scene=None, radius=1e-3, material=None):
    scene = scene or dem.Scene(gravity=(0, 0, 0))
    scene.add_particles([[0, 0, 0], [0.01, 0, 0]], radius=radius, material=material or dem.Material())
    return scene


def _rotating():
    from helpers import square_floor

    scene = _two()
    scene.add_mesh(square_floor(0.05, y=-0.01), dem.Material(), motion=dem.Rotation(10.0), check=False)
    return scene.simulation()


def _stepped(scene):
    sim = _two(scene).simulation()
    sim.step(5)
    return sim


SI = unit.meter
_BAD_FILES = {k: os.path.join(tempfile.gettempdir(), "openmmdem-fuzz", f"{k}.stl") for k in ("corrupt", "empty")}
TARGETS = {
    # name: (the word its messages must hold, pool, call(value) -> the stored SI value or None)
    "Material.density": ("density", quantity_pool(1750.0, 1.75 * unit.gram / unit.centimeter**3,
                                                  1750.0 * unit.kilogram / unit.meter**2),
                         lambda v: dem.Material(density=v).density),
    "Material.restitution": ("restitution", quantity_pool(0.9, 0.9 * unit.dimensionless, 0.9 * unit.meter),
                             lambda v: dem.Material(restitution=v).restitution),
    "Material.friction": ("friction", quantity_pool(0.3, 0.3 * unit.dimensionless, 0.3 * unit.second, zero=ACCEPT),
                          lambda v: dem.Material(friction=v).friction),
    "Material.rolling_friction": ("rolling_friction", quantity_pool(0.01, 0.01 * unit.dimensionless,
                                                                    0.01 * unit.newton, zero=ACCEPT),
                                  lambda v: dem.Material(rolling_friction=v).rolling_friction),
    "Scene.stiffness": ("stiffness", quantity_pool(1e4, 10.0 * unit.newton / unit.millimeter, 1e4 * unit.newton,
                                                   none=EITHER),
                        lambda v: _stepped(dem.Scene(stiffness=v, gravity=(0, 0, 0))).scene.stiffness),
    "Scene.tangential_stiffness": ("tangential_stiffness",
                                   quantity_pool(3e3, 3e3 * unit.newton / unit.meter, 3e3 * unit.joule, none=EITHER),
                                   lambda v: _stepped(dem.Scene(tangential_stiffness=v)).scene.tangential_stiffness),
    "Scene.neighbor_list_factor": ("neighbor_list_factor", quantity_pool(1.5, 1.5 * unit.dimensionless, 1.5 * SI),
                                   lambda v: _stepped(dem.Scene(neighbor_list_factor=v)).scene.neighbor_list_factor),
    "Scene.gravity": ("gravity", array_pool(None, [0, -9.81, 0],
                                            [0, -981.0, 0] * unit.centimeter / unit.second**2,
                                            [0, -9.81, 0] * unit.meter),
                      lambda v: _stepped(dem.Scene(gravity=v)).scene.gravity),
    "Rotation.rpm": ("rpm", quantity_pool(250.0, 250.0 / unit.minute, 250.0 * SI, negative=ACCEPT, zero=ACCEPT),
                     lambda v: dem.Rotation(rpm=v).rpm),
    "Rotation.axis": ("axis", array_pool(None, [0, 2.0, 0], [0, 2.0, 0] * unit.dimensionless, [0, 1, 0] * SI),
                      lambda v: dem.Rotation(axis=v).axis * 2.0),
    "Rotation.origin": ("origin", array_pool(None, [0.01, 0, 0], [10.0, 0, 0] * unit.millimeter,
                                             [0.01, 0, 0] * unit.second),
                        lambda v: dem.Rotation(origin=v).origin),
    "add_particles.radius": ("radius", quantity_pool(1e-3, 1.0 * unit.millimeter, 1e-3 * unit.second, listed=VALUE),
                             lambda v: _two(radius=v).radii[0]),
    "add_particles.positions": ("positions", array_pool(2, [[0, 0, 0], [0.01, 0, 0]],
                                                        [[0, 0, 0], [10.0, 0, 0]] * unit.millimeter,
                                                        [[0, 0, 0], [1, 0, 0]] * unit.second),
                                lambda v: _add(positions=v).positions),
    "add_particles.velocities": ("velocities", array_pool(2, [[0, 0, 0], [0.5, 0, 0]],
                                                          [[0, 0, 0], [500.0, 0, 0]] * unit.millimeter / unit.second,
                                                          [[0, 0, 0], [1, 0, 0]] * SI, none=EITHER),
                                 lambda v: _add(velocities=v).velocities),
    "simulation.timestep": ("timestep", quantity_pool(1e-6, 1.0 * unit.microsecond, 1e-6 * SI, none=EITHER),
                            lambda v: _two().simulation(timestep=v).timestep),
    "Simulation.run": ("duration", quantity_pool(1e-5, 10.0 * unit.microsecond, 1e-5 * SI, zero=ACCEPT),
                       lambda v: _run(v)),
    "Simulation.set_rpm": ("rpm", quantity_pool(100.0, 100.0 / unit.minute, 100.0 * SI, negative=ACCEPT,
                                                zero=ACCEPT),
                           lambda v: _set_rpm(0, v)),
    "Simulation.step": ("steps", count_pool(3), lambda v: _step(v)),
    "Simulation.set_rpm index": ("mesh index", count_pool(0), lambda v: _set_rpm(v, 10.0) and None),  # no check
    "simulation.threads": ("threads", count_pool(1, none=EITHER), lambda v: _two().simulation(platform="CPU", threads=v).cpu_threads),
    "preset.n_particles": ("n_particles", count_pool(100, none=EITHER), lambda v: preset("quick", n_particles=v).n_particles),
    "preset.seed": ("seed", count_pool(7, none=EITHER), lambda v: preset("quick", seed=v).seed),
    "preset.rpm": ("rpm", quantity_pool(250.0, 250.0 / unit.minute, 250.0 * SI, negative=ACCEPT, zero=ACCEPT,
                                        none=EITHER),
                   lambda v: preset("quick", rpm=v).rpm),
    "properties.Threads": ("Threads", [(ACCEPT, "1"), (ACCEPT, " 2 "), (VALUE, "-3"), (VALUE, "abc"), (VALUE, "1.5"),
                                       (VALUE, "99999"), (VALUE, ""), (VALUE, "0x2"), (TYPE, None), (TYPE, 2.0),
                                       (TYPE, True)],
                           lambda v: _two().simulation(platform="CPU", properties={"Threads": v}).cpu_threads),
    "Scene.rolling_model": ("rolling_model", [(ACCEPT, "fixed_arm"), (VALUE, "FIXED_ARM"), (VALUE, ""),
                                              (TYPE, None), (TYPE, 3), (TYPE, b"fixed_arm"), (TYPE, ["fixed_arm"])],
                            lambda v: dem.Scene(rolling_model=v).rolling_model),
    "simulation.damping": ("damping", [(ACCEPT, "half_step"), (VALUE, "half"), (TYPE, None), (TYPE, 1)],
                           lambda v: _two().simulation(damping=v) and None),
    "simulation.platform": ("platform", [(ACCEPT, "Reference"), (VALUE, "Abacus"),
                                         (VALUE, "reference"), (TYPE, None), (TYPE, 0)],
                            lambda v: _two().simulation(platform=v).platform_name),
    # contact laws
    "Material.youngs_modulus": ("youngs_modulus", quantity_pool(1e7, 10.0 * unit.megapascal, 1e7 * unit.newton,
                                                                none=EITHER),
                                lambda v: dem.Material(youngs_modulus=v).youngs_modulus),
    "Material.poisson_ratio": ("poisson_ratio", quantity_pool(0.3, 0.3 * unit.dimensionless, 0.3 * SI,
                                                              negative=ACCEPT, zero=ACCEPT, none=EITHER),
                               lambda v: dem.Material(poisson_ratio=v).poisson_ratio),
    "Scene.contact_model": ("contact_model", [(ACCEPT, "linear"), (ACCEPT, "hertz_mindlin"), (VALUE, "Hertz"),
                                              (VALUE, ""), (TYPE, None), (TYPE, 1), (TYPE, ["linear"])],
                            lambda v: dem.Scene(contact_model=v).contact_model),
    "Scene.normal_law": ("normal_law", [(ACCEPT, "4/3*E*sqrt(R)*delta^1.5"), (EITHER, None), (VALUE, ""),
                                        (VALUE, "   "), (VALUE, "delta^"), (VALUE, "unknown_name*delta"),
                                        (VALUE, "(" * 200), (TYPE, 3), (TYPE, b"delta"), (TYPE, ["delta"])],
                         lambda v: dem.Scene(contact_model="hertz_mindlin", normal_law=v).normal_law),
    # the granulator's geometry from mesh files (every refusal is a GeometryError, a ValueError)
    "load_geometry.axis": ("axis", [(e if e != TYPE else VALUE, v) for e, v in
                                    array_pool(None, [0, 1.0, 0], [0, 1.0, 0] * unit.dimensionless, [0, 1, 0] * SI)
                                    if e != ACCEPT or not unit.is_quantity(v)],
                           lambda v: _geometry(axis=v)),
    "load_geometry.blades": ("blades", [(e if e != TYPE else VALUE, v) for e, v in count_pool(3, none=EITHER)],
                             lambda v: _geometry(blades=v)),
    "load_geometry.units": ("units", [(ACCEPT, "m"), (VALUE, "inch"), (VALUE, "M"), (VALUE, None), (VALUE, 1.0)],
                            lambda v: _geometry(units=v)),
    "load_geometry.bowl": ("bowl", [(VALUE, "no/such/file.stl"), (VALUE, "."), (VALUE, _BAD_FILES["corrupt"]),
                                    (VALUE, _BAD_FILES["empty"]),
                                    (TYPE, 3), (TYPE, None)],
                           lambda v: _geometry(bowl=v)),
}
# the value an accepted input must be stored as, where it is not the value given
EXPECTED = {"properties.Threads": lambda v: int(v)}


_MESHES = {}


def _geometry(**kw):
    """load_geometry with the built-in Mi-Pro meshes (from files: the bowl's may be replaced)."""
    from openmmdem.geometry import mipro_scene_meshes
    from openmmdem.study.granulator import load_geometry

    if not _MESHES:
        folder = tempfile.mkdtemp()
        bowl, impeller = mipro_scene_meshes()
        for name, mesh in (("bowl", bowl), ("impeller", impeller)):
            mesh.export(os.path.join(folder, f"{name}.stl"))
            _MESHES[name] = os.path.join(folder, f"{name}.stl")
        os.makedirs(os.path.dirname(_BAD_FILES["corrupt"]), exist_ok=True)
        with open(_BAD_FILES["corrupt"], "wb") as f:
            f.write(np.random.default_rng(1).bytes(2000))
        open(_BAD_FILES["empty"], "wb").close()
    bowl = kw.pop("bowl", _MESHES["bowl"])
    load_geometry(bowl, _MESHES["impeller"], **kw)   # nothing to compare: it works or refuses


def _add(**kw):
    scene = dem.Scene()
    args = dict(positions=[[0, 0, 0], [0.01, 0, 0]], radius=1e-3, material=dem.Material())
    args.update(kw)
    scene.add_particles(**args)
    return scene


def _run(seconds):
    sim = _two().simulation(timestep=1e-6)
    sim.run(seconds)
    return sim.step_count * 1e-6


def _step(n):
    sim = _two().simulation()
    sim.step(n)
    return sim.step_count


def _set_rpm(index, rpm):
    sim = _rotating()
    sim.set_rpm(index, rpm)
    return sim.rpm(0)


def cases(seed):
    """The list of (target, expectation, value): every pool entry of every target, and random
    scalars and arrays, in a seeded order."""
    rng = np.random.default_rng(seed)
    out = []
    for name, (_, pool, _) in TARGETS.items():
        out += [(name, e, v) for e, v in pool]
        if name == "Scene.gravity":   # stepped with it: a huge one may end in a clear OpenMM error
            out += [(name, EITHER if e == ACCEPT else e, v) for e, v in random_arrays(rng, None)]
        elif name == "Rotation.origin":
            out += [(name, e, v) for e, v in random_arrays(rng, None)]
        elif name in ("add_particles.positions", "add_particles.velocities"):
            out += [(name, e, v) for e, v in random_arrays(rng, 2)]
        elif name == "Simulation.run":
            out += [(name, e, v) for e, v in random_scalars(rng, gap=(-4, 4))]
        elif isinstance(pool[0][1], float):   # the other quantities
            out += [(name, e, v) for e, v in random_scalars(rng)]
    order = rng.permutation(len(out))
    return [out[k] for k in order]


def expected_si(name, value):
    """The SI value an accepted input must be stored as."""
    if name in EXPECTED:
        return EXPECTED[name](value)
    if unit.is_quantity(value):
        for pool_value in TARGETS[name][1]:
            if pool_value[1] is value:
                return TARGETS[name][1][0][1]   # a Quantity in a pool stands for the pool's typical value
    return value


def run_case(name, value):
    """Outcome of one case: dict(ok, stored | error type, message)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            stored = TARGETS[name][2](value)
        except Exception as exc:   # what kind of exception is what the parent judges
            kinds = [k.__name__ for k in (TypeError, ValueError, IndexError, OverflowError) if isinstance(exc, k)]
            if isinstance(exc, openmm.OpenMMException):
                kinds.append("OpenMMException")
            return {"ok": False, "error": type(exc).__name__, "kinds": kinds, "message": str(exc)[:500]}
    if isinstance(stored, np.ndarray):
        stored = stored.tolist()
    return {"ok": True, "stored": stored if isinstance(stored, (int, float, list, str, type(None))) else float(stored)}


def describe(value):
    text = repr(value)
    return text if len(text) < 120 else text[:117] + "..."


def main(seed, start, stop):
    all_cases = cases(seed)
    for i in range(start, min(stop, len(all_cases))):
        name, expect, value = all_cases[i]
        print(json.dumps({"start": i, "target": name, "value": describe(value)}), flush=True)
        result = run_case(name, value)
        exp = expected_si(name, value) if expect == ACCEPT else None
        if isinstance(exp, np.ndarray) or (isinstance(exp, list)):
            exp = np.asarray(exp, float).tolist()
        elif exp is not None and not isinstance(exp, str):
            try:
                exp = float(np.asarray(exp, dtype=float)) if np.ndim(exp) == 0 else np.asarray(exp, float).tolist()
            except (TypeError, ValueError):
                exp = None
        scalar = isinstance(value, (bool, int, float, str, np.generic)) or value is None
        print(json.dumps(dict(result, case=i, target=name, expect=expect, value=describe(value),
                              value_str=str(value) if scalar else None, value_repr=repr(value) if scalar else None,
                              word=TARGETS[name][0], expected=exp)), flush=True)


if __name__ == "__main__":
    sys.path.insert(0, __file__.rsplit("/", 1)[0])   # helpers.py
    main(int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]))
