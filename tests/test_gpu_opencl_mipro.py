"""The Mi-Pro scenes on the GPU kernels (OpenCL; PoCL in CI), against the CPU platform.

These are the two long GPU tests: the leak test at 1,000 RPM, and a 1,000-particle Mi-Pro bed whose
near-wall velocity after 0.2 s of stirring is compared with the CPU platform's.  Both take about 37,000
steps; their cost on PoCL (OpenCL emulated on two CPU cores) is in each docstring.  Where no OpenCL
device exists they are skipped, with the reason.
"""
import dataclasses
import math

import numpy as np
import pytest

from openmmdem.analysis.nearwall import NearWallAccumulator, NearWallWindow
from openmmdem.study.presets import preset
from openmmdem.study.procedure import build_scene
from test_gpu_opencl import _WHY, GPU, MIXED
from helpers import leak_test_counts, leak_test_scene

pytestmark = pytest.mark.skipif(_WHY is not None, reason=str(_WHY))


def test_no_leaks_from_the_mipro_bowl_at_1000_rpm_on_the_gpu():
    """tests/test_walls.py's leak test, on the GPU kernels: 200 particles flung by the impeller at
    1,000 RPM for 0.2 s (37,000 steps), none outside the bowl or inside the impeller at the end.
    Cost: about 8 s on PoCL on two cores (15 s with the machine shared)."""
    scene, impeller = leak_test_scene()
    sim = scene.simulation(timestep=5.41e-6, platform=GPU, properties=MIXED)
    sim.run(0.2)
    x = sim.positions
    outside, in_impeller = leak_test_counts(sim, impeller)
    print(f"{GPU}: {len(x)} particles after 0.2 s at 1000 RPM: {outside} outside the bowl, {in_impeller} inside the "
          f"impeller; mean speed {np.linalg.norm(sim.velocities, axis=1).mean():.3f} m/s")
    assert outside == 0 and in_impeller == 0
    # the impeller did fling them (at rest they would be at the bottom, touching nothing faster than 0.1 m/s)
    assert sim.step_count == 36969 and np.linalg.norm(sim.velocities, axis=1).mean() > 0.1
    assert sim.mesh_angle(1) == pytest.approx(1000 / 60 * 2 * math.pi * sim.step_count * sim.timestep, rel=1e-12)


# The camera cell of `openmmdem mipro`'s analysis (NearWallWindow, NearWallAccumulator), placed at 16
# positions around the wall and averaged: in 0.2 s a 1,000-particle bed sends about 180 crossings
# through one cell, whose mean then varies by 5 % between CPU runs that differ by 1e-9 in the initial
# velocities (the flow is chaotic); the 16 cells see about 2,900 crossings and vary by about 1.5 %.
CELLS = 16
SAVE_STEPS = 185        # a save every 1 ms (the paper's), as `openmmdem mipro --preset paper` saves
# Runs of the same settled bed whose initial velocities differ by these relative amounts: the CPU result
# is their mean, so that the 3 % compares the platforms rather than one chaotic trajectory with another.
CPU_MEMBERS = (0.0, 1e-9, -1e-9, 2e-9)
GPU_MEMBERS = (0.0, 1e-9)


PARAMS = dataclasses.replace(preset("quick"), n_particles=1000)


@pytest.fixture(scope="module")
def settled_bed():
    """1,000 particles of the quick preset settled for 0.4 s on the CPU platform (about 4 s): positions,
    velocities, spins."""
    sim = build_scene(PARAMS).simulation(timestep=PARAMS.timestep, platform="CPU", damping=PARAMS.damping)
    sim.run(0.4)
    state = (sim.positions, sim.velocities, sim.angular_velocities)
    assert np.sqrt((state[1] ** 2).sum(axis=1).mean()) < 0.05   # settled (the quick preset's test: 0.02)
    return state


