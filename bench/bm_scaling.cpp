// Scaling with the grain count: a wide dense jet (phi~ = 0.9, no target) of
// 2e4 to 2e6 grains in free flight, every grain simulated (rigid_jet off),
// ns per particle-step on the threads available. A few steps per size (the
// 2e6 jet holds ~1e7 pairs, ~2 GB): the build is set-up, not timed.
#include <benchmark/benchmark.h>
#include <omp.h>

#include "bench/scenes.hpp"

namespace {

void BM_WideJetStep(benchmark::State& st) {
  const std::int64_t grains = st.range(0);
  const granjet::Config cfg = granjet::bench::wide_jet(grains, false);
  granjet::Simulation sim(cfg, granjet::derive(cfg));
  sim.step();
  double ps = 0;
  for (auto _ : st) {
    sim.step();
    ps += granjet::bench::particles(sim);
  }
  st.counters["ns_per_particle_step"] =
      benchmark::Counter(ps * 1e-9, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  st.counters["particle_steps_per_s"] = benchmark::Counter(ps, benchmark::Counter::kIsRate);
  st.counters["pairs_per_grain"] = double(sim.pairs().size()) / double(grains);
  st.counters["threads"] = omp_get_max_threads();
}

}  // namespace

BENCHMARK(BM_WideJetStep)->Arg(20000)->Arg(200000)->Iterations(40)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_WideJetStep)->Arg(2000000)->Iterations(4)->UseRealTime()->Unit(benchmark::kMillisecond);
