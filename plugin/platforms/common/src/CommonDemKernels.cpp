#include "CommonDemKernels.h"
#include "CommonDemKernelSources.h"
#include "openmmdem/internal/DemForceImpl.h"
#include "openmm/OpenMMException.h"
#include "openmm/common/ContextSelector.h"
#include "openmm/common/ExpressionUtilities.h"
#include "lepton/Operation.h"
#include "lepton/ParsedExpression.h"
#include "lepton/Parser.h"
#include "openmm/internal/ContextImpl.h"
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <istream>
#include <map>
#include <ostream>
#include <sstream>

using namespace OpenMMDem;
using namespace OpenMM;
using namespace OpenMMDem::ContactLaws;
using std::vector;

namespace {

const int LawFields = 20;     // the fields of DemContactParameters the device reads (demLaw)
const int ScanThreads = 256;
const int MaxWallCandidates = 64;   // triangles within reach of one particle (more: an error, never a silent loss)
const int MaxWallContacts = 8;      // springs kept per particle, as the CPU engine's
const int MaxFound = 16;            // distinct wall contacts of one particle in one evaluation

mm_double4 double4Of(const Vec3& v, double w = 0.0) {
    return mm_double4(v[0], v[1], v[2], w);
}
const std::uint32_t GpuCheckpointMagic = 0x44454d47;   // "DEMG": the GPU engine's state (same platform only)

/** The largest power of two p with p * bound <= 2^62: the fixed-point scale for sums bounded by `bound`. */
double fixedPointScale(double bound) {
    return std::ldexp(1.0, (int) std::floor(std::log2(std::ldexp(1.0, 62) / bound)));
}

template <class T> void writeArray(std::ostream& out, const ComputeArray& a) {
    vector<T> v;
    if (a.isInitialized() && a.getSize() > 0)
        a.download(v);
    std::uint64_t n = v.size();
    out.write((const char*) &n, sizeof(n));
    if (n > 0)
        out.write((const char*) v.data(), sizeof(T) * n);
}

template <class T> void readArray(std::istream& in, ComputeArray& a) {
    std::uint64_t n = 0;
    in.read((char*) &n, sizeof(n));
    if (!in || n != (a.isInitialized() ? a.getSize() : 0))
        throw OpenMMException("DemIntegrator checkpoint does not match this System (or was written by another platform)");
    vector<T> v(n);
    if (n > 0) {
        in.read((char*) v.data(), sizeof(T) * n);
        a.upload(v);
    }
}

template <class T> void writeValue(std::ostream& out, const T& x) { out.write((const char*) &x, sizeof(T)); }
template <class T> void readValue(std::istream& in, T& x) { in.read((char*) &x, sizeof(T)); }

} // namespace

// ---------------------------------------------------------------- engine: set-up

void CommonDemEngine::initialize(const System& system, const DemForce& force) {
    ContextSelector selector(cc);
    if (!cc.getUseDoublePrecision() && !cc.getUseMixedPrecision())
        throw OpenMMException("DemForce on a GPU platform needs Precision 'mixed' or 'double': single precision loses the "
                              "overlaps (differences of positions of order 1e7 nm)");
    if (!force.getIncludeNormalSpring())
        throw OpenMMException("DemForce: the GPU kernels need the DemForce to carry the normal spring "
                              "(setIncludeNormalSpring(true)), as the only force of the System");
    for (int i = 0; i < system.getNumForces(); i++)
        if (dynamic_cast<const DemForce*>(&system.getForce(i)) == nullptr)
            throw OpenMMException("DemForce on a GPU platform must be the System's only force (found " +
                                  std::to_string(system.getNumForces()) + " forces)");
    host.initialize(system, force);   // the CPU engine's checks and laws (a user's normal law is parsed there)
    normalLawExpression = force.getNormalLaw();
    // Liquid bridges, as the CPU engine models them: only where the particles' materials have one.
    pairBridgeReach = host.getPairBridgeReach();
    anyBridge = pairBridgeReach > 0.0;
    anyWallBridge = false;
    for (double reach : host.getWallBridgeReach())
        anyWallBridge |= reach > 0.0;
    mixedPrecision = !cc.getUseDoublePrecision();
    wallVelocityAtContactPoint = force.getWallVelocityAtContactPoint();
    numParticles = force.getNumParticles();
    const int n = numParticles;
    vector<double> r(n), m(n), ii(n), travel(n);
    vector<int> mat(n);
    maxRadius = 0.0;
    double minRadius = INFINITY;
    for (int i = 0; i < n; i++) {
        force.getParticleParameters(i, r[i], mat[i]);
        m[i] = system.getParticleMass(i);   // 0: a fixed particle
        ii[i] = host.getInertia()[i] > 0.0 ? 1.0 / host.getInertia()[i] : 0.0;   // a fixed particle does not turn
        travel[i] = 0.25 * r[i] * r[i];
        maxRadius = std::max(maxRadius, r[i]);
        minRadius = std::min(minRadius, r[i]);
    }
    cutoff = force.getNeighborListFactor() * 2.0 * maxRadius;
    skin = cutoff - 2.0 * maxRadius;
    // A row holds the neighbours j > i within the list's reach (the cutoff, + the rupture distance with
    // liquid bridges): spheres of radius >= 0.9 r_min (a tenth of overlap allowed) whose centres lie within
    // it fit in a ball of radius reach + 0.9 r_min.
    const double listReach = cutoff + pairBridgeReach;
    double bound = std::ceil(std::pow((listReach + 0.9 * minRadius) / (0.9 * minRadius), 3.0));
    maxNeighbors = (int) std::max(1.0, std::min(bound, (double) std::max(n - 1, 1)));
    numBuckets = 64;
    while (numBuckets < 2 * n)
        numBuckets *= 2;
    radius.initialize<double>(cc, n, "demRadius");
    mass.initialize<double>(cc, n, "demMass");
    invInertia.initialize<double>(cc, n, "demInvInertia");
    maxTravel2.initialize<double>(cc, n, "demMaxTravel2");
    material.initialize<int>(cc, n, "demMaterial");
    radius.upload(r);
    mass.upload(m);
    invInertia.upload(ii);
    maxTravel2.upload(travel);
    material.upload(mat);
    setLaws(force);
    keepWallHistory = (anyFriction || anyWallBridge) && host.getNumMeshes() > 0;   // as the CPU engine's
    vector<double> wallReach = host.getWallBridgeReach();
    wallReach.resize(std::max<size_t>(wallReach.size(), 1), 0.0);
    wallBridgeReach.initialize<double>(cc, wallReach.size(), "demWallBridgeReach");
    wallBridgeReach.upload(wallReach);
    rowBridgeWork.initialize<double>(cc, 2 * n, "demRowBridgeWork");
    lawFault.initialize<double>(cc, NormalLawProgram::NumVariables, "demLawFault");
    rowBridges.initialize<int>(cc, n, "demRowBridges");
    cc.clearBuffer(rowBridgeWork);
    cc.clearBuffer(rowBridges);
    for (int k = 0; k < 2; k++) {
        neighbors[k].initialize<int>(cc, (size_t) n * maxNeighbors, "demNeighbors");
        counts[k].initialize<int>(cc, n, "demCounts");
        springs[k].initialize<mm_double4>(cc, (size_t) n * maxNeighbors, "demSprings");
        cc.clearBuffer(counts[k]);
        cc.clearBuffer(springs[k]);
    }
    xBuild.initialize<mm_double4>(cc, n, "demPositionsAtBuild");
    cellOf.initialize<int>(cc, n, "demCellOf");
    cellCount.initialize<int>(cc, numBuckets, "demCellCount");
    cellStart.initialize<int>(cc, numBuckets + 1, "demCellStart");
    cellFill.initialize<int>(cc, numBuckets, "demCellFill");
    sorted.initialize<int>(cc, n, "demSorted");
    contextForce.initialize<long long>(cc, 3 * n, "demContextForce");
    contextTorque.initialize<long long>(cc, 3 * n, "demContextTorque");
    rowEnergy.initialize<double>(cc, n, "demRowEnergy");
    rowDissipation.initialize<double>(cc, 4 * n, "demRowDissipation");
    rowContacts.initialize<int>(cc, n, "demRowContacts");
    rowMaxOverlap.initialize<double>(cc, n, "demRowMaxOverlap");
    status.initialize<int>(cc, StatusWords, "demStatus");
    for (ComputeArray* a : {&xBuild, &contextTorque, &rowEnergy, &rowDissipation, &rowContacts, &rowMaxOverlap, &status})
        cc.clearBuffer(*a);
    statusHost.assign(StatusWords, 0);
    lastTorque = &contextTorque;
    initializeMeshes();
    initializeDeviceSteps();

    std::map<std::string, std::string> defines;
    defines["NUM_PARTICLES"] = std::to_string(n);
    defines["MAX_NEIGHBORS"] = std::to_string(maxNeighbors);
    defines["NUM_BUCKETS"] = std::to_string(numBuckets);
    defines["NUM_MATERIALS"] = std::to_string(host.getNumMaterials());
    defines["LAW_FIELDS"] = std::to_string(LawFields);
    defines["SCAN_THREADS"] = std::to_string(ScanThreads);
    defines["DEM_PADDED_ATOMS"] = std::to_string(cc.getPaddedNumAtoms());
    defines["NUM_TRIANGLES"] = std::to_string(numTriangles);
    defines["NUM_MESHES"] = std::to_string(numMeshes);
    defines["NUM_TRIANGLE_BUCKETS"] = std::to_string(numTriangleBuckets);
    defines["MAX_WALL_CANDIDATES"] = std::to_string(MaxWallCandidates);
    defines["MAX_WALL_CONTACTS"] = std::to_string(MaxWallContacts);
    defines["MAX_FOUND"] = std::to_string(MaxFound);
    if (mixedPrecision)
        defines["DEM_MIXED"] = "1";
    // The laws with the device's types (ContactLawSource.h reads DEM_REAL and the rest when DEM_REAL is set).
    std::string prelude = "#define DEM_REAL mixed\n#define DEM_REAL3 mixed3\n#define DEM_MAKE3(x, y, z) make_mixed3(x, y, z)\n"
                          "#define DEM_FN DEVICE static inline\n#define DEM_SQRT(x) sqrt(x)\n#define DEM_FMAX(a, b) fmax(a, b)\n"
                          "#define DEM_FMIN(a, b) fmin(a, b)\n#define DEM_X(v) (v).x\n#define DEM_Y(v) (v).y\n#define DEM_Z(v) (v).z\n";
    std::string engineSource = CommonDemKernelSources::demEngine;
    if (!normalLawExpression.empty()) {
        defines["DEM_CUSTOM_NORMAL_LAW"] = "1";
        engineSource = cc.replaceStrings(engineSource, {{"DEM_CUSTOM_NORMAL_LAW_CODE", customNormalLawSource()}});
    }
    ComputeProgram program = cc.compileProgram(prelude + CommonDemKernelSources::contactLawSource + engineSource +
                                               CommonDemKernelSources::demWalls, defines);
    cellsKernel = program->createKernel("demCells");
    scanKernel = program->createKernel("demScan");
    fillKernel = program->createKernel("demFill");
    neighborsKernel = program->createKernel("demNeighbors");
    pairKernel = program->createKernel("demPairForces");
    addKernel = program->createKernel("demAddToContext");
    inspectKernel = program->createKernel("demInspect");
    firstKickKernel = program->createKernel("demFirstHalfKick");
    secondKickKernel = program->createKernel("demSecondHalfKick");
    if (numMeshes > 0) {
        wallKernel = program->createKernel("demWallForces");
    }
    listsBuilt = false;
    neighborListBuilds = 0;
}

