"""``analyze_run``: every result of section 3.7 / 4 for one run directory, as arrays (.npz),
pictures (.png) and a summary ``analysis.json``; ``main`` is the command line front end
(``python -m openmmdem.analysis RUN_DIR``; later ``openmmdem analyze RUN_DIR``)."""
from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from . import figures
from .cutcell import ExcludedRegion, box_free_volumes, wedge_free_volumes
from .frames import blade_centre_angle, impeller_motion, to_blade_frame
from .grids import BOWL_HEIGHT, BOWL_RADIUS, HorizontalGrid, VerticalGrid
from .io import AnalysisError, load_run
from .loads import impeller_loads
from .mixing import DEFAULT_CELL_SIZE, DEFAULT_N_MIN, mixing_over_time
from .observations import bed_height, paper_observations
from .nearwall import (PAPER_NEAR_WALL_MEASURED, PAPER_NEAR_WALL_SIMULATED, NearWallAccumulator,
                       NearWallWindow)
from .packing import packing_density
from .profiles import PAPER_HEIGHTS, ProfileAccumulator, profile_heights
from .sections import SectionAccumulator

__all__ = ["AnalysisReport", "RunGeometry", "analyze_run", "run_geometry", "main", "STEADY_STATE_T_MIN", "PAPER_SNAPSHOT_TIMES"]

STEADY_STATE_T_MIN = 5.0                           # s, section 3.7
PAPER_SNAPSHOT_TIMES = (0.009, 0.034, 0.089, 0.189)  # s after the impeller starts, Fig. 8
PAPER_REFERENCE = {
    "near_wall_tangential_velocity_simulated": PAPER_NEAR_WALL_SIMULATED,
    "near_wall_tangential_velocity_measured": PAPER_NEAR_WALL_MEASURED,
    "steady_state_t_min": STEADY_STATE_T_MIN,
    "rpm": 250.0,
    "tip_speed_at_250_rpm": 2 * math.pi * 250.0 / 60.0 * 0.033,
    "tangential_profile_heights": list(PAPER_HEIGHTS),
    "units": {"velocities": "m/s", "times": "s", "lengths": "m"},
}


@dataclass
class AnalysisReport:
    """What :func:`analyze_run` wrote and found.

    Parameters
    ----------
    out : Path
        The folder written.
    files : dict
        Name -> path of every array file (.npz), figure (.png) and analysis.json.
    summary : dict
        The content of analysis.json (SI units).
    results : dict
        The result objects themselves (sections, profile, near wall, packing, motion).
    """
    out: Path
    files: dict
    summary: dict
    results: dict = field(repr=False, default_factory=dict)


def _json_safe(x):
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, np.ndarray):
        return _json_safe(x.tolist())
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, Path):
        return str(x)
    return x


@dataclass
class RunGeometry:
    """What the analysis takes from the run's meshes (lengths in m).

    Parameters
    ----------
    radius : float
        The bowl's radius (its wall's corners, m).
    height : float
        The cavity's height above the floor (m).
    near_wall_radius : float
        The wall's radius where the camera cell looks (m).
    n_blades : int
        The impeller's blade count (or the run's ``--blades``).
    tip_radius : float
        The blades' tip radius (m).
    blade_top : float
        The blades' highest point above the floor (m).
    n_slabs : int
        Horizontal sections (the run's record, else enough for the cavity; older runs without a
        record keep the paper's 12).
    source : str
        Where these came from.
    wall : WallProfile or None
        The bowl wall's radius against height (:func:`~openmmdem.geometry.granulator.wall_profile`),
        None without a bowl mesh.
    """
    radius: float
    height: float
    near_wall_radius: float
    n_blades: int
    tip_radius: float
    blade_top: float
    n_slabs: int
    source: str
    wall: object = None


def _trimesh(m):
    import trimesh
    return trimesh.Trimesh(m.vertices - m.origin, m.triangles, process=False)


