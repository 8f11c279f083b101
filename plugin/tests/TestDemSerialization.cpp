// XmlSerializer round trip of DemForce and DemIntegrator.
#include "DemTestSupport.h"
#include "openmmdem/DemForce.h"
#include "openmmdem/DemIntegrator.h"
#include "openmm/serialization/XmlSerializer.h"
#include <sstream>

using namespace OpenMM;
using namespace OpenMMDem;

static void testForce() {
    DemForce force(123.0);
    force.setTangentialStiffness(45.0);
    force.setTangentialDampingRatio(0.3);
    force.setRollingModel(DemForce::RollingFixedArm);
    force.setIncludeNormalSpring(true);
    force.setNeighborListFactor(1.7);
    force.setWallVelocityAtContactPoint(true);
    force.setForceGroup(3);
    int a = force.addMaterial(0.9, 0.3, 0.0), b = force.addMaterial(0.5, 0.1, 0.2);
    force.setPairParameters(a, b, 0.7, 0.25, 0.05);
    force.addParticle(1.5, a);
    force.addParticle(2.5, b);
    int mesh = force.addMesh({Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 0, 1)}, {0, 2, 1}, b, 77.0);
    force.setMeshRotation(mesh, Vec3(0, 1, 0), Vec3(0, 2, 0), 250.0);
    std::stringstream buffer;
    XmlSerializer::serialize<DemForce>(&force, "Force", buffer);
    DemForce* copy = XmlSerializer::deserialize<DemForce>(buffer);
    DEM_ASSERT(copy->getStiffness() == 123.0 && copy->getTangentialStiffness() == 45.0);
    DEM_ASSERT(copy->getTangentialDampingRatio() == 0.3 && copy->getRollingModel() == DemForce::RollingFixedArm);
    DEM_ASSERT(copy->getIncludeNormalSpring() && copy->getWallVelocityAtContactPoint());
    DEM_ASSERT(copy->getNeighborListFactor() == 1.7 && copy->getForceGroup() == 3);
    double e, mu, muR;
    copy->getPairParameters(a, b, e, mu, muR);
    DEM_ASSERT(e == 0.7 && mu == 0.25 && muR == 0.05);
    double r;
    int m;
    copy->getParticleParameters(1, r, m);
    DEM_ASSERT(r == 2.5 && m == b);
    std::vector<Vec3> v;
    std::vector<int> t;
    double k;
    copy->getMeshParameters(0, v, t, m, k);
    DEM_ASSERT(v.size() == 3 && t.size() == 3 && t[1] == 2 && m == b && k == 77.0);
    Vec3 o, ax;
    double rpm;
    copy->getMeshRotation(0, o, ax, rpm);
    DEM_ASSERT(copy->getMeshIsRotating(0) && rpm == 250.0 && o[1] == 1.0 && ax[1] == 1.0);
    delete copy;
}

static void testIntegrator() {
    DemIntegrator integrator(0.25, Vec3(0, -9.0, 1.0));
    integrator.setDampingScheme(DemIntegrator::DampingHalfStep);
    std::stringstream buffer;
    XmlSerializer::serialize<Integrator>(&integrator, "Integrator", buffer);
    Integrator* copy = XmlSerializer::deserialize<Integrator>(buffer);
    DemIntegrator* dem = dynamic_cast<DemIntegrator*>(copy);
    DEM_ASSERT(dem != nullptr);
    DEM_ASSERT(dem->getStepSize() == 0.25 && dem->getGravity()[1] == -9.0 && dem->getGravity()[2] == 1.0);
    DEM_ASSERT(dem->getDampingScheme() == DemIntegrator::DampingHalfStep);
    delete copy;
}

int main() {
    return runTests("TestDemSerialization", [] {
        testForce();
        testIntegrator();
    });
}
