// What reading the other thread's slots costs, and what mirrors of them save
// (perf/STEP.md, fifteenth session; engine: Simulation::plan_mirrors). Two
// threads update their halves of 24 arrays in place (an AB2-like pass, spin
// barrier between the phases), and before that each reads F slots scattered
// over the other's half, 9 fields each (the far ends of the pairs across the
// cut, as the contact pass reads them):
//   none    no reads (the floor);
//   direct  in place: every line read is one the owner writes at every step;
//   mirror  from a contiguous copy the owner writes after its update.
// Microseconds per iteration, the slower thread's.
//
//   build/bench/micro_mirror_slots none|direct|mirror [F]   (F = 400)
//   e.g. for m in none direct mirror; do build/bench/micro_mirror_slots $m 200; done
#include <omp.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "engine/spin_barrier.hpp"

namespace {
constexpr std::size_t kSlots = 4400, kCut = 2200;  // ~the impact flow's simulated slots
constexpr int kArrays = 24, kFields = 9, kSteps = 20000;
}  // namespace

int main(int argc, char** argv) {
  const char* mode = argc > 1 ? argv[1] : "direct";
  const bool none = std::strcmp(mode, "none") == 0, mirror = std::strcmp(mode, "mirror") == 0;
  if (!none && !mirror && std::strcmp(mode, "direct") != 0) {
    std::fprintf(stderr, "usage: %s none|direct|mirror [slots read per thread]\n", argv[0]);
    return 2;
  }
  const std::size_t F = std::min<std::size_t>(argc > 2 ? std::size_t(std::atoi(argv[2])) : 400, kCut);
  // 64-byte aligned and staggered like engine/particles.hpp's StaggeredArray.
  std::vector<double*> a(kArrays);
  for (int k = 0; k < kArrays; ++k) {
    a[k] = static_cast<double*>(std::aligned_alloc(64, (kSlots + 64 * kArrays + 64) * sizeof(double))) + 8 * k + 8;
    for (std::size_t i = 0; i < kSlots; ++i) a[k][i] = 1.0 + 1e-6 * double(i);
  }
  // far[t]: the F slots of the other half that thread t reads, ascending.
  std::vector<unsigned> far[2];
  std::srand(7);
  for (int t = 0; t < 2; ++t) {
    std::vector<char> taken(kSlots, 0);
    while (far[t].size() < F) {
      const std::size_t r = std::size_t(std::rand());
      const unsigned s = unsigned(t == 0 ? kCut + r % (kSlots - kCut) : r % kCut);
      if (!taken[s]) taken[s] = 1, far[t].push_back(s);
    }
    std::sort(far[t].begin(), far[t].end());
  }
  // copy[o]: owner o's mirrors of the slots the other thread reads, far[1 - o].
  std::vector<double> copy[2] = {std::vector<double>(kFields * F), std::vector<double>(kFields * F)};
  granjet::SpinBarrier barrier;
  double sink = 0, seconds[2] = {0, 0};
#pragma omp parallel num_threads(2) reduction(+ : sink)
  {
    const int t = omp_get_thread_num();
    const std::size_t b = t == 0 ? 0 : kCut, e = t == 0 ? kCut : kSlots;
    const double t0 = omp_get_wtime();
    for (int step = 0; step < kSteps; ++step) {
      if (mirror) {
        const double* m = copy[1 - t].data();
        for (std::size_t k = 0; k < kFields * F; ++k) sink += m[k];
      } else if (!none) {
        for (const unsigned s : far[t])
          for (int f = 0; f < kFields; ++f) sink += a[f][s];
      }
      barrier.wait(2);
      for (std::size_t i = b; i < e; ++i)
        for (int k = 0; k < kArrays; k += 2) a[k][i] = a[k][i] * 0.999999 + a[k + 1][i] * 1e-7;
      if (mirror) {
        double* m = copy[t].data();
        const auto& mine = far[1 - t];
        for (int f = 0; f < kFields; ++f)
          for (std::size_t k = 0; k < F; ++k) m[std::size_t(f) * F + k] = a[f][mine[k]];
      }
      barrier.wait(2);
    }
    seconds[t] = omp_get_wtime() - t0;
  }
  std::printf("%s, %zu slots read per thread: %.2f us per iteration (threads %.2f, %.2f)\n", mode, F,
              1e6 * std::max(seconds[0], seconds[1]) / kSteps, 1e6 * seconds[0] / kSteps, 1e6 * seconds[1] / kSteps);
  return sink == 42.0;
}
