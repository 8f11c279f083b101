"""The paper's single-particle validation runs (section 3.4, Table 1): Figures 4 and 5.

A sphere of r = 1 mm, rho = 641 kg/m^3 falls onto a flat floor (the top face of a thin closed
slab at y = 0) with k = 1e4 N/m.  Heights are gaps between the sphere's bottom and the floor.

Fig. 4, :func:`drop_test`: restitution against the dashpot coefficient eta of Eq. 12 (eta from
the requested e with the wall contact's mass m), Table 1's step 3.42e-6 s, drop from 0.03 m.
The paper switched gravity off while the sphere touched the floor, so that only the dashpot
took energy, and measured e = sqrt(h1/h0) (Eq. 11).  This package's integrator keeps gravity
on, so three numbers are reported for each eta:

- ``e_velocity``: Eq. 10, |normal velocity at the first step after the contact| over |at the last
  step before it|, gravity on (the velocities of the two samples, not extrapolated to the touch);
- ``e_height``: Eq. 11 with gravity on throughout (rebound apex over drop height);
- ``e_height_gravity_off``: Eq. 11 with gravity switched off for the steps in contact, the paper's
  procedure (switched at step boundaries, so the step that enters and the one that leaves the
  contact still feel it).

Free flight is exact for velocity Verlet (gap + v^2/2g is conserved step by step), so the
three differ only by where gravity acts: ``e_velocity`` against ``e_height`` by the gravity
between the samples and the touching point, ``e_height`` against ``e_height_gravity_off`` by the
gravity during the ~50 us contact.  At Table 1's values both differences are a few 1e-5 in e
(measured: -0.5e-5 to -4e-5 and -2.4e-5 to -4.5e-5 for e = 0.1 ... 1), far below the
integrator's own restitution error at this step (e = 0.1 comes out as 0.093, e = 0.9 as 0.899);
:func:`drop_test` returns both differences for every e.

Fig. 5, :func:`timestep_study`: the energy error (1 - h_r/h_0) x 100 % (Eq. 15) of an undamped
(e = 1) drop from 0.042 m against C of Eq. 14 (dt = C sqrt(m/k), m the particle mass).
"""
import csv
import json
import math
from pathlib import Path

import numpy as np

from .. import contact
from ..materials import Material
from ..scene import Scene
from ..units import to_openmm

__all__ = ["TABLE1", "drop_once", "drop_test", "timestep_study", "plot_drop_test",
           "plot_timestep_study", "write_results"]

TABLE1 = {"particle_radius": 1e-3, "particle_density": 641.0, "stiffness": 1e4, "timestep": 3.42e-6,
          "drop_height": 0.03, "timestep_study_drop_height": 0.042, "gravity": 9.81}
_X = (0.004, 0.0)   # sphere's (x, z): well inside one triangle of the slab's top face


def _floor():
    import trimesh

    slab = trimesh.creation.box(extents=(0.02, 0.002, 0.02))
    slab.apply_translation((0.0, -0.001, 0.0))          # top face at y = 0
    return slab


