// The contact model of a scene, chosen once: the law of each family and its run-constant parameters for
// every pair of materials and every (mesh, particle material), so that the pair and wall loops only look
// them up.  A user's normal law is compiled here too, and a NaN it gives is reported from here.
#include "ContactEvaluation.h"
#include "DemEngine.h"
#include "openmm/OpenMMException.h"
#include <algorithm>
#include <cmath>
#include <sstream>

using namespace OpenMMDem;
using namespace OpenMM;
using namespace OpenMMDem::ContactLaws;

namespace {

/** E* and G* of two materials (Hertz and Mindlin; a wall's material enters as any other). */
void effectiveModuli(double E1, double nu1, double E2, double nu2, double& youngs, double& shear) {
    youngs = 1.0 / ((1.0 - nu1 * nu1) / E1 + (1.0 - nu2 * nu2) / E2);
    shear = 1.0 / (2.0 * (2.0 - nu1) * (1.0 + nu1) / E1 + 2.0 * (2.0 - nu2) * (1.0 + nu2) / E2);
}

} // namespace

void DemEngine::initializeContactModel(const System& system, const DemForce& force) {
    const bool hertz = force.getContactModel() == DemForce::ContactHertzMindlin;
    const bool custom = !force.getNormalLaw().empty();
    if (custom && !force.getIncludeNormalSpring())
        throw OpenMMException("DemForce: a normal law (setNormalLaw) is the whole normal force; it cannot be combined "
                              "with a CustomNonbondedForce carrying the spring (setIncludeNormalSpring(false))");
    normalLaw.reset(custom ? new NormalLawProgram(force.getNormalLaw()) : nullptr);
    if (hertz)
        for (int a = 0; a < numMaterials; a++)
            if (!force.getMaterialHasElasticity(a))
                throw OpenMMException("DemForce: the Hertz-Mindlin model needs the Young's modulus and Poisson ratio of "
                                      "every material; material " + std::to_string(a) + " has none (setMaterialElasticity)");
    const double stiffness = force.getStiffness();
    const double tangentialStiffness = force.getTangentialStiffness() > 0.0 ? force.getTangentialStiffness() : 2.0 / 7.0 * stiffness;
    auto laws = [&](int a, int b, double k, double kt, bool wall) {
        DemContactParameters p;
        double e, mu, muR;
        force.getPairParameters(a, b, e, mu, muR);
        p.normalLaw = custom ? DEM_NORMAL_CUSTOM : hertz ? DEM_NORMAL_HERTZ : DEM_NORMAL_LINEAR;
        p.dampingLaw = hertz ? DEM_DAMPING_HERTZ_MINDLIN : DEM_DAMPING_EQ12;
        p.tangentialLaw = hertz ? DEM_TANGENTIAL_MINDLIN : DEM_TANGENTIAL_LINEAR;
        p.rollingLaw = force.getRollingModel() == DemForce::RollingFixedArm ? DEM_ROLLING_FIXED_ARM : DEM_ROLLING_CONTACT_CIRCLE;
        p.stiffness = k;
        p.tangentialStiffness = kt;
        p.tangentialDampingRatio = force.getTangentialDampingRatio();
        p.youngsModulus = p.shearModulus = 0.0;
        if (force.getMaterialHasElasticity(a) && force.getMaterialHasElasticity(b)) {
            double E1, nu1, E2, nu2;
            force.getMaterialElasticity(a, E1, nu1);
            force.getMaterialElasticity(b, E2, nu2);
            effectiveModuli(E1, nu1, E2, nu2, p.youngsModulus, p.shearModulus);
        }
        p.restitution = e;
        p.zeta = dampingRatio(e);
        p.friction = mu;
        p.rollingFriction = muR;
        // walls always carry their own spring; between particles a CustomNonbondedForce may
        p.includeNormalSpring = wall || force.getIncludeNormalSpring();
        p.customLaw = normalLaw.get();
        // the cohesion family: a liquid bridge, or none
        double volume, gamma, theta, viscosity;
        const bool bridge = force.getPairLiquidBridge(a, b, volume, gamma, theta, viscosity);
        p.cohesionLaw = bridge ? DEM_COHESION_WILLETT : DEM_COHESION_NONE;
        p.bridgeVolume = bridge ? volume : 0.0;
        p.bridgeForceScale = bridge ? 2.0 * M_PI * gamma * std::cos(theta) : 0.0;
        p.ruptureDistance = bridge ? bridgeRuptureDistance(volume, theta) : 0.0;
        p.bridgeViscosity = bridge ? 6.0 * M_PI * viscosity : 0.0;
        p.minimumSeparationRatio = BridgeMinimumSeparationRatio;
        return p;
    };
    pairLaws.resize(numMaterials * numMaterials);
    for (int a = 0; a < numMaterials; a++)
        for (int b = 0; b < numMaterials; b++)
            pairLaws[a * numMaterials + b] = laws(a, b, stiffness, tangentialStiffness, false);
    wallLaws.resize(meshes.size() * numMaterials);
    for (size_t m = 0; m < meshes.size(); m++)
        for (int a = 0; a < numMaterials; a++)
            wallLaws[m * numMaterials + a] = laws(a, meshes[m].material, meshes[m].stiffness,
                                                  tangentialStiffness * (meshes[m].stiffness / stiffness), true);
    anyFriction = false;
    for (const DemContactParameters& p : pairLaws)
        anyFriction |= (p.friction > 0.0);
    setBridgeReach();
}

void DemEngine::setBridgeReach() {
    // Bridges only between the materials particles have: the lists reach further by the largest rupture
    // distance, and the pair and wall loops keep the bridges' state, only where a bridge can form.
    std::vector<char> used(numMaterials, 0);
    for (int m : material)
        used[m] = 1;
    pairBridgeReach = wallBridgeReachMax = 0.0;
    wallBridgeReach.assign(numMaterials, 0.0);
    for (int a = 0; a < numMaterials; a++)
        for (int b = 0; b < numMaterials; b++)
            if (used[a] && used[b])
                pairBridgeReach = std::max(pairBridgeReach, pairLaws[a * numMaterials + b].ruptureDistance);
    for (size_t m = 0; m < meshes.size(); m++)
        for (int a = 0; a < numMaterials; a++)
            if (used[a]) {
                wallBridgeReach[a] = std::max(wallBridgeReach[a], wallLaws[m * numMaterials + a].ruptureDistance);
                wallBridgeReachMax = std::max(wallBridgeReachMax, wallBridgeReach[a]);
            }
    anyBridge = pairBridgeReach > 0.0;
    anyWallBridge = wallBridgeReachMax > 0.0;
}

void DemEngine::noteLawFault(const DemContactParameters& p, const DemContactInput& in, ThreadScratch& out) {
    // Only a user's law is reported here; a built-in law gives NaN only from NaN positions, which the next
    // list build names.
    if (p.normalLaw != DEM_NORMAL_CUSTOM || out.lawFault)
        return;
    out.lawFault = true;
    normalLawVariables(p, in, out.lawFaultVariables);
}

void DemEngine::reportLawFault() const {
    for (const ThreadScratch& s : perThread)
        if (s.lawFault) {
            std::ostringstream message;
            message.precision(10);
            message << "DemForce: the normal law '" << normalLaw->getExpression() << "' gave NaN at";
            for (int v = 0; v < NormalLawProgram::NumVariables; v++)
                message << (v ? ", " : " ") << NormalLawProgram::variableName(v) << " = " << s.lawFaultVariables[v];
            message << " (OpenMM units: nm, ps, Da, kJ/mol)";
            throw OpenMMException(message.str());
        }
}
