#include "openmmdem/DemForce.h"
#include "openmmdem/DemKernels.h"
#include "openmmdem/internal/DemForceImpl.h"
#include "openmmdem/internal/NormalLawProgram.h"
#include "openmm/Context.h"
#include "openmm/OpenMMException.h"
#include "openmm/State.h"
#include "openmm/internal/AssertionUtilities.h"
#include <cmath>
#include <sstream>

using namespace OpenMMDem;
using namespace OpenMM;

namespace {
std::string str(double x) {
    std::ostringstream s;
    s.precision(10);
    s << x;
    return s.str();
}
void requirePositiveFinite(double value, const char* what) {
    if (!(value > 0.0) || !std::isfinite(value))
        throw OpenMMException(std::string("DemForce: ") + what + " must be positive and finite, got " + str(value));
}
}

DemForce::DemForce(double stiffness)
    : tangentialStiffness(0.0), tangentialDampingRatio(0.0), neighborListFactor(1.5),
      rollingModel(RollingContactCircle), includeNormalSpring(true), wallVelocityAtContactPoint(false) {
    setStiffness(stiffness);
}

void DemForce::setStiffness(double k) {
    requirePositiveFinite(k, "stiffness");
    stiffness = k;
}

void DemForce::setTangentialDampingRatio(double ratio) {
    if (!(ratio >= 0.0) || !std::isfinite(ratio))
        throw OpenMMException("DemForce: tangential damping ratio must be >= 0, got " + str(ratio));
    tangentialDampingRatio = ratio;
}

void DemForce::setNeighborListFactor(double kab) {
    if (!(kab > 1.0) || !std::isfinite(kab))
        throw OpenMMException("DemForce: neighbour-list factor k_ab must be > 1, got " + str(kab));
    neighborListFactor = kab;
}

void DemForce::setContactModel(ContactModel model) {
    if (model != ContactLinear && model != ContactHertzMindlin)
        throw OpenMMException("DemForce: unknown contact model " + std::to_string((int) model));
    contactModel = model;
}

void DemForce::setNormalLaw(const std::string& expression) {
    if (!expression.empty())
        ContactLaws::NormalLawProgram check(expression);  // names what does not parse, or an unknown variable
    normalLaw = expression;
}

void DemForce::setMaterialElasticity(int index, double youngsModulus, double poissonRatio) {
    checkMaterial(index);
    if (!(youngsModulus > 0.0) || !std::isfinite(youngsModulus))
        throw OpenMMException("DemForce: Young's modulus of material " + std::to_string(index) +
                              " must be positive and finite, got " + str(youngsModulus));
    if (!(poissonRatio > -1.0 && poissonRatio < 0.5))
        throw OpenMMException("DemForce: Poisson ratio of material " + std::to_string(index) +
                              " must be in (-1, 0.5), got " + str(poissonRatio));
    materials[index].youngsModulus = youngsModulus;
    materials[index].poissonRatio = poissonRatio;
}

void DemForce::getMaterialElasticity(int index, double& youngsModulus, double& poissonRatio) const {
    checkMaterial(index);
    youngsModulus = materials[index].youngsModulus;
    poissonRatio = materials[index].poissonRatio;
}

bool DemForce::getMaterialHasElasticity(int index) const {
    checkMaterial(index);
    return materials[index].youngsModulus > 0.0;
}

void DemForce::checkMaterialValues(double restitution, double friction, double rollingFriction) {
    if (!(restitution > 0.0 && restitution <= 1.0))
        throw OpenMMException("DemForce: restitution must be in (0, 1], got " + str(restitution));
    if (!(friction >= 0.0) || !std::isfinite(friction))
        throw OpenMMException("DemForce: friction must be >= 0 and finite, got " + str(friction));
    if (!(rollingFriction >= 0.0) || !std::isfinite(rollingFriction))
        throw OpenMMException("DemForce: rolling friction must be >= 0 and finite, got " + str(rollingFriction));
}

void DemForce::checkMaterial(int material) const {
    if (material < 0 || material >= (int) materials.size())
        throw OpenMMException("DemForce: unknown material index " + std::to_string(material) + " (there are " +
                              std::to_string(materials.size()) + ")");
}

int DemForce::addMaterial(double restitution, double friction, double rollingFriction) {
    checkMaterialValues(restitution, friction, rollingFriction);
    materials.push_back({restitution, friction, rollingFriction});
    return (int) materials.size() - 1;
}

