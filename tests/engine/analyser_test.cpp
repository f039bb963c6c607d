// Analyser on fields with known answers (SPEC §9): a built shear field,
// thermal noise, a static contact network, rotation about the axis, blocks.
#include "engine/analyser.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>
#include <numeric>
#include <random>

#include "engine/rheology.hpp"

namespace granjet {
namespace {

using std::numbers::pi;

// Particles and contacts owning the arrays a SampleView points into.
struct Scene {
  std::vector<double> x, y, z, vx, vy, vz, fx, fy, fz;
  std::vector<std::uint8_t> is_grain;
  std::vector<std::uint32_t> pi_, pj_;

  std::uint32_t add(double px, double py, double pz, double ux, double uy, double uz, bool grain = true) {
    x.push_back(px), y.push_back(py), z.push_back(pz);
    vx.push_back(ux), vy.push_back(uy), vz.push_back(uz);
    is_grain.push_back(grain ? 1 : 0);
    return static_cast<std::uint32_t>(x.size() - 1);
  }
  void contact(std::uint32_t i, std::uint32_t j, double Fx, double Fy, double Fz) {
    pi_.push_back(i), pj_.push_back(j);
    fx.push_back(Fx), fy.push_back(Fy), fz.push_back(Fz);
  }
  SampleView view() const {
    SampleView v;
    v.n_slots = x.size();
    v.x = x.data(), v.y = y.data(), v.z = z.data();
    v.vx = vx.data(), v.vy = vy.data(), v.vz = vz.data();
    v.is_grain = is_grain.data();
    v.n_contacts = pi_.size();
    v.pair_i = pi_.data(), v.pair_j = pj_.data();
    v.fx = fx.data(), v.fy = fy.data(), v.fz = fz.data();
    return v;
  }
  // Rotation about the z axis of positions, velocities and forces.
  Scene rotated(double angle) const {
    Scene s = *this;
    const double c = std::cos(angle), sn = std::sin(angle);
    auto rot = [&](std::vector<double>& a, std::vector<double>& b) {
      for (std::size_t i = 0; i < a.size(); ++i) {
        const double u = a[i], w = b[i];
        a[i] = c * u - sn * w;
        b[i] = sn * u + c * w;
      }
    };
    rot(s.x, s.y);
    rot(s.vx, s.vy);
    rot(s.fx, s.fy);
    return s;
  }
};

AnalysisSetup small_setup(int blocks = 2) {
  AnalysisSetup su;
  su.dz = 5.0;
  su.dr = 2.2;
  su.bins = 6;
  su.blocks = blocks;
  su.window_start = 0;
  su.window_end = blocks;  // block b holds t in [b, b + 1)
  su.e_eff = 0.616;
  return su;
}

double shell_volume(const AnalysisSetup& su, int k) { return pi * (2 * k + 1) * su.dr * su.dr * su.dz; }

// Wilson-Hilferty: two-sided p of a chi^2 value with k degrees of freedom.
double chi2_two_sided_p(double x, double k) {
  const double h = 2.0 / (9 * k);
  const double zs = (std::cbrt(x / k) - (1 - h)) / std::sqrt(h);
  const double F = 0.5 * std::erfc(-zs / std::sqrt(2.0));
  return 2 * std::min(F, 1 - F);
}

// |a - b| <= tol * (largest |value| of the table), element by element.
void expect_table_near(const std::vector<double>& a, const std::vector<double>& b, double tol, const std::string& what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  double scale = 0;
  for (double v : a)
    if (std::isfinite(v)) scale = std::max(scale, std::abs(v));
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::isnan(a[i]) || std::isnan(b[i])) {
      EXPECT_TRUE(std::isnan(a[i]) && std::isnan(b[i])) << what << "[" << i << "]";
      continue;
    }
    EXPECT_LE(std::abs(a[i] - b[i]), tol * scale) << what << "[" << i << "] " << a[i] << " vs " << b[i];
  }
}

void expect_profiles_near(const Profiles& p, const Profiles& q, double tol) {
  for (const auto& f : profile_fields()) {
    expect_table_near((p.*f.member).value, (q.*f.member).value, tol, std::string(f.name));
    expect_table_near((p.*f.member).err, (q.*f.member).err, tol, std::string(f.name) + "_err");
    expect_table_near((p.*f.member).err_block, (q.*f.member).err_block, tol, std::string(f.name) + "_err_block");
  }
}

