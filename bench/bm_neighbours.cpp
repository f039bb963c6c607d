// The pair-list build (DESIGN.md step 1: Morton sort, grid, pairs within
// d + skin, history carried, incidences) in ns per particle: the rheology jet
// during impact (rigid_jet on: the active set; off: every grain) and the
// intact jet at t = 0 (every grain, 54,000 fcc pairs).
#include <benchmark/benchmark.h>

#include "bench/scenes.hpp"

namespace {

using granjet::Simulation;

void BM_Rebuild(benchmark::State& st, const Simulation& base, bool release) {
  Simulation sim = base;
  if (release) {
    sim.release_all_rigid();
    sim.set_parking(false);
    sim.step();
  }
  granjet::Neighbours nb = sim.neighbours();
  granjet::ParticleStore ps = sim.particles();
  granjet::PairList pl = sim.pairs();
  for (auto _ : st) {
    nb.rebuild(ps, pl);
    benchmark::DoNotOptimize(pl.i.data());
  }
  const double n = double(ps.n_active());
  st.counters["ns_per_particle"] =
      benchmark::Counter(n * 1e-9, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  st.counters["particles"] = n;
  st.counters["pairs"] = double(pl.size());
}

const Simulation& start_state() {
  static const auto sim = granjet::bench::advanced(granjet::bench::rheology(), 0.0);
  return *sim;
}

}  // namespace

BENCHMARK_CAPTURE(BM_Rebuild, impact_rigid_jet, granjet::bench::impact_state(), false)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Rebuild, impact_every_grain, granjet::bench::impact_state(), true)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Rebuild, intact_jet, start_state(), false)->Unit(benchmark::kMicrosecond);