namespace {

/**
 * A user's normal law for OpenMM's ExpressionUtilities, with everything in double precision: that code
 * writes constants (and RECIP) in the platform's real type, which is single in mixed precision, so each
 * constant becomes a variable bound to a double literal and each reciprocal a division.  Integral powers
 * stay (they are products).
 */
Lepton::ExpressionTreeNode withDoubleConstants(const Lepton::ExpressionTreeNode& node,
                                               vector<std::pair<Lepton::ExpressionTreeNode, std::string>>& constants,
                                               const std::string& expression) {
    using Lepton::ExpressionTreeNode;
    using Lepton::Operation;
    vector<ExpressionTreeNode> children;
    for (const ExpressionTreeNode& child : node.getChildren())
        children.push_back(withDoubleConstants(child, constants, expression));
    auto constant = [&](double value) {
        if (!std::isfinite(value))
            throw OpenMMException("DemForce: the normal law '" + expression + "' has a non-finite constant; the GPU kernels "
                                  "cannot evaluate it");
        char text[64];
        std::snprintf(text, sizeof(text), "((double) %.17g)", value);
        ExpressionTreeNode variable(new Operation::Variable("demLawConstant" + std::to_string(constants.size())));
        constants.push_back(std::make_pair(variable, std::string(text)));
        return variable;
    };
    const Operation& op = node.getOperation();
    switch (op.getId()) {
    case Operation::CONSTANT:
        return constant(dynamic_cast<const Operation::Constant&>(op).getValue());
    case Operation::ADD_CONSTANT:
        return ExpressionTreeNode(new Operation::Add(), constant(dynamic_cast<const Operation::AddConstant&>(op).getValue()), children[0]);
    case Operation::MULTIPLY_CONSTANT:
        return ExpressionTreeNode(new Operation::Multiply(), constant(dynamic_cast<const Operation::MultiplyConstant&>(op).getValue()),
                                  children[0]);
    case Operation::POWER_CONSTANT: {
        const double exponent = dynamic_cast<const Operation::PowerConstant&>(op).getValue();
        if (exponent > 0.0 && exponent == std::floor(exponent) && exponent < 64.0)
            return ExpressionTreeNode(op.clone(), children);
        return ExpressionTreeNode(new Operation::Power(), children[0], constant(exponent));
    }
    case Operation::RECIPROCAL:
        return ExpressionTreeNode(new Operation::Divide(), constant(1.0), children[0]);
    default:
        return ExpressionTreeNode(op.clone(), children);
    }
}

} // namespace

std::string CommonDemEngine::customNormalLawSource() const {
    // Parsed and simplified as the CPU engine's NormalLawProgram does (which has already checked its
    // variables and functions), then made into statements that set lawForce (demCustomNormalLaw).
    Lepton::ParsedExpression parsed = Lepton::Parser::parse(normalLawExpression).optimize();
    vector<std::pair<Lepton::ExpressionTreeNode, std::string>> variables;
    const Lepton::ExpressionTreeNode root = withDoubleConstants(parsed.getRootNode(), variables, normalLawExpression);
    const char* names[][2] = {{"delta", "lawDelta"}, {"ddelta", "lawDdelta"}, {"R", "lawRadius"}, {"E", "lawYoungs"},
                              {"G", "lawShear"}, {"m", "lawMass"}, {"e", "lawRestitution"}, {"beta", "lawBeta"}};
    for (const auto& name : names)
        variables.push_back(std::make_pair(Lepton::ExpressionTreeNode(new Lepton::Operation::Variable(name[0])), std::string(name[1])));
    std::map<std::string, Lepton::ParsedExpression> expressions;
    expressions["lawForce = "] = Lepton::ParsedExpression(root);
    return cc.getExpressionUtilities().createExpressions(expressions, variables, {}, {}, "demLawTemp", "double");
}

void CommonDemEngine::ensureArguments() {
    // The Context's arrays (posq, velm, the force buffer) exist only once the platform has initialized its
    // contexts, which the integrator kernel asks for after the forces were initialized.
    if (!argumentsBound) {
        bindArguments();
        argumentsBound = true;
    }
}

void CommonDemEngine::initializeMeshes() {
    // The meshes of the host engine (its topology and elements at angle 0), all triangles in (mesh,
    // triangle) order with their vertices, edge neighbours and vertex fans renumbered to that order.
    numMeshes = host.getNumMeshes();
    vector<mm_double4> reference, frame;
    vector<int> triMesh, triVertices, neighbors, fanStarts(1, 0), fans;
    int triangleOffset = 0, vertexOffset = 0;
    for (int m = 0; m < numMeshes; m++) {
        DemEngine::MeshView mesh = host.getMeshView(m);
        const int tris = (int) mesh.triangles.size() / 3;
        for (int t = 0; t < tris; t++) {
            const TriangleGeometry::Element& e = mesh.referenceElements[t];
            reference.push_back(double4Of(e.normal));
            reference.push_back(double4Of(e.reference));
            for (int k = 0; k < 3; k++)
                reference.push_back(double4Of(e.node[k]));
            for (int k = 0; k < 3; k++)
                reference.push_back(double4Of(e.side[k]));
            for (int k = 0; k < 3; k++)
                reference.push_back(double4Of(e.edgeNormal[k]));
            triMesh.push_back(m);
            for (int k = 0; k < 3; k++) {
                triVertices.push_back(vertexOffset + mesh.triangles[3 * t + k]);
                int other = mesh.edgeNeighbor[3 * t + k];
                neighbors.push_back(other < 0 ? -1 : triangleOffset + other);
            }
        }
        // (the host's fanStart is a prefix over this mesh's fans, from 0: offset by the fans of the meshes before)
        for (int v = 0; v < mesh.numVertices; v++)
            fanStarts.push_back((int) fans.size() + mesh.fanStart[v + 1]);
        for (int f : mesh.fan)
            fans.push_back(triangleOffset + f);
        frame.push_back(double4Of(mesh.origin, mesh.maxAxisDistance));
        frame.push_back(double4Of(mesh.axis, mesh.rotating ? 1.0 : 0.0));
        triangleOffset += tris;
        vertexOffset += mesh.numVertices;
    }
    // the fan of vertex v: fans[fanStarts[v] .. fanStarts[v+1]) (CSR over all meshes' vertices)
    numTriangles = triangleOffset;
    elementsAngle.assign(numMeshes, 0.0);
    angleAtBuild.assign(numMeshes, 0.0);
    elementsValid.assign(numMeshes, 1);   // the elements start at angle 0, the reference
    meshForceSum.assign(numMeshes, Vec3());
    meshTorqueSum.assign(numMeshes, Vec3());
    meshLoadSteps = 0;
    meshOmegaHost.assign(numMeshes, mm_double4(0.0, 0.0, 0.0, 0.0));
    if (numMeshes == 0)
        return;
    const int n = numParticles;
    referenceElements.initialize<mm_double4>(cc, reference.size(), "demReferenceElements");
    elements.initialize<mm_double4>(cc, reference.size(), "demElements");
    referenceElements.upload(reference);
    elements.upload(reference);
    triangleMesh.initialize<int>(cc, triMesh.size(), "demTriangleMesh");
    triangleMesh.upload(triMesh);
    triangleVertices.initialize<int>(cc, triVertices.size(), "demTriangleVertices");
    triangleVertices.upload(triVertices);
    edgeNeighbor.initialize<int>(cc, neighbors.size(), "demEdgeNeighbor");
    edgeNeighbor.upload(neighbors);
    fanStart.initialize<int>(cc, fanStarts.size(), "demFanStart");
    fanStart.upload(fanStarts);
    fan.initialize<int>(cc, std::max<size_t>(fans.size(), 1), "demFan");
    if (!fans.empty())
        fan.upload(fans);
    meshFrame.initialize<mm_double4>(cc, frame.size(), "demMeshFrame");
    meshFrame.upload(frame);
    meshOmega.initialize<mm_double4>(cc, numMeshes, "demMeshOmega");
    meshOmega.upload(meshOmegaHost);
    wallCandidates.initialize<int>(cc, (size_t) n * MaxWallCandidates, "demWallCandidates");
    wallCandidateCount.initialize<int>(cc, n, "demWallCandidateCount");
    meshLoad.initialize<long long>(cc, 6 * numMeshes, "demMeshLoad");
    rowWall.initialize<int>(cc, 4 * n, "demRowWall");
    for (int k = 0; k < 2; k++) {
        wallA[k].initialize<mm_double4>(cc, (size_t) n * MaxWallContacts, "demWallSpringsA");
        wallB[k].initialize<mm_double4>(cc, (size_t) n * MaxWallContacts, "demWallSpringsB");
        wallCount[k].initialize<int>(cc, n, "demWallCount");
    }
    for (ComputeArray* a : {&wallCandidateCount, &meshLoad, &rowWall, &wallA[0], &wallA[1], &wallB[0], &wallB[1], &wallCount[0], &wallCount[1]})
        cc.clearBuffer(*a);
    wallCurrent = 0;
}

