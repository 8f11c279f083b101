"""A granulator from two mesh files, ready for the procedure: ``openmmdem granulator``.

:func:`load_geometry` reads a bowl and an impeller (any format trimesh reads, in ``units``),
runs the mesh test on both, turns and shifts them into the package's frame (the impeller's
axis along +y through x = z = 0, the cavity floor at y = 0: the frame every analysis expects),
measures the cavity and the blades, and refuses, with one clear message, what cannot be run:
a missing or unreadable file, an empty or non-finite mesh, an impeller that cuts the bowl, a
zero axis.  :func:`mipro_geometry` is the same record for the built-in Mi-Pro meshes and the
paper's fill block, so ``openmmdem mipro`` is this command with the paper's presets.

Lengths are metres, except in the mesh files, whose unit ``units`` gives.
"""
import argparse
import copy
import json
import math
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from ..geometry.granulator import (Cavity, ImpellerShape, measure_cavity, measure_impeller,
                                   place_meshes, swept_clash)
from ..geometry.meshcheck import _UNITS, MeshError, MeshWarning, check_mesh, load_mesh
from ..cli import _positive
from ..units import InputTypeError, choice, count, vector
from .fill import FillError, FillRegion, fill_block, fill_capacity

__all__ = ["GeometryError", "GranulatorGeometry", "load_geometry", "mipro_geometry", "fill_positions",
           "add_geometry_arguments", "geometry_from_args", "SLAB_HEIGHT"]

SLAB_HEIGHT = 4.5e-3       # m, the paper's horizontal sections (section 3.7)
PAPER_SLABS = 12           # the paper's count for the Mi-Pro bed
PLAUSIBLE_SIZE = (0.01, 5.0)   # m: a bowl's largest dimension outside this is likely a unit slip


class GeometryError(ValueError):
    """A bowl or impeller that cannot be run (the message says which and why)."""


