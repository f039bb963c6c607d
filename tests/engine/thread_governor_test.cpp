// The choice between one thread and all of them (engine/thread_governor.hpp),
// on made-up window times.
#include <gtest/gtest.h>

#include <functional>
#include <vector>

#include "engine/thread_governor.hpp"

namespace granjet {
namespace {

/// Feeds `windows` windows whose seconds per step depend on the thread limit
/// (and the window's index); returns the limits chosen, one per window.
std::vector<int> drive(ThreadGovernor& g, int windows, const std::function<double(int threads, int window)>& time) {
  std::vector<int> limits;
  int limit = 2;  // a run starts on all its threads
  for (int w = 0; w < windows; ++w) {
    limits.push_back(limit);
    limit = g.next(time(limit, w), true);
  }
  return limits;
}

int count(const std::vector<int>& v, int x, std::size_t from = 0) {
  int n = 0;
  for (std::size_t k = from; k < v.size(); ++k) n += v[k] == x;
  return n;
}

TEST(ThreadGovernor, OneThreadHasNothingToChoose) {
  ThreadGovernor g(1);
  for (int w = 0; w < 100; ++w) EXPECT_EQ(g.next(1.0, true), 1);
}

TEST(ThreadGovernor, KeepsAllThreadsWhenTheyAreFasterAndProbesLessAndLessOften) {
  ThreadGovernor g(2);
  const auto limits = drive(g, 1000, [](int t, int) { return t == 2 ? 1.0 : 1.6; });
  EXPECT_EQ(g.choice(), 2);
  // Probes after 2, 4, 8, 16, 32 windows, then every 64: ~20 in 1,000 windows.
  const int probes = count(limits, 1);
  EXPECT_GE(probes, 15);
  EXPECT_LE(probes, 25);
  EXPECT_LE(count(limits, 1, 500), 500 / ThreadGovernor::kMaxGap + 1) << "at most one probe per 64 windows late on";
}

TEST(ThreadGovernor, MovesToOneThreadWhenItIsClearlyFaster) {
  ThreadGovernor g(2);
  const auto limits = drive(g, 400, [](int t, int) { return t == 2 ? 1.25 : 1.0; });
  EXPECT_EQ(g.choice(), 1);
  EXPECT_EQ(limits[3], 1) << "the first probe (after two windows) wins";
  EXPECT_GE(count(limits, 1), 380) << "and one thread keeps winning the probes of two";
}

TEST(ThreadGovernor, ADifferenceWithinTheMarginDoesNotMove) {
  ThreadGovernor g(2);
  drive(g, 400, [](int t, int) { return t == 2 ? 1.0 : 0.95; });
  EXPECT_EQ(g.choice(), 2);
}

TEST(ThreadGovernor, AVoidWindowNeitherWinsNorCounts) {
  ThreadGovernor g(2);
  EXPECT_EQ(g.next(1.0, true), 2);
  EXPECT_EQ(g.next(1.0, true), 1);  // the probe window comes next
  EXPECT_TRUE(g.probing());
  EXPECT_EQ(g.next(0.1, false), 2) << "a void probe (a checkpoint in it) is not taken as a win";
  EXPECT_FALSE(g.probing());
  EXPECT_EQ(g.choice(), 2);
  EXPECT_EQ(g.next(1.0, true), 2);
  EXPECT_EQ(g.next(1.0, true), 1) << "probed again after the gap";
  EXPECT_EQ(g.next(0.5, true), 1) << "and this one wins";
  EXPECT_EQ(g.choice(), 1);
}

TEST(ThreadGovernor, FollowsTheMachineWhenItsSpeedChanges) {
  // All threads faster for 300 windows, then one thread (a host's slow phase).
  ThreadGovernor g(2);
  const auto limits = drive(g, 600, [](int t, int w) { return w < 300 ? (t == 2 ? 1.0 : 1.6) : (t == 2 ? 2.0 : 1.6); });
  EXPECT_EQ(g.choice(), 1);
  int switched = -1;
  for (int w = 300; w < 600 && switched < 0; ++w)
    if (limits[std::size_t(w)] == 1 && limits[std::size_t(w) + 1] == 1) switched = w;
  ASSERT_GE(switched, 300);
  EXPECT_LE(switched - 300, ThreadGovernor::kMaxGap + 1) << "within one probe gap of the change";
}

}  // namespace
}  // namespace granjet