def drop_once(restitution, timestep, drop_height, radius=1e-3, density=641.0, stiffness=1e4,
              gravity=9.81, gravity_off_in_contact=False, platform="Reference"):
    """Drop one sphere onto the floor and follow it to the apex of its first rebound.

    Parameters
    ----------
    restitution : float
        Requested coefficient of restitution (dimensionless; the dashpot of Eq. 12).
    timestep : float
        Time step (s).
    drop_height : float
        Initial gap between the sphere and the floor (m).
    radius : float, optional
        Sphere radius (m).
    density : float, optional
        Sphere density (kg/m^3).
    stiffness : float, optional
        Normal spring constant (N/m).
    gravity : float, optional
        Gravitational acceleration (m/s^2).
    gravity_off_in_contact : bool, optional
        Switch gravity off while the sphere touches the floor (the contact alone dissipates).
    platform : {"Reference", "CPU"}, optional
        The OpenMM platform.

    Returns
    -------
    dict
        SI: v_before, v_after (normal velocity at the last sample before and the first after the
        contact, m/s), rebound_height (apex gap, m), drop_height (m), contact_steps.
    """
    mat = Material(density=density, restitution=restitution, friction=0.0, rolling_friction=0.0)
    scene = Scene(stiffness=stiffness, gravity=(0.0, -gravity, 0.0), normal_force="native")
    scene.add_particles([[_X[0], radius + drop_height, _X[1]]], radius, mat)
    scene.add_mesh(_floor(), mat, name="floor")
    sim = scene.simulation(timestep=timestep, platform=platform)
    g_on = to_openmm(np.array([0.0, -gravity, 0.0]), "acceleration")

    def state():
        return sim.positions[0, 1] - radius, sim.velocities[0, 1]

    # Fall to a few steps above the floor in one go, then one step at a time through the contact.
    t_fall = math.sqrt(2.0 * drop_height / gravity)
    sim.step(max(0, int(t_fall / timestep) - 20))
    gap, v = state()
    while gap >= 0.0:
        v_before = v
        sim.step(1)
        gap, v = state()
    n_contact = 0
    if gravity_off_in_contact:
        sim.integrator.setGravityXYZ(0.0, 0.0, 0.0)
    while gap < 0.0:
        sim.step(1)
        n_contact += 1
        gap, v = state()
        if n_contact > 10_000_000:
            raise RuntimeError("the sphere never left the floor")
    sim.integrator.setGravityXYZ(*g_on.tolist())
    v_after = v
    # Up to the apex: in chunks to a few steps before it, then step by step.
    sim.step(max(0, int(v / gravity / timestep) - 5))
    best, (gap, v) = gap, state()
    while v > 0.0:
        best = max(best, gap)
        sim.step(1)
        gap, v = state()
    best = max(best, gap)
    return {"v_before": float(v_before), "v_after": float(v_after), "rebound_height": float(best),
            "drop_height": float(drop_height), "contact_steps": n_contact}


def drop_test(restitutions=(0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0), timestep=None,
              drop_height=None, platform="Reference"):
    """Fig. 4: for each requested e, the dashpot eta of Eq. 12 and the measured restitution.

    Parameters
    ----------
    restitutions : sequence of float, optional
        The requested coefficients (dimensionless).
    timestep : float, optional
        Time step (s; default Table 1's).
    drop_height : float, optional
        Initial gap (m; default Table 1's).
    platform : {"Reference", "CPU"}, optional
        The OpenMM platform.

    Returns
    -------
    dict
        ``parameters`` and ``rows`` (one dict per e: e_requested, eta (N s/m), e_theory (Eq. 12
        inverted), e_velocity, e_height, e_height_gravity_off, and the differences).
    """
    p = dict(TABLE1)
    dt = p["timestep"] if timestep is None else float(timestep)
    h0 = p["drop_height"] if drop_height is None else float(drop_height)
    m = contact.sphere_mass(p["particle_radius"], p["particle_density"])
    rows = []
    for e in restitutions:
        kw = dict(timestep=dt, drop_height=h0, radius=p["particle_radius"], density=p["particle_density"],
                  stiffness=p["stiffness"], gravity=p["gravity"], platform=platform)
        on = drop_once(e, **kw)
        off = drop_once(e, gravity_off_in_contact=True, **kw)
        eta = contact.damping_coefficient(e, m, p["stiffness"])
        row = {"e_requested": float(e), "eta": float(eta) + 0.0,   # + 0.0: no "-0" for e = 1
               "e_theory": float(contact.restitution(eta, m, p["stiffness"])),
               "e_velocity": abs(on["v_after"] / on["v_before"]),
               "e_height": math.sqrt(max(on["rebound_height"], 0.0) / h0),
               "e_height_gravity_off": math.sqrt(max(off["rebound_height"], 0.0) / h0),
               "contact_steps": on["contact_steps"]}
        row["velocity_minus_height"] = row["e_velocity"] - row["e_height"]
        row["height_minus_gravity_off"] = row["e_height"] - row["e_height_gravity_off"]
        rows.append(row)
    params = dict(p, timestep=dt, drop_height=h0, particle_mass=m, C=dt / math.sqrt(m / p["stiffness"]),
                  units={"eta": "N s/m", "heights": "m", "timestep": "s"})
    return {"figure": "Watson et al. Fig. 4", "parameters": params, "rows": rows}


