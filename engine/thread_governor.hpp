// Whether a run's steps go faster on all the threads it may use or on one.
//
// The results do not depend on the thread count (DESIGN.md, determinism), so
// a run may change it at any step. On a shared VM the second core is not
// always worth it: on the Zen 4 host of the thirteenth session a whole
// 2-thread run took 10-21 s and a 1-thread run 15.5-17.7 s within one hour,
// so in the host's slow moments two threads made a run slower than one
// (perf/STEP.md). The governor times windows of steps, runs one window on
// the other choice now and then (less often each time the choice holds),
// and keeps whichever was faster by a clear margin.
#pragma once
#include <algorithm>
#include <cstdint>

namespace granjet {

class ThreadGovernor {
 public:
  static constexpr std::int64_t kWindow = 512;  // steps per timed window (~0.05 s at 100 us a step)
  static constexpr int kFirstGap = 2;           // windows on the choice before the first probe
  static constexpr int kMaxGap = 64;            // ... and at most, once the choice has held
  static constexpr double kSwitch = 0.9;        // a probe must take < 0.9 x the choice's time to win

  /// `threads`: the most a step may use (1: nothing to choose).
  explicit ThreadGovernor(int threads) : most_(std::max(1, threads)), choice_(most_) {}

  /// The thread limit for the next window, from the last one: its seconds
  /// per step, and whether it can be compared with the others (no
  /// checkpoint written in it, and enough work for more than one thread
  /// throughout).
  int next(double seconds_per_step, bool comparable) {
    if (most_ == 1) return 1;
    if (!comparable) {
      probing_ = false;  // a void probe is tried again after the gap
      since_probe_ = 0;
      return choice_;
    }
    if (probing_) {
      probing_ = false;
      since_probe_ = 0;
      if (seconds_per_step < kSwitch * choice_seconds_) {
        choice_ = other(), gap_ = kFirstGap, choice_seconds_ = seconds_per_step;
      } else {
        gap_ = std::min(kMaxGap, 2 * gap_);
      }
      return choice_;
    }
    choice_seconds_ = seconds_per_step;
    if (++since_probe_ >= gap_) {
      probing_ = true;
      return other();
    }
    return choice_;
  }

  int choice() const { return choice_; }
  bool probing() const { return probing_; }

 private:
  int other() const { return choice_ == 1 ? most_ : 1; }

  int most_, choice_;
  int gap_ = kFirstGap, since_probe_ = 0;
  bool probing_ = false;
  double choice_seconds_ = 0;
};

}  // namespace granjet