@dataclass
class GranulatorGeometry:
    """A bowl and an impeller in the package's frame, and what was measured on them.

    Parameters
    ----------
    bowl, impeller : trimesh.Trimesh
        The meshes in metres, axis along +y, cavity floor at y = 0.
    cavity : Cavity
        The bowl's cavity (:func:`~openmmdem.geometry.granulator.measure_cavity`).
    impeller_shape : ImpellerShape
        The impeller's dimensions (:func:`~openmmdem.geometry.granulator.measure_impeller`).
    fill_region : FillRegion
        Where the initial block of particles goes (above the blades, inside the wall).
    gravity_direction : (3,) numpy.ndarray
        Unit vector in the package's frame (default -y: against the axis).
    source : dict
        Where the meshes came from (files, their unit, the turn and shift applied).
    mesh_check : dict
        The mesh test's report of each mesh.
    warnings : list of str
        One-line messages the user should see (implausible size, open meshes, fixes).
    section_slabs : int
        Horizontal sections of 4.5 mm the analysis cuts (enough for the cavity).
    blades_override : int or None
        The ``--blades`` count, or None.
    impeller_axis : (3,) numpy.ndarray
        Unit vector in the package's frame about which a positive RPM turns the impeller by the
        right-hand rule: +y for a granulator from files (a positive ``--rpm`` turns right-handed
        about ``--axis``), :data:`~openmmdem.geometry.MIPRO_AXIS` (-y) for the built-in Mi-Pro,
        whose positive RPM is the paper's sense (+x towards +z).
    """
    bowl: object
    impeller: object
    cavity: Cavity
    impeller_shape: ImpellerShape
    fill_region: FillRegion
    gravity_direction: np.ndarray = field(default_factory=lambda: np.array([0.0, -1.0, 0.0]))
    source: dict = field(default_factory=dict)
    mesh_check: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    section_slabs: int = PAPER_SLABS
    blades_override: int = None
    impeller_axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))

    def record(self):
        """The part the physics and the analysis depend on, as plain JSON.

        It goes into the run's parameters, so a resume with another geometry is refused.

        Returns
        -------
        dict
            Source, cavity, impeller, fill region, gravity direction, blades and sections (m).
        """
        d = {"source": self.source, "cavity": self.cavity.to_dict(),
             "impeller": self.impeller_shape.to_dict(),
             "fill_region": {"radius": self.fill_region.bowl_radius, "top": self.fill_region.bowl_height,
                             "floor": self.fill_region.floor, "shaft_radius": self.fill_region.hub_radius,
                             "units": "m"},
             "gravity_direction": [float(x) for x in self.gravity_direction],
             "n_blades": self.impeller_shape.n_blades, "blades_override": self.blades_override,
             "section_slabs": self.section_slabs,
             "impeller_axis": [float(x) for x in self.impeller_axis],
             "frame": "package frame: the impeller's axis along +y through x = z = 0, the cavity "
                      "floor at y = 0, metres"}
        return json.loads(json.dumps(d))

    def to_dict(self):
        """:meth:`record` plus the mesh test's reports and the warnings (for summary.json).

        Returns
        -------
        dict
            The record.
        """
        return dict(self.record(), mesh_check=self.mesh_check, warnings=list(self.warnings))

    def describe(self):
        """A few lines for the terminal.

        Returns
        -------
        list of str
            The mesh test's report of each mesh, how the files were read, and what was measured (mm).
        """
        c, s = self.cavity, self.impeller_shape
        lines = []
        for name, rep in self.mesh_check.items():
            worst = ", ".join(f"#{i} {a:.1f}" for i, a in rep["worst_aspect"][:3])
            lines.append(f"mesh test, {name}: {rep['n_triangles']} triangles, "
                         f"{'watertight' if rep['closed'] else 'open'}"
                         f"{' at the rim only' if rep.get('open_edges') else ''}, normals {rep['normals']}, "
                         f"worst aspect ratios {worst}")
        src = self.source
        if "files" in src:
            lines.append(f"meshes read in {src['units']} and turned so that the axis "
                         f"{tuple(src['axis'])} points up (+y), origin {tuple(src['origin'])} "
                         f"{src['units']} on the axis, cavity floor at y = 0")
        lines.append(f"bowl: {c.kind}, {'open top' if c.open_top else 'lidded'}, radius "
                     f"{1e3 * c.radius:.4g} mm, cavity height {1e3 * c.height:.4g} mm; impeller: "
                     f"{s.n_blades} blades ({s.blades_source}), tip radius {1e3 * s.tip_radius:.4g} mm, "
                     f"blade tops at {1e3 * s.blade_top:.4g} mm")
        return lines


def _report(rep, normals):
    return {"n_triangles": rep.n_triangles, "n_vertices": rep.n_vertices, "closed": rep.closed,
            "watertight": rep.closed, "area_m2": rep.area, "volume_m3": rep.volume,
            "max_aspect": rep.max_aspect, "mean_aspect": rep.mean_aspect,
            "worst_aspect": [[int(i), float(a)] for i, a in rep.worst_aspect],
            "min_edge_m": rep.min_edge, "max_edge_m": rep.max_edge, "normals": normals}


def _read(path, units, name, notes):
    """Load and test one mesh file; returns (mesh in metres, report dict); the mesh test's
    warnings go into ``notes`` as (mesh name, text)."""
    try:
        with np.errstate(invalid="ignore"):     # non-finite corners: check_mesh names them below
            mesh = load_mesh(path, units)
    except FileNotFoundError:
        raise GeometryError(f"{name} mesh file not found: {path}") from None
    except TypeError:   # neither a path nor a mesh
        raise InputTypeError(f"the {name} mesh must be a file path or a trimesh.Trimesh, got {path!r}") from None
    except (MeshError, OSError, ValueError) as exc:
        raise GeometryError(f"cannot read the {name} mesh {path}: {exc}") from None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MeshWarning)
        try:
            rep = check_mesh(mesh, name=name)
        except MeshError as exc:
            raise GeometryError(f"{path}: {exc}") from None
    notes.extend((name, str(w.message)) for w in caught if issubclass(w.category, MeshWarning))
    normals = "consistent (open mesh: no inside or outside)"
    if rep.closed:
        if rep.volume < 0:
            # A closed mesh wound inside out: the same surface, the trimesh convention restored.
            mesh.invert()
            rep.volume = -rep.volume
            normals = "pointed inward: fixed (every triangle turned over), now outward"
            notes.append((name, f"the {name} mesh's normals pointed inward; they were turned outward"))
        else:
            normals = "outward"
    return mesh, _report(rep, normals)


