#include "DemEngine.h"
#include "DemParallel.h"
#include "openmm/OpenMMException.h"
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <istream>
#include <ostream>
#include <string>
#include <utility>

using namespace OpenMMDem;
using namespace OpenMM;
using namespace OpenMMDem::ContactLaws;
using namespace OpenMMDem::TriangleGeometry;

namespace {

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

const std::uint32_t CheckpointMagic = 0x44454d33;  // "DEM3"

/** The four characters of a checkpoint format tag, most significant first ("DEM3"). */
std::string formatName(std::uint32_t magic) {
    std::string name;
    for (int shift = 24; shift >= 0; shift -= 8) {
        char c = (char) ((magic >> shift) & 0xff);
        name += std::isprint((unsigned char) c) ? c : '?';
    }
    return name;
}

// Elements whose normals differ by less than about 0.1 degree count as parallel.
const double ParallelCosine = 1.0 - 1.5e-7;

double now() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

/** Insertion sort of a short list (neighbours of one particle): cheaper than std::sort at this size. */
void sortShort(int* a, int n) {
    for (int k = 1; k < n; k++) {
        int v = a[k], m = k - 1;
        while (m >= 0 && a[m] > v) {
            a[m + 1] = a[m];
            m--;
        }
        a[m + 1] = v;
    }
}

} // namespace

DemEngine::~DemEngine() {
    if (!profile.enabled || profile.evaluations == 0)
        return;
    std::ofstream out(profile.path, std::ios::app);
    out << "{\"particles\": " << numParticles << ", \"threads\": " << threadCount()
        << ", \"evaluations\": " << profile.evaluations << ", \"builds\": " << profile.builds
        << ", \"total_s\": " << profile.total << ", \"check_s\": " << profile.check
        << ", \"build_s\": " << profile.build << ", \"pairs_s\": " << profile.pairs
        << ", \"walls_s\": " << profile.walls << ", \"first_s\": " << profile.first << "}\n";
}

int DemEngine::threadCount() const {
    return numThreadsOf(pool);
}

void DemEngine::setThreadCount(int threads) {
    if (threads < 1)
        threads = 1;
    if (threads != threadCount() || perThread.size() != (size_t) threads) {
        ownedThreads.reset(threads > 1 ? new DemThreads(threads) : nullptr);
        pool = ownedThreads.get();
    }
    int T = threadCount();
    perThread.resize(T);
    for (int t = 0; t < T; t++) {
        perThread[t].force.assign(t == 0 ? 0 : numParticles, Vec3());
        perThread[t].torque.assign(t == 0 ? 0 : numParticles, Vec3());
        perThread[t].touched.assign(t == 0 ? 0 : numParticles, 0);
    }
    if (listsBuilt)
        setPartitions();
}

void DemEngine::setPartitions() {
    // Pair phase: blocks of about equal numbers of list entries.  Wall phase: each particle costs the
    // reduction of the per-thread buffers plus its candidate triangles.
    int T = threadCount();
    wallWeight.resize(numParticles + 1);
    for (int i = 0; i <= numParticles; i++)
        wallWeight[i] = (long long) i + 8LL * wallStart[i];
    // Many more blocks than threads, dealt out in turn: the work per particle varies through the bed (the
    // particles at the bottom touch more neighbours and walls than the loose ones above), and particle
    // numbers follow the fill, layer by layer, so one contiguous block per thread would be unbalanced.
    const int blocks = T == 1 ? 1 : BlocksPerThread * T;
    splitByWeight(pairStart, numParticles, blocks, pairSplit);
    splitByWeight(wallWeight, numParticles, blocks, wallSplit);
}

void DemEngine::resetScratch(ThreadScratch& s) const {
    s.energy = 0.0;
    s.wallEnergy = 0.0;
    s.pairContacts = s.face = s.edge = s.vertex = 0;
    s.dropped = 0;
    s.maxOverlap = 0.0;
}

void DemEngine::initialize(const System& system, const DemForce& force) {
    numParticles = force.getNumParticles();
    numMaterials = force.getNumMaterials();
    radius.resize(numParticles);
    mass.resize(numParticles);
    inertia.resize(numParticles);
    inverseInertia.resize(numParticles);
    material.resize(numParticles);
    maxRadius = 0.0;
    for (int i = 0; i < numParticles; i++) {
        force.getParticleParameters(i, radius[i], material[i]);
        mass[i] = system.getParticleMass(i);
        inertia[i] = 0.4 * mass[i] * radius[i] * radius[i];
        inverseInertia[i] = 1.0 / inertia[i];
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
        meshes.push_back(mesh);
        updateMeshElements(meshes.back(), 0.0);
    }
    ownTorques.assign(numParticles, Vec3());
    lastTorques = &ownTorques;
    wallCount.assign(numParticles, 0);
    wallCountTrial.assign(numParticles, 0);
    // Model only what the scene needs: wall springs exist only where walls and friction do, and only for
    // the particles near a wall (slots given at each list build).
    keepWallHistory = anyFriction && !meshes.empty();
    wallSlot.assign(numParticles, -1);
    wallHistory.clear();
    wallHistoryTrial.clear();
    listsBuilt = false;
    stats = DemContactStatistics();
    const char* path = std::getenv("OPENMMDEM_PROFILE");
    profile = Profile();
    if (path != nullptr && path[0] != 0) {
        profile.enabled = true;
        profile.path = path;
    }
    setThreadCount(threadCount());
}

