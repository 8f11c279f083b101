#ifndef OPENMMDEM_CELLGRID_H_
#define OPENMMDEM_CELLGRID_H_

/*
 * A dense grid of cubic cells over the bounding box of the particles, filled by a counting sort, for the
 * neighbour-list build: a particle's neighbours are in the 27 cells around its own, and a cell's
 * particles (and their positions) lie next to each other in memory.
 *
 * The cell edge is at least the size asked for.  It grows when the box is so large that the grid would
 * hold many more cells than particles (a particle flung far away), so memory stays O(N) and the
 * 27-cell search stays correct: it only needs cells no smaller than the cutoff.
 */

#include "openmm/Vec3.h"
#include <algorithm>
#include <cmath>
#include <vector>

namespace OpenMMDem {

class CellGrid {
public:
    /** Sort the (finite) positions x into cells of edge >= minimumSize. */
    void build(const std::vector<OpenMM::Vec3>& x, double minimumSize) {
        const int n = (int) x.size();
        OpenMM::Vec3 lo = n > 0 ? x[0] : OpenMM::Vec3(), hi = lo;
        for (int i = 1; i < n; i++)
            for (int d = 0; d < 3; d++) {
                lo[d] = std::min(lo[d], x[i][d]);
                hi[d] = std::max(hi[d], x[i][d]);
            }
        origin = lo;
        size = minimumSize;
        const double maxCells = std::max(4096.0, 4.0 * n);
        for (;;) {
            double cells = 1.0;
            for (int d = 0; d < 3; d++)
                cells *= std::floor((hi[d] - lo[d]) / size) + 1.0;
            if (cells <= maxCells)
                break;
            size *= 1.01 * std::cbrt(cells / maxCells);
        }
        for (int d = 0; d < 3; d++)
            dims[d] = (int) std::floor((hi[d] - lo[d]) / size) + 1;
        const int numCells = dims[0] * dims[1] * dims[2];
        particleCell.resize(n);
        cellStart.assign(numCells + 1, 0);
        for (int i = 0; i < n; i++) {
            int c[3];
            coordinates(x[i], c);
            particleCell[i] = index(c[0], c[1], c[2]);
            cellStart[particleCell[i] + 1]++;
        }
        for (int c = 0; c < numCells; c++)
            cellStart[c + 1] += cellStart[c];
        fill.assign(cellStart.begin(), cellStart.end() - 1);
        sortedParticles.resize(n);
        sortedPositions.resize(n);
        for (int i = 0; i < n; i++) {
            int k = fill[particleCell[i]]++;
            sortedParticles[k] = i;
            sortedPositions[k] = x[i];
        }
    }

    /** Cell coordinates of p, clamped to the grid (points outside the box go to its border cells). */
    void coordinates(const OpenMM::Vec3& p, int c[3]) const {
        for (int d = 0; d < 3; d++) {
            double v = std::floor((p[d] - origin[d]) / size);
            c[d] = (int) std::max(0.0, std::min(double(dims[d] - 1), v));
        }
    }
    int index(int ix, int iy, int iz) const { return (ix * dims[1] + iy) * dims[2] + iz; }
    int numCells() const { return dims[0] * dims[1] * dims[2]; }
    /** Does the box [lo, hi] reach into the grid's box at all? */
    bool overlaps(const OpenMM::Vec3& lo, const OpenMM::Vec3& hi) const {
        for (int d = 0; d < 3; d++)
            if (hi[d] < origin[d] || lo[d] > origin[d] + dims[d] * size)
                return false;
        return true;
    }
    OpenMM::Vec3 cellCentre(int ix, int iy, int iz) const {
        return origin + OpenMM::Vec3(ix + 0.5, iy + 0.5, iz + 0.5) * size;
    }

    OpenMM::Vec3 origin;
    double size = 0.0;
    int dims[3] = {0, 0, 0};
    std::vector<int> cellStart;         // CSR over cells into sortedParticles
    std::vector<int> sortedParticles;   // particle indices, cell by cell
    std::vector<OpenMM::Vec3> sortedPositions;  // their positions, in the same order
    std::vector<int> particleCell;      // the cell of each particle

private:
    std::vector<int> fill;
};

} // namespace OpenMMDem

#endif
