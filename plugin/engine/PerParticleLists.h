#ifndef OPENMMDEM_PERPARTICLELISTS_H_
#define OPENMMDEM_PERPARTICLELISTS_H_

// The engine's way of building a CSR list per particle on its threads, each particle's entries collected
// on its own (the wall candidates; the pair list finds each pair once, from either particle, and places
// them itself: DemEngine::buildPairList).
#include "DemEngine.h"
#include "DemParallel.h"

namespace OpenMMDem {

template <class Collect>
inline void DemEngine::buildPerParticleLists(Collect collect, std::vector<int>& start, std::vector<int>& entries) {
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

} // namespace OpenMMDem

#endif
