#include "ReferenceDemEngine.h"
#include "openmm/OpenMMException.h"
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <istream>
#include <ostream>
#include <utility>

using namespace OpenMMDem;
using namespace OpenMM;
using namespace OpenMMDem::ContactLaws;
using namespace OpenMMDem::TriangleGeometry;

namespace {

// Cell keys for the sort-based cell list: no dense grid, so a particle flying far away costs nothing.
typedef std::int64_t CellKey;
const std::int64_t CellOffset = 1 << 20;

void cellOf(const Vec3& p, double size, std::int64_t c[3]) {
    for (int d = 0; d < 3; d++) {
        double v = std::floor(p[d] / size);
        v = std::max(-double(CellOffset - 2), std::min(double(CellOffset - 2), v));
        c[d] = (std::int64_t) v;
    }
}

CellKey keyOf(std::int64_t x, std::int64_t y, std::int64_t z) {
    return ((x + CellOffset) << 42) | ((y + CellOffset) << 21) | (z + CellOffset);
}

/** Rotate p about the line (origin, axis) by angle in the package's sense (+x towards +z for +y). */
Vec3 rotatePoint(const Vec3& p, const Vec3& origin, const Vec3& axis, double angle) {
    Vec3 r = p - origin;
    double c = std::cos(angle), s = -std::sin(angle);
    return origin + r * c + axis.cross(r) * s + axis * (axis.dot(r) * (1.0 - c));
}

template <class T> void writeVector(std::ostream& out, const std::vector<T>& v) {
    std::uint64_t n = v.size();
    out.write((const char*) &n, sizeof(n));
    if (n > 0)
        out.write((const char*) v.data(), sizeof(T) * n);
}

template <class T> void readVector(std::istream& in, std::vector<T>& v) {
    std::uint64_t n;
    in.read((char*) &n, sizeof(n));
    if (!in || n > (std::uint64_t(1) << 34))
        throw OpenMMException("DemForce checkpoint is corrupt or truncated");
    v.resize(n);
    if (n > 0)
        in.read((char*) v.data(), sizeof(T) * n);
}

template <class T> void writeValue(std::ostream& out, const T& x) { out.write((const char*) &x, sizeof(T)); }
template <class T> void readValue(std::istream& in, T& x) { in.read((char*) &x, sizeof(T)); }

const std::uint32_t CheckpointMagic = 0x44454d31;  // "DEM1"

// Elements whose normals differ by less than about 0.1 degree count as parallel.
const double ParallelCosine = 1.0 - 1.5e-7;

} // namespace