void DemForce::getMaterialParameters(int index, double& restitution, double& friction, double& rollingFriction) const {
    checkMaterial(index);
    restitution = materials[index].restitution;
    friction = materials[index].friction;
    rollingFriction = materials[index].rollingFriction;
}

void DemForce::setMaterialParameters(int index, double restitution, double friction, double rollingFriction) {
    checkMaterial(index);
    checkMaterialValues(restitution, friction, rollingFriction);
    materials[index].restitution = restitution;
    materials[index].friction = friction;
    materials[index].rollingFriction = rollingFriction;
}

void DemForce::setPairParameters(int material1, int material2, double restitution, double friction, double rollingFriction) {
    checkMaterial(material1);
    checkMaterial(material2);
    checkMaterialValues(restitution, friction, rollingFriction);
    for (auto& o : pairOverrides)
        if ((o.material1 == material1 && o.material2 == material2) || (o.material1 == material2 && o.material2 == material1)) {
            o.params = {restitution, friction, rollingFriction};
            return;
        }
    pairOverrides.push_back({material1, material2, {restitution, friction, rollingFriction}});
}

void DemForce::getPairParameters(int material1, int material2, double& restitution, double& friction, double& rollingFriction) const {
    checkMaterial(material1);
    checkMaterial(material2);
    for (const auto& o : pairOverrides)
        if ((o.material1 == material1 && o.material2 == material2) || (o.material1 == material2 && o.material2 == material1)) {
            restitution = o.params.restitution;
            friction = o.params.friction;
            rollingFriction = o.params.rollingFriction;
            return;
        }
    const MaterialInfo& a = materials[material1];
    const MaterialInfo& b = materials[material2];
    restitution = std::sqrt(a.restitution * b.restitution);
    friction = std::sqrt(a.friction * b.friction);
    rollingFriction = std::sqrt(a.rollingFriction * b.rollingFriction);
}

void DemForce::getPairOverride(int index, int& material1, int& material2, double& restitution, double& friction, double& rollingFriction) const {
    if (index < 0 || index >= (int) pairOverrides.size())
        throw OpenMMException("DemForce: pair override index out of range: " + std::to_string(index));
    const PairOverride& o = pairOverrides[index];
    material1 = o.material1;
    material2 = o.material2;
    restitution = o.params.restitution;
    friction = o.params.friction;
    rollingFriction = o.params.rollingFriction;
}

int DemForce::addParticle(double radius, int material) {
    requirePositiveFinite(radius, "particle radius");
    checkMaterial(material);
    particles.push_back({radius, material});
    return (int) particles.size() - 1;
}

void DemForce::getParticleParameters(int index, double& radius, int& material) const {
    ASSERT_VALID_INDEX(index, particles);
    radius = particles[index].radius;
    material = particles[index].material;
}

void DemForce::setParticleParameters(int index, double radius, int material) {
    ASSERT_VALID_INDEX(index, particles);
    requirePositiveFinite(radius, "particle radius");
    checkMaterial(material);
    particles[index] = {radius, material};
}

int DemForce::addMesh(const std::vector<Vec3>& vertices, const std::vector<int>& triangles, int material, double meshStiffness) {
    checkMaterial(material);
    if (triangles.empty() || triangles.size() % 3 != 0)
        throw OpenMMException("DemForce: a mesh needs a non-empty list of vertex indices, three per triangle; got " +
                              std::to_string(triangles.size()) + " indices");
    for (size_t v = 0; v < vertices.size(); v++)
        for (int d = 0; d < 3; d++)
            if (!std::isfinite(vertices[v][d]))
                throw OpenMMException("DemForce: mesh vertex " + std::to_string(v) + " is not finite");
    for (size_t t = 0; t < triangles.size(); t += 3) {
        for (int k = 0; k < 3; k++)
            if (triangles[t + k] < 0 || triangles[t + k] >= (int) vertices.size())
                throw OpenMMException("DemForce: triangle " + std::to_string(t / 3) + " refers to vertex " +
                                      std::to_string(triangles[t + k]) + " but the mesh has " +
                                      std::to_string(vertices.size()) + " vertices");
        Vec3 a = vertices[triangles[t]], b = vertices[triangles[t + 1]], c = vertices[triangles[t + 2]];
        Vec3 n = (b - a).cross(c - a);
        double scale = std::max((b - a).dot(b - a), std::max((c - a).dot(c - a), (c - b).dot(c - b)));
        if (!(n.dot(n) > 1e-24 * scale * scale))
            throw OpenMMException("DemForce: triangle " + std::to_string(t / 3) + " is degenerate (zero area)");
    }
    if (!std::isfinite(meshStiffness))
        throw OpenMMException("DemForce: mesh stiffness must be finite");
    MeshInfo mesh;
    mesh.vertices = vertices;
    mesh.triangles = triangles;
    mesh.material = material;
    mesh.stiffness = meshStiffness;
    meshes.push_back(mesh);
    return (int) meshes.size() - 1;
}

