// The engine's orchestration: set-up from the DemForce, threads and their work partitions, the
// evaluation (its phases and their order), the neighbour-list rebuild as a whole, the history commit and
// the profile.  What each phase does lives in the file named after what it owns (DemMeshes.cpp,
// DemPairList.cpp, DemPairContacts.cpp, DemWallContacts.cpp, DemCheckpoint.cpp).
#include "DemEngine.h"
#include "DemParallel.h"
#include "openmm/OpenMMException.h"
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>

using namespace OpenMMDem;
using namespace OpenMM;
using namespace OpenMMDem::ContactLaws;
using namespace OpenMMDem::TriangleGeometry;

namespace {

double now() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

} // namespace

DemEngine::~DemEngine() {
    if (!profile.enabled || profile.evaluations == 0)
        return;
    long long nearWallEntries = 0, nearWallRemakes = 0;
    for (const NearWall& w : nearWall)
        nearWallEntries += std::max(w.count, 0);
    for (const ThreadScratch& s : perThread)
        nearWallRemakes += s.nearWallRemakes;
    std::ofstream out(profile.path, std::ios::app);
    out << "{\"particles\": " << numParticles << ", \"threads\": " << threadCount()
        << ", \"evaluations\": " << profile.evaluations << ", \"builds\": " << profile.builds
        << ", \"unmeasured\": " << profile.unmeasured
        << ", \"near_builds\": " << nearBuilds << ", \"pair_entries\": " << pairIndex.size()
        << ", \"near_entries\": " << nearEntries << ", \"wall_candidates\": " << wallCandidates.size() / 2
        << ", \"near_wall_entries\": " << nearWallEntries << ", \"near_wall_remakes\": " << nearWallRemakes << ", \"near_skin\": " << nearSkin
        << ", \"total_s\": " << profile.total << ", \"check_s\": " << profile.check
        << ", \"build_s\": " << profile.build << ", \"pairs_s\": " << profile.pairs
        << ", \"walls_s\": " << profile.walls << ", \"pair_list_s\": " << profile.pairList
        << ", \"wall_list_s\": " << profile.wallList << ", \"first_s\": " << profile.first << "}\n";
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
    // The near list is packed block by block, and the pair loop walks each block's entries as one run:
    // new blocks need it made anew (the same contacts are found, in the same order, from any near list).
    nearValid = false;
}

void DemEngine::resetScratch(ThreadScratch& s) const {
    s.energy = 0.0;
    s.wallEnergy = 0.0;
    s.pairContacts = s.face = s.edge = s.vertex = s.bridges = 0;
    s.dropped = 0;
    s.maxOverlap = 0.0;
    for (double& d : s.dissipation)
        d = 0.0;
    s.lawFault = false;
    s.meshForce.assign(meshes.size(), Vec3());
    s.meshTorque.assign(meshes.size(), Vec3());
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
        // a fixed particle (mass 0) does not turn: 1/I = 0, as for a wall
        inverseInertia[i] = inertia[i] > 0.0 ? 1.0 / inertia[i] : 0.0;
        maxRadius = std::max(maxRadius, radius[i]);
    }
    // what the Context was built with, which updateParameters may not change
    stiffness = force.getStiffness();
    tangentialStiffness = force.getTangentialStiffness() > 0.0 ? force.getTangentialStiffness() : 2.0 / 7.0 * stiffness;
    tangentialDampingRatio = force.getTangentialDampingRatio();
    rollingModel = force.getRollingModel();
    includeNormalSpring = force.getIncludeNormalSpring();
    contactModel = force.getContactModel();
    normalLawExpression = force.getNormalLaw();
    neighborListFactor = force.getNeighborListFactor();
    wallVelocityAtContactPoint = force.getWallVelocityAtContactPoint();
    initializeMeshes(force);
    initializeContactModel(system, force);
    ownTorques.assign(numParticles, Vec3());
    lastTorques = &ownTorques;
    wallCount.assign(numParticles, 0);
    wallCountTrial.assign(numParticles, 0);
    // Model only what the scene needs: wall springs exist only where walls and friction (or liquid bridges)
    // do, and only for the particles near a wall (slots given at each list build).
    keepWallHistory = (anyFriction || anyWallBridge) && !meshes.empty();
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
    meshForce.assign(meshes.size(), Vec3());
    meshTorque.assign(meshes.size(), Vec3());
    resetMeshLoadSums();
    setThreadCount(threadCount());
}