void ReferenceDemEngine::initialize(const System& system, const DemForce& force) {
    numParticles = force.getNumParticles();
    numMaterials = force.getNumMaterials();
    radius.resize(numParticles);
    mass.resize(numParticles);
    inertia.resize(numParticles);
    material.resize(numParticles);
    maxRadius = 0.0;
    for (int i = 0; i < numParticles; i++) {
        force.getParticleParameters(i, radius[i], material[i]);
        mass[i] = system.getParticleMass(i);
        inertia[i] = 0.4 * mass[i] * radius[i] * radius[i];
        maxRadius = std::max(maxRadius, radius[i]);
    }
    pairMaterials.resize(numMaterials * numMaterials);
    for (int a = 0; a < numMaterials; a++)
        for (int b = 0; b < numMaterials; b++) {
            double e, mu, muR;
            force.getPairParameters(a, b, e, mu, muR);
            pairMaterials[a * numMaterials + b] = {dampingRatio(e), mu, muR};
        }
    stiffness = force.getStiffness();
    tangentialStiffness = force.getTangentialStiffness() > 0.0 ? force.getTangentialStiffness() : 2.0 / 7.0 * stiffness;
    tangentialDampingRatio = force.getTangentialDampingRatio();
    neighborListFactor = force.getNeighborListFactor();
    rollingModel = force.getRollingModel();
    includeNormalSpring = force.getIncludeNormalSpring();
    wallVelocityAtContactPoint = force.getWallVelocityAtContactPoint();
    anyFriction = false;
    for (const PairMaterial& p : pairMaterials)
        anyFriction |= (p.friction > 0.0);

    meshes.clear();
    for (int m = 0; m < force.getNumMeshes(); m++) {
        Mesh mesh;
        force.getMeshParameters(m, mesh.reference, mesh.triangles, mesh.material, mesh.stiffness);
        if (mesh.stiffness <= 0.0)
            mesh.stiffness = stiffness;
        mesh.rotating = force.getMeshIsRotating(m);
        double rpm;
        force.getMeshRotation(m, mesh.origin, mesh.axis, rpm);
        mesh.rpmParameter = DemForce::getMeshRpmParameterName(m);
        mesh.maxAxisDistance = 0.0;
        for (const Vec3& v : mesh.reference) {
            Vec3 r = v - mesh.origin;
            Vec3 radial = r - mesh.axis * r.dot(mesh.axis);
            mesh.maxAxisDistance = std::max(mesh.maxAxisDistance, std::sqrt(radial.dot(radial)));
        }
        int numTriangles = (int) mesh.triangles.size() / 3;
        // Edge neighbours: an edge shared by exactly two triangles links them.
        std::map<std::pair<int, int>, std::vector<std::pair<int, int>>> edges;
        for (int t = 0; t < numTriangles; t++)
            for (int k = 0; k < 3; k++) {
                int a = mesh.triangles[3 * t + k], b = mesh.triangles[3 * t + (k + 1) % 3];
                edges[{std::min(a, b), std::max(a, b)}].push_back({t, k});
            }
        mesh.edgeNeighbor.assign(3 * numTriangles, -1);
        for (auto& e : edges)
            if (e.second.size() == 2) {
                mesh.edgeNeighbor[3 * e.second[0].first + e.second[0].second] = e.second[1].first;
                mesh.edgeNeighbor[3 * e.second[1].first + e.second[1].second] = e.second[0].first;
            }
        int numVertices = (int) mesh.reference.size();
        mesh.fanStart.assign(numVertices + 1, 0);
        for (int v : mesh.triangles)
            mesh.fanStart[v + 1]++;
        for (int v = 0; v < numVertices; v++)
            mesh.fanStart[v + 1] += mesh.fanStart[v];
        mesh.fan.resize(mesh.triangles.size());
        std::vector<int> fill(mesh.fanStart.begin(), mesh.fanStart.end() - 1);
        for (int t = 0; t < numTriangles; t++)
            for (int k = 0; k < 3; k++)
                mesh.fan[fill[mesh.triangles[3 * t + k]]++] = t;
        mesh.current = mesh.reference;
        meshes.push_back(mesh);
        updateMeshElements(meshes.back(), 0.0);
    }
    torques.assign(numParticles, Vec3());
    wallCount.assign(numParticles, 0);
    wallCountTrial.assign(numParticles, 0);
    wallHistory.assign(numParticles * MaxWallContacts, WallHistory());
    wallHistoryTrial.assign(numParticles * MaxWallContacts, WallHistory());
    listsBuilt = false;
    stats = DemContactStatistics();
}

// ---------------------------------------------------------------- meshes

double ReferenceDemEngine::meshAngle(const Mesh& mesh) const {
    return mesh.angleBase + (double) mesh.stepsSinceBase * mesh.omegaBase * mesh.dtBase;
}

double ReferenceDemEngine::getMeshAngle(int m) const {
    if (m < 0 || m >= (int) meshes.size())
        throw OpenMMException("DemIntegrator: mesh index out of range: " + std::to_string(m));
    return meshAngle(meshes[m]);
}

void ReferenceDemEngine::setMeshAngle(int m, double angle) {
    if (m < 0 || m >= (int) meshes.size())
        throw OpenMMException("DemIntegrator: mesh index out of range: " + std::to_string(m));
    if (!meshes[m].rotating && angle != 0.0)
        throw OpenMMException("DemIntegrator: mesh " + std::to_string(m) + " does not rotate; its angle is always 0");
    meshes[m].angleBase = angle;
    meshes[m].stepsSinceBase = 0;
}

