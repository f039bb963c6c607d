// Cost of one streaming-analyser sample (SPEC §9) on a realistic state, the
// default rheology jet (20,000 grains) at t ~ 60 during the impact, against
// the cost of one step: what sampling every 50 steps adds to a run.
#include <benchmark/benchmark.h>
#include <omp.h>

#include <chrono>
#include <cstdio>
#include <ctime>
#include <memory>

#include "engine/analyser.hpp"
#include "engine/config.hpp"
#include "engine/derived.hpp"
#include "engine/sampling.hpp"
#include "engine/simulation.hpp"

namespace granjet {
namespace {

/// The state every benchmark here shares, built once per process (the jet is
/// run to t ~ 60; nothing is cached on disk).
struct JetState {
  Config cfg;
  Derived der;
  std::unique_ptr<Simulation> sim;
  std::unique_ptr<Analyser> an;
  SampleBuffers buffers;  // the copy of the touching pairs is part of a sample's cost
};

constexpr double kSetupTime = 60.0;
constexpr int kSampleEvery = 50;  // steps between samples: 0.1 d/u0 at the default dt

JetState& jet_state() {
  static JetState* st = [] {
    auto* s = new JetState;
    ConfigBuilder b;
    b.preset("rheology");
    s->cfg = b.resolve();
    s->der = derive(s->cfg);
    // One thread for the set-up: the state is the same for any thread count
    // (DESIGN.md), and a shared machine makes a second thread wait at barriers.
    omp_set_num_threads(1);
    s->sim = std::make_unique<Simulation>(s->cfg, s->der);
    const auto t0 = std::chrono::steady_clock::now();
    while (s->sim->time() < kSetupTime && !s->sim->done()) s->sim->step();
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::fprintf(stderr, "bm_analyser: set-up ran %lld steps to t = %.2f in %.1f s (%lld grains in the run, %lld contacts)\n",
                 (long long)s->sim->step_index(), s->sim->time(), wall, (long long)s->sim->grains_in_run(),
                 (long long)s->sim->contacts());
    AnalysisSetup a;  // as engine/runner.cpp's analysis_setup(), with a window that takes every sample here
    a.dz = s->der.dz;
    a.dr = s->der.dr;
    a.bins = int(s->cfg.analysis.bins);
    a.blocks = int(s->cfg.analysis.blocks);
    a.window_start = 0;
    a.window_end = 1e12;
    a.e_eff = s->der.contact.e_eff;
    a.binning = s->cfg.analysis.contact_binning;
    s->an = std::make_unique<Analyser>(a);
    return s;
  }();
  return *st;
}

/// One sample exactly as the runner takes it: the view (copying the touching
/// pairs), then Analyser::sample.
void sample_once(JetState& s) { s.an->sample(s.sim->time(), sample_view(*s.sim, s.buffers, s.an->setup().dz)); }

void set_threads(benchmark::State& state) { omp_set_num_threads(int(state.range(0))); }

// One sample (serial: the analyser runs on the calling thread).
void BM_AnalyserSample(benchmark::State& state) {
  JetState& s = jet_state();
  set_threads(state);
  for (auto _ : state) {
    sample_once(s);
    benchmark::DoNotOptimize(s.an->raw().samples.data());
  }
  // The slots the view holds: the rigid jet's are left out while its front
  // is above the layer (sample_view).
  const double slots = double(sample_view(*s.sim, s.buffers, s.an->setup().dz).n_slots);
  state.counters["slots"] = double(s.sim->particles().size());
  state.counters["view_slots"] = slots;
  state.counters["contacts"] = double(s.sim->contacts());
  state.counters["ns_per_slot_and_contact"] = benchmark::Counter(
      slots + double(s.sim->contacts()), benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

// One step of the same jet (it advances a little with every iteration).
void BM_Step(benchmark::State& state) {
  JetState& s = jet_state();
  set_threads(state);
  double particles = 0;
  for (auto _ : state) {
    particles += double(s.sim->grains_in_run()) + double(s.sim->wall_particles());
    s.sim->step();
  }
  state.counters["particle_steps_per_s"] = benchmark::Counter(particles, benchmark::Counter::kIsRate);
  state.counters["t"] = s.sim->time();
}

double process_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

// A run's rhythm: kSampleEvery steps, then one sample, each timed; the
// counter is the sample's share of the run's (wall-clock) time,
// 100 * t_sample / (kSampleEvery * t_step + t_sample). The _cpu variant uses
// process CPU time instead: on a shared machine it is the steadier figure
// for one thread (with more, it also counts threads waiting at barriers).
void BM_SampleCostOfRun(benchmark::State& state) {
  JetState& s = jet_state();
  set_threads(state);
  using clock = std::chrono::steady_clock;
  double steps_s = 0, sample_s = 0, steps_cpu = 0, sample_cpu = 0;
  for (auto _ : state) {
    const auto a = clock::now();
    const double ca = process_cpu_seconds();
    for (int k = 0; k < kSampleEvery; ++k) s.sim->step();
    const auto b = clock::now();
    const double cb = process_cpu_seconds();
    sample_once(s);
    const auto c = clock::now();
    const double cc = process_cpu_seconds();
    steps_s += std::chrono::duration<double>(b - a).count();
    sample_s += std::chrono::duration<double>(c - b).count();
    steps_cpu += cb - ca;
    sample_cpu += cc - cb;
  }
  const double n = double(state.iterations());
  state.counters["step_us"] = 1e6 * steps_s / (n * kSampleEvery);
  state.counters["sample_us"] = 1e6 * sample_s / n;
  state.counters["sample_cost_percent_of_run"] = 100.0 * sample_s / (steps_s + sample_s);
  state.counters["sample_cost_percent_of_run_cpu"] = 100.0 * sample_cpu / (steps_cpu + sample_cpu);
  state.counters["t"] = s.sim->time();
}

// Threads: 1, and every core (a run's default).
void thread_args(benchmark::internal::Benchmark* b) {
  b->Arg(1);
  if (omp_get_num_procs() > 1) b->Arg(omp_get_num_procs());
  b->ArgName("threads")->Unit(benchmark::kMicrosecond)->UseRealTime();
}

BENCHMARK(BM_AnalyserSample)->Apply(thread_args);
BENCHMARK(BM_Step)->Apply(thread_args);
BENCHMARK(BM_SampleCostOfRun)->Apply(thread_args)->Iterations(40);

}  // namespace
}  // namespace granjet
