"""The Hertz-Mindlin model against the single-impact benchmarks of Chung & Ooi (2011): the tables of
docs/contact_models.md and the figure of the oblique impacts.

    python examples/contact_models.py [--out examples/results/contact_models]

About a minute on one core (Reference platform).  Writes tables.md and oblique_impacts.png to --out.
"""
import argparse
import math
import os
import sys

import numpy as np

from openmmdem.study import impacts

SPEED, FRICTION, RESTITUTION = 3.9, 0.092, 0.5
ANGLES = list(range(5, 90, 5))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results", "contact_models"))
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    lines = [f"Command: `python examples/contact_models.py`; spheres E = {impacts.E:g} Pa, nu = {impacts.NU}, "
             f"rho = {impacts.RHO:g} kg/m^3, R = {impacts.R} m (Reference platform).", ""]

    lines += ["Two identical spheres, elastic normal impact at 10 m/s (relative error against Hertz theory):", "",
              "| steps per contact | duration | max overlap | max force |", "| --- | --- | --- | --- |"]
    for n in (10, 20, 50, 100, 200, 1000):
        t, d, f, (t0, d0, f0) = impacts.two_sphere_impact(10.0, n)
        lines.append(f"| {n} | {t / t0 - 1:+.2e} | {d / d0 - 1:+.2e} | {f / f0 - 1:+.2e} |")

    lines += ["", f"Sphere-plane normal impact at {SPEED} m/s, 400 steps per contact:", "",
              "| e requested | e obtained | error |", "| --- | --- | --- |"]
    for e in (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9):
        vn, *_ = impacts.sphere_plane_impact(SPEED, 0.0, e, 0.0)
        lines.append(f"| {e:.1f} | {vn / SPEED:.4f} | {vn / SPEED / e - 1:+.2%} |")

    rows = []
    for angle in ANGLES:
        th = math.radians(angle)
        vn, vt, w, dissipated, lost = impacts.sphere_plane_impact(SPEED, angle, RESTITUTION, FRICTION,
                                                                  steps_per_contact=1000)
        ode_vt, ode_w, ratio = impacts.oblique_ode(SPEED, angle, RESTITUTION, FRICTION)
        _, _, ratio_abs = impacts.oblique_ode(SPEED, angle, RESTITUTION, FRICTION, cap="absolute")
        vn0, vt0 = SPEED * math.cos(th), SPEED * math.sin(th)
        rows.append((angle, vt0, vn0, vn, vt, w, ode_vt, ode_w, ratio, ratio_abs))
        print(f"angle {angle}: done", file=sys.stderr)
    lines += ["", f"Oblique sphere-plane impacts at {SPEED} m/s, e = {RESTITUTION}, mu = {FRICTION}, 1000 steps per "
              "contact; the ODE is the same single-contact model integrated by solve_ivp (Radau, rtol 1e-10); "
              "'sliding' is the rigid-body gross-sliding limit v_t - mu (1 + e) v_n; the last two columns are the "
              "friction impulse over mu times the normal impulse with the limit mu max(F_n, 0) (this engine) and "
              "mu |F_n| (LIGGGHTS), from the ODE:", "",
              "| angle (deg) | v_t engine | v_t ODE | v_t sliding | spin engine | spin ODE | impulse ratio | "
              "impulse ratio, mu abs(F_n) |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for angle, vt0, vn0, vn, vt, w, ode_vt, ode_w, ratio, ratio_abs in rows:
        sliding = vt0 - FRICTION * (1 + vn / vn0) * vn0
        lines.append(f"| {angle} | {vt:.5f} | {ode_vt:.5f} | {sliding:.5f} | {w:.4f} | {ode_w:.4f} | {ratio:.4f} | "
                     f"{ratio_abs:.4f} |")
    with open(os.path.join(args.out, "tables.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    a = np.array(rows)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    ax1.plot(a[:, 0], a[:, 4] / a[:, 1], "o", label="engine")
    ax1.plot(a[:, 0], a[:, 6] / a[:, 1], "-", label="ODE (solve_ivp)")
    ax1.plot(a[:, 0], 1 - FRICTION * (1 + a[:, 3] / a[:, 2]) / np.tan(np.radians(a[:, 0])), "--", label="gross sliding")
    ax1.set_ylim(-0.2, 1.05)
    ax1.set_xlabel("incidence angle from the normal (deg)")
    ax1.set_ylabel("rebound / incident tangential velocity")
    ax1.legend()
    ax2.plot(a[:, 0], -a[:, 5] * impacts.R / a[:, 1], "o", label="engine")
    ax2.plot(a[:, 0], -a[:, 7] * impacts.R / a[:, 1], "-", label="ODE (solve_ivp)")
    ax2.plot(a[:, 0], 2.5 * FRICTION * (1 + a[:, 3] / a[:, 2]) / np.tan(np.radians(a[:, 0])), "--", label="gross sliding")
    ax2.set_ylim(0, 1.2)
    ax2.set_xlabel("incidence angle from the normal (deg)")
    ax2.set_ylabel("rebound spin x R / incident tangential velocity")
    ax2.legend()
    fig.suptitle(f"Hertz-Mindlin oblique sphere-plane impacts, e = {RESTITUTION}, mu = {FRICTION}")
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "oblique_impacts.png"), dpi=120)
    return 0


if __name__ == "__main__":
    sys.exit(main())