// ---------------------------------------------------------------- meshes

double DemEngine::meshAngle(const Mesh& mesh) const {
    return mesh.angleBase + (double) mesh.stepsSinceBase * mesh.omegaBase * mesh.dtBase;
}

double DemEngine::getMeshAngle(int m) const {
    if (m < 0 || m >= (int) meshes.size())
        throw OpenMMException("DemIntegrator: mesh index out of range: " + std::to_string(m));
    return meshAngle(meshes[m]);
}

void DemEngine::setMeshAngle(int m, double angle) {
    if (m < 0 || m >= (int) meshes.size())
        throw OpenMMException("DemIntegrator: mesh index out of range: " + std::to_string(m));
    if (!meshes[m].rotating && angle != 0.0)
        throw OpenMMException("DemIntegrator: mesh " + std::to_string(m) + " does not rotate; its angle is always 0");
    meshes[m].angleBase = angle;
    meshes[m].stepsSinceBase = 0;
}

Vec3 DemEngine::meshAngularVelocity(const Mesh& mesh, const std::map<std::string, double>& parameters) const {
    if (!mesh.rotating)
        return Vec3();
    double rpm = parameters.at(mesh.rpmParameter);
    // rad/ps; the package's positive sense is a left-handed turn about the axis.
    return mesh.axis * (-2.0 * M_PI * rpm / 60.0 * 1e-12);
}

