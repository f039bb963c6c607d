// engine/spin_barrier.hpp: the step's barrier, which never enters the kernel.
#include "engine/spin_barrier.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <cstdint>
#include <vector>

namespace granjet {
namespace {

TEST(SpinBarrier, EveryThreadSeesWhatTheOthersWroteBeforeIt) {
  // Each round, every thread writes its slot, waits, checks every slot of the
  // round, and waits again before the next round overwrites them. A barrier
  // that let a thread through early (a count reset too late, a stale
  // generation) shows up as a slot of the wrong round.
  constexpr int kThreads = 2, kRounds = 20000;
  SpinBarrier barrier;
  std::vector<std::int64_t> slot(kThreads * 16, -1);  // one line per thread
  std::int64_t wrong = 0, rounds_seen = 0;
#pragma omp parallel num_threads(kThreads) reduction(+ : wrong, rounds_seen)
  {
    const int t = omp_get_thread_num();
    const unsigned n = unsigned(omp_get_num_threads());
    for (int r = 0; r < kRounds; ++r) {
      slot[std::size_t(t) * 16] = r;
      barrier.wait(n);
      for (unsigned k = 0; k < n; ++k) wrong += slot[k * 16] != r;
      ++rounds_seen;
      barrier.wait(n);
    }
  }
  EXPECT_EQ(wrong, 0);
  EXPECT_GE(rounds_seen, std::int64_t(kRounds));
}

TEST(SpinBarrier, OneThreadPassesAtOnce) {
  SpinBarrier barrier;
  for (int k = 0; k < 1000; ++k) barrier.wait(1);
  SUCCEED();
}

}  // namespace
}  // namespace granjet
