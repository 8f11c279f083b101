"""Speed against accuracy, measured knob by knob.

    python examples/speed_accuracy.py --quick          # a few minutes' worth cut to < 1 min (the tests run it)
    python examples/speed_accuracy.py --out results/   # the full tables, CSV files and a Pareto plot

Each study runs the same scene at several settings of one knob and reports an accuracy metric against
the cost, with the finest setting as the reference:

- timestep: the fraction C of Eq. 14 (on the contact's effective mass) for both dashpot-velocity
  schemes: energy error per elastic bounce (the paper's Fig. 5 method, Eq. 15), restitution error of a
  pair averaged over contact phases and in the worst phase (Fig. 4), the largest overlap, and the cost in
  steps per simulated second;
- skin: the neighbour-list factor k_ab: rebuilds per 1000 steps, speed, and the change in the result;
- stiffness: k of Eq. 8 at the Mi-Pro's 250 RPM tip speed: the overlap of a head-on impact at the tip
  speed against the paper's 0.1-1 % guidance, and the time step it forces;
- wall velocity: the element's velocity at its reference point (the paper) or at the contact point;
- precision: Reference (double) against the CPU platform's single-precision CustomNonbondedForce, and
  the custom against the native (fused, double-precision) path, on a resting bed with ~1e-7 m overlaps;
- mipro: the near-wall tangential velocity and packing density of a small Mi-Pro bed against the time
  step, the mesh resolution (0.5x to 4x the paper's element counts) and the wall-velocity choice.
"""
import argparse
import csv
import json
import math
import os
import sys
import time
import warnings

import numpy as np
import trimesh

import openmmdem as dem

R, RHO, K = 1e-3, 1750.0, 1e4


def floor_mesh(size=0.04):
    v = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]]) * size / 2
    return trimesh.Trimesh(vertices=v, faces=[[0, 2, 1], [0, 3, 2]], process=False)


def _scene(**kw):
    return dem.Scene(**kw)


# ---------------------------------------------------------------------------- time step

def energy_error_per_bounce(C, damping):
    """Eq. 15: (1 - h_r / h_0) x 100 for an elastic drop from 0.042 m (Table 1 particle, k = 1e4)."""
    mat = dem.Material(density=641.0, restitution=1.0, friction=0.0)
    scene = _scene(stiffness=K)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene.add_mesh(floor_mesh(), material=mat)
    h0 = 0.042
    scene.add_particles([[1e-4, h0, 2e-4]], radius=R, material=mat)
    m = dem.contact.sphere_mass(R, 641.0)
    sim = scene.simulation(timestep=C * math.sqrt(m / K), damping=damping)
    fall = math.sqrt(2 * (h0 - R) / 9.81)
    sim.run(0.98 * fall)
    chunk = max(1, int(0.5 / C))
    while sim.positions[0, 1] > R:
        sim.step(chunk)
    overlap = 0.0
    while sim.positions[0, 1] < R:
        sim.step(1)
        overlap = max(overlap, R - sim.positions[0, 1])
    # ballistic from here: the apex follows exactly from the state
    y, vy = sim.positions[0, 1], sim.velocities[0, 1]
    h_r = y + vy**2 / (2 * 9.81)
    return (1 - (h_r - R) / (h0 - R)) * 100, overlap / (2 * R)


def pair_restitution(e, C, phase, damping):
    m = dem.contact.sphere_mass(R, RHO)
    mstar = m / 2
    dt = C * math.sqrt(mstar / K)
    v = 0.2
    gap = 0.02 * R + phase * v * dt
    mat = dem.Material(density=RHO, restitution=e, friction=0.0)
    scene = _scene(stiffness=K, gravity=(0, 0, 0))
    scene.add_particles([[-R - gap / 2, 0, 0], [R + gap / 2, 0, 0]], radius=R, material=mat,
                        velocities=[[v / 2, 0, 0], [-v / 2, 0, 0]])
    sim = scene.simulation(timestep=dt, damping=damping)
    chunk = max(1, int(0.5 / C))
    touched = False
    while True:
        sim.step(chunk)
        x = sim.positions
        apart = x[1, 0] - x[0, 0] > 2 * R
        if not apart:
            touched = True
        elif touched:
            break
    u = sim.velocities
    return (u[1, 0] - u[0, 0]) / v


def timestep_study(quick):
    Cs = [0.05, 0.2, 1.0] if quick else [0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 1.5]
    phases = np.arange(4 if quick else 20) / (4 if quick else 20)
    rows = []
    for damping in ("predicted", "half_step"):
        for C in Cs:
            t0 = time.perf_counter()
            energy, overlap = energy_error_per_bounce(C, damping)
            errors = {}
            for e in (0.1, 0.5, 0.9):
                vals = np.array([pair_restitution(e, C, p, damping) for p in phases]) / e - 1
                errors[e] = (vals.mean(), np.abs(vals).max())
            rows.append({"study": "timestep", "damping": damping, "C": C,
                         "energy_error_pct": energy, "max_overlap_frac_d": overlap,
                         **{f"e{e}_mean_pct": 100 * m for e, (m, w) in errors.items()},
                         **{f"e{e}_worst_pct": 100 * w for e, (m, w) in errors.items()},
                         "steps_per_contact": math.pi / C, "wall_s": time.perf_counter() - t0})
    return rows


