#include "DemSerializationProxies.h"
#include "openmmdem/DemForce.h"
#include "openmmdem/DemIntegrator.h"
#include "openmm/OpenMMException.h"
#include "openmm/serialization/SerializationNode.h"
#include "openmm/serialization/SerializationProxy.h"

using namespace OpenMMDem;
using namespace OpenMM;

namespace {
const int ForceVersion = 1, IntegratorVersion = 1;

void writeVec3(SerializationNode& node, const Vec3& v) {
    node.setDoubleProperty("x", v[0]).setDoubleProperty("y", v[1]).setDoubleProperty("z", v[2]);
}
Vec3 readVec3(const SerializationNode& node) {
    return Vec3(node.getDoubleProperty("x"), node.getDoubleProperty("y"), node.getDoubleProperty("z"));
}
}

void DemForceProxy::serialize(const void* object, SerializationNode& node) const {
    const DemForce& force = *reinterpret_cast<const DemForce*>(object);
    node.setIntProperty("version", ForceVersion);
    node.setIntProperty("forceGroup", force.getForceGroup());
    node.setStringProperty("name", force.getName());
    node.setDoubleProperty("stiffness", force.getStiffness());
    node.setDoubleProperty("tangentialStiffness", force.getTangentialStiffness());
    node.setDoubleProperty("tangentialDampingRatio", force.getTangentialDampingRatio());
    node.setDoubleProperty("neighborListFactor", force.getNeighborListFactor());
    node.setIntProperty("rollingModel", (int) force.getRollingModel());
    node.setBoolProperty("includeNormalSpring", force.getIncludeNormalSpring());
    node.setBoolProperty("wallVelocityAtContactPoint", force.getWallVelocityAtContactPoint());
    node.setIntProperty("contactModel", (int) force.getContactModel());
    node.setStringProperty("normalLaw", force.getNormalLaw());
    SerializationNode& materials = node.createChildNode("Materials");
    for (int i = 0; i < force.getNumMaterials(); i++) {
        double e, mu, muR;
        force.getMaterialParameters(i, e, mu, muR);
        SerializationNode& material = materials.createChildNode("Material");
        material.setDoubleProperty("e", e).setDoubleProperty("mu", mu).setDoubleProperty("muR", muR);
        if (force.getMaterialHasElasticity(i)) {
            double E, nu;
            force.getMaterialElasticity(i, E, nu);
            material.setDoubleProperty("E", E).setDoubleProperty("nu", nu);
        }
        double V, gamma, theta, viscosity;
        if (force.getMaterialLiquidBridge(i, V, gamma, theta, viscosity))
            material.setDoubleProperty("bridgeVolume", V).setDoubleProperty("surfaceTension", gamma)
                    .setDoubleProperty("contactAngle", theta).setDoubleProperty("liquidViscosity", viscosity);
    }
    SerializationNode& pairs = node.createChildNode("PairOverrides");
    for (int i = 0; i < force.getNumPairOverrides(); i++) {
        int a, b;
        double e, mu, muR;
        force.getPairOverride(i, a, b, e, mu, muR);
        pairs.createChildNode("Pair").setIntProperty("a", a).setIntProperty("b", b).setDoubleProperty("e", e)
             .setDoubleProperty("mu", mu).setDoubleProperty("muR", muR);
    }
    // liquid bridges of pairs of materials (a file without them, from before bridges, reads as dry)
    SerializationNode& bridges = node.createChildNode("PairLiquidBridges");
    for (int i = 0; i < force.getNumPairLiquidBridges(); i++) {
        int a, b;
        double V, gamma, theta, viscosity;
        force.getPairLiquidBridgeOverride(i, a, b, V, gamma, theta, viscosity);
        bridges.createChildNode("Pair").setIntProperty("a", a).setIntProperty("b", b).setDoubleProperty("bridgeVolume", V)
               .setDoubleProperty("surfaceTension", gamma).setDoubleProperty("contactAngle", theta)
               .setDoubleProperty("liquidViscosity", viscosity);
    }
    SerializationNode& particles = node.createChildNode("Particles");
    for (int i = 0; i < force.getNumParticles(); i++) {
        double r;
        int m;
        force.getParticleParameters(i, r, m);
        particles.createChildNode("Particle").setDoubleProperty("r", r).setIntProperty("m", m);
    }
    SerializationNode& meshes = node.createChildNode("Meshes");
    for (int i = 0; i < force.getNumMeshes(); i++) {
        std::vector<Vec3> vertices;
        std::vector<int> triangles;
        int material;
        double k;
        force.getMeshParameters(i, vertices, triangles, material, k);
        SerializationNode& mesh = meshes.createChildNode("Mesh");
        mesh.setIntProperty("material", material).setDoubleProperty("stiffness", k);
        mesh.setBoolProperty("rotating", force.getMeshIsRotating(i));
        Vec3 origin, axis;
        double rpm;
        force.getMeshRotation(i, origin, axis, rpm);
        mesh.setDoubleProperty("rpm", rpm);
        writeVec3(mesh.createChildNode("Origin"), origin);
        writeVec3(mesh.createChildNode("Axis"), axis);
        SerializationNode& v = mesh.createChildNode("Vertices");
        for (const Vec3& p : vertices)
            writeVec3(v.createChildNode("V"), p);
        SerializationNode& t = mesh.createChildNode("Triangles");
        for (size_t k = 0; k < triangles.size(); k += 3)
            t.createChildNode("T").setIntProperty("a", triangles[k]).setIntProperty("b", triangles[k + 1]).setIntProperty("c", triangles[k + 2]);
    }
}