void expect_raw_near(const RawSums& a, const RawSums& b, double tol) {
  ASSERT_EQ(a.M.size(), b.M.size());
  for (std::size_t blk = 0; blk < a.M.size(); ++blk) {
    EXPECT_EQ(a.samples[blk], b.samples[blk]);
    for (auto mesh : {&RawSums::M, &RawSums::H, &RawSums::S}) {
      const MeshSums &u = (a.*mesh)[blk], &w = (b.*mesh)[blk];
      expect_table_near(u.count, w.count, 0, "count");
      expect_table_near(u.sum_rho, w.sum_rho, tol, "sum_rho");
      expect_table_near(u.sum_z, w.sum_z, tol, "sum_z");
      expect_table_near(u.sum_mv, w.sum_mv, tol, "sum_mv");
      expect_table_near(u.sum_mvv, w.sum_mvv, tol, "sum_mvv");
      expect_table_near(u.sum_fr, w.sum_fr, tol, "sum_fr");
    }
  }
}

// A random scene with mean flow, noise, walls below, and contacts.
Scene random_scene(std::uint64_t seed, int grains) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> U(0, 1);
  std::normal_distribution<double> G(0, 1);
  Scene s;
  for (int i = 0; i < grains; ++i) {
    const double rho = 15.0 * std::sqrt(U(rng)), th = 2 * pi * U(rng), z = -0.5 + 6.5 * U(rng);
    const double c = std::cos(th), sn = std::sin(th);
    const double vr = 0.3 * z + 0.1 * G(rng), vt = 0.05 * rho + 0.1 * G(rng), vz = -1 + 0.04 * rho + 0.1 * G(rng);
    s.add(rho * c, rho * sn, z, vr * c - vt * sn, vr * sn + vt * c, vz);
  }
  for (int i = 0; i < 50; ++i) s.add(0.9 * (i % 10) - 4, 0.9 * (i / 10) - 2, 0.0, 0, 0, 0, false);
  const auto n = static_cast<std::uint32_t>(s.x.size());
  for (int c = 0; c < 2 * grains; ++c) {
    const auto i = static_cast<std::uint32_t>(rng() % n), j = static_cast<std::uint32_t>(rng() % n);
    if (i == j) continue;
    s.contact(std::min(i, j), std::max(i, j), G(rng), G(rng), G(rng) - 0.5);
  }
  return s;
}