def _plausible(mesh, units, notes):
    size = float(np.max(np.ptp(np.asarray(mesh.vertices), axis=0)))
    lo, hi = PLAUSIBLE_SIZE
    if lo <= size <= hi:
        return
    other = "mm" if units != "mm" else "m"
    read_other = size / _UNITS[units] * _UNITS[other]
    notes.append(("bowl", f"the bowl is {size:.4g} m across when its file is read in {units}, or "
                 f"{read_other:.4g} m when read in {other}: a real granulator bowl is "
                 f"{lo:g} to {hi:g} m; check --units"))


def _vector(v, what, nonzero=False, hint=""):
    """The package's input rule (:func:`openmmdem.units.vector`), as a GeometryError."""
    try:
        return vector(v, what, nonzero=nonzero)
    except ValueError as exc:     # InputTypeError is a ValueError too
        text = str(exc)
        if nonzero and "zero vector" in text:
            text = f"{what} has zero length{hint}"
        raise GeometryError(text) from None


def _open_at_rim_only(bowl, cavity):
    """Whether every boundary edge of a placed bowl lies at its rim (the top of the cavity)."""
    e = np.asarray(bowl.edges_sorted)
    _, inv, cnt = np.unique(e, axis=0, return_inverse=True, return_counts=True)
    boundary = e[cnt[inv.reshape(-1)] == 1]
    if len(boundary) == 0:
        return False
    y = np.asarray(bowl.vertices)[boundary.reshape(-1), 1]
    return bool(np.all(y >= cavity.top - 1e-6 * max(cavity.height, 1e-300)))


def _fill_region(cavity, shape):
    """The block above the blade tops, inside the wall's closest point over its heights."""
    y = np.asarray(cavity.heights)
    above = y >= shape.blade_top
    clear = np.asarray(cavity.wall_clearance)[above] if above.any() else np.asarray(cavity.wall_clearance)[-1:]
    return FillRegion(bowl_radius=float(clear.min()), bowl_height=cavity.top,
                      floor=shape.blade_top, hub_radius=shape.shaft_radius)


