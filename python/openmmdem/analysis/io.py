"""Loading a run directory: ``frames.h5`` (h5py) and, optionally, ``trajectory.dcd`` (mdtraj).

Everything returned is SI: metres, seconds, m/s, rad, kg.  A :class:`Run` holds the small,
static part of a run (times, mesh angles, radii, meshes, parameters) in memory; the large
per-particle arrays are streamed in chunks of save points by :meth:`Run.iter_frames`, so
18,000 particles x 5,000 save points never has to fit in memory at once.
"""
from __future__ import annotations

import functools
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..motion import ROTATION_CONVENTION, rotate_about_axis

__all__ = ["AnalysisError", "Mesh", "Frames", "Run", "load_run", "check_rotation_convention", "FRAMES_FILE",
           "DCD_FILE"]

FRAMES_FILE = "frames.h5"
DCD_FILE = "trajectory.dcd"
NM = 1e-9  # metres per nanometre (mdtraj's length unit)

# Units each dataset must carry when it has a ``units`` attribute (anything else is refused
# rather than silently misread).
_UNITS = {"time": "s", "positions": "m", "velocities": "m/s", "angular_velocities": "rad/s",
          "forces": "N", "mesh_angles": "rad", "radii": "m", "masses": "kg"}


class AnalysisError(ValueError):
    """Bad analysis input: a missing run directory or dataset, or no save point in the window."""


@dataclass
class Mesh:
    """One triangle mesh of the scene, at its reference (angle 0) position.

    Parameters
    ----------
    name : str
        The mesh's name ("bowl", "impeller", ...).
    vertices : (V, 3) numpy.ndarray
        Vertices (m).
    triangles : (T, 3) numpy.ndarray
        Triangles (vertex indices).
    axis : (3,) numpy.ndarray
        Unit vector of its rotation axis (the right-hand rule).
    origin : (3,) numpy.ndarray
        A point on that axis (m).
    rotating : bool
        True for the impeller.
    """
    name: str
    vertices: np.ndarray
    triangles: np.ndarray
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotating: bool = False

    def vertices_at(self, angle):
        """The vertices after turning the mesh by an angle (right-handed about :attr:`axis`).

        Parameters
        ----------
        angle : float
            The mesh angle (rad).

        Returns
        -------
        numpy.ndarray
            (V, 3) vertices (m).
        """
        return rotate_about_axis(self.vertices, float(angle), self.axis, self.origin)


@dataclass
class Frames:
    """A chunk of consecutive save points.

    Parameters
    ----------
    index : (F,) numpy.ndarray
        Save-point numbers in the run.
    time : (F,) numpy.ndarray
        Times (s).
    positions, velocities : (F, N, 3) numpy.ndarray
        Particle centres (m) and velocities (m/s).
    mesh_angles : (F, M) numpy.ndarray
        Mesh angles (rad), one column per mesh of :attr:`Run.meshes`.
    """
    index: np.ndarray
    time: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    mesh_angles: np.ndarray

    def __len__(self):
        return len(self.time)


