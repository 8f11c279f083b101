// DemIntegrator on the Reference platform: free fall, spins, and exact checkpoint continuation.
#include "DemTestSupport.h"
#include "openmmdem/DemForce.h"
#include "openmmdem/DemIntegrator.h"
#include "OpenMM.h"
#include <sstream>
#include <vector>

using namespace OpenMM;
using namespace OpenMMDem;

static void testFreeFallIsExact() {
    System system;
    system.addParticle(1.0);
    const double g = -9.81e-3, dt = 0.01;
    DemIntegrator integrator(dt, Vec3(0, g, 0));
    Context context(system, integrator, Platform::getPlatformByName("Reference"));
    context.setPositions({Vec3(0, 0, 0)});
    context.setVelocities({Vec3(1, 0, 0)});
    integrator.step(100);
    State state = context.getState(State::Positions | State::Velocities);
    double t = 100 * dt;
    DEM_ASSERT_NEAR(t, state.getTime(), 1e-12);
    DEM_ASSERT_NEAR(t, state.getPositions()[0][0], 1e-12);
    DEM_ASSERT_NEAR(0.5 * g * t * t, state.getPositions()[0][1], 1e-12);
    DEM_ASSERT_NEAR(g * t, state.getVelocities()[0][1], 1e-12);
}

static System* pairSystem() {
    System* system = new System();
    DemForce* force = new DemForce(1000.0);
    force->setIncludeNormalSpring(true);
    int m = force->addMaterial(0.6, 0.5, 0.2);
    for (int i = 0; i < 3; i++) {
        system->addParticle(1.0 + i);
        force->addParticle(1.0, m);
    }
    system->addForce(force);
    return system;
}

static void testCheckpointContinuesExactly() {
    System* system = pairSystem();
    std::vector<Vec3> x = {Vec3(0, 0, 0), Vec3(1.99, 0.01, 0), Vec3(1.0, 1.7, 0.02)};
    std::vector<Vec3> v = {Vec3(0.1, 0, 0), Vec3(-0.1, 0.2, 0), Vec3(0, -0.1, 0.05)};
    std::vector<Vec3> w = {Vec3(0, 0, 1), Vec3(0.5, 0, 0), Vec3(0, 0.3, 0)};
    DemIntegrator a(1e-3), b(1e-3);
    Context ca(*system, a, Platform::getPlatformByName("Reference"));
    Context cb(*system, b, Platform::getPlatformByName("Reference"));
    ca.setPositions(x);
    ca.setVelocities(v);
    a.setAngularVelocities(w);
    a.step(300);
    std::stringstream checkpoint;
    ca.createCheckpoint(checkpoint);
    a.step(300);
    cb.loadCheckpoint(checkpoint);
    b.step(300);
    State sa = ca.getState(State::Positions | State::Velocities), sb = cb.getState(State::Positions | State::Velocities);
    std::vector<Vec3> wa = a.getAngularVelocities(), wb = b.getAngularVelocities();
    for (int i = 0; i < 3; i++)
        for (int c = 0; c < 3; c++) {
            DEM_ASSERT(sa.getPositions()[i][c] == sb.getPositions()[i][c]);
            DEM_ASSERT(sa.getVelocities()[i][c] == sb.getVelocities()[i][c]);
            DEM_ASSERT(wa[i][c] == wb[i][c]);
        }
    // spins changed: the pair touched and friction acted
    DEM_ASSERT(std::fabs(wa[0][2] - 1.0) > 1e-6);
    delete system;
}

static void testRotatingMeshAngle() {
    System system;
    system.addParticle(1.0);
    DemForce* force = new DemForce(1000.0);
    int m = force->addMaterial(0.5, 0.0, 0.0);
    force->addParticle(0.1, m);
    int mesh = force->addMesh({Vec3(-1, 0, -1), Vec3(1, 0, -1), Vec3(0, 0, 1)}, {0, 2, 1}, m);
    force->setMeshRotation(mesh, Vec3(0, 0, 0), Vec3(0, 1, 0), 60.0);
    system.addForce(force);
    const double dt = 1e7;  // ps
    DemIntegrator integrator(dt);
    Context context(system, integrator, Platform::getPlatformByName("Reference"));
    context.setPositions({Vec3(0, 5, 0)});
    integrator.step(1000);
    double omega = 2 * M_PI * 60.0 / 60.0 * 1e-12;  // rad/ps
    DEM_ASSERT_NEAR(1000 * omega * dt, integrator.getMeshAngle(mesh), 1e-13);
    context.setParameter(DemForce::getMeshRpmParameterName(mesh), -120.0);
    integrator.step(500);
    DEM_ASSERT_NEAR(1000 * omega * dt - 500 * 2 * omega * dt, integrator.getMeshAngle(mesh), 1e-13);
}

int main() {
    return runTests("TestReferenceDemIntegrator", [] {
        testFreeFallIsExact();
        testCheckpointContinuesExactly();
        testRotatingMeshAngle();
    });
}