namespace {

/** The fields of one law as the device's table holds them (demLaw reads them in this order). */
void appendLawFields(vector<double>& table, const DemContactParameters& p) {
    const double fields[LawFields] = {(double) p.normalLaw, (double) p.dampingLaw, (double) p.tangentialLaw, (double) p.rollingLaw,
                                      p.stiffness, p.tangentialStiffness, p.tangentialDampingRatio, p.youngsModulus, p.shearModulus,
                                      p.restitution, p.zeta, p.friction, p.rollingFriction, (double) p.includeNormalSpring,
                                      (double) p.cohesionLaw, p.bridgeVolume, p.bridgeForceScale, p.ruptureDistance,
                                      p.bridgeViscosity, p.minimumSeparationRatio};
    table.insert(table.end(), fields, fields + LawFields);
}

/**
 * A user's normal law at an overlap of `delta` at rest, with the contact's effective radius and mass: a
 * scale for the fixed-point sums (0 where it gives no finite value there).
 */
double customLawForce(const DemContactParameters& p, double delta, double effectiveRadius, double effectiveMass) {
    if (p.normalLaw != DEM_NORMAL_CUSTOM || p.customLaw == nullptr)
        return 0.0;
    double v[NormalLawProgram::NumVariables];
    v[NormalLawProgram::Delta] = delta;
    v[NormalLawProgram::DeltaDot] = 0.0;
    v[NormalLawProgram::Radius] = effectiveRadius;
    v[NormalLawProgram::YoungsModulus] = p.youngsModulus;
    v[NormalLawProgram::ShearModulus] = p.shearModulus;
    v[NormalLawProgram::Mass] = effectiveMass;
    v[NormalLawProgram::Restitution] = p.restitution;
    v[NormalLawProgram::Beta] = -p.zeta;
    const double f = std::fabs(p.customLaw->evaluate(v));
    return std::isfinite(f) ? f : 0.0;
}

} // namespace

void CommonDemEngine::setLaws(const DemForce& force) {
    const vector<DemContactParameters>& pairLaws = host.getPairLaws();
    vector<double> table;
    double forceBound = 0.0, maxMass = 0.0;
    for (size_t i = 0; i < host.getInertia().size(); i++)   // the heaviest particle's mass, from I = 2/5 m r^2
        maxMass = std::max(maxMass, host.getInertia()[i] / (0.4 * host.getRadii()[i] * host.getRadii()[i]));
    anyFriction = false;
    for (const DemContactParameters& p : pairLaws) {
        appendLawFields(table, p);
        // The elastic force at an overlap of a whole radius: no contact of a stable run comes near it.
        double delta = maxRadius;
        double elastic = p.normalLaw == DEM_NORMAL_HERTZ ? 4.0 / 3.0 * p.youngsModulus * std::sqrt(0.5 * maxRadius) * std::pow(delta, 1.5)
                                                          : p.stiffness * delta;
        elastic = std::max(elastic, customLawForce(p, delta, 0.5 * maxRadius, 0.5 * maxMass));
        // a liquid bridge's pull is at most its value at contact, 2 pi gamma cos(theta) 2 R*
        elastic = std::max(elastic, p.bridgeForceScale * maxRadius);
        forceBound = std::max(forceBound, elastic);
        anyFriction |= p.friction > 0.0;
    }
    if (!laws.isInitialized())
        laws.initialize<double>(cc, table.size(), "demLaws");
    laws.upload(table);
    vector<double> wallTable;
    for (const DemContactParameters& p : host.getWallLaws()) {
        appendLawFields(wallTable, p);
        double elastic = p.normalLaw == DEM_NORMAL_HERTZ ? 4.0 / 3.0 * p.youngsModulus * std::sqrt(maxRadius) * std::pow(maxRadius, 1.5)
                                                          : p.stiffness * maxRadius;
        elastic = std::max(elastic, customLawForce(p, maxRadius, maxRadius, maxMass));
        elastic = std::max(elastic, p.bridgeForceScale * 2.0 * maxRadius);
        forceBound = std::max(forceBound, elastic);
    }
    if (!wallTable.empty()) {
        if (!wallLaws.isInitialized())
            wallLaws.initialize<double>(cc, wallTable.size(), "demWallLaws");
        wallLaws.upload(wallTable);
    }
    // Sums of up to 64 such contacts per particle fit the fixed-point range with room to spare.
    forceBound = 64.0 * std::max(forceBound, 1e-300);
    forceScale = fixedPointScale(forceBound);
    torqueScale = fixedPointScale(forceBound * 2.0 * maxRadius);
    // The loads on a mesh sum every particle's contacts; their torque arm reaches across the mesh.
    double reach = maxRadius;
    for (int m = 0; m < host.getNumMeshes(); m++) {
        DemEngine::MeshView mesh = host.getMeshView(m);
        for (const TriangleGeometry::Element& e : mesh.referenceElements)
            for (int k = 0; k < 3; k++) {
                Vec3 d = e.node[k] - (mesh.rotating ? mesh.origin : Vec3());
                reach = std::max(reach, std::sqrt(d.dot(d)) + 2.0 * maxRadius);
            }
    }
    const double total = forceBound * (double) std::max(numParticles, 1) / 8.0;   // 8 contacts per particle on average at most
    meshForceScale = fixedPointScale(total);
    meshTorqueScale = fixedPointScale(total * reach);
}

void CommonDemEngine::updateParameters(const System& system, const DemForce& force) {
    ContextSelector selector(cc);
    host.updateParameters(system, force);   // the CPU engine's checks of what may change
    const bool hadFriction = anyFriction;
    const double oldForceScale = forceScale, oldTorqueScale = torqueScale;
    setLaws(force);
    // the fixed-point scales stay those the cached sums were made with
    forceScale = oldForceScale;
    torqueScale = oldTorqueScale;
    if (anyFriction != hadFriction) {
        // the entries' springs share their slots with the bridges' flags, which a clear would lose
        if (anyBridge || anyWallBridge)
            throw OpenMMException("DemForce: in a scene with liquid bridges the GPU kernels cannot switch friction on or off "
                                  "in a Context (updateParametersInContext); make a new Context");
        for (int k = 0; k < 2; k++)
            cc.clearBuffer(springs[k]);
    }
}

// ---------------------------------------------------------------- engine: list and evaluation

const vector<int>& CommonDemEngine::readStatus() {
    status.download(statusHost);
    counters.downloads++;
    bool any = false;
    for (int s : statusHost)
        any |= s != 0;
    if (any)
        clear(status);
    absorbStatus(statusHost);
    return statusHost;
}

void CommonDemEngine::reportOverflow(const vector<int>& s) const {
    if (s[3] & 32) {   // first: its NaN also overflows the fixed-point sums
        // the CPU engine's message (DemEngine::reportLawFault), with the inputs the first such contact wrote
        vector<double> v;
        lawFault.download(v);
        std::ostringstream message;
        message.precision(10);
        message << "DemForce: the normal law '" << normalLawExpression << "' gave NaN at a contact:";
        for (int k = 0; k < NormalLawProgram::NumVariables; k++)
            message << (k ? ", " : " ") << NormalLawProgram::variableName(k) << " = " << v[k];
        message << " (OpenMM units: nm, ps, Da, kJ/mol)";
        throw OpenMMException(message.str());
    }
    if (s[3] & 2)
        throw OpenMMException("DemForce: a particle has more than " + std::to_string(maxNeighbors) + " neighbours within the "
                              "neighbour-list cutoff (the spheres overlap far more than a stable run allows): the simulation "
                              "became unstable, or the input places particles inside one another");
    if (s[3] & 8)
        throw OpenMMException("DemForce: a particle is within reach of more than " + std::to_string(MaxWallCandidates) +
                              " triangles of the meshes; the GPU kernels need a coarser mesh there (or a smaller neighbour-list factor)");
    if (s[3] & 16)
        throw OpenMMException("DemForce: a particle touches more than " + std::to_string(MaxFound) + " distinct mesh elements at once");
    if (s[3] & 1)
        throw OpenMMException("DemForce: a contact force or torque exceeded the range of the GPU's fixed-point sums (" +
                              std::to_string(std::ldexp(1.0, 63) / forceScale) + " kJ/mol/nm): the simulation became unstable; "
                              "reduce the time step");
}

void CommonDemEngine::launchListBuild(bool force, int entry, int nextEntry) {
    // Counting sort of the particles into hashed cells (count, prefix scan, fill), then one row per
    // particle with the springs of the list carried over by key, and the wall candidates.  Launched at
    // every evaluation: the kernels return at once unless the device's verdict (demScan: the drift's
    // flag, `force`, or meshes turning faster than the drift assumed) is to rebuild.  The new rows are
    // made in list 1 and copied back into list 0, which the contacts read.  Liquid bridges hold across a
    // gap up to their rupture distance: the list reaches that much further (cells, cutoff and per-pair
    // reach alike, as the CPU engine's), so no bridge is lost between rebuilds.
    const double inverseCellSize = 1.0 / listCellSize();
    ArrayInterface& posq = cc.getPosq();
    ArrayInterface& correction = mixedPrecision ? cc.getPosqCorrection() : cc.getPosq();
    cellsKernel->setArg(0, posq);
    cellsKernel->setArg(1, correction);
    cellsKernel->setArg(4, inverseCellSize);
    // force: 1 rebuild; 2 the device works the meshes' check out here (no step before it in the table did)
    const int forceWord = (force ? 1 : 0) | (entry == 0 || entry == StepTableSize ? 2 : 0);
    cellsKernel->setArg(6, forceWord);
    cellsKernel->setArg(7, entry);
    cellsKernel->setArg(18, (int) (numMeshes > 0 && anyTurn(entry)));   // the elements turned to this step's angles
    launch(cellsKernel, std::max(numParticles, numTriangles));
    scanKernel->setArg(3, forceWord);
    scanKernel->setArg(4, entry);
    scanKernel->setArg(13, nextEntry);
    launch(scanKernel, ScanThreads, ScanThreads);
    launch(fillKernel, std::max(numParticles, numTriangles));
    neighborsKernel->setArg(0, posq);
    neighborsKernel->setArg(1, correction);
    neighborsKernel->setArg(5, inverseCellSize);
    neighborsKernel->setArg(6, listCellSize() * listCellSize());
    neighborsKernel->setArg(7, skin + pairBridgeReach);
    neighborsKernel->setArg(16, (int) (listsBuilt && (anyFriction || anyBridge)));   // history to carry over
    neighborsKernel->setArg(24, wallCount[wallCurrent]);   // the committed springs (dropped without candidates)
    launch(neighborsKernel, numParticles);
    listsBuilt = true;
}

