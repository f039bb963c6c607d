// One whole step of the rheology jet during impact (t ~ 40, SPEC §8), in
// particle-steps per second (every grain in the run and every wall particle),
// on 1 and 2 threads, with run.rigid_jet on and off (the same state).
#include <benchmark/benchmark.h>
#include <omp.h>

#include <algorithm>

#include "bench/scenes.hpp"

namespace {

using granjet::Simulation;

void BM_StepImpact(benchmark::State& st) {
  const int threads = int(st.range(0));
  const bool rigid = st.range(1) != 0;
  Simulation sim = granjet::bench::impact_state();  // a copy: each benchmark starts at t ~ 40
  if (!rigid) sim.release_all_rigid(), sim.set_parking(false);  // every grain simulated
  omp_set_num_threads(threads);
  sim.step();  // the first step of the copy may rebuild
  const auto rebuilds0 = sim.neighbours().rebuilds();
  double ps = 0, steps = 0;
  for (auto _ : st) {
    sim.step();
    ps += granjet::bench::particles(sim);
    ++steps;
  }
  st.counters["steps_per_rebuild"] = steps / double(std::max<std::int64_t>(1, sim.neighbours().rebuilds() - rebuilds0));
  st.counters["particle_steps_per_s"] = benchmark::Counter(ps, benchmark::Counter::kIsRate);
  st.counters["ns_per_particle_step"] =
      benchmark::Counter(ps * 1e-9, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  st.counters["active"] = double(sim.active_particles());
  st.counters["rigid"] = double(sim.rigid_grains());
  st.counters["pairs"] = double(sim.pairs().size());
  st.counters["contacts"] = double(sim.contacts());
  st.counters["t"] = sim.time();
}
BENCHMARK(BM_StepImpact)
    ->ArgNames({"threads", "rigid_jet"})
    ->Args({1, 1})
    ->Args({2, 1})
    ->Args({1, 0})
    ->Args({2, 0})
    ->UseRealTime();

}  // namespace
