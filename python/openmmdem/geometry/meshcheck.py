"""Reading wall meshes and the paper's "mesh test" (section 3.1), in metres.

:func:`check_mesh` only looks: it never merges, removes or reorders anything in the mesh it is
given.  It works on the raw vertex/face arrays; coincident vertices (an STL file is a triangle
soup) are identified on a private copy of the indices so that topology can be judged.
"""
import os
import warnings
from dataclasses import dataclass, field

import numpy as np
import trimesh

__all__ = ["MeshError", "MeshWarning", "MeshReport", "load_mesh", "check_mesh"]

_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
_LIST = 10   # offending indices listed in a message


class MeshError(ValueError):
    """A mesh that the DEM walls cannot use (empty, non-finite, degenerate, duplicated, flipped)."""


class MeshWarning(UserWarning):
    """A mesh that can be used but may not be what was meant (e.g. open, non-manifold edges)."""


@dataclass
class MeshReport:
    """What :func:`check_mesh` found.

    Parameters
    ----------
    name : str
        The mesh's name.
    n_triangles, n_vertices : int
        Its size.
    closed : bool
        True when watertight.
    area : float
        Surface area (m^2).
    volume : float or None
        Enclosed volume when closed (m^3; positive: normals outward).
    max_aspect, mean_aspect : float
        Worst and mean aspect ratio, longest edge / (2 sqrt(3) inradius), 1 for an equilateral
        triangle.
    worst_aspect : list of (int, float)
        (triangle index, aspect ratio) of the five worst triangles.
    min_edge, max_edge : float
        Shortest and longest edge (m).
    """
    name: str
    n_triangles: int
    n_vertices: int
    closed: bool
    area: float
    volume: float = None
    max_aspect: float = 1.0
    mean_aspect: float = 1.0
    worst_aspect: list = field(default_factory=list)
    min_edge: float = 0.0
    max_edge: float = 0.0

    def __str__(self):
        worst = ", ".join(f"#{i}: {a:.2f}" for i, a in self.worst_aspect)
        vol = f"{self.volume:.6g} m^3" if self.volume is not None else "n/a (open)"
        return (f"mesh '{self.name}': {self.n_triangles} triangles, {self.n_vertices} vertices, "
                f"{'closed' if self.closed else 'OPEN'}\n"
                f"  area {self.area:.6g} m^2, volume {vol}\n"
                f"  edges {self.min_edge:.3g} .. {self.max_edge:.3g} m\n"
                f"  aspect ratio (1 = equilateral): mean {self.mean_aspect:.2f}, "
                f"max {self.max_aspect:.2f}; worst {worst}")


def _listed(idx):
    idx = np.asarray(idx).ravel()
    more = f" ... ({len(idx)} in all)" if len(idx) > _LIST else ""
    return "[" + ", ".join(str(int(i)) for i in idx[:_LIST]) + "]" + more


def load_mesh(mesh_or_path, units="m"):
    """A :class:`trimesh.Trimesh` in metres from a Trimesh or an STL/OBJ/PLY file.

    ``units`` is the length unit of the input ("m", "cm" or "mm"); the result is scaled to
    metres.  Files are read with ``process=False`` and only coincident vertices are then merged
    (STL stores each triangle's corners separately); degenerate or duplicate triangles are kept
    so that :func:`check_mesh` can report them.  A Trimesh argument is copied, never changed.

    Parameters
    ----------
    mesh_or_path : trimesh.Trimesh or str or os.PathLike
        The mesh, or a file trimesh reads.
    units : {"m", "cm", "mm"}
        Length unit of the input.

    Returns
    -------
    trimesh.Trimesh
        A new mesh, vertices in metres.
    """
    if units not in _UNITS:
        raise ValueError(f"units must be one of {sorted(_UNITS)}, got {units!r}")
    if isinstance(mesh_or_path, trimesh.Trimesh):
        src = mesh_or_path
        mesh = trimesh.Trimesh(np.array(src.vertices, dtype=float), np.array(src.faces),
                               process=False)
    elif isinstance(mesh_or_path, (str, os.PathLike)):
        path = os.fspath(mesh_or_path)
        if os.path.isdir(path):
            raise MeshError(f"{path} is a directory, not a mesh file")
        if not os.path.isfile(path):
            raise FileNotFoundError(f"mesh file not found: {path}")
        try:
            loaded = trimesh.load(path, process=False)
        except Exception as exc:   # trimesh raises many kinds for a bad file
            # (for a binary file that is not STL trimesh tries to decode it as text and may fail on
            # an optional module, whose name would only mislead)
            why = "" if isinstance(exc, ImportError) else f" ({type(exc).__name__}: {exc})"
            raise MeshError(f"{path} is not a readable mesh file (STL, OBJ or PLY){why}") from exc
        if isinstance(loaded, trimesh.Scene):
            parts = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
            if not parts:
                raise MeshError(f"{path} is not a readable mesh file: it holds no triangles")
            loaded = trimesh.util.concatenate(parts) if len(parts) > 1 else parts[0]
        if not isinstance(loaded, trimesh.Trimesh):
            raise MeshError(f"{path} is not a triangle mesh (got {type(loaded).__name__})")
        mesh = trimesh.Trimesh(np.array(loaded.vertices, dtype=float),
                               np.array(loaded.faces), process=False)
        if len(mesh.faces):
            mesh.merge_vertices()
    else:
        raise TypeError(f"expected a trimesh.Trimesh or a path, got {type(mesh_or_path).__name__}")
    if _UNITS[units] != 1.0:
        mesh.vertices = mesh.vertices * _UNITS[units]
    return mesh