void CommonDemEngine::launch(ComputeKernel& kernel, int threads, int blockSize) {
    kernel->execute(threads, blockSize);
    counters.launches++;
}

void CommonDemEngine::clear(ArrayInterface& array) {
    cc.clearBuffer(array);
    counters.clears++;
}

void CommonDemEngine::initializeDeviceSteps() {
    // The step table, the angles of the last build and the running sums of the loads on the meshes; with
    // no meshes, one-element stand-ins, so that the kernels' arguments are always bound.
    const int meshes = std::max(numMeshes, 1);
    meshStepsHost.assign((size_t) 2 * (StepTableSize + 1) * meshes, mm_double4(1.0, 0.0, 0.0, 0.0));
    estimateHost.assign(meshes, 0.0);
    meshSteps.initialize<mm_double4>(cc, meshStepsHost.size(), "demMeshSteps");
    meshSteps.upload(meshStepsHost);
    buildAngle.initialize<double>(cc, meshes, "demBuildAngle");
    stepThreshold.initialize<double>(cc, 1, "demStepThreshold");
    meshLoadSpare.initialize<long long>(cc, 6 * meshes, "demMeshLoadSpare");
    meshLoadSum.initialize<double>(cc, 6 * meshes, "demMeshLoadSum");
    if (numMeshes == 0) {
        meshFrame.initialize<mm_double4>(cc, 2, "demMeshFrame");
        meshLoad.initialize<long long>(cc, 6, "demMeshLoad");
        elements.initialize<mm_double4>(cc, 11, "demElements");
        referenceElements.initialize<mm_double4>(cc, 11, "demReferenceElements");
        triangleMesh.initialize<int>(cc, 1, "demTriangleMesh");
        wallCandidates.initialize<int>(cc, 1, "demWallCandidates");
        wallCandidateCount.initialize<int>(cc, 1, "demWallCandidateCount");
        for (int k = 0; k < 2; k++)
            wallCount[k].initialize<int>(cc, 1, "demWallCount");
        for (ComputeArray* a : {&meshFrame, &meshLoad, &elements, &referenceElements, &triangleMesh, &wallCandidates,
                                &wallCandidateCount, &wallCount[0], &wallCount[1]})
            cc.clearBuffer(*a);
    }
    binTriangles();
    for (ComputeArray* a : {&buildAngle, &meshLoadSpare, &meshLoadSum, &cellCount, &cellFill})
        cc.clearBuffer(*a);
    loadCurrent = lastLoad = 0;
    loadsZero = true;
}

void CommonDemEngine::fillStepEntry(int entry, const std::map<std::string, double>& parameters, double dt) {
    // as DemEngine::prepareMeshElements and rotateMeshElements: turned from angle 0, only when it changed
    for (int m = 0; m < numMeshes; m++) {
        DemEngine::MeshView mesh = host.getMeshView(m);
        const double angle = host.getMeshAngle(m);
        const bool turnThis = mesh.rotating && !(elementsValid[m] && angle == elementsAngle[m]);
        elementsAngle[m] = angle;
        elementsValid[m] = 1;
        // the coming step's angle, as DemEngine::advanceMeshAngles will set it (rpm as now)
        double estimate = angle;
        if (mesh.rotating)
            estimate += 2.0 * M_PI * parameters.at(DemForce::getMeshRpmParameterName(m)) / 60.0 * 1e-12 * dt;
        const size_t k = 2 * ((size_t) entry * numMeshes + m);
        meshStepsHost[k] = mm_double4(std::cos(angle), -std::sin(angle), turnThis ? 1.0 : 0.0, angle);
        meshStepsHost[k + 1] = mm_double4(dt > 0.0 ? estimateHost[m] : angle, estimate, 0.0, 0.0);
        if (dt > 0.0)
            estimateHost[m] = estimate;
    }
}

void CommonDemEngine::binTriangles() {
    // The wall candidates come from the triangles binned in the pair list's cells (demBinTriangles): the
    // capacity of the bins bounds each triangle's cells at any angle (its nodes within rho of its centroid,
    // the box grown by r_max + skin); a triangle that could cover more than MaxTriangleCells cells is not
    // binned but tested by every particle.
    const int MaxTriangleCells = 512;
    double bridgeReach = 0.0;   // (the wall bridges reach further, by their rupture distance)
    for (double reach : host.getWallBridgeReach())
        bridgeReach = std::max(bridgeReach, reach);
    wallReach = maxRadius + skin + bridgeReach;
    vector<int> unbinnedFlag(std::max(numTriangles, 1), 0), unbinned;
    long long capacity = 0, atZero = 0;
    if (numMeshes > 0) {
        vector<mm_double4> el;
        referenceElements.download(el);
        const double inverse = 1.0 / listCellSize();
        for (int t = 0; t < numTriangles; t++) {
            Vec3 node[3], centre;
            for (int k = 0; k < 3; k++) {
                const mm_double4& v = el[11 * t + 2 + k];
                node[k] = Vec3(v.x, v.y, v.z);
                centre += node[k] / 3.0;
            }
            double rho = 0.0;
            long long cells = 1;
            for (int k = 0; k < 3; k++)
                rho = std::max(rho, std::sqrt((node[k] - centre).dot(node[k] - centre)));
            const double perAxis = std::floor((2.0 * rho + 2.0 * wallReach) * (1.0 + 1e-9) * inverse) + 2.0;
            const double bound = perAxis * perAxis * perAxis;
            if (bound > MaxTriangleCells) {
                unbinnedFlag[t] = 1;
                unbinned.push_back(t);
                continue;
            }
            capacity += (long long) bound;
            for (int d = 0; d < 3; d++) {
                const double lo = std::min(node[0][d], std::min(node[1][d], node[2][d])) - wallReach;
                const double hi = std::max(node[0][d], std::max(node[1][d], node[2][d])) + wallReach;
                cells *= (long long) (std::floor(hi * inverse) - std::floor(lo * inverse)) + 1;
            }
            atZero += cells;
        }
    }
    numUnbinned = (int) unbinned.size();
    numTriangleBuckets = 64;
    while (numTriangleBuckets < 2 * atZero)
        numTriangleBuckets *= 2;
    triangleCount.initialize<int>(cc, numTriangleBuckets, "demTriangleCount");
    triangleFill.initialize<int>(cc, numTriangleBuckets, "demTriangleFill");
    triangleStart.initialize<int>(cc, numTriangleBuckets + 1, "demTriangleStart");
    triangleEntries.initialize<int>(cc, std::max<long long>(capacity, 1), "demTriangleEntries");
    unbinnedTriangles.initialize<int>(cc, unbinnedFlag.size(), "demUnbinnedTriangles");
    unbinnedTriangles.upload(unbinnedFlag);
    unbinnedList.initialize<int>(cc, std::max<size_t>(unbinned.size(), 1), "demUnbinnedList");
    if (!unbinned.empty())
        unbinnedList.upload(unbinned);
    for (ComputeArray* a : {&triangleCount, &triangleFill, &triangleStart})
        cc.clearBuffer(*a);
}

bool CommonDemEngine::anyTurn(int entry) const {
    for (int m = 0; m < numMeshes; m++)
        if (meshStepsHost[2 * ((size_t) entry * numMeshes + m)].z != 0.0)
            return true;
    return false;
}

void CommonDemEngine::uploadStepEntries(int first, int count) {
    if (numMeshes == 0 || count <= 0)
        return;
    const int per = 2 * numMeshes;
    meshSteps.uploadSubArray(&meshStepsHost[(size_t) first * per], first * per, count * per);
    counters.uploads++;
}

void CommonDemEngine::updateMeshOmega(const std::map<std::string, double>& parameters) {
    bool spin = false;
    for (int m = 0; m < numMeshes; m++) {
        DemEngine::MeshView mesh = host.getMeshView(m);
        mm_double4 omega = double4Of(host.getMeshAngularVelocity(m, parameters), mesh.rotating ? 1.0 : 0.0);
        if (omega.x != meshOmegaHost[m].x || omega.y != meshOmegaHost[m].y || omega.z != meshOmegaHost[m].z || omega.w != meshOmegaHost[m].w) {
            meshOmegaHost[m] = omega;
            spin = true;
        }
    }
    if (spin) {
        meshOmega.upload(meshOmegaHost);
        counters.uploads++;
    }
}

void CommonDemEngine::absorbStatus(const vector<int>& s) {
    neighborListBuilds += s[5];
    if (s[8] > 0)
        for (int m = 0; m < numMeshes; m++)
            angleAtBuild[m] = meshStepsHost[2 * ((size_t) (s[8] - 1) * numMeshes + m)].w;
}

void CommonDemEngine::syncMeshLoadSums() const {
    meshForceSum.assign(numMeshes, Vec3());
    meshTorqueSum.assign(numMeshes, Vec3());
    if (numMeshes == 0)
        return;
    ContextSelector selector(cc);
    vector<double> sum;
    meshLoadSum.download(sum);
    for (int m = 0; m < numMeshes; m++) {
        meshForceSum[m] = Vec3(sum[6 * m], sum[6 * m + 1], sum[6 * m + 2]);
        meshTorqueSum[m] = Vec3(sum[6 * m + 3], sum[6 * m + 4], sum[6 * m + 5]);
    }
}

void CommonDemEngine::resetMeshLoadSums() {
    ContextSelector selector(cc);
    cc.clearBuffer(meshLoadSum);
    meshForceSum.assign(numMeshes, Vec3());
    meshTorqueSum.assign(numMeshes, Vec3());
    meshLoadSteps = 0;
}