# ---------------------------------------------------------------------------- a small bed in the bowl

def small_bowl_bed(n_side=9, rpm=250.0, k_ab=1.5, wall_velocity="reference_point", normal_force="native",
                   platform="Reference", stiffness=K, bowl_triangles=428, impeller_triangles=868):
    from openmmdem.geometry import MIPRO_AXIS, mipro_bowl, mipro_impeller

    mat = dem.Material(density=RHO, restitution=0.9, friction=0.3)
    scene = _scene(stiffness=stiffness, neighbor_list_factor=k_ab, wall_velocity=wall_velocity,
                   normal_force=normal_force)
    scene.add_mesh(mipro_bowl(triangles=bowl_triangles), material=mat, name="bowl")
    scene.add_mesh(mipro_impeller(triangles=impeller_triangles), material=mat, name="impeller",
                   motion=dem.Rotation(rpm=rpm, axis=MIPRO_AXIS))
    g = np.stack(np.meshgrid(np.arange(-n_side, n_side + 1), np.arange(2), np.arange(-n_side, n_side + 1),
                             indexing="ij"), -1).reshape(-1, 3)
    pos = g * 2.2e-3 + [0, 0.0191, 0]   # just above the blades
    r = np.hypot(pos[:, 0], pos[:, 2])
    pos = pos[(r > 0.0075) & (r < 0.033)]
    scene.add_particles(pos, radius=R, material=mat)
    return scene.simulation(timestep=5.41e-6, platform=platform)


def skin_study(quick):
    rows = []
    steps = 400 if quick else 4000
    reference = None
    for k_ab in ([1.5, 3.0] if quick else [1.1, 1.25, 1.5, 2.0, 3.0]):
        sim = small_bowl_bed(k_ab=k_ab)
        builds0 = sim.contact_statistics["neighbor_list_builds"]
        t0 = time.perf_counter()
        sim.step(steps)
        wall = time.perf_counter() - t0
        x = sim.positions
        if reference is None:
            reference = x
        rows.append({"study": "skin", "k_ab": k_ab, "N": len(x), "steps": steps,
                     "rebuilds_per_1000_steps": 1000 * (sim.contact_statistics["neighbor_list_builds"] - builds0) / steps,
                     "particle_steps_per_s": len(x) * steps / wall,
                     "max_position_change_m": float(np.abs(x - reference).max())})
    return rows


def wall_velocity_study(quick):
    rows = []
    steps = 400 if quick else 8000
    for where in ("reference_point", "contact_point"):
        sim = small_bowl_bed(wall_velocity=where)
        sim.step(steps)
        x, v = sim.positions, sim.velocities
        alpha = np.arctan2(x[:, 2], x[:, 0])
        vt = v[:, 2] * np.cos(alpha) - v[:, 0] * np.sin(alpha)   # Eq. 17
        rows.append({"study": "wall_velocity", "wall_velocity": where, "N": len(x), "steps": steps,
                     "mean_tangential_velocity": float(vt.mean()), "max_speed": float(np.linalg.norm(v, axis=1).max())})
    return rows


def stiffness_study(quick):
    """Eq. 8 at 250 RPM: the overlap of a head-on impact at the impeller's tip speed, and the step."""
    rows = []
    v_tip = dem.contact.tip_speed(250.0, 0.033)
    m = dem.contact.sphere_mass(R, RHO)
    for k in ([1e3, 1e4, 1e5] if quick else [1e3, 1e4, 1e5, 1e6, 1e7]):
        overlap = v_tip * math.sqrt(m / k)      # wall impact at v_tip: (1/2) k d^2 = (1/2) m v^2, undamped
        dt = dem.contact.timestep(m, k, 0.2)
        rows.append({"study": "stiffness", "k": k, "tip_speed": v_tip, "impact_overlap_frac_d": overlap / (2 * R),
                     "within_1pct_guidance": bool(overlap / (2 * R) <= 0.01),
                     "timestep_C0.2": dt, "steps_per_second": 1 / dt,
                     "k_eq8_for_1pct": dem.contact.spring_constant(m, v_tip, 2 * R, 0.01)})
    return rows


def precision_study(quick):
    """Forces on a resting bed: CPU (single-precision CustomNonbondedForce) and native against Reference."""
    rows = []
    mat = dem.Material(density=RHO, restitution=0.5, friction=0.3)

    def bed(normal_force, platform):
        scene = _scene(normal_force=normal_force)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scene.add_mesh(floor_mesh(0.05), material=mat)
        g = np.stack(np.meshgrid(np.arange(6), np.arange(3), np.arange(6), indexing="ij"), -1).reshape(-1, 3)
        # a column whose centres sit 32 mm from the origin, as in the bowl: single precision then
        # resolves positions to a few nm, while the static overlaps here are ~1e-7 m
        offset = np.array([0.032, 0.0, 0.0])
        pos = g * (2 * R - 1e-7) + [0, R - 1e-7, 0] + offset
        scene.add_particles(pos, radius=R, material=mat)
        return scene.simulation(C=0.1, platform=platform)

    ref = bed("native", "Reference").forces
    scale = np.abs(ref).max()
    for nf, platform in (("custom", "Reference"), ("custom", "CPU"), ("native", "CPU")):
        f = bed(nf, platform).forces
        rows.append({"study": "precision", "path": nf, "platform": platform,
                     "max_force_error_rel": float(np.abs(f - ref).max() / scale),
                     "typical_overlap_m": 1e-7})
    return rows