Vec3 ReferenceDemEngine::meshAngularVelocity(const Mesh& mesh, const std::map<std::string, double>& parameters) const {
    if (!mesh.rotating)
        return Vec3();
    double rpm = parameters.at(mesh.rpmParameter);
    // rad/ps; the package's positive sense is a left-handed turn about the axis.
    return mesh.axis * (-2.0 * M_PI * rpm / 60.0 * 1e-12);
}

void ReferenceDemEngine::advanceMeshAngles(const std::map<std::string, double>& parameters, double dt) {
    for (Mesh& mesh : meshes) {
        if (!mesh.rotating)
            continue;
        double omega = 2.0 * M_PI * parameters.at(mesh.rpmParameter) / 60.0 * 1e-12;
        if (omega != mesh.omegaBase || dt != mesh.dtBase) {
            mesh.angleBase = meshAngle(mesh);
            mesh.stepsSinceBase = 0;
            mesh.omegaBase = omega;
            mesh.dtBase = dt;
        }
        mesh.stepsSinceBase++;
    }
}

void ReferenceDemEngine::updateMeshElements(Mesh& mesh, double angle) {
    if (mesh.elementsValid && angle == mesh.elementsAngle)
        return;
    if (mesh.rotating)
        for (size_t v = 0; v < mesh.reference.size(); v++)
            mesh.current[v] = rotatePoint(mesh.reference[v], mesh.origin, mesh.axis, angle);
    int numTriangles = (int) mesh.triangles.size() / 3;
    mesh.elements.resize(numTriangles);
    for (int t = 0; t < numTriangles; t++)
        mesh.elements[t] = makeElement(mesh.current[mesh.triangles[3 * t]], mesh.current[mesh.triangles[3 * t + 1]],
                                       mesh.current[mesh.triangles[3 * t + 2]]);
    mesh.elementsAngle = angle;
    mesh.elementsValid = true;
}

// ---------------------------------------------------------------- neighbour lists

bool ReferenceDemEngine::needsRebuild(const std::vector<Vec3>& x) const {
    if (!listsBuilt)
        return true;
    double maxDisp2 = 0.0;
    for (int i = 0; i < numParticles; i++) {
        Vec3 d = x[i] - positionsAtBuild[i];
        double d2 = d.dot(d);
        if (!(d2 <= maxDisp2))
            maxDisp2 = d2;  // also catches NaN, which the caller reports
    }
    if (!std::isfinite(maxDisp2))
        return true;
    double maxDisp = std::sqrt(maxDisp2);
    if (2.0 * maxDisp >= skin)
        return true;
    for (const Mesh& mesh : meshes) {
        if (!mesh.rotating)
            continue;
        double dTheta = std::fabs(meshAngle(mesh) - mesh.angleAtBuild);
        double nodeTravel = (dTheta >= M_PI ? 2.0 : 2.0 * std::sin(0.5 * dTheta)) * mesh.maxAxisDistance;
        if (maxDisp + nodeTravel >= skin)
            return true;
    }
    return false;
}

