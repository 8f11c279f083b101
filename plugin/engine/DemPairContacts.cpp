// Pair contacts: the two-pass walk over the pair list (touching entries found without branches and
// batched, their evaluation prefetched) and the contact law applied to each.
#include "ContactEvaluation.h"
#include "DemEngine.h"
#include <algorithm>
#include <cmath>

using namespace OpenMMDem;
using namespace OpenMM;
using namespace OpenMMDem::ContactLaws;
using namespace OpenMMDem::TriangleGeometry;

void DemEngine::computePairs(int begin, int end, const EvaluationState& state, Vec3* forces, Vec3* torque, char* touched,
                             ThreadScratch& out) {
    // The first pass's variants, chosen once per call: a flag tested per list entry costs about as much
    // as the rest of the entry's test.
    const bool advance = anyFriction && historyDt > 0.0;
    if (anyBridge)
        advance ? computePairsWith<true, true>(begin, end, state, forces, torque, touched, out)
                : computePairsWith<true, false>(begin, end, state, forces, torque, touched, out);
    else
        advance ? computePairsWith<false, true>(begin, end, state, forces, torque, touched, out)
                : computePairsWith<false, false>(begin, end, state, forces, torque, touched, out);
}

template <bool Wet, bool Advance>
void DemEngine::computePairsWith(int begin, int end, const EvaluationState& state, Vec3* forces, Vec3* torque, char* touched,
                                 ThreadScratch& out) {
    // Local pointers: the force arrays could alias the members as far as the compiler knows, and it would
    // reload every member pointer after each store.
    // Everything in row order (EvaluationState): positions, radii, velocities, spins, and the forces and
    // torques written, laid out along the list.
    const Vec3* __restrict xs = rowX;
    const double* __restrict radS = rowRadius.data();
    const RowConstants* __restrict constantsS = rowConstants.data();
    const Vec3* __restrict vHist = state.rowVHist;
    const Vec3* __restrict vDamp = state.rowVDamp;
    const Vec3* __restrict wHist = state.rowWHist;
    const Vec3* __restrict wDamp = state.rowWDamp;
    // Pass 1 walks the near list (DemEngine.h): each row's entries that may touch, in the row's order.
    const int* __restrict near = nearEntry.data();
    const int* __restrict nearCount = this->nearCount.data();
    const int* __restrict nearBegin = this->nearBegin.data();
    const DemContactParameters* __restrict laws = pairLaws.data();
    const int materials = numMaterials;
    const bool history = anyFriction;
    // The integrator's in-step evaluation (historyDt > 0) is committed right after it, so it updates the
    // springs in place; any other evaluation (getState, historyDt = 0) reads them and writes nothing.
    // A spring is valid only while its entry is active, so ending a contact just clears the flag.
    // (Advance: history && historyDt > 0, chosen by computePairs.)
    constexpr bool advance = Advance;
    Vec3* xiStore = history ? pairXi.data() : nullptr;
    char* active = history ? pairActive.data() : nullptr;
    // Liquid bridges (only in a scene that has them): an entry is evaluated while its particles touch or a
    // bridge joins them, which forms on touching and holds until the gap exceeds the rupture distance.  The
    // in-step evaluation updates the flags in place, as it does the springs.  (Wet: anyBridge.)
    constexpr bool wet = Wet;
    const bool advanceBridges = wet && historyDt > 0.0;
    char* bridge = wet ? pairBridge.data() : nullptr;
    // whether the entry's pair is joined by a bridge now (the committed flag, or a touch that forms one)
    auto bridged = [&](int row, int jRow, int e, double d2, double sumR, bool touching) {
        const double rupture = laws[constantsS[row].material * materials + constantsS[jRow].material].ruptureDistance;
        const double reach = sumR + rupture;
        return rupture > 0.0 && (touching || (bridge[e] && d2 <= reach * reach));
    };
    // Pass 1 walks the block's near-list entries as one run (a loop per row would end, at a mispredicted
    // branch, after a number of entries that varies from row to row) and finds the touching ones without
    // branches (most entries are not in contact, and a branch on each would be mispredicted a good part
    // of the time).  It collects them, as (entry, row), into a batch of PairBatch contacts, then asks for
    // what their evaluation will read: the springs, scattered over an array with one slot per list entry,
    // and both particles' velocities, forces and torques.  Pass 2 evaluates the previous batch only after
    // the next one is collected, so that all of it is on its way from memory meanwhile.  A batch counts
    // contacts, not rows: in a loose, stirred bed only one row in five has a contact, and a fixed number of
    // rows ahead left too few loads in flight to hide the memory of a large system.
    constexpr int Batch = PairBatch;
    if ((int) out.found.size() < 6 * Batch)
        out.found.resize(6 * Batch);
    // batch b: the entries of its contacts, their rows, then their partners' rows (from the near list, so
    // that no contact reads the pair list's partner index, an array as long as the whole list)
    int* batches[2] = {out.found.data(), out.found.data() + 3 * Batch};
    // Into the second-level cache (locality 1): a batch asks for a few hundred lines, more than the first
    // level holds beside the rows that pass 1 streams through.  The rows' own state needs no asking: pass 1
    // goes through the rows in order, which the hardware follows.
    auto prefetchParticle = [&](int p) {
        __builtin_prefetch(&vHist[p], 0, 1);
        __builtin_prefetch(&vDamp[p], 0, 1);
        __builtin_prefetch(&forces[p], 1, 1);
        __builtin_prefetch(&torque[p], 1, 1);
        if (wHist != nullptr)
            __builtin_prefetch(&wHist[p], 0, 1);
        if (wDamp != nullptr)
            __builtin_prefetch(&wDamp[p], 0, 1);
        __builtin_prefetch(&constantsS[p], 0, 1);
    };
    // The block's run of near-list entries (DemEngine.h)
    int next = end > begin ? nearBegin[begin] : 0;
    const int last = end > begin ? nearBegin[end - 1] + nearCount[end - 1] : 0;
    // The partner's position and radius of the entry PartnerAhead entries on are asked for too: a partner's
    // row lies up to a cross-section of the cell grid ahead of its entry's row, beyond the rows that the
    // hardware has streamed in, and in a bed larger than the cache each such read would wait on memory.
    constexpr int PartnerAhead = 32;
    auto collectBatch = [&](int* __restrict batch) {
        int* __restrict entries = batch;
        int* __restrict rowsOf = batch + Batch;
        int* __restrict partnersOf = batch + 2 * Batch;
        int count = 0;
        for (; next < last && count < Batch; next++) {
            const int* __restrict entry = near + NearEntryInts * (size_t) next;
            const int e = entry[0], jRow = entry[1], row = entry[2];
            if (next + PartnerAhead < last) {
                const int partnerAhead = entry[NearEntryInts * PartnerAhead + 1];
                __builtin_prefetch(&xs[partnerAhead]);
                __builtin_prefetch(&radS[partnerAhead]);
            }
            const double dx0 = xs[row][0] - xs[jRow][0], dx1 = xs[row][1] - xs[jRow][1], dx2 = xs[row][2] - xs[jRow][2];
            const double sumR = radS[row] + radS[jRow];
            const double d2 = dx0 * dx0 + dx1 * dx1 + dx2 * dx2;
            const bool inContact = d2 < sumR * sumR;
            entries[count] = e;
            rowsOf[count] = row;
            partnersOf[count] = jRow;
            if (advance)
                active[e] &= (char) inContact;
            if (wet) {
                const bool joined = bridged(row, jRow, e, d2, sumR, inContact);
                if (advanceBridges)
                    bridge[e] = (char) joined;
                count += inContact || joined;
            }
            else
                count += inContact;
        }
        for (int k = 0; k < count; k++) {
            const int e = entries[k];
            if (history)
                __builtin_prefetch(&xiStore[e], 1, 1);
            prefetchParticle(partnersOf[k]);
        }
        return count;
    };
    if ((int) out.pairStages.size() < Batch)
        out.pairStages.resize(Batch);
    PairContactStage* __restrict stages = out.pairStages.data();
    double energy = 0.0, maxOverlap = out.maxOverlap;
    double normalDamping = 0.0, tangentialDamping = 0.0, sliding = 0.0, rolling = 0.0;
    double capillary = 0.0, bridgeViscous = 0.0;
    int contacts = 0, bridges = 0, gaps = 0;
    int current = 0, currentCount = collectBatch(batches[0]);
    while (currentCount > 0) {
        const int nextCount = collectBatch(batches[1 - current]);
        const int* __restrict batchEntries = batches[current];
        const int* __restrict batchRows = batches[current] + Batch;
        const int* __restrict batchPartners = batches[current] + 2 * Batch;
        // The batch's contacts in stages, each run over all of them: their distances; the rest of their
        // geometry and kinematics; the first part of their laws; the tangential forces' lengths; the second
        // part and the sums.  A stage's work per contact is short enough that the processor overlaps
        // consecutive contacts' chains of square roots and divisions, which it cannot across one whole
        // contact's evaluation; the distances and the lengths are square roots that wait on nothing else.
        for (int k = 0; k < currentCount; k++) {
            const int row = batchRows[k], jRow = batchPartners[k];
            PairContactStage& c = stages[k];
            const Vec3 dx = xs[row] - xs[jRow];
            const double d2 = dx.dot(dx), d = std::sqrt(d2);
            c.separation = dx;
            c.distance2 = d2;
            c.distance = d;
            c.inverseDistance = 1.0 / d;
        }
        for (int k = 0; k < currentCount; k++) {
            const int row = batchRows[k];
            PairContactStage& c = stages[k];
            // i and j: the rows of the two particles
            const int i = row, jRow = batchPartners[k], j = jRow;
            const double ri = radS[row], rj = radS[jRow];
            const Vec3 dx = c.separation;
            const double d2 = c.distance2, sumR = ri + rj;
            const double d = c.distance, inverseD = c.inverseDistance;
            DemContactInput& s = c.input;
            const RowConstants &ci = constantsS[row], &cj = constantsS[jRow];
            c.law = &laws[ci.material * materials + cj.material];
            c.sumRadii = sumR;
            // wet: an entry may be a bridge across a gap, without a contact (and without a spring)
            c.touching = !wet || d2 < sumR * sumR;
            s.normal = dx * inverseD;
            s.overlap = sumR - d;
            s.armI = 0.5 * (d2 + ri * ri - rj * rj) * inverseD;   // contactPlaneDistance without a division
            s.armJ = d - s.armI;
            const double mi = ci.mass, mj = cj.mass;
            // a fixed particle (mass 0) is infinitely heavy, as a wall: m* is the other's mass
            s.effectiveMass = mi == 0.0 || mj == 0.0 ? mi + mj : mi * mj / (mi + mj);
            s.effectiveRadius = ri * rj / sumR;
            s.circleDistance = d;
            s.radiusI = ri;
            s.radiusJ = rj;
            s.rollingInverseInertia = ci.inverseInertia + cj.inverseInertia;
            const Vec3& n = s.normal;
            s.historyVelocity = vHist[i] - vHist[j];
            s.dampingVelocity = vDamp[i] - vDamp[j];
            s.relativeSpin = Vec3();
            if (wHist != nullptr) {
                const Vec3 &wi = wHist[i], &wj = wHist[j];
                s.historyVelocity += wi.cross(n * (-s.armI)) - wj.cross(n * s.armJ);
            }
            if (wDamp != nullptr) {
                const Vec3 &wi = wDamp[i], &wj = wDamp[j];
                s.dampingVelocity += wi.cross(n * (-s.armI)) - wj.cross(n * s.armJ);
                s.relativeSpin = wi - wj;
            }
        }
        for (int k = 0; k < currentCount; k++) {
            const int e = batchEntries[k];
            PairContactStage& c = stages[k];
            c.xi = history && active[e] ? xiStore[e] : Vec3();
            if (c.touching)
                beginContact(*c.law, c.input, c.xi, historyDt, c.output, c.trial);
        }
        for (int k = 0; k < currentCount; k++) {
            PairContactStage& c = stages[k];
            if (c.touching)
                measureContact(*c.law, c.trial);
        }
        for (int k = 0; k < currentCount; k++) {
            const int row = batchRows[k], e = batchEntries[k];
            PairContactStage& c = stages[k];
            const int i = row, jRow = batchPartners[k], j = jRow;
            const DemContactInput& s = c.input;
            const double d2 = c.distance2, sumR = c.sumRadii;
            const DemContactParameters& p = *c.law;
            Vec3& xi = c.xi;
            const bool touching = c.touching;
            DemContactOutput r = DemContactOutput();
            if (touching) {
                finishContact(p, s, xi, historyDt, guardDt, c.output, c.trial);
                r = c.output;
            }
            if (r.normalForce != r.normalForce)
                noteLawFault(p, s, out);
            if (wet && bridged(row, jRow, e, d2, sumR, touching)) {
                const DemBridgeOutput b = demEvaluateBridge(&p, &s, historyDt);
                r.forceOnI += s.normal * b.normalForce;
                capillary += b.capillaryWork;
                bridgeViscous += b.viscousWork;
                bridges++;
            }
            if (advance) {
                xiStore[e] = touching ? xi : Vec3();
                active[e] = (char) touching;
            }
            forces[i] += r.forceOnI;
            forces[j] -= r.forceOnI;
            torque[i] += r.torqueOnI;
            torque[j] += r.torqueOnJ;
            if (touched != nullptr)
                touched[i] = touched[j] = 1;
            energy += r.energy;
            normalDamping += r.normalDamping;
            tangentialDamping += r.tangentialDamping;
            sliding += r.sliding;
            rolling += r.rolling;
            maxOverlap = std::max(maxOverlap, s.overlap);
            gaps += !touching;
        }
        contacts += currentCount;
        current = 1 - current;
        currentCount = nextCount;
    }
    out.energy += energy;
    out.dissipation[0] += normalDamping;
    out.dissipation[1] += tangentialDamping;
    out.dissipation[2] += sliding;
    out.dissipation[3] += rolling;
    out.pairContacts += contacts - gaps;   // touching ones; a bridge across a gap counts in bridges
    out.dissipation[4] += capillary;
    out.dissipation[5] += bridgeViscous;
    out.bridges += bridges;
    out.maxOverlap = maxOverlap;
}