def run_geometry(run, slab_height=4.5e-3, window=None):
    """Measure a run's bowl and impeller with :mod:`openmmdem.geometry.granulator`.

    A blade count the run was given (``--blades``) takes the place of the one detected; a run
    without meshes gets the Mi-Pro's values.

    Parameters
    ----------
    run : Run
        The run (:func:`~openmmdem.analysis.io.load_run`).
    slab_height : float, optional
        Height of the horizontal sections (m), for their count.
    window : NearWallWindow, optional
        The camera cell, whose heights give the near-wall radius.

    Returns
    -------
    RunGeometry
        Lengths in m.
    """
    from ..geometry.granulator import measure_cavity, measure_impeller, wall_profile

    record = run.parameters.get("geometry") or {}
    window = window or NearWallWindow()
    b, imp = run.bowl, run.impeller
    if b is None:
        return RunGeometry(BOWL_RADIUS, BOWL_HEIGHT, BOWL_RADIUS, 3, 0.033, 0.018, 12,
                           "Mi-Pro (no bowl mesh in the run)")
    cavity = measure_cavity(_trimesh(b))
    y0, y1 = window.centre_height - 0.5 * window.height, window.centre_height + 0.5 * window.height
    near = cavity.corner_radius(y0, y1)
    if imp is not None:
        shape = measure_impeller(_trimesh(imp), record.get("blades_override"))
        n_blades, tip, blade_top = shape.n_blades, shape.tip_radius, shape.blade_top
    else:
        n_blades, tip, blade_top = 3, 0.033, 0.018
    slabs = record.get("section_slabs")
    if slabs is None:
        slabs = 12 if not record else max(1, int(math.ceil(cavity.height / slab_height - 1e-9)))
    return RunGeometry(cavity.radius, cavity.top, near, int(n_blades), float(tip), float(blade_top), int(slabs),
                       "the run's meshes", wall_profile(cavity))


def _snapshot_frames(run, times, frames):
    if times is None:
        inside = [t for t in PAPER_SNAPSHOT_TIMES if run.time[0] <= t <= run.time[-1]]
        if len(inside) == len(PAPER_SNAPSHOT_TIMES):
            times = inside
        else:
            return sorted(set(np.linspace(frames.start, frames.stop - 1, 4).round().astype(int)))
    return sorted(set(int(np.argmin(np.abs(run.time - t))) for t in times))


