// Scenes for the benchmarks: the rheology jet (SPEC §8) advanced into its
// impact, and wide dense jets for scaling; built through the engine API.
#pragma once
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "engine/config.hpp"
#include "engine/derived.hpp"
#include "engine/simulation.hpp"

namespace granjet::bench {

/// The rheology preset with `sets` applied ("section.key=value", as --set).
inline Config rheology(const std::vector<std::string>& sets = {}) {
  ConfigBuilder b;
  b.preset("rheology");
  for (const auto& s : sets) b.set(s);
  return b.resolve();
}

/// A simulation of `cfg`, advanced to time t (no observer: the bare step).
inline std::unique_ptr<Simulation> advanced(const Config& cfg, double t, int threads = 2) {
  const int saved = omp_get_max_threads();
  omp_set_num_threads(threads);
  auto sim = std::make_unique<Simulation>(cfg, derive(cfg));
  while (sim->time() < t && !sim->done()) sim->step();
  omp_set_num_threads(saved);
  return sim;
}

/// The default rheology jet (rigid_jet on) during impact, at t ~ 40, built
/// once per process (~20,000 steps) and copied by each benchmark.
inline const Simulation& impact_state() {
  static const std::unique_ptr<Simulation> sim = advanced(rheology({"run.rigid_jet=true"}), 40.0);
  return *sim;
}

/// Particles counted by a particle-step: grains in the run and wall particles.
inline double particles(const Simulation& sim) {
  return double(sim.grains_in_run()) + double(sim.wall_particles());
}

/// A wide, dense jet of `grains` grains (phi~ = 0.9, no target, nothing
/// removed), whose diameter grows with the grain count so that its length
/// stays near 40 d: every grain is in the pair list and is integrated.
inline Config wide_jet(std::int64_t grains, bool rigid) {
  // fcc holds sqrt(2) sites per d^3, so phi~ = 0.9 puts ~1.0 D^2 grains on
  // each unit length of a jet of diameter D: D = sqrt(grains / 40) for 40 d.
  const double diameter = std::max(4.0, std::sqrt(double(grains) / 40.0));
  return rheology({"jet.grains=" + std::to_string(grains), "jet.diameter=" + std::to_string(diameter),
                   "jet.phi_tilde=0.9", "target.diameter=0", "domain.r_out=1e6", "domain.z_min=-1e6",
                   "analysis.e_eff=0.6", "run.steps=1000000", std::string("run.rigid_jet=") + (rigid ? "true" : "false")});
}

}  // namespace granjet::bench
