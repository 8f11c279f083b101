#ifndef OPENMMDEM_DEMPARALLEL_H_
#define OPENMMDEM_DEMPARALLEL_H_

/*
 * What the engine and the integrator need for their parallel loops: run a callable once on every thread
 * of a DemThreads (none: once, here, as thread 0 of 1), a barrier between the phases of one such call,
 * and contiguous blocks of a range.
 */

#include "DemThreads.h"
#include <algorithm>
#include <atomic>
#include <thread>
#include <vector>

namespace OpenMMDem {

inline int numThreadsOf(const DemThreads* pool) { return pool == nullptr ? 1 : pool->getNumThreads(); }

/** Call f(thread) for thread = 0 .. numThreadsOf(pool)-1, in parallel, and return when all are done. */
template <class F> void runOnThreads(DemThreads* pool, F&& f) {
    if (pool == nullptr)
        f(0);
    else
        pool->run(f);
}

/**
 * A barrier for the T threads of one runOnThreads call: lets one task hold several phases without
 * handing control back to the pool.  It spins briefly, then yields, so an oversubscribed machine still makes progress.
 */
class SpinBarrier {
public:
    explicit SpinBarrier(int threads) : threads(threads), waiting(0), generation(0) {}
    void wait() {
        if (threads == 1)
            return;
        int gen = generation.load(std::memory_order_acquire);
        if (waiting.fetch_add(1, std::memory_order_acq_rel) == threads - 1) {
            waiting.store(0, std::memory_order_relaxed);
            generation.fetch_add(1, std::memory_order_acq_rel);
            return;
        }
        for (int spins = 0; generation.load(std::memory_order_acquire) == gen; spins++)
            if (spins > 2000)
                std::this_thread::yield();
    }
private:
    const int threads;
    std::atomic<int> waiting, generation;
};

/** Block t of T of [0, n): contiguous, in order, sizes differing by at most one. */
inline void blockOf(int n, int t, int T, int& begin, int& end) {
    begin = (int) ((long long) n * t / T);
    end = (int) ((long long) n * (t + 1) / T);
}

/**
 * Split [0, n) into T contiguous blocks of about equal weight, where prefix[i] is the weight of items
 * before i (a non-decreasing array of n+1 entries, like a CSR start array).  split gets T+1 entries.
 */
template <class P> void splitByWeight(const P& prefix, int n, int T, std::vector<int>& split) {
    split.resize(T + 1);
    split[0] = 0;
    split[T] = n;
    double total = (double) prefix[n] - (double) prefix[0];
    for (int t = 1; t < T; t++) {
        double target = (double) prefix[0] + total * t / T;
        int lo = split[t - 1], hi = n;
        while (lo < hi) {  // first i with prefix[i] >= target
            int mid = (lo + hi) / 2;
            if ((double) prefix[mid] < target)
                lo = mid + 1;
            else
                hi = mid;
        }
        split[t] = lo;
    }
}

} // namespace OpenMMDem

#endif
