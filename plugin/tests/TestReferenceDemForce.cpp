// DemForce on the Reference platform: normal spring, dashpot and the Coulomb limit of one pair.
#include "DemTestSupport.h"
#include "openmmdem/DemForce.h"
#include "openmmdem/DemIntegrator.h"
#include "openmmdem/internal/ContactLaws.h"
#include "OpenMM.h"
#include <vector>

using namespace OpenMM;
using namespace OpenMMDem;

static void testNormalSpringAndDashpot() {
    const double k = 1000.0, r = 1.0, overlap = 0.01, mass = 2.0, e = 0.5;
    System system;
    system.addParticle(mass);
    system.addParticle(mass);
    DemForce* force = new DemForce(k);
    force->setIncludeNormalSpring(true);
    int m = force->addMaterial(e, 0.0, 0.0);
    force->addParticle(r, m);
    force->addParticle(r, m);
    system.addForce(force);
    DemIntegrator integrator(1e-4);
    Context context(system, integrator, Platform::getPlatformByName("Reference"));
    context.setPositions({Vec3(0, 0, 0), Vec3(2 * r - overlap, 0, 0)});
    const double vn = -0.3;  // approaching
    context.setVelocities({Vec3(0, 0, 0), Vec3(vn, 0, 0)});
    State state = context.getState(State::Forces | State::Energy);
    double eta = 2.0 * ContactLaws::dampingRatio(e) * std::sqrt(0.5 * mass * k);
    // on particle 0 (n points from 1 to 0 = -x): F = (k delta - eta v_n) n with v_n = (v0 - v1).n = vn
    double fn = k * overlap - eta * vn;
    DEM_ASSERT_NEAR(-fn, state.getForces()[0][0], 1e-12);
    DEM_ASSERT_NEAR(fn, state.getForces()[1][0], 1e-12);
    DEM_ASSERT_NEAR(0.5 * k * overlap * overlap, state.getPotentialEnergy(), 1e-12);
    DemContactStatistics stats = force->getContactStatistics(context);
    DEM_ASSERT(stats.pairContacts == 1);
    DEM_ASSERT_NEAR(overlap, stats.maxOverlap, 1e-12);
}

static void testBareForceHasTheSpring() {
    // Built with nothing but the constructor, a DemForce computes the elastic spring itself.
    const double k = 1000.0, r = 1.0, overlap = 0.02;
    System system;
    system.addParticle(1.0);
    system.addParticle(1.0);
    DemForce* force = new DemForce(k);
    DEM_ASSERT(force->getIncludeNormalSpring());
    int m = force->addMaterial(0.5, 0.0, 0.0);
    force->addParticle(r, m);
    force->addParticle(r, m);
    system.addForce(force);
    DemIntegrator integrator(1e-4);
    Context context(system, integrator, Platform::getPlatformByName("Reference"));
    context.setPositions({Vec3(0, 0, 0), Vec3(2 * r - overlap, 0, 0)});
    State state = context.getState(State::Forces);
    DEM_ASSERT_NEAR(-k * overlap, state.getForces()[0][0], 1e-12);
    DEM_ASSERT_NEAR(k * overlap, state.getForces()[1][0], 1e-12);
}

static void testCoulombLimitAndTorque() {
    // Sliding pair: after one step the tangential force is capped at mu * F_n, and the torques on the
    // two equal spheres are equal (same sense) with arm r - delta/2.
    const double k = 1000.0, r = 1.0, overlap = 0.01, mass = 2.0, mu = 0.4;
    System system;
    system.addParticle(mass);
    system.addParticle(mass);
    DemForce* force = new DemForce(k);
    force->setIncludeNormalSpring(true);
    int m = force->addMaterial(1.0, mu, 0.0);
    force->addParticle(r, m);
    force->addParticle(r, m);
    system.addForce(force);
    DemIntegrator integrator(1e-3);
    Context context(system, integrator, Platform::getPlatformByName("Reference"));
    context.setPositions({Vec3(0, 0, 0), Vec3(2 * r - overlap, 0, 0)});
    context.setVelocities({Vec3(0, 0, 0), Vec3(0, 50.0, 0)});  // k_t v dt > mu k delta: sliding at once
    integrator.step(1);
    State state = context.getState(State::Positions | State::Forces);
    Vec3 d = state.getPositions()[0] - state.getPositions()[1];
    double dist = std::sqrt(d.dot(d));
    Vec3 n = d / dist;
    Vec3 f0 = state.getForces()[0];
    double fnMag = f0.dot(n);
    Vec3 ft = f0 - n * fnMag;
    DEM_ASSERT_NEAR(mu * fnMag, std::sqrt(ft.dot(ft)), 1e-9);
    DEM_ASSERT(ft[1] > 0);  // friction drags sphere 0 along the motion of sphere 1
    std::vector<Vec3> torques = force->getTorques(context);
    double arm = dist / 2;
    Vec3 expected = (n * (-arm)).cross(ft);
    for (int c = 0; c < 3; c++) {
        DEM_ASSERT_NEAR(expected[c], torques[0][c], 1e-9);
        DEM_ASSERT_NEAR(expected[c], torques[1][c], 1e-9);
    }
}

static void testBadInput() {
    DemForce force(1.0);
    bool threw = false;
    try { force.addMaterial(0.0, 0.1, 0.0); } catch (const OpenMMException&) { threw = true; }
    DEM_ASSERT(threw);
    threw = false;
    try { force.addParticle(-1.0, 0); } catch (const OpenMMException&) { threw = true; }
    DEM_ASSERT(threw);
    threw = false;
    int m = force.addMaterial(0.5, 0.1, 0.0);
    try { force.addMesh({Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(2, 0, 0)}, {0, 1, 2}, m); } catch (const OpenMMException&) { threw = true; }
    DEM_ASSERT(threw);  // a degenerate triangle
}

int main() {
    return runTests("TestReferenceDemForce", [] {
        testNormalSpringAndDashpot();
        testBareForceHasTheSpring();
        testCoulombLimitAndTorque();
        testBadInput();
    });
}