def timestep_study(Cs=(0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0), drop_height=None,
                   platform="Reference"):
    """Fig. 5: energy error (1 - h_r/h_0) x 100 (Eq. 15) of an undamped drop for each C of Eq. 14.

    Parameters
    ----------
    Cs : sequence of float, optional
        The factors C (time step = C sqrt(m/k)).
    drop_height : float, optional
        Initial gap (m; default Table 1's for this study).
    platform : {"Reference", "CPU"}, optional
        The OpenMM platform.

    Returns
    -------
    dict
        ``parameters`` and ``rows`` (C, timestep s, rebound_height m, error_percent).
    """
    p = dict(TABLE1)
    h0 = p["timestep_study_drop_height"] if drop_height is None else float(drop_height)
    m = contact.sphere_mass(p["particle_radius"], p["particle_density"])
    rows = []
    for C in Cs:
        dt = contact.timestep(m, p["stiffness"], C)
        r = drop_once(1.0, dt, h0, p["particle_radius"], p["particle_density"], p["stiffness"],
                      p["gravity"], platform=platform)
        rows.append({"C": float(C), "timestep": dt, "rebound_height": r["rebound_height"],
                     "error_percent": (1.0 - r["rebound_height"] / h0) * 100.0,
                     "contact_steps": r["contact_steps"]})
    params = dict(p, drop_height=h0, restitution=1.0, particle_mass=m,
                  units={"timestep": "s", "heights": "m"})
    return {"figure": "Watson et al. Fig. 5", "parameters": params, "rows": rows}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_drop_test(result, path):
    """Fig. 4 as a PNG: theory (Eq. 12) and the three measurements against eta.

    Parameters
    ----------
    result : dict
        The result of :func:`drop_test`.
    path : str or Path
        The PNG to write.

    Returns
    -------
    Path
        ``path``.
    """
    plt = _plt()
    p = result["parameters"]
    rows = result["rows"]
    eta = np.array([r["eta"] for r in rows])
    grid = np.linspace(0.0, max(eta.max(), 1e-12) * 1.05, 200)
    fig, ax = plt.subplots(figsize=(6, 4.2))
    ax.plot(grid, contact.restitution(grid, p["particle_mass"], p["stiffness"]), "k-", label="theory (Eq. 12)")
    ax.plot(eta, [r["e_velocity"] for r in rows], "o", mfc="none", label="Eq. 10, velocities, gravity on")
    ax.plot(eta, [r["e_height"] for r in rows], "x", label="Eq. 11, rebound height, gravity on")
    ax.plot(eta, [r["e_height_gravity_off"] for r in rows], "+", ms=10,
            label="Eq. 11, gravity off in contact (paper)")
    ax.set_xlabel("damping coefficient $\\eta$ (N s/m)")
    ax.set_ylabel("coefficient of restitution e")
    ax.set_title(f"Drop test: r = {p['particle_radius'] * 1e3:g} mm, $\\rho$ = {p['particle_density']:g}, "
                 f"k = {p['stiffness']:g} N/m, $\\Delta t$ = {p['timestep']:.3g} s", fontsize=9)
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_timestep_study(result, path):
    """Fig. 5 as a PNG: energy error % against C.

    Parameters
    ----------
    result : dict
        The result of :func:`timestep_study`.
    path : str or Path
        The PNG to write.

    Returns
    -------
    Path
        ``path``.
    """
    plt = _plt()
    rows = result["rows"]
    fig, ax = plt.subplots(figsize=(6, 4.2))
    ax.plot([r["C"] for r in rows], [r["error_percent"] for r in rows], "o-")
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel("C (time step = C $\\sqrt{m/k}$, Eq. 14)")
    ax.set_ylabel("energy error (1 - $h_r/h_0$) x 100 (%)")
    ax.set_title(f"Undamped drop from {result['parameters']['drop_height']:g} m (Eq. 15)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def write_results(result, out, stem):
    """Write ``<stem>.json`` and ``<stem>.csv`` (one row per run) into a folder.

    Parameters
    ----------
    result : dict
        The result of :func:`drop_test` or :func:`timestep_study`.
    out : str or Path
        The folder.
    stem : str
        The files' name without extension.

    Returns
    -------
    (Path, Path)
        The JSON and CSV files.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / f"{stem}.json", "w") as f:
        json.dump(result, f, indent=2)
        f.write("\n")
    rows = result["rows"]
    with open(out / f"{stem}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return out / f"{stem}.json", out / f"{stem}.csv"
