// What the boundary between two threads' slot ranges costs on this VM
// (perf/STEP.md, tenth session). Two threads update their halves of 24
// separately allocated arrays in place (an AB2-like pass, 256 slots per
// timed chunk, spin barrier per iteration), as the step's gather + AB2
// does. Nothing is shared but the range boundary, yet the first chunk of
// thread 1 costs ~4x the others: thread 0's ascending streams end at the
// cut, the hardware prefetchers run on past it into lines that thread 1
// writes, and each of those lines then has to come back. With thread 0
// running its range downwards ("down"), the prefetchers run away from the
// cut and the first chunk of thread 1 costs what the others do. "reads"
// adds what the step has on top: thread 1 reads 300 random slots of
// thread 0's last 600 (the far ends of pairs that straddle the cut), and
// thread 0's last chunks slow down the same way. "gap N" starts thread 1's
// range N slots after thread 0's end (nobody touches those): 256 slots
// (2 KB of each array) were enough for thread 1's first chunk to cost what
// the others do (eleventh session: 13.8-16.0 ns up, 5.3 ns with 256 or 512,
// 8.1 with 128, 10.8 with 64).
//
//   build/bench/micro_range_boundary up|down|reads|gap [N]   (built with the benchmarks)
#include <omp.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "engine/spin_barrier.hpp"

namespace {
constexpr std::size_t kSlots = 6800 + 4096, kCut = 3392, kChunk = 256;  // the impact flow's ~6,800 active slots
constexpr int kArrays = 24, kSteps = 20000;
}  // namespace

int main(int argc, char** argv) {
  const char* mode = argc > 1 ? argv[1] : "up";
  const bool down = std::strcmp(mode, "down") == 0, reads = std::strcmp(mode, "reads") == 0;
  const std::size_t gap = std::strcmp(mode, "gap") == 0 ? std::size_t(argc > 2 ? std::atoi(argv[2]) : 512) : 0;
  if (!down && !reads && !gap && std::strcmp(mode, "up") != 0) {
    std::fprintf(stderr, "usage: %s up|down|reads|gap [slots]\n", argv[0]);
    return 2;
  }
  // 64-byte aligned and staggered like engine/particles.hpp's StaggeredArray.
  std::vector<double*> a(kArrays);
  for (int k = 0; k < kArrays; ++k) {
    a[k] = static_cast<double*>(std::aligned_alloc(64, (kSlots + 64 * kArrays + 64) * sizeof(double))) + 8 * k + 8;
    for (std::size_t i = 0; i < kSlots; ++i) a[k][i] = 1.0 + 1e-6 * double(i);
  }
  std::vector<unsigned> far_ends(300);
  std::srand(7);
  for (auto& s : far_ends) s = unsigned(kCut - 1 - std::size_t(std::rand()) % 600);
  const std::size_t chunks = (kSlots + kChunk - 1) / kChunk + 2;
  std::vector<double> seconds(2 * chunks, 0.0);
  granjet::SpinBarrier barrier;
  double sink = 0;
#pragma omp parallel num_threads(2) reduction(+ : sink)
  {
    const int t = omp_get_thread_num();
    const std::size_t b = t == 0 ? 0 : kCut + gap, e = t == 0 ? kCut : 6800 + gap, n_chunks = (e - b + kChunk - 1) / kChunk;
    auto update = [&](std::size_t i) {
      for (int k = 0; k < kArrays; k += 2) a[k][i] = a[k][i] * 0.999999 + a[k + 1][i] * 1e-7;
    };
    for (int step = 0; step < kSteps; ++step) {
      if (reads && t == 1)
        for (unsigned s : far_ends)
          for (int k = 0; k < 9; ++k) sink += a[k][s];
      barrier.wait(2);
      for (std::size_t c = 0; c < n_chunks; ++c) {
        const bool reverse = down && t == 0;
        const std::size_t cb = b + kChunk * (reverse ? n_chunks - 1 - c : c), ce = std::min(e, cb + kChunk);
        const double t0 = omp_get_wtime();
        if (reverse) {
          for (std::size_t i = ce; i-- > cb;) update(i);
        } else {
          for (std::size_t i = cb; i < ce; ++i) update(i);
        }
        seconds[std::size_t(t) * chunks + (cb - b) / kChunk] += omp_get_wtime() - t0;
      }
      barrier.wait(2);
    }
  }
  std::printf("%s: ns per slot and step, by chunk (the cut is at slot %zu)\n", mode, kCut);
  for (int t = 0; t < 2; ++t) {
    const std::size_t b = t == 0 ? 0 : kCut + gap, e = t == 0 ? kCut : 6800 + gap;
    for (std::size_t cb = b; cb < e; cb += kChunk) {
      const std::size_t ce = std::min(e, cb + kChunk);
      std::printf("  thread %d slots %4zu-%4zu %6.2f\n", t, cb, ce,
                  1e9 * seconds[std::size_t(t) * chunks + (cb - b) / kChunk] / kSteps / double(ce - cb));
    }
  }
  return sink == 42.0;
}
