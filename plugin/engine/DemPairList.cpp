// The pair neighbour list: rows in cell order, the positions gathered along them, the skin check, the
// rebuild that carries the tangential springs over, and the per-entry constants.
#include "DemEngine.h"
#include "DemParallel.h"
#include <algorithm>
#include <cfloat>
#include <cmath>

using namespace OpenMMDem;
using namespace OpenMM;
using namespace OpenMMDem::ContactLaws;
using namespace OpenMMDem::TriangleGeometry;

namespace {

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

// How far the particles of some rows have moved since the pair list's build and since the near list's
// (the largest squared distances), and whether every position is finite: the rebuild tests' one measure.
struct RowTravel {
    double maxDisp2 = 0.0, maxNearDisp2 = 0.0;
    bool finite = true;

    inline void add(const Vec3& xi, const Vec3& atBuild, const Vec3* atNear) {
        double dx = xi[0] - atBuild[0], dy = xi[1] - atBuild[1], dz = xi[2] - atBuild[2];
        double d2 = dx * dx + dy * dy + dz * dz;
        maxDisp2 = std::max(maxDisp2, d2);
        finite &= std::isfinite(d2);
        if (atNear) {
            double nx = xi[0] - (*atNear)[0], ny = xi[1] - (*atNear)[1], nz = xi[2] - (*atNear)[2];
            maxNearDisp2 = std::max(maxNearDisp2, nx * nx + ny * ny + nz * nz);
        }
    }
    // the largest squared travel since the build (infinite after a NaN: it forces a rebuild, which names
    // the particle) and, in maxNear2, since the near list's build (infinite without a near list)
    double result(bool near, double& maxNear2) const {
        maxNear2 = near && finite ? maxNearDisp2 : INFINITY;
        return finite ? maxDisp2 : INFINITY;
    }
};

} // namespace

double DemEngine::gatherRowPositions(const std::vector<Vec3>& x, int begin, int end, double& maxNear2) {
    // The positions along the rows of the pair list, and how far each particle has moved since the
    // build and since the near list's build (whose positions are kept in row order for this): one pass
    // over the particles for all three.
    RowTravel travel;
    const bool near = nearValid;
    const Vec3* __restrict p = x.data();
    const Vec3* __restrict q = positionsAtBuild.data();
    const Vec3* __restrict qNear = positionsAtNear.data();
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
        travel.add(xi, q[row], near ? &qNear[row] : nullptr);
    }
    return travel.result(near, maxNear2);
}

double DemEngine::rowDisplacements(const DemRowState& rows, int begin, int end, bool measure, double& maxNear2) const {
    // gatherRowPositions' displacements (unless the travel bounds made them unnecessary: measure false),
    // for a caller that keeps the positions in row order; the forces and torques the pair loop adds to
    // start from zero (computeRows sets them).
    if (!measure) {
        std::fill(rows.f + begin, rows.f + end, Vec3());
        std::fill(rows.q + begin, rows.q + end, Vec3());
        maxNear2 = 0.0;
        return 0.0;
    }
    RowTravel travel;
    const bool near = nearValid;
    const Vec3* __restrict p = rows.x;
    const Vec3* __restrict q = positionsAtBuild.data();
    const Vec3* __restrict qNear = positionsAtNear.data();
    Vec3* __restrict f = rows.f;
    Vec3* __restrict torque = rows.q;
    for (int row = begin; row < end; row++) {
        travel.add(p[row], q[row], near ? &qNear[row] : nullptr);
        f[row] = Vec3();
        torque[row] = Vec3();
    }
    return travel.result(near, maxNear2);
}