void DemForce::getMeshParameters(int index, std::vector<Vec3>& vertices, std::vector<int>& triangles, int& material, double& meshStiffness) const {
    ASSERT_VALID_INDEX(index, meshes);
    vertices = meshes[index].vertices;
    triangles = meshes[index].triangles;
    material = meshes[index].material;
    meshStiffness = meshes[index].stiffness;
}

void DemForce::setMeshRotation(int index, const Vec3& origin, const Vec3& axis, double rpm) {
    ASSERT_VALID_INDEX(index, meshes);
    double len = std::sqrt(axis.dot(axis));
    if (!(len > 0.0) || !std::isfinite(len))
        throw OpenMMException("DemForce: rotation axis must be a finite non-zero vector");
    if (!std::isfinite(rpm) || !std::isfinite(origin.dot(origin)))
        throw OpenMMException("DemForce: rotation origin and speed must be finite");
    meshes[index].rotating = true;
    meshes[index].origin = origin;
    meshes[index].axis = axis / len;
    meshes[index].rpm = rpm;
}

bool DemForce::getMeshIsRotating(int index) const {
    ASSERT_VALID_INDEX(index, meshes);
    return meshes[index].rotating;
}

void DemForce::getMeshRotation(int index, Vec3& origin, Vec3& axis, double& rpm) const {
    ASSERT_VALID_INDEX(index, meshes);
    origin = meshes[index].origin;
    axis = meshes[index].axis;
    rpm = meshes[index].rpm;
}

std::string DemForce::getMeshRpmParameterName(int index) {
    return "DemMeshRpm" + std::to_string(index);
}

DemContactStatistics DemForce::getContactStatistics(Context& context) const {
    DemForceImpl& impl = dynamic_cast<DemForceImpl&>(getImplInContext(context));
    return impl.getKernel().getAs<CalcDemForceKernel>().getStatistics();
}

std::vector<Vec3> DemForce::getTorques(Context& context) const {
    DemForceImpl& impl = dynamic_cast<DemForceImpl&>(getImplInContext(context));
    std::vector<Vec3> torques;
    impl.getKernel().getAs<CalcDemForceKernel>().getTorques(torques);
    return torques;
}

std::vector<Vec3> DemForce::getContactForces(Context& context) const {
    DemForceImpl& impl = dynamic_cast<DemForceImpl&>(getImplInContext(context));
    std::vector<Vec3> forces;
    if (impl.getKernel().getAs<CalcDemForceKernel>().computeContactForces(getContextImpl(context), forces))
        return forces;
    // A platform whose force array holds any value: the Context's evaluation of this force's group.
    return context.getState(State::Forces, false, 1 << getForceGroup()).getForces();
}

void DemForce::getMeshLoads(Context& context, std::vector<Vec3>& forces, std::vector<Vec3>& torques) const {
    DemForceImpl& impl = dynamic_cast<DemForceImpl&>(getImplInContext(context));
    impl.getKernel().getAs<CalcDemForceKernel>().getMeshLoads(forces, torques);
}

long long DemForce::getMeshLoadSums(Context& context, std::vector<Vec3>& forces, std::vector<Vec3>& torques) const {
    DemForceImpl& impl = dynamic_cast<DemForceImpl&>(getImplInContext(context));
    return impl.getKernel().getAs<CalcDemForceKernel>().getMeshLoadSums(forces, torques);
}

void DemForce::resetMeshLoadSums(Context& context) const {
    DemForceImpl& impl = dynamic_cast<DemForceImpl&>(getImplInContext(context));
    impl.getKernel().getAs<CalcDemForceKernel>().resetMeshLoadSums();
}

void DemForce::updateParametersInContext(Context& context) {
    dynamic_cast<DemForceImpl&>(getImplInContext(context)).updateParametersInContext(getContextImpl(context));
}

ForceImpl* DemForce::createImpl() const {
    return new DemForceImpl(*this);
}

// ---------------------------------------------------------------- liquid bridges