void DemEngine::updateParameters(const System& system, const DemForce& force) {
    // Only the materials' and pairs' values may change in a Context; everything the lists, the meshes
    // and the particles' constants were built from must be as it was.
    const std::string what = "DemForce.updateParametersInContext: ";
    if (force.getNumParticles() != numParticles || force.getNumMaterials() != numMaterials ||
        force.getNumMeshes() != (int) meshes.size())
        throw OpenMMException(what + "the numbers of particles, materials and meshes must be those of the Context (" +
                              std::to_string(numParticles) + ", " + std::to_string(numMaterials) + ", " +
                              std::to_string(meshes.size()) + "); make a new Context for another scene");
    for (int i = 0; i < numParticles; i++) {
        double r;
        int m;
        force.getParticleParameters(i, r, m);
        if (r != radius[i] || m != material[i])
            throw OpenMMException(what + "particle " + std::to_string(i) + " has another radius or material than in "
                                  "the Context; only the materials' and pairs' values can be updated");
    }
    const double kt = force.getTangentialStiffness() > 0.0 ? force.getTangentialStiffness() : 2.0 / 7.0 * force.getStiffness();
    if (force.getStiffness() != stiffness || kt != tangentialStiffness ||
        force.getTangentialDampingRatio() != tangentialDampingRatio || force.getNeighborListFactor() != neighborListFactor ||
        force.getRollingModel() != rollingModel || force.getIncludeNormalSpring() != includeNormalSpring ||
        force.getWallVelocityAtContactPoint() != wallVelocityAtContactPoint || force.getContactModel() != contactModel ||
        force.getNormalLaw() != normalLawExpression)
        throw OpenMMException(what + "the stiffnesses, damping ratio, neighbour-list factor, rolling model, contact model, "
                              "normal law and spring and wall-velocity choices cannot change in a Context; only the "
                              "materials' and pairs' values can");
    for (int m = 0; m < (int) meshes.size(); m++) {
        std::vector<Vec3> vertices;
        std::vector<int> triangles;
        int meshMaterial;
        double k;
        force.getMeshParameters(m, vertices, triangles, meshMaterial, k);
        if (meshMaterial != meshes[m].material)
            throw OpenMMException(what + "mesh " + std::to_string(m) + " has another material than in the Context");
    }
    const bool hadFriction = anyFriction;
    const std::vector<DemContactParameters> oldPairLaws = pairLaws, oldWallLaws = wallLaws;
    initializeContactModel(system, force);   // every pair's and wall's laws from the new values
    // The bridges set how far the lists reach and what history is kept: they stay as the Context has them.
    auto sameBridges = [](const std::vector<DemContactParameters>& a, const std::vector<DemContactParameters>& b) {
        for (size_t k = 0; k < a.size(); k++)
            if (a[k].cohesionLaw != b[k].cohesionLaw || a[k].bridgeVolume != b[k].bridgeVolume ||
                a[k].bridgeForceScale != b[k].bridgeForceScale || a[k].ruptureDistance != b[k].ruptureDistance ||
                a[k].bridgeViscosity != b[k].bridgeViscosity)
                return false;
        return true;
    };
    if (!sameBridges(oldPairLaws, pairLaws) || !sameBridges(oldWallLaws, wallLaws)) {
        pairLaws = oldPairLaws;   // the Context keeps all its values
        wallLaws = oldWallLaws;
        anyFriction = hadFriction;
        setBridgeReach();
        throw OpenMMException(what + "the liquid bridges cannot change in a Context; make a new Context for another liquid");
    }
    nearValid = false;
    if (anyFriction != hadFriction) {
        // Friction turned on or off in the whole scene: the springs are kept only where friction is, so
        // their storage appears (empty: every contact starts without a spring) or goes.
        keepWallHistory = (anyFriction || anyWallBridge) && !meshes.empty();
        pairXi.assign(anyFriction ? pairIndex.size() : 0, Vec3());
        pairActive.assign(anyFriction ? pairIndex.size() : 0, 0);
        // wall history stays where bridges need it: only the springs are reset then
        if (!(anyWallBridge && keepWallHistory))
            wallCount.assign(numParticles, 0);
        wallCountTrial.assign(numParticles, 0);
        int slots = keepWallHistory && listsBuilt ? setWallSlots(wallSlot) : 0;
        if (slots == 0)
            wallSlot.assign(numParticles, -1);
        if (anyWallBridge && keepWallHistory) {
            for (WallHistory& h : wallHistory)
                h.xi = Vec3();
        }
        else {
            wallHistory.assign((size_t) slots * MaxWallContacts, WallHistory());
            wallHistoryTrial.assign(wallHistory.size(), WallHistory());
        }
    }
}

