"""Time per step of a stirred Mi-Pro bed on a GPU platform, and what the step asks of the device.

    python examples/gpu_step_time.py --platform OpenCL --particles 1000 --steps 1000

The bed: the quick preset's parameters with --particles particles, settled for 0.3 s on the CPU platform
and stirred at 250 RPM for 0.05 s there (cached in --state, an .npz file, so that several builds or
platforms time the same state); then --steps steps at 250 RPM on --platform after 20 untimed ones.
Prints ms per step, the list builds among the timed steps and, where the build counts them, the kernel
launches, buffer clears, uploads and downloads per step.
"""
import argparse
import dataclasses
import os
import time

import numpy as np

from openmmdem.study.presets import preset
from openmmdem.study.procedure import build_scene


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--platform", default="OpenCL", help="GPU platform (OpenCL, CUDA)")
    ap.add_argument("--precision", default="mixed", help="mixed or double")
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--state", default=None, help="the stirred bed's .npz (default: in the system's temporary folder)")
    args = ap.parse_args(argv)
    params = dataclasses.replace(preset("quick"), n_particles=args.particles)
    path = args.state or os.path.join(os.environ.get("TMPDIR", "/tmp"), f"openmmdem-stirred-{args.particles}.npz")
    if not os.path.exists(path):
        sim = build_scene(params).simulation(timestep=params.timestep, platform="CPU", damping=params.damping)
        sim.run(0.3)
        sim.set_rpm(1, 250.0)
        sim.run(0.05)
        np.savez(path, x=sim.positions, v=sim.velocities, w=sim.angular_velocities, angle=sim.mesh_angle(1))
    bed = np.load(path)
    sim = build_scene(params).simulation(timestep=params.timestep, platform=args.platform, damping=params.damping,
                                         properties={"Precision": args.precision})
    sim.positions, sim.velocities, sim.angular_velocities = bed["x"], bed["v"], bed["w"]
    sim.set_rpm(1, 250.0)
    sim.integrator.setMeshAngle(1, float(bed["angle"]))
    sim.step(20)
    builds = sim.contact_statistics["neighbor_list_builds"]
    counted = getattr(sim, "device_counters", None)
    start = time.perf_counter()
    sim.step(args.steps)
    wall = time.perf_counter() - start
    line = (f"{args.platform} {args.precision}: N = {len(bed['x'])}, {args.steps} steps, {1e3 * wall / args.steps:.3f} ms/step, "
            f"{sim.contact_statistics['neighbor_list_builds'] - builds} list builds")
    if counted is not None:
        after = sim.device_counters
        line += "; per step: " + ", ".join(f"{(after[k] - counted[k]) / args.steps:.3f} {k}" for k in after if k != "steps")
    print(line)


if __name__ == "__main__":
    main()