double CommonDemEngine::rebuildThreshold2(const std::map<std::string, double>& parameters, bool nextStep, double dt) const {
    // DemEngine::displacementNeedsRebuild: 2 maxDisp >= skin, or maxDisp + (travel of the mesh nodes) >= skin.
    double threshold = 0.5 * skin;
    for (int m = 0; m < numMeshes; m++) {
        DemEngine::MeshView mesh = host.getMeshView(m);
        if (!mesh.rotating)
            continue;
        double angle = host.getMeshAngle(m);
        if (nextStep)   // the coming step's angle, as DemEngine::advanceMeshAngles will set it (rpm as now)
            angle += 2.0 * M_PI * parameters.at(DemForce::getMeshRpmParameterName(m)) / 60.0 * 1e-12 * dt;
        const double dTheta = std::fabs(angle - angleAtBuild[m]);
        const double nodeTravel = (dTheta >= M_PI ? 2.0 : 2.0 * std::sin(0.5 * dTheta)) * mesh.maxAxisDistance;
        threshold = std::min(threshold, skin - nodeTravel);
    }
    // Slightly below the exact value: a rebuild one step early changes nothing, one step late could miss a contact.
    return threshold > 0.0 ? threshold * threshold * (1.0 - 1e-12) : -1.0;
}

void CommonDemEngine::getMeshLoads(vector<Vec3>& forces, vector<Vec3>& torques) const {
    forces.assign(numMeshes, Vec3());
    torques.assign(numMeshes, Vec3());
    if (numMeshes == 0)
        return;
    ContextSelector selector(cc);
    vector<long long> load;
    loadBuffer(lastLoad).download(load);
    for (int m = 0; m < numMeshes; m++) {
        forces[m] = Vec3(load[6 * m] / meshForceScale, load[6 * m + 1] / meshForceScale, load[6 * m + 2] / meshForceScale);
        torques[m] = Vec3(load[6 * m + 3] / meshTorqueScale, load[6 * m + 4] / meshTorqueScale, load[6 * m + 5] / meshTorqueScale);
    }
}

void CommonDemEngine::bindArguments() {
    // Every argument once, in kernel order; those that change are set again where they do.
    ArrayInterface& posq = cc.getPosq();
    ArrayInterface& correction = mixedPrecision ? cc.getPosqCorrection() : cc.getPosq();
    cellsKernel->addArg(posq);
    cellsKernel->addArg(correction);
    cellsKernel->addArg(cellOf);
    cellsKernel->addArg(cellCount);
    cellsKernel->addArg(1.0);
    // the device's rebuild verdict (demBuildNow): 5 status, 6 force, 7 entry, 8-10 tables, 11 skin
    cellsKernel->addArg(status);
    cellsKernel->addArg(0);
    cellsKernel->addArg(0);
    cellsKernel->addArg(meshSteps);
    cellsKernel->addArg(buildAngle);
    cellsKernel->addArg(meshFrame);
    cellsKernel->addArg(skin);
    // 12-15 the triangles' bins (demBinTriangles)
    cellsKernel->addArg(elements);
    cellsKernel->addArg(unbinnedTriangles);
    cellsKernel->addArg(wallReach);
    cellsKernel->addArg(triangleCount);
    cellsKernel->addArg(referenceElements);
    cellsKernel->addArg(triangleMesh);
    cellsKernel->addArg(0);
    scanKernel->addArg(cellCount);
    scanKernel->addArg(cellStart);
    scanKernel->addArg(status);
    scanKernel->addArg(0);
    scanKernel->addArg(0);
    scanKernel->addArg(meshSteps);
    scanKernel->addArg(buildAngle);
    scanKernel->addArg(meshFrame);
    scanKernel->addArg(skin);
    scanKernel->addArg(cellFill);
    scanKernel->addArg(triangleCount);
    scanKernel->addArg(triangleStart);
    scanKernel->addArg(triangleFill);
    scanKernel->addArg(-1);
    scanKernel->addArg(stepThreshold);
    fillKernel->addArg(cellOf);
    fillKernel->addArg(cellStart);
    fillKernel->addArg(cellFill);
    fillKernel->addArg(sorted);
    fillKernel->addArg(status);
    fillKernel->addArg(elements);
    fillKernel->addArg(unbinnedTriangles);
    fillKernel->addArg(wallReach);
    fillKernel->addArg(1.0 / listCellSize());
    fillKernel->addArg(triangleFill);
    fillKernel->addArg(triangleStart);
    fillKernel->addArg(triangleEntries);
    neighborsKernel->addArg(posq);
    neighborsKernel->addArg(correction);
    neighborsKernel->addArg(radius);
    neighborsKernel->addArg(cellStart);
    neighborsKernel->addArg(sorted);
    neighborsKernel->addArg(1.0);
    neighborsKernel->addArg(1.0);
    neighborsKernel->addArg(1.0);
    for (int k = 0; k < 2; k++) {
        neighborsKernel->addArg(neighbors[k]);
        neighborsKernel->addArg(counts[k]);
        neighborsKernel->addArg(springs[k]);
    }
    neighborsKernel->addArg(xBuild);
    neighborsKernel->addArg(status);
    neighborsKernel->addArg(0);
    // the new rows (list 1) copied back into list 0
    neighborsKernel->addArg(neighbors[0]);
    neighborsKernel->addArg(counts[0]);
    neighborsKernel->addArg(springs[0]);
    neighborsKernel->addArg(mass);   // 20: two fixed particles are never listed
    // 21-31 the wall candidates, found in the same launch (demFindWallCandidates): the wall bridges'
    // reach, fixed particles, and the skin without the pair bridges' reach
    neighborsKernel->addArg(elements);
    neighborsKernel->addArg(wallCandidates);
    neighborsKernel->addArg(wallCandidateCount);
    neighborsKernel->addArg(wallCount[0]);
    neighborsKernel->addArg(triangleStart);
    neighborsKernel->addArg(triangleEntries);
    neighborsKernel->addArg(unbinnedList);
    neighborsKernel->addArg(numUnbinned);
    neighborsKernel->addArg(wallBridgeReach);
    neighborsKernel->addArg(material);
    neighborsKernel->addArg(skin);
    // pair forces: 0 posq, 1 correction, 2-5 velocities and spins, ..., 11 neighbours, 12 counts, 13 springs,
    // 14 force, 15 torque, ..., 21 historyDt, 22 guardDt, 23-24 scales, 25 history, 26 advance, 27-28 spins
    pairKernel->addArg(posq);
    pairKernel->addArg(correction);
    for (int k = 0; k < 4; k++)
        pairKernel->addArg(cc.getVelm());
    pairKernel->addArg(radius);
    pairKernel->addArg(mass);
    pairKernel->addArg(invInertia);
    pairKernel->addArg(material);
    pairKernel->addArg(laws);
    pairKernel->addArg(neighbors[0]);
    pairKernel->addArg(counts[0]);
    pairKernel->addArg(springs[0]);
    pairKernel->addArg(contextForce);
    pairKernel->addArg(contextTorque);
    pairKernel->addArg(rowEnergy);
    pairKernel->addArg(rowDissipation);
    pairKernel->addArg(rowContacts);
    pairKernel->addArg(rowMaxOverlap);
    pairKernel->addArg(status);
    pairKernel->addArg(0.0);
    pairKernel->addArg(0.0);
    pairKernel->addArg(forceScale);
    pairKernel->addArg(torqueScale);
    for (int k = 0; k < 4; k++)
        pairKernel->addArg(0);
    // 29-31 liquid bridges: whether the scene has them, the bridges' work and count per row
    pairKernel->addArg((int) anyBridge);
    pairKernel->addArg(rowBridgeWork);
    pairKernel->addArg(rowBridges);
    pairKernel->addArg(lawFault);   // 32: the inputs of a user's law that gave NaN
    addKernel->addArg(contextForce);
    addKernel->addArg(cc.getLongForceBuffer());
    addKernel->addArg(1.0 / forceScale);
    addKernel->addArg(status);
    if (numMeshes > 0) {
        // demWallForces: 0-1 positions, 2-5 velocities and spins, 6-10 particles and laws, 11-18 meshes,
        // 19-20 candidates, 21-23 committed springs, 24-26 trial springs, 27-29 force, torque, loads,
        // 30-33 per row, 34 status, 35-40 dt and scales, 41-44 flags
        wallKernel->addArg(posq);
        wallKernel->addArg(correction);
        for (int k = 0; k < 4; k++)
            wallKernel->addArg(cc.getVelm());
        wallKernel->addArg(radius);
        wallKernel->addArg(mass);
        wallKernel->addArg(invInertia);
        wallKernel->addArg(material);
        wallKernel->addArg(wallLaws);
        wallKernel->addArg(elements);
        wallKernel->addArg(triangleMesh);
        wallKernel->addArg(triangleVertices);
        wallKernel->addArg(edgeNeighbor);
        wallKernel->addArg(fanStart);
        wallKernel->addArg(fan);
        wallKernel->addArg(meshFrame);
        wallKernel->addArg(meshOmega);
        wallKernel->addArg(wallCandidates);
        wallKernel->addArg(wallCandidateCount);
        for (int k = 0; k < 2; k++) {
            wallKernel->addArg(wallA[k]);
            wallKernel->addArg(wallB[k]);
            wallKernel->addArg(wallCount[k]);
        }
        wallKernel->addArg(contextForce);
        wallKernel->addArg(contextTorque);
        wallKernel->addArg(meshLoad);
        wallKernel->addArg(rowEnergy);
        wallKernel->addArg(rowDissipation);
        wallKernel->addArg(rowWall);
        wallKernel->addArg(rowMaxOverlap);
        wallKernel->addArg(status);
        wallKernel->addArg(0.0);
        wallKernel->addArg(0.0);
        wallKernel->addArg(forceScale);
        wallKernel->addArg(torqueScale);
        wallKernel->addArg(meshForceScale);
        wallKernel->addArg(meshTorqueScale);
        for (int k = 0; k < 4; k++)
            wallKernel->addArg(0);
        // 45-48 liquid bridges to the walls
        wallKernel->addArg((int) anyWallBridge);
        wallKernel->addArg(wallBridgeReach);
        wallKernel->addArg(rowBridgeWork);
        wallKernel->addArg(rowBridges);
        wallKernel->addArg(lawFault);
    }
    inspectKernel->addArg(posq);
    inspectKernel->addArg(correction);
    inspectKernel->addArg(cc.getVelm());
    inspectKernel->addArg(cc.getVelm());
    inspectKernel->addArg(xBuild);
    inspectKernel->addArg(xBuild);
    inspectKernel->addArg(xBuild);
    inspectKernel->addArg(status);
    inspectKernel->addArg(skin * skin);
    inspectKernel->addArg(0);
}

