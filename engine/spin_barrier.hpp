// The step's barrier (engine/simulation.cpp). libgomp's barrier (the
// `gnu` OpenMP runtime, CMakeLists.txt) makes a futex system call each time,
// and a kernel entry on this VM costs several microseconds of the step's
// cache and TLB state (perf/STEP.md, sixth session; perf/micro/sync_cost.cpp).
// libomp's barrier spins too; this one does the same under either runtime,
// spinning on an atomic without entering the kernel. The waits it serves are a few microseconds between two
// phases of one step, where spinning costs nothing that would be used.
#pragma once
#include <atomic>
#include <cstdint>
#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif

namespace granjet {

class SpinBarrier {
 public:
  SpinBarrier() = default;
  // Between steps no thread is inside wait, so a copy (of a Simulation) is a
  // fresh barrier.
  SpinBarrier(const SpinBarrier&) {}
  SpinBarrier& operator=(const SpinBarrier&) { return *this; }
  /// Blocks until `n` threads (the same n for all) have called wait; what
  /// each wrote before it is visible to all after it (release / acquire).
  void wait(unsigned n) {
    const unsigned gen = generation_.load(std::memory_order_acquire);
    if (count_.fetch_add(1, std::memory_order_acq_rel) + 1 == n) {
      // No one can arrive at the next barrier before the generation moves,
      // so the count is reset in time.
      count_.store(0, std::memory_order_relaxed);
      generation_.store(gen + 1, std::memory_order_release);
      return;
    }
    while (generation_.load(std::memory_order_acquire) == gen) {
#if defined(__x86_64__) || defined(__i386__)
      _mm_pause();
#endif
    }
  }

 private:
  alignas(64) std::atomic<unsigned> count_{0};
  alignas(64) std::atomic<unsigned> generation_{0};
};

}  // namespace granjet
