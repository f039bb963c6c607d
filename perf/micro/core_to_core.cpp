// The round trip of one cache line between two threads (two cores here),
// in ns: thread A writes a counter, thread B sees it and writes it back, and
// so on. On this VM it moves between host phases by ~4x (perf/STEP.md,
// fifteenth session: ~90 ns when a 2-thread run took 7.5 s, ~400 ns when it
// took 11 s), and everything a 2-thread step shares between its cores pays
// for it; perf/compare_lammps.py records it before each run.
//
//   build/bench/micro_core_to_core [round trips]   (200000; prints one number, ns)
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <thread>

namespace {
alignas(64) std::atomic<long> g_line{0};
}

int main(int argc, char** argv) {
  const long n = argc > 1 ? std::atol(argv[1]) : 200000;
  if (n <= 0) {
    std::fprintf(stderr, "usage: %s [round trips > 0]\n", argv[0]);
    return 2;
  }
  std::thread echo([n] {
    for (long i = 0; i < n; ++i) {
      while (g_line.load(std::memory_order_acquire) != 2 * i + 1) {
      }
      g_line.store(2 * i + 2, std::memory_order_release);
    }
  });
  const auto t0 = std::chrono::steady_clock::now();
  for (long i = 0; i < n; ++i) {
    g_line.store(2 * i + 1, std::memory_order_release);
    while (g_line.load(std::memory_order_acquire) != 2 * i + 2) {
    }
  }
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  echo.join();
  std::printf("%.1f\n", 1e9 * s / double(n));
  return 0;
}
