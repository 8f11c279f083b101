"""The paper's drop test and a small bowl scene built with nothing but OpenMM's API and the plugin's
classes: what ``openmmdem.Scene`` generates for these scenes, spelled out, so every term can be seen
and changed.

    python examples/openmm_api.py            # both scenes, prints the results
    python examples/openmm_api.py --quick    # fewer steps (the test suite runs this)

Units: OpenMM's nm, ps, Da, kJ/mol.  The conversions from SI are written out below.
"""
import argparse
import math
import sys

import numpy as np
import openmm
from openmm import app, unit

import openmmdem  # noqa: F401  (loads the plugin's kernels)
from openmmdem import DemForce, DemIntegrator
from openmmdem.geometry import mipro_bowl

# SI -> OpenMM
NM = 1e9                       # nm per m
PS = 1e12                      # ps per s
DA = 1.0 / 1.66053906660e-27   # Da per kg
N_PER_M = DA / PS**2           # (kJ/mol/nm^2) per (N/m): 1 N/m = 602.2 kJ/mol/nm^2
M_PER_S2 = NM / PS**2          # (nm/ps^2) per (m/s^2)


def spring_force(radii_nm, k):
    """The elastic normal spring between particles: E = 1/2 k delta^2 for delta = r1 + r2 - r > 0."""
    f = openmm.CustomNonbondedForce("0.5*dem_k*delta^2*step(delta); delta = radius1 + radius2 - r")
    f.addGlobalParameter("dem_k", k)
    f.addPerParticleParameter("radius")
    for r in radii_nm:
        f.addParticle([r])
    f.setNonbondedMethod(openmm.CustomNonbondedForce.CutoffNonPeriodic)
    f.setCutoffDistance(2 * max(radii_nm))   # no spring acts beyond contact
    return f


def drop_test(steps=None, restitution=0.5):
    """Table 1 of the paper: r = 1 mm, rho = 641 kg/m^3, k = 1e4 N/m, dt = 3.42e-6 s, dropped from
    0.03 m onto a flat floor (two triangles).  Returns the rebound velocity ratio."""
    r, rho, k, dt, h = 1e-3, 641.0, 1e4, 3.42e-6, 0.03
    mass = 4.0 / 3.0 * math.pi * r**3 * rho
    system = openmm.System()
    system.addParticle(mass * DA)
    dem = DemForce(k * N_PER_M)
    dem.setIncludeNormalSpring(False)   # the CustomNonbondedForce below carries k*delta
    bead = dem.addMaterial(restitution, 0.0, 0.0)   # restitution, sliding friction, rolling friction
    dem.addParticle(r * NM, bead)
    floor = np.array([[-0.01, 0, -0.01], [0.01, 0, -0.01], [0.01, 0, 0.01], [-0.01, 0, 0.01]]) * NM
    dem.addMeshFlat(floor.ravel().tolist(), [0, 2, 1, 0, 3, 2], bead, 0.0)   # 0: the force's k
    system.addForce(dem)
    system.addForce(spring_force([r * NM], k * N_PER_M))   # no pairs here, but it is the same recipe
    integrator = DemIntegrator(dt * PS, 0.0, -9.81 * M_PER_S2, 0.0)
    context = openmm.Context(system, integrator, openmm.Platform.getPlatformByName("Reference"))
    context.setPositions([openmm.Vec3(1e-4, h, 2e-4) * NM])
    fall = int(math.sqrt(2 * (h - 1.5 * r) / 9.81) / dt)
    integrator.step(fall)
    def y():   # m
        return context.getState(getPositions=True).getPositions(asNumpy=True).value_in_unit(unit.nanometer)[0, 1] / NM

    def vy():  # m/s
        v = context.getState(getVelocities=True).getVelocities(asNumpy=True)
        return v.value_in_unit(unit.nanometer / unit.picosecond)[0, 1] * PS / NM

    while y() > r:
        v_in = vy()
        integrator.step(1)
    while y() < r:
        integrator.step(1)
    return -vy() / v_in


def bowl_scene(steps=2000, dcd=None):
    """60 beads dropped into the Mi-Pro bowl (static, no impeller), frictional, Table 2 values."""
    r, rho, k, dt = 1e-3, 1750.0, 1e4, 5.41e-6
    mass = 4.0 / 3.0 * math.pi * r**3 * rho
    rng = np.random.default_rng(0)
    grid = np.stack(np.meshgrid(np.arange(-2, 3), np.arange(3), np.arange(-2, 2), indexing="ij"), -1).reshape(-1, 3)
    positions = grid * 2.5e-3 + [5e-4, 0.01, 0] + rng.uniform(-1e-4, 1e-4, grid.shape)   # m
    system = openmm.System()
    dem = DemForce(k * N_PER_M)
    dem.setIncludeNormalSpring(False)   # the CustomNonbondedForce below carries k*delta
    bead = dem.addMaterial(0.9, 0.3, 0.0)
    wall = dem.addMaterial(0.9, 0.3, 0.0)
    for _ in positions:
        system.addParticle(mass * DA)
        dem.addParticle(r * NM, bead)
    bowl = mipro_bowl()
    dem.addMeshFlat((np.asarray(bowl.vertices) * NM).ravel().tolist(), np.asarray(bowl.faces, float).ravel().tolist(), wall, 0.0)
    system.addForce(dem)
    system.addForce(spring_force([r * NM] * len(positions), k * N_PER_M))
    integrator = DemIntegrator(dt * PS, 0.0, -9.81 * M_PER_S2, 0.0)
    context = openmm.Context(system, integrator, openmm.Platform.getPlatformByName("Reference"))
    context.setPositions(positions * NM)
    if dcd is not None:
        topology = app.Topology()
        chain = topology.addChain()
        for _ in positions:
            topology.addAtom("G", app.Element.getBySymbol("C"), topology.addResidue("GRN", chain))
        with open(dcd, "wb") as handle:
            out = app.DCDFile(handle, topology, dt * PS * unit.picosecond)
            for _ in range(steps // 500):
                integrator.step(500)
                out.writeModel(context.getState(getPositions=True).getPositions())
        integrator.step(steps % 500)
    else:
        integrator.step(steps)
    return context.getState(getPositions=True).getPositions(asNumpy=True).value_in_unit(unit.nanometer) / NM


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer steps")
    args = parser.parse_args(argv)
    for e in (0.1, 0.5, 0.9):
        print(f"drop test (Table 1), e = {e}: measured {drop_test(restitution=e):.4f}")
    x = bowl_scene(steps=500 if args.quick else 20000)
    print(f"bowl scene: {len(x)} beads, lowest centre at y = {x[:, 1].min() * 1e3:.3f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