void ReferenceDemEngine::buildNeighborLists(const std::vector<Vec3>& x) {
    for (int i = 0; i < numParticles; i++)
        if (!std::isfinite(x[i].dot(x[i])))
            throw OpenMMException("DemForce: particle " + std::to_string(i) +
                                  " has a non-finite position (the simulation became unstable: reduce the time step)");
    double cutoff = neighborListFactor * 2.0 * maxRadius;
    skin = cutoff - 2.0 * maxRadius;

    // Sort particles by cell, then look for neighbours in the 27 cells around each one.
    std::vector<std::pair<CellKey, int>> sorted(numParticles);
    std::vector<std::int64_t> cells(3 * numParticles);
    for (int i = 0; i < numParticles; i++) {
        cellOf(x[i], cutoff, &cells[3 * i]);
        sorted[i] = {keyOf(cells[3 * i], cells[3 * i + 1], cells[3 * i + 2]), i};
    }
    std::sort(sorted.begin(), sorted.end());
    std::vector<int> newStart(numParticles + 1, 0), newIndex;
    std::vector<int> found;
    double cutoff2 = cutoff * cutoff;
    for (int i = 0; i < numParticles; i++) {
        found.clear();
        const std::int64_t* c = &cells[3 * i];
        for (int dx = -1; dx <= 1; dx++)
            for (int dy = -1; dy <= 1; dy++)
                for (int dz = -1; dz <= 1; dz++) {
                    CellKey key = keyOf(c[0] + dx, c[1] + dy, c[2] + dz);
                    auto it = std::lower_bound(sorted.begin(), sorted.end(), std::make_pair(key, -1));
                    for (; it != sorted.end() && it->first == key; ++it) {
                        int j = it->second;
                        if (j <= i)
                            continue;
                        Vec3 d = x[i] - x[j];
                        double reach = radius[i] + radius[j] + skin;
                        if (d.dot(d) < std::min(cutoff2, reach * reach))
                            found.push_back(j);
                    }
                }
        std::sort(found.begin(), found.end());
        newIndex.insert(newIndex.end(), found.begin(), found.end());
        newStart[i + 1] = (int) newIndex.size();
    }
    // Carry the committed tangential springs over to the new list.
    std::vector<Vec3> newXi(newIndex.size());
    std::vector<char> newActive(newIndex.size(), 0);
    if (listsBuilt && anyFriction)
        for (int i = 0; i < numParticles; i++) {
            int a = pairStart[i], aEnd = pairStart[i + 1];
            for (int b = newStart[i]; b < newStart[i + 1]; b++) {
                while (a < aEnd && pairIndex[a] < newIndex[b])
                    a++;
                if (a < aEnd && pairIndex[a] == newIndex[b]) {
                    newXi[b] = pairXi[a];
                    newActive[b] = pairActive[a];
                }
            }
        }
    pairStart.swap(newStart);
    pairIndex.swap(newIndex);
    pairXi.swap(newXi);
    pairActive.swap(newActive);
    pairXiTrial.assign(pairIndex.size(), Vec3());
    pairActiveTrial.assign(pairIndex.size(), 0);

    // Wall candidates: triangles within radius + skin of each particle, found through the same cells.
    wallStart.assign(numParticles + 1, 0);
    wallCandidates.clear();
    if (!meshes.empty()) {
        std::vector<std::pair<CellKey, int>> cellTriangles;  // (cell, packed mesh/triangle)
        std::vector<int> packed, largeTriangles;
        for (size_t m = 0; m < meshes.size(); m++) {
            Mesh& mesh = meshes[m];
            updateMeshElements(mesh, meshAngle(mesh));
            mesh.angleAtBuild = meshAngle(mesh);
            for (size_t t = 0; t < mesh.elements.size(); t++) {
                const Element& e = mesh.elements[t];
                Vec3 lo = e.node[0], hi = e.node[0];
                for (int k = 1; k < 3; k++)
                    for (int d = 0; d < 3; d++) {
                        lo[d] = std::min(lo[d], e.node[k][d]);
                        hi[d] = std::max(hi[d], e.node[k][d]);
                    }
                double pad = maxRadius + skin;
                std::int64_t cl[3], ch[3];
                cellOf(lo - Vec3(pad, pad, pad), cutoff, cl);
                cellOf(hi + Vec3(pad, pad, pad), cutoff, ch);
                int id = (int) packed.size() / 2;
                packed.push_back((int) m);
                packed.push_back((int) t);
                double span = double(ch[0] - cl[0] + 1) * double(ch[1] - cl[1] + 1) * double(ch[2] - cl[2] + 1);
                if (span > 4096.0) {
                    // A triangle much larger than a cell is tested against every particle instead.
                    largeTriangles.push_back(id);
                    continue;
                }
                for (std::int64_t ix = cl[0]; ix <= ch[0]; ix++)
                    for (std::int64_t iy = cl[1]; iy <= ch[1]; iy++)
                        for (std::int64_t iz = cl[2]; iz <= ch[2]; iz++)
                            cellTriangles.push_back({keyOf(ix, iy, iz), id});
            }
        }
        std::sort(cellTriangles.begin(), cellTriangles.end());
        for (int i = 0; i < numParticles; i++) {
            const std::int64_t* c = &cells[3 * i];
            CellKey key = keyOf(c[0], c[1], c[2]);
            double reach = radius[i] + skin;
            found.clear();
            auto it = std::lower_bound(cellTriangles.begin(), cellTriangles.end(), std::make_pair(key, -1));
            for (; it != cellTriangles.end() && it->first == key; ++it)
                found.push_back(it->second);
            found.insert(found.end(), largeTriangles.begin(), largeTriangles.end());
            std::sort(found.begin(), found.end());
            for (int id : found) {
                int m = packed[2 * id], t = packed[2 * id + 1];
                if (closestDistanceSquared(meshes[m].elements[t], x[i]) < reach * reach) {
                    wallCandidates.push_back(m);
                    wallCandidates.push_back(t);
                }
            }
            wallStart[i + 1] = (int) wallCandidates.size() / 2;
        }
    }
    positionsAtBuild = x;
    listsBuilt = true;
    stats.neighborListBuilds++;
}