void DemEngine::advanceMeshAngles(const std::map<std::string, double>& parameters, double dt) {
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

void DemEngine::updateMeshElements(Mesh& mesh, double angle) {
    if (prepareMeshElements(mesh, angle)) {
        rotateMeshElements(mesh, angle, 0, (int) mesh.elements.size());
        mesh.elementsAngle = angle;
        mesh.elementsValid = true;
    }
}

bool DemEngine::prepareMeshElements(Mesh& mesh, double angle) {
    if (mesh.elementsValid && angle == mesh.elementsAngle)
        return false;
    int numTriangles = (int) mesh.triangles.size() / 3;
    if (mesh.referenceElements.empty()) {
        mesh.referenceElements.resize(numTriangles);
        for (int t = 0; t < numTriangles; t++)
            mesh.referenceElements[t] = makeElement(mesh.reference[mesh.triangles[3 * t]], mesh.reference[mesh.triangles[3 * t + 1]],
                                                    mesh.reference[mesh.triangles[3 * t + 2]]);
    }
    if (!mesh.rotating || angle == 0.0) {
        mesh.elements = mesh.referenceElements;
        mesh.elementsAngle = angle;
        mesh.elementsValid = true;
        return false;
    }
    mesh.elements.resize(numTriangles);
    return true;
}

void DemEngine::rotateMeshElements(Mesh& mesh, double angle, int begin, int end) const {
    // Rotate the element vectors of angle 0 about the axis (the package's sense: +x towards +z for +y):
    // the same elements as building them from rotated nodes up to round-off, without a square root or a
    // division, and always from the reference, so nothing drifts.
    const Vec3 o = mesh.origin, a = mesh.axis;
    const double c = std::cos(angle), s = -std::sin(angle);
    auto direction = [&](const Vec3& d) { return d * c + a.cross(d) * s + a * (a.dot(d) * (1.0 - c)); };
    for (int t = begin; t < end; t++) {
        const Element& r = mesh.referenceElements[t];
        Element& e = mesh.elements[t];
        for (int k = 0; k < 3; k++) {
            e.node[k] = o + direction(r.node[k] - o);
            e.side[k] = direction(r.side[k]);
            e.edgeNormal[k] = direction(r.edgeNormal[k]);
        }
        e.normal = direction(r.normal);
        e.reference = o + direction(r.reference - o);
    }
}

// ---------------------------------------------------------------- neighbour lists

double DemEngine::gatherRowPositions(const std::vector<Vec3>& x, int begin, int end) {
    // The positions along the rows of the pair list, and how far each particle has moved since the
    // build (whose positions are kept in row order for this): one pass over the particles for both.
    double maxDisp2 = 0.0;
    bool finite = true;
    const Vec3* __restrict p = x.data();
    const Vec3* __restrict q = positionsAtBuild.data();
    const int* __restrict particle = pairRowParticle.data();
    Vec3* __restrict out = rowPositions.data();
    // The reads of x follow the particle numbers of the rows, at random once a bed is well mixed: ask for
    // them well ahead, as the hardware cannot guess them.
    constexpr int Ahead = 16;
    for (int row = begin; row < end; row++) {
        if (row + Ahead < end)
            __builtin_prefetch(&p[particle[row + Ahead]]);
        const Vec3 xi = p[particle[row]];
        out[row] = xi;
        double dx = xi[0] - q[row][0], dy = xi[1] - q[row][1], dz = xi[2] - q[row][2];
        double d2 = dx * dx + dy * dy + dz * dz;
        maxDisp2 = std::max(maxDisp2, d2);
        finite &= std::isfinite(d2);
    }
    return finite ? maxDisp2 : INFINITY;  // a NaN forces a rebuild, which names the particle
}

bool DemEngine::displacementNeedsRebuild(double maxDisp2) const {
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

template <class Collect>
void DemEngine::buildPerParticleLists(Collect collect, std::vector<int>& start, std::vector<int>& entries) {
    // Blocks of items (particles, or rows of the pair list) in parallel, joined in order: the lists are
    // the same for any number of threads.  collect(k, scratch) appends item k's entries and returns how many.
    const int T = threadCount();
    runOnThreads(pool, [&](int t) {
        ThreadScratch& s = perThread[t];
        int begin, end;
        blockOf(numParticles, t, T, begin, end);
        s.entries.clear();
        s.counts.resize(end - begin);
        for (int i = begin; i < end; i++)
            s.counts[i - begin] = collect(i, s);
    });
    start.assign(numParticles + 1, 0);
    entries.clear();
    for (int t = 0; t < T; t++) {
        int begin, end;
        blockOf(numParticles, t, T, begin, end);
        for (int i = begin; i < end; i++)
            start[i + 1] = start[i] + perThread[t].counts[i - begin];
        entries.insert(entries.end(), perThread[t].entries.begin(), perThread[t].entries.end());
    }
}

void DemEngine::buildNeighborLists(const std::vector<Vec3>& x) {
    for (int i = 0; i < numParticles; i++)
        if (!std::isfinite(x[i].dot(x[i])))
            throw OpenMMException("DemForce: particle " + std::to_string(i) +
                                  " has a non-finite position (the simulation became unstable: reduce the time step)");
    const int T = threadCount();
    double cutoff = neighborListFactor * 2.0 * maxRadius;
    skin = cutoff - 2.0 * maxRadius;

    // Particles in a dense cell grid; neighbours are in the 27 cells around each one, read in cell order.
    grid.build(x, cutoff);
    const double cutoff2 = cutoff * cutoff;
    // The rows of the pair list (one per particle, its neighbours j > i) go in cell order, so that the
    // pair loop walks through space: the neighbours of one row are mostly those of the last one, still in
    // cache, and each thread's blocks of rows are compact regions.
    // An entry holds the row of its neighbour j, not j itself: the pair loop's first pass reads positions
    // gathered in row order (rowPositions), so the neighbours' positions lie together in memory too.
    newRowParticle = grid.sortedParticles;
    newRowOf.resize(numParticles);
    for (int row = 0; row < numParticles; row++)
        newRowOf[newRowParticle[row]] = row;
    buildPerParticleLists([&](int row, ThreadScratch& s) {
        const int i = newRowParticle[row];
        s.found.clear();
        int c[3];
        grid.coordinates(x[i], c);
        const Vec3 xi = x[i];
        const double ri = radius[i];
        const int* __restrict start = grid.cellStart.data();
        const int* __restrict ids = grid.sortedParticles.data();
        const Vec3* __restrict xs = grid.sortedPositions.data();
        for (int ix = std::max(c[0] - 1, 0); ix <= std::min(c[0] + 1, grid.dims[0] - 1); ix++)
            for (int iy = std::max(c[1] - 1, 0); iy <= std::min(c[1] + 1, grid.dims[1] - 1); iy++) {
                // the cells (ix, iy, z-1 .. z+1) are consecutive
                int first = grid.index(ix, iy, std::max(c[2] - 1, 0)), last = grid.index(ix, iy, std::min(c[2] + 1, grid.dims[2] - 1));
                for (int k = start[first]; k < start[last + 1]; k++) {
                    int j = ids[k];
                    if (j <= i)
                        continue;
                    Vec3 d = xi - xs[k];
                    double reach = ri + radius[j] + skin;
                    if (d.dot(d) < std::min(cutoff2, reach * reach))
                        s.found.push_back(j);
                }
            }
        sortShort(s.found.data(), (int) s.found.size());   // by particle number, for carrying springs over
        for (int j : s.found)
            s.entries.push_back(newRowOf[j]);
        return (int) s.found.size();
    }, newStart, newIndex);
    // Carry the committed tangential springs over to the new list (a frictionless scene keeps none).
    if (anyFriction) {
        newXi.assign(newIndex.size(), Vec3());
        newActive.assign(newIndex.size(), 0);
        if (listsBuilt)
            runOnThreads(pool, [&](int t) {
                int begin, end;
                blockOf(numParticles, t, T, begin, end);
                for (int row = begin; row < end; row++) {
                    const int oldRow = pairRowOf[newRowParticle[row]];
                    int a = pairStart[oldRow], aEnd = pairStart[oldRow + 1];
                    for (int b = newStart[row]; b < newStart[row + 1]; b++) {
                        const int j = newRowParticle[newIndex[b]];
                        while (a < aEnd && pairRowParticle[pairIndex[a]] < j)
                            a++;
                        if (a < aEnd && pairRowParticle[pairIndex[a]] == j) {
                            newXi[b] = pairXi[a];
                            newActive[b] = pairActive[a];
                        }
                    }
                }
            });
        pairXi.swap(newXi);
        pairActive.swap(newActive);
    }
    else {
        pairXi.clear();
        pairActive.clear();
    }
    pairStart.swap(newStart);
    pairIndex.swap(newIndex);
    pairRowParticle.swap(newRowParticle);
    setPairRows();
    computePairDamping();

    // Wall candidates: triangles within radius + skin of each particle, found through the same cells.
    wallStart.assign(numParticles + 1, 0);
    wallCandidates.clear();
    if (!meshes.empty()) {
        // Each triangle goes into the cells that its bounding box, padded by the largest reach, overlaps
        // and that lie near its plane; a triangle spanning very many cells is tested against every
        // particle instead.  Cells list their triangles in (mesh, triangle) order, as the contact search
        // expects.
        const double pad = maxRadius + skin, slab = pad + 0.5 * std::sqrt(3.0) * grid.size;
        std::vector<int>& packed = wallBuild.packed;
        std::vector<int>& largeTriangles = wallBuild.large;
        std::vector<int>& cellTriStart = wallBuild.cellStart;
        std::vector<int>& cellTri = wallBuild.cellTriangles;
        packed.clear();
        largeTriangles.clear();
        cellTriStart.assign(grid.numCells() + 1, 0);
        auto forEachCell = [&](const Element& e, auto&& visit) {
            Vec3 lo = e.node[0], hi = e.node[0];
            for (int k = 1; k < 3; k++)
                for (int d = 0; d < 3; d++) {
                    lo[d] = std::min(lo[d], e.node[k][d]);
                    hi[d] = std::max(hi[d], e.node[k][d]);
                }
            lo -= Vec3(pad, pad, pad);
            hi += Vec3(pad, pad, pad);
            if (!grid.overlaps(lo, hi))
                return true;   // no particle can reach it
            int cl[3], ch[3];
            grid.coordinates(lo, cl);
            grid.coordinates(hi, ch);
            if (double(ch[0] - cl[0] + 1) * double(ch[1] - cl[1] + 1) * double(ch[2] - cl[2] + 1) > 4096.0)
                return false;
            for (int ix = cl[0]; ix <= ch[0]; ix++)
                for (int iy = cl[1]; iy <= ch[1]; iy++)
                    for (int iz = cl[2]; iz <= ch[2]; iz++)
                        // (a border cell of a clamped grid also holds particles outside it: no slab test there)
                        if (grid.clamped || std::fabs((grid.cellCentre(ix, iy, iz) - e.node[0]).dot(e.normal)) <= slab)
                            visit(grid.index(ix, iy, iz));
            return true;
        };
        for (size_t m = 0; m < meshes.size(); m++) {
            Mesh& mesh = meshes[m];
            updateMeshElements(mesh, meshAngle(mesh));
            mesh.angleAtBuild = meshAngle(mesh);
            for (size_t t = 0; t < mesh.elements.size(); t++) {
                int id = (int) packed.size() / 2;
                packed.push_back((int) m);
                packed.push_back((int) t);
                if (!forEachCell(mesh.elements[t], [&](int c) { cellTriStart[c + 1]++; }))
                    largeTriangles.push_back(id);
            }
        }
        for (int c = 0; c < grid.numCells(); c++)
            cellTriStart[c + 1] += cellTriStart[c];
        cellTri.resize(cellTriStart[grid.numCells()]);
        wallBuild.fill.assign(cellTriStart.begin(), cellTriStart.end() - 1);
        for (int id = 0; id < (int) packed.size() / 2; id++)
            forEachCell(meshes[packed[2 * id]].elements[packed[2 * id + 1]], [&](int c) { cellTri[wallBuild.fill[c]++] = id; });
        buildPerParticleLists([&](int i, ThreadScratch& s) {
            const int c = grid.particleCell[i];
            const double reach = radius[i] + skin;
            s.found.assign(cellTri.begin() + cellTriStart[c], cellTri.begin() + cellTriStart[c + 1]);
            if (!largeTriangles.empty()) {
                s.found.insert(s.found.end(), largeTriangles.begin(), largeTriangles.end());
                std::inplace_merge(s.found.begin(), s.found.end() - largeTriangles.size(), s.found.end());
            }
            int count = 0;
            for (int id : s.found) {
                int m = packed[2 * id], tri = packed[2 * id + 1];
                if (closestDistanceSquared(meshes[m].elements[tri], x[i]) < reach * reach) {
                    s.entries.push_back(m);
                    s.entries.push_back(tri);
                    count++;
                }
            }
            return count;
        }, wallStart, wallCandidates);
    }
    if (keepWallHistory)
        moveWallHistoryToNewSlots();
    positionsAtBuild.resize(numParticles);
    for (int row = 0; row < numParticles; row++)
        positionsAtBuild[row] = x[pairRowParticle[row]];
    listsBuilt = true;
    setPartitions();
    stats.neighborListBuilds++;
}

// ---------------------------------------------------------------- evaluation

double DemEngine::compute(const std::vector<Vec3>& x, const std::vector<Vec3>& v, std::vector<Vec3>& forces,
                          const std::map<std::string, double>& parameters, bool clearForces,
                          std::vector<Vec3>* torquesOut, bool clearTorques) {
    std::vector<Vec3>& torques = torquesOut != nullptr ? *torquesOut : ownTorques;
    if (torques.size() != (size_t) numParticles)
        throw OpenMMException("DemForce: the torque array has the wrong size");
    lastTorques = &torques;
    const bool timing = profile.enabled;
    double t0 = timing ? now() : 0.0, t1 = t0, t2 = t0, t3 = t0;
    bool rebuild = !listsBuilt;
    if (rebuild)
        buildNeighborLists(x);
    // The turning meshes' elements are turned in phase 1 below, a block of triangles per thread: done here,
    // on one thread, the impeller alone would leave the other threads idle for longer than they wait
    // spinning before they sleep, and each step would pay for waking them.
    turningMeshes.clear();
    for (size_t m = 0; m < meshes.size(); m++)
        if (prepareMeshElements(meshes[m], meshAngle(meshes[m])))
            turningMeshes.push_back((int) m);
    meshOmega.resize(meshes.size());
    for (size_t m = 0; m < meshes.size(); m++)
        meshOmega[m] = meshAngularVelocity(meshes[m], parameters);
    const std::vector<Vec3>& vDamp = dampingVelocities != nullptr ? *dampingVelocities : v;
    const std::vector<Vec3>* wDamp = dampingSpins != nullptr ? dampingSpins : spins;
    const int T = threadCount();

    // One task, three phases separated by barriers: (1) the torques and forces cleared (as asked) and the
    // largest displacement since the last build found, block by block (every thread then reaches the same
    // verdict; a rebuild leaves the task and comes back), (2) pair
    // contacts, thread 0 adding to the output arrays and the others to their own buffers, (3) per
    // particle, the other threads' pair forces added in thread order (zeroing the buffers for the next
    // evaluation), then the particle's wall contacts.  Each particle is written by one thread only in (3).
    SpinBarrier barrier(T);
    bool check = !rebuild, stale = false;
    auto task = [&](int t) {
        ThreadScratch& s = perThread[t];
        {
            for (int m : turningMeshes) {
                int begin, end;
                blockOf((int) meshes[m].elements.size(), t, T, begin, end);
                rotateMeshElements(meshes[m], meshAngle(meshes[m]), begin, end);
            }
            int begin, end;
            blockOf(numParticles, t, T, begin, end);
            if (clearTorques)
                std::fill(torques.begin() + begin, torques.begin() + end, Vec3());
            if (clearForces)
                std::fill(forces.begin() + begin, forces.begin() + end, Vec3());
            s.maxDisp2 = gatherRowPositions(x, begin, end);
            barrier.wait();
        }
        if (check) {
            double m = 0.0;
            for (int u = 0; u < T; u++)
                m = std::max(m, perThread[u].maxDisp2);
            if (displacementNeedsRebuild(m)) {
                if (t == 0)
                    stale = true;
                return;
            }
        }
        if (timing && t == 0)
            t2 = now();
        resetScratch(s);
        for (int b = t; b + 1 < (int) pairSplit.size(); b += T)
            computePairs(pairSplit[b], pairSplit[b + 1], x, v, vDamp, spins, wDamp, t == 0 ? forces.data() : s.force.data(),
                         t == 0 ? torques.data() : s.torque.data(), t == 0 ? nullptr : s.touched.data(), s);
        barrier.wait();
        if (timing && t == 0)
            t3 = now();
        for (int b = t; b + 1 < (int) wallSplit.size(); b += T) {
            const int begin = wallSplit[b], end = wallSplit[b + 1];
            // Only the particles a thread's contacts touched (a few in a loose bed): the flags are read
            // instead of the whole buffers, which would take memory bandwidth the other loops need.
            for (int u = 1; u < T; u++) {
                Vec3* f = perThread[u].force.data();
                Vec3* q = perThread[u].torque.data();
                char* touched = perThread[u].touched.data();
                for (int i = begin; i < end; i++)
                    if (touched[i]) {
                        forces[i] += f[i];
                        torques[i] += q[i];
                        f[i] = Vec3();
                        q[i] = Vec3();
                        touched[i] = 0;
                    }
            }
            if (!meshes.empty())
                computeWalls(begin, end, x, v, vDamp, spins, wDamp, forces, torques, s);
        }
    };
    runOnThreads(pool, task);
    for (int m : turningMeshes) {
        meshes[m].elementsAngle = meshAngle(meshes[m]);
        meshes[m].elementsValid = true;
    }
    turningMeshes.clear();   // the rerun after a rebuild finds them turned
    if (stale) {
        if (timing)
            t1 = now();
        buildNeighborLists(x);
        rebuild = true;
        check = false;
        runOnThreads(pool, task);
    }
    double pairEnergy = 0.0, wallEnergy = 0.0;
    stats.pairContacts = stats.wallFaceContacts = stats.wallEdgeContacts = stats.wallVertexContacts = 0;
    stats.maxOverlap = 0.0;
    for (const ThreadScratch& s : perThread) {
        pairEnergy += s.energy;
        wallEnergy += s.wallEnergy;
        stats.pairContacts += s.pairContacts;
        stats.wallFaceContacts += s.face;
        stats.wallEdgeContacts += s.edge;
        stats.wallVertexContacts += s.vertex;
        stats.maxOverlap = std::max(stats.maxOverlap, s.maxOverlap);
        if (historyDt > 0.0)
            stats.duplicateWallContactsRemoved += s.dropped;
    }
    if (timing) {
        double t4 = now();
        if (profile.first < 0.0) {
            // The first evaluation builds everything from scratch: keep it out of the means.
            profile.first = t4 - t0;
            return pairEnergy + wallEnergy;
        }
        profile.evaluations++;
        profile.builds += rebuild ? 1 : 0;
        // check: mesh update and displacement check; build: the rebuild (when one was needed)
        profile.check += (stale ? t1 : t2) - t0;
        profile.build += stale ? t2 - t1 : 0.0;
        profile.pairs += t3 - t2;
        profile.walls += t4 - t3;
        profile.total += t4 - t0;
    }
    return pairEnergy + wallEnergy;
}

void DemEngine::setPairRows() {
    pairRowOf.resize(numParticles);
    for (int row = 0; row < (int) pairRowParticle.size(); row++)
        pairRowOf[pairRowParticle[row]] = row;
    rowPositions.resize(pairRowParticle.size());
    rowRadius.resize(pairRowParticle.size());
    rowInverseInertia.resize(pairRowParticle.size());
    rowMaterial.resize(pairRowParticle.size());
    for (int row = 0; row < (int) pairRowParticle.size(); row++) {
        rowRadius[row] = radius[pairRowParticle[row]];
        rowInverseInertia[row] = inverseInertia[pairRowParticle[row]];
        rowMaterial[row] = material[pairRowParticle[row]];
    }
    maxEntriesPerParticle = 0;
    for (int row = 0; row + 1 < (int) pairStart.size(); row++)
        maxEntriesPerParticle = std::max(maxEntriesPerParticle, pairStart[row + 1] - pairStart[row]);
}

void DemEngine::computePairDamping() {
    // One square root per list entry and rebuild instead of one per contact and step.
    pairEta.resize(pairIndex.size());
    const int T = numThreadsOf(pool);
    runOnThreads(pool, [&](int t) {
        int begin, end;
        blockOf(numParticles, t, T, begin, end);
        for (int row = begin; row < end; row++)
            for (int e = pairStart[row]; e < pairStart[row + 1]; e++) {
                int i = pairRowParticle[row], j = pairRowParticle[pairIndex[e]];
                double effectiveMass = mass[i] * mass[j] / (mass[i] + mass[j]);
                pairEta[e] = 2.0 * pairMaterial(material[i], material[j]).zeta * std::sqrt(effectiveMass * stiffness);
            }
    });
}

void DemEngine::computePairs(int begin, int end, const std::vector<Vec3>& xv, const std::vector<Vec3>& vHist,
                             const std::vector<Vec3>& vDamp, const std::vector<Vec3>* wHist,
                             const std::vector<Vec3>* wDamp, Vec3* forces, Vec3* torque, char* touched, ThreadScratch& out) {
    ContactParameters p;
    p.stiffness = stiffness;
    p.tangentialStiffness = tangentialStiffness;
    p.tangentialDampingRatio = tangentialDampingRatio;
    p.includeNormalSpring = includeNormalSpring;
    // Local pointers: the force arrays could alias the members as far as the compiler knows, and it would
    // reload every member pointer after each store.
    // Positions and radii in row order: the same numbers as xv and radius, laid out along the list.
    const Vec3* __restrict xs = rowPositions.data();
    const double* __restrict radS = rowRadius.data();
    const int* __restrict start = pairStart.data();
    const int* __restrict rowParticle = pairRowParticle.data();
    const int* __restrict index = pairIndex.data();
    const double* __restrict eta = pairEta.data();
    const bool history = anyFriction;
    // The integrator's in-step evaluation (historyDt > 0) is committed right after it, so it updates the
    // springs in place; any other evaluation (getState, historyDt = 0) reads them and writes nothing.
    // A spring is valid only while its entry is active, so ending a contact just clears the flag.
    const bool advance = history && historyDt > 0.0;
    Vec3* xiStore = history ? pairXi.data() : nullptr;
    char* active = history ? pairActive.data() : nullptr;
    // Pass 1 finds the touching entries of consecutive rows without branches (most list entries are not in
    // contact, the skin, and a branch on each would be mispredicted a good part of the time) and collects
    // them, as (row, entry), into a batch of at least PairBatch contacts, asking for what their evaluation
    // will read: the springs and dashpot coefficients, scattered over arrays with one slot per list entry, and
    // the partners' velocities, forces and torques, in particle order.  Pass 2 evaluates the previous batch
    // only after the next one is collected, so that all of it is on its way from memory meanwhile.  A batch
    // counts contacts, not rows: in a loose, stirred bed only one row in five has a contact, and a fixed
    // number of rows ahead left too few loads in flight to hide the memory of a large system.
    const int maxEntries = maxEntriesPerParticle;
    constexpr int Batch = PairBatch;
    const int capacity = Batch + maxEntries;   // a batch closes once it holds Batch contacts
    if ((int) out.found.size() < 4 * capacity)
        out.found.resize(4 * capacity);
    int* batches[2] = {out.found.data(), out.found.data() + 2 * capacity};
    const Vec3* wH = wHist != nullptr ? wHist->data() : nullptr;
    const Vec3* wD = wDamp != nullptr ? wDamp->data() : nullptr;
    // Into the second-level cache (locality 1): a batch asks for a few hundred lines, more than the first
    // level holds beside the rows that pass 1 streams through.
    auto prefetchParticle = [&](int p) {
        __builtin_prefetch(&vHist[p], 0, 1);
        __builtin_prefetch(&vDamp[p], 0, 1);
        __builtin_prefetch(&forces[p], 1, 1);
        __builtin_prefetch(&torque[p], 1, 1);
        if (wH != nullptr)
            __builtin_prefetch(&wH[p], 0, 1);
        if (wD != nullptr)
            __builtin_prefetch(&wD[p], 0, 1);
    };
    int nextRow = begin;
    auto collectBatch = [&](int* __restrict batch) {
        int count = 0;
        while (nextRow < end && count < Batch) {
            const int row = nextRow++;
            const double xi0 = xs[row][0], xi1 = xs[row][1], xi2 = xs[row][2], ri = radS[row];
            const int first = count;
            for (int e = start[row]; e < start[row + 1]; e++) {
                const int jRow = index[e];
                const double dx0 = xi0 - xs[jRow][0], dx1 = xi1 - xs[jRow][1], dx2 = xi2 - xs[jRow][2];
                const double sumR = ri + radS[jRow];
                const bool inContact = dx0 * dx0 + dx1 * dx1 + dx2 * dx2 < sumR * sumR;
                batch[2 * count] = row;
                batch[2 * count + 1] = e;
                count += inContact;
                if (advance)
                    active[e] &= (char) inContact;
            }
            if (count > first)
                prefetchParticle(rowParticle[row]);
            for (int k = first; k < count; k++) {
                const int e = batch[2 * k + 1];
                __builtin_prefetch(&eta[e], 0, 1);
                if (history)
                    __builtin_prefetch(&xiStore[e], 1, 1);
                prefetchParticle(rowParticle[index[e]]);
            }
        }
        return count;
    };
    double energy = 0.0, maxOverlap = out.maxOverlap;
    int contacts = 0;
    int current = 0, currentCount = collectBatch(batches[0]);
    while (currentCount > 0) {
        const int nextCount = collectBatch(batches[1 - current]);
        const int* __restrict batch = batches[current];
        for (int k = 0; k < currentCount; k++) {
            const int row = batch[2 * k], e = batch[2 * k + 1];
            const int i = rowParticle[row], jRow = index[e], j = rowParticle[jRow];
            const double ri = radS[row], rj = radS[jRow];
            Vec3 dx = xs[row] - xs[jRow];
            const double d2 = dx.dot(dx), sumR = ri + rj;
            const double d = std::sqrt(d2), inverseD = 1.0 / d;
            ContactState s;
            s.normal = dx * inverseD;
            s.overlap = sumR - d;
            s.armI = 0.5 * (d2 + ri * ri - rj * rj) * inverseD;   // contactPlaneDistance without a division
            s.armJ = d - s.armI;
            s.eta = eta[e];
            s.rollingInverseInertia = rowInverseInertia[row] + rowInverseInertia[jRow];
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
            const PairMaterial& pm = pairMaterial(rowMaterial[row], rowMaterial[jRow]);
            p.friction = pm.friction;
            if (pm.rollingFriction > 0.0)
                p.rollingArm = pm.rollingFriction * (rollingModel == DemForce::RollingContactCircle
                                                         ? contactCircleRadius(d, ri, rj)
                                                         : ri * rj / sumR);
            else
                p.rollingArm = 0.0;
            Vec3 xi = history && active[e] ? xiStore[e] : Vec3();
            ContactResult r = evaluateContact(p, s, xi, historyDt, guardDt);
            if (advance) {
                xiStore[e] = xi;
                active[e] = 1;
            }
            forces[i] += r.forceOnI;
            forces[j] -= r.forceOnI;
            torque[i] += r.torqueOnI;
            torque[j] += r.torqueOnJ;
            if (touched != nullptr)
                touched[i] = touched[j] = 1;
            energy += r.energy;
            maxOverlap = std::max(maxOverlap, s.overlap);
        }
        contacts += currentCount;
        current = 1 - current;
        currentCount = nextCount;
    }
    out.energy += energy;
    out.pairContacts += contacts;
    out.maxOverlap = maxOverlap;
}

void DemEngine::findWallContacts(int i, const Vec3& x, std::vector<WallCandidate>& found, long long& droppedOut) const {
    found.clear();
    double r = radius[i], r2 = r * r;
    // Two distances closer than this count as equal (round-off), and two contact points closer than
    // sqrt of it as one point.
    double tol2 = 1e-14 * r2;
    long long dropped = 0;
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
    droppedOut += dropped;
}

void DemEngine::computeWalls(int begin, int end, const std::vector<Vec3>& x, const std::vector<Vec3>& vHist,
                             const std::vector<Vec3>& vDamp, const std::vector<Vec3>* wHist,
                             const std::vector<Vec3>* wDamp, std::vector<Vec3>& forces, std::vector<Vec3>& torques,
                             ThreadScratch& out) {
    ContactParameters p;
    p.tangentialDampingRatio = tangentialDampingRatio;
    p.includeNormalSpring = true;
    const bool history = anyFriction;
    std::vector<WallCandidate>& scratch = out.wall;
    for (int i = begin; i < end; i++) {
        wallCountTrial[i] = 0;
        if (wallStart[i] == wallStart[i + 1])
            continue;
        findWallContacts(i, x[i], scratch, out.dropped);
        WallHistory* oldHistory = history ? &wallHistory[(size_t) wallSlot[i] * MaxWallContacts] : nullptr;
        WallHistory* newHistory = history ? &wallHistoryTrial[(size_t) wallSlot[i] * MaxWallContacts] : nullptr;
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
            s.eta = 2.0 * pairMaterial(material[i], mesh.material).zeta * std::sqrt(mass[i] * mesh.stiffness);
            s.rollingInverseInertia = inverseInertia[i];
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
            p.friction = pm.friction;
            if (pm.rollingFriction > 0.0)
                p.rollingArm = pm.rollingFriction * (rollingModel == DemForce::RollingContactCircle
                                                         ? std::sqrt(std::max(radius[i] * radius[i] - dist * dist, 0.0))
                                                         : radius[i]);
            else
                p.rollingArm = 0.0;
            // History: the same element, else the committed contact of this mesh whose normal is closest
            // (a sphere rolling onto the next element of a surface keeps its spring).  A frictionless
            // scene keeps none.
            Vec3 xi;
            if (history) {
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
            }
            ContactResult r = evaluateContact(p, s, xi, historyDt, guardDt);
            if (history && wallCountTrial[i] < MaxWallContacts)
                newHistory[wallCountTrial[i]++] = {w.mesh, w.triangle, n, xi};
            forces[i] += r.forceOnI;
            torques[i] += r.torqueOnI;
            out.wallEnergy += 0.5 * mesh.stiffness * s.overlap * s.overlap;
            if (w.feature == Face)
                out.face++;
            else if (isEdge(w.feature))
                out.edge++;
            else
                out.vertex++;
            out.maxOverlap = std::max(out.maxOverlap, s.overlap);
        }
    }
}

int DemEngine::setWallSlots(std::vector<int>& slotOf) const {
    // One block of MaxWallContacts springs for each particle with wall candidates, in particle order: the
    // wall loop then reads the springs in order, from an array that is a small part of what one slot per
    // particle would be (a bed's particles near a wall are a thin layer of it).
    int slots = 0;
    slotOf.resize(numParticles);
    for (int i = 0; i < numParticles; i++)
        slotOf[i] = wallStart[i + 1] > wallStart[i] ? slots++ : -1;
    return slots;
}

void DemEngine::moveWallHistoryToNewSlots() {
    // After a rebuild, the committed wall springs move to the particles' new slots.  A particle with
    // springs always keeps a slot: a contact lies within its reach, so it is a candidate still.
    std::vector<int>& newSlot = newWallSlot;
    const int slots = setWallSlots(newSlot);
    wallHistoryTrial.resize((size_t) slots * MaxWallContacts);
    for (int i = 0; i < numParticles; i++) {
        if (wallCount[i] == 0)
            continue;
        if (newSlot[i] < 0) {
            wallCount[i] = 0;
            continue;
        }
        std::copy_n(&wallHistory[(size_t) wallSlot[i] * MaxWallContacts], wallCount[i],
                    &wallHistoryTrial[(size_t) newSlot[i] * MaxWallContacts]);
    }
    wallHistory.swap(wallHistoryTrial);
    wallHistoryTrial.resize(wallHistory.size());
    wallSlot.swap(newSlot);
}

void DemEngine::commitHistory() {
    if (!listsBuilt)
        return;
    // Pair springs were updated in place by the in-step evaluation.  Wall contacts: every evaluation
    // writes every particle's trial count (zero without wall contacts), so a swap is all a commit needs.
    wallHistory.swap(wallHistoryTrial);
    wallCount.swap(wallCountTrial);
}

// ---------------------------------------------------------------- checkpoints

template <class Engine, class F>
void DemEngine::forEachCheckpointVector(Engine& engine, F&& f) {
    // The neighbour lists and contact history, in checkpoint order: one list for writing and reading.
    f(engine.positionsAtBuild);
    f(engine.pairStart);
    f(engine.pairRowParticle);
    f(engine.pairIndex);
    f(engine.pairXi);
    f(engine.pairActive);
    f(engine.wallStart);
    f(engine.wallCandidates);
    f(engine.wallCount);
    f(engine.wallHistory);
}

void DemEngine::writeCheckpoint(std::ostream& out) const {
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
    forEachCheckpointVector(*this, [&](const auto& v) { writeVector(out, v); });
    writeValue(out, stats.duplicateWallContactsRemoved);
    writeValue(out, stats.neighborListBuilds);
}

void DemEngine::readCheckpoint(std::istream& in) {
    std::uint32_t magic;
    int n;
    std::uint64_t numMeshes;
    readValue(in, magic);
    if (in && magic != CheckpointMagic)
        throw OpenMMException("DemForce checkpoint has format '" + formatName(magic) + "', this build reads '" +
                              formatName(CheckpointMagic) + "': it was written by another version of openmm-dem, "
                              "or is not a DemForce checkpoint");
    readValue(in, n);
    readValue(in, numMeshes);
    if (!in || n != numParticles || numMeshes != meshes.size())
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
    forEachCheckpointVector(*this, [&](auto& v) { readVector(in, v); });
    readValue(in, stats.duplicateWallContactsRemoved);
    readValue(in, stats.neighborListBuilds);
    if (!in)
        throw OpenMMException("DemForce checkpoint is truncated");
    if ((pairStart.size() != (size_t) numParticles + 1 || pairRowParticle.size() != (size_t) numParticles ||
         positionsAtBuild.size() != (size_t) numParticles) && !pairStart.empty())
        throw OpenMMException("DemForce checkpoint does not match this System (neighbour list)");
    if (listsBuilt) {
        setPairRows();
        computePairDamping();
    }
    if (wallStart.size() != (size_t) numParticles + 1 && !wallStart.empty())
        throw OpenMMException("DemForce checkpoint does not match this System (wall candidates)");
    int slots = 0;
    if (listsBuilt && !wallStart.empty())
        slots = setWallSlots(wallSlot);
    else
        wallSlot.assign(numParticles, -1);
    if (keepWallHistory && listsBuilt && wallHistory.size() != (size_t) slots * MaxWallContacts)
        throw OpenMMException("DemForce checkpoint does not match this System (wall contact history)");
    wallCountTrial.assign(numParticles, 0);
    wallHistoryTrial.assign(wallHistory.size(), WallHistory());
    if (listsBuilt)
        setPartitions();
}
