// Contact, bond and tether kernels (SPEC §3, §5): the SIMD paths equal the
// double path bit for bit (DESIGN.md, determinism), and the double path obeys
// the spring-dashpot + Cundall-Strack law of SPEC §3.
#include "kernels/bonds.hpp"
#include "kernels/contact.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <numbers>
#include <vector>

namespace granjet::kernels {
namespace {

// Paper defaults (SPEC §3) with dt = 0.02 t_c; t_c from the same formula as
// contact_constants (reduced mass m/2, m = 1).
ContactParams paper_params(double mu) {
  ContactParams p;
  p.d = 1.0;
  p.k_n = 498.0;
  p.eta_n = 2.88;
  p.k_t = 0.2 * p.k_n;
  p.eta_t = 0.5 * p.eta_n;
  p.mu = mu;
  const double omega = std::sqrt(2.0 * p.k_n - p.eta_n * p.eta_n);
  p.dt = 0.02 * std::numbers::pi / omega;
  return p;
}

// Deterministic uniform doubles in [0, 1) (SplitMix64, standard constants).
struct Rng {
  std::uint64_t s;
  double uniform() {
    std::uint64_t z = (s += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    z ^= z >> 31;
    return double(z >> 11) * 0x1.0p-53;
  }
  double in(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  Vec3<double> unit() {
    for (;;) {
      const Vec3<double> v{in(-1, 1), in(-1, 1), in(-1, 1)};
      const double r2 = dot(v, v);
      if (r2 > 1e-4 && r2 <= 1.0) return (1.0 / std::sqrt(r2)) * v;
    }
  }
};

struct PairSample {
  Vec3<double> r, g, w_sum, delta_t;
};

// Touching pairs (overlap up to 0.05 d), approaching and separating (so the
// unclamped dashpot also gives attractive lanes), with histories from zero to
// twice the slip threshold, so that about half the lanes slip.
std::vector<PairSample> random_pairs(const ContactParams& p, std::size_t n, std::uint64_t seed) {
  Rng rng{seed};
  std::vector<PairSample> out(n);
  for (auto& s : out) {
    const Vec3<double> nrm = rng.unit();
    const double xi = rng.in(1e-6, 0.05);
    s.r = (p.d - xi) * nrm;
    s.g = rng.in(-2.0, 2.0) * nrm + rng.in(0.0, 1.5) * rng.unit();
    s.w_sum = rng.in(0.0, 4.0) * rng.unit();
    const double fn_scale = p.k_n * xi + p.eta_n * 2.0;
    s.delta_t = rng.in(0.0, 2.0) * (p.mu * fn_scale / (p.k_t > 0 ? p.k_t : 1.0)) * rng.unit();
  }
  // Edge lanes: at rest with no history (F~_t = 0), and exactly at r = d - tiny.
  out[0].g = {0, 0, 0}, out[0].w_sum = {0, 0, 0}, out[0].delta_t = {0, 0, 0};
  out[1].r = {p.d * (1 - 1e-15), 0, 0};
  return out;
}

// Outputs of one lane as 10 doubles: f, torque, fn, delta_t.
struct LaneOut {
  double v[10];
};
LaneOut lane_out(const PairForce<double>& f, const Vec3<double>& h) {
  return {{f.f.x, f.f.y, f.f.z, f.torque.x, f.torque.y, f.torque.z, f.fn, h.x, h.y, h.z}};
}

LaneOut scalar_contact(const ContactParams& p, const PairSample& s) {
  Vec3<double> h = s.delta_t;
  const auto f = contact_force<double>(p, PairState<double>{s.r, s.g, s.w_sum}, h);
  return lane_out(f, h);
}

// Runs the samples through batch type B, W lanes at a time, and returns the
// number of lanes whose 10 outputs differ in any bit from the double path.
template <class B>
std::size_t contact_mismatches(const ContactParams& p, const std::vector<PairSample>& samples) {
  constexpr std::size_t W = B::size;
  std::size_t bad = 0;
  for (std::size_t k = 0; k + W <= samples.size(); k += W) {
    alignas(64) double in[12][W];
    for (std::size_t l = 0; l < W; ++l) {
      const PairSample& s = samples[k + l];
      const double v[12] = {s.r.x, s.r.y, s.r.z, s.g.x, s.g.y, s.g.z,
                            s.w_sum.x, s.w_sum.y, s.w_sum.z, s.delta_t.x, s.delta_t.y, s.delta_t.z};
      for (int c = 0; c < 12; ++c) in[c][l] = v[c];
    }
    auto ld = [&](int c) { return B::load_aligned(in[c]); };
    PairState<B> st{{ld(0), ld(1), ld(2)}, {ld(3), ld(4), ld(5)}, {ld(6), ld(7), ld(8)}};
    Vec3<B> h{ld(9), ld(10), ld(11)};
    const PairForce<B> f = contact_force<B>(p, st, h);
    alignas(64) double out[10][W];
    const B* res[10] = {&f.f.x, &f.f.y, &f.f.z, &f.torque.x, &f.torque.y, &f.torque.z, &f.fn, &h.x, &h.y, &h.z};
    for (int c = 0; c < 10; ++c) res[c]->store_aligned(out[c]);
    for (std::size_t l = 0; l < W; ++l) {
      const LaneOut ref = scalar_contact(p, samples[k + l]);
      double got[10];
      for (int c = 0; c < 10; ++c) got[c] = out[c][l];
      if (std::memcmp(got, ref.v, sizeof got) != 0) ++bad;
    }
  }
  return bad;
}

// Independent long-double evaluation of SPEC §3, in the order it is written.
struct Reference {
  long double f[3], ft[3], torque[3], fn, delta[3], vt[3], n[3];
  long double trial_mag, cap;
  bool slip;
};
Reference reference_contact(const ContactParams& p, const PairSample& s) {
  using L = long double;
  Reference o{};
  const L r[3] = {s.r.x, s.r.y, s.r.z}, g[3] = {s.g.x, s.g.y, s.g.z}, w[3] = {s.w_sum.x, s.w_sum.y, s.w_sum.z};
  const L rij = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
  for (int a = 0; a < 3; ++a) o.n[a] = r[a] / rij;
  const L* n = o.n;
  const L xi = L(p.d) - rij, gn = g[0] * n[0] + g[1] * n[1] + g[2] * n[2];
  o.fn = L(p.k_n) * xi - L(p.eta_n) * gn;
  const L a = L(p.d) / 2;
  const L wxn[3] = {w[1] * n[2] - w[2] * n[1], w[2] * n[0] - w[0] * n[2], w[0] * n[1] - w[1] * n[0]};
  L vc[3];
  for (int c = 0; c < 3; ++c) vc[c] = g[c] - a * wxn[c];
  const L vcn = vc[0] * n[0] + vc[1] * n[1] + vc[2] * n[2];
  for (int c = 0; c < 3; ++c) o.vt[c] = vc[c] - vcn * n[c];
  L d[3] = {s.delta_t.x, s.delta_t.y, s.delta_t.z};
  for (int c = 0; c < 3; ++c) d[c] += o.vt[c] * L(p.dt);
  const L dn = d[0] * n[0] + d[1] * n[1] + d[2] * n[2];
  for (int c = 0; c < 3; ++c) d[c] -= dn * n[c];
  L ft[3];
  for (int c = 0; c < 3; ++c) ft[c] = -L(p.k_t) * d[c] - L(p.eta_t) * o.vt[c];
  o.trial_mag = std::sqrt(ft[0] * ft[0] + ft[1] * ft[1] + ft[2] * ft[2]);
  o.cap = L(p.mu) * std::fabs(o.fn);
  o.slip = o.trial_mag > o.cap;
  if (o.slip) {
    for (int c = 0; c < 3; ++c) ft[c] *= o.cap / o.trial_mag;
    for (int c = 0; c < 3; ++c) d[c] = -(ft[c] + L(p.eta_t) * o.vt[c]) / L(p.k_t);
  }
  for (int c = 0; c < 3; ++c) {
    o.ft[c] = ft[c];
    o.delta[c] = d[c];
    o.f[c] = o.fn * n[c] + ft[c];
  }
  const L ntf[3] = {n[1] * ft[2] - n[2] * ft[1], n[2] * ft[0] - n[0] * ft[2], n[0] * ft[1] - n[1] * ft[0]};
  for (int c = 0; c < 3; ++c) o.torque[c] = -a * ntf[c];
  return o;
}

// Lanes within this relative distance of the slip threshold may classify
// differently in double and long double; the law tests leave them out.
bool near_threshold(const Reference& r) {
  return std::fabs(r.trial_mag - r.cap) <= 1e-9L * (r.trial_mag + r.cap);
}

// Round-off scale of one contact: ~100 flops on numbers of size |F_n| + |F~_t|.
constexpr double kRel = 1e-12;

long double norm3(const long double* v) { return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

template <class B>
void check_contact_arch(const char* arch) {
  for (double mu : {0.0, 0.2, 0.5}) {
    const ContactParams p = paper_params(mu);
    const auto samples = random_pairs(p, 10000, 12345 + std::uint64_t(mu * 100));
    std::size_t slip = 0, stick = 0, attractive = 0;
    for (const auto& s : samples) {
      const Reference r = reference_contact(p, s);
      (r.slip ? slip : stick) += 1;
      attractive += r.fn < 0;
    }
    if (mu > 0) {
      EXPECT_GT(slip, samples.size() / 5) << "too few slipping lanes to test";
      EXPECT_GT(stick, samples.size() / 5) << "too few sticking lanes to test";
    }
    EXPECT_GT(attractive, samples.size() / 20) << "too few lanes with an attractive dashpot";
    EXPECT_EQ(contact_mismatches<B>(p, samples), 0u) << arch << ", mu = " << mu;
  }
}

TEST(ContactForce, Avx2PathEqualsDoublePathBitwise) {
#if defined(__AVX2__)
  check_contact_arch<xsimd::batch<double, xsimd::avx2>>("avx2");
#else
  GTEST_SKIP() << "built without AVX2";
#endif
}

TEST(ContactForce, Avx512PathEqualsDoublePathBitwise) {
#if defined(__AVX512F__)
  check_contact_arch<xsimd::batch<double, xsimd::avx512f>>("avx512f");
#else
  GTEST_SKIP() << "built without AVX-512F";
#endif
}

TEST(ContactForce, DefaultBatchPathEqualsDoublePathBitwise) {
  check_contact_arch<BatchD>("default batch");
}

TEST(ContactForce, NormalForceIsUnclampedSpringDashpot) {
  const ContactParams p = paper_params(0.2);
  const auto samples = random_pairs(p, 10000, 777);
  std::size_t attractive = 0;
  for (const auto& s : samples) {
    const Reference r = reference_contact(p, s);
    Vec3<double> h = s.delta_t;
    const auto f = contact_force<double>(p, PairState<double>{s.r, s.g, s.w_sum}, h);
    const long double scale = std::fabs(p.k_n * 0.05) + p.eta_n * std::sqrt(dot(s.g, s.g));
    ASSERT_NEAR(f.fn, double(r.fn), kRel * double(scale));
    // The normal part of the total force is fn (F_t lies in the tangent plane).
    const double fdotn = f.f.x * double(r.n[0]) + f.f.y * double(r.n[1]) + f.f.z * double(r.n[2]);
    ASSERT_NEAR(fdotn, double(r.fn), kRel * double(scale + r.cap + r.trial_mag));
    attractive += f.fn < 0;
  }
  EXPECT_GT(attractive, 0u) << "no lane exercised the attractive end of a contact";
}

TEST(ContactForce, StickingTangentialIsSpringDashpotOnProjectedHistory) {
  const ContactParams p = paper_params(0.5);
  const auto samples = random_pairs(p, 10000, 4242);
  std::size_t tested = 0;
  for (const auto& s : samples) {
    const Reference r = reference_contact(p, s);
    if (r.slip || near_threshold(r)) continue;
    ++tested;
    Vec3<double> h = s.delta_t;
    const auto f = contact_force<double>(p, PairState<double>{s.r, s.g, s.w_sum}, h);
    const double scale = double(std::fabs(r.fn) + r.trial_mag + 1e-3);
    // F = [k_n xi - eta_n g.n] n - k_t delta_t - eta_t v_t, delta_t advanced and projected.
    EXPECT_NEAR(f.f.x, double(r.f[0]), kRel * scale);
    EXPECT_NEAR(f.f.y, double(r.f[1]), kRel * scale);
    EXPECT_NEAR(f.f.z, double(r.f[2]), kRel * scale);
    // The spring keeps its advanced, projected value (no reset while sticking).
    const double dscale = double(norm3(r.delta) + 1e-6);
    EXPECT_NEAR(h.x, double(r.delta[0]), kRel * dscale);
    EXPECT_NEAR(h.y, double(r.delta[1]), kRel * dscale);
    EXPECT_NEAR(h.z, double(r.delta[2]), kRel * dscale);
    // tau = (-a n) x F_t.
    EXPECT_NEAR(f.torque.x, double(r.torque[0]), kRel * scale);
    EXPECT_NEAR(f.torque.y, double(r.torque[1]), kRel * scale);
    EXPECT_NEAR(f.torque.z, double(r.torque[2]), kRel * scale);
    if (::testing::Test::HasFailure()) return;
  }
  EXPECT_GT(tested, 2000u);
}

TEST(ContactForce, SlipCapsTangentialAtMuFn) {
  const ContactParams p = paper_params(0.5);
  const auto samples = random_pairs(p, 10000, 999);
  std::size_t tested = 0;
  for (const auto& s : samples) {
    const Reference r = reference_contact(p, s);
    if (!r.slip || near_threshold(r)) continue;
    ++tested;
    Vec3<double> h = s.delta_t;
    const auto f = contact_force<double>(p, PairState<double>{s.r, s.g, s.w_sum}, h);
    // F_t = total force minus its normal part.
    const double fn = f.fn;
    const Vec3<double> n{double(r.n[0]), double(r.n[1]), double(r.n[2])};
    const Vec3<double> ft = f.f - fn * n;
    const double ft_mag = std::sqrt(dot(ft, ft));
    const double cap = p.mu * std::fabs(fn);
    const double scale = std::fabs(fn) + double(r.trial_mag);
    ASSERT_NEAR(ft_mag, cap, kRel * scale);
    // Along the trial force.
    EXPECT_NEAR(ft.x, double(r.ft[0]), kRel * scale);
    EXPECT_NEAR(ft.y, double(r.ft[1]), kRel * scale);
    EXPECT_NEAR(ft.z, double(r.ft[2]), kRel * scale);
    // Spring reset: delta_t = -(F_t + eta_t v_t) / k_t, so the trial force of
    // the reset spring is the capped force.
    const Vec3<double> vt{double(r.vt[0]), double(r.vt[1]), double(r.vt[2])};
    const Vec3<double> reset = (-1.0 / p.k_t) * (ft + p.eta_t * vt);
    const double dscale = scale / p.k_t;
    EXPECT_NEAR(h.x, reset.x, kRel * dscale);
    EXPECT_NEAR(h.y, reset.y, kRel * dscale);
    EXPECT_NEAR(h.z, reset.z, kRel * dscale);
    const Vec3<double> trial_after = -p.k_t * h - p.eta_t * vt;
    EXPECT_NEAR(std::sqrt(dot(trial_after, trial_after)), cap, kRel * scale);
    if (::testing::Test::HasFailure()) return;
  }
  EXPECT_GT(tested, 2000u);
}

TEST(ContactForce, FrictionlessGivesNoTorqueAndNoHistory) {
  const ContactParams p = paper_params(0.0);
  const auto samples = random_pairs(p, 10000, 31337);
  for (const auto& s : samples) {
    const Reference r = reference_contact(p, s);
    for (const Vec3<double> h0 : {Vec3<double>{0, 0, 0}, s.delta_t}) {
      Vec3<double> h = h0;
      const auto f = contact_force<double>(p, PairState<double>{s.r, s.g, s.w_sum}, h);
      ASSERT_EQ(f.torque.x, 0.0);
      ASSERT_EQ(f.torque.y, 0.0);
      ASSERT_EQ(f.torque.z, 0.0);
      ASSERT_EQ(std::memcmp(&h, &h0, sizeof h), 0) << "mu = 0 must not touch the history";
      // Purely normal: F = fn n.
      const Vec3<double> n{double(r.n[0]), double(r.n[1]), double(r.n[2])};
      const Vec3<double> fxn = cross(f.f, n);
      ASSERT_LE(std::sqrt(dot(fxn, fxn)), kRel * (std::fabs(f.fn) + 1e-3));
      ASSERT_NEAR(f.fn, double(r.fn), kRel * (p.k_n * 0.05 + p.eta_n * 4));
    }
  }
}

// --- bonds and tethers (SPEC §5) --------------------------------------------

struct BondSample {
  Vec3<double> r, g;
};
std::vector<BondSample> random_bonds(std::size_t n, std::uint64_t seed) {
  Rng rng{seed};
  std::vector<BondSample> out(n);
  for (auto& s : out) {
    s.r = rng.in(0.8, 1.2) * rng.unit();
    s.g = rng.in(0.0, 2.0) * rng.unit();
  }
  return out;
}

template <class B>
std::size_t bond_and_tether_mismatches(const BondParams& p, const std::vector<BondSample>& samples) {
  constexpr std::size_t W = B::size;
  std::size_t bad = 0;
  for (std::size_t k = 0; k + W <= samples.size(); k += W) {
    alignas(64) double in[6][W];
    for (std::size_t l = 0; l < W; ++l) {
      const auto& s = samples[k + l];
      const double v[6] = {s.r.x, s.r.y, s.r.z, s.g.x, s.g.y, s.g.z};
      for (int c = 0; c < 6; ++c) in[c][l] = v[c];
    }
    auto ld = [&](int c) { return B::load_aligned(in[c]); };
    const Vec3<B> r{ld(0), ld(1), ld(2)}, g{ld(3), ld(4), ld(5)};
    const Vec3<B> fb = bond_force<B>(p, r, g), ft = tether_force<B>(p, r, g);
    alignas(64) double out[6][W];
    fb.x.store_aligned(out[0]), fb.y.store_aligned(out[1]), fb.z.store_aligned(out[2]);
    ft.x.store_aligned(out[3]), ft.y.store_aligned(out[4]), ft.z.store_aligned(out[5]);
    for (std::size_t l = 0; l < W; ++l) {
      const auto& s = samples[k + l];
      const Vec3<double> rb = bond_force<double>(p, s.r, s.g), rt = tether_force<double>(p, s.r, s.g);
      const double ref[6] = {rb.x, rb.y, rb.z, rt.x, rt.y, rt.z};
      double got[6];
      for (int c = 0; c < 6; ++c) got[c] = out[c][l];
      if (std::memcmp(got, ref, sizeof got) != 0) ++bad;
    }
  }
  return bad;
}

template <class B>
void check_bonds_arch(const char* arch) {
  BondParams p;
  p.k_p = 10.0;
  p.eta_p = 14.4;
  p.d = 1.0;
  EXPECT_EQ(bond_and_tether_mismatches<B>(p, random_bonds(10000, 2024)), 0u) << arch;
}

TEST(BondForce, Avx2PathEqualsDoublePathBitwise) {
#if defined(__AVX2__)
  check_bonds_arch<xsimd::batch<double, xsimd::avx2>>("avx2");
#else
  GTEST_SKIP() << "built without AVX2";
#endif
}

TEST(BondForce, Avx512PathEqualsDoublePathBitwise) {
#if defined(__AVX512F__)
  check_bonds_arch<xsimd::batch<double, xsimd::avx512f>>("avx512f");
#else
  GTEST_SKIP() << "built without AVX-512F";
#endif
}

TEST(BondForce, IsDampedSpringAlongTheBond) {
  BondParams p;
  p.k_p = 10.0;
  p.eta_p = 14.4;
  for (const auto& s : random_bonds(1000, 5)) {
    const double r = std::sqrt(dot(s.r, s.r));
    const Vec3<double> n = (1.0 / r) * s.r;
    const double expect = -p.k_p * (r - p.d) - p.eta_p * dot(s.g, n);
    const Vec3<double> f = bond_force<double>(p, s.r, s.g);
    const double scale = p.k_p * 0.2 + p.eta_p * 2.0;
    ASSERT_NEAR(f.x, expect * n.x, kRel * scale);
    ASSERT_NEAR(f.y, expect * n.y, kRel * scale);
    ASSERT_NEAR(f.z, expect * n.z, kRel * scale);
  }
}

TEST(TetherForce, IsDampedSpringToTheSite) {
  BondParams p;
  p.k_p = 10.0;
  p.eta_p = 14.4;
  for (const auto& s : random_bonds(1000, 6)) {
    const Vec3<double> f = tether_force<double>(p, s.r, s.g);
    const double scale = p.k_p * 1.2 + p.eta_p * 2.0;
    ASSERT_NEAR(f.x, -p.k_p * s.r.x - p.eta_p * s.g.x, kRel * scale);
    ASSERT_NEAR(f.y, -p.k_p * s.r.y - p.eta_p * s.g.y, kRel * scale);
    ASSERT_NEAR(f.z, -p.k_p * s.r.z - p.eta_p * s.g.z, kRel * scale);
  }
}

}  // namespace
}  // namespace granjet::kernels