def load_geometry(bowl, impeller, units="m", axis=(0.0, 1.0, 0.0), origin=(0.0, 0.0, 0.0),
                  blades=None, gravity=None):
    """Read, test, place and measure a bowl and an impeller.

    Parameters
    ----------
    bowl, impeller : str, Path or trimesh.Trimesh
        Mesh files (STL, OBJ, PLY, ...: any format trimesh reads) or meshes, in ``units``.
    units : {"m", "cm", "mm"}, optional
        The unit of the mesh files' coordinates.
    axis : (3,) array_like, optional
        The impeller's axis in the files' frame (any length but zero; it is turned to +y).
    origin : (3,) array_like, optional
        A point on that axis, in ``units``.
    blades : int, optional
        The number of blades, instead of the count detected.
    gravity : (3,) array_like, optional
        A direction in the files' frame (any length), default -axis.

    Returns
    -------
    GranulatorGeometry
        The placed meshes (m) and what was measured on them.

    Raises
    ------
    GeometryError
        With one line saying what is wrong (a missing or unreadable file, a mesh that fails the
        test, an impeller that cuts the bowl, an axis of zero length, ...).
    """
    try:
        choice(units, "the mesh files' unit (--units)", sorted(_UNITS))
        blades = None if blades is None else count(blades, "the number of blades (--blades)", minimum=1)
    except ValueError as exc:
        raise GeometryError(str(exc)) from None
    axis = _vector(axis, "the axis", nonzero=True, hint=": give its direction, e.g. --axis 0,0,1")
    origin = _vector(origin, "the origin")
    notes, reports = [], {}
    b, reports["bowl"] = _read(bowl, units, "bowl", notes)
    imp, reports["impeller"] = _read(impeller, units, "impeller", notes)
    _plausible(b, units, notes)
    try:
        b, imp, rot, shift = place_meshes(b, imp, axis, origin * _UNITS[units])
        cavity = measure_cavity(b)
        shape = measure_impeller(imp, blades)
    except ValueError as exc:
        raise GeometryError(str(exc)) from None
    if cavity.open_top and _open_at_rim_only(b, cavity):
        # an open-top bowl is open by design: the mesh test's "open" is no news there
        notes = [(n, t) for n, t in notes if not (n == "bowl" and " is open:" in t)]
        reports["bowl"]["open_edges"] = "at the rim only (an open-top bowl)"
    clash = swept_clash(cavity, imp, tolerance=1e-6 * cavity.height)   # STL's float32 round-off
    if clash is not None:
        raise GeometryError(f"{clash}: the impeller must turn freely inside the bowl (check "
                            "--axis, --origin and --units)")
    if gravity is None:
        g = np.array([0.0, -1.0, 0.0])
    else:
        g = rot @ _vector(gravity, "gravity (--gravity)", nonzero=True)
        g = g / np.linalg.norm(g)
    src = {"files": {"bowl": str(bowl), "impeller": str(impeller)}, "units": units,
           "axis": axis.tolist(), "origin": origin.tolist(), "rotation": rot.tolist(),
           "shift_m": shift.tolist(),
           "note": "a point p of the files (in metres) is at rotation @ p + shift_m in the run"}
    slabs = max(1, int(math.ceil(cavity.height / SLAB_HEIGHT - 1e-9)))
    return GranulatorGeometry(bowl=b, impeller=imp, cavity=cavity, impeller_shape=shape,
                              fill_region=_fill_region(cavity, shape), gravity_direction=g,
                              source=src, mesh_check=reports, warnings=[t for _, t in notes],
                              section_slabs=slabs,
                              blades_override=None if blades is None else int(blades))


def mipro_geometry(params):
    """The built-in Mi-Pro bowl and impeller, with the paper's fill block and 12 sections.

    Parameters
    ----------
    params : MiproParameters
        The run's parameters (their mesh resolutions are used).

    Returns
    -------
    GranulatorGeometry
        The 36 x 65 mm bowl, the three-bladed impeller with 18 mm blades and a 5 mm shaft (m).
    """
    from ..geometry import MIPRO_AXIS, mipro_bowl, mipro_impeller

    b, imp = mipro_bowl(params.bowl_triangles), mipro_impeller(params.impeller_triangles)
    reports = {n: _report(check_mesh(m, name=n), "outward") for n, m in (("bowl", b), ("impeller", imp))}
    return GranulatorGeometry(bowl=b, impeller=imp, cavity=measure_cavity(b),
                              impeller_shape=measure_impeller(imp), fill_region=FillRegion(),
                              source={"built_in": "Mi-Pro 250 ml bowl and three-bladed impeller",
                                      "units": "m"},
                              mesh_check=reports, section_slabs=PAPER_SLABS,
                              impeller_axis=np.array(MIPRO_AXIS))


def fill_positions(params, geometry):
    """The initial block of particles of a run in its granulator.

    Parameters
    ----------
    params : MiproParameters
        The run's parameters (particle count and radius, fill settings).
    geometry : GranulatorGeometry
        The granulator.

    Returns
    -------
    numpy.ndarray
        (n_particles, 3) centres (m).

    Raises
    ------
    FillError
        When the particles do not fit.
    """
    return fill_block(params.n_particles, params.particle_radius, geometry.fill_region,
                      gap=params.fill_gap, jitter=params.fill_jitter, footprint=params.fill_footprint,
                      seed=params.seed)