void CommonDemEngine::inspect(ComputeArray* spins, ComputeArray* xKept, ComputeArray* vKept, bool compare, double threshold2) {
    // demInspect: 0 posq, 1 correction, 2 velm, 3 spins, 4 xBuild, 5 xKept, 6 vKept, 7 status, 8 skin^2, 9 compare
    inspectKernel->setArg(0, cc.getPosq());
    inspectKernel->setArg(1, mixedPrecision ? cc.getPosqCorrection() : cc.getPosq());
    inspectKernel->setArg(2, cc.getVelm());
    inspectKernel->setArg(3, spins != nullptr ? (ArrayInterface&) *spins : cc.getVelm());  // (velocities checked twice)
    inspectKernel->setArg(5, xKept != nullptr ? *xKept : xBuild);
    inspectKernel->setArg(6, vKept != nullptr ? *vKept : xBuild);
    inspectKernel->setArg(8, threshold2);
    inspectKernel->setArg(9, (int) compare);
    launch(inspectKernel, numParticles);
}

void CommonDemEngine::evaluate(const Inputs& in, ComputeArray& force, ComputeArray& torque, bool stale,
                               const std::map<std::string, double>& parameters, int entry, int nextEntry) {
    if (entry < 0) {
        // not a step of the integrator: the meshes at the host engine's angles, in the table's last entry
        entry = StepTableSize;
        fillStepEntry(entry, parameters, 0.0);
        uploadStepEntries(entry, 1);
    }
    updateMeshOmega(parameters);
    launchListBuild(stale || !listsBuilt, entry, nextEntry);
    ArrayInterface& velm = cc.getVelm();
    pairKernel->setArg(0, cc.getPosq());
    pairKernel->setArg(1, mixedPrecision ? cc.getPosqCorrection() : cc.getPosq());
    pairKernel->setArg(2, velm);
    pairKernel->setArg(3, in.dampingVelocities != nullptr ? (ArrayInterface&) *in.dampingVelocities : velm);
    ComputeArray* dampingSpins = in.dampingSpins != nullptr ? in.dampingSpins : in.spins;
    pairKernel->setArg(4, in.spins != nullptr ? (ArrayInterface&) *in.spins : velm);
    pairKernel->setArg(5, dampingSpins != nullptr ? (ArrayInterface&) *dampingSpins : velm);
    pairKernel->setArg(11, neighbors[current]);
    pairKernel->setArg(12, counts[current]);
    pairKernel->setArg(13, springs[current]);
    pairKernel->setArg(14, force);
    pairKernel->setArg(15, torque);
    pairKernel->setArg(21, in.historyDt);
    pairKernel->setArg(22, in.guardDt);
    pairKernel->setArg(25, (int) anyFriction);
    pairKernel->setArg(26, (int) (anyFriction && in.historyDt > 0.0));   // (the bridges advance with historyDt > 0)
    pairKernel->setArg(27, (int) (in.spins != nullptr));
    pairKernel->setArg(28, (int) (dampingSpins != nullptr));
    launch(pairKernel, numParticles);
    if (numMeshes > 0) {
        // the steps' second half kick clears the buffer of the coming step's loads
        if (!loadsZero)
            clear(loadBuffer(loadCurrent));
        loadsZero = false;
        lastLoad = loadCurrent;
        wallKernel->setArg(29, loadBuffer(loadCurrent));
        const int committed = wallCurrent, trial = 1 - wallCurrent;
        wallKernel->setArg(0, cc.getPosq());
        wallKernel->setArg(1, mixedPrecision ? cc.getPosqCorrection() : cc.getPosq());
        wallKernel->setArg(2, velm);
        wallKernel->setArg(3, in.dampingVelocities != nullptr ? (ArrayInterface&) *in.dampingVelocities : velm);
        wallKernel->setArg(4, in.spins != nullptr ? (ArrayInterface&) *in.spins : velm);
        wallKernel->setArg(5, dampingSpins != nullptr ? (ArrayInterface&) *dampingSpins : velm);
        wallKernel->setArg(21, wallA[committed]);
        wallKernel->setArg(22, wallB[committed]);
        wallKernel->setArg(23, wallCount[committed]);
        wallKernel->setArg(24, wallA[trial]);
        wallKernel->setArg(25, wallB[trial]);
        wallKernel->setArg(26, wallCount[trial]);
        wallKernel->setArg(27, force);
        wallKernel->setArg(28, torque);
        wallKernel->setArg(35, in.historyDt);
        wallKernel->setArg(36, in.guardDt);
        wallKernel->setArg(41, (int) keepWallHistory);   // springs, or wall bridges
        wallKernel->setArg(42, (int) (in.spins != nullptr));
        wallKernel->setArg(43, (int) (dampingSpins != nullptr));
        wallKernel->setArg(44, (int) wallVelocityAtContactPoint);
        launch(wallKernel, numParticles);
    }
    lastTorque = &torque;
}

double CommonDemEngine::sumEnergy() {
    vector<double> e;
    rowEnergy.download(e);
    double sum = 0.0;
    for (double x : e)
        sum += x;
    return sum;
}

double CommonDemEngine::computeForContext(bool includeForces, bool includeEnergy, const std::map<std::string, double>& parameters) {
    ContextSelector selector(cc);
    ensureArguments();
    if (cc.getAtomsWereReordered())
        throw OpenMMException("DemForce: the GPU platform reordered the particles, which the DEM kernels do not follow");
    inspect(contextSpins, nullptr, nullptr, false, rebuildThreshold2(parameters, false, 0.0));
    const vector<int>& s = readStatus();
    if (s[1] != 0)
        throw OpenMMException("DemForce: particle " + std::to_string(numParticles - s[1]) +
                              " has a non-finite position (the simulation became unstable: reduce the time step)");
    bool stale = s[0] != 0;
    clear(contextForce);
    clear(contextTorque);
    Inputs in;
    in.spins = contextSpins;
    in.guardDt = contextGuardDt;
    evaluate(in, contextForce, contextTorque, stale, parameters);
    if (includeForces) {
        launch(addKernel, numParticles);
    }
    vector<int> after = readStatus();
    reportOverflow(after);
    if (after[3] & 4)
        throw OpenMMException("DemForce: a contact force exceeds the range of the GPU platform's force buffer (OpenMM keeps "
                              "forces in 64-bit fixed point, |F| < 2.1e9 kJ/mol/nm); the DEM engine's own sums are not affected, "
                              "but State.getForces() cannot report them");
    return includeEnergy ? sumEnergy() : 0.0;
}

DemContactStatistics CommonDemEngine::getStatistics() const {
    ContextSelector selector(cc);
    DemContactStatistics s;
    s.neighborListBuilds = neighborListBuilds;
    s.deviceSteps = counters.steps;
    s.deviceLaunches = counters.launches;
    s.deviceClears = counters.clears;
    s.deviceUploads = counters.uploads;
    s.deviceDownloads = counters.downloads;
    s.tangentialHistorySlots = anyFriction ? (long long) numParticles * (maxNeighbors + (numMeshes > 0 ? MaxWallContacts : 0)) : 0;
    vector<int> c;
    vector<double> o, d;
    rowContacts.download(c);
    rowMaxOverlap.download(o);
    rowDissipation.download(d);
    vector<int> walls;
    if (numMeshes > 0)
        rowWall.download(walls);
    for (int i = 0; i < numParticles; i++) {
        if (numMeshes > 0) {
            s.wallFaceContacts += walls[4 * i];
            s.wallEdgeContacts += walls[4 * i + 1];
            s.wallVertexContacts += walls[4 * i + 2];
            s.duplicateWallContactsRemoved += walls[4 * i + 3];
        }
        s.pairContacts += c[i];
        s.maxOverlap = std::max(s.maxOverlap, o[i]);
        s.dissipatedNormalDamping += d[4 * i];
        s.dissipatedTangentialDamping += d[4 * i + 1];
        s.dissipatedSliding += d[4 * i + 2];
        s.dissipatedRolling += d[4 * i + 3];
    }
    if (anyBridge || anyWallBridge) {
        vector<double> work;
        vector<int> bridges;
        rowBridgeWork.download(work);
        rowBridges.download(bridges);
        for (int i = 0; i < numParticles; i++) {
            s.liquidBridges += bridges[i];
            s.dissipatedCapillary += work[2 * i];
            s.dissipatedBridgeViscous += work[2 * i + 1];
        }
    }
    return s;
}

void CommonDemEngine::getTorques(vector<Vec3>& torques) const {
    ContextSelector selector(cc);
    vector<long long> t;
    lastTorque->download(t);
    torques.resize(numParticles);
    for (int i = 0; i < numParticles; i++)
        torques[i] = Vec3(t[3 * i] / torqueScale, t[3 * i + 1] / torqueScale, t[3 * i + 2] / torqueScale);
}

void CommonDemEngine::writeCheckpoint(std::ostream& out) const {
    syncMeshLoadSums();
    writeValue(out, current);
    char built = listsBuilt;
    writeValue(out, built);
    writeValue(out, neighborListBuilds);
    writeValue(out, meshLoadSteps);
    writeValue(out, wallCurrent);
    for (int m = 0; m < numMeshes; m++) {
        writeValue(out, angleAtBuild[m]);
        writeValue(out, meshForceSum[m]);
        writeValue(out, meshTorqueSum[m]);
    }
    writeValue(out, forceScale);
    writeValue(out, torqueScale);
    writeArray<int>(out, neighbors[current]);
    writeArray<int>(out, counts[current]);
    writeArray<mm_double4>(out, springs[current]);
    writeArray<mm_double4>(out, xBuild);
    writeArray<double>(out, rowDissipation);
    if (numMeshes > 0) {
        writeArray<int>(out, wallCandidates);
        writeArray<int>(out, wallCandidateCount);
        writeArray<mm_double4>(out, wallA[wallCurrent]);
        writeArray<mm_double4>(out, wallB[wallCurrent]);
        writeArray<int>(out, wallCount[wallCurrent]);
        writeArray<int>(out, rowWall);
    }
    if (anyBridge || anyWallBridge)   // (the bridges' flags are in the springs' slots)
        writeArray<double>(out, rowBridgeWork);
    host.writeCheckpoint(out);   // the mesh angles (the host engine counts them, as on the CPU)
}