def _orientation_classes(faces, edges_sorted, edge_face, directed_same):
    """Split each connected piece into two classes by relative winding (BFS over shared edges).

    Returns (flipped face indices: the smaller class of each piece, non-orientable flag).
    """
    n = len(faces)
    # Manifold edges only (shared by exactly two faces): pairs of faces and whether they agree.
    order = np.lexsort((edges_sorted[:, 1], edges_sorted[:, 0]))
    es = edges_sorted[order]
    same_next = np.all(es[1:] == es[:-1], axis=1)
    starts = np.flatnonzero(np.r_[True, ~same_next])
    counts = np.diff(np.r_[starts, len(es)])
    pairs = starts[counts == 2]
    fa, fb = edge_face[order[pairs]], edge_face[order[pairs + 1]]
    # Two faces agree when they traverse the shared edge in opposite directions.
    agree = directed_same[order[pairs]] != directed_same[order[pairs + 1]]
    adj = [[] for _ in range(n)]
    for a, b, ok in zip(fa.tolist(), fb.tolist(), agree.tolist()):
        adj[a].append((b, ok))
        adj[b].append((a, ok))
    parity = np.full(n, -1, dtype=np.int8)
    flipped, bad = [], False
    for seed in range(n):
        if parity[seed] >= 0:
            continue
        parity[seed] = 0
        stack, comp = [seed], [seed]
        while stack:
            f = stack.pop()
            for g, ok in adj[f]:
                want = parity[f] if ok else 1 - parity[f]
                if parity[g] < 0:
                    parity[g] = want
                    stack.append(g)
                    comp.append(g)
                elif parity[g] != want:
                    bad = True
        comp = np.asarray(comp)
        ones = comp[parity[comp] == 1]
        zeros = comp[parity[comp] == 0]
        flipped.extend((ones if len(ones) <= len(zeros) else zeros).tolist())
    return np.sort(np.asarray(flipped, dtype=np.int64)), bad