TEST(Analyser, ShearFieldGivesPaperAndCentroidShearRates) {
  const AnalysisSetup su = small_setup();
  const int K = su.bins;
  const double gamma = 0.7, beta = -0.3;
  Scene s;
  // Offsets keep lattice sites off every bin edge and off the axis. Layers
  // are uneven in z and start at 0.8 d as near a real wall: on even layers
  // the difference of the halves' mean z would not see where H is split.
  const double h = 0.53;
  for (int i = -32; i <= 32; ++i)
    for (int j = -32; j <= 32; ++j)
      for (int l = 0; l < 14; ++l) {
        const double x = (i + 0.1234) * h, y = (j + 0.4321) * h, z = 0.8 + 4.15 * std::pow((l + 0.5) / 14, 1.3);
        const double rho = std::hypot(x, y);
        s.add(x, y, z, gamma * z * x / rho, gamma * z * y / rho, beta * rho);
      }
  Analyser an(su);
  an.sample(0.5, s.view());
  an.sample(1.5, s.view());
  const Profiles p = derive_profiles(su, {an.raw()});

  // The lattice's own bin means and variances, binned here by comparisons.
  std::vector<double> nz_lo(K), z_lo(K), nz_up(K), z_up(K), ns(K + 1), rho_s(K + 1);
  std::vector<double> nm(K), zm(K), zzm(K), rm(K), rrm(K);
  for (std::size_t i = 0; i < s.x.size(); ++i) {
    const double rho = std::hypot(s.x[i], s.y[i]), z = s.z[i];
    if (!(z > 0 && z < su.dz)) continue;
    for (int k = 0; k < K; ++k)
      if (rho >= k * su.dr && rho < (k + 1) * su.dr) {
        (z < su.dz / 2 ? nz_lo : nz_up)[k] += 1;
        (z < su.dz / 2 ? z_lo : z_up)[k] += z;
        nm[k] += 1, zm[k] += z, zzm[k] += z * z, rm[k] += rho, rrm[k] += rho * rho;
      }
    for (int j = 0; j <= K; ++j) {
      const double lo = j == 0 ? 0.0 : (j - 0.5) * su.dr, hi = (j + 0.5) * su.dr;
      if (rho >= lo && rho < hi) ns[j] += 1, rho_s[j] += rho;
    }
  }
  for (int k = 0; k < K; ++k) {
    ASSERT_GT(nz_lo[k], 0);
    const double dzbar = z_up[k] / nz_up[k] - z_lo[k] / nz_lo[k];
    const double drbar = rho_s[k + 1] / ns[k + 1] - rho_s[k] / ns[k];
    const double paper = gamma * dzbar / (su.dz / 2) + beta * drbar / su.dr;
    EXPECT_NEAR(p.D_rz.value[k], paper, 1e-12) << "bin " << k;
    EXPECT_NEAR(p.D_rz_centroid.value[k], gamma + beta, 1e-12) << "bin " << k;
    const double mz = zm[k] / nm[k], mr = rm[k] / nm[k];
    const double var_z = zzm[k] / nm[k] - mz * mz, var_r = rrm[k] / nm[k] - mr * mr;
    const double T = (gamma * gamma * var_z + beta * beta * var_r) / 3;
    EXPECT_NEAR(p.T_g.value[k], T, 1e-12 * std::max(1.0, T)) << "bin " << k;
    EXPECT_NEAR(p.n.value[k], nm[k] / shell_volume(su, k), 1e-12) << "bin " << k;
    EXPECT_NEAR(p.v_theta.value[k], 0.0, 1e-12);
    EXPECT_NEAR(p.v_r.value[k], gamma * mz, 1e-12);
    EXPECT_NEAR(p.v_z.value[k], beta * mr, 1e-12);
  }
  // The paper's spacing is biased here: the two rates must differ somewhere.
  double most = 0;
  for (int k = 0; k < K; ++k) most = std::max(most, std::abs(p.D_rz.value[k] - p.D_rz_centroid.value[k]));
  EXPECT_GT(most, 1e-3);
}

TEST(Analyser, ThermalVelocitiesGiveKineticStressNT) {
  const AnalysisSetup su = small_setup();
  const int K = su.bins;
  const double T = 0.37;
  std::mt19937_64 rng(20240611);
  std::uniform_real_distribution<double> U(0, 1);
  std::normal_distribution<double> G(0, std::sqrt(T / su.mass));
  Scene s;
  for (int i = 0; i < 3000; ++i) {
    const double rho = K * su.dr * std::sqrt(U(rng)), th = 2 * pi * U(rng);
    s.add(rho * std::cos(th), rho * std::sin(th), su.dz * U(rng), 0, 0, 0);
  }
  Analyser an(su);
  const int samples = 20;
  for (int t = 0; t < samples; ++t) {
    for (std::size_t i = 0; i < s.x.size(); ++i) s.vx[i] = G(rng), s.vy[i] = G(rng), s.vz[i] = G(rng) - 0.5;
    an.sample(t * (2.0 / samples), s.view());
  }
  const Profiles p = derive_profiles(su, {an.raw()});
  const RawSums tot = pool_blocks(an.raw());

  // Sum over bins of (N_k - 1) sigma_aa V S / T ~ chi^2; off-diagonals ~ N(0, (N-1) T^2).
  double diag[3] = {0, 0, 0}, dof = 0, tg = 0, off = 0;
  for (int k = 0; k < K; ++k) {
    const double N = tot.M[0].count[k], VS = shell_volume(su, k) * samples;
    ASSERT_GT(N, 100);
    for (int a = 0; a < 3; ++a) diag[a] += p.sigma_kinetic.value[9 * k + 4 * a] * VS / T;
    dof += N - 1;
    tg += 3 * N * p.T_g.value[k] / T;
    for (auto ab : {1, 2, 5}) off += std::pow(p.sigma_kinetic.value[9 * k + ab] * VS / (T * std::sqrt(N - 1)), 2);
    for (auto [ab, ba] : {std::pair{1, 3}, std::pair{2, 6}, std::pair{5, 7}})
      EXPECT_DOUBLE_EQ(p.sigma_kinetic.value[9 * k + ab], p.sigma_kinetic.value[9 * k + ba]);
    EXPECT_EQ(p.sigma_contact.value[9 * k], 0.0);
  }
  for (int a = 0; a < 3; ++a) EXPECT_GT(chi2_two_sided_p(diag[a], dof), 0.01) << "component " << a;
  EXPECT_GT(chi2_two_sided_p(tg, 3 * dof), 0.01);
  EXPECT_GT(chi2_two_sided_p(off, 3 * K), 0.01);
  // The test has power: a temperature 5% off is rejected.
  EXPECT_LT(chi2_two_sided_p(tg / 1.05, 3 * dof), 0.01);
}