void DemEngine::gatherRowState(const EvaluationState& st, int begin, int end) {
    // The velocities and spins along the rows, and the forces and torques the pair loop starts from (zero,
    // or what the caller's arrays hold, so that each particle's sum is the same chain of additions as
    // when the pair loop added to those arrays directly).
    const int* __restrict particle = pairRowParticle.data();
    const bool damp = st.vDamp != st.vHist, spin = st.wHist != nullptr, spinDamp = st.wDamp != nullptr && st.wDamp != st.wHist;
    Vec3* __restrict vh = rowVHist.data();
    Vec3* __restrict vd = rowVDamp.data();
    Vec3* __restrict wh = rowWHist.data();
    Vec3* __restrict wd = rowWDamp.data();
    Vec3* __restrict f = rowForce.data();
    Vec3* __restrict q = rowTorque.data();
    constexpr int Ahead = 16;
    for (int row = begin; row < end; row++) {
        if (row + Ahead < end) {
            const int pa = particle[row + Ahead];
            __builtin_prefetch(&st.vHist[pa]);
            if (damp)
                __builtin_prefetch(&st.vDamp[pa]);
            if (spin)
                __builtin_prefetch(&st.wHist[pa]);
            if (spinDamp)
                __builtin_prefetch(&st.wDamp[pa]);
        }
        const int p = particle[row];
        vh[row] = st.vHist[p];
        if (damp)
            vd[row] = st.vDamp[p];
        if (spin)
            wh[row] = st.wHist[p];
        if (spinDamp)
            wd[row] = st.wDamp[p];
        f[row] = st.clearForces ? Vec3() : st.forces[p];
        q[row] = st.clearTorques ? Vec3() : st.torques[p];
    }
}

bool DemEngine::nearListNeedsRebuild(double maxNear2) const {
    // Two particles approach each other by at most twice the largest displacement, so an entry left out
    // (further than nearSkin from touching at the build) cannot touch while that stays below nearSkin; the
    // small margin keeps the round-off of the distances on the safe side.
    return !nearValid || !std::isfinite(maxNear2) || 2.0 * std::sqrt(maxNear2) >= (1.0 - 1e-6) * nearSkin;
}

long long DemEngine::buildNearRows(int begin, int end, double margin) {
    // The variants, chosen once per call: whether entries holding a spring or a bridge must stay.
    if (anyFriction)
        return anyBridge ? buildNearRowsWith<true, true>(begin, end, margin) : buildNearRowsWith<true, false>(begin, end, margin);
    return anyBridge ? buildNearRowsWith<false, true>(begin, end, margin) : buildNearRowsWith<false, false>(begin, end, margin);
}

template <bool Springs, bool Bridges>
long long DemEngine::buildNearRowsWith(int begin, int end, double margin) {
    // The same test as the pair loop's, with nearSkin added to the contact distance.  An entry still
    // holding a spring (possible at any distance only after positions were set from outside) or a liquid
    // bridge (which forms on touching and holds across a gap) stays in whatever its distance, so that the
    // pair loop updates it as the whole row would.  The tests are combined without branches: whether an
    // entry is kept is as good as random, and a mispredicted branch costs more than the whole test.
    const Vec3* __restrict xs = rowX;
    const double* __restrict radS = rowRadius.data();
    const int* __restrict start = pairStart.data();
    const int* __restrict index = pairIndex.data();
    const char* __restrict active = Springs ? pairActive.data() : nullptr;
    const char* __restrict bridge = Bridges ? pairBridge.data() : nullptr;
    int* __restrict first = nearBegin.data();
    int* __restrict count = nearCount.data();
    int* __restrict slots = nearEntry.data();
    int offset = start[begin];   // the block's entries, packed from its place in the pair list
    Vec3* __restrict at = positionsAtNear.data();
    long long total = 0;
    for (int row = begin; row < end; row++) {
        const double xi0 = xs[row][0], xi1 = xs[row][1], xi2 = xs[row][2], ri = radS[row] + margin;
        int* __restrict out = slots + NearEntryInts * (size_t) offset;
        int k = 0;
        for (int e = start[row]; e < start[row + 1]; e++) {
            const int jRow = index[e];
            const double dx0 = xi0 - xs[jRow][0], dx1 = xi1 - xs[jRow][1], dx2 = xi2 - xs[jRow][2];
            const double reach = ri + radS[jRow];
            int keep = dx0 * dx0 + dx1 * dx1 + dx2 * dx2 < reach * reach;
            if (Springs)
                keep |= active[e];
            if (Bridges)
                keep |= bridge[e];
            out[NearEntryInts * k] = e;
            out[NearEntryInts * k + 1] = jRow;
            out[NearEntryInts * k + 2] = row;
            k += keep != 0;
        }
        first[row] = offset;
        count[row] = k;
        offset += k;
        total += k;
        at[row] = xs[row];
    }
    return total;
}

