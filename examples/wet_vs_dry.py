"""The Mi-Pro bed dry and wet, side by side: the same run (``openmmdem mipro``, one preset) without and with
pendular liquid bridges of water on the granules, and the analysis' near-wall velocity, packing density and
impeller torque of both in one table and one figure.

    python examples/wet_vs_dry.py                                 # quick preset, water bridges of 1e-11 m^3
    python examples/wet_vs_dry.py --bridge-volume 2e-11 --threads 2 --work runs/wet_vs_dry
    python examples/wet_vs_dry.py --skip-runs --work runs/wet_vs_dry   # only the table and figure again

Writes, under ``--out`` (default examples/results/wet_vs_dry): ``dry_summary.json``, ``wet_summary.json``,
``dry_analysis.json``, ``wet_analysis.json`` (the runs' own files), ``comparison.json`` and ``table.md`` (the
numbers below) and ``wet_vs_dry.png``.  The runs themselves (frames, checkpoints) stay in ``--work``.
"""
import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

WATER = dict(surface_tension=0.072, contact_angle_deg=0.0)


def run(label, work, args):
    """One ``openmmdem mipro`` run (with its analysis) into work/label; returns its directory."""
    out = Path(work) / label
    cmd = [sys.executable, "-m", "openmmdem", "mipro", "--preset", args.preset, "--platform", "CPU", "--out", str(out),
           "--overwrite", "--quiet"]
    if args.threads:
        cmd += ["--threads", str(args.threads)]
    if label == "wet":
        cmd += ["--bridge-volume", repr(args.bridge_volume), "--surface-tension", repr(WATER["surface_tension"]),
                "--contact-angle", repr(WATER["contact_angle_deg"])]
    print("$ " + " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)
    return out


def numbers(summary, analysis):
    """The compared quantities of one run (SI)."""
    torque = analysis["impeller"]["torque_Nm"]
    blade_top = analysis["geometry"]["blade_top"]
    at_blade_top = min(analysis["tangential_profile"], key=lambda p: abs(p["height"] - blade_top))
    return {
        "near_wall_tangential_velocity_m_s": analysis["near_wall_tangential_velocity"],
        "near_wall_velocity_std_m_s": analysis["near_wall"]["std"],
        "near_wall_crossings": analysis["near_wall"]["n_crossings"],
        "mean_packing_density_horizontal": analysis["mean_packing_density"],
        "mean_packing_density_vertical": analysis["mean_packing_density_vertical"],
        "bed_height_at_start_m": analysis["bed_height_at_start"],
        "impeller_torque_Nm": torque["mean"],
        "impeller_torque_sem_Nm": torque["sem"],
        "impeller_power_W": analysis["impeller"]["power_W"]["mean"],
        "lacey_final": (summary.get("mixing") or {}).get("lacey_final"),
        "particle_steps_per_second": summary.get("particle_steps_per_second"),
        "profile_at_blade_top": at_blade_top,
        # the paper's remark on wet flow is about how the velocity next to the wall changes with height
        "wall_velocity_against_height": [
            (p["height"], next((v for v in reversed(p["velocities"]) if v is not None), None))
            for p in analysis["tangential_profile"]],
    }


def figure(dry, wet, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 5, figsize=(17, 3.6))
    bars = [("near-wall tangential\nvelocity (m/s)", "near_wall_tangential_velocity_m_s", None),
            ("mean packing density\n(horizontal sections)", "mean_packing_density_horizontal", None),
            ("impeller torque (N m)", "impeller_torque_Nm", "impeller_torque_sem_Nm")]
    for ax, (title, key, err) in zip(axes, bars):
        values = [dry[key], wet[key]]
        errors = [dry[err], wet[err]] if err else None
        ax.bar(["dry", "wet"], values, yerr=errors, color=["tab:gray", "tab:blue"], capsize=4)
        ax.set_title(title, fontsize=10)
    ax = axes[3]
    for label, data, colour in (("dry", dry, "tab:gray"), ("wet", wet, "tab:blue")):
        p = data["profile_at_blade_top"]
        if p:
            pts = [(r, v) for r, v in zip(p["radii"], p["velocities"]) if v is not None]
            ax.plot([1e3 * r for r, _ in pts], [v for _, v in pts], "o-", color=colour, label=label, ms=3)
    ax.set_xlabel("radius (mm)")
    ax.set_ylabel("mean tangential velocity (m/s)")
    ax.set_title(f"at the blade top ({1e3 * dry['profile_at_blade_top']['height']:.0f} mm)", fontsize=10)
    ax.legend()
    ax = axes[4]
    for label, data, colour in (("dry", dry, "tab:gray"), ("wet", wet, "tab:blue")):
        pts = [(h, v) for h, v in data["wall_velocity_against_height"] if v is not None]
        ax.plot([v for _, v in pts], [1e3 * h for h, _ in pts], "o-", color=colour, label=label, ms=3)
    ax.set_xlabel("tangential velocity, outermost ring (m/s)")
    ax.set_ylabel("height (mm)")
    ax.set_title("next to the wall, against height", fontsize=10)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--bridge-volume", type=float, default=1e-11, help="m^3 of water per bridge (default 1e-11)")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--work", default="runs/wet_vs_dry", help="where the runs go (default runs/wet_vs_dry)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "wet_vs_dry"))
    ap.add_argument("--skip-runs", action="store_true", help="use the runs already in --work")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for label in ("dry", "wet"):
        directory = Path(args.work) / label if args.skip_runs else run(label, args.work, args)
        summary = json.loads((directory / "summary.json").read_text())
        analysis = json.loads((directory / "analysis.json").read_text())
        shutil.copy(directory / "summary.json", out / f"{label}_summary.json")
        shutil.copy(directory / "analysis.json", out / f"{label}_analysis.json")
        results[label] = numbers(summary, analysis)
    dry, wet = results["dry"], results["wet"]
    bridge = json.loads((out / "wet_summary.json").read_text())["parameters"]
    rows = [("near-wall tangential velocity (m/s)", "near_wall_tangential_velocity_m_s", "{:.4f}"),
            ("  its standard deviation (m/s)", "near_wall_velocity_std_m_s", "{:.4f}"),
            ("mean packing density, horizontal sections", "mean_packing_density_horizontal", "{:.4f}"),
            ("mean packing density, vertical sections", "mean_packing_density_vertical", "{:.4f}"),
            ("settled bed height (m)", "bed_height_at_start_m", "{:.4f}"),
            ("impeller torque (N m)", "impeller_torque_Nm", "{:.5f}"),
            ("  its standard error (N m)", "impeller_torque_sem_Nm", "{:.5f}"),
            ("impeller power (W)", "impeller_power_W", "{:.4f}"),
            ("Lacey mixing index at the end", "lacey_final", "{:.3f}"),
            ("particle-steps per second", "particle_steps_per_second", "{:.3g}")]
    lines = [f"Preset {args.preset}; wet: water bridges (gamma {bridge['surface_tension']:g} N/m, contact angle "
             f"{bridge['contact_angle_deg']:g} deg) of {bridge['bridge_volume']:g} m^3 on every granule contact and "
             f"granule-wall contact.", "", "| quantity | dry | wet | wet / dry |", "| --- | --- | --- | --- |"]
    for label, key, f in rows:
        a, b = dry[key], wet[key]
        ratio = f"{b / a:.3f}" if a not in (None, 0) and b is not None else "-"
        lines.append(f"| {label} | {f.format(a) if a is not None else '-'} | {f.format(b) if b is not None else '-'} | {ratio} |")
    lines += ["", "Mean tangential velocity in the outermost ring of the profile (m/s), by height:", "",
              "| height (mm) | dry | wet |", "| --- | --- | --- |"]
    for (h, a), (_, b) in zip(dry["wall_velocity_against_height"], wet["wall_velocity_against_height"]):
        lines.append(f"| {1e3 * h:.0f} | {'-' if a is None else f'{a:.3f}'} | {'-' if b is None else f'{b:.3f}'} |")
    table = "\n".join(lines)
    print(table)
    (out / "table.md").write_text(table + "\n")
    (out / "comparison.json").write_text(json.dumps({"preset": args.preset, "bridge": {
        k: bridge[k] for k in ("bridge_volume", "surface_tension", "contact_angle_deg", "liquid_viscosity")},
        "dry": dry, "wet": wet, "command": "python examples/wet_vs_dry.py" + (
            f" --bridge-volume {args.bridge_volume:g}" if args.bridge_volume != 1e-11 else "")}, indent=1))
    figure(dry, wet, out / "wet_vs_dry.png")
    print(f"written to {out}")


if __name__ == "__main__":
    main()