TEST(Analyser, StaticContactNetworkGivesHandSummedContactStress) {
  for (auto binning : {ContactBinning::ContactPoint, ContactBinning::GrainCentre}) {
    AnalysisSetup su = small_setup(2);
    su.binning = binning;
    Scene s;
    // Pair A on the x axis (frame = Cartesian), bin 1.
    const auto a0 = s.add(3.0, 0.0, 1.0, 0, 0, 0), a1 = s.add(3.0, 0.0, 1.9, 0, 0, 0);
    s.contact(a0, a1, 0.3, -0.2, 1.5);
    // Pair B around (0, 5, 2): midpoint at theta = 90 degrees, bin 2.
    const auto b0 = s.add(-0.3, 5.0, 2.0, 0, 0, 0), b1 = s.add(0.3, 5.0, 2.0, 0, 0, 0);
    s.contact(b0, b1, 1.0, 2.0, 3.0);
    // Grain on a wall particle at z = 0: midpoint z = 0.475, bin 0; the wall end is outside 0 < z.
    const auto g = s.add(0.5, 0.5, 0.95, 0, 0, 0), w = s.add(0.5, 0.5, 0.0, 0, 0, 0, false);
    s.contact(g, w, 0.0, 0.0, 4.0);
    Analyser an(su);
    an.sample(0.2, s.view());
    an.sample(1.2, s.view());
    const Profiles p = derive_profiles(su, {an.raw()});

    // Hand sums of F_a r_b per bin and sample; sigma^C = (2 samples x sum) / (V 2).
    std::vector<double> fr(9 * su.bins, 0.0);
    auto add_rot = [&](int k, double th, const double F[3], const double r[3], double scale) {
      const double c = std::cos(th), sn = std::sin(th);
      const double Fl[3] = {c * F[0] + sn * F[1], -sn * F[0] + c * F[1], F[2]};
      const double rl[3] = {c * r[0] + sn * r[1], -sn * r[0] + c * r[1], r[2]};
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) fr[9 * k + 3 * i + j] += scale * Fl[i] * rl[j];
    };
    const double FA[3] = {0.3, -0.2, 1.5}, rA[3] = {0, 0, -0.9};
    const double FB[3] = {1.0, 2.0, 3.0}, rB[3] = {-0.6, 0, 0};
    const double FG[3] = {0, 0, 4.0}, rG[3] = {0, 0, 0.95};
    if (binning == ContactBinning::ContactPoint) {
      add_rot(1, 0.0, FA, rA, 1.0);
      add_rot(2, pi / 2, FB, rB, 1.0);  // F' = (2, -1, 3), r' = (0, 0.6, 0)
      add_rot(0, pi / 4, FG, rG, 1.0);
    } else {
      add_rot(1, 0.0, FA, rA, 0.5);
      add_rot(1, 0.0, FA, rA, 0.5);
      add_rot(2, std::atan2(5.0, -0.3), FB, rB, 0.5);
      add_rot(2, std::atan2(5.0, 0.3), FB, rB, 0.5);
      add_rot(0, pi / 4, FG, rG, 0.5);
    }
    for (int k = 0; k < su.bins; ++k)
      for (int ij = 0; ij < 9; ++ij)
        EXPECT_NEAR(p.sigma_contact.value[9 * k + ij], fr[9 * k + ij] / shell_volume(su, k), 1e-14)
            << "bin " << k << " element " << ij;
    if (binning == ContactBinning::ContactPoint) {
      // Pair B by hand: F_r r_theta = 2 x 0.6, F_theta r_theta = -1 x 0.6.
      EXPECT_NEAR(p.sigma_contact.value[9 * 2 + 1], 1.2 / shell_volume(su, 2), 1e-14);
      EXPECT_NEAR(p.sigma_contact.value[9 * 2 + 4], -0.6 / shell_volume(su, 2), 1e-14);
      // H and S see pair A too: midpoint z = 1.45 (lower half), rho = 3 (s_1).
      const RawSums& r = an.raw();
      EXPECT_DOUBLE_EQ(r.H[0].sum_fr[9 * 1 + 3 * 2 + 2], 1.5 * -0.9);
      EXPECT_EQ(r.H[0].sum_fr[9 * (su.bins + 1) + 3 * 2 + 2], 0.0);
      EXPECT_DOUBLE_EQ(r.S[0].sum_fr[9 * 1 + 3 * 2 + 2], 1.5 * -0.9);
    }
  }
}