void* DemForceProxy::deserialize(const SerializationNode& node) const {
    if (node.getIntProperty("version") != ForceVersion)
        throw OpenMMException("Unsupported version number of DemForce");
    DemForce* force = new DemForce(node.getDoubleProperty("stiffness"));
    try {
        force->setForceGroup(node.getIntProperty("forceGroup", 0));
        force->setName(node.getStringProperty("name", force->getName()));
        force->setTangentialStiffness(node.getDoubleProperty("tangentialStiffness"));
        force->setTangentialDampingRatio(node.getDoubleProperty("tangentialDampingRatio"));
        force->setNeighborListFactor(node.getDoubleProperty("neighborListFactor"));
        force->setRollingModel((DemForce::RollingModel) node.getIntProperty("rollingModel"));
        force->setIncludeNormalSpring(node.getBoolProperty("includeNormalSpring"));
        force->setWallVelocityAtContactPoint(node.getBoolProperty("wallVelocityAtContactPoint"));
        force->setContactModel((DemForce::ContactModel) node.getIntProperty("contactModel", DemForce::ContactLinear));
        force->setNormalLaw(node.getStringProperty("normalLaw", ""));
        for (const SerializationNode& m : node.getChildNode("Materials").getChildren()) {
            int index = force->addMaterial(m.getDoubleProperty("e"), m.getDoubleProperty("mu"), m.getDoubleProperty("muR"));
            if (m.hasProperty("E"))
                force->setMaterialElasticity(index, m.getDoubleProperty("E"), m.getDoubleProperty("nu"));
            if (m.hasProperty("bridgeVolume"))
                force->setMaterialLiquidBridge(index, m.getDoubleProperty("bridgeVolume"), m.getDoubleProperty("surfaceTension"),
                                               m.getDoubleProperty("contactAngle"), m.getDoubleProperty("liquidViscosity"));
        }
        for (const SerializationNode& p : node.getChildNode("PairOverrides").getChildren())
            force->setPairParameters(p.getIntProperty("a"), p.getIntProperty("b"), p.getDoubleProperty("e"),
                                     p.getDoubleProperty("mu"), p.getDoubleProperty("muR"));
        for (const SerializationNode& child : node.getChildren())
            if (child.getName() == "PairLiquidBridges")
                for (const SerializationNode& p : child.getChildren())
                    force->setPairLiquidBridge(p.getIntProperty("a"), p.getIntProperty("b"), p.getDoubleProperty("bridgeVolume"),
                                               p.getDoubleProperty("surfaceTension"), p.getDoubleProperty("contactAngle"),
                                               p.getDoubleProperty("liquidViscosity"));
        for (const SerializationNode& p : node.getChildNode("Particles").getChildren())
            force->addParticle(p.getDoubleProperty("r"), p.getIntProperty("m"));
        for (const SerializationNode& mesh : node.getChildNode("Meshes").getChildren()) {
            std::vector<Vec3> vertices;
            std::vector<int> triangles;
            for (const SerializationNode& v : mesh.getChildNode("Vertices").getChildren())
                vertices.push_back(readVec3(v));
            for (const SerializationNode& t : mesh.getChildNode("Triangles").getChildren()) {
                triangles.push_back(t.getIntProperty("a"));
                triangles.push_back(t.getIntProperty("b"));
                triangles.push_back(t.getIntProperty("c"));
            }
            int index = force->addMesh(vertices, triangles, mesh.getIntProperty("material"), mesh.getDoubleProperty("stiffness"));
            if (mesh.getBoolProperty("rotating"))
                force->setMeshRotation(index, readVec3(mesh.getChildNode("Origin")), readVec3(mesh.getChildNode("Axis")),
                                       mesh.getDoubleProperty("rpm"));
        }
    }
    catch (...) {
        delete force;
        throw;
    }
    return force;
}

void DemIntegratorProxy::serialize(const void* object, SerializationNode& node) const {
    const DemIntegrator& integrator = *reinterpret_cast<const DemIntegrator*>(object);
    node.setIntProperty("version", IntegratorVersion);
    node.setDoubleProperty("stepSize", integrator.getStepSize());
    node.setIntProperty("integrationForceGroups", integrator.getIntegrationForceGroups());
    node.setIntProperty("dampingScheme", (int) integrator.getDampingScheme());
    writeVec3(node.createChildNode("Gravity"), integrator.getGravity());
}

void* DemIntegratorProxy::deserialize(const SerializationNode& node) const {
    if (node.getIntProperty("version") != IntegratorVersion)
        throw OpenMMException("Unsupported version number of DemIntegrator");
    DemIntegrator* integrator = new DemIntegrator(node.getDoubleProperty("stepSize"), readVec3(node.getChildNode("Gravity")));
    integrator->setIntegrationForceGroups(node.getIntProperty("integrationForceGroups", 0xFFFFFFFF));
    integrator->setDampingScheme((DemIntegrator::DampingScheme) node.getIntProperty("dampingScheme"));
    return integrator;
}

#if defined(WIN32)
    #include <windows.h>
    extern "C" void registerDemSerializationProxies();
    BOOL WINAPI DllMain(HANDLE hModule, DWORD ul_reason_for_call, LPVOID lpReserved) {
        if (ul_reason_for_call == DLL_PROCESS_ATTACH)
            registerDemSerializationProxies();
        return TRUE;
    }
#else
    extern "C" void __attribute__((constructor)) registerDemSerializationProxies();
#endif

extern "C" void registerDemSerializationProxies() {
    SerializationProxy::registerProxy(typeid(DemForce), new DemForceProxy());
    SerializationProxy::registerProxy(typeid(DemIntegrator), new DemIntegratorProxy());
}
