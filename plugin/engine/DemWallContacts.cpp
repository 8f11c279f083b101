// Wall contacts: the candidate triangles of each particle (found through the pair list's cell grid) and
// the near ones among them (remade per particle as it moves), the finite-wall contact search with its seam
// rules, the contact law applied to each contact, and the wall springs' slots (one block per particle near
// a wall), moved at each rebuild.
#include "ContactEvaluation.h"
#include "DemEngine.h"
#include "PerParticleLists.h"
#include <algorithm>
#include <cmath>

using namespace OpenMMDem;
using namespace OpenMM;
using namespace OpenMMDem::ContactLaws;
using namespace OpenMMDem::TriangleGeometry;

namespace {

// Elements whose normals differ by less than about 0.1 degree count as parallel.
const double ParallelCosine = 1.0 - 1.5e-7;

} // namespace

void DemEngine::buildWallCandidates(const std::vector<Vec3>& x) {
    // Wall candidates: triangles within radius + skin of each particle, found through the same cells.
    wallStart.assign(numParticles + 1, 0);
    wallCandidates.clear();
    if (!meshes.empty()) {
        // Each triangle goes into the cells that its bounding box, padded by the largest reach, overlaps
        // and that lie near its plane; a triangle spanning very many cells is tested against every
        // particle instead.  Cells list their triangles in (mesh, triangle) order, as the contact search
        // expects.
        const double pad = maxRadius + skin + wallBridgeReachMax, slab = pad + 0.5 * std::sqrt(3.0) * grid.size;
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
            if (mass[i] == 0.0)
                return 0;   // a fixed particle never moves against a wall: no contact to look for
            const int c = grid.particleCell[i];
            const double reach = radius[i] + skin + wallBridgeReach[material[i]];   // dry: + 0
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
    resetNearWallLists();
}

void DemEngine::resetNearWallLists() {
    setReachableElements();
    nearWallSkin = NearWallSkinFraction * skin;
    nearWallTurning.clear();
    nearWallTurnOf.assign(meshes.size(), -1);
    for (size_t m = 0; m < meshes.size(); m++)
        if (meshes[m].rotating) {
            nearWallTurnOf[m] = (int) nearWallTurning.size();
            nearWallTurning.push_back((int) m);
        }
    // (a checkpoint without lists has no candidates: the first evaluation builds them, and calls this again)
    const bool built = wallStart.size() == (size_t) numParticles + 1;
    wallParticles.clear();
    wallParticlesBefore.assign(numParticles + 1, 0);
    for (int i = 0; i < numParticles; i++) {
        if (built && wallStart[i + 1] > wallStart[i])
            wallParticles.push_back(i);
        wallParticlesBefore[i + 1] = (int) wallParticles.size();
    }
    const int slots = (int) wallParticles.size();
    nearWall.assign(slots, NearWall{Vec3(), -1});
    nearWallEntry.resize(wallCandidates.size());
    nearWallAngle.assign((size_t) slots * nearWallTurning.size(), 0.0);
    nearWallTurns.assign(nearWallAngle.size(), 0);
}

inline bool DemEngine::nearWallHolds(int slot, const Vec3& x) const {
    // A candidate left out was at least reach + nearWallSkin from the particle when the list was made.  Since
    // then the particle has moved by |x - near.at| and every point of a mesh turned by |dθ| about its axis
    // by at most |dθ| times its distance from the axis (at most maxAxisDistance, its nodes' largest), so while
    // the two together stay below nearWallSkin the candidate is still beyond reach: findWallContacts would
    // reject it by its distance.  The small margin keeps the round-off of the distances on the safe side; a
    // non-finite travel fails the test.
    const NearWall& near = nearWall[slot];
    if (near.count < 0)
        return false;
    double left = (1.0 - 1e-6) * nearWallSkin;
    const int turning = (int) nearWallTurning.size();
    for (int r = 0; r < turning; r++)
        if (nearWallTurns[(size_t) slot * turning + r]) {
            const Mesh& mesh = meshes[nearWallTurning[r]];
            left -= std::fabs(meshAngle(mesh) - nearWallAngle[(size_t) slot * turning + r]) * mesh.maxAxisDistance;
        }
    const Vec3 d = x - near.at;
    return left > 0.0 && d.dot(d) < left * left;
}

void DemEngine::remakeNearWall(int slot, int i, const Vec3& x, double reach, ThreadScratch& out) {
    const int turning = (int) nearWallTurning.size();
    double* angle = turning > 0 ? &nearWallAngle[(size_t) slot * turning] : nullptr;
    char* turns = turning > 0 ? &nearWallTurns[(size_t) slot * turning] : nullptr;
    // Remade from all the candidates, at the elements of this evaluation: those that may lie within reach +
    // nearWallSkin stay (a plane's distance is at most its triangle's, so the cheap test goes first).
    const int first = wallStart[i], total = wallStart[i + 1] - first;
    const int* all = &wallCandidates[2 * (size_t) first];
    int* entry = &nearWallEntry[2 * (size_t) first];
    const double outer = reach + nearWallSkin, outer2 = outer * outer;
    std::fill_n(turns, turning, 0);
    int count = 0;
    for (int c = 0; c < total; c++) {
        const int m = all[2 * c], t = all[2 * c + 1];
        const Element& e = meshes[m].elements[t];
        if (nearWallTurnOf[m] >= 0)
            turns[nearWallTurnOf[m]] = 1;
        if (std::fabs(planeDistance(e, x)) >= outer || closestDistanceSquared(e, x) >= outer2)
            continue;
        entry[2 * count] = m;
        entry[2 * count + 1] = t;
        count++;
    }
    for (int r = 0; r < turning; r++)
        angle[r] = meshAngle(meshes[nearWallTurning[r]]);
    nearWall[slot] = {x, count};
    out.nearWallRemakes++;
}

void DemEngine::findWallContacts(int i, const Vec3& x, double reach, const int* candidates, int count,
                                 std::vector<WallCandidate>& found, long long& droppedOut) const {
    found.clear();
    const double r = reach, r2 = r * r;
    // Two distances closer than this count as equal (round-off), and two contact points closer than
    // sqrt of it as one point.
    const double radius2 = radius[i] * radius[i];
    double tol2 = 1e-14 * radius2;
    long long dropped = 0;
    for (int c = 0; c < count; c++) {
        int m = candidates[2 * c], t = candidates[2 * c + 1];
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

void DemEngine::computeWalls(int begin, int end, const int* at, const Vec3* x, const Vec3* vHist, const Vec3* vDamp,
                             const Vec3* wHist, const Vec3* wDamp, Vec3* forces, Vec3* torques, ThreadScratch& out) {
    // History: the springs, and where the scene has them the liquid bridges, which also reach across a gap.
    const bool history = keepWallHistory;
    const bool wet = anyWallBridge;
    std::vector<WallCandidate>& scratch = out.wall;
    // Only the particles with candidates have wall contacts (and a trial count other than zero), and only
    // those with a near wall candidate whose plane they reach (findWallContacts' first test): they are found
    // first, in a quick pass over the particles with candidates (most of which touch no wall), whose reads of
    // their positions, at random in memory, do not wait on each other.
    std::fill(wallCountTrial.begin() + begin, wallCountTrial.begin() + end, 0);
    std::vector<int>& nearPlane = out.wallNear;
    nearPlane.clear();
    for (int slot = wallParticlesBefore[begin]; slot < wallParticlesBefore[end]; slot++) {
        const int i = wallParticles[slot];
        const Vec3 xi = x[at != nullptr ? at[i] : i];
        const double reach = wet ? radius[i] + wallBridgeReach[material[i]] : radius[i];
        if (!nearWallHolds(slot, xi))
            remakeNearWall(slot, i, xi, reach, out);
        const int count = nearWall[slot].count;
        const int* entry = &nearWallEntry[2 * (size_t) wallStart[i]];
        for (int c = 0; c < count; c++)
            if (!(std::fabs(planeDistance(meshes[entry[2 * c]].elements[entry[2 * c + 1]], xi)) >= reach)) {
                nearPlane.push_back(slot);
                break;
            }
    }
    for (int slot : nearPlane) {
        const int i = wallParticles[slot];
        const int k = at != nullptr ? at[i] : i;   // where particle i's state is
        const double reach = wet ? radius[i] + wallBridgeReach[material[i]] : radius[i];
        findWallContacts(i, x[k], reach, &nearWallEntry[2 * (size_t) wallStart[i]], nearWall[slot].count, scratch, out.dropped);
        WallHistory* oldHistory = history ? &wallHistory[(size_t) wallSlot[i] * MaxWallContacts] : nullptr;
        WallHistory* newHistory = history ? &wallHistoryTrial[(size_t) wallSlot[i] * MaxWallContacts] : nullptr;
        bool used[MaxWallContacts] = {false};
        for (const WallCandidate& w : scratch) {
            const Mesh& mesh = meshes[w.mesh];
            const Element& e = mesh.elements[w.triangle];
            double dist = std::sqrt(w.distance2);
            DemContactInput s;
            s.normal = dist > 0.0 ? (x[k] - w.point) / dist : e.normal;
            s.overlap = radius[i] - dist;
            s.armI = dist;
            s.armJ = 0.0;
            s.effectiveMass = mass[i];
            s.effectiveRadius = radius[i];
            s.circleDistance = dist;
            s.radiusI = radius[i];
            s.radiusJ = -1.0;  // a plane
            s.rollingInverseInertia = inverseInertia[i];
            const Vec3& n = s.normal;
            Vec3 wallVelocity;
            if (mesh.rotating) {
                Vec3 point = wallVelocityAtContactPoint ? w.point : e.reference;
                wallVelocity = meshOmega[w.mesh].cross(point - mesh.origin);
            }
            s.historyVelocity = vHist[k] - wallVelocity;
            s.dampingVelocity = vDamp[k] - wallVelocity;
            s.relativeSpin = Vec3();
            if (wHist != nullptr)
                s.historyVelocity += wHist[k].cross(n * (-s.armI));
            if (wDamp != nullptr) {
                s.dampingVelocity += wDamp[k].cross(n * (-s.armI));
                s.relativeSpin = wDamp[k] - meshOmega[w.mesh];
            }
            const DemContactParameters& p = wallLaws[w.mesh * numMaterials + material[i]];
            // History: the same element, else the committed contact of this mesh whose normal is closest
            // (a sphere rolling onto the next element of a surface keeps its spring).  A frictionless
            // scene keeps none.
            Vec3 xi;
            int match = -1;
            if (history) {
                double best = 0.8;
                for (int h = 0; h < wallCount[i]; h++)
                    if (!used[h] && oldHistory[h].mesh == w.mesh) {
                        double score = oldHistory[h].triangle == w.triangle ? 2.0 : oldHistory[h].normal.dot(n);
                        if (score > best) {
                            best = score;
                            match = h;
                        }
                    }
                if (match >= 0) {
                    used[match] = true;
                    xi = oldHistory[match].xi;
                }
            }
            // wet: a candidate beyond the radius is a bridge that formed on an earlier touch and has not yet
            // broken (passed from element to element as the spring is), or nothing
            const bool touching = !wet || w.distance2 < radius[i] * radius[i];
            const bool bridged = wet && p.cohesionLaw != DEM_COHESION_NONE &&
                                 (touching || (match >= 0 && oldHistory[match].bridged && -s.overlap <= p.ruptureDistance));
            if (!touching && !bridged) {
                if (match >= 0)
                    used[match] = false;
                continue;
            }
            if (!touching)
                xi = Vec3();   // the spring ends with the contact
            DemContactOutput r = touching ? evaluateContact(p, s, xi, historyDt, guardDt) : DemContactOutput();
            if (r.normalForce != r.normalForce)
                noteLawFault(p, s, out);
            if (bridged) {
                const DemBridgeOutput b = demEvaluateBridge(&p, &s, historyDt);
                r.forceOnI += n * b.normalForce;
                out.dissipation[4] += b.capillaryWork;
                out.dissipation[5] += b.viscousWork;
                out.bridges++;
            }
            if (history && wallCountTrial[i] < MaxWallContacts)
                newHistory[wallCountTrial[i]++] = {w.mesh, w.triangle, (int) bridged, n, xi};
            forces[k] += r.forceOnI;
            torques[k] += r.torqueOnI;
            // The reaction on the mesh: minus the force on the particle, acting at the contact point, and
            // the wall's share of the couples (torqueOnJ: the rolling-friction reaction).
            const Vec3 loadOrigin = mesh.rotating ? mesh.origin : Vec3();
            out.meshForce[w.mesh] -= r.forceOnI;
            out.meshTorque[w.mesh] += (w.point - loadOrigin).cross(-r.forceOnI) + r.torqueOnJ;
            out.wallEnergy += r.energy;
            out.dissipation[0] += r.normalDamping;
            out.dissipation[1] += r.tangentialDamping;
            out.dissipation[2] += r.sliding;
            out.dissipation[3] += r.rolling;
            if (!touching)
                continue;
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