def analyze_run(run_dir, t_min=None, t_max=None, out=None, *, cell_size=4.5e-3, slab_height=4.5e-3,
                n_slabs=None, wedge_deg=None, fold_deg=None, vertical_cell=4.5e-3,
                heights=None, band=4.5e-3, dr=2e-3, profile_min_samples=10,
                section_min_samples=1, window=None, n_sub=8, snapshot_times=None, chunk_size=100,
                source="auto", dcd=None, topology=None, figures_too=True,
                mixing_cell=DEFAULT_CELL_SIZE, mixing_n_min=DEFAULT_N_MIN, mixing_points=500):
    """Analyse a run directory: every result of sections 3.7 and 4.

    The bowl's radius, wall and height, the blade count and the wall the camera cell sits on come
    from the run's meshes (:func:`run_geometry`).

    Parameters
    ----------
    run_dir : str or Path
        The run directory.
    t_min, t_max : float, optional
        The time window (s); t_min defaults to the paper's 5 s steady state, or to the first save
        point (with a warning) for runs that end before 5 s.
    out : str or Path, optional
        Output folder (default: the run directory).
    cell_size : float, optional
        Side of the horizontal sections' cells (m).
    slab_height : float, optional
        Height of the horizontal slabs (m).
    n_slabs : int, optional
        Number of slabs (default the run's own count).
    wedge_deg : float, optional
        Angle of each wedge (degrees; default the whole number of wedges nearest 10 degrees in a
        blade pitch).
    fold_deg : float, optional
        Angle folded over (degrees; default one blade pitch, 360 / blades).
    vertical_cell : float, optional
        Radial and vertical size of the wedge cells (m).
    heights : sequence of float, optional
        Heights of the tangential-velocity profiles (m; default
        :func:`~openmmdem.analysis.profiles.profile_heights` of the blade top: the paper's 6 to
        54 mm on the Mi-Pro).
    band : float, optional
        Height of each profile's band (m).
    dr : float, optional
        Radial bin width of the profiles (m).
    profile_min_samples, section_min_samples : int, optional
        Least samples (particle x save point) of a profile bin or section cell.
    window : NearWallWindow, optional
        The camera cell (default 20 mm x 20 mm on the bowl's own wall).
    n_sub : int, optional
        Cut-cell sub-cells per edge (:mod:`.cutcell`).
    snapshot_times : sequence of float, optional
        Times (s) of the Fig. 8 snapshots (default the paper's, else four spread over the window).
    chunk_size : int, optional
        Save points read at once.
    source : {"auto", "h5", "dcd"}, optional
        Where positions come from (:func:`~openmmdem.analysis.io.load_run`).
    dcd, topology : str or Path, optional
        The DCD and its topology (default in the run directory).
    figures_too : bool, optional
        Draw the figures (False: arrays and analysis.json only).
    mixing_cell : float, optional
        The Lacey index's cubic cells (m).
    mixing_n_min : int, optional
        Least particles per mixing cell.
    mixing_points : int, optional
        Most save points of the mixing index.

    Returns
    -------
    AnalysisReport
        The files written and the summary.

    Raises
    ------
    AnalysisError
        For bad input.
    """
    run = load_run(run_dir, source=source, dcd=dcd, topology=topology)
    out = Path(out) if out is not None else run.path
    out.mkdir(parents=True, exist_ok=True)
    notes = []
    if t_min is None:
        if run.time[-1] >= STEADY_STATE_T_MIN:
            t_min = STEADY_STATE_T_MIN
        else:
            t_min = float(run.time[0])
            notes.append(f"the run ends at {run.time[-1]:.4g} s, before the paper's "
                         f"{STEADY_STATE_T_MIN} s steady state: every save point is used")
            warnings.warn(notes[-1])
    frames = run.window(t_min, t_max)
    motion = impeller_motion(run)
    ref_angle = float(motion.angle[frames.start])
    geo = run_geometry(run, slab_height, window)
    bowl_r, bowl_h = geo.radius, geo.height
    n_slabs = geo.n_slabs if n_slabs is None else n_slabs
    fold_deg = 360.0 / geo.n_blades if fold_deg is None else fold_deg
    wedge_deg = fold_deg / max(1, round(fold_deg / 10.0)) if wedge_deg is None else wedge_deg
    imp = run.impeller
    imp_v = imp.vertices_at(ref_angle) if imp is not None else None
    imp_t = imp.triangles if imp is not None else None
    blade = blade_centre_angle(imp_v, imp_t, geo.n_blades) if imp is not None else 0.0

    hgrid = HorizontalGrid(cell_size, slab_height, n_slabs, bowl_r)
    sense = motion.sense
    vgrid = VerticalGrid(wedge_deg, fold_deg, vertical_cell, vertical_cell, bowl_r, bowl_h, blade, sense)
    hacc = SectionAccumulator(hgrid, run.radii, section_min_samples)
    vacc = SectionAccumulator(vgrid, run.radii, section_min_samples)
    heights = profile_heights(geo.blade_top, bowl_h) if heights is None else heights
    pacc = ProfileAccumulator(heights, band, dr, bowl_r, profile_min_samples, sense)
    window = window or NearWallWindow(bowl_radius=geo.near_wall_radius)
    nacc = NearWallAccumulator(run.n_particles, window, sense)
    for chunk in run.iter_frames(frames, chunk_size):
        b = to_blade_frame(chunk, motion, ref_angle)
        hacc.add(b)
        vacc.add(b)
        pacc.add(chunk.positions, chunk.velocities)
        nacc.add(chunk.time, chunk.positions, chunk.velocities)
    hsec, vsec, prof, near = hacc.result(), vacc.result(), pacc.result(), nacc.result()

    region = ExcludedRegion(bowl_r, bowl_h, imp_v, imp_t, geo.wall)
    hvol = box_free_volumes(*hgrid.cell_bounds(), region, n_sub=n_sub)
    vvol = wedge_free_volumes(vgrid, region, n_sub=n_sub)
    hpd, vpd = packing_density(hsec, hvol), packing_density(vsec, vvol)

    files = {}
    units = json.dumps({"centres/edges/radii/heights": "m", "v_*": "m/s", "*volume*": "m^3",
                        "count": "samples (particle x save point)", "packing_density": "1",
                        "time": "s", "angle": "rad", "torque": "N m", "power": "W"})

    def save(name, **arrays):
        path = out / f"{name}.npz"
        np.savez_compressed(path, units=units, **arrays)
        files[name] = path

    def sec_arrays(s, pd, vol):
        return dict(count=s.count, volume_sum=s.volume_sum, n_frames=s.n_frames,
                    cell_volume=vol.volume, free_volume=vol.free, free_volume_sigma=vol.sigma,
                    packing_density=pd.density, **{k: v for k, v in s.mean.items()})

    save("horizontal_sections", x_edges=hgrid.x_edges, z_edges=hgrid.z_edges, y_edges=hgrid.y_edges,
         x_centres=hgrid.x_centres, z_centres=hgrid.z_centres, **sec_arrays(hsec, hpd, hvol))
    save("vertical_sections", wedge_edges_deg=vgrid.wedge_edges_deg, r_edges=vgrid.r_edges,
         y_edges=vgrid.y_edges, blade_angle=blade, **sec_arrays(vsec, vpd, vvol))
    save("tangential_profile", heights=prof.heights, band=prof.band, r_edges=prof.r_edges,
         r_centres=prof.r_centres, count=prof.count, v_t=prof.v_t, mean_radius=prof.mean_radius)
    save("near_wall", time=near.time, frame_mean=near.frame_mean, mean=near.mean,
         crossing_mean=near.crossing_mean)

    omega_mean = float(np.mean(motion.omega[frames.start:frames.stop]))
    bed = bed_height(run.read_frames(0, 1).positions[0], run.radii)
    observations = paper_observations(prof, vsec, vpd, omega=omega_mean, bowl_radius=bowl_r,
                                      bed_height=bed, blade_top=geo.blade_top)
    loads = impeller_loads(run, frames, motion.omega) if imp is not None else None
    if loads is None:
        notes.append("frames.h5 holds no mesh loads (a file of an older version): no torque or power")
    else:
        series = loads.pop("series")
        save("impeller_loads", time=series["time"], torque=series["torque_Nm"],
             power=series["power_W"])
    mixing = mixing_over_time(run, cell_size=mixing_cell, n_min=mixing_n_min, max_points=mixing_points)

    if figures_too:
        impeller = (imp_v, imp_t) if imp is not None else None
        pics = {
            "fig09_horizontal_sections":
                lambda p: figures.plot_horizontal_sections(hsec, p, impeller, bowl_r, sense),
            "fig10_vertical_sections": lambda p: figures.plot_vertical_sections(vsec, p),
            "fig11_tangential_profile": lambda p: figures.plot_tangential_profile(
                prof, p, float(np.median(motion.omega[frames.start:frames.stop])), geo.tip_radius),
            "fig12_packing_horizontal":
                lambda p: figures.plot_packing_horizontal(hpd, hgrid, p, impeller, bowl_r),
            "fig13_packing_vertical": lambda p: figures.plot_packing_vertical(vpd, vgrid, p),
            "fig07_near_wall": lambda p: figures.plot_near_wall(near, p),
            "mixing_index": lambda p: figures.plot_mixing(mixing, p),
            **({"impeller_torque": lambda p: figures.plot_impeller_torque(dict(loads, series=series), p)}
               if loads is not None else {}),
        }
        for name, draw in pics.items():
            files[name] = draw(out / f"{name}.png")
        snaps = []
        for i in _snapshot_frames(run, snapshot_times, frames):
            fr = run.read_frames(i, i + 1)
            a = fr.mesh_angles[0, run.impeller_index] if imp is not None else 0.0
            snaps.append((float(fr.time[0]), fr.positions[0], fr.velocities[0], float(a)))
        files["fig08_snapshots"] = figures.plot_snapshots(snaps, out / "fig08_snapshots.png", imp,
                                                          bowl_r, bowl_h)

    omega_window = motion.omega[frames.start:frames.stop]
    summary = {
        "run_dir": str(run.path), "source": run.source,
        "time_window": {"t_min": float(run.time[frames.start]), "t_max": float(run.time[frames.stop - 1]),
                        "requested_t_min": t_min, "requested_t_max": t_max,
                        "n_save_points": len(frames)},
        "impeller": {"omega_source": motion.source, "omega_mean": float(np.mean(omega_window)),
                     "rpm_mean": float(np.mean(omega_window) * 60 / (2 * math.pi)),
                     "rpm_parameter": run.rpm, "reference_angle": ref_angle,
                     "blade_centre_angle": blade, "axis": motion.axis,
                     "sense": ("+x towards +z (clockwise seen from above; tangential velocities positive "
                               "that way)" if sense > 0 else "+z towards +x (counter-clockwise seen from "
                               "above; tangential velocities positive that way)"),
                     **({k: loads[k] for k in ("torque_Nm", "power_W", "mean_torque_vector_Nm",
                                               "mean_force_on_impeller_N", "definitions")}
                        if loads is not None else {}),
                     **({"loads_window": loads["window"]} if loads is not None else {})},
        "near_wall_tangential_velocity": near.crossing_mean,
        "near_wall": {"crossing_mean": near.crossing_mean, "sample_mean": near.mean,
                      "std": near.std, "n_samples": near.n_samples, "n_crossings": near.n_crossings,
                      "window": asdict(near.window)},
        "mean_packing_density": hpd.mean,
        "mean_packing_density_vertical": vpd.mean,
        "tangential_profile": [{"height": float(h), "band": prof.band,
                                "radii": prof.r_centres, "velocities": prof.v_t[k],
                                "samples": prof.count[k]} for k, h in enumerate(prof.heights)],
        "grids": {"horizontal": asdict(hgrid), "vertical": asdict(vgrid), "cut_cell_n_sub": n_sub},
        "geometry": asdict(geo),
        "mixing_index": mixing,
        "bed_height_at_start": bed,
        "paper_observations": observations,
        "paper_reference": PAPER_REFERENCE,
        "notes": notes,
        "files": {k: Path(v).name for k, v in files.items()},
    }
    summary = _json_safe(summary)
    with open(out / "analysis.json", "w") as f:
        json.dump(summary, f, indent=1)
    files["analysis"] = out / "analysis.json"
    return AnalysisReport(out, files, summary,
                          {"horizontal": hsec, "vertical": vsec, "profile": prof, "near_wall": near,
                           "packing_horizontal": hpd, "packing_vertical": vpd, "motion": motion})