TEST(Analyser, RotationAboutTheAxisLeavesEveryTableUnchanged) {
  for (auto binning : {ContactBinning::ContactPoint, ContactBinning::GrainCentre}) {
    AnalysisSetup su = small_setup(4);
    su.binning = binning;
    std::vector<Scene> scenes;
    for (int t = 0; t < 8; ++t) scenes.push_back(random_scene(100 + t, 4000));
    auto run = [&](double angle) {
      Analyser an(su);
      for (int t = 0; t < 8; ++t) an.sample(0.5 * t + 0.25, scenes[t].rotated(angle).view());
      return an;
    };
    const Analyser ref = run(0.0);
    const Profiles p0 = derive_profiles(su, {ref.raw()}, 0.25);
    ASSERT_GT(p0.sigma_contact.value[9 * 2 + 2] * p0.sigma_contact.value[9 * 2 + 2], 0);
    for (double angle : {0.3, 1.7, pi, -2.5, 2 * pi / 3}) {
      const Analyser rot = run(angle);
      expect_raw_near(ref.raw(), rot.raw(), 1e-12);
      expect_profiles_near(p0, derive_profiles(su, {rot.raw()}, 0.25), 1e-12);
    }
  }
}

TEST(Analyser, SamplesOutsideTheWindowAreIgnored) {
  AnalysisSetup su = small_setup(2);
  su.window_start = 10;
  su.window_end = 12;
  Analyser an(su);
  EXPECT_EQ(an.block_of(9.99), -1);
  EXPECT_EQ(an.block_of(10.0), 0);
  EXPECT_EQ(an.block_of(11.0), 1);
  EXPECT_EQ(an.block_of(12.0), -1);
  const Scene s = random_scene(7, 100);
  an.sample(9.0, s.view());
  an.sample(12.5, s.view());
  EXPECT_EQ(an.samples(), 0);
  an.sample(11.5, s.view());
  EXPECT_EQ(an.samples(), 1);
  EXPECT_EQ(an.raw().samples[1], 1.0);
}

TEST(Analyser, IdenticalBlocksGiveZeroError) {
  const AnalysisSetup su = small_setup(5);
  const Scene s = random_scene(3, 3000);
  Analyser an(su);
  for (int b = 0; b < su.blocks; ++b) an.sample(b + 0.5, s.view());
  Analyser one(small_setup(1));
  one.sample(0.5, s.view());
  const Profiles p = derive_profiles(su, {an.raw()});
  int finite = 0;
  for (const auto& f : profile_fields()) {
    const Quantity& q = p.*f.member;
    for (std::size_t i = 0; i < q.err.size(); ++i) {
      if (!std::isfinite(q.value[i])) continue;
      ++finite;
      EXPECT_EQ(q.err[i], 0.0) << f.name << "[" << i << "]";
      EXPECT_EQ(q.err_block[i], 0.0) << f.name << "[" << i << "]";
    }
  }
  EXPECT_GT(finite, 100);
  // The pooled value is the one block's value (means, not sums).
  const Profiles q = derive_profiles(small_setup(1), {one.raw()});
  expect_table_near(p.sigma.value, q.sigma.value, 1e-13, "sigma");
  expect_table_near(p.D_rz.value, q.D_rz.value, 1e-13, "D_rz");
  // And unequal blocks do give an error.
  Analyser two(su);
  for (int b = 0; b < su.blocks; ++b) two.sample(b + 0.5, random_scene(50 + b, 3000).view());
  EXPECT_GT(derive_profiles(su, {two.raw()}).P.err[2], 0.0);
}