def particles_to_height(params, geometry, height):
    """How many particles the block holds when its top is at a height.

    Parameters
    ----------
    params : MiproParameters
        The run's parameters (particle radius, fill settings).
    geometry : GranulatorGeometry
        The granulator.
    height : float
        The block's top above the floor (m).

    Returns
    -------
    int
        The number of particles.
    """
    region = geometry.fill_region
    if not height > region.floor:
        raise FillError(f"--fill-height {height:g} m is not above the blade tops "
                        f"({region.floor:g} m above the floor): nothing can be filled")
    if height > geometry.cavity.top:
        raise FillError(f"--fill-height {height:g} m is above the cavity's top "
                        f"({geometry.cavity.top:g} m above the floor)")
    clearance = 0.5 * params.particle_radius
    n = fill_capacity(params.particle_radius, replace(region, bowl_height=height + clearance),
                      gap=params.fill_gap, footprint=params.fill_footprint)
    if n < 1:
        raise FillError(f"no particle of radius {params.particle_radius:g} m fits below "
                        f"--fill-height {height:g} m")
    return n


# ------------------------------------------------------------------------------ command line

def _triple(text):
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not three comma-separated numbers: {text!r}") from None
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise argparse.ArgumentTypeError(f"need three finite numbers X,Y,Z, got {text!r}")
    return v


def add_geometry_arguments(p):
    """Add the granulator's own options (``--bowl``, ``--impeller``, ``--units``, ...).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The parser to add them to.
    """
    p.add_argument("--bowl", required=True, metavar="FILE",
                   help="the bowl's mesh file (STL, OBJ, PLY, ...: any format trimesh reads)")
    p.add_argument("--impeller", required=True, metavar="FILE", help="the impeller's mesh file")
    p.add_argument("--units", default="m", choices=sorted(_UNITS),
                   help="length unit of the mesh files (default m; CAD files are often mm); "
                   "lengths given on this command line stay in metres")
    p.add_argument("--axis", type=_triple, default=[0.0, 1.0, 0.0], metavar="X,Y,Z",
                   help="the impeller's axis in the files, pointing up, out of the bowl (default "
                   "0,1,0; many CAD files have z up: 0,0,1); the meshes are turned so that it "
                   "points along +y")
    p.add_argument("--origin", type=_triple, default=[0.0, 0.0, 0.0], metavar="X,Y,Z",
                   help="a point on the axis, in the files' unit (default 0,0,0)")
    p.add_argument("--blades", type=_positive(int), metavar="N",
                   help="number of impeller blades (default: counted on the impeller mesh)")
    p.add_argument("--radius", type=_positive(float), metavar="R",
                   help="particle radius in m (default the preset's, 1e-3)")
    p.add_argument("--fill-height", type=_positive(float), metavar="H",
                   help="instead of --particles: fill the initial block up to H m above the "
                   "cavity floor (as many particles as fit; the settled bed is lower)")
    p.add_argument("--gravity", type=_triple, metavar="X,Y,Z",
                   help="gravity in m/s^2 in the files' frame (default 9.81 m/s^2 along -axis)")


def geometry_from_args(a, params):
    """The geometry and parameters of ``openmmdem granulator``'s parsed options.

    Parameters
    ----------
    a : argparse.Namespace
        The parsed options.
    params : MiproParameters
        The preset's parameters with the run options applied.

    Returns
    -------
    params : MiproParameters
        ``params`` with ``--radius``, ``--gravity`` and ``--fill-height`` applied.
    geometry : GranulatorGeometry
        The geometry from the files.

    Raises
    ------
    GeometryError, FillError
        Bad arguments (exit status 2).
    """
    if a.fill_height is not None and a.particles is not None:
        raise GeometryError("give either --particles or --fill-height, not both")
    geometry = load_geometry(a.bowl, a.impeller, a.units, a.axis, a.origin, a.blades, a.gravity)
    changes = {"particle_radius": a.radius}
    if a.gravity is not None:
        changes["gravity"] = float(np.linalg.norm(a.gravity))
    params = params.replace(**changes)
    if a.fill_height is not None:
        params = params.replace(n_particles=particles_to_height(params, geometry, a.fill_height))
    fill_positions(params, geometry)   # a fill that does not fit is refused before anything is written
    return params, geometry


