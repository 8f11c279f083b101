"""The files of one run directory.

- ``trajectory.dcd``: positions at every save, written by OpenMM's own ``DCDReporter`` (lengths in
  the DCD are Angstrom, as the format wants; mdtraj reads them back in nm).
- ``topology.cif``: the granules as atoms (element C as a placeholder, one residue ``GRN`` each)
  with their real positions at the start of the main run, in PDBx/mmCIF.  PDB's fixed columns
  hold at most 9999.999 Angstrom = 1 micrometre, far short of the bowl's ~7e7 nm; mmCIF is
  free-format, so ``mdtraj.load("trajectory.dcd", top="topology.cif")`` works and a viewer
  shows the real first frame.
- ``frames.h5``: every save, SI units (see :class:`FramesWriter`), flushed after each frame.
- ``summary.json``: written by the procedure at the end (see :func:`write_json`).
"""
import json
import os
import struct
from pathlib import Path

import h5py
import numpy as np
from openmm import app, unit

from ..motion import ROTATION_CONVENTION, rotate_about_axis
from ..units import from_openmm

__all__ = ["FRAMES", "DCD", "TOPOLOGY", "SUMMARY", "FramesWriter", "DcdWriter", "Frame",
           "write_topology", "write_json", "read_frame"]

FRAMES, DCD, TOPOLOGY, SUMMARY = "frames.h5", "trajectory.dcd", "topology.cif", "summary.json"

_PER_PARTICLE = {"positions": "m", "velocities": "m/s", "angular_velocities": "rad/s", "forces": "N"}
# The loads the particles put on the meshes, per save: (name, shape per frame, units).
_LOADS = (("mesh_forces", ("M", 3), "N"), ("mesh_torques", ("M", 3), "N m"), ("impeller_power", (), "W"))
_LOADS_AVERAGING = ("mean over the time steps since the previous save (exact: every step's own force "
                    "evaluation); NaN at frame 0, which no main-run step precedes")
_LOADS_DESCRIPTION = {
    "mesh_forces": "force the particles exert on each mesh, world axes",
    "mesh_torques": "torque the particles exert on each mesh about its rotation origin (the world "
                    "origin for a static mesh), world axes",
    "impeller_power": "power the impeller delivers to the particles, -torque . omega (omega the "
                      "impeller's angular velocity vector)"}


class Frame:
    """One save point, SI.

    Parameters
    ----------
    **kw
        The fields, each None when not given: ``time`` (s, since the main run started), ``step``
        (the Context's step count), ``positions``, ``velocities``, ``angular_velocities``,
        ``forces`` (N, 3) in m, m/s, rad/s and N (contacts only, gravity excluded), ``mesh_angles``
        (M,) rad, ``state`` (the OpenMM State the DCD is written from), ``mesh_forces``,
        ``mesh_torques`` (M, 3) N and N m and ``impeller_power`` (W): the means over the steps since
        the previous save (None: not known, written as NaN).
    """

    __slots__ = ("time", "step", "positions", "velocities", "angular_velocities", "forces",
                 "mesh_angles", "state", "mesh_forces", "mesh_torques", "impeller_power")

    def __init__(self, **kw):
        for k in self.__slots__:
            setattr(self, k, kw.get(k))


def read_frame(sim, time):
    """Take a save point from a simulation with one ``getState`` (positions, velocities, forces).

    Parameters
    ----------
    sim : openmmdem.Simulation
        The running simulation.
    time : float
        The frame's time in s (counted from the start of the main run).

    Returns
    -------
    Frame
    """
    gpu = sim.platform_name in ("OpenCL", "CUDA")   # forces through the DEM kernels there (Simulation.forces_openmm)
    st = sim.context.getState(getPositions=True, getVelocities=True, getForces=not gpu)
    pos = st.getPositions(asNumpy=True).value_in_unit(unit.nanometer)
    vel = st.getVelocities(asNumpy=True).value_in_unit(unit.nanometer / unit.picosecond)
    frc = sim.forces_openmm(st)
    return Frame(time=float(time), step=int(st.getStepCount()), state=st,
                 positions=from_openmm(pos, "length"), velocities=from_openmm(vel, "velocity"),
                 forces=from_openmm(frc, "force"), angular_velocities=sim.angular_velocities,
                 mesh_angles=sim.mesh_angles)


