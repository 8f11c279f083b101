// The pair neighbour list: rows in cell order, the positions gathered along them, the skin check, the
// rebuild that carries the tangential springs over, and the per-entry constants.
#include "DemEngine.h"
#include "DemParallel.h"
#include "PerParticleLists.h"
#include <algorithm>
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

} // namespace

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
    for (int row = 0; row < numParticles; row++)
        newRowOf[newRowParticle[row]] = row;
    buildPerParticleLists([&](int row, ThreadScratch& s) {
        const int i = newRowParticle[row];
        s.found.clear();
        int c[3];
        grid.coordinates(x[i], c);
        const Vec3 xi = x[i];
        const double ri = radius[i];
        const bool fixedI = mass[i] == 0.0;   // two fixed particles never need their contact
        const double bridgeReach = pairBridgeReach;
        const int* __restrict start = grid.cellStart.data();
        const int* __restrict ids = grid.sortedParticles.data();
        const Vec3* __restrict xs = grid.sortedPositions.data();
        for (int ix = std::max(c[0] - 1, 0); ix <= std::min(c[0] + 1, grid.dims[0] - 1); ix++)
            for (int iy = std::max(c[1] - 1, 0); iy <= std::min(c[1] + 1, grid.dims[1] - 1); iy++) {
                // the cells (ix, iy, z-1 .. z+1) are consecutive
                int first = grid.index(ix, iy, std::max(c[2] - 1, 0)), last = grid.index(ix, iy, std::min(c[2] + 1, grid.dims[2] - 1));
                for (int k = start[first]; k < start[last + 1]; k++) {
                    int j = ids[k];
                    if (j <= i || (fixedI && mass[j] == 0.0))
                        continue;
                    Vec3 d = xi - xs[k];
                    double reach = ri + radius[j] + skin + bridgeReach;
                    if (d.dot(d) < std::min(cutoff2, reach * reach))
                        s.found.push_back(j);
                }
            }
        sortShort(s.found.data(), (int) s.found.size());   // by particle number, for carrying springs over
        for (int j : s.found)
            s.entries.push_back(newRowOf[j]);
        return (int) s.found.size();
    }, newStart, newIndex);
    // Carry the committed tangential springs and liquid bridges over to the new list (a frictionless, dry
    // scene keeps none).
    if (anyFriction || anyBridge) {
        if (anyFriction) {
            newXi.assign(newIndex.size(), Vec3());
            newActive.assign(newIndex.size(), 0);
        }
        if (anyBridge)
            newBridge.assign(newIndex.size(), 0);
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
                            if (anyFriction) {
                                newXi[b] = pairXi[a];
                                newActive[b] = pairActive[a];
                            }
                            if (anyBridge)
                                newBridge[b] = pairBridge[a];
                        }
                    }
                }
            });
        if (anyFriction) {
            pairXi.swap(newXi);
            pairActive.swap(newActive);
        }
        if (anyBridge)
            pairBridge.swap(newBridge);
    }
    if (!anyFriction) {
        pairXi.clear();
        pairActive.clear();
    }
    if (!anyBridge)
        pairBridge.clear();
    pairStart.swap(newStart);
    pairIndex.swap(newIndex);
    pairRowParticle.swap(newRowParticle);
    setPairRows();
}

void DemEngine::setPairRows() {
    pairRowOf.resize(numParticles);
    for (int row = 0; row < (int) pairRowParticle.size(); row++)
        pairRowOf[pairRowParticle[row]] = row;
    rowPositions.resize(pairRowParticle.size());
    rowRadius.resize(pairRowParticle.size());
    rowInverseInertia.resize(pairRowParticle.size());
    rowMass.resize(pairRowParticle.size());
    rowMaterial.resize(pairRowParticle.size());
    for (int row = 0; row < (int) pairRowParticle.size(); row++) {
        rowRadius[row] = radius[pairRowParticle[row]];
        rowInverseInertia[row] = inverseInertia[pairRowParticle[row]];
        rowMass[row] = mass[pairRowParticle[row]];
        rowMaterial[row] = material[pairRowParticle[row]];
    }
    maxEntriesPerParticle = 0;
    for (int row = 0; row + 1 < (int) pairStart.size(); row++)
        maxEntriesPerParticle = std::max(maxEntriesPerParticle, pairStart[row + 1] - pairStart[row]);
}