def main(argv=None):
    """``openmmdem analyze RUN_DIR [options]``: analyse a run directory from the command line.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``analyze`` (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: 0 done, 2 bad input (one line on stderr).
    """
    ap = argparse.ArgumentParser(prog="openmmdem analyze",
                                 description="Analyse a run directory (paper sections 3.7 and 4).")
    ap.add_argument("run_dir")
    ap.add_argument("--t-min", type=float, default=None,
                    help="start of the time window in s (default 5 s, the paper's steady state)")
    ap.add_argument("--t-max", type=float, default=None, help="end of the time window in s")
    ap.add_argument("--out", default=None, help="output folder (default: the run directory)")
    ap.add_argument("--cell-size", type=float, default=4.5e-3, help="horizontal cell side in m")
    ap.add_argument("--source", choices=("auto", "h5", "dcd"), default="auto")
    ap.add_argument("--dcd", default=None, help="DCD path (default RUN_DIR/trajectory.dcd)")
    ap.add_argument("--topology", default=None, help="topology for the DCD (default RUN_DIR/topology.*)")
    ap.add_argument("--chunk-size", type=int, default=100, help="save points read at once")
    args = ap.parse_args(argv)
    try:
        rep = analyze_run(args.run_dir, args.t_min, args.t_max, args.out, cell_size=args.cell_size,
                          source=args.source, dcd=args.dcd, topology=args.topology,
                          chunk_size=args.chunk_size)
    except AnalysisError as exc:
        print(f"openmmdem analyze: error: {exc}", file=sys.stderr)
        return 2
    s = rep.summary
    print(f"analysed {s['time_window']['n_save_points']} save points, "
          f"{s['time_window']['t_min']:.4g}-{s['time_window']['t_max']:.4g} s")
    print(f"near-wall tangential velocity {s['near_wall_tangential_velocity']} m/s "
          f"(paper: {PAPER_NEAR_WALL_SIMULATED} simulated, {PAPER_NEAR_WALL_MEASURED} measured)")
    print(f"mean packing density {s['mean_packing_density']}")
    print(f"wrote {len(rep.files)} files to {rep.out}")
    return 0