def check_mesh(mesh, name="mesh", require_closed=False, degenerate_rtol=1e-10):
    """The mesh test: check a triangle mesh for use as DEM walls; return a :class:`MeshReport`.

    Raises :class:`MeshError` naming ``name`` and the offending triangles for: no triangles,
    non-finite vertices, degenerate triangles (area below ``degenerate_rtol`` times the square
    of the bounding-box diagonal, or a repeated corner), duplicate triangles (same three corner
    positions) and inconsistent orientation (the smaller set of triangles wound against their
    neighbours is listed as flipped).  An open mesh (edges not shared by exactly two triangles)
    gives a :class:`MeshWarning`, or a MeshError with ``require_closed=True``.  Nothing in
    ``mesh`` is modified.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The mesh, vertices in metres.
    name : str
        Its label in the messages.
    require_closed : bool
        Refuse an open mesh instead of warning.
    degenerate_rtol : float
        Smallest triangle area, as a fraction of the squared bounding-box diagonal.

    Returns
    -------
    MeshReport
        Counts, watertightness, worst aspect ratios and the other findings.
    """
    verts = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if faces.ndim != 2 or len(faces) == 0:
        raise MeshError(f"mesh '{name}' is empty: it has no triangles")
    if faces.shape[1] != 3:
        raise MeshError(f"mesh '{name}' is not a triangle mesh (faces have {faces.shape[1]} corners)")
    if faces.min() < 0 or faces.max() >= len(verts):
        bad = np.flatnonzero(np.any((faces < 0) | (faces >= len(verts)), axis=1))
        raise MeshError(f"mesh '{name}': triangles {_listed(bad)} refer to missing vertices")
    finite = np.all(np.isfinite(verts), axis=1)
    if not finite.all():
        bad_v = np.flatnonzero(~finite)
        bad_f = np.flatnonzero(np.any(~finite[faces], axis=1))
        raise MeshError(f"mesh '{name}': non-finite coordinates at vertices {_listed(bad_v)} "
                        f"(triangles {_listed(bad_f)}), e.g. {verts[bad_v[0]].tolist()}")

    # Identify coincident vertices on a private index array (topology of a triangle soup).
    _, inverse = np.unique(verts, axis=0, return_inverse=True)
    f = inverse.reshape(-1)[faces]
    tri = verts[faces]
    edges_vec = tri[:, [1, 2, 0]] - tri
    lengths = np.linalg.norm(edges_vec, axis=2)
    area = 0.5 * np.linalg.norm(np.cross(edges_vec[:, 0], -edges_vec[:, 2]), axis=1)
    scale = float(np.linalg.norm(np.ptp(verts[np.unique(faces)], axis=0)))

    problems = []
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])
    degenerate = repeated | (area <= degenerate_rtol * scale ** 2)
    if degenerate.any():
        bad = np.flatnonzero(degenerate)
        problems.append(f"degenerate triangles (zero or near-zero area) {_listed(bad)}, "
                        f"areas {np.array2string(area[bad[:_LIST]], precision=3)} m^2 "
                        f"(threshold {degenerate_rtol * scale ** 2:.3g} m^2)")
    key = np.sort(f, axis=1)
    _, first, inv, cnt = np.unique(key, axis=0, return_index=True, return_inverse=True,
                                   return_counts=True)
    dup = np.flatnonzero(cnt.reshape(-1)[inv.reshape(-1)] > 1)
    if len(dup):
        groups = {}
        for i in dup.tolist():
            groups.setdefault(int(inv.reshape(-1)[i]), []).append(i)
        shown = "; ".join(str(g) for g in list(groups.values())[:_LIST])
        problems.append(f"duplicate triangles (same corners) {shown}")

    # Edge topology over the usable triangles (degenerate and repeated copies left out).
    use = ~degenerate
    use[dup] = False
    use[first[cnt > 1]] = True        # keep one of each duplicated set
    use &= ~degenerate
    fu = f[use]
    idx_u = np.flatnonzero(use)
    directed = np.concatenate([fu[:, [0, 1]], fu[:, [1, 2]], fu[:, [2, 0]]])
    edge_face = np.tile(np.arange(len(fu)), 3)
    edges_sorted = np.sort(directed, axis=1)
    directed_same = directed[:, 0] < directed[:, 1]
    _, ecount = np.unique(edges_sorted, axis=0, return_counts=True)
    closed = bool(len(fu) and np.all(ecount == 2))
    nonmanifold = int(np.sum(ecount > 2))
    flipped, non_orientable = _orientation_classes(fu, edges_sorted, edge_face, directed_same)
    if non_orientable:
        problems.append("the surface cannot be oriented consistently (Moebius-like)")
    elif len(flipped):
        problems.append(f"inconsistent orientation: triangles {_listed(idx_u[flipped])} are "
                        f"wound against their neighbours (flipped)")
    if problems:
        raise MeshError(f"mesh '{name}' failed the mesh test: " + "; ".join(problems))

    if not closed:
        n_open = int(np.sum(ecount == 1))
        msg = (f"mesh '{name}' is open: {n_open} boundary edges"
               + (f", {nonmanifold} edges shared by more than two triangles" if nonmanifold else ""))
        if require_closed:
            raise MeshError(msg + " (a closed mesh was required)")
        warnings.warn(msg, MeshWarning, stacklevel=2)

    inradius = 2.0 * area / lengths.sum(axis=1)
    aspect = lengths.max(axis=1) / (2.0 * np.sqrt(3.0) * inradius)
    worst = np.argsort(aspect)[::-1][:5]
    volume = None
    if closed:
        # Divergence theorem: positive when the normals (right-hand winding) point outward.
        volume = float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)
    return MeshReport(name=name, n_triangles=len(faces), n_vertices=int(inverse.max()) + 1,
                      closed=closed, area=float(area.sum()), volume=volume,
                      max_aspect=float(aspect.max()), mean_aspect=float(aspect.mean()),
                      worst_aspect=[(int(i), float(aspect[i])) for i in worst],
                      min_edge=float(lengths.min()), max_edge=float(lengths.max()))