void DemEngine::chooseNearSkin(long long previousEntries, long long lifetime, int contacts) {
    // Per evaluation the near list costs a walk over its entries plus, amortised, a walk over the whole
    // pair list at each of its builds: E_near + E_pair / lifetime.  For a skin s, E_near ~ contacts + a s
    // and lifetime ~ b s (the fastest particle sets it), so the cost is least at s* = sqrt(E_pair / (a b)):
    // a and b measured on the list that just expired give s* = s sqrt(E_pair / ((E_near - contacts) lifetime)).
    // Half a step towards s* (the bed changes as it goes), within [0.02, 1] of the pair list's skin.  Only
    // the speed depends on this choice: the contacts found, and their order, are the same for any skin.
    const double s = nearSkin, pair = (double) pairIndex.size();
    const double shell = std::max(1.0, (double) (previousEntries - contacts)), life = std::max(1.0, (double) lifetime);
    const double ratio = std::min(4.0, std::max(0.25, std::sqrt(pair / (shell * life))));
    nextNearSkin = std::min(skin, std::max(0.02 * skin, s * std::sqrt(ratio)));
}

void DemEngine::setPositionExtent() {
    double maxPosition2 = 0.0;
    for (const Vec3& p : positionsAtBuild)
        maxPosition2 = std::max(maxPosition2, p.dot(p));
    positionExtent = std::sqrt(maxPosition2) + skin;
}

double DemEngine::travelWithRoundOff(double bound) const {
    // x + v dt rounds each coordinate by half an ulp of |x|, which stays below the extent until the next
    // build; four ulps cover that and the rounding of the measured distances.
    return bound + 4.0 * DBL_EPSILON * positionExtent;
}

