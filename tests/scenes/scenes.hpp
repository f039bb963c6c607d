// Small systems shared by tests, bench and apps: configurations with no target
// (or a tiny one) and grains placed by hand (SPEC §3-§7).
#pragma once
#include <omp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <tuple>
#include <vector>

#include "engine/config.hpp"
#include "engine/derived.hpp"
#include "engine/jet.hpp"
#include "engine/simulation.hpp"

namespace granjet::scenes {

using V3 = std::array<double, 3>;

/// A resolved configuration: the rheology preset with target.diameter = 0
/// (no target), a domain large enough that nothing is removed, then `sets`
/// ("section.key=value", applied in order, as --set does).
inline Config config_without_target(const std::vector<std::string>& sets = {}) {
  ConfigBuilder b;
  b.preset("rheology");
  b.set("target.diameter=0");
  b.set("domain.r_out=1000");
  b.set("domain.z_min=-1000");
  // The analyser's effective restitution plays no part in these systems; fixing
  // it lets any mu pass validation (e_bar leaves (0, 1] for mu = 0.5).
  b.set("analysis.e_eff=0.6");
  for (const auto& s : sets) b.set(s);
  return b.resolve();
}

/// As config_without_target, with a target of the given diameter (0.5: one
/// wall site at the origin; 2: the origin and its six lattice neighbours).
inline Config config_with_target(double diameter, const std::vector<std::string>& sets = {}) {
  std::vector<std::string> all{"target.diameter=" + std::to_string(diameter)};
  all.insert(all.end(), sets.begin(), sets.end());
  return config_without_target(all);
}

/// Sets the OpenMP thread count for its lifetime (a few grains run far
/// faster on one thread than on a loaded machine's several).
class ThreadCount {
 public:
  explicit ThreadCount(int n) : saved_(omp_get_max_threads()) { omp_set_num_threads(n); }
  ~ThreadCount() { omp_set_num_threads(saved_); }
  ThreadCount(const ThreadCount&) = delete;
  ThreadCount& operator=(const ThreadCount&) = delete;

 private:
  int saved_;
};

/// Derived constants of a run that starts from InitialGrains at t = 0.
inline Derived derived_for_initial(const Config& cfg) { return derive(cfg, 0.0); }

/// Two grains (ids 0 and 1) with the centre of mass at the origin and at
/// rest: r_0 - r_1 = r_rel, v_0 - v_1 = g_rel, spins w0 and w1.
inline InitialGrains two_grains(const V3& r_rel, const V3& g_rel, const V3& w0 = {0, 0, 0},
                                const V3& w1 = {0, 0, 0}) {
  InitialGrains g;
  g.id = {0, 1};
  g.x = {{0.5 * r_rel[0], 0.5 * r_rel[1], 0.5 * r_rel[2]}, {-0.5 * r_rel[0], -0.5 * r_rel[1], -0.5 * r_rel[2]}};
  g.v = {{0.5 * g_rel[0], 0.5 * g_rel[1], 0.5 * g_rel[2]}, {-0.5 * g_rel[0], -0.5 * g_rel[1], -0.5 * g_rel[2]}};
  g.w = {w0, w1};
  return g;
}

/// Two grains approaching along x at relative speed `v_rel`: r_0 - r_1 =
/// (1 + gap, b, 0), so `gap` is the surface gap of a head-on collision and
/// `b` the impact parameter along y (0: head on).
inline InitialGrains two_grains_on_line(double gap, double v_rel, double b = 0.0) {
  return two_grains({1.0 + gap, b, 0.0}, {-v_rel, 0.0, 0.0});
}

/// Uniform doubles in [0, 1) from SplitMix64 (the same stream on every machine).
struct Uniform {
  SplitMix64 g;
  explicit Uniform(std::uint64_t seed) : g(seed) {}
  double operator()() { return double(g.next() >> 11) * 0x1.0p-53; }
  double in(double lo, double hi) { return lo + (hi - lo) * (*this)(); }
};

/// A ball of n grains: the n sites of an fcc lattice (nearest-neighbour
/// distance `spacing`; below 1 compresses the ball) nearest its centre, each
/// moved by up to `jitter` per axis, with velocity and spin components uniform
/// in [-v, v] and [-w, w]. The mean velocity is removed (total momentum 0) and
/// the centre of mass is at the origin. Ids 0..n-1 in order of distance.
inline InitialGrains fcc_cluster(int n, double spacing, double jitter, double v, double w, std::uint64_t seed) {
  const double s = spacing / std::sqrt(2.0);
  std::vector<std::tuple<double, int, int, int>> sites;
  const int m = int(std::ceil(std::cbrt(double(n)))) + 3;
  for (int i = -m; i <= m; ++i)
    for (int j = -m; j <= m; ++j)
      for (int k = -m; k <= m; ++k)
        if (((i + j + k) % 2 + 2) % 2 == 0)
          sites.emplace_back((i - 0.3) * (i - 0.3) + (j - 0.2) * (j - 0.2) + (k - 0.1) * (k - 0.1), i, j, k);
  std::sort(sites.begin(), sites.end());
  Uniform u(seed);
  InitialGrains g;
  V3 xm{0, 0, 0}, vm{0, 0, 0};
  for (int a = 0; a < n; ++a) {
    const auto& [r2, i, j, k] = sites[std::size_t(a)];
    g.id.push_back(std::uint32_t(a));
    g.x.push_back({i * s + u.in(-jitter, jitter), j * s + u.in(-jitter, jitter), k * s + u.in(-jitter, jitter)});
    g.v.push_back({u.in(-v, v), u.in(-v, v), u.in(-v, v)});
    g.w.push_back({u.in(-w, w), u.in(-w, w), u.in(-w, w)});
    for (int c = 0; c < 3; ++c) xm[c] += g.x.back()[c] / n, vm[c] += g.v.back()[c] / n;
  }
  for (int a = 0; a < n; ++a)
    for (int c = 0; c < 3; ++c) g.x[std::size_t(a)][c] -= xm[c], g.v[std::size_t(a)][c] -= vm[c];
  return g;
}

}  // namespace granjet::scenes