void DemEngine::resetMeshLoadSums() {
    meshForceSum.assign(meshes.size(), Vec3());
    meshTorqueSum.assign(meshes.size(), Vec3());
    meshLoadSteps = 0;
}

// ---------------------------------------------------------------- neighbour lists

void DemEngine::buildNeighborLists(const std::vector<Vec3>& x) {
    for (int i = 0; i < numParticles; i++)
        if (!std::isfinite(x[i].dot(x[i])))
            throw OpenMMException("DemForce: particle " + std::to_string(i) +
                                  " has a non-finite position (the simulation became unstable: reduce the time step)");
    double cutoff = neighborListFactor * 2.0 * maxRadius;
    skin = cutoff - 2.0 * maxRadius;
    if (!(nextNearSkin > 0.0 && nextNearSkin <= skin))
        nextNearSkin = NearSkinFraction * skin;
    // The pair list first: it fills the cell grid that the wall candidates are found through.  Liquid
    // bridges hold across a gap up to their rupture distance: the list reaches that much further, so that
    // no bridge is lost between rebuilds (dry: + 0).
    const double start = profile.enabled ? now() : 0.0;
    buildPairList(x, cutoff + pairBridgeReach);
    const double pairDone = profile.enabled ? now() : 0.0;
    buildWallCandidates(x);
    if (keepWallHistory)
        moveWallHistoryToNewSlots();
    if (profile.enabled) {
        profile.pairList += pairDone - start;
        profile.wallList += now() - pairDone;
    }
    positionsAtBuild.resize(numParticles);
    runOnThreads(pool, [&](int t) {
        int begin, end;
        blockOf(numParticles, t, threadCount(), begin, end);
        for (int row = begin; row < end; row++)
            positionsAtBuild[row] = x[pairRowParticle[row]];
    });
    setPositionExtent();
    listsBuilt = true;
    setPartitions();
    stats.neighborListBuilds++;
}

// ---------------------------------------------------------------- evaluation

double DemEngine::compute(const std::vector<Vec3>& x, const std::vector<Vec3>& v, std::vector<Vec3>& forces,
                          const std::map<std::string, double>& parameters, const DemEvaluationInputs& inputs,
                          bool clearForces, std::vector<Vec3>* torquesOut, bool clearTorques) {
    std::vector<Vec3>& torques = torquesOut != nullptr ? *torquesOut : ownTorques;
    if (torques.size() != (size_t) numParticles)
        throw OpenMMException("DemForce: the torque array has the wrong size");
    const std::vector<Vec3>& vDamp = inputs.dampingVelocities != nullptr ? *inputs.dampingVelocities : v;
    const std::vector<Vec3>* wDamp = inputs.dampingSpins != nullptr ? inputs.dampingSpins : inputs.spins;
    // The pair loop's state in row order (gathered in phase 1): a damping array that is its history array
    // is read from the same copy.
    EvaluationState state;
    state.rows = nullptr;
    state.x = &x;
    state.vHist = v.data();
    state.vDamp = vDamp.data();
    state.wHist = inputs.spins != nullptr ? inputs.spins->data() : nullptr;
    state.wDamp = wDamp != nullptr ? wDamp->data() : nullptr;
    state.forces = forces.data();
    state.torques = torques.data();
    state.clearForces = clearForces;
    state.clearTorques = clearTorques;
    return evaluate(state, parameters, inputs, torques);
}

