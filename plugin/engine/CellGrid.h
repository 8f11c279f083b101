#ifndef OPENMMDEM_CELLGRID_H_
#define OPENMMDEM_CELLGRID_H_

/*
 * A dense grid of cubic cells over the bounding box of the particles, filled by a counting sort, for the
 * neighbour-list build: a particle's neighbours are in the 27 cells around its own, and a cell's
 * particles (and their positions) lie next to each other in memory.
 *
 * A few particles far from the rest (one flung out of the bowl, falling) do not stretch the grid: when
 * the bounding box would need many more cells than there are particles, the grid covers the bulk (all
 * but the outermost 1 % along each axis) and the others go to its border cells.  That keeps the
 * search exact: clamping coordinates never moves two points further apart, so particles within the
 * cutoff stay in neighbouring cells.  Only when the bulk itself is that sparse does the cell edge grow
 * beyond the size asked for.  Either way memory stays O(N).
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
        size = minimumSize;
        const double maxCells = std::max(4096.0, 4.0 * n);
        auto cellsFor = [&](const OpenMM::Vec3& a, const OpenMM::Vec3& b) {
            double cells = 1.0;
            for (int d = 0; d < 3; d++)
                cells *= std::floor((b[d] - a[d]) / size) + 1.0;
            return cells;
        };
        clamped = false;
        if (cellsFor(lo, hi) > maxCells && n >= 100) {
            const int k = n / 100;
            std::vector<double>& c = scratch;
            for (int d = 0; d < 3; d++) {
                c.resize(n);
                for (int i = 0; i < n; i++)
                    c[i] = x[i][d];
                std::nth_element(c.begin(), c.begin() + k, c.end());
                lo[d] = c[k];
                std::nth_element(c.begin(), c.begin() + (n - 1 - k), c.end());
                hi[d] = c[n - 1 - k];
            }
            clamped = true;
        }
        while (cellsFor(lo, hi) > maxCells)
            size *= 1.01 * std::cbrt(cellsFor(lo, hi) / maxCells);
        origin = lo;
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
    /** Could a particle lie in the box [lo, hi]? (Always, when some particles lie outside the grid.) */
    bool overlaps(const OpenMM::Vec3& lo, const OpenMM::Vec3& hi) const {
        if (clamped)
            return true;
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
    bool clamped = false;   // some particles lie outside the grid's box, in its border cells
    int dims[3] = {0, 0, 0};
    std::vector<int> cellStart;         // CSR over cells into sortedParticles
    std::vector<int> sortedParticles;   // particle indices, cell by cell
    std::vector<OpenMM::Vec3> sortedPositions;  // their positions, in the same order
    std::vector<int> particleCell;      // the cell of each particle

private:
    std::vector<int> fill;
    std::vector<double> scratch;
};

} // namespace OpenMMDem

#endif