@dataclass
class Run:
    """The static part of a run and a reader for its save points (:func:`load_run` makes it).

    Parameters
    ----------
    path : Path
        The run directory.
    time : (F,) numpy.ndarray
        Every save point's time (s).
    mesh_angles : (F, M) numpy.ndarray
        Every save point's mesh angles (rad).
    radii, masses : (N,) numpy.ndarray
        Particle radii (m) and masses (kg).
    materials : (N,) numpy.ndarray
        Material index of each particle.
    meshes : list of Mesh
        The scene's meshes.
    parameters : dict
        The run's parameters (JSON, SI units).
    source : str
        Where positions come from: "h5" or "dcd".
    h5_path, dcd_path, topology_path : Path or None
        The files read.
    velocities_from_h5 : bool
        False when velocities are finite differences of DCD positions.
    """
    path: Path
    time: np.ndarray
    mesh_angles: np.ndarray
    radii: np.ndarray
    masses: np.ndarray
    materials: np.ndarray
    meshes: list
    parameters: dict
    source: str = "h5"
    h5_path: Path | None = None
    dcd_path: Path | None = None
    topology_path: Path | None = None
    velocities_from_h5: bool = True

    @property
    def n_frames(self):
        """Number of save points."""
        return len(self.time)

    @property
    def n_particles(self):
        """Number of particles."""
        return len(self.radii)

    def _find_mesh(self, name, rotating):
        for i, m in enumerate(self.meshes):
            if m.name == name:
                return i
        for i, m in enumerate(self.meshes):
            if m.rotating == rotating:
                return i
        return None

    @property
    def impeller_index(self):
        """Column of :attr:`mesh_angles` for the impeller (name "impeller", else the rotating mesh)."""
        return self._find_mesh("impeller", True)

    @property
    def bowl_index(self):
        """Index in :attr:`meshes` of the bowl (name "bowl", else the first static mesh), or None."""
        return self._find_mesh("bowl", False)

    @property
    def impeller(self):
        """The impeller's :class:`Mesh`, or None."""
        i = self.impeller_index
        return None if i is None else self.meshes[i]

    @property
    def bowl(self):
        """The bowl's :class:`Mesh`, or None."""
        i = self.bowl_index
        return None if i is None else self.meshes[i]

    @property
    def rpm(self):
        """The run's main-run speed parameter (RPM), or None when absent."""
        v = self.parameters.get("rpm")
        return None if v is None else float(v)

    def window(self, t_min=None, t_max=None):
        """The save points in a time window.

        Parameters
        ----------
        t_min, t_max : float, optional
            Ends of the window (s, inclusive; None: open).

        Returns
        -------
        range
            Save-point numbers with ``t_min <= time <= t_max`` (times are increasing).

        Raises
        ------
        AnalysisError
            When no save point lies in the window.
        """
        lo = 0 if t_min is None else int(np.searchsorted(self.time, t_min, side="left"))
        hi = self.n_frames if t_max is None else int(np.searchsorted(self.time, t_max, side="right"))
        if hi <= lo:
            span = (f"{self.time[0]:.6g} s to {self.time[-1]:.6g} s" if self.n_frames
                    else "no save points at all")
            raise AnalysisError(f"no save point in the time window [{t_min}, {t_max}] s "
                                f"(the run {self.path} holds {span})")
        return range(lo, hi)

    def iter_frames(self, frames=None, chunk_size=100):
        """Read save points in chunks.

        Parameters
        ----------
        frames : range, optional
            Consecutive save points (from :meth:`window`; default: all).
        chunk_size : int, optional
            Most save points per chunk.

        Yields
        ------
        Frames
            Consecutive chunks (m, m/s, rad).
        """
        frames = range(self.n_frames) if frames is None else frames
        if frames.step != 1:
            raise AnalysisError("iter_frames needs consecutive save points (a range with step 1)")
        for start in range(frames.start, frames.stop, max(1, int(chunk_size))):
            stop = min(start + chunk_size, frames.stop)
            yield self.read_frames(start, stop)

    def read_frames(self, start, stop):
        """Read save points ``start:stop`` as one chunk.

        Parameters
        ----------
        start, stop : int
            Save-point numbers (stop excluded).

        Returns
        -------
        Frames
            Positions (m), velocities (m/s) and mesh angles (rad).
        """
        lo, hi = max(start - 1, 0), min(stop + 1, self.n_frames)  # one-frame halo for differences
        need_fd = not self.velocities_from_h5
        if self.source == "dcd":
            pos = self._read_dcd(lo if need_fd else start, hi if need_fd else stop)
        else:
            pos = self._read_h5("positions", lo if need_fd else start, hi if need_fd else stop)
        if need_fd:
            t = self.time[lo:hi]
            vel = (np.gradient(pos, t, axis=0) if len(t) > 1 else np.zeros_like(pos))
            pos, vel = pos[start - lo:stop - lo], vel[start - lo:stop - lo]
        else:
            vel = self._read_h5("velocities", start, stop)
        return Frames(index=np.arange(start, stop), time=self.time[start:stop].copy(),
                      positions=pos, velocities=vel, mesh_angles=self.mesh_angles[start:stop])

    def _read_h5(self, name, start, stop):
        import h5py
        with h5py.File(self.h5_path, "r") as f:
            return np.asarray(f[name][start:stop], dtype=float)

    def _read_dcd(self, start, stop):
        import mdtraj as md
        top = _load_topology(str(self.topology_path))
        chunk = next(md.iterload(str(self.dcd_path), top=top, chunk=stop - start, skip=start))
        return np.asarray(chunk.xyz[: stop - start], dtype=float) * NM