// ---------------------------------------------------------------- evaluation

double ReferenceDemEngine::compute(const std::vector<Vec3>& x, const std::vector<Vec3>& v, std::vector<Vec3>& forces,
                                   const std::map<std::string, double>& parameters) {
    for (Mesh& mesh : meshes)
        updateMeshElements(mesh, meshAngle(mesh));
    if (needsRebuild(x))
        buildNeighborLists(x);
    std::fill(torques.begin(), torques.end(), Vec3());
    stats.pairContacts = stats.wallFaceContacts = stats.wallEdgeContacts = stats.wallVertexContacts = 0;
    stats.maxOverlap = 0.0;
    const std::vector<Vec3>& vDamp = dampingVelocities != nullptr ? *dampingVelocities : v;
    const std::vector<Vec3>* wDamp = dampingSpins != nullptr ? dampingSpins : spins;
    double energy = computePairs(x, v, vDamp, spins, wDamp, forces);
    if (!meshes.empty())
        energy += computeWalls(x, v, vDamp, spins, wDamp, forces, parameters);
    return energy;
}

double ReferenceDemEngine::computePairs(const std::vector<Vec3>& x, const std::vector<Vec3>& vHist,
                                        const std::vector<Vec3>& vDamp, const std::vector<Vec3>* wHist,
                                        const std::vector<Vec3>* wDamp, std::vector<Vec3>& forces) {
    double energy = 0.0;
    ContactParameters p;
    p.stiffness = stiffness;
    p.tangentialStiffness = tangentialStiffness;
    p.tangentialDampingRatio = tangentialDampingRatio;
    p.includeNormalSpring = includeNormalSpring;
    for (int i = 0; i < numParticles; i++)
        for (int e = pairStart[i]; e < pairStart[i + 1]; e++) {
            int j = pairIndex[e];
            Vec3 dx = x[i] - x[j];
            double d2 = dx.dot(dx);
            double sumR = radius[i] + radius[j];
            if (d2 >= sumR * sumR) {
                pairActiveTrial[e] = 0;
                pairXiTrial[e] = Vec3();
                continue;
            }
            double d = std::sqrt(d2);
            ContactState s;
            s.normal = dx / d;
            s.overlap = sumR - d;
            s.armI = contactPlaneDistance(d, radius[i], radius[j]);
            s.armJ = d - s.armI;
            s.effectiveMass = mass[i] * mass[j] / (mass[i] + mass[j]);
            s.rollingInverseInertia = 1.0 / inertia[i] + 1.0 / inertia[j];
            const Vec3& n = s.normal;
            s.historyVelocity = vHist[i] - vHist[j];
            s.dampingVelocity = vDamp[i] - vDamp[j];
            s.relativeSpin = Vec3();
            if (wHist != nullptr) {
                const Vec3 &wi = (*wHist)[i], &wj = (*wHist)[j];
                s.historyVelocity += wi.cross(n * (-s.armI)) - wj.cross(n * s.armJ);
            }
            if (wDamp != nullptr) {
                const Vec3 &wi = (*wDamp)[i], &wj = (*wDamp)[j];
                s.dampingVelocity += wi.cross(n * (-s.armI)) - wj.cross(n * s.armJ);
                s.relativeSpin = wi - wj;
            }
            const PairMaterial& pm = pairMaterial(material[i], material[j]);
            p.zeta = pm.zeta;
            p.friction = pm.friction;
            if (pm.rollingFriction > 0.0)
                p.rollingArm = pm.rollingFriction * (rollingModel == DemForce::RollingContactCircle
                                                         ? contactCircleRadius(d, radius[i], radius[j])
                                                         : radius[i] * radius[j] / sumR);
            else
                p.rollingArm = 0.0;
            Vec3 xi = pairActive[e] ? pairXi[e] : Vec3();
            ContactResult r = evaluateContact(p, s, xi, historyDt, guardDt);
            pairXiTrial[e] = xi;
            pairActiveTrial[e] = 1;
            forces[i] += r.forceOnI;
            forces[j] -= r.forceOnI;
            torques[i] += r.torqueOnI;
            torques[j] += r.torqueOnJ;
            energy += r.energy;
            stats.pairContacts++;
            stats.maxOverlap = std::max(stats.maxOverlap, s.overlap);
        }
    return energy;
}

