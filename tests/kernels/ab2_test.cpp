// The AB2 kernels (SPEC §4): every SIMD path equals the double path bitwise
// on random data, at every alignment and remainder; the drift of the rigid
// jet equals the full update of a force-free grain in free flight. Also the
// SIMD shims of the step (kernels/simd.hpp).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "engine/jet.hpp"
#include "kernels/ab2.hpp"

namespace granjet::kernels {
namespace {

std::vector<double> random(std::size_t n, std::uint64_t seed, double scale) {
  SplitMix64 g(seed);
  std::vector<double> v(n);
  for (auto& x : v) x = scale * (2.0 * double(g.next() >> 11) * 0x1.0p-53 - 1.0);
  return v;
}

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

bool same(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

template <class B>
void check_paths(const char* arch) {
  const double dt = 0.0019987;
  for (std::size_t begin : {0u, 1u, 3u})
    for (std::size_t end : {begin, begin + 1, begin + 7, begin + 8, begin + 17, std::size_t(1001)}) {
      auto q = random(1024, 1, 50.0), r = random(1024, 2, 2.0), rp = random(1024, 3, 2.0);
      auto q2 = q, rp2 = rp, f = random(1024, 4, 300.0);
      ab2_component<double>(q.data(), r.data(), rp.data(), dt, begin, end);
      ab2_component<B>(q2.data(), r.data(), rp2.data(), dt, begin, end);
      EXPECT_TRUE(same(q, q2) && same(rp, rp2)) << arch << " ab2_component [" << begin << ", " << end << ")";
      auto v = random(1024, 5, 1.0), ap = random(1024, 6, 300.0);
      auto v2 = v, ap2 = ap;
      ab2_from_force<double>(v.data(), f.data(), ap.data(), 10.0, dt, begin, end);
      ab2_from_force<B>(v2.data(), f.data(), ap2.data(), 10.0, dt, begin, end);
      EXPECT_TRUE(same(v, v2) && same(ap, ap2)) << arch << " ab2_from_force [" << begin << ", " << end << ")";
      auto z = random(1024, 7, 400.0), z2 = z;
      ab2_drift<double>(z.data(), -1.0, dt, begin, end);
      ab2_drift<B>(z2.data(), -1.0, dt, begin, end);
      EXPECT_TRUE(same(z, z2)) << arch << " ab2_drift [" << begin << ", " << end << ")";
    }
}

TEST(Ab2, DefaultBatchPathEqualsDoublePathBitwise) { check_paths<BatchD>("default"); }

TEST(Ab2, Avx2PathEqualsDoublePathBitwise) {
#if defined(__AVX2__)
  check_paths<xsimd::batch<double, xsimd::avx2>>("avx2");
#else
  GTEST_SKIP() << "this build has no AVX2";
#endif
}

TEST(Ab2, Avx512PathEqualsDoublePathBitwise) {
#if defined(__AVX512F__)
  check_paths<xsimd::batch<double, xsimd::avx512f>>("avx512f");
#else
  GTEST_SKIP() << "this build has no AVX-512";
#endif
}

// f(lane, name) for double and for every batch type this build has, lane a
// value of that type.
template <class F> void for_each_path(F&& f) {
  f(double{}, "double");
  f(BatchD{}, "default");
#if defined(__AVX2__)
  f(xsimd::batch<double, xsimd::avx2>{}, "avx2");
#endif
#if defined(__AVX512F__)
  f(xsimd::batch<double, xsimd::avx512f>{}, "avx512f");
#endif
}

bool same_fields(const std::vector<std::vector<double>>& a, const std::vector<std::vector<double>>& b) {
  bool all = a.size() == b.size();
  for (std::size_t k = 0; all && k < a.size(); ++k) all = same(a[k], b[k]);
  return all;
}

// The 24 fields of Ab2Slots, in its order, over 24 vectors.
Ab2Slots fields(std::vector<std::vector<double>>& a) {
  return Ab2Slots{a[0].data(),  a[1].data(),  a[2].data(),  a[3].data(),  a[4].data(),  a[5].data(),
                  a[6].data(),  a[7].data(),  a[8].data(),  a[9].data(),  a[10].data(), a[11].data(),
                  a[12].data(), a[13].data(), a[14].data(), a[15].data(), a[16].data(), a[17].data(),
                  a[18].data(), a[19].data(), a[20].data(), a[21].data(), a[22].data(), a[23].data()};
}

// The fused per-slot pass (ab2_slots) against the nine single-component
// passes on double: the same bits, with and without rotation.
template <class B>
void check_fused(const char* arch) {
  const double dt = 0.0019987, inv_m = 1.0, inv_i = 10.0;
  for (bool rotate : {false, true})
    for (std::size_t begin : {0u, 3u})
      for (std::size_t end : {begin, begin + 5, begin + 8, std::size_t(517)}) {
        std::vector<std::vector<double>> f(24);
        for (std::size_t k = 0; k < f.size(); ++k) f[k] = random(600, 100 + k, k < 3 ? 50.0 : 3.0);
        auto g = f;  // the reference copy
        ab2_slots<B>(fields(f), inv_m, inv_i, dt, rotate, begin, end);
        for (int c = 0; c < 3; ++c) ab2_component<double>(g[c].data(), g[3 + c].data(), g[6 + c].data(), dt, begin, end);
        for (int c = 0; c < 3; ++c)
          ab2_from_force<double>(g[3 + c].data(), g[9 + c].data(), g[12 + c].data(), inv_m, dt, begin, end);
        if (rotate)
          for (int c = 0; c < 3; ++c)
            ab2_from_force<double>(g[15 + c].data(), g[18 + c].data(), g[21 + c].data(), inv_i, dt, begin, end);
        EXPECT_TRUE(same_fields(f, g)) << arch << " ab2_slots rotate=" << rotate << " [" << begin << ", " << end << ")";
        if (!rotate) EXPECT_TRUE(same(f[15], random(600, 115, 3.0))) << "w untouched without rotation";
      }
}

TEST(Ab2, FusedSlotPassEqualsComponentPassesBitwise) {
  for_each_path([](auto lane, const char* name) { check_fused<decltype(lane)>(name); });
}

// The free-flight path (ab2_grain_slots) against the full update over steps
// where slots are forced now and then: the same bits in every field at every
// step. Group 0 is never forced and starts with -0 velocities and spins and
// random a_prev (the path may only start once two full steps have made them
// what free flight leaves); the others are forced at the first steps and then
// every third or fifth step, so that a slot is free one and two steps after
// a force, where a_prev or v_prev are not yet what free flight leaves.
template <class B>
void check_free_flight(const char* arch) {
  const double dt = 0.0019987, inv_m = 1.0, inv_i = 10.0;
  constexpr std::size_t n = 203;
  std::vector<std::vector<double>> f(24);
  for (std::size_t k = 0; k < f.size(); ++k) f[k] = random(n, 300 + k, k < 3 ? 50.0 : 3.0);
  for (std::size_t s = 0; s < n; s += 4) f[3][s] = -0.0, f[16][s] = -0.0, f[6][s] = -0.0, f[4][s + 1] = 0.0;
  auto g = f;
  std::vector<std::uint8_t> history(n, kForceUnknown);
  const std::size_t forces[] = {9, 10, 11, 18, 19, 20};
  std::size_t free_blocks = 0;
  for (int step = 0; step < 60; ++step) {
    // Slot s is forced at this step when its pattern says so; forces are +0
    // elsewhere, as the gather leaves them.
    for (std::size_t s = 0; s < n; ++s) {
      const std::size_t group = (s / 16) % 4;
      const bool forced = (group != 0 && step < 3) || (group == 1 && step % 3 == 0) ||
                          (group == 2 && step % 5 == 1) || (group == 3 && s % 7 == std::size_t(step) % 7);
      for (std::size_t c : forces) f[c][s] = g[c][s] = forced ? 40.0 * std::sin(double(s * 31 + c) + step) : 0.0;
      if (forced) history[s] |= 1u;
    }
    constexpr std::size_t W = LanesOf<B>::value;
    for (std::size_t s = 0; s + W <= n; s += W) {
      std::uint8_t any = 0;
      for (std::size_t l = 0; l < W; ++l) any |= history[s + l];
      free_blocks += any == 0;
    }
    ab2_grain_slots<B>(fields(f), history.data(), inv_m, inv_i, dt, 0, n);
    ab2_slots<double>(fields(g), inv_m, inv_i, dt, true, 0, n);
    ASSERT_TRUE(same_fields(f, g)) << arch << " differs from the full update after step " << step;
  }
  // The path was taken: group 0 is free from step 2 on, in whole blocks.
  EXPECT_GT(free_blocks, std::size_t(100)) << arch;
}

TEST(Ab2, FreeFlightPathEqualsTheFullUpdateBitwise) {
  for_each_path([](auto lane, const char* name) { check_free_flight<decltype(lane)>(name); });
}

// The deferred drifts' catch-up (Simulation::catch_up_deferred): n steps at
// once, in registers, equal n single free-flight steps and n rigid drifts
// bit for bit, on every path, at every alignment and remainder (the batch
// groups of eight and the single batches and lanes after them).
template <class B>
void check_n_steps(const char* arch) {
  const double dt = 0.0019987;
  for (std::size_t begin : {0u, 3u})
    for (std::size_t end : {begin, begin + 5, begin + 8 * 8 + 9, std::size_t(777)})
      for (std::int64_t n : {0, 1, 2, 37, 300}) {
        auto x = random(1024, 21, 30.0), y = random(1024, 22, 30.0), z = random(1024, 23, 60.0);
        auto vx = random(1024, 24, 1.2), vy = random(1024, 25, 1.2), vz = random(1024, 26, 1.2);
        vx[begin] = 0.0, vy[begin] = -1e-300;  // a zero rate and a subnormal increment
        auto x1 = x, y1 = y, z1 = z, zr = z, zr1 = z;
        Ab2Slots once{}, many{};
        once.x = x1.data(), once.y = y1.data(), once.z = z1.data();
        many.x = x.data(), many.y = y.data(), many.z = z.data();
        for (Ab2Slots* a : {&once, &many}) a->vx = vx.data(), a->vy = vy.data(), a->vz = vz.data();
        for (std::int64_t k = 0; k < n; ++k) {
          ab2_free_slots<double>(once, dt, begin, end);
          ab2_drift<double>(zr1.data(), -1.0, dt, begin, end);
        }
        ab2_free_slots_n<B>(many, dt, begin, end, n);
        ab2_drift_n<B>(zr.data(), nullptr, -1.0, dt, begin, end, n);
        EXPECT_TRUE(same(x, x1) && same(y, y1) && same(z, z1))
            << arch << " ab2_free_slots_n [" << begin << ", " << end << ") n = " << n;
        EXPECT_TRUE(same(zr, zr1)) << arch << " ab2_drift_n [" << begin << ", " << end << ") n = " << n;
        if (n > 0 && end > begin) EXPECT_FALSE(same(z, random(1024, 23, 60.0))) << "nothing moved";
      }
}

TEST(Ab2, NStepsAtOnceEqualNStepsBitwise) {
  for_each_path([](auto lane, const char* name) { check_n_steps<decltype(lane)>(name); });
}

// The SIMD shims the contact pass's touch test uses: packed positions
// written W slots at a time and read back as pair differences, each lane the
// scalar difference bit for bit (NaN, infinities and -0 included), comparison
// lanes as bits, byte flags as bits.
template <class B>
void check_shim(const char* arch) {
  constexpr std::size_t W = B::size;
  constexpr std::size_t n = 256;
  auto x = random(n, 11, 10.0), y = random(n, 12, 10.0), z = random(n, 13, 1e6);
  x[3] = std::numeric_limits<double>::quiet_NaN(), y[5] = -0.0, z[7] = std::numeric_limits<double>::infinity();
  x[W + 1] = -std::numeric_limits<double>::infinity(), y[W + 2] = 5e-324, z[W] = -0.0;
  AlignedVector<double> packed(4 * n, -1.0), scalar(4 * n, -1.0);
  for (std::size_t s = 0; s < n; s += W)
    store_xyz4<B>(packed.data() + 4 * s, B::load_unaligned(x.data() + s), B::load_unaligned(y.data() + s),
                  B::load_unaligned(z.data() + s));
  for (std::size_t s = 0; s < n; ++s) store_xyz4<double>(scalar.data() + 4 * s, x[s], y[s], z[s]);
  for (std::size_t k = 0; k < 4 * n; ++k) EXPECT_TRUE(same_bits(packed[k], scalar[k])) << arch << " entry " << k;
  std::vector<std::uint32_t> pi(W), pj(W);
  SplitMix64 g(12);
  for (int rep = 0; rep < 200; ++rep) {
    for (std::size_t l = 0; l < W; ++l) pi[l] = std::uint32_t(g.next() % n), pj[l] = std::uint32_t(g.next() % n);
    if (rep == 0) pi[0] = 3, pj[W - 1] = 7, pi[W - 1] = 5;  // the special values
    B dx, dy, dz;
    pair_deltas<B>(packed.data(), pi.data(), pj.data(), dx, dy, dz);
    alignas(64) double ox[W], oy[W], oz[W];
    dx.store_aligned(ox), dy.store_aligned(oy), dz.store_aligned(oz);
    unsigned want = 0;
    for (std::size_t l = 0; l < W; ++l) {
      double sx, sy, sz;
      pair_deltas<double>(scalar.data(), pi.data() + l, pj.data() + l, sx, sy, sz);
      EXPECT_TRUE(same_bits(ox[l], x[pi[l]] - x[pj[l]]) && same_bits(ox[l], sx)) << arch << " lane " << l;
      EXPECT_TRUE(same_bits(oy[l], y[pi[l]] - y[pj[l]]) && same_bits(oy[l], sy)) << arch << " lane " << l;
      EXPECT_TRUE(same_bits(oz[l], z[pi[l]] - z[pj[l]]) && same_bits(oz[l], sz)) << arch << " lane " << l;
      want |= unsigned(ox[l] < 0.0) << l;
    }
    EXPECT_EQ(lane_bits(dx < B(0.0)), want) << arch;
    std::uint8_t bytes[8];
    for (std::size_t l = 0; l < W; ++l) bytes[l] = std::uint8_t((want >> l) & 1u ? 1 + rep % 3 : 0);
    EXPECT_EQ(byte_bits<W>(bytes), want) << arch;
  }
  std::uint8_t ones[8] = {1, 1, 1, 1, 1, 1, 1, 1}, zeros[8] = {};
  EXPECT_EQ(byte_bits<W>(ones), (1u << W) - 1);
  EXPECT_EQ(byte_bits<W>(zeros), 0u);
}

TEST(SimdShim, PackedPositionsPairDeltasLaneBitsAndByteBits) {
  check_shim<BatchD>("default");
#if defined(__AVX2__)
  check_shim<xsimd::batch<double, xsimd::avx2>>("avx2");
#endif
#if defined(__AVX512F__)
  check_shim<xsimd::batch<double, xsimd::avx512f>>("avx512f");
#endif
  EXPECT_EQ(lane_bits(true), 1u);
}

TEST(Ab2, FirstStepWithEqualHistoryIsForwardEuler) {
  std::vector<double> q{1.0, -2.0}, r{0.5, 4.0}, rp = r;
  ab2_component<double>(q.data(), r.data(), rp.data(), 0.01, 0, 2);
  EXPECT_DOUBLE_EQ(q[0], 1.0 + 0.01 * 0.5);
  EXPECT_DOUBLE_EQ(q[1], -2.0 + 0.01 * 4.0);
}

TEST(Ab2, IsSecondOrderAdamsBashforth) {
  std::vector<double> q{0.0}, r{3.0}, rp{1.0};
  ab2_component<double>(q.data(), r.data(), rp.data(), 0.1, 0, 1);
  EXPECT_DOUBLE_EQ(q[0], 0.1 * (1.5 * 3.0 - 0.5 * 1.0));
  EXPECT_EQ(rp[0], 3.0) << "the history becomes the current rate";
}

TEST(Ab2, DriftEqualsFullUpdateOfAGrainInFreeFlight) {
  // Thousands of steps of z += dt (3/2 v - 1/2 v_prev) with v = v_prev = -1,
  // from heights across several binades: the drift gives the same bits.
  auto z = random(512, 9, 300.0), z2 = z;
  std::vector<double> v(512, -1.0), vp(512, -1.0);
  for (int k = 0; k < 5000; ++k) {
    ab2_component<BatchD>(z.data(), v.data(), vp.data(), 0.0019987, 0, 512);
    ab2_drift<BatchD>(z2.data(), -1.0, 0.0019987, 0, 512);
  }
  EXPECT_TRUE(same(z, z2));
}

}  // namespace
}  // namespace granjet::kernels