def write_json(path, data):
    """Write JSON atomically (a temporary file, then a rename).

    Parameters
    ----------
    path : str or Path
        The file.
    data : dict
        JSON-able, numpy scalars and arrays included.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        json.dump(data, f, indent=2, default=_json_default)
        f.write("\n")
    os.replace(tmp, path)


def _json_default(x):
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"cannot write {type(x).__name__} to JSON")


# ------------------------------------------------------------------------------- HDF5

class FramesWriter:
    """``frames.h5``: datasets growing by one save point at a time, each with a ``units`` attribute.

    Per save (F along the first axis): ``time`` (F,) s since the main run started, ``step`` (F,)
    the Context's step count, ``positions``, ``velocities``, ``angular_velocities``, ``forces``
    (F, N, 3) in m, m/s, rad/s, N; ``mesh_angles`` (F, M) rad.  Static: ``radii`` (N,) m,
    ``masses`` (N,) kg, ``materials`` (N,) material index; group ``meshes/<i>`` with the mesh's
    ``vertices`` (V, 3) m at angle 0 and ``triangles`` (T, 3), attributes ``name``, ``axis``,
    ``origin`` (m), ``rotating``, and for a moving mesh ``nodes`` (F, V, 3) m, its vertices at every
    save (``frames.xdmf`` shows them in ParaView).  File attributes: ``parameters``, the run's
    parameters as JSON; ``rotation_convention``, the sense of ``mesh_angles`` about each ``axis``
    (the right-hand rule, :data:`openmmdem.motion.ROTATION_CONVENTION`).
    ``mesh_forces``, ``mesh_torques`` (F, M, 3) N and N m and ``impeller_power`` (F,) W are the
    means over the steps since the previous save (attribute ``averaging``).

    Each per-particle frame is one gzip-compressed chunk; the file is flushed after every frame so
    that it stays readable after an exception, a kill or Ctrl-C (HDF5 leaves the file in its last
    flushed state).

    Parameters
    ----------
    path : str or Path
        The file (``frames.h5``).
    sim : Simulation
        The running simulation (particles and meshes).
    parameters : dict
        The run's parameters (stored as JSON).
    append : bool, optional
        Reopen an existing file and cut it to ``keep`` frames (a resumed run).
    keep : int, optional
        Frames kept when appending.
    fields : sequence of str, optional
        The per-particle datasets written (positions always; attribute ``saved_fields`` lists them).
    float32 : bool, optional
        Store the per-particle datasets in single precision.
    """

    def __init__(self, path, sim, parameters, append=False, keep=None, fields=tuple(_PER_PARTICLE),
                 float32=False):
        self.path = Path(path)
        n = len(sim.radii)
        m = len(sim.mesh_angles)
        if append:
            self.f = h5py.File(self.path, "r+")
            held = self.f["positions"].shape[1]
            if held != n or self.f["mesh_angles"].shape[1] != m:
                self.f.close()
                raise ValueError(f"{self.path} holds another system ({held} particles, not {n})")
            # a resumed run keeps the fields and precision the file was started with
            self.fields = tuple(k for k in _PER_PARTICLE if k in self.f)
            self._grow_loads(m)
            self.truncate(self.count if keep is None else keep)
            self.f.attrs["parameters"] = json.dumps(parameters, default=_json_default)
            return
        self.f = h5py.File(self.path, "w")
        f = self.f
        f.attrs["parameters"] = json.dumps(parameters, default=_json_default)
        f.attrs["format"] = "openmmdem frames 1"
        f.attrs["rotation_convention"] = ROTATION_CONVENTION
        f.attrs["time_origin"] = "time is counted from the start of the main run (impeller at its rpm)"
        comp = dict(compression="gzip", compression_opts=4, shuffle=True)
        self._grow("time", (), np.float64, "s", chunk=1024, **comp)
        self._grow("step", (), np.int64, "1", chunk=1024, **comp)
        unknown = set(fields) - set(_PER_PARTICLE)
        if unknown or "positions" not in fields:
            raise ValueError(f"fields must include positions and be among {list(_PER_PARTICLE)}, "
                             f"got {list(fields)}")
        self.fields = tuple(k for k in _PER_PARTICLE if k in fields)
        f.attrs["saved_fields"] = ",".join(self.fields)
        for name in self.fields:
            self._grow(name, (n, 3), np.float32 if float32 else np.float64, _PER_PARTICLE[name],
                       chunk=1, **comp)
        self._grow("mesh_angles", (m,), np.float64, "rad", chunk=1024, **comp)
        self._grow_loads(m)
        self._static("radii", sim.radii, "m")
        self._static("masses", sim.masses, "kg")
        self._static("materials", sim.scene.material_indices.astype(np.int32), "1")
        for i, entry in enumerate(sim.scene.meshes):
            g = f.create_group(f"meshes/{i}")
            g.create_dataset("vertices", data=np.asarray(entry.mesh.vertices, float)).attrs["units"] = "m"
            g.create_dataset("triangles", data=np.asarray(entry.mesh.faces, np.int64)).attrs["units"] = "1"
            motion = entry.motion
            g.attrs["name"] = entry.name
            g.attrs["rotating"] = motion is not None
            g.attrs["axis"] = motion.axis if motion is not None else np.array([0.0, 1.0, 0.0])
            g.attrs["origin"] = motion.origin if motion is not None else np.zeros(3)
            g.attrs["origin_units"] = "m"
            if motion is not None:
                v = np.asarray(entry.mesh.vertices, float).shape
                self._grow(f"meshes/{i}/nodes", v, np.float64, "m", chunk=1, **comp)
        f.flush()

    def _grow_loads(self, m):
        """The meshes' loads, each the mean over the steps since the previous save (a file of an
        older version gains them on resume, NaN for the frames it already held)."""
        held = len(self.f["time"])
        for name, shape, units in _LOADS:
            if name in self.f:
                continue
            shape = tuple(m if d == "M" else d for d in shape)
            d = self.f.create_dataset(name, shape=(held,) + shape, maxshape=(None,) + shape,
                                      dtype=np.float64, chunks=(1024,) + shape, fillvalue=np.nan)
            d.attrs["units"] = units
            d.attrs["averaging"] = _LOADS_AVERAGING
            d.attrs["description"] = _LOADS_DESCRIPTION[name]

    def _grow(self, name, shape, dtype, units, chunk, **kw):
        d = self.f.create_dataset(name, shape=(0,) + shape, maxshape=(None,) + shape, dtype=dtype,
                                  chunks=(chunk,) + shape, **kw)
        d.attrs["units"] = units

    def _static(self, name, data, units):
        self.f.create_dataset(name, data=np.asarray(data)).attrs["units"] = units

    @property
    def count(self):
        """Frames held (the shortest dataset: a write cut short leaves one longer)."""
        return min(len(self.f[k]) for k in self._per_save())

    def _per_save(self):
        return ["time", "step", "mesh_angles"] + list(self.fields) + [k for k, _, _ in _LOADS] + self._nodes()

    def _nodes(self):
        return [f"meshes/{k}/nodes" for k in self.f.get("meshes", {}) if "nodes" in self.f["meshes"][k]]

    def truncate(self, n):
        """Cut every per-save dataset to its first frames.

        Parameters
        ----------
        n : int
            Frames kept.
        """
        if n > self.count:
            raise ValueError(f"{self.path} has {self.count} frames, cannot keep {n}")
        for k in self._per_save():
            d = self.f[k]
            d.resize(n, axis=0)
        self.f.flush()

    def append(self, frame):
        """Add one save point and flush the file.

        Parameters
        ----------
        frame : Frame
            The save point (SI).
        """
        i = self.count
        values = {"time": frame.time, "step": frame.step, "mesh_angles": frame.mesh_angles,
                  "positions": frame.positions, "velocities": frame.velocities,
                  "angular_velocities": frame.angular_velocities, "forces": frame.forces}
        for k, _, _ in _LOADS:
            v = getattr(frame, k)
            values[k] = np.nan if v is None else v
        for k in self._nodes():   # the moving meshes' nodes at this save
            g = self.f[k.rsplit("/", 1)[0]]
            values[k] = rotate_about_axis(g["vertices"][...], frame.mesh_angles[int(k.split("/")[1])],
                                          g.attrs["axis"], g.attrs["origin"])
        # time last: a reader that trusts `time` never sees a frame whose data is missing.
        for k in self._per_save()[1:] + ["time"]:
            d = self.f[k]
            d.resize(i + 1, axis=0)
            d[i] = values[k]
        self.f.flush()

    def close(self):
        """Flush and close; then write ``frames.xdmf`` beside the file (ParaView's view of it)."""
        if self.f.id.valid:
            self.f.flush()
            self.f.close()
            from .xdmf import write_xdmf
            try:
                write_xdmf(self.path)
            except ValueError:   # no save point yet: nothing for ParaView to show
                pass


# ------------------------------------------------------------------------------- DCD

def _topology(n):
    top = app.Topology()
    chain = top.addChain()
    carbon = app.Element.getBySymbol("C")  # a placeholder: tools want some element
    for _ in range(n):
        top.addAtom("G", carbon, top.addResidue("GRN", chain))
    return top


def write_topology(path, positions):
    """Write the granules' topology as PDBx/mmCIF.

    Parameters
    ----------
    path : str or Path
        The file (``topology.cif``).
    positions : array_like, shape (N, 3)
        The first frame's centres, m.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        app.PDBxFile.writeFile(_topology(len(positions)), np.asarray(positions) * 1e9 * unit.nanometer, f)
    os.replace(tmp, path)
    return path


class _ReporterView:
    """The three things ``DCDReporter.report`` reads from an ``app.Simulation``."""

    def __init__(self, topology, integrator):
        self.topology = topology
        self.integrator = integrator
        self.currentStep = 0


class DcdWriter:
    """``trajectory.dcd`` through ``openmm.app.DCDReporter``; flushed after each frame.

    Parameters
    ----------
    path : str or Path
        The file.
    sim : Simulation
        The running simulation.
    save_steps : int
        Steps between saves (the DCD header's interval).
    append : bool, optional
        Continue an existing file (a resumed run rewrites the frames after its checkpoint).
    keep : int, optional
        Frames kept when appending.
    """

    def __init__(self, path, sim, save_steps, append=False, keep=None):
        self.path = Path(path)
        n = len(sim.radii)
        if append:
            _truncate_dcd(self.path, n, keep)
        self._view = _ReporterView(_topology(n), sim.integrator)
        self.reporter = app.DCDReporter(str(self.path), int(save_steps), append=append)

    def append(self, frame):
        """Add one save point to the DCD (through OpenMM's DCDReporter) and flush it.

        Parameters
        ----------
        frame : Frame
            The save point (its ``state`` and ``step`` are written).
        """
        self._view.currentStep = frame.step
        self.reporter.report(self._view, frame.state)
        out = getattr(self.reporter, "_out", None)   # DCDReporter keeps its file here; flush it
        if out is not None:
            out.flush()

    def close(self):
        """Close the DCD file."""
        out = getattr(self.reporter, "_out", None)
        if out is not None and not out.closed:
            out.close()


def dcd_frame_count(path):
    """Number of frames a DCD's header claims.

    Parameters
    ----------
    path : str or Path
        The DCD file.

    Returns
    -------
    int
        The frame count.
    """
    with open(path, "rb") as f:
        f.seek(8)
        return struct.unpack("<i", f.read(4))[0]


_DCD_HEADER = 276  # bytes of the header OpenMM's DCDFile writes for a system without a unit cell


def _truncate_dcd(path, n_atoms, keep):
    """Cut an OpenMM DCD (no unit cell) to ``keep`` frames: file length and header count.

    The header's count is written before a frame's data, so after a kill it may count a frame
    that is not all there: the complete frames are those the file's length holds.
    """
    frame_bytes = 3 * (4 + 4 * n_atoms + 4)
    complete = max(0, (os.path.getsize(path) - _DCD_HEADER) // frame_bytes)
    count = min(dcd_frame_count(path), complete)
    keep = count if keep is None else int(keep)
    if keep > count:
        raise ValueError(f"{path} has {count} complete frames, cannot keep {keep}")
    with open(path, "r+b") as f:
        f.truncate(_DCD_HEADER + keep * frame_bytes)
        f.seek(8)
        f.write(struct.pack("<i", keep))
