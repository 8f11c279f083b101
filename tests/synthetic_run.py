"""Synthetic run directories for the analysis tests (the layout the simulation writes).

Meshes: the Mi-Pro bowl (cylinder, R = 36 mm, H = 65 mm) and a simple impeller: a 5 mm hub
18 mm tall plus three 3 mm thick rectangular blades from the hub to the 33 mm tip, 0.5 to
18 mm above the floor, at 0, 120 and 240 degrees.  The bodies do not overlap, so the
impeller volume is the sum of the bodies' volumes.
"""
import json
import math
import os

import h5py
import numpy as np
import trimesh

from openmmdem.motion import ROTATION_CONVENTION, angular_velocity_vector, rotate_about_axis

R_BOWL, H_BOWL = 0.036, 0.065
HUB, TIP, BLADE_TOP, BLADE_BOTTOM, BLADE_THICK = 0.005, 0.033, 0.018, 0.0005, 0.003
# The impeller turns like the Mi-Pro one (right-handed about -y: +x towards +z), unless told otherwise.
PAPER_AXIS = np.array([0.0, -1.0, 0.0])


def _y_cylinder(radius, height, sections):
    c = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    c.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0]))
    c.apply_translation([0, height / 2, 0])
    return c


def impeller_bodies():
    """The impeller's four watertight bodies (trimesh), at angle 0."""
    bodies = [_y_cylinder(HUB, BLADE_TOP, 32)]
    for k in range(3):
        b = trimesh.creation.box(extents=[TIP - HUB, BLADE_TOP - BLADE_BOTTOM, BLADE_THICK])
        b.apply_translation([(TIP + HUB) / 2, (BLADE_TOP + BLADE_BOTTOM) / 2, 0.0])
        b.vertices = rotate_about_axis(b.vertices, 2 * math.pi * k / 3, PAPER_AXIS)
        bodies.append(b)
    return bodies


def impeller_mesh():
    m = trimesh.util.concatenate(impeller_bodies())
    return np.asarray(m.vertices), np.asarray(m.faces)


def impeller_volume():
    return sum(b.volume for b in impeller_bodies())


def bowl_mesh():
    c = _y_cylinder(R_BOWL, H_BOWL, 64)
    return np.asarray(c.vertices), np.asarray(c.faces)


def omega_of(rpm):
    return 2 * math.pi * rpm / 60.0


def _uniform_in_cylinder(rng, n, r_max, y_max):
    r = r_max * np.sqrt(rng.random(n))
    a = rng.uniform(-math.pi, math.pi, n)
    return np.stack([r * np.cos(a), rng.uniform(0.0, y_max, n), r * np.sin(a)], -1)


def write_run(run_dir, field="solid_body", n_particles=400, n_frames=20, dt=1e-3, t0=0.0,
              rpm=250.0, angle0=0.3, radius=1e-3, density=1750.0, fill_height=0.054, seed=0,
              dcd=False, with_velocities=True, rpm_parameter=None, axis=PAPER_AXIS):
    """Write ``run_dir`` and return a dict of what the analysis should find.

    field "solid_body": particles turn with the impeller (omega x r, blade-relative 0);
    field "random": every save point independent uniform centres in the bowl below
    ``fill_height`` outside the impeller (known number density), velocities omega x r.
    """
    os.makedirs(run_dir, exist_ok=True)
    rng = np.random.default_rng(seed)
    omega = omega_of(rpm)
    time = t0 + dt * np.arange(n_frames)
    imp_angle = angle0 + omega * (time - t0)
    w = angular_velocity_vector(rpm, axis)
    iv, it = impeller_mesh()
    bodies = impeller_bodies()
    pos = np.empty((n_frames, n_particles, 3))
    if field == "solid_body":
        p0 = _uniform_in_cylinder(rng, n_particles, R_BOWL - radius, fill_height)
        for f in range(n_frames):
            pos[f] = rotate_about_axis(p0, imp_angle[f] - angle0, axis)
    elif field == "random":
        for f in range(n_frames):
            got = np.empty((0, 3))
            while len(got) < n_particles:
                p = _uniform_in_cylinder(rng, 2 * n_particles, R_BOWL, fill_height)
                ref = rotate_about_axis(p, -imp_angle[f], axis)  # into the impeller's own frame
                inside = np.zeros(len(p), bool)
                for b in bodies:
                    inside |= b.contains(ref)
                got = np.concatenate([got, p[~inside]])
            pos[f] = got[:n_particles]
    else:
        raise ValueError(field)
    vel = np.cross(w, pos)
    radii = np.full(n_particles, radius)
    masses = density * 4.0 / 3.0 * math.pi * radii ** 3
    params = {"rpm": rpm if rpm_parameter is None else rpm_parameter, "timestep": 5.41e-6,
              "save_every": int(round(dt / 5.41e-6))}
    with h5py.File(os.path.join(run_dir, "frames.h5"), "w") as f:
        f.attrs["parameters"] = json.dumps(params)
        f.attrs["rotation_convention"] = ROTATION_CONVENTION

        def put(name, data, units, resizable=True):
            data = np.asarray(data)
            kw = dict(maxshape=(None,) + data.shape[1:], chunks=True) if resizable else {}
            d = f.create_dataset(name, data=data, **kw)
            d.attrs["units"] = units

        put("time", time, "s")
        put("positions", pos, "m")
        if with_velocities:
            put("velocities", vel, "m/s")
        put("angular_velocities", np.zeros_like(pos), "rad/s")
        put("forces", np.zeros_like(pos), "N")
        put("mesh_angles", np.stack([np.zeros(n_frames), imp_angle], -1), "rad")
        put("radii", radii, "m", False)
        put("masses", masses, "kg", False)
        put("materials", np.zeros(n_particles, int), "1", False)
        bv, bt = bowl_mesh()
        for i, (name, v, t, rot) in enumerate([("bowl", bv, bt, False), ("impeller", iv, it, True)]):
            g = f.create_group(f"meshes/{i}")
            g.create_dataset("vertices", data=v).attrs["units"] = "m"
            g.create_dataset("triangles", data=t).attrs["units"] = "1"
            g.attrs.update(name=name, axis=np.asarray(axis, float), origin=np.zeros(3), rotating=rot)
    if dcd:
        import mdtraj as md
        top = md.Topology()
        res = top.add_residue("GRN", top.add_chain())
        for _ in range(n_particles):
            top.add_atom("G", md.element.carbon, res)
        # PDB columns cannot hold ~1e7 nm: the topology carries dummy coordinates.
        md.Trajectory(np.zeros((1, n_particles, 3)), top).save_pdb(os.path.join(run_dir, "topology.pdb"))
        md.Trajectory(pos * 1e9, top).save_dcd(os.path.join(run_dir, "trajectory.dcd"))
    v_free = math.pi * R_BOWL ** 2 * fill_height - impeller_volume()
    return {"omega": omega, "time": time, "impeller_angle": imp_angle, "positions": pos,
            "velocities": vel, "radii": radii,
            "packing_density": n_particles * 4.0 / 3.0 * math.pi * radius ** 3 / v_free}