class CavityWatch:
    """Which particles are out of the cavity, told apart by how they left.

    A particle whose centre has been above an open top left over the rim ("gone", whatever it does
    next: it may fall outside the bowl); any other centre outside the cavity went through a wall, a
    leak.  ``gone`` is kept across calls (and in checkpoints, through :meth:`state`).

    Parameters
    ----------
    cavity : Cavity
        The bowl's cavity.
    n : int
        Number of particles.
    gone : sequence of int, optional
        Particles already known to have left over the rim (from a checkpoint).
    """

    def __init__(self, cavity, n, gone=()):
        self.cavity = cavity
        self.gone = np.zeros(n, dtype=bool)
        self.gone[np.asarray(list(gone), dtype=np.int64)] = True

    def update(self, positions):
        """Mark the particles now above an open top as gone over the rim.

        Parameters
        ----------
        positions : (N, 3) array_like
            Particle centres (m, package frame).
        """
        self.gone[self.cavity.above_top(positions)] = True

    def outside(self, positions):
        """Leaked centres: outside the cavity and never above an open top.

        Parameters
        ----------
        positions : (N, 3) array_like
            Particle centres (m, package frame).

        Returns
        -------
        numpy.ndarray
            Their indices.
        """
        self.update(positions)
        out = self.cavity.outside(positions)
        return out[~self.gone[out]]

    def above_top(self, positions):
        """The particles that have left through the open top so far.

        Parameters
        ----------
        positions : (N, 3) array_like
            Particle centres (m, package frame).

        Returns
        -------
        numpy.ndarray
            Their indices.
        """
        self.update(positions)
        return np.flatnonzero(self.gone)

    def state(self):
        """The particles gone over the rim, for a checkpoint.

        Returns
        -------
        list of int
            Their indices.
        """
        return np.flatnonzero(self.gone).tolist()


_EPILOG = """\
The procedure, outputs and analysis are those of `openmmdem mipro` (see its --help): fill a block
above the blades, settle, jog, run, analyse.  The meshes are turned at load so that --axis points
up (+y) and shifted so that the axis is the y axis and the cavity floor is at y = 0; every output
(frames.h5, trajectory.dcd, the figures) is in that frame, and summary.json records the turn
and shift.  The mesh test's report of both meshes is printed and stored in summary.json.

An open-top bowl: particles thrown out over the rim are counted as having left through the open
top, not as leaks.  Bad input (a missing file, an empty mesh, an impeller that cuts the bowl, a
fill that does not fit, ...) is one line on stderr and exit status 2, before anything is written.
"""


def add_granulator_parser(sub, mipro):
    """Add ``openmmdem granulator`` to the subcommands.

    Its parser gets the options of ``mipro`` (copied, so that both keep the same run options) and
    the geometry's own.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of ``openmmdem``.
    mipro : argparse.ArgumentParser
        The ``mipro`` parser.

    Returns
    -------
    argparse.ArgumentParser
        The ``granulator`` parser.
    """
    g = sub.add_parser("granulator", help="the same study in your own bowl and impeller (mesh files)",
                       description="Fill your bowl, settle, jog the impeller, run at the chosen speed "
                       "saving frames, then analyse the run: openmmdem mipro with your geometry.",
                       epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_geometry_arguments(g)
    for action in mipro._actions:
        if action.dest == "out":
            action = copy.copy(action)
            action.help = "run directory (default runs/granulator-PRESET-DATE-TIME)"
        if action.dest == "rpm":   # the right-hand rule about the user's axis
            action = copy.copy(action)
            action.help = ("impeller speed of the main run in revolutions per minute (default 250); positive "
                           "turns right-handed about --axis (counter-clockwise seen from its tip), negative "
                           "the other way")
        if action.dest != "help":
            g._add_action(action)
    return g