bool DemEngine::travelBoundsSayStill(double bound) const {
    // The measured verdicts compare the displacements (computed: within round-off of the true ones, which
    // travelWithRoundOff and the relative margin here cover) against the same thresholds.
    if (!(bound >= 0.0) || !(travelSinceBuild >= 0.0) || !(travelSinceNear >= 0.0) || !nearValid)
        return false;
    bound = travelWithRoundOff(bound);
    const double margin = 1.0 + 1e-9;
    const double sinceBuild = (travelSinceBuild + bound) * margin, sinceNear = (travelSinceNear + bound) * margin;
    if (!(sinceBuild < INFINITY) || displacementNeedsRebuild(sinceBuild * sinceBuild))
        return false;
    return !nearListNeedsRebuild(sinceNear * sinceNear);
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

void DemEngine::buildPairList(const std::vector<Vec3>& x, double cutoff) {
    const int T = threadCount();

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
    // The radii and fixed flags in the grid's order, read along with its positions.
    sortedRadius.resize(numParticles);
    sortedFixed.resize(numParticles);
    runOnThreads(pool, [&](int t) {
        int begin, end;
        blockOf(numParticles, t, T, begin, end);
        for (int k = begin; k < end; k++) {
            newRowOf[newRowParticle[k]] = k;
            sortedRadius[k] = radius[newRowParticle[k]];
            sortedFixed[k] = mass[newRowParticle[k]] == 0.0;
        }
    });
    // Each pair is tested once, from the one of its two particles that comes first in the grid's order:
    // a particle looks at the particles after it in its own cell and at the 13 of the 26 cells around whose
    // index is larger (as 5 runs of consecutive cells), and a pair kept goes to the row of its lower
    // particle number.  The test (distance, reach, fixed flags) gives the same bits from either side.
    // Each thread collects the pairs of its block of rows and counts them per destination row; the counts,
    // taken in thread order, place every thread's pairs; each row is then sorted by particle number (for
    // carrying springs over), so the lists do not depend on the number of threads.
    runOnThreads(pool, [&](int t) {
        ThreadScratch& s = perThread[t];
        int begin, end;
        blockOf(numParticles, t, T, begin, end);
        s.entries.clear();
        s.counts.assign(numParticles, 0);
        const int* __restrict start = grid.cellStart.data();
        const int* __restrict ids = grid.sortedParticles.data();
        const Vec3* __restrict xs = grid.sortedPositions.data();
        const double* __restrict rs = sortedRadius.data();
        const char* __restrict fixed = sortedFixed.data();
        const int* dims = grid.dims;
        const double bridgeReach = pairBridgeReach;
        for (int row = begin; row < end; row++) {
            const int i = ids[row];
            int c[3];
            grid.coordinates(xs[row], c);
            const Vec3 xi = xs[row];
            const double ri = rs[row];
            const bool fixedI = fixed[row];   // two fixed particles never need their contact
            int runs[10], numRuns = 0, candidates = 0;
            auto addRun = [&](int first, int last) {   // the particles from first to (the end of cell) last
                runs[2 * numRuns] = first;
                runs[2 * numRuns + 1] = start[last + 1];
                candidates += start[last + 1] - first;
                numRuns++;
            };
            addRun(row + 1, grid.index(c[0], c[1], std::min(c[2] + 1, dims[2] - 1)));
            const int z0 = std::max(c[2] - 1, 0), z1 = std::min(c[2] + 1, dims[2] - 1);
            if (c[1] + 1 < dims[1])
                addRun(start[grid.index(c[0], c[1] + 1, z0)], grid.index(c[0], c[1] + 1, z1));
            if (c[0] + 1 < dims[0])
                for (int iy = std::max(c[1] - 1, 0); iy <= std::min(c[1] + 1, dims[1] - 1); iy++)
                    addRun(start[grid.index(c[0] + 1, iy, z0)], grid.index(c[0] + 1, iy, z1));
            if ((int) s.found.size() < candidates)
                s.found.resize(candidates);
            int* __restrict found = s.found.data();
            // Without branches: whether a candidate is kept is as good as random, and a mispredicted
            // branch on each cost more than the test itself.
            int count = 0;
            for (int r = 0; r < numRuns; r++)
                for (int k = runs[2 * r]; k < runs[2 * r + 1]; k++) {
                    const double d0 = xi[0] - xs[k][0], d1 = xi[1] - xs[k][1], d2 = xi[2] - xs[k][2];
                    const double reach = ri + rs[k] + skin + bridgeReach;
                    const bool keep = !(fixedI & (bool) fixed[k]) & (d0 * d0 + d1 * d1 + d2 * d2 < std::min(cutoff2, reach * reach));
                    found[count] = k;
                    count += keep;
                }
            for (int f = 0; f < count; f++) {
                const int k = found[f], j = ids[k];
                const int to = i < j ? row : k;   // (row, particle) of the pair's lower and upper particle
                s.entries.push_back(to);
                s.entries.push_back(i < j ? j : i);
                s.counts[to]++;
            }
        }
    });
    // Where each thread's pairs of each row go: the rows' starts, and each thread's place within a row.
    newStart.resize(numParticles + 1);
    newStart[0] = 0;
    for (int row = 0; row < numParticles; row++) {
        int at = newStart[row];
        for (int t = 0; t < T; t++) {
            const int n = perThread[t].counts[row];
            perThread[t].counts[row] = at;
            at += n;
        }
        newStart[row + 1] = at;
    }
    newIndex.resize(newStart[numParticles]);
    runOnThreads(pool, [&](int t) {
        ThreadScratch& s = perThread[t];
        for (size_t e = 0; e < s.entries.size(); e += 2)
            newIndex[s.counts[s.entries[e]]++] = s.entries[e + 1];
    });
    // Each row sorted by particle number, and the committed tangential springs and liquid bridges carried
    // over to its entries (a frictionless, dry scene keeps none) by a merge with the particle's row in the
    // old list; then its entries become rows.  The thread of a row writes each of its entries, carried over
    // or empty, so the new arrays need no clearing pass of their own.
    const bool carry = anyFriction || anyBridge;
    if (anyFriction) {
        newXi.resize(newIndex.size());
        newActive.resize(newIndex.size());
    }
    if (anyBridge)
        newBridge.resize(newIndex.size());
    runOnThreads(pool, [&](int t) {
        int begin, end;
        blockOf(numParticles, t, T, begin, end);
        for (int row = begin; row < end; row++) {
            int* entries = newIndex.data() + newStart[row];
            const int count = newStart[row + 1] - newStart[row];
            sortShort(entries, count);
            if (carry) {
                int a = 0, aEnd = 0;   // the particle's row in the old list (none before the first build)
                if (listsBuilt) {
                    const int oldRow = pairRowOf[newRowParticle[row]];
                    a = pairStart[oldRow];
                    aEnd = pairStart[oldRow + 1];
                }
                for (int k = 0; k < count; k++) {
                    const int j = entries[k], b = newStart[row] + k;
                    while (a < aEnd && pairRowParticle[pairIndex[a]] < j)
                        a++;
                    const bool carried = a < aEnd && pairRowParticle[pairIndex[a]] == j;
                    if (anyFriction) {
                        newXi[b] = carried ? pairXi[a] : Vec3();
                        newActive[b] = carried ? pairActive[a] : 0;
                    }
                    if (anyBridge)
                        newBridge[b] = carried ? pairBridge[a] : 0;
                }
            }
            for (int k = 0; k < count; k++)
                entries[k] = newRowOf[entries[k]];
        }
    });
    if (anyFriction) {
        pairXi.swap(newXi);
        pairActive.swap(newActive);
    }
    else {
        pairXi.clear();
        pairActive.clear();
    }
    if (anyBridge)
        pairBridge.swap(newBridge);
    else
        pairBridge.clear();
    pairStart.swap(newStart);
    pairIndex.swap(newIndex);
    pairRowParticle.swap(newRowParticle);
    setPairRows();
}

void DemEngine::setPairRows() {
    rowVersion++;
    const int rows = (int) pairRowParticle.size(), T = threadCount();
    pairRowOf.resize(numParticles);
    rowPositions.resize(rows);
    for (std::vector<Vec3>* a : {&rowVHist, &rowVDamp, &rowWHist, &rowWDamp, &rowForce, &rowTorque})
        a->resize(rows);
    rowRadius.resize(rows);
    rowConstants.resize(rows);
    runOnThreads(pool, [&](int t) {
        int begin, end;
        blockOf(rows, t, T, begin, end);
        for (int row = begin; row < end; row++) {
            const int p = pairRowParticle[row];
            pairRowOf[p] = row;
            rowRadius[row] = radius[p];
            rowConstants[row] = {mass[p], inverseInertia[p], material[p]};
        }
    });
    // A new pair list (or one read from a checkpoint): the near list is made from it at the next evaluation.
    nearCount.assign(pairRowParticle.size(), 0);
    nearBegin.assign(pairRowParticle.size(), 0);
    nearEntry.resize(NearEntryInts * pairIndex.size());
    positionsAtNear.resize(pairRowParticle.size());
    nearValid = false;
}