void CommonDemEngine::readCheckpoint(std::istream& in) {
    char built = 0;
    readValue(in, current);
    readValue(in, built);
    readValue(in, neighborListBuilds);
    readValue(in, meshLoadSteps);
    readValue(in, wallCurrent);
    for (int m = 0; m < numMeshes; m++) {
        readValue(in, angleAtBuild[m]);
        readValue(in, meshForceSum[m]);
        readValue(in, meshTorqueSum[m]);
    }
    readValue(in, forceScale);
    readValue(in, torqueScale);
    if (!in || current < 0 || current > 1)
        throw OpenMMException("DemIntegrator checkpoint is corrupt or truncated");
    listsBuilt = built != 0;
    current = 0;   // the list the contacts read (launchListBuild)
    readArray<int>(in, neighbors[current]);
    readArray<int>(in, counts[current]);
    readArray<mm_double4>(in, springs[current]);
    readArray<mm_double4>(in, xBuild);
    readArray<double>(in, rowDissipation);
    if (!in || wallCurrent < 0 || wallCurrent > 1)
        throw OpenMMException("DemIntegrator checkpoint is corrupt or truncated");
    if (numMeshes > 0) {
        readArray<int>(in, wallCandidates);
        readArray<int>(in, wallCandidateCount);
        readArray<mm_double4>(in, wallA[wallCurrent]);
        readArray<mm_double4>(in, wallB[wallCurrent]);
        readArray<int>(in, wallCount[wallCurrent]);
        readArray<int>(in, rowWall);
    }
    if (anyBridge || anyWallBridge)
        readArray<double>(in, rowBridgeWork);
    host.readCheckpoint(in);
    elementsValid.assign(numMeshes, 0);   // turned again at the next evaluation
    if (numMeshes > 0) {
        buildAngle.upload(angleAtBuild);
        vector<double> sum(6 * numMeshes);
        for (int m = 0; m < numMeshes; m++)
            for (int k = 0; k < 3; k++) {
                sum[6 * m + k] = meshForceSum[m][k];
                sum[6 * m + 3 + k] = meshTorqueSum[m][k];
            }
        meshLoadSum.upload(sum);
    }
    clear(meshLoad);
    clear(meshLoadSpare);
    loadCurrent = lastLoad = 0;
    loadsZero = true;
    pairKernel->setArg(23, forceScale);
    pairKernel->setArg(24, torqueScale);
    addKernel->setArg(2, 1.0 / forceScale);
}

// ---------------------------------------------------------------- force kernel

void CommonCalcDemForceKernel::initialize(const System& system, const DemForce& force) {
    engine.initialize(system, force);
}

double CommonCalcDemForceKernel::execute(ContextImpl& context, bool includeForces, bool includeEnergy) {
    return engine.computeForContext(includeForces, includeEnergy, context.getParameters());
}

bool CommonCalcDemForceKernel::computeContactForces(ContextImpl& context, vector<Vec3>& forces) {
    engine.computeForContext(false, false, context.getParameters());
    ContextSelector selector(engine.cc);
    vector<long long> f;
    engine.contextForce.download(f);
    forces.resize(engine.numParticles);
    for (int i = 0; i < engine.numParticles; i++)
        forces[i] = Vec3(f[3 * i] / engine.forceScale, f[3 * i + 1] / engine.forceScale, f[3 * i + 2] / engine.forceScale);
    return true;
}

void CommonCalcDemForceKernel::copyParametersToContext(ContextImpl& context, const DemForce& force) {
    engine.updateParameters(context.getSystem(), force);
}

// ---------------------------------------------------------------- integrator kernel

void CommonIntegrateDemStepKernel::initialize(ContextImpl& context, const DemIntegrator& integrator) {
    ContextSelector selector(cc);
    const System& system = context.getSystem();
    engine = nullptr;
    for (ForceImpl* impl : context.getForceImpls())
        if (DemForceImpl* demImpl = dynamic_cast<DemForceImpl*>(impl))
            if (CommonDemEngineOwner* owner = dynamic_cast<CommonDemEngineOwner*>(&demImpl->getKernel().getImpl()))
                engine = &owner->getCommonEngine();
    if (engine == nullptr)
        throw OpenMMException("DemIntegrator on a GPU platform needs the System's DemForce (its only force)");
    initializeContexts(system);   // what OpenMM's own integrator kernels do first
    engine->ensureArguments();
    const int n = system.getNumParticles();
    masses.resize(n);
    for (int i = 0; i < n; i++)
        masses[i] = system.getParticleMass(i);
    inertia = engine->host.getInertia();
    radii = engine->host.getRadii();
    spins.initialize<mm_double4>(cc, n, "demSpins");
    predictedV.initialize<mm_double4>(cc, n, "demPredictedVelocities");
    predictedW.initialize<mm_double4>(cc, n, "demPredictedSpins");
    xKept.initialize<mm_double4>(cc, n, "demKeptPositions");
    vKept.initialize<mm_double4>(cc, n, "demKeptVelocities");
    wKept.initialize<mm_double4>(cc, n, "demKeptSpins");
    force.initialize<long long>(cc, 3 * n, "demStepForce");
    torque.initialize<long long>(cc, 3 * n, "demStepTorque");
    for (ComputeArray* a : {&spins, &predictedV, &predictedW, &xKept, &vKept, &wKept, &force, &torque})
        cc.clearBuffer(*a);
    engine->contextSpins = &spins;
    engine->contextGuardDt = integrator.getStepSize();
    setKickArguments(engine->firstKickKernel, integrator);
    setKickArguments(engine->secondKickKernel, integrator);
    addStepTableArguments(engine->firstKickKernel);
    ComputeKernel& k = engine->secondKickKernel;
    k->addArg(xKept);
    k->addArg(vKept);
    k->addArg(wKept);
    k->addArg(engine->maxTravel2);
    k->addArg(0);
    addStepTableArguments(k);
    // 29-30 this step's loads on the meshes and the next step's buffer, 31 their running sums, 32-33 scales
    k->addArg(engine->meshLoad);
    k->addArg(engine->meshLoadSpare);
    k->addArg(engine->meshLoadSum);
    k->addArg(engine->meshForceScale);
    k->addArg(engine->meshTorqueScale);
    k->addArg(engine->stepThreshold);
    forcesValid = false;
    outputsZero = false;
}

void CommonIntegrateDemStepKernel::addStepTableArguments(ComputeKernel& k) {
    // after the kick's own arguments: the step table, the entry of the threshold (-1: the scalar one),
    // the angles of the last build, the mesh frames (maxAxisDistance, rotating) and the skin
    k->addArg(engine->meshSteps);
    k->addArg(-1);
    k->addArg(engine->buildAngle);
    k->addArg(engine->meshFrame);
    k->addArg(engine->skin);
}

void CommonIntegrateDemStepKernel::setKickArguments(ComputeKernel& k, const DemIntegrator& integrator) {
    // 0 posq, 1 correction, 2 velm, 3 spins, 4 force, 5 torque, 6 1/I, 7-8 predicted, 9 xBuild, 10 status,
    // 11 dt, 12-14 gravity, 15-16 inverse scales, 17 predicted, 18 skin^2 (11-18 are set at each call)
    k->addArg(cc.getPosq());
    k->addArg(engine->mixedPrecision ? cc.getPosqCorrection() : cc.getPosq());
    k->addArg(cc.getVelm());
    k->addArg(spins);
    k->addArg(force);
    k->addArg(torque);
    k->addArg(engine->invInertia);
    k->addArg(predictedV);
    k->addArg(predictedW);
    k->addArg(engine->xBuild);
    k->addArg(engine->status);
    for (int a = 0; a < 6; a++)
        k->addArg(0.0);
    k->addArg(0);
    k->addArg(0.25 * engine->skin * engine->skin);   // the rebuild threshold^2, set at each launch
}

void CommonIntegrateDemStepKernel::throwForStatus(ContextImpl& context, const vector<int>& s, double dt) {
    const int n = engine->numParticles;
    if (s[1] != 0) {
        forcesValid = false;
        throw OpenMMException("DemIntegrator: particle " + std::to_string(n - s[1]) + " has a non-finite position, velocity or "
                              "angular velocity at step " + std::to_string(cc.getStepCount()) +
                              " (the simulation became unstable: reduce the time step, or check the input)");
    }
    engine->reportOverflow(s);
    if (s[2] != 0) {
        const int i = n - s[2];
        vector<mm_double4> v;
        vKept.download(v);
        double speed = std::sqrt(v[i].x * v[i].x + v[i].y * v[i].y + v[i].z * v[i].z);
        double radius = radii[i];
        std::ostringstream message;
        message.precision(3);
        message << "DemIntegrator: particle " << i << " moves " << speed * dt / radius << " of its radius per step at step "
                << cc.getStepCount() << " (speed " << speed * 1e3 << " m/s): its contacts would be missed or crossed "
                << "(tunnelling); use a time step below " << 0.1 * radius / speed * 1e-12 << " s, or find what launched it";
        throw OpenMMException(message.str());
    }
}

