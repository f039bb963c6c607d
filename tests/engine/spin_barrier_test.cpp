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
  std::int64_t wrong = 0;
  int team = 0;
#pragma omp parallel num_threads(kThreads) reduction(+ : wrong)
  {
    const int t = omp_get_thread_num();
    const unsigned n = unsigned(omp_get_num_threads());
#pragma omp master
    team = int(n);
    for (int r = 0; r < kRounds; ++r) {
      slot[std::size_t(t) * 16] = r;
      barrier.wait(n);
      for (unsigned k = 0; k < n; ++k) wrong += slot[k * 16] != r;
      barrier.wait(n);
    }
  }
  ASSERT_EQ(team, kThreads) << "the barrier was not tested across threads";
  EXPECT_EQ(wrong, 0);
}

TEST(SpinBarrier, OneThreadPassesAtOnce) {
  SpinBarrier barrier;
  for (int k = 0; k < 1000; ++k) barrier.wait(1);
  SUCCEED();
}

}  // namespace
}  // namespace granjet