@functools.lru_cache(maxsize=4)
def _load_topology(path):
    import mdtraj as md
    return md.load_topology(path)


def _check_units(name, dset):
    want = _UNITS.get(name)
    got = dset.attrs.get("units")
    if isinstance(got, bytes):
        got = got.decode()
    if want is not None and got is not None and str(got) != want:
        raise AnalysisError(f"dataset '{name}' has units '{got}', expected '{want}'")


def check_rotation_convention(f, path, convert_in_place=False):
    """Check which sense of rotation an open ``frames.h5`` was written with.

    Files written before openmmdem followed the right-hand rule have no ``rotation_convention``
    attribute: their mesh angles were left-handed turns about the recorded axis, which is the
    same motion as right-handed turns about the reversed axis.  Such a file is read with its axes
    reversed (a warning says so) and, with ``convert_in_place``, rewritten that way.

    Parameters
    ----------
    f : h5py.File
        The open file (writable when ``convert_in_place``).
    path : str or Path
        Its path, for the messages.
    convert_in_place : bool
        Reverse the stored axes and record the convention in the file.

    Returns
    -------
    bool
        True when the recorded axes must be reversed to be read by the right-hand rule.

    Raises
    ------
    AnalysisError
        For a convention this version does not know.
    """
    got = f.attrs.get("rotation_convention")
    if isinstance(got, bytes):
        got = got.decode()
    if got == ROTATION_CONVENTION:
        return False
    if got is not None:
        raise AnalysisError(f"{path} records the rotation convention {got!r}; this version of openmmdem "
                            f"reads {ROTATION_CONVENTION!r} only")
    warnings.warn(f"{path} was written before openmmdem followed the right-hand rule for rotations: its "
                  "mesh axes are read reversed (the same motion)"
                  + ("; the file now records the right-hand rule" if convert_in_place else
                     "; 'openmmdem paraview RUN_DIR' converts the file"), stacklevel=2)
    if convert_in_place:
        for key in f.get("meshes", {}):
            g = f["meshes"][key]
            if "axis" in g.attrs:
                g.attrs["axis"] = -np.asarray(g.attrs["axis"], float) + 0.0
        f.attrs["rotation_convention"] = ROTATION_CONVENTION
        return False
    return True


def _read_meshes(f, reverse_axes=False):
    meshes = []
    if "meshes" not in f:
        return meshes
    for key in sorted(f["meshes"].keys(), key=lambda k: int(k) if k.isdigit() else k):
        g = f["meshes"][key]
        for d in ("vertices", "triangles"):
            if d not in g:
                raise AnalysisError(f"mesh group 'meshes/{key}' lacks dataset '{d}'")
        name = g.attrs.get("name", key)
        name = name.decode() if isinstance(name, bytes) else str(name)
        meshes.append(Mesh(name=name, vertices=np.asarray(g["vertices"][...], float),
                           triangles=np.asarray(g["triangles"][...], np.int64),
                           axis=(-1.0 if reverse_axes else 1.0)
                           * np.asarray(g.attrs.get("axis", (0.0, 1.0, 0.0)), float) + 0.0,
                           origin=np.asarray(g.attrs.get("origin", (0.0, 0.0, 0.0)), float),
                           rotating=bool(g.attrs.get("rotating", False))))
    return meshes


def _find_topology(run_dir):
    for p in sorted(run_dir.glob("topology.*")):
        return p
    return None


def _dcd_length(dcd):
    import mdtraj as md
    with md.open(str(dcd)) as f:
        return len(f)


