"""``frames.xdmf``: a run's ``frames.h5`` as a time series that ParaView (and VTK) opens natively.

XDMF (eXtensible Data Model and Format, https://www.xdmf.org) is a small XML file that describes
heavy data kept in HDF5.  Here it points into the datasets ``frames.h5`` already holds, so nothing
is copied: each save point is one spatial collection of

- ``particles``: one vertex per particle, with point data ``radius`` (m), ``velocity`` (m/s),
  ``spin`` (rad/s) and ``force`` (N, contacts only) taken from ``frames.h5`` by hyperslabs;
- one triangle grid per mesh, named after it: a static mesh points at its reference vertices,
  a moving one at that save point's row of ``meshes/<i>/nodes`` (the turned nodes, m).

In ParaView: File > Open > frames.xdmf, choose the "Xdmf Reader", Apply; colour the particles by
``velocity`` (its magnitude is the speed) and show them with the "Point Gaussian" representation
scaled by ``radius``.  The file is XDMF version 2, the format of ParaView's "Xdmf Reader" (VTK's
``vtkXdmfReader``, which the tests read it back with).  That reader logs a note that it cannot cache
geometry given as a hyperslab; the data are read all the same.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import h5py
import numpy as np

from ..motion import rotate_about_axis

__all__ = ["XDMF", "write_xdmf", "add_mesh_nodes", "main"]

XDMF = "frames.xdmf"

# (dataset in frames.h5, attribute name in the XDMF)
_POINT_DATA = (("velocities", "velocity"), ("angular_velocities", "spin"), ("forces", "force"))


def _frame_count(f):
    """Save points every per-frame dataset holds (a run cut short may leave one dataset longer)."""
    names = ["time", "positions"] + [d for d, _ in _POINT_DATA if d in f]
    n = min(len(f[d]) for d in names if d in f)
    for key in f.get("meshes", {}):
        g = f["meshes"][key]
        if "nodes" in g:
            n = min(n, len(g["nodes"]))
    return n


def add_mesh_nodes(h5_path):
    """Add ``meshes/<i>/nodes`` (F, V, 3) m to a ``frames.h5`` written without them.

    The nodes of each moving mesh at every save point are its reference vertices turned by the
    recorded ``mesh_angles`` (the right-hand rule about the recorded axis).  Files that already have
    them are left as they are.

    Parameters
    ----------
    h5_path : str or Path
        The ``frames.h5`` of a run.

    Returns
    -------
    int
        The number of meshes whose nodes were added.
    """
    from ..analysis.io import check_rotation_convention

    added = 0
    with h5py.File(h5_path, "r+") as f:
        check_rotation_convention(f, h5_path, convert_in_place=True)
        n = len(f["time"])
        for i, key in enumerate(sorted(f.get("meshes", {}), key=int)):
            g = f["meshes"][key]
            if "nodes" in g or not bool(g.attrs.get("rotating", False)):
                continue
            v = np.asarray(g["vertices"][...], float)
            nodes = np.stack([rotate_about_axis(v, a, g.attrs["axis"], g.attrs["origin"])
                              for a in np.asarray(f["mesh_angles"][:n, i], float)]) if n else np.zeros((0,) + v.shape)
            d = g.create_dataset("nodes", data=nodes, maxshape=(None,) + v.shape, chunks=(1,) + v.shape,
                                 compression="gzip", compression_opts=4, shuffle=True)
            d.attrs["units"] = "m"
            added += 1
    return added


def _hdf(h5_name, dataset, dims, number="Float", precision=8):
    return (f'<DataItem Dimensions="{" ".join(map(str, dims))}" NumberType="{number}" '
            f'Precision="{precision}" Format="HDF">{escape(h5_name)}:{escape(dataset)}</DataItem>')


def _slab(h5_name, dataset, k, shape, precision=8):
    """Row ``k`` of the (F, ...) dataset ``dataset`` of shape ``shape``, as an XDMF hyperslab."""
    rest = shape[1:]
    start = " ".join(["%d" % k] + ["0"] * len(rest))
    stride = " ".join(["1"] * len(shape))
    count = " ".join(["1"] + [str(s) for s in rest])
    return (f'<DataItem ItemType="HyperSlab" Dimensions="{" ".join(map(str, rest))}" Type="HyperSlab">'
            f'<DataItem Dimensions="3 {len(shape)}" Format="XML">{start} {stride} {count}</DataItem>'
            f'{_hdf(h5_name, dataset, shape, precision=precision)}</DataItem>')


def write_xdmf(h5_path, xdmf_path=None):
    """Write the XDMF description of a ``frames.h5`` beside it (atomically).

    Parameters
    ----------
    h5_path : str or Path
        A run's ``frames.h5``.
    xdmf_path : str or Path, optional
        Where to write; default ``frames.xdmf`` in the same folder (the XDMF names the HDF5 file by
        its name only, so the two must stay side by side).

    Returns
    -------
    Path
        The XDMF file written.

    Raises
    ------
    ValueError
        When the file has no save points, or a moving mesh has no per-frame ``nodes`` (run
        :func:`add_mesh_nodes` first).
    """
    h5_path = Path(h5_path)
    xdmf_path = Path(xdmf_path) if xdmf_path is not None else h5_path.with_name(XDMF)
    name = os.path.relpath(h5_path, xdmf_path.parent)
    with h5py.File(h5_path, "r") as f:
        if "positions" not in f or "time" not in f:
            raise ValueError(f"{h5_path} holds no particle frames (no 'positions' or 'time' dataset)")
        n_frames = _frame_count(f)
        if n_frames == 0:
            raise ValueError(f"{h5_path} holds no save points yet")
        time = np.asarray(f["time"][:n_frames], float)
        n = f["positions"].shape[1]
        full = {d: f[d].shape for d in ["positions"] + [d for d, _ in _POINT_DATA] if d in f}
        width = {d: f[d].dtype.itemsize for d in full}   # 8, or 4 for a run saved in float32
        meshes = []
        for key in sorted(f.get("meshes", {}), key=int):
            g = f["meshes"][key]
            label = g.attrs.get("name", f"mesh {key}")
            label = label.decode() if isinstance(label, bytes) else str(label)
            moving = bool(g.attrs.get("rotating", False))
            if moving and "nodes" not in g:
                raise ValueError(f"{h5_path}: moving mesh '{label}' has no per-frame nodes; "
                                 "add them with openmmdem.study.xdmf.add_mesh_nodes")
            meshes.append((key, label, moving, g["vertices"].shape, g["triangles"].shape,
                           g["nodes"].shape if moving else None))
    out = ['<?xml version="1.0" ?>', '<Xdmf Version="2.0">', "<Domain>",
           '<Grid Name="run" GridType="Collection" CollectionType="Temporal">']
    radius = _hdf(name, "/radii", (n,))
    for k in range(n_frames):
        out.append(f'<Grid Name="frame {k}" GridType="Collection" CollectionType="Spatial">')
        out.append(f'<Time Value="{float(time[k])!r}"/>')
        out.append('<Grid Name="particles" GridType="Uniform">')
        out.append(f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1"/>')
        out.append(f'<Geometry GeometryType="XYZ">{_slab(name, "/positions", k, full["positions"], width["positions"])}</Geometry>')
        out.append(f'<Attribute Name="radius" AttributeType="Scalar" Center="Node">{radius}</Attribute>')
        for dataset, label in _POINT_DATA:
            if dataset in full:
                out.append(f'<Attribute Name="{label}" AttributeType="Vector" Center="Node">'
                           f'{_slab(name, "/" + dataset, k, full[dataset], width[dataset])}</Attribute>')
        out.append("</Grid>")
        for key, label, moving, vshape, tshape, nshape in meshes:
            out.append(f"<Grid Name={quoteattr(label)} GridType=\"Uniform\">")
            out.append(f'<Topology TopologyType="Triangle" NumberOfElements="{tshape[0]}">'
                       f'{_hdf(name, f"/meshes/{key}/triangles", tshape, "Int", 8)}</Topology>')
            nodes = (_slab(name, f"/meshes/{key}/nodes", k, nshape) if moving
                     else _hdf(name, f"/meshes/{key}/vertices", vshape))
            out.append(f'<Geometry GeometryType="XYZ">{nodes}</Geometry>')
            out.append("</Grid>")
        out.append("</Grid>")
    out += ["</Grid>", "</Domain>", "</Xdmf>", ""]
    tmp = xdmf_path.with_name(xdmf_path.name + ".tmp")
    tmp.write_text("\n".join(out))
    os.replace(tmp, xdmf_path)
    return xdmf_path


def main(argv=None):
    """``openmmdem paraview RUN_DIR``: write RUN_DIR/frames.xdmf.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``paraview`` (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: 0 done, 2 bad input (one line on stderr).
    """
    from ..cli import _Parser   # one-line errors, exit status 2

    ap = _Parser(prog="openmmdem paraview",
                                 description="Write RUN_DIR/frames.xdmf, which ParaView opens as a time series "
                                 "of the particles (radius, velocity, spin, force) and the meshes. Runs "
                                 "written before the meshes' nodes were saved per frame get them added to "
                                 "frames.h5 first.")
    ap.add_argument("run_dir")
    a = ap.parse_args(argv)
    h5 = Path(a.run_dir) / "frames.h5"
    if not h5.is_file():
        print(f"openmmdem paraview: error: {h5} not found (not a run directory, or no frames saved)",
              file=sys.stderr)
        return 2
    try:
        add_mesh_nodes(h5)
        path = write_xdmf(h5)
    except (OSError, ValueError, KeyError) as exc:
        print(f"openmmdem paraview: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}: open it in ParaView with the Xdmf Reader")
    return 0
