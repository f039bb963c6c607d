// Physics of the real step loop (SPEC §3-§5): two-grain restitution and
// contact time, AB2 energy error of elastic collisions, force and moment
// balance, the friction cap, gross slip, and damped wall oscillators.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <map>
#include <numbers>
#include <string>
#include <vector>

#include "engine/simulation.hpp"
#include "tests/scenes/scenes.hpp"

namespace granjet {
namespace {

using scenes::V3;
constexpr double kM = 1.0, kI = 0.1, kA = 0.5;  // m, I_p = m d^2 / 10, arm a = d / 2 (SPEC §2, §3)
constexpr double kEps = 0x1.0p-52;

std::string num(double v) {
  char b[64];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

std::size_t slot_of(const ParticleStore& ps, std::uint32_t id) {
  for (std::size_t s = 0; s < ps.size(); ++s)
    if (ps.id[s] == id) return s;
  ADD_FAILURE() << "no slot holds id " << id;
  return 0;
}

V3 sub(const V3& a, const V3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
double dot3(const V3& a, const V3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
double norm3(const V3& a) { return std::sqrt(dot3(a, a)); }
V3 cross3(const V3& a, const V3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
V3 pos(const ParticleStore& ps, std::size_t s) { return {ps.x[s], ps.y[s], ps.z[s]}; }
V3 vel(const ParticleStore& ps, std::size_t s) { return {ps.vx[s], ps.vy[s], ps.vz[s]}; }
V3 spin(const ParticleStore& ps, std::size_t s) { return {ps.wx[s], ps.wy[s], ps.wz[s]}; }

// --- two grains ------------------------------------------------------------

/// Per step (at the observer, forces and state at one time level): time,
/// r - d, g . n, and the pair force on grain 0 (zero when not touching).
struct TwoBodyTrace {
  double dt = 0;
  std::vector<double> t, s, gn;
  std::vector<V3> f, n, vsum;  // vsum: v_0 + v_1 (twice the centre-of-mass velocity)
  std::vector<bool> touch;
  // After the last step.
  V3 v0{}, v1{}, w0{}, w1{};
  double ke_first = 0, ke_last = 0;
};

/// Runs grains 0 and 1 until their contact has ended and two more steps
/// have passed (or max_steps).
TwoBodyTrace run_two(const Config& cfg, const InitialGrains& g, int max_steps) {
  const Derived der = scenes::derived_for_initial(cfg);
  Simulation sim(cfg, der, &g);
  TwoBodyTrace tr;
  tr.dt = der.contact.dt;
  sim.set_observer([&](const Simulation& s) {
    const ParticleStore& ps = s.particles();
    const PairList& pl = s.pairs();
    const std::size_t a = slot_of(ps, 0), b = slot_of(ps, 1);
    const V3 r = sub(pos(ps, a), pos(ps, b));
    const double rij = norm3(r);
    const V3 n{r[0] / rij, r[1] / rij, r[2] / rij};
    tr.t.push_back(s.time());
    tr.s.push_back(rij - 1.0);
    tr.gn.push_back(dot3(sub(vel(ps, a), vel(ps, b)), n));
    tr.n.push_back(n);
    const V3 va = vel(ps, a), vb = vel(ps, b);
    tr.vsum.push_back({va[0] + vb[0], va[1] + vb[1], va[2] + vb[2]});
    V3 f{0, 0, 0};
    for (std::uint32_t p : pl.touching) {
      EXPECT_EQ(ps.id[pl.i[p]], 0u) << "pair not canonical";
      f = {pl.force[p].fx, pl.force[p].fy, pl.force[p].fz};
    }
    tr.f.push_back(f);
    tr.touch.push_back(!pl.touching.empty());
    if (tr.t.size() == 1) tr.ke_first = s.kinetic_energy();
  });
  int after = -1;
  for (int k = 0; k < max_steps && after < 2; ++k) {
    sim.step();
    const bool touched_before = std::find(tr.touch.begin(), tr.touch.end(), true) != tr.touch.end();
    if (after >= 0) ++after;
    else if (touched_before && !tr.touch.back()) after = 0;
  }
  const ParticleStore& ps = sim.particles();
  const std::size_t a = slot_of(ps, 0), b = slot_of(ps, 1);
  tr.v0 = vel(ps, a), tr.v1 = vel(ps, b), tr.w0 = spin(ps, a), tr.w1 = spin(ps, b);
  tr.ke_last = sim.kinetic_energy();
  return tr;
}

/// Contact start and end, interpolated linearly in r - d between the steps
/// that straddle each sign change.
struct ContactTimes {
  double start = NAN, end = NAN;
};
ContactTimes contact_times(const TwoBodyTrace& tr) {
  ContactTimes c;
  for (std::size_t k = 1; k < tr.s.size(); ++k) {
    const double s0 = tr.s[k - 1], s1 = tr.s[k];
    if (std::isnan(c.start) && s0 >= 0 && s1 < 0) c.start = tr.t[k - 1] + tr.dt * s0 / (s0 - s1);
    else if (!std::isnan(c.start) && std::isnan(c.end) && s0 < 0 && s1 >= 0)
      c.end = tr.t[k - 1] + tr.dt * (-s0) / (s1 - s0);
  }
  return c;
}

/// Head-on collision at relative speed 1 whose contact starts at the fraction
/// `phase` of a step: the initial gap is (3 + phase) v dt.
TwoBodyTrace head_on(const Config& cfg, double phase, double b = 0.0) {
  const double dt = contact_constants(cfg).dt;
  const double v = 1.0;
  return run_two(cfg, scenes::two_grains_on_line((3.0 + phase) * v * dt, v, b), 100000);
}

struct RestitutionResult {
  double e_err_max = 0, tc_err_max = 0;
};

RestitutionResult check_restitution(double dt_fraction, double e_tol, double tc_tol) {
  const Config cfg = scenes::config_without_target(
      {"integration.dt_fraction=" + num(dt_fraction), "run.steps=1000000"});
  const ContactConstants k = contact_constants(cfg);
  RestitutionResult res;
  for (int ph = 0; ph < 8; ++ph) {
    const double phase = (ph + 0.5) / 8.0;
    const TwoBodyTrace tr = head_on(cfg, phase);
    const ContactTimes c = contact_times(tr);
    EXPECT_FALSE(std::isnan(c.start) || std::isnan(c.end)) << "no complete contact, phase " << phase;
    const double e = -tr.gn.back() / tr.gn.front();
    const double tc = c.end - c.start;
    // The contact starts where it was placed: (3 + phase) steps in.
    EXPECT_NEAR(c.start, (3.0 + phase) * k.dt, 1e-9 * k.dt) << "phase " << phase;
    EXPECT_NEAR(e, k.e, e_tol * k.e) << "phase " << phase << ", dt_fraction " << dt_fraction;
    EXPECT_NEAR(tc, k.t_c, tc_tol * k.t_c) << "phase " << phase << ", dt_fraction " << dt_fraction;
    res.e_err_max = std::max(res.e_err_max, std::fabs(e / k.e - 1));
    res.tc_err_max = std::max(res.tc_err_max, std::fabs(tc / k.t_c - 1));
  }
  return res;
}

TEST(TwoGrains, RestitutionAndContactTimeMatchTheParametersAtSmallDt) {
  const scenes::ThreadCount one_thread(1);
  const Config cfg = scenes::config_without_target();
  const ContactConstants k = contact_constants(cfg);
  // SPEC §3: the paper's parameters give e = 0.750, t_c = 0.0999.
  ASSERT_NEAR(k.e, 0.750, 5e-4);
  ASSERT_NEAR(k.t_c, 0.0999, 1e-4);
  const auto r = check_restitution(0.002, 0.003, 0.005);
  RecordProperty("e_rel_err_max", num(r.e_err_max));
  RecordProperty("tc_rel_err_max", num(r.tc_err_max));
}

TEST(TwoGrains, RestitutionAndContactTimeMatchTheParametersAtDefaultDt) {
  const scenes::ThreadCount one_thread(1);
  const auto r = check_restitution(0.02, 0.015, 0.02);
  RecordProperty("e_rel_err_max", num(r.e_err_max));
  RecordProperty("tc_rel_err_max", num(r.tc_err_max));
}

TEST(TwoGrains, PairMomentumHoldsAtEveryStep) {
  const scenes::ThreadCount one_thread(1);
  const Config cfg = scenes::config_without_target({"run.steps=1000000"});
  const TwoBodyTrace tr = run_two(cfg, scenes::two_grains({1.01, 0.3, 0.1}, {-1.0, 0.4, -0.2}, {1, 2, 3}, {-2, 0.5, 1}), 1000);
  // Centre of mass at rest at the start: it stays at rest to round-off
  // (forces +f and -f, the same AB2 coefficients on both).
  ASSERT_TRUE(std::find(tr.touch.begin(), tr.touch.end(), true) != tr.touch.end());
  for (const V3& v : tr.vsum)
    for (int c = 0; c < 3; ++c) ASSERT_NEAR(v[c], 0.0, 1e-14);
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(tr.v0[c] + tr.v1[c], 0.0, 1e-14);
}

// --- elastic collisions: AB2 energy error (SPEC §4) -------------------------

std::vector<std::string> elastic(double dt_fraction) {
  return {"contact.eta_n=0", "contact.eta_t=0", "contact.mu=0", "integration.dt_fraction=" + num(dt_fraction),
          "run.steps=1000000"};
}

/// Relative kinetic energy error of elastic collisions: mean (signed) and
/// largest magnitude over contact phases and impact parameters.
struct EnergyError {
  double mean = 0, max_abs = 0;
};
EnergyError elastic_collision_error(double dt_fraction, const std::vector<double>& impact) {
  const Config cfg = scenes::config_without_target(elastic(dt_fraction));
  EnergyError r;
  int n = 0;
  for (double b : impact)
    for (int ph = 0; ph < 8; ++ph) {
      const TwoBodyTrace tr = head_on(cfg, (ph + 0.5) / 8.0, b);
      EXPECT_TRUE(std::find(tr.touch.begin(), tr.touch.end(), true) != tr.touch.end()) << "no contact, b = " << b;
      const double err = tr.ke_last / tr.ke_first - 1.0;
      r.mean += err;
      r.max_abs = std::max(r.max_abs, std::fabs(err));
      ++n;
    }
  r.mean /= n;
  return r;
}

TEST(ElasticCollision, Ab2EnergyErrorFallsAtLeastSixfoldPerHalvingOfDt) {
  const scenes::ThreadCount one_thread(1);
  const std::vector<double> impact{0.0, 0.3, 0.6};
  const EnergyError e1 = elastic_collision_error(0.02, impact);
  const EnergyError e2 = elastic_collision_error(0.01, impact);
  const EnergyError e3 = elastic_collision_error(0.005, impact);
  RecordProperty("mean_err_0.02", num(e1.mean));
  RecordProperty("mean_err_0.01", num(e2.mean));
  RecordProperty("mean_err_0.005", num(e3.mean));
  // AB2 adds energy to an undamped oscillation (SPEC §4): |zeta| = 1 + (omega dt)^4 / 4
  // per step, ~ (pi/2) (omega dt)^3 per collision: positive, falling 8-fold.
  EXPECT_GT(e1.mean, 0.0);
  EXPECT_GE(e1.mean / e2.mean, 6.0) << e1.mean << " -> " << e2.mean;
  EXPECT_GE(e2.mean / e3.mean, 6.0) << e2.mean << " -> " << e3.mean;
  // And the SPEC's size of a head-on collision at the default dt: about 4e-4,
  // from (pi/2) (0.02 pi)^3 = 3.9e-4 (the oblique ones put less energy into
  // the contact).
  const double theta = 0.02 * std::numbers::pi, predicted = 0.5 * std::numbers::pi * theta * theta * theta;
  const EnergyError head_on_error = elastic_collision_error(0.02, {0.0});
  RecordProperty("mean_err_head_on_0.02", num(head_on_error.mean));
  EXPECT_NEAR(head_on_error.mean, predicted, 0.1 * predicted);
}

/// Total energy of the grains: kinetic (translational + rotational) plus the
/// normal springs of the touching pairs, at one time level.
double total_energy(const Simulation& s, double k_n) {
  const ParticleStore& ps = s.particles();
  const PairList& pl = s.pairs();
  double pe = 0;
  for (std::uint32_t p : pl.touching) {
    const V3 r = sub(pos(ps, pl.i[p]), pos(ps, pl.j[p]));
    const double xi = 1.0 - norm3(r);
    pe += 0.5 * k_n * xi * xi;
  }
  return s.kinetic_energy() + pe;
}

/// An elastic cluster run until it has flown apart, with its contact
/// episodes keyed by ids. Each episode carries the energy of its normal mode
/// when first seen, (1/2)(m/2)(g.n)^2 + (1/2) k_n xi^2; a long one counts one
/// collision per t_c.
struct ClusterEnergy {
  double e0 = 0, e_end = 0;
  double collisions = 0, initial_collisions = 0;
  double energy_new = 0, energy_initial = 0;  // summed episode energies, times their collision counts
  std::int64_t touching_at_end = 0;
};
ClusterEnergy run_elastic_cluster(const Config& cfg, const InitialGrains& g) {
  const Derived der = scenes::derived_for_initial(cfg);
  const double t_c = der.contact.t_c, dt = der.contact.dt, k_n = cfg.contact.k_n;
  Simulation sim(cfg, der, &g);
  struct Episode {
    std::int64_t first;
    double energy;
  };
  std::map<std::uint64_t, Episode> open;
  ClusterEnergy out;
  auto close = [&](const Episode& ep, std::int64_t now) {
    const double n = std::max(1.0, std::ceil(double(now - ep.first) * dt / t_c));
    (ep.first == 0 ? out.initial_collisions : out.collisions) += n;
    (ep.first == 0 ? out.energy_initial : out.energy_new) += n * ep.energy;
  };
  sim.set_observer([&](const Simulation& s) {
    const ParticleStore& ps = s.particles();
    const PairList& pl = s.pairs();
    std::map<std::uint64_t, Episode> now;
    for (std::uint32_t p : pl.touching) {
      const std::uint64_t key = std::uint64_t(ps.id[pl.i[p]]) << 32 | ps.id[pl.j[p]];
      const auto it = open.find(key);
      if (it != open.end()) {
        now[key] = it->second;
        continue;
      }
      const V3 r = sub(pos(ps, pl.i[p]), pos(ps, pl.j[p]));
      const double rij = norm3(r), xi = 1.0 - rij;
      const double gn = dot3(sub(vel(ps, pl.i[p]), vel(ps, pl.j[p])), r) / rij;
      now[key] = {s.step_index(), 0.25 * kM * gn * gn + 0.5 * k_n * xi * xi};
    }
    for (const auto& [key, ep] : open)
      if (!now.count(key)) close(ep, s.step_index());
    open.swap(now);
    out.e_end = total_energy(s, k_n);
    if (s.step_index() == 0) out.e0 = out.e_end;
    out.touching_at_end = std::int64_t(pl.touching.size());
  });
  // At least 5 t_c, then until no contact is left (the cluster has flown
  // apart), at most 40 t_c.
  const std::int64_t min_steps = std::int64_t(5 * t_c / dt), max_steps = std::int64_t(40 * t_c / dt);
  for (std::int64_t k = 0; k < max_steps && (k < min_steps || out.touching_at_end > 0); ++k) sim.step();
  for (const auto& [key, ep] : open) close(ep, sim.step_index());
  return out;
}

/// The largest relative energy error of an elastic two-grain contact that
/// exists at t = 0 (so that its first step is the Euler step), over 8 phases
/// of the oscillation: xi(0) = A sin(phi), g.n(0) = -A omega0 cos(phi).
double started_contact_error(const Config& cfg) {
  const double omega0 = std::sqrt(2 * cfg.contact.k_n / kM), A = 0.02;
  double worst = 0;
  for (int ph = 0; ph < 8; ++ph) {
    const double phi = (ph + 0.5) / 8.0 * std::numbers::pi;
    const double xi0 = A * std::sin(phi), gn0 = -A * omega0 * std::cos(phi);
    const TwoBodyTrace tr = run_two(cfg, scenes::two_grains({1.0 - xi0, 0, 0}, {gn0, 0, 0}), 100000);
    const double e_c = 0.25 * kM * gn0 * gn0 + 0.5 * cfg.contact.k_n * xi0 * xi0;
    worst = std::max(worst, std::fabs(tr.ke_last - e_c) / e_c);
  }
  return worst;
}

TEST(ElasticCluster, CompressedClusterKeepsEnergyWithinPerCollisionErrorTimesCollisions) {
  const scenes::ThreadCount one_thread(1);
  const double dt_fraction = 0.02;
  const Config cfg = scenes::config_without_target(elastic(dt_fraction));
  // The largest relative error of one elastic collision, over contact phases,
  // and of a contact already formed at t = 0 (its first step is Euler's).
  const double eps = elastic_collision_error(dt_fraction, {0.0}).max_abs;
  const double eps0 = started_contact_error(cfg);
  const ClusterEnergy c = run_elastic_cluster(cfg, scenes::fcc_cluster(50, 0.995, 0.01, 0.5, 0.0, 7));
  ASSERT_EQ(c.touching_at_end, 0) << "the cluster did not fly apart in 40 t_c";
  ASSERT_GT(c.initial_collisions, 50.0) << "the cluster is not compressed";
  ASSERT_GT(c.collisions, 50.0) << "too few collisions to test";
  const double err = std::fabs(c.e_end - c.e0);
  RecordProperty("collisions", num(c.collisions + c.initial_collisions));
  RecordProperty("eps_collision", num(eps));
  RecordProperty("eps_started", num(eps0));
  RecordProperty("energy_rel_err", num(err / c.e0));
  // No collision errs by more than the largest of these relative to the total energy.
  const double bound = (c.collisions + c.initial_collisions) * std::max(eps, eps0) * c.e0;
  RecordProperty("bound_rel", num(bound / c.e0));
  EXPECT_LE(err, bound);
}

TEST(ElasticCluster, ConvergingClusterEnergyErrorIsBoundedByItsCollisions) {
  // Grains 0.03 d apart, contracting at 0.4 r / d plus random velocities:
  // no contact at t = 0, then hundreds of collisions as the cluster bounces
  // out. Each collision errs by at most eps of its own energy.
  const scenes::ThreadCount one_thread(1);
  const double dt_fraction = 0.02;
  const Config cfg = scenes::config_without_target(elastic(dt_fraction));
  const double eps = elastic_collision_error(dt_fraction, {0.0}).max_abs;
  InitialGrains g = scenes::fcc_cluster(50, 1.03, 0.005, 0.3, 0.0, 8);
  for (std::size_t a = 0; a < g.x.size(); ++a)
    for (int c = 0; c < 3; ++c) g.v[a][std::size_t(c)] -= 0.4 * g.x[a][std::size_t(c)];
  const ClusterEnergy c = run_elastic_cluster(cfg, g);
  ASSERT_EQ(c.touching_at_end, 0) << "the cluster did not fly apart in 40 t_c";
  ASSERT_EQ(c.initial_collisions, 0.0) << "contacts at t = 0";
  ASSERT_GT(c.collisions, 100.0) << "too few collisions to test";
  const double err = std::fabs(c.e_end - c.e0);
  const double bound = eps * c.energy_new;
  RecordProperty("collisions", num(c.collisions));
  RecordProperty("energy_rel_err", num(err / c.e0));
  RecordProperty("bound_rel", num(bound / c.e0));
  RecordProperty("loose_bound_rel", num(c.collisions * eps));
  EXPECT_LE(err, bound);
}

// --- force and moment balance (SPEC §3) ------------------------------------

struct BalanceStats {
  std::int64_t steps = 0, contacts = 0, slipping = 0, sticking = 0;
  double worst_force = 0, worst_moment = 0, worst_cap = 0, worst_momentum = 0;
};

/// A dense cluster of 60 grains with random velocities and spins, checked at
/// every step: sum of forces, total moment, the friction cap, momentum.
BalanceStats check_balance(double mu, int steps) {
  const Config cfg = scenes::config_without_target({"contact.mu=" + num(mu), "run.steps=1000000"});
  const Derived der = scenes::derived_for_initial(cfg);
  const InitialGrains g = scenes::fcc_cluster(60, 0.99, 0.01, 0.5, 3.0, 11);
  Simulation sim(cfg, der, &g);
  BalanceStats st;
  V3 p0{0, 0, 0};
  double momentum_roundoff = 0;  // accumulated scale of the per-step round-off
  sim.set_observer([&](const Simulation& s) {
    const ParticleStore& ps = s.particles();
    const PairList& pl = s.pairs();
    V3 fsum{0, 0, 0}, msum{0, 0, 0}, expect{0, 0, 0}, p{0, 0, 0};
    double fscale = 0, mscale = 0, vscale = 0;
    for (std::size_t a = 0; a < ps.size(); ++a) {
      if (!ps.alive[a]) continue;
      const V3 r = pos(ps, a), f{ps.fx[a], ps.fy[a], ps.fz[a]}, tau{ps.tx[a], ps.ty[a], ps.tz[a]};
      if (mu == 0) {
        EXPECT_TRUE(tau[0] == 0 && tau[1] == 0 && tau[2] == 0) << "frictionless: no torque";
      }
      const V3 rxf = cross3(r, f);
      for (int c = 0; c < 3; ++c) fsum[c] += f[c], msum[c] += rxf[c] + tau[c];
      p[0] += kM * ps.vx[a], p[1] += kM * ps.vy[a], p[2] += kM * ps.vz[a];
      mscale += norm3(r) * norm3(f) + norm3(tau);
      vscale += norm3(vel(ps, a)) + 2 * der.contact.dt * norm3(f) / kM;
    }
    for (std::uint32_t q : pl.touching) {
      const V3 r = sub(pos(ps, pl.i[q]), pos(ps, pl.j[q]));
      const double rij = norm3(r), xi = 1.0 - rij;
      const V3 n{r[0] / rij, r[1] / rij, r[2] / rij};
      const V3 f{pl.force[q].fx, pl.force[q].fy, pl.force[q].fz};
      const double fn = dot3(f, n);
      const V3 ft{f[0] - fn * n[0], f[1] - fn * n[1], f[2] - fn * n[2]};
      const V3 nxft = cross3(n, ft);
      for (int c = 0; c < 3; ++c) expect[c] += -xi * nxft[c];
      fscale += 2 * norm3(f);
      mscale += (norm3(pos(ps, pl.i[q])) + norm3(pos(ps, pl.j[q])) + 1.0) * norm3(f);
      // |F_t| <= mu |F_n|, up to the round-off of the decomposition.
      const double ftm = norm3(ft), cap = mu * std::fabs(fn);
      const double excess = ftm - cap;
      st.worst_cap = std::max(st.worst_cap, excess / (std::fabs(fn) + 1e-300));
      EXPECT_LE(excess, 1e-12 * (std::fabs(fn) + ftm) + 1e-300)
          << "step " << s.step_index() << ": |F_t| = " << ftm << " > mu |F_n| = " << cap;
      if (mu > 0) (ftm >= cap * (1 - 1e-9) ? st.slipping : st.sticking) += 1;
      ++st.contacts;
    }
    if (s.step_index() == 0) p0 = p;
    // AB2 moves sum m v by dt (3/2 sum F - 1/2 sum F_prev) = 0 up to round-off.
    momentum_roundoff += 4 * kEps * (vscale + 2 * der.contact.dt * fscale / kM);
    for (int c = 0; c < 3; ++c) {
      EXPECT_LE(std::fabs(fsum[c]), 1e-12 * fscale) << "step " << s.step_index() << ", axis " << c;
      EXPECT_NEAR(msum[c], expect[c], 1e-12 * mscale) << "step " << s.step_index() << ", axis " << c;
      EXPECT_NEAR(p[c], p0[c], momentum_roundoff + 1e-300) << "step " << s.step_index() << ", axis " << c;
      if (mu == 0) {
        EXPECT_LE(std::fabs(msum[c]), 1e-12 * mscale) << "frictionless: the total moment is zero";
      }
      st.worst_force = std::max(st.worst_force, std::fabs(fsum[c]) / (fscale + 1e-300));
      st.worst_moment = std::max(st.worst_moment, std::fabs(msum[c] - expect[c]) / (mscale + 1e-300));
      st.worst_momentum = std::max(st.worst_momentum, std::fabs(p[c] - p0[c]));
    }
    ++st.steps;
  });
  for (int k = 0; k < steps && !::testing::Test::HasFailure(); ++k) sim.step();
  return st;
}

TEST(DenseCluster, ForcesSumToZeroAndMomentIsMinusXiNCrossFtWithFriction) {
  const scenes::ThreadCount one_thread(1);
  const BalanceStats st = check_balance(0.5, 400);
  EXPECT_EQ(st.steps, 400);
  EXPECT_GT(st.contacts, 400 * 10) << "the cluster is not dense";
  EXPECT_GT(st.slipping, st.contacts / 50) << "no slip exercised";
  EXPECT_GT(st.sticking, st.contacts / 50) << "no sticking exercised";
  RecordProperty("worst_force_rel", num(st.worst_force));
  RecordProperty("worst_moment_rel", num(st.worst_moment));
  RecordProperty("worst_momentum_abs", num(st.worst_momentum));
  RecordProperty("slip_fraction", num(double(st.slipping) / double(st.contacts)));
}

TEST(DenseCluster, FrictionlessMomentIsZero) {
  const scenes::ThreadCount one_thread(1);
  const BalanceStats st = check_balance(0.0, 400);
  EXPECT_EQ(st.steps, 400);
  EXPECT_GT(st.contacts, 400 * 10);
}

// --- gross slip (SPEC §3) ----------------------------------------------------

/// Time of the centroid of the normal impulse after the contact starts, for
/// the unclamped spring-dashpot with reduced mass m/2: xi = e^{-gamma t} sin(omega t),
/// F_n = k_n xi + eta_n xi', gamma = eta_n / m (SPEC §3); Simpson's rule.
double normal_impulse_centroid(const Config& cfg) {
  const ContactConstants k = contact_constants(cfg);
  const double gamma = cfg.contact.eta_n / kM, w = k.omega;
  auto fn = [&](double t) {
    const double e = std::exp(-gamma * t);
    return cfg.contact.k_n * e * std::sin(w * t) + cfg.contact.eta_n * e * (w * std::cos(w * t) - gamma * std::sin(w * t));
  };
  const int n = 20000;
  const double h = k.t_c / n;
  double m0 = 0, m1 = 0;
  for (int i = 0; i <= n; ++i) {
    const double t = i * h, c = (i == 0 || i == n) ? 1 : (i % 2 ? 4 : 2);
    m0 += c * fn(t), m1 += c * t * fn(t);
  }
  return m1 / m0;
}

TEST(ObliqueCollision, GrossSlipMatchesRigidBodySlipWithImpulseMuIntegralFn) {
  const scenes::ThreadCount one_thread(1);
  // Normal speed 0.04, tangential 0.1 along y: the slip velocity 0.1 exceeds
  // the 7 mu (1 + e) v_n / 2 = 0.049 it can lose (2/m + 2 a^2/I = 7 per unit
  // impulse), so the contact slips throughout. The line of centres turns by
  // v_t t_c / d = 0.01 during the contact; the initial y offset puts it on x
  // at the centroid of the normal impulse, so that the normal force's leak
  // into y cancels to first order.
  const Config cfg = scenes::config_without_target({"run.steps=1000000"});
  const ContactConstants k = contact_constants(cfg);
  const double mu = cfg.contact.mu, v_n = 0.04, v_t = 0.1;
  ASSERT_GT(v_t, 2 * 7 * mu * (1 + k.e) * 0.5 * v_n) << "not gross slip";
  const double gap = 3.5 * v_n * k.dt;
  const double t_centroid = gap / v_n + normal_impulse_centroid(cfg);
  const TwoBodyTrace tr = run_two(cfg, scenes::two_grains({1.0 + gap, -v_t * t_centroid, 0.0}, {-v_n, v_t, 0.0}), 10000);

  // Tangential impulse on grain 0: mu * integral |F_n| dt, opposite to the slip (+y).
  double integral_fn = 0;
  int contact_steps = 0;
  for (std::size_t s = 0; s < tr.f.size(); ++s) {
    if (!tr.touch[s]) continue;
    const V3& f = tr.f[s];
    const V3& n = tr.n[s];
    const double fn = dot3(f, n);
    const V3 ft{f[0] - fn * n[0], f[1] - fn * n[1], f[2] - fn * n[2]};
    EXPECT_GE(norm3(ft), mu * std::fabs(fn) * (1 - 1e-9)) << "step " << s << " sticks: no gross slip";
    integral_fn += std::fabs(fn) * tr.dt;
    ++contact_steps;
  }
  ASSERT_GT(contact_steps, 40);
  const double J = mu * integral_fn;
  const double dv0y = tr.v0[1] - 0.5 * v_t, dv1y = tr.v1[1] + 0.5 * v_t;
  // Rigid-body slip: dv_0 = -J/m y, dv_1 = +J/m y; tau = -a n x F_t = +a J/I z on both.
  EXPECT_NEAR(dv0y, -J / kM, 0.01 * J / kM);
  EXPECT_NEAR(dv1y, +J / kM, 0.01 * J / kM);
  EXPECT_NEAR(tr.w0[2], kA * J / kI, 0.01 * kA * J / kI);
  EXPECT_NEAR(tr.w1[2], kA * J / kI, 0.01 * kA * J / kI);
  for (int c : {0, 1}) {
    EXPECT_NEAR(tr.w0[std::size_t(c)], 0.0, 1e-3 * kA * J / kI);
    EXPECT_NEAR(tr.w1[std::size_t(c)], 0.0, 1e-3 * kA * J / kI);
  }
  // The normal impulse is the dashpot model's (1 + e) (m/2) v_n, to the
  // O(dt) of the force switching on and off between steps.
  EXPECT_NEAR(integral_fn, (1 + k.e) * 0.5 * kM * v_n, 0.02 * (1 + k.e) * 0.5 * kM * v_n);
  RecordProperty("dv0y_rel_err", num(dv0y / (-J) - 1));
  RecordProperty("dw0z_rel_err", num(tr.w0[2] / (kA * J / kI) - 1));
}

// --- AB2 on damped oscillators (SPEC §4, §5) ---------------------------------

/// x(t) of m x'' = -k x - eta x', x(0) = x0, x'(0) = 0 (m = 1), under- or overdamped.
double damped(double k, double eta, double x0, double t) {
  const double beta = 0.5 * eta / kM, w2 = k / kM - beta * beta;
  if (w2 > 0) {
    const double w = std::sqrt(w2);
    return x0 * std::exp(-beta * t) * (std::cos(w * t) + beta / w * std::sin(w * t));
  }
  const double q = std::sqrt(-w2), s1 = -beta + q, s2 = -beta - q;
  return x0 * (s2 * std::exp(s1 * t) - s1 * std::exp(s2 * t)) / (s2 - s1);
}

/// A walls-only run (no grains): each wall site r0 displaced radially by
/// `delta` (the centre site, r0 = 0, by `delta` along x), and the largest
/// deviation of the radial displacement from `exact` over [0, t_end].
struct OscillatorRun {
  double max_err = 0;
  double max_centre = 0;  // the centre site of a hexagon: stays put by symmetry
  bool monotone = true, positive = true;
};
OscillatorRun run_walls(const Config& cfg, double delta, double t_end, const std::function<double(double)>& exact) {
  const Derived der = scenes::derived_for_initial(cfg);
  const InitialGrains none;
  Simulation sim(cfg, der, &none);
  ParticleStore& ps = sim.particles_mut();
  const auto& r0 = sim.target().r0;
  for (std::size_t w = 0; w < ps.n_wall; ++w) {
    const double rho = std::hypot(r0[w][0], r0[w][1]);
    if (ps.n_wall == 1) ps.x[w] += delta;
    else if (rho > 0) ps.x[w] += delta * r0[w][0] / rho, ps.y[w] += delta * r0[w][1] / rho;
  }
  OscillatorRun out;
  double prev = delta;
  std::size_t watched = 0;  // the site whose monotony is checked: the first off the origin
  while (ps.n_wall > 1 && std::hypot(r0[watched][0], r0[watched][1]) == 0) ++watched;
  sim.set_observer([&](const Simulation& s) {
    const ParticleStore& p = s.particles();
    for (std::size_t w = 0; w < p.n_wall; ++w) {
      const double rho = std::hypot(r0[w][0], r0[w][1]);
      if (p.n_wall > 1 && rho == 0) {
        out.max_centre = std::max({out.max_centre, std::fabs(p.x[w]), std::fabs(p.y[w]), std::fabs(p.z[w])});
        continue;
      }
      const double u = p.n_wall == 1 ? p.x[w] - r0[w][0]
                                     : ((p.x[w] - r0[w][0]) * r0[w][0] + (p.y[w] - r0[w][1]) * r0[w][1]) / rho;
      out.max_err = std::max(out.max_err, std::fabs(u - exact(s.time())));
      if (w == watched) {
        out.monotone = out.monotone && u <= prev;
        out.positive = out.positive && u > 0;
        prev = u;
      }
    }
  });
  const std::int64_t steps = std::llround(t_end / der.contact.dt);
  for (std::int64_t k = 0; k <= steps; ++k) sim.step();
  return out;
}

/// A bound on AB2's deviation from an underdamped oscillation of frequency
/// omega over time T at step dt: the phase error (5/12)(omega dt)^2 omega T
/// of the principal root, plus the first (Euler) step's O((omega dt)^2), with
/// a factor 2 of margin.
double ab2_bound(double omega, double dt, double T, double x0) {
  const double h2 = (omega * dt) * (omega * dt);
  return 2.0 * x0 * (5.0 / 12.0 * h2 * omega * T + h2);
}

TEST(WallOscillator, Ab2MaxErrorFallsFourfoldWhenDtHalves) {
  const scenes::ThreadCount one_thread(1);
  const double k_p = 10, eta_p = 0.5, x0 = 0.01, T = 6.0;
  std::vector<double> err;
  for (double dt : {0.004, 0.002, 0.001}) {
    const Config cfg = scenes::config_with_target(
        0.5, {"target.k_p=" + num(k_p), "target.eta_p=" + num(eta_p), "integration.dt=" + num(dt), "run.steps=1"});
    ASSERT_EQ(build_target(cfg.target.diameter).r0.size(), 1u);
    err.push_back(run_walls(cfg, x0, T, [&](double t) { return damped(k_p, eta_p, x0, t); }).max_err);
  }
  RecordProperty("ratio_1", num(err[0] / err[1]));
  RecordProperty("ratio_2", num(err[1] / err[2]));
  EXPECT_NEAR(err[0] / err[1], 4.0, 0.2);
  EXPECT_NEAR(err[1] / err[2], 4.0, 0.2);
}

TEST(WallOscillator, IsolatedWallParticleFollowsDampedOscillation) {
  const scenes::ThreadCount one_thread(1);
  const double k_p = 10, eta_p = 0.5, x0 = 0.01, T = 6.0;
  const Config cfg = scenes::config_with_target(0.5, {"target.k_p=10", "target.eta_p=0.5", "run.steps=1"});
  const double dt = contact_constants(cfg).dt;
  const OscillatorRun r = run_walls(cfg, x0, T, [&](double t) { return damped(k_p, eta_p, x0, t); });
  const double bound = ab2_bound(std::sqrt(k_p / kM), dt, T, x0);
  RecordProperty("max_err_over_x0", num(r.max_err / x0));
  EXPECT_LE(r.max_err, bound);
  EXPECT_FALSE(r.monotone) << "an underdamped particle must oscillate";
}

TEST(WallOscillator, BondedHexagonBreathesAsDampedOscillatorOfThreeKp) {
  const scenes::ThreadCount one_thread(1);
  // Seven sites (the origin and its six neighbours). Expanding the ring by u
  // stretches the centre bond, the tether and the two ring bonds (whose sum
  // points inward with weight 2 cos 60) by u each: u'' = -3 k_p u - 3 eta_p u',
  // exactly, since the hexagon stays regular.
  const double k_p = 10, eta_p = 0.5, x0 = 0.005, T = 4.0;
  const Config cfg = scenes::config_with_target(2.0, {"target.k_p=10", "target.eta_p=0.5", "run.steps=1"});
  ASSERT_EQ(build_target(cfg.target.diameter).r0.size(), 7u);
  ASSERT_EQ(build_target(cfg.target.diameter).bonds.size(), 12u);
  const double dt = contact_constants(cfg).dt;
  const OscillatorRun r = run_walls(cfg, x0, T, [&](double t) { return damped(3 * k_p, 3 * eta_p, x0, t); });
  RecordProperty("max_err_over_x0", num(r.max_err / x0));
  EXPECT_LE(r.max_err, ab2_bound(std::sqrt(3 * k_p / kM), dt, T, x0));
  EXPECT_LE(r.max_centre, 1e-14) << "the centre site must not move";
}

/// Bound for an overdamped relaxation with rates s1, s2 (the fast one
/// dominates): AB2's error on e^{s t} peaks near t = 1/|s| at about
/// (5/12)(s dt)^2 / e, plus the Euler first step's (s dt)^2 / 2; margin 2.
double ab2_bound_overdamped(double s_fast, double dt, double x0) {
  const double h2 = (s_fast * dt) * (s_fast * dt);
  return 2.0 * x0 * (5.0 / 12.0 * h2 + 0.5 * h2);
}

TEST(WallOscillator, OverdampedWallParticleRelaxesAsTwoExponentials) {
  const scenes::ThreadCount one_thread(1);
  // Defaults (SPEC §5): k_p = 10, eta_p = 5 eta_n = 14.4: roots -0.73 and -13.7.
  const Config cfg = scenes::config_with_target(0.5, {"run.steps=1"});
  const double k_p = cfg.target.k_p, eta_p = cfg.target.eta_p, x0 = 0.01;
  ASSERT_GT(eta_p * eta_p, 4 * k_p * kM) << "the default tether must be overdamped";
  const double dt = contact_constants(cfg).dt;
  const double s_fast = 0.5 * eta_p + std::sqrt(0.25 * eta_p * eta_p - k_p);
  const OscillatorRun r = run_walls(cfg, x0, 8.0, [&](double t) { return damped(k_p, eta_p, x0, t); });
  RecordProperty("max_err_over_x0", num(r.max_err / x0));
  EXPECT_LE(r.max_err, ab2_bound_overdamped(s_fast, dt, x0));
  EXPECT_TRUE(r.monotone) << "an overdamped particle relaxes without oscillating";
  EXPECT_TRUE(r.positive);
}

TEST(WallOscillator, OverdampedHexagonBreathingRelaxesAsTwoExponentials) {
  const scenes::ThreadCount one_thread(1);
  const Config cfg = scenes::config_with_target(2.0, {"run.steps=1"});
  const double k = 3 * cfg.target.k_p, eta = 3 * cfg.target.eta_p, x0 = 0.005;
  const double dt = contact_constants(cfg).dt;
  const double s_fast = 0.5 * eta + std::sqrt(0.25 * eta * eta - k);
  const OscillatorRun r = run_walls(cfg, x0, 8.0, [&](double t) { return damped(k, eta, x0, t); });
  RecordProperty("max_err_over_x0", num(r.max_err / x0));
  EXPECT_LE(r.max_err, ab2_bound_overdamped(s_fast, dt, x0));
  EXPECT_TRUE(r.monotone);
  EXPECT_TRUE(r.positive);
  EXPECT_LE(r.max_centre, 1e-14);
}

}  // namespace
}  // namespace granjet
