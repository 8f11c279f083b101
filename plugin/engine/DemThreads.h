#ifndef OPENMMDEM_DEMTHREADS_H_
#define OPENMMDEM_DEMTHREADS_H_

/*
 * The worker threads of the CPU kernels: T-1 threads besides the calling one, which waits for work by
 * spinning for a short while before it sleeps.
 *
 * Why not OpenMM's ThreadPool: its workers sleep on a condition variable after every task, and waking
 * them costs about 55 microseconds per execute()+waitForThreads() on this project's 2-core machine
 * (measured with 1 and 2 threads alike), against 1-2 ms for a whole DEM step of 18,000 particles with
 * three parallel phases.  Here the calling thread takes part as thread 0 and the workers catch the next
 * phase while they still spin; they sleep after SpinSeconds without work, so they leave the cores to
 * OpenMM's own threads (a CustomNonbondedForce) and to an idle process.
 */

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>
#include <vector>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define OPENMMDEM_CPU_RELAX() _mm_pause()
#else
#define OPENMMDEM_CPU_RELAX() std::this_thread::yield()
#endif

namespace OpenMMDem {

class DemThreads {
public:
    explicit DemThreads(int numThreads) : numThreads(numThreads < 1 ? 1 : numThreads) {
        for (int t = 1; t < this->numThreads; t++)
            workers.emplace_back([this, t]() { workerLoop(t); });
    }
    ~DemThreads() {
        {
            std::lock_guard<std::mutex> lock(mutex);
            stopping.store(true);
            generation.fetch_add(1);
        }
        wake.notify_all();
        for (std::thread& w : workers)
            w.join();
    }
    DemThreads(const DemThreads&) = delete;
    DemThreads& operator=(const DemThreads&) = delete;

    int getNumThreads() const { return numThreads; }

    /** Call f(t) for t = 0 .. T-1, f(0) on the calling thread, and return when all have returned. */
    template <class F> void run(F& f) {
        if (numThreads == 1) {
            f(0);
            return;
        }
        context = &f;
        invoke = [](void* c, int t) { (*static_cast<F*>(c))(t); };
        remaining.store(numThreads - 1);
        generation.fetch_add(1);               // seq_cst: ordered against the sleepers check below
        if (sleepers.load() > 0) {
            std::lock_guard<std::mutex> lock(mutex);
            wake.notify_all();
        }
        f(0);
        for (int spins = 0; remaining.load(std::memory_order_acquire) != 0; spins++) {
            if (spins < 4000)
                OPENMMDEM_CPU_RELAX();
            else
                std::this_thread::yield();   // a worker was descheduled: let it run
        }
    }

private:
    static constexpr double SpinSeconds = 3e-5;   // longer than the gaps between the phases of a step

    void workerLoop(int t) {
        std::uint64_t seen = 0;
        for (;;) {
            auto started = std::chrono::steady_clock::now();
            for (int spins = 0; generation.load(std::memory_order_acquire) == seen; spins++) {
                OPENMMDEM_CPU_RELAX();
                if ((spins & 63) == 63 &&
                    std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count() > SpinSeconds) {
                    std::unique_lock<std::mutex> lock(mutex);
                    sleepers.fetch_add(1);   // seq_cst, then the predicate reads generation again
                    wake.wait(lock, [&]() { return generation.load() != seen; });
                    sleepers.fetch_sub(1);
                    break;
                }
            }
            seen = generation.load(std::memory_order_acquire);
            if (stopping.load())
                return;
            invoke(context, t);
            remaining.fetch_sub(1, std::memory_order_release);
        }
    }

    const int numThreads;
    std::vector<std::thread> workers;
    std::atomic<std::uint64_t> generation{0};
    std::atomic<int> remaining{0}, sleepers{0};
    std::atomic<bool> stopping{false};
    void* context = nullptr;
    void (*invoke)(void*, int) = nullptr;
    std::mutex mutex;
    std::condition_variable wake;
};

} // namespace OpenMMDem

#endif
