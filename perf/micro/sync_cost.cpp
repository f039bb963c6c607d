// What one synchronisation costs a step on this VM (perf/STEP.md, sixth
// session): T threads each update their own N/T slots of 24 in-place
// arrays (an AB2-like loop, 576 KB per thread at N = 6000, T = 2), and
// after every iteration do nothing, pass an OpenMP barrier, or make one
// cheap system call (getppid). The difference to "none" is the cost of the
// synchronisation, including what it does to the caches and TLB.
//
//   build/bench/micro_sync_cost (built with the benchmarks, with the engine's OpenMP runtime), or
//   g++ -O3 -march=native -fopenmp perf/micro/sync_cost.cpp -o /tmp/sync_cost
//   /tmp/sync_cost N T ITERS none|barrier|syscall
//   e.g. for m in none barrier syscall; do /tmp/sync_cost 6000 2 40000 $m; done
//   LLVM's runtime instead of libgomp: LD_PRELOAD=/usr/lib/llvm-14/lib/libomp.so.5
//   KMP_USE_YIELD=0 KMP_BLOCKTIME=infinite /tmp/sync_cost 6000 2 40000 barrier
#include <omp.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

int main(int argc, char** argv) {
  if (argc != 5) {
    std::fprintf(stderr, "usage: %s N T ITERS none|barrier|syscall\n", argv[0]);
    return 2;
  }
  const std::size_t N = std::strtoul(argv[1], nullptr, 10);
  const int T = std::atoi(argv[2]), iters = std::atoi(argv[3]);
  const int mode = std::strcmp(argv[4], "barrier") == 0 ? 1 : std::strcmp(argv[4], "syscall") == 0 ? 2 : 0;
  constexpr int F = 24;
  double t0 = 0, t1 = 0;
#pragma omp parallel num_threads(T)
  {
    // Each thread allocates and first touches its own arrays.
    const std::size_t n = N / std::size_t(omp_get_num_threads());
    std::vector<double> mem(F * (n + 72), 1.0);
    double* p[F];
    for (int f = 0; f < F; ++f) p[f] = mem.data() + std::size_t(f) * (n + 72) + 8 * std::size_t(f % 8);  // staggered
#pragma omp barrier
#pragma omp master
    t0 = omp_get_wtime();
    for (int it = 0; it < iters; ++it) {
      for (int g = 0; g < F; g += 3) {
        double *q = p[g], *r = p[g + 1], *s = p[g + 2];
#pragma omp simd
        for (std::size_t i = 0; i < n; ++i) {
          const double rr = r[i];
          q[i] = q[i] + (1.5e-3 * rr - 0.5e-3 * s[i]);
          s[i] = rr;
        }
      }
      if (mode == 1) {
#pragma omp barrier
      } else if (mode == 2) {
        syscall(SYS_getppid);
      }
    }
#pragma omp barrier
#pragma omp master
    t1 = omp_get_wtime();
  }
  std::printf("N=%zu T=%d %s: %.2f us per iteration\n", N, T, argv[4], (t1 - t0) / iters * 1e6);
  return 0;
}