void ReferenceDemEngine::findWallContacts(int i, const Vec3& x, std::vector<WallCandidate>& found) {
    found.clear();
    double r = radius[i], r2 = r * r;
    // Two distances closer than this count as equal (round-off), and two contact points closer than
    // sqrt of it as one point.
    double tol2 = 1e-14 * r2;
    size_t dropped = 0;
    for (int c = wallStart[i]; c < wallStart[i + 1]; c++) {
        int m = wallCandidates[2 * c], t = wallCandidates[2 * c + 1];
        const Mesh& mesh = meshes[m];
        const Element& e = mesh.elements[t];
        // Planar penetration test of the finite wall method.
        if (std::fabs(planeDistance(e, x)) >= r)
            continue;
        int feature;
        Vec3 q = closestPoint(e, x, feature);
        Vec3 dq = x - q;
        double D = dq.dot(dq);
        if (D >= r2)
            continue;
        // An edge or vertex contact is only real if no element sharing that edge or vertex is strictly
        // closer: then the sphere touches the mesh there, not a seam between two elements.
        bool closerNeighbor = false, parallel = false;
        if (isEdge(feature)) {
            int other = mesh.edgeNeighbor[3 * t + (feature - Edge0)];
            if (other >= 0 && closestDistanceSquared(mesh.elements[other], x) < D - tol2) {
                closerNeighbor = true;
                parallel = std::fabs(mesh.elements[other].normal.dot(e.normal)) > ParallelCosine;
            }
        }
        else if (isVertex(feature)) {
            int vertex = mesh.triangles[3 * t + (feature - Vertex0)];
            for (int f = mesh.fanStart[vertex]; f < mesh.fanStart[vertex + 1] && !closerNeighbor; f++)
                if (mesh.fan[f] != t && closestDistanceSquared(mesh.elements[mesh.fan[f]], x) < D - tol2) {
                    closerNeighbor = true;
                    parallel = std::fabs(mesh.elements[mesh.fan[f]].normal.dot(e.normal)) > ParallelCosine;
                }
        }
        if (closerNeighbor) {
            if (parallel)
                dropped++;  // the same contact seen through a connected parallel element
            continue;
        }
        // The same contact point found through two connected elements: keep the closer one.
        bool merged = false;
        for (WallCandidate& w : found)
            if (w.mesh == m) {
                Vec3 dp = w.point - q;
                if (dp.dot(dp) <= tol2) {
                    // the same point through two elements that share it (an edge or a vertex)
                    if (std::fabs(meshes[m].elements[w.triangle].normal.dot(e.normal)) > ParallelCosine)
                        dropped++;
                    if (D < w.distance2 || (D == w.distance2 && t < w.triangle))
                        w = {m, t, feature, q, D};
                    merged = true;
                    break;
                }
            }
        if (!merged)
            found.push_back({m, t, feature, q, D});
    }
    if (historyDt > 0.0)
        stats.duplicateWallContactsRemoved += (long long) dropped;
}