double DemEngine::computeRows(const DemRowState& rows, const std::map<std::string, double>& parameters,
                              const DemEvaluationInputs& inputs, std::vector<Vec3>* torques) {
    if (!listsBuilt)
        throw OpenMMException("DemForce: an evaluation in row order needs the neighbour lists (internal error)");
    if (torques == nullptr || torques->size() != (size_t) numParticles)
        throw OpenMMException("DemForce: the torque array has the wrong size");
    EvaluationState state;
    state.rows = &rows;
    state.x = nullptr;
    state.vHist = state.vDamp = state.wHist = state.wDamp = nullptr;
    state.forces = state.torques = nullptr;
    state.clearForces = state.clearTorques = true;
    return evaluate(state, parameters, inputs, *torques);
}

void DemEngine::rebuildRows(const DemRowState& rows) {
    // The build itself works from particle order (the cell order, and so every sum, is then that of an
    // evaluation from particle order); the caller's arrays then follow their particles to the new rows.
    const int n = numParticles, T = threadCount();
    rowScratch.resize(n);
    runOnThreads(pool, [&](int t) {
        int begin, end;
        blockOf(n, t, T, begin, end);
        for (int row = begin; row < end; row++)
            rowScratch[pairRowParticle[row]] = rows.x[row];
    });
    oldRowOf = pairRowOf;
    buildNeighborLists(rowScratch);
    // Each distinct array is gathered into a copy of its own, and copied back once every gather is done:
    // rows on any thread read it anywhere.
    Vec3* arrays[4];
    int count = 0;
    arrays[count++] = rows.v;
    if (rows.vDamp != nullptr && rows.vDamp != rows.v)
        arrays[count++] = rows.vDamp;
    if (rows.w != nullptr)
        arrays[count++] = rows.w;
    if (rows.wDamp != nullptr && rows.wDamp != rows.w)
        arrays[count++] = rows.wDamp;
    rowPermuted.resize((size_t) count * n);
    runOnThreads(pool, [&](int t) {
        int begin, end;
        blockOf(n, t, T, begin, end);
        for (int row = begin; row < end; row++) {
            const int p = pairRowParticle[row], old = oldRowOf[p];
            rows.x[row] = rowScratch[p];
            for (int k = 0; k < count; k++)
                rowPermuted[(size_t) k * n + row] = arrays[k][old];
        }
    });
    runOnThreads(pool, [&](int t) {
        int begin, end;
        blockOf(n, t, T, begin, end);
        for (int k = 0; k < count; k++)
            std::copy(rowPermuted.begin() + (size_t) k * n + begin, rowPermuted.begin() + (size_t) k * n + end, arrays[k] + begin);
    });
}

