// The CPU platform's DemForce and DemIntegrator kernels against the Reference ones (the oracle): a
// frictional, rolling pile on a floor with a turning blade through it; forces and torques of one frozen
// configuration, then a short trajectory, for 1 and 2 threads.
#include "DemTestSupport.h"
#include "openmmdem/DemForce.h"
#include "openmmdem/DemIntegrator.h"
#include "OpenMM.h"
#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <string>
#include <vector>

using namespace OpenMM;
using namespace OpenMMDem;

extern "C" void registerDemCpuKernelFactories();

namespace {

struct Pile {
    std::vector<Vec3> x, v, w;
};

const double R = 1.0, K = 1000.0, Dt = 2e-3;
const double Rpm = 60.0 / (2.0 * M_PI) * 1e12 * 0.3;  // 0.3 rad per time unit

Pile makePile() {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    Pile p;
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 4; j++)
            for (int k = 0; k < 6; k++) {
                Vec3 c(-4.75 + 1.9 * i + 0.05 * u(rng), 0.95 + 1.9 * j + 0.05 * u(rng), -4.75 + 1.9 * k + 0.05 * u(rng));
                if (std::fabs(c[2]) < 0.8 && c[0] > 0.0 && c[0] < 4.5 && c[1] < 3.5)
                    continue;  // not inside the blade
                p.x.push_back(c);
                p.v.push_back(Vec3(u(rng), u(rng), u(rng)) * 0.3);
                p.w.push_back(Vec3(u(rng), u(rng), u(rng)) * 0.3);
            }
    return p;
}

struct Run {
    System system;
    DemForce* force;
    DemIntegrator integrator;
    Context* context;
    Run(const Pile& pile, const std::string& platform, int threads) : integrator(Dt, Vec3(0, -0.5, 0)) {
        force = new DemForce(K);
        int m = force->addMaterial(0.7, 0.4, 0.05);
        for (size_t i = 0; i < pile.x.size(); i++) {
            system.addParticle(1.0 + 0.1 * (i % 3));
            force->addParticle(R * (1.0 - 0.05 * (i % 2)), m);
        }
        force->addMesh({Vec3(-20, 0, -20), Vec3(20, 0, -20), Vec3(20, 0, 20), Vec3(-20, 0, 20)}, {0, 2, 1, 0, 3, 2}, m);
        int blade = force->addMesh({Vec3(0.5, 0, 0), Vec3(4.5, 0, 0), Vec3(4.5, 3.5, 0), Vec3(0.5, 3.5, 0)}, {0, 1, 2, 0, 2, 3}, m);
        force->setMeshRotation(blade, Vec3(), Vec3(0, 1, 0), Rpm);
        system.addForce(force);
        std::map<std::string, std::string> props;
        if (platform == "CPU")
            props["Threads"] = std::to_string(threads);
        context = new Context(system, integrator, Platform::getPlatformByName(platform), props);
        context->setPositions(pile.x);
        context->setVelocities(pile.v);
        integrator.setAngularVelocities(pile.w);
        integrator.setMeshAngle(blade, 0.1);
    }
    ~Run() { delete context; }
    void forces(std::vector<Vec3>& f, std::vector<Vec3>& t) {
        f = context->getState(State::Forces).getForces();
        t = force->getTorques(*context);
    }
};

double maxNorm(const std::vector<Vec3>& a) {
    double m = 0.0;
    for (const Vec3& x : a)
        m = std::max(m, std::sqrt(x.dot(x)));
    return m;
}

/** Largest difference between two vector arrays, relative to the largest vector of the first. */
double relativeDifference(const std::vector<Vec3>& a, const std::vector<Vec3>& b) {
    double d = 0.0;
    for (size_t i = 0; i < a.size(); i++) {
        Vec3 e = a[i] - b[i];
        d = std::max(d, std::sqrt(e.dot(e)));
    }
    return d / std::max(maxNorm(a), 1e-300);
}

void testFrozenConfiguration(const Pile& pile) {
    Run ref(pile, "Reference", 0), cpu1(pile, "CPU", 1), cpu2(pile, "CPU", 2);
    std::vector<Vec3> f0, t0, f1, t1, f2, t2;
    ref.forces(f0, t0);
    cpu1.forces(f1, t1);
    cpu2.forces(f2, t2);
    DemContactStatistics s = ref.force->getContactStatistics(*ref.context);
    DEM_ASSERT(s.pairContacts > 50);
    DEM_ASSERT(s.wallFaceContacts + s.wallEdgeContacts + s.wallVertexContacts > 20);
    DEM_ASSERT(maxNorm(t0) > 0.0);
    DEM_ASSERT(relativeDifference(f0, f1) < 1e-12);  // the same engine, serial on both
    DEM_ASSERT(relativeDifference(t0, t1) < 1e-12);
    DEM_ASSERT(relativeDifference(f0, f2) < 1e-12);  // two threads: only the order of sums differs
    DEM_ASSERT(relativeDifference(t0, t2) < 1e-12);
}

void testTrajectory(const Pile& pile) {
    Run ref(pile, "Reference", 0), cpu2(pile, "CPU", 2);
    ref.integrator.step(300);
    cpu2.integrator.step(300);
    std::vector<Vec3> x0 = ref.context->getState(State::Positions).getPositions();
    std::vector<Vec3> x2 = cpu2.context->getState(State::Positions).getPositions();
    double d = 0.0;
    for (size_t i = 0; i < x0.size(); i++) {
        Vec3 e = x0[i] - x2[i];
        d = std::max(d, std::sqrt(e.dot(e)));
    }
    DEM_ASSERT(d < 1e-8 * R);
    std::vector<Vec3> w0 = ref.integrator.getAngularVelocities(), w2 = cpu2.integrator.getAngularVelocities();
    DEM_ASSERT(relativeDifference(w0, w2) < 1e-6);
    DEM_ASSERT_NEAR(ref.integrator.getMeshAngle(1), cpu2.integrator.getMeshAngle(1), 1e-14);
}

} // namespace

int main() {
    return runTests("TestCpuDemForce", [] {
        Platform::loadPluginLibrary(OPENMM_CPU_PLUGIN);
        registerDemCpuKernelFactories();
        Pile pile = makePile();
        testFrozenConfiguration(pile);
        testTrajectory(pile);
    });
}