double ReferenceDemEngine::computeWalls(const std::vector<Vec3>& x, const std::vector<Vec3>& vHist,
                                        const std::vector<Vec3>& vDamp, const std::vector<Vec3>* wHist,
                                        const std::vector<Vec3>* wDamp, std::vector<Vec3>& forces,
                                        const std::map<std::string, double>& parameters) {
    double energy = 0.0;
    std::vector<Vec3> meshOmega(meshes.size());
    for (size_t m = 0; m < meshes.size(); m++)
        meshOmega[m] = meshAngularVelocity(meshes[m], parameters);
    ContactParameters p;
    p.tangentialDampingRatio = tangentialDampingRatio;
    p.includeNormalSpring = true;
    for (int i = 0; i < numParticles; i++) {
        wallCountTrial[i] = 0;
        if (wallStart[i] == wallStart[i + 1])
            continue;
        findWallContacts(i, x[i], scratch);
        WallHistory* oldHistory = &wallHistory[i * MaxWallContacts];
        WallHistory* newHistory = &wallHistoryTrial[i * MaxWallContacts];
        bool used[MaxWallContacts] = {false};
        for (const WallCandidate& w : scratch) {
            const Mesh& mesh = meshes[w.mesh];
            const Element& e = mesh.elements[w.triangle];
            double dist = std::sqrt(w.distance2);
            ContactState s;
            s.normal = dist > 0.0 ? (x[i] - w.point) / dist : e.normal;
            s.overlap = radius[i] - dist;
            s.armI = dist;
            s.armJ = 0.0;
            s.effectiveMass = mass[i];
            s.rollingInverseInertia = 1.0 / inertia[i];
            const Vec3& n = s.normal;
            Vec3 wallVelocity;
            if (mesh.rotating) {
                Vec3 at = wallVelocityAtContactPoint ? w.point : e.reference;
                wallVelocity = meshOmega[w.mesh].cross(at - mesh.origin);
            }
            s.historyVelocity = vHist[i] - wallVelocity;
            s.dampingVelocity = vDamp[i] - wallVelocity;
            s.relativeSpin = Vec3();
            if (wHist != nullptr)
                s.historyVelocity += (*wHist)[i].cross(n * (-s.armI));
            if (wDamp != nullptr) {
                s.dampingVelocity += (*wDamp)[i].cross(n * (-s.armI));
                s.relativeSpin = (*wDamp)[i] - meshOmega[w.mesh];
            }
            const PairMaterial& pm = pairMaterial(material[i], mesh.material);
            p.stiffness = mesh.stiffness;
            p.tangentialStiffness = tangentialStiffness * (mesh.stiffness / stiffness);
            p.zeta = pm.zeta;
            p.friction = pm.friction;
            if (pm.rollingFriction > 0.0)
                p.rollingArm = pm.rollingFriction * (rollingModel == DemForce::RollingContactCircle
                                                         ? std::sqrt(std::max(radius[i] * radius[i] - dist * dist, 0.0))
                                                         : radius[i]);
            else
                p.rollingArm = 0.0;
            // History: the same element, else the committed contact of this mesh whose normal is closest
            // (a sphere rolling onto the next element of a surface keeps its spring).
            Vec3 xi;
            int match = -1;
            double best = 0.8;
            for (int k = 0; k < wallCount[i]; k++)
                if (!used[k] && oldHistory[k].mesh == w.mesh) {
                    double score = oldHistory[k].triangle == w.triangle ? 2.0 : oldHistory[k].normal.dot(n);
                    if (score > best) {
                        best = score;
                        match = k;
                    }
                }
            if (match >= 0) {
                used[match] = true;
                xi = oldHistory[match].xi;
            }
            ContactResult r = evaluateContact(p, s, xi, historyDt, guardDt);
            if (wallCountTrial[i] < MaxWallContacts)
                newHistory[wallCountTrial[i]++] = {w.mesh, w.triangle, n, xi};
            forces[i] += r.forceOnI;
            torques[i] += r.torqueOnI;
            energy += 0.5 * mesh.stiffness * s.overlap * s.overlap;
            if (w.feature == Face)
                stats.wallFaceContacts++;
            else if (isEdge(w.feature))
                stats.wallEdgeContacts++;
            else
                stats.wallVertexContacts++;
            stats.maxOverlap = std::max(stats.maxOverlap, s.overlap);
        }
    }
    return energy;
}

