// Chunk ranges for the threads of a step: each thread takes chunks from the
// front of its own range and, once that is empty, from the back of the
// others' (nearest first), so that a thread the host slows down, or whose
// range the cost model underestimated, is helped instead of waited for.
// Which thread computes a chunk never changes a result (DESIGN.md, the
// deterministic gather); only the time does.
#pragma once
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>

namespace granjet {

class WorkRanges {
 public:
  WorkRanges() = default;
  // A copy (of a Simulation) starts with no ranges: they are set per step.
  WorkRanges(const WorkRanges&) : WorkRanges() {}
  WorkRanges& operator=(const WorkRanges&) { return *this; }

  /// n ranges, all empty. Not thread-safe: before the parallel region.
  void reset(std::size_t n) {
    if (n > capacity_) ranges_ = std::make_unique<Range[]>(n), capacity_ = n;
    n_ = n;
    for (std::size_t r = 0; r < n; ++r) ranges_[r].v.store(0, std::memory_order_relaxed);
  }
  /// Range r holds the chunks [lo, hi). Not thread-safe: before the region.
  void set(std::size_t r, std::uint32_t lo, std::uint32_t hi) {
    ranges_[r].v.store(pack(lo, hi), std::memory_order_relaxed);
  }
  /// The next chunk for thread t (owner of range t): false when every range
  /// is empty. The chunks' data is published by the step's barriers, so the
  /// atomics only need to hand each chunk out once.
  bool next(std::size_t t, std::uint32_t& chunk) {
    if (t < n_ && take(ranges_[t], true, chunk)) return true;
    for (std::size_t k = 1; k < n_; ++k) {
      if (t + k < n_ && take(ranges_[t + k], false, chunk)) return true;
      if (t >= k && t - k < n_ && take(ranges_[t - k], false, chunk)) return true;
    }
    return false;
  }

 private:
  struct alignas(64) Range {
    std::atomic<std::uint64_t> v{0};  // lo << 32 | hi
  };
  static std::uint64_t pack(std::uint32_t lo, std::uint32_t hi) { return std::uint64_t(lo) << 32 | hi; }
  static bool take(Range& r, bool front, std::uint32_t& chunk) {
    std::uint64_t v = r.v.load(std::memory_order_relaxed);
    for (;;) {
      const std::uint32_t lo = std::uint32_t(v >> 32), hi = std::uint32_t(v);
      if (lo >= hi) return false;
      const std::uint64_t w = front ? pack(lo + 1, hi) : pack(lo, hi - 1);
      if (r.v.compare_exchange_weak(v, w, std::memory_order_relaxed)) {
        chunk = front ? lo : hi - 1;
        return true;
      }
    }
  }
  std::unique_ptr<Range[]> ranges_;
  std::size_t capacity_ = 0, n_ = 0;
};

}  // namespace granjet
