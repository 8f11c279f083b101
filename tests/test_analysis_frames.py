"""Blade-relative frame (section 3.7): turning save points back, omega from the mesh angles."""
import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
import synthetic_run as syn  # noqa: E402

from openmmdem.analysis import (AnalysisError, impeller_motion, load_run, tangential_component,  # noqa: E402
                                to_blade_frame)


@pytest.fixture(scope="module")
def solid(tmp_path_factory):
    d = tmp_path_factory.mktemp("solid")
    truth = syn.write_run(d, "solid_body", n_particles=300, n_frames=25, angle0=2.9)
    return load_run(d), truth


def test_omega_from_recorded_angles(solid):
    run, truth = solid
    m = impeller_motion(run)
    assert m.source == "mesh_angles"
    np.testing.assert_allclose(m.omega, truth["omega"], rtol=1e-9)


def test_wrapped_angles_are_unwrapped(solid):
    run, truth = solid
    saved = run.mesh_angles.copy()
    try:
        run.mesh_angles = np.mod(saved, 2 * math.pi)  # a writer may store angles modulo 2 pi
        np.testing.assert_allclose(impeller_motion(run).omega, truth["omega"], rtol=1e-9)
    finally:
        run.mesh_angles = saved


def test_rpm_parameter_fallback(solid):
    run, truth = solid
    saved = run.meshes
    try:
        run.meshes = []
        m = impeller_motion(run)
        assert m.source == "rpm parameter"
        np.testing.assert_allclose(m.omega, truth["omega"])
        run.parameters = dict(run.parameters, rpm=None)
        with pytest.raises(AnalysisError):
            impeller_motion(run)
    finally:
        run.meshes = saved
        run.parameters["rpm"] = 250.0


def test_particles_fixed_to_impeller_map_onto_one_point(solid):
    run, truth = solid
    m = impeller_motion(run)
    frames = run.window(0.004, None)
    ref = m.angle[frames.start]
    blades = [to_blade_frame(c, m, ref) for c in run.iter_frames(frames, chunk_size=7)]
    pos = np.concatenate([b.positions for b in blades])
    rel = np.concatenate([b.relative_velocities for b in blades])
    np.testing.assert_allclose(pos, np.broadcast_to(truth["positions"][frames.start], pos.shape), atol=1e-12)
    assert np.abs(rel).max() < 1e-12  # solid-body rotation at omega: at rest on the blade


def test_lab_fixed_particle_moves_backwards_in_blade_frame(solid):
    run, truth = solid
    m = impeller_motion(run)
    fr = run.read_frames(0, 10)
    fr.positions[:] = fr.positions[0]
    fr.velocities[:] = 0.0
    b = to_blade_frame(fr, m, m.angle[0])
    a = np.arctan2(b.positions[:, 0, 2], b.positions[:, 0, 0])
    turned = np.angle(np.exp(1j * (a - a[0])))
    np.testing.assert_allclose(turned, -(m.angle[:10] - m.angle[0]), atol=1e-12)
    r = np.hypot(b.positions[:, 0, 0], b.positions[:, 0, 2])
    np.testing.assert_allclose(tangential_component(b.positions, b.relative_velocities)[:, 0],
                               -truth["omega"] * r, rtol=1e-12)