void ReferenceDemEngine::commitHistory() {
    if (!listsBuilt)
        return;
    pairXi.swap(pairXiTrial);
    pairActive.swap(pairActiveTrial);
    wallHistory.swap(wallHistoryTrial);
    wallCount.swap(wallCountTrial);
    // Pairs whose spheres no longer touch are not evaluated again until they do: clear them now, so the
    // trial buffers need no copy.
    pairXiTrial.assign(pairXi.size(), Vec3());
    pairActiveTrial.assign(pairActive.size(), 0);
    std::fill(wallCountTrial.begin(), wallCountTrial.end(), 0);
}

// ---------------------------------------------------------------- checkpoints

void ReferenceDemEngine::writeCheckpoint(std::ostream& out) const {
    writeValue(out, CheckpointMagic);
    writeValue(out, numParticles);
    std::uint64_t numMeshes = meshes.size();
    writeValue(out, numMeshes);
    for (const Mesh& mesh : meshes) {
        writeValue(out, mesh.angleBase);
        writeValue(out, mesh.omegaBase);
        writeValue(out, mesh.dtBase);
        writeValue(out, mesh.stepsSinceBase);
        writeValue(out, mesh.angleAtBuild);
    }
    char built = listsBuilt;
    writeValue(out, built);
    writeValue(out, skin);
    writeVector(out, positionsAtBuild);
    writeVector(out, pairStart);
    writeVector(out, pairIndex);
    writeVector(out, pairXi);
    writeVector(out, pairActive);
    writeVector(out, wallStart);
    writeVector(out, wallCandidates);
    writeVector(out, wallCount);
    writeVector(out, wallHistory);
    writeValue(out, stats.duplicateWallContactsRemoved);
    writeValue(out, stats.neighborListBuilds);
}

void ReferenceDemEngine::readCheckpoint(std::istream& in) {
    std::uint32_t magic;
    int n;
    std::uint64_t numMeshes;
    readValue(in, magic);
    readValue(in, n);
    readValue(in, numMeshes);
    if (!in || magic != CheckpointMagic || n != numParticles || numMeshes != meshes.size())
        throw OpenMMException("DemForce checkpoint does not match this System (particles or meshes differ)");
    for (Mesh& mesh : meshes) {
        readValue(in, mesh.angleBase);
        readValue(in, mesh.omegaBase);
        readValue(in, mesh.dtBase);
        readValue(in, mesh.stepsSinceBase);
        readValue(in, mesh.angleAtBuild);
        mesh.elementsValid = false;
    }
    char built;
    readValue(in, built);
    listsBuilt = built;
    readValue(in, skin);
    readVector(in, positionsAtBuild);
    readVector(in, pairStart);
    readVector(in, pairIndex);
    readVector(in, pairXi);
    readVector(in, pairActive);
    readVector(in, wallStart);
    readVector(in, wallCandidates);
    readVector(in, wallCount);
    readVector(in, wallHistory);
    readValue(in, stats.duplicateWallContactsRemoved);
    readValue(in, stats.neighborListBuilds);
    if (!in)
        throw OpenMMException("DemForce checkpoint is truncated");
    pairXiTrial.assign(pairXi.size(), Vec3());
    pairActiveTrial.assign(pairActive.size(), 0);
    wallCountTrial.assign(numParticles, 0);
    wallHistoryTrial.assign(numParticles * MaxWallContacts, WallHistory());
}