def load_run(run_dir, source="auto", dcd=None, topology=None):
    """Open a run directory.

    Parameters
    ----------
    run_dir : str or Path
        The run directory (it must hold ``frames.h5``).
    source : {"auto", "h5", "dcd"}
        "h5": positions and velocities from ``frames.h5``; "dcd": positions from the DCD via
        mdtraj (nm converted to m; times, radii, meshes from ``frames.h5``; velocities from
        ``frames.h5`` when it has them, else central finite differences of the DCD positions,
        with a warning); "auto": h5 when ``frames.h5`` has positions.
    dcd, topology : str or Path, optional
        Default ``RUN_DIR/trajectory.dcd`` and ``RUN_DIR/topology.*``.

    Returns
    -------
    Run
        Times (s), mesh angles (rad, right-handed about each mesh's axis), radii (m), masses (kg),
        meshes and parameters in memory; save points read on demand.

    Raises
    ------
    AnalysisError
        For a missing directory or file, a missing dataset, wrong units or inconsistent lengths.
    """
    import h5py

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise AnalysisError(f"run directory not found: {run_dir}")
    h5 = run_dir / FRAMES_FILE
    if not h5.is_file():
        raise AnalysisError(f"{h5} not found: the analysis needs frames.h5 for times, radii and "
                            "meshes (positions may come from a DCD)")
    dcd = Path(dcd) if dcd is not None else run_dir / DCD_FILE
    try:
        f = h5py.File(h5, "r")
    except OSError as exc:
        raise AnalysisError(f"cannot open {h5}: {exc}") from None
    with f:
        for name in ("time", "radii"):
            if name not in f:
                raise AnalysisError(f"{h5} lacks the dataset '{name}'")
        if source == "auto":
            source = "h5" if "positions" in f else "dcd"
        if source not in ("h5", "dcd"):
            raise AnalysisError(f"source must be 'auto', 'h5' or 'dcd', not {source!r}")
        if source == "h5" and "positions" not in f:
            raise AnalysisError(f"{h5} lacks the dataset 'positions'")
        for name in f:
            if isinstance(f[name], h5py.Dataset):
                _check_units(name, f[name])
        # A run cut short may leave datasets one save point apart: use what all of them hold.
        lengths = [len(f["time"])] + [len(f[d]) for d in ("positions", "velocities", "mesh_angles")
                                       if d in f and (source == "h5" or d != "positions")]
        meshes = _read_meshes(f, check_rotation_convention(f, h5))
        params = f.attrs.get("parameters", "{}")
        try:
            params = json.loads(params.decode() if isinstance(params, bytes) else params)
        except (TypeError, ValueError):
            raise AnalysisError(f"{h5}: the 'parameters' attribute is not valid JSON") from None
        has_vel = "velocities" in f
        n_h5 = min(lengths)
        time = np.asarray(f["time"][:n_h5], float)
        radii = np.asarray(f["radii"][...], float)
        masses = np.asarray(f["masses"][...], float) if "masses" in f else np.full_like(radii, np.nan)
        materials = (np.asarray(f["materials"][...], int) if "materials" in f
                     else np.zeros(len(radii), int))
        if "mesh_angles" in f:
            angles = np.asarray(f["mesh_angles"][:n_h5], float).reshape(n_h5, -1)
        elif meshes:
            raise AnalysisError(f"{h5} has meshes but lacks the dataset 'mesh_angles'")
        else:
            angles = np.zeros((n_h5, 0))
    if angles.shape[1] != len(meshes):
        raise AnalysisError(f"mesh_angles has {angles.shape[1]} columns for {len(meshes)} meshes")
    if np.any(np.diff(time) <= 0):
        raise AnalysisError(f"{h5}: times are not strictly increasing")

    run = Run(path=run_dir, time=time, mesh_angles=angles, radii=radii, masses=masses,
              materials=materials, meshes=meshes, parameters=params, source=source, h5_path=h5,
              velocities_from_h5=has_vel)
    if source == "dcd":
        if not dcd.is_file():
            raise AnalysisError(f"DCD file not found: {dcd}")
        top = Path(topology) if topology is not None else _find_topology(run_dir)
        if top is None or not top.is_file():
            raise AnalysisError(f"no topology for {dcd}: pass topology= (any file mdtraj reads)")
        n_atoms = _load_topology(str(top)).n_atoms
        if n_atoms != len(radii):
            raise AnalysisError(f"topology {top} has {n_atoms} atoms, frames.h5 {len(radii)} particles")
        n = min(_dcd_length(dcd), n_h5)
        if n != n_h5 or n != _dcd_length(dcd):
            warnings.warn(f"{dcd} and {h5} hold different numbers of save points; using the first {n}")
        run.time, run.mesh_angles = time[:n], angles[:n]
        run.dcd_path, run.topology_path = dcd, top
    if not run.velocities_from_h5:
        warnings.warn(f"no velocities in {h5}: using central finite differences of the positions "
                      "between save points (an average over the save interval, not the "
                      "instantaneous velocity)")
    return run