double DemEngine::evaluate(EvaluationState& state, const std::map<std::string, double>& parameters,
                           const DemEvaluationInputs& inputs, std::vector<Vec3>& torques) {
    historyDt = inputs.historyDt;
    guardDt = inputs.guardDt;
    lastTorques = &torques;
    const bool inRows = state.rows != nullptr;
    const bool timing = profile.enabled;
    double t0 = timing ? now() : 0.0, t1 = t0, t2 = t0, t3 = t0;
    bool rebuild = !listsBuilt;
    if (rebuild)
        buildNeighborLists(*state.x);
    // The turning meshes' reachable elements (the only ones a contact search reads until the next build)
    // are turned in phase 1 below, a block of triangles per thread: done here, on one thread, the impeller
    // alone would leave the other threads idle for longer than they wait spinning before they sleep, and
    // each step would pay for waking them.
    turningMeshes.clear();
    for (size_t m = 0; m < meshes.size(); m++)
        if (prepareReachableElements(meshes[m], meshAngle(meshes[m])))
            turningMeshes.push_back((int) m);
    meshOmega.resize(meshes.size());
    for (size_t m = 0; m < meshes.size(); m++)
        meshOmega[m] = meshAngularVelocity(meshes[m], parameters);
    const int T = threadCount();
    auto setRowViews = [&]() {   // after any (re)build, which resizes the row arrays
        if (inRows) {
            const DemRowState& r = *state.rows;
            state.rowX = r.x;
            state.rowVHist = r.v;
            state.rowVDamp = r.vDamp != nullptr ? r.vDamp : r.v;
            state.rowWHist = r.w;
            state.rowWDamp = r.wDamp != nullptr ? r.wDamp : r.w;
            state.rowForce = r.f;
            state.rowTorque = r.q;
        }
        else {
            state.rowX = rowPositions.data();
            state.rowVHist = rowVHist.data();
            state.rowVDamp = state.vDamp != state.vHist ? rowVDamp.data() : rowVHist.data();
            state.rowWHist = state.wHist != nullptr ? rowWHist.data() : nullptr;
            state.rowWDamp = state.wDamp == nullptr ? nullptr : state.wDamp != state.wHist ? rowWDamp.data() : rowWHist.data();
            state.rowForce = rowForce.data();
            state.rowTorque = rowTorque.data();
        }
        rowX = state.rowX;
    };
    setRowViews();

    // One task, phases separated by barriers: (1) the positions, velocities and spins gathered in row
    // order (from particle order; state kept in row order is read where it is) and the largest
    // displacement since the last build found, block by block (every thread then reaches the same verdict;
    // a rebuild leaves the task and comes back), (2) pair contacts in row order, thread 0 adding to the
    // row-order forces and the others to their own buffers, (3) with threads, the other threads' pair
    // forces added to the row-order ones in thread order, a block of rows per thread (zeroing the buffers
    // for the next evaluation), (4) per particle, the forces and torques set from the row-order ones (from
    // particle order), then the particle's wall contacts.  Each row and particle is written by one thread
    // only in (3) and (4), and its pair forces are summed in the same order as if the pair loop wrote to
    // the output arrays, whichever order the state is kept in.
    SpinBarrier barrier(T);
    bool check = !rebuild, stale = false, nearRemade = false;
    const double builtNearSkin = nextNearSkin;
    // State kept in row order between steps of one call: the caller's bound on this step's travel may show
    // that no list can be due, and then the displacements are not measured (the same verdicts).
    bool still = inRows && !rebuild && travelBoundsSayStill(state.rows->travelBound);
    auto task = [&](int t) {
        ThreadScratch& s = perThread[t];
        {
            for (int m : turningMeshes) {
                const std::vector<int>& reachable = meshes[m].reachable;
                int begin, end;
                blockOf((int) reachable.size(), t, T, begin, end);
                rotateMeshElements(meshes[m], meshAngle(meshes[m]), reachable.data(), begin, end);
            }
            int begin, end;
            blockOf(numParticles, t, T, begin, end);
            if (inRows)
                s.maxDisp2 = rowDisplacements(*state.rows, begin, end, !still, s.maxNearDisp2);
            else {
                s.maxDisp2 = gatherRowPositions(*state.x, begin, end, s.maxNearDisp2);
                gatherRowState(state, begin, end);
            }
            barrier.wait();
        }
        if (check && !still) {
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
        // Every thread reaches the same verdict on the near list, and remakes it for its own blocks of rows
        // just before their contacts (it reads only the positions gathered above).
        double maxNear2 = 0.0;
        for (int u = 0; u < T; u++)
            maxNear2 = std::max(maxNear2, perThread[u].maxNearDisp2);
        const bool remakeNear = !still && nearListNeedsRebuild(maxNear2);
        if (remakeNear && t == 0)
            nearRemade = true;
        if (remakeNear)
            s.nearEntries = 0;
        resetScratch(s);
        for (int b = t; b + 1 < (int) pairSplit.size(); b += T) {
            if (remakeNear)
                s.nearEntries += buildNearRows(pairSplit[b], pairSplit[b + 1], builtNearSkin);
            computePairs(pairSplit[b], pairSplit[b + 1], state, t == 0 ? state.rowForce : s.force.data(),
                         t == 0 ? state.rowTorque : s.torque.data(), t == 0 ? nullptr : s.touched.data(), s);
        }
        barrier.wait();
        if (timing && t == 0)
            t3 = now();
        // (3): in row order, so that the flags, buffers and forces are read in sequence; only the rows a
        // thread's contacts touched (a few in a loose bed), found from its flags (eight at a time), instead
        // of its whole buffers, which would take memory bandwidth the other loops need.
        if (T > 1) {
            int begin, end;
            blockOf(numParticles, t, T, begin, end);
            Vec3* __restrict rowForceOut = state.rowForce;
            Vec3* __restrict rowTorqueOut = state.rowTorque;
            for (int u = 1; u < T; u++) {
                Vec3* __restrict f = perThread[u].force.data();
                Vec3* __restrict q = perThread[u].torque.data();
                char* __restrict touched = perThread[u].touched.data();
                for (int row = begin; row < end;) {
                    std::uint64_t flags;
                    if ((row & 7) == 0 && row + 8 <= end && (std::memcpy(&flags, touched + row, 8), flags == 0)) {
                        row += 8;
                        continue;
                    }
                    if (touched[row]) {
                        rowForceOut[row] += f[row];
                        rowTorqueOut[row] += q[row];
                        f[row] = Vec3();
                        q[row] = Vec3();
                        touched[row] = 0;
                    }
                    row++;
                }
            }
            barrier.wait();
        }
        for (int b = t; b + 1 < (int) wallSplit.size(); b += T) {
            const int begin = wallSplit[b], end = wallSplit[b + 1];
            const int* __restrict rowOf = pairRowOf.data();
            Vec3* __restrict rowForceOut = state.rowForce;
            Vec3* __restrict rowTorqueOut = state.rowTorque;
            // From particle order the forces are written out per particle first.
            Vec3* forces = state.forces;
            Vec3* torques = state.torques;
            if (!inRows) {
                constexpr int Ahead = 16;   // the rows of consecutive particles are scattered once a bed is mixed
                for (int i = begin; i < end; i++) {
                    if (i + Ahead < end) {
                        __builtin_prefetch(&rowForceOut[rowOf[i + Ahead]]);
                        __builtin_prefetch(&rowTorqueOut[rowOf[i + Ahead]]);
                    }
                    forces[i] = rowForceOut[rowOf[i]];
                    torques[i] = rowTorqueOut[rowOf[i]];
                }
            }
            if (!meshes.empty()) {
                if (inRows)
                    computeWalls(begin, end, rowOf, state.rowX, state.rowVHist, state.rowVDamp, state.rowWHist,
                                 state.rowWDamp, rowForceOut, rowTorqueOut, s);
                else
                    computeWalls(begin, end, nullptr, state.x->data(), state.vHist, state.vDamp, state.wHist, state.wDamp,
                                 forces, torques, s);
            }
        }
    };
    runOnThreads(pool, task);
    for (int m : turningMeshes) {
        meshes[m].reachableAngle = meshAngle(meshes[m]);
        meshes[m].reachableValid = true;
    }
    turningMeshes.clear();   // the rerun after a rebuild finds them turned
    if (stale) {
        if (timing)
            t1 = now();
        if (inRows)
            rebuildRows(*state.rows);
        else
            buildNeighborLists(*state.x);
        setRowViews();
        rebuild = true;
        check = false;
        still = false;
        runOnThreads(pool, task);
    }
    // The travel bounds for the next evaluation: from what was measured, or summed on from the caller's.
    if (!inRows) {
        travelSinceBuild = travelSinceNear = -1.0;   // the next evaluation from row order measures again
    }
    else if (still) {
        travelSinceBuild += travelWithRoundOff(state.rows->travelBound);
        travelSinceNear += travelWithRoundOff(state.rows->travelBound);
    }
    else {
        double maxDisp2 = 0.0, maxNear2 = 0.0;
        for (const ThreadScratch& s : perThread) {
            maxDisp2 = std::max(maxDisp2, s.maxDisp2);
            maxNear2 = std::max(maxNear2, s.maxNearDisp2);
        }
        travelSinceBuild = rebuild ? 0.0 : std::sqrt(maxDisp2);
        travelSinceNear = nearRemade ? 0.0 : std::sqrt(maxNear2);
    }
    evaluationsSinceNear++;
    if (nearRemade) {
        // The list that this build replaced lived evaluationsSinceNear - 1 evaluations (unless a rebuild of
        // the pair list cut its life short: then it says nothing about the skin).
        long long previousEntries = nearEntries;
        nearEntries = 0;
        for (const ThreadScratch& s : perThread)
            nearEntries += s.nearEntries;
        if (nearValid && !rebuild)
            chooseNearSkin(previousEntries, evaluationsSinceNear - 1, stats.pairContacts);
        nearSkin = builtNearSkin;
        nearValid = true;
        nearBuilds++;
        evaluationsSinceNear = 0;
    }
    double pairEnergy = 0.0, wallEnergy = 0.0;
    stats.pairContacts = stats.wallFaceContacts = stats.wallEdgeContacts = stats.wallVertexContacts = 0;
    stats.maxOverlap = 0.0;
    double dissipation[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    stats.liquidBridges = 0;
    bool lawFault = false;
    for (const ThreadScratch& s : perThread) {
        for (int k = 0; k < 6; k++)
            dissipation[k] += s.dissipation[k];
        stats.liquidBridges += s.bridges;
        lawFault |= s.lawFault;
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
    // The loads on the meshes, in thread order: the same sums for a given number of threads.
    std::fill(meshForce.begin(), meshForce.end(), Vec3());
    std::fill(meshTorque.begin(), meshTorque.end(), Vec3());
    if (!meshes.empty())
        for (const ThreadScratch& s : perThread)
            for (size_t m = 0; m < meshes.size(); m++) {
                meshForce[m] += s.meshForce[m];
                meshTorque[m] += s.meshTorque[m];
            }
    if (lawFault)
        reportLawFault();
    // Dissipation is counted from the step's own evaluation only (historyDt > 0, committed right after),
    // never from evaluations that only look at the state.
    if (historyDt > 0.0) {
        stats.dissipatedNormalDamping += dissipation[0];
        stats.dissipatedTangentialDamping += dissipation[1];
        stats.dissipatedSliding += dissipation[2];
        stats.dissipatedRolling += dissipation[3];
        stats.dissipatedCapillary += dissipation[4];
        stats.dissipatedBridgeViscous += dissipation[5];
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
        profile.unmeasured += still ? 1 : 0;
        // check: mesh update and displacement check; build: the rebuild (when one was needed)
        profile.check += (stale ? t1 : t2) - t0;
        profile.build += stale ? t2 - t1 : 0.0;
        profile.pairs += t3 - t2;
        profile.walls += t4 - t3;
        profile.total += t4 - t0;
    }
    return pairEnergy + wallEnergy;
}

void DemEngine::commitHistory() {
    // Once per step, after its one in-step evaluation: that evaluation's loads on the meshes count
    // towards the means (an evaluation outside a step, such as a getState, never does).
    for (size_t m = 0; m < meshes.size(); m++) {
        meshForceSum[m] += meshForce[m];
        meshTorqueSum[m] += meshTorque[m];
    }
    meshLoadSteps++;
    if (!listsBuilt)
        return;
    // Pair springs were updated in place by the in-step evaluation.  Wall contacts: every evaluation
    // writes every particle's trial count (zero without wall contacts), so a swap is all a commit needs.
    wallHistory.swap(wallHistoryTrial);
    wallCount.swap(wallCountTrial);
}