def mipro_study(quick):
    """The Mi-Pro bed itself: near-wall tangential velocity (the paper's camera cell, Fig. 7) and mean
    packing density against the time step, the mesh resolution and where a moving element's velocity
    is taken, each with its cost.  Small bed, short run: the numbers compare settings with each other."""
    import tempfile

    from openmmdem.analysis import analyze_run
    from openmmdem.study.presets import preset
    from openmmdem.study.procedure import RunOptions, run_mipro

    base = dict(n_particles=300 if quick else 2000, duration=0.01 if quick else 0.5,
                save_every=0.005 if quick else 0.005, jog_angle_deg=0.0, settle_max=0.05 if quick else 0.3)
    m = dem.contact.sphere_mass(R, RHO)
    settings = [("reference", {})]
    if not quick:
        settings += [(f"C={C}", {"timestep": dem.contact.timestep(m, K, C)}) for C in (0.1, 0.5)]
        settings += [("half-step dashpot velocity", {"damping": "half_step"})]
        settings += [(f"mesh x{f}", {"bowl_triangles": int(428 * f), "impeller_triangles": int(868 * f)})
                     for f in (0.5, 2, 4)]
        settings += [("contact-point wall velocity", {"wall_velocity": "contact_point"})]
    rows = []
    for label, change in settings:
        params = preset("quick", **{**base, **change})
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            summary = run_mipro(params, out, RunOptions(progress=False), log=None)
            wall = time.perf_counter() - t0
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                analyze_run(out)
            with open(os.path.join(out, "analysis.json")) as f:
                a = json.load(f)
        rows.append({"study": "mipro", "setting": label, "N": params.n_particles, "C": params.C,
                     "bowl_triangles": params.bowl_triangles, "impeller_triangles": params.impeller_triangles,
                     "near_wall_v_t": a["near_wall_tangential_velocity"], "mean_packing": a["mean_packing_density"],
                     "max_overlap_frac_d": summary["max_overlap_fraction"],
                     "particle_steps_per_s": summary["particle_steps_per_second"], "wall_s": wall})
    return rows


def print_table(rows):
    if not rows:
        return
    keys = list(rows[0])
    widths = [max(len(k), *(len(_fmt(r.get(k))) for r in rows)) for k in keys]
    print("  ".join(k.ljust(w) for k, w in zip(keys, widths)))
    for r in rows:
        print("  ".join(_fmt(r.get(k)).ljust(w) for k, w in zip(keys, widths)))
    print()


def _fmt(x):
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def pareto_plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for damping, marker in (("predicted", "o"), ("half_step", "s")):
        sel = [r for r in rows if r["study"] == "timestep" and r["damping"] == damping]
        cost = [r["steps_per_contact"] for r in sel]
        err = [max(abs(r["e0.1_mean_pct"]), abs(r["e0.5_mean_pct"]), abs(r["e0.9_mean_pct"]), 1e-3) for r in sel]
        ax.loglog(cost, err, marker=marker, label=f"{damping} dashpot velocity")
        for r, c, e in zip(sel, cost, err):
            ax.annotate(f"C={r['C']}", (c, e), fontsize=7)
    ax.set_xlabel("steps per contact (cost)")
    ax.set_ylabel("worst mean restitution error over e = 0.1, 0.5, 0.9 (%)")
    ax.set_title("Speed against accuracy: the time step")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer settings and steps (< 1 minute)")
    parser.add_argument("--out", default=None, help="folder for CSV files and the Pareto plot")
    parser.add_argument("--only", default=None, help="comma-separated studies to run (default: all)")
    args = parser.parse_args(argv)
    studies = [("timestep", timestep_study), ("skin", skin_study), ("stiffness", stiffness_study),
               ("wall velocity", wall_velocity_study), ("precision", precision_study), ("mipro", mipro_study)]
    if args.only:
        wanted = {w.strip() for w in args.only.split(",")}
        studies = [(name, study) for name, study in studies if name in wanted]
    all_rows = []
    for name, study in studies:
        t0 = time.perf_counter()
        rows = study(args.quick)
        print(f"== {name} ({time.perf_counter() - t0:.1f} s)")
        print_table(rows)
        all_rows += rows
        if args.out:
            os.makedirs(args.out, exist_ok=True)
            with open(os.path.join(args.out, f"{name.replace(' ', '_')}.csv"), "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(rows)
    if args.out and any(r["study"] == "timestep" for r in all_rows):
        pareto_plot(all_rows, os.path.join(args.out, "pareto_timestep.png"))
        print(f"wrote {args.out}/*.csv and pareto_timestep.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