TEST(Analyser, PoolingTwoRunsEqualsOneRunWithBothSampleSets) {
  const AnalysisSetup su = small_setup(4);
  Analyser a(su), b(su), both(su);
  for (int t = 0; t < 8; ++t) {
    const Scene sa = random_scene(1000 + t, 2000), sb = random_scene(2000 + t, 2000);
    const double time = 0.5 * t + 0.1;
    a.sample(time, sa.view());
    b.sample(time, sb.view());
    both.sample(time, sa.view());
    both.sample(time, sb.view());
  }
  expect_raw_near(pool_runs({a.raw(), b.raw()}), both.raw(), 1e-12);
  const Profiles pooled = derive_profiles(su, {a.raw(), b.raw()});
  const Profiles single = derive_profiles(su, {both.raw()});
  EXPECT_EQ(pooled.runs, 2);
  for (const auto& f : profile_fields()) {
    expect_table_near((pooled.*f.member).value, (single.*f.member).value, 1e-12, f.name);
    expect_table_near((pooled.*f.member).err_block, (single.*f.member).err, 1e-12, f.name);
  }
  // Seed error of two runs: SD / sqrt(2) = |x_a - x_b| / 2.
  const Profiles pa = derive_profiles(su, {a.raw()}), pb = derive_profiles(su, {b.raw()});
  for (int k = 0; k < su.bins; ++k)
    EXPECT_NEAR(pooled.P.err[k], std::abs(pa.P.value[k] - pb.P.value[k]) / 2, 1e-12 * std::abs(pa.P.value[k]));
}

}  // namespace
}  // namespace granjet

namespace granjet {
namespace {

// Every kernel path of the analyser (run.kernel) sums the same numbers in the
// same order: bitwise equal raw sums on a random scene that has grains on the
// axis, on bin edges, out of the layer, walls and removed grains, with
// both contact binnings and lane remainders.
TEST(Analyser, KernelPathsGiveBitwiseEqualSums) {
  std::mt19937_64 g(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (const auto binning : {ContactBinning::ContactPoint, ContactBinning::GrainCentre}) {
    AnalysisSetup su;
    su.binning = binning;
    su.window_start = 0, su.window_end = 10;
    Scene s;
    for (int k = 0; k < 203; ++k) {
      double px = 8.0 * u(g), py = 8.0 * u(g), pz = 3.0 + 3.5 * u(g);
      if (k % 17 == 0) px = py = 0.0;                      // on the axis
      if (k % 13 == 0) px = su.dr * double(k % 5), py = 0;  // on a bin edge
      s.add(px, py, pz, u(g), u(g), u(g), k % 11 != 0);    // some walls / removed
    }
    for (int c = 0; c < 301; ++c)
      s.contact(std::uint32_t(g() % 203), std::uint32_t(g() % 203), 10 * u(g), 10 * u(g), 10 * u(g));
    std::vector<RawSums> sums;
    for (const KernelPath k : available_kernel_paths()) {
      Analyser an(su);
      an.set_kernel(k);
      an.sample(0.5, s.view());
      an.sample(5.5, s.rotated(0.3).view());
      sums.push_back(an.raw());
    }
    ASSERT_GE(sums.size(), 1u);
    double total = 0;
    for (const auto& m : sums[0].M) total += std::accumulate(m.count.begin(), m.count.end(), 0.0);
    EXPECT_GT(total, 50.0) << "the scene must put grains in the bins";
    auto bits = [](const std::vector<double>& a) {
      std::vector<std::uint64_t> b(a.size());
      std::memcpy(b.data(), a.data(), a.size() * sizeof(double));
      return b;
    };
    for (std::size_t k = 1; k < sums.size(); ++k)
      for (std::size_t blk = 0; blk < sums[0].M.size(); ++blk)
        for (auto mesh : {&RawSums::M, &RawSums::H, &RawSums::S}) {
          const MeshSums &a = (sums[0].*mesh)[blk], &b = (sums[k].*mesh)[blk];
          for (auto f : {&MeshSums::count, &MeshSums::sum_rho, &MeshSums::sum_z, &MeshSums::sum_mv,
                         &MeshSums::sum_mvv, &MeshSums::sum_fr})
            EXPECT_EQ(bits(a.*f), bits(b.*f)) << kernel_path_name(available_kernel_paths()[k]) << " block " << blk;
        }
  }
}

}  // namespace
}  // namespace granjet
