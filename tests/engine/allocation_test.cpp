// The step loop allocates nothing once its buffers have grown (issue: "a step
// loop with no allocation"): every operator new of this test binary is
// counted, and a warm simulation's steps and rebuilds must not add one.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "engine/config.hpp"
#include "engine/derived.hpp"
#include "engine/simulation.hpp"
#include "tests/scenes/scenes.hpp"

namespace {
std::atomic<long> g_allocations{0};

void* counted(std::size_t n, std::size_t align) {
  ++g_allocations;
  void* p = align > alignof(std::max_align_t) ? std::aligned_alloc(align, (n + align - 1) / align * align)
                                              : std::malloc(n ? n : 1);
  if (!p) throw std::bad_alloc();
  return p;
}
}  // namespace

void* operator new(std::size_t n) { return counted(n, 0); }
void* operator new[](std::size_t n) { return counted(n, 0); }
void* operator new(std::size_t n, std::align_val_t a) { return counted(n, std::size_t(a)); }
void* operator new[](std::size_t n, std::align_val_t a) { return counted(n, std::size_t(a)); }
// The nothrow forms too (std::stable_sort's buffer uses them): under ASan they
// would otherwise come from the sanitizer's allocator and be freed here.
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  try { return counted(n, 0); } catch (...) { return nullptr; }
}
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept {
  try { return counted(n, 0); } catch (...) { return nullptr; }
}
void* operator new(std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  try { return counted(n, std::size_t(a)); } catch (...) { return nullptr; }
}
void* operator new[](std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  try { return counted(n, std::size_t(a)); } catch (...) { return nullptr; }
}
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }

namespace granjet {
namespace {

// A small jet during its impact on two threads (hundreds of touching pairs,
// rebuilds every ~70 steps, grains leaving): a stretch of 1,500 steps run
// once to grow every buffer, then run again from the same state, assigned
// over the warm simulation (vectors keep their capacity), allocates nothing
// the second time: the trajectory, and so every size, is the same.
TEST(Allocation, WarmStepsAndRebuildsAllocateNothing) {
  const scenes::ThreadCount two(2);
  ConfigBuilder b;
  b.preset("rheology");
  for (const char* s : {"jet.grains=2000", "jet.diameter=8", "target.diameter=12", "run.t_max=60"}) b.set(s);
  const Config cfg = b.resolve();
  Simulation start(cfg, derive(cfg));
  start.set_min_slots_per_thread(1);  // the threaded step and rebuild
  while (start.time() < 25.0) start.step();
  Simulation sim = start;
  auto stretch = [&] {
    for (int k = 0; k < 1500; ++k) sim.step();
  };
  stretch();
  sim = start;
  const auto rebuilds = sim.neighbours().rebuilds();
  const long before = g_allocations.load();
  stretch();
  const long allocated = g_allocations.load() - before;
  EXPECT_GE(sim.neighbours().rebuilds() - rebuilds, 10);
  EXPECT_GT(sim.contacts(), 100);
  EXPECT_GT(start.grains_in_run() - sim.grains_in_run(), 0) << "no grain left in the stretch";
  EXPECT_EQ(allocated, 0) << "allocations in 1,500 warm steps";
}

}  // namespace
}  // namespace granjet