def test_a_stirred_mipro_bed_frozen_has_the_reference_contacts_and_loads(settled_bed):
    """The settled bed stirred for 0.02 s at 250 RPM on the CPU platform (the impeller turned 30 degrees
    into it), then evaluated frozen on Reference and on the GPU kernels: the same wall contacts at faces,
    edges and vertices (each particle's candidate triangles come from the cells the triangles are binned
    in; a missed one would change the counts), forces within 1e-6 of the largest (the GPU State's single
    precision), loads on both meshes within 1e-9.  Cost: about 2 s."""
    sim = build_scene(PARAMS).simulation(timestep=PARAMS.timestep, platform="CPU", damping=PARAMS.damping)
    sim.positions, sim.velocities, sim.angular_velocities = settled_bed
    sim.set_rpm(1, 250.0)
    sim.run(0.02)
    state, angle = (sim.positions, sim.velocities, sim.angular_velocities), sim.mesh_angle(1)
    seen = {}
    for platform, kw in (("Reference", {}), (GPU, {"properties": MIXED})):
        s = build_scene(PARAMS).simulation(timestep=PARAMS.timestep, platform=platform, damping=PARAMS.damping, **kw)
        s.positions, s.velocities, s.angular_velocities = state
        s.set_rpm(1, 250.0)
        s.integrator.setMeshAngle(1, angle)
        forces = s.forces
        stats = s.contact_statistics
        seen[platform] = dict(forces=forces, counts=(stats["pair_contacts"], stats["wall_face_contacts"],
                                                     stats["wall_edge_contacts"], stats["wall_vertex_contacts"]),
                              loads=np.concatenate([s.mesh_force(0), s.mesh_torque(0), s.mesh_force(1), s.mesh_torque(1)]))
    ref, gpu = seen["Reference"], seen[GPU]
    print("pair, face, edge, vertex contacts:", ref["counts"], gpu["counts"])
    assert ref["counts"][0] > 10 and ref["counts"][1] > 20 and ref["counts"][2] + ref["counts"][3] > 0
    assert gpu["counts"] == ref["counts"]
    assert np.abs(gpu["forces"] - ref["forces"]).max() < 1e-6 * np.abs(ref["forces"]).max()
    np.testing.assert_allclose(gpu["loads"], ref["loads"], rtol=0, atol=1e-9 * np.abs(ref["loads"]).max())


def _near_wall_velocity(params, state, platform, perturbation, **kw):
    """The crossing mean of the camera cells (m/s) over 0.2 s at 250 RPM from `state`."""
    x, v, w = state
    sim = build_scene(params).simulation(timestep=params.timestep, platform=platform, damping=params.damping, **kw)
    sim.positions, sim.velocities, sim.angular_velocities = x, v * (1.0 + perturbation), w
    sim.set_rpm(1, 250.0)
    cells = [NearWallAccumulator(len(x), NearWallWindow(centre_angle=2 * math.pi * k / CELLS), sense=1.0)
             for k in range(CELLS)]
    for _ in range(int(round(0.2 / (SAVE_STEPS * params.timestep)))):
        sim.step(SAVE_STEPS)
        xs, vs = sim.positions[None], sim.velocities[None]
        for cell in cells:
            cell.add([sim.time], xs, vs)
    results = [cell.result() for cell in cells]
    assert sum(r.n_crossings for r in results) > 1000
    return float(np.mean([r.crossing_mean for r in results]))


def test_a_stirred_mipro_bed_has_the_cpu_near_wall_velocity_on_the_gpu(settled_bed):
    """1,000 particles of the quick preset, settled for 0.4 s on the CPU platform, then stirred at
    250 RPM for 0.2 s (37,000 steps) on the CPU platform and on the GPU kernels from that same state:
    the near-wall tangential velocity (the mean over crossings of the camera cell, Eq. 16) agrees within
    3 %.  Cost: 4 CPU runs and 2 on PoCL, about 30 s on two quiet cores (65 s with the machine shared),
    and the settled bed (about 5 s, shared with the frozen test)."""
    cpu = [_near_wall_velocity(PARAMS, settled_bed, "CPU", p) for p in CPU_MEMBERS]
    gpu = [_near_wall_velocity(PARAMS, settled_bed, GPU, p, properties=MIXED) for p in GPU_MEMBERS]
    print(f"near-wall velocity after 0.2 s at 250 RPM: CPU {np.round(cpu, 4)} (mean {np.mean(cpu):.4f} m/s), "
          f"{GPU} {np.round(gpu, 4)} (mean {np.mean(gpu):.4f} m/s)")
    assert abs(np.mean(gpu) - np.mean(cpu)) < 0.03 * np.mean(cpu)