DemForce::LiquidBridgeInfo DemForce::checkedBridge(const std::string& what, double volume, double surfaceTension,
                                                   double contactAngle, double viscosity, bool allowNone) {
    if (!std::isfinite(volume) || volume < 0.0 || (volume == 0.0 && !allowNone))
        throw OpenMMException("DemForce: the liquid bridge volume " + what + " must be " +
                              (allowNone ? ">= 0 (0: no bridge)" : "> 0") + " and finite, got " + str(volume));
    LiquidBridgeInfo b;
    if (volume == 0.0)
        return b;   // no bridge: the other values do not matter
    if (!(surfaceTension > 0.0) || !std::isfinite(surfaceTension))
        throw OpenMMException("DemForce: the surface tension " + what + " must be positive and finite, got " + str(surfaceTension));
    if (!(contactAngle >= 0.0 && contactAngle < 0.5 * M_PI))
        throw OpenMMException("DemForce: the contact angle " + what + " must be in [0, pi/2) rad, got " + str(contactAngle));
    if (!(viscosity >= 0.0) || !std::isfinite(viscosity))
        throw OpenMMException("DemForce: the liquid viscosity " + what + " must be >= 0 and finite, got " + str(viscosity));
    b.volume = volume;
    b.surfaceTension = surfaceTension;
    b.contactAngle = contactAngle;
    b.viscosity = viscosity;
    return b;
}

void DemForce::setMaterialLiquidBridge(int index, double volume, double surfaceTension, double contactAngle, double viscosity) {
    checkMaterial(index);
    materials[index].bridge = checkedBridge("of material " + std::to_string(index), volume, surfaceTension, contactAngle,
                                            viscosity, true);
}

bool DemForce::getMaterialLiquidBridge(int index, double& volume, double& surfaceTension, double& contactAngle, double& viscosity) const {
    checkMaterial(index);
    const LiquidBridgeInfo& b = materials[index].bridge;
    volume = b.volume;
    surfaceTension = b.surfaceTension;
    contactAngle = b.contactAngle;
    viscosity = b.viscosity;
    return b.volume > 0.0;
}

void DemForce::setPairLiquidBridge(int material1, int material2, double volume, double surfaceTension, double contactAngle,
                                   double viscosity) {
    checkMaterial(material1);
    checkMaterial(material2);
    LiquidBridgeInfo b = checkedBridge("of materials " + std::to_string(material1) + " and " + std::to_string(material2),
                                       volume, surfaceTension, contactAngle, viscosity, true);
    for (PairBridge& o : pairBridges)
        if ((o.material1 == material1 && o.material2 == material2) || (o.material1 == material2 && o.material2 == material1)) {
            o.bridge = b;
            return;
        }
    pairBridges.push_back({material1, material2, b});
}

bool DemForce::getPairLiquidBridge(int material1, int material2, double& volume, double& surfaceTension, double& contactAngle,
                                   double& viscosity) const {
    checkMaterial(material1);
    checkMaterial(material2);
    LiquidBridgeInfo b;
    bool found = false;
    for (const PairBridge& o : pairBridges)
        if ((o.material1 == material1 && o.material2 == material2) || (o.material1 == material2 && o.material2 == material1)) {
            b = o.bridge;
            found = true;
        }
    if (!found) {
        // Liquid on one surface wets the other on touching; liquid on both makes one bridge of the means.
        const LiquidBridgeInfo &p = materials[material1].bridge, &q = materials[material2].bridge;
        if (p.volume > 0.0 && q.volume > 0.0)
            b = {0.5 * (p.volume + q.volume), 0.5 * (p.surfaceTension + q.surfaceTension),
                 0.5 * (p.contactAngle + q.contactAngle), 0.5 * (p.viscosity + q.viscosity)};
        else
            b = p.volume > 0.0 ? p : q;
    }
    volume = b.volume;
    surfaceTension = b.surfaceTension;
    contactAngle = b.contactAngle;
    viscosity = b.viscosity;
    return b.volume > 0.0;
}

void DemForce::getPairLiquidBridgeOverride(int index, int& material1, int& material2, double& volume, double& surfaceTension,
                                           double& contactAngle, double& viscosity) const {
    if (index < 0 || index >= (int) pairBridges.size())
        throw OpenMMException("DemForce: pair liquid bridge index out of range: " + std::to_string(index));
    const PairBridge& o = pairBridges[index];
    material1 = o.material1;
    material2 = o.material2;
    volume = o.bridge.volume;
    surfaceTension = o.bridge.surfaceTension;
    contactAngle = o.bridge.contactAngle;
    viscosity = o.bridge.viscosity;
}