void CommonIntegrateDemStepKernel::execute(ContextImpl& context, const DemIntegrator& integrator, int steps) {
    if (steps <= 0)
        return;
    ContextSelector selector(cc);
    if (cc.getAtomsWereReordered())
        throw OpenMMException("DemIntegrator: the GPU platform reordered the particles, which the DEM kernels do not follow");
    const double dt = integrator.getStepSize();
    const Vec3 g = integrator.getGravity();
    const bool predicted = integrator.getDampingScheme() == DemIntegrator::DampingPredicted;
    engine->contextGuardDt = dt;
    for (ComputeKernel* k : {&engine->firstKickKernel, &engine->secondKickKernel}) {
        (*k)->setArg(11, dt);
        (*k)->setArg(12, g[0]);
        (*k)->setArg(13, g[1]);
        (*k)->setArg(14, g[2]);
        (*k)->setArg(15, 1.0 / engine->forceScale);
        (*k)->setArg(16, 1.0 / engine->torqueScale);
        (*k)->setArg(17, (int) predicted);
    }
    bool stale = false;
    if (!forcesValid || maybeChanged) {
        // A state set from outside: checked, and compared with the one the cached forces belong to.
        engine->inspect(&spins, &xKept, &vKept, forcesValid && maybeChanged, engine->rebuildThreshold2(context.getParameters(), false, dt));
        const vector<int>& s = engine->readStatus();
        if (s[1] != 0)
            throwForStatus(context, s, dt);
        if (forcesValid && maybeChanged)
            forcesValid = s[4] == 0;
        stale = s[0] != 0;
    }
    maybeChanged = false;
    if (!forcesValid) {
        engine->clear(force);
        engine->clear(torque);
        CommonDemEngine::Inputs outside;
        outside.spins = &spins;
        outside.guardDt = dt;
        engine->evaluate(outside, force, torque, stale, context.getParameters());
        engine->reportOverflow(engine->readStatus());
        outputsZero = false;
        stale = false;   // rebuilt by that evaluation
    }
    runSteps(context, integrator, steps, stale);
}

void CommonIntegrateDemStepKernel::runSteps(ContextImpl& context, const DemIntegrator& integrator, int steps, bool stale) {
    // The steps in groups of StepTableSize: the host writes the mesh angles of a group's steps in one
    // upload and launches them all; the device decides each list rebuild (launchListBuild), sums the loads
    // on the meshes and, after a failed check, turns the rest of the group into no-ops; the host reads the
    // status once at the group's end.  So a group is the CPU integrator's steps to the bit: each step's
    // kernels see what they would have seen had the host waited for every step.
    CommonDemEngine& e = *engine;
    const std::map<std::string, double>& parameters = context.getParameters();
    const double dt = integrator.getStepSize();
    const int K = CommonDemEngine::StepTableSize;
    const bool meshes = e.numMeshes > 0;
    CommonDemEngine::Inputs inStep;
    inStep.spins = &spins;
    inStep.historyDt = dt;
    inStep.guardDt = dt;
    if (integrator.getDampingScheme() == DemIntegrator::DampingPredicted) {
        inStep.dampingVelocities = &predictedV;
        inStep.dampingSpins = &predictedW;
    }
    // the drift's threshold: from the table with meshes, else the constant 2 |x - x_build| < skin
    const double fixedThreshold2 = e.rebuildThreshold2(parameters, true, dt);
    for (int m = 0; m < e.numMeshes; m++)   // the estimate of the first drift, for the host engine's angles now
        e.estimateHost[m] = e.host.getMeshAngle(m) + (e.host.getMeshView(m).rotating ?
            2.0 * M_PI * parameters.at(DemForce::getMeshRpmParameterName(m)) / 60.0 * 1e-12 * dt : 0.0);
    std::string anglesBefore;
    bool forceBuild = stale;
    for (int done = 0; done < steps;) {
        const int group = std::min(K, steps - done);
        if (meshes) {
            std::ostringstream snapshot;
            e.host.writeCheckpoint(snapshot);   // the mesh angles, restored if a check fails in the group
            anglesBefore = snapshot.str();
            for (int j = 0; j < group; j++) {
                e.host.advanceMeshAngles(parameters, dt);
                e.fillStepEntry(j, parameters, dt);
            }
            e.uploadStepEntries(0, group);
        }
        if (done == 0) {
            // the first half kick and drift (the drift flags a rebuild for the first evaluation)
            e.firstKickKernel->setArg(18, fixedThreshold2);
            e.firstKickKernel->setArg(20, meshes ? 0 : -1);
            e.launch(e.firstKickKernel, e.numParticles);
        }
        const int loadsBefore = e.loadCurrent, wallsBefore = e.wallCurrent;
        for (int j = 0; j < group; j++) {
            const bool another = done + j + 1 < steps;
            if (!outputsZero) {
                e.clear(force);
                e.clear(torque);
            }
            e.evaluate(inStep, force, torque, j == 0 && forceBuild, parameters, j, j + 1 < group ? j + 1 : -1);
            e.meshLoadSteps++;
            if (meshes)
                e.wallCurrent = 1 - e.wallCurrent;   // the trial springs of this evaluation are committed
            ComputeKernel& k = e.secondKickKernel;
            k->setArg(23, (int) another);
            k->setArg(18, fixedThreshold2);
            k->setArg(25, meshes && another ? j : -1);
            k->setArg(29, e.loadBuffer(e.lastLoad));
            k->setArg(30, e.loadBuffer(1 - e.lastLoad));
            e.launch(k, e.numParticles);
            if (meshes) {
                e.loadCurrent = 1 - e.lastLoad;
                e.loadsZero = true;
            }
            outputsZero = another;
            forcesValid = !another;
        }
        e.counters.steps += group;
        const vector<int>& s = e.readStatus();
        int completed = group;
        const bool failed = s[1] != 0 || s[2] != 0 || s[3] != 0;
        if (failed && s[7] > 0)
            completed = s[7] - 1;   // the step whose end failed a check was the one before entry s[7] - 1
        for (int j = 0; j < completed; j++) {
            cc.setTime(cc.getTime() + dt);
            cc.setStepCount(cc.getStepCount() + 1);
        }
        if (failed) {
            vector<int> kept = s;
            // back to the end of the step that failed: its bookkeeping, its mesh angles
            const int skipped = group - completed;
            e.meshLoadSteps -= skipped;
            e.counters.steps -= skipped;
            if (meshes) {
                e.wallCurrent = (completed % 2 == 0) ? wallsBefore : 1 - wallsBefore;
                e.lastLoad = ((completed - 1) % 2 == 0) ? loadsBefore : 1 - loadsBefore;
                e.loadCurrent = 1 - e.lastLoad;
                e.loadsZero = false;
                std::istringstream snapshot(anglesBefore);
                e.host.readCheckpoint(snapshot);
                for (int j = 0; j < completed; j++)
                    e.host.advanceMeshAngles(parameters, dt);
                e.elementsValid.assign(e.numMeshes, 0);
            }
            if (done + completed < steps) {
                // The next step's half kick has been taken: back to the end of this one.
                vector<mm_double4> x, v, w;
                xKept.download(x);
                vKept.download(v);
                wKept.download(w);
                const int n = e.numParticles;
                vector<Vec3> positions(n), velocities(n);
                for (int i = 0; i < n; i++) {
                    positions[i] = Vec3(x[i].x, x[i].y, x[i].z);
                    velocities[i] = Vec3(v[i].x, v[i].y, v[i].z);
                }
                context.setPositions(positions);
                context.setVelocities(velocities);
                spins.upload(w);
                outputsZero = false;
            }
            forcesValid = false;
            throwForStatus(context, kept, dt);
        }
        forceBuild = s[0] != 0;   // the last drift's verdict, for the next group's first evaluation
        done += group;
    }
}

double CommonIntegrateDemStepKernel::computeKineticEnergy(ContextImpl& context, const DemIntegrator& integrator) {
    ContextSelector selector(cc);
    vector<mm_double4> v(cc.getVelm().getSize());
    cc.getVelm().download(v.data());
    double energy = 0.0;
    for (size_t i = 0; i < masses.size(); i++)
        energy += 0.5 * masses[i] * (v[i].x * v[i].x + v[i].y * v[i].y + v[i].z * v[i].z);
    return energy;
}

double CommonIntegrateDemStepKernel::computeRotationalKineticEnergy(ContextImpl& context) {
    vector<Vec3> w;
    getAngularVelocities(w);
    double energy = 0.0;
    for (size_t i = 0; i < w.size(); i++)
        energy += 0.5 * w[i].dot(w[i]) * inertia[i];
    return energy;
}

void CommonIntegrateDemStepKernel::getAngularVelocities(vector<Vec3>& omega) const {
    ContextSelector selector(cc);
    vector<mm_double4> w;
    spins.download(w);
    omega.resize(w.size());
    for (size_t i = 0; i < w.size(); i++)
        omega[i] = Vec3(w[i].x, w[i].y, w[i].z);
}

void CommonIntegrateDemStepKernel::setAngularVelocities(const vector<Vec3>& omega) {
    ContextSelector selector(cc);
    vector<mm_double4> w(omega.size());
    for (size_t i = 0; i < omega.size(); i++)
        w[i] = mm_double4(omega[i][0], omega[i][1], omega[i][2], 0.0);
    spins.upload(w);
    forcesValid = false;
}

double CommonIntegrateDemStepKernel::getMeshAngle(int mesh) const {
    return engine->host.getMeshAngle(mesh);
}

void CommonIntegrateDemStepKernel::setMeshAngle(int mesh, double angle) {
    engine->host.setMeshAngle(mesh, angle);
    forcesValid = false;
}

void CommonIntegrateDemStepKernel::createCheckpoint(ContextImpl& context, std::ostream& out) const {
    ContextSelector selector(cc);
    writeValue(out, GpuCheckpointMagic);
    char valid = forcesValid && !outputsZero;
    writeValue(out, valid);
    writeArray<mm_double4>(out, spins);
    writeArray<long long>(out, force);
    writeArray<long long>(out, torque);
    writeArray<mm_double4>(out, xKept);
    writeArray<mm_double4>(out, vKept);
    engine->writeCheckpoint(out);
}

void CommonIntegrateDemStepKernel::loadCheckpoint(ContextImpl& context, std::istream& in) {
    ContextSelector selector(cc);
    std::uint32_t magic = 0;
    readValue(in, magic);
    if (!in || magic != GpuCheckpointMagic)
        throw OpenMMException("This checkpoint was not written by a DemIntegrator Context on a GPU platform (checkpoints "
                              "continue on the platform that wrote them)");
    char valid = 0;
    readValue(in, valid);
    readArray<mm_double4>(in, spins);
    readArray<long long>(in, force);
    readArray<long long>(in, torque);
    readArray<mm_double4>(in, xKept);
    readArray<mm_double4>(in, vKept);
    engine->readCheckpoint(in);
    for (ComputeKernel* k : {&engine->firstKickKernel, &engine->secondKickKernel}) {
        (*k)->setArg(15, 1.0 / engine->forceScale);
        (*k)->setArg(16, 1.0 / engine->torqueScale);
    }
    forcesValid = valid != 0;
    outputsZero = false;
    maybeChanged = true;
}
