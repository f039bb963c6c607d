// Tests of the seeded fcc jet (SPEC §6): counts, packing fraction, layer
// minimality, spacing, determinism, order, and a fixed reference selection.
#include "engine/jet.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <set>
#include <stdexcept>
#include <tuple>
#include <vector>

namespace granjet {
namespace {

using Site = std::tuple<std::int64_t, std::int64_t, std::int64_t>;

std::vector<Site> as_tuples(const std::vector<JetSite>& v) {
  std::vector<Site> out;
  for (const auto& s : v) out.emplace_back(s.i, s.j, s.k);
  return out;
}

std::int64_t sites_below(double diameter, std::int64_t layers) {
  std::int64_t n = 0;
  for (std::int64_t k = 0; k < layers; ++k) n += static_cast<std::int64_t>(jet_layer_sites(diameter, k).size());
  return n;
}

double min_distance_sorted(std::vector<std::array<double, 3>> x) {
  // Sweep in z: only pairs with dz < 1 can be closer than d.
  std::sort(x.begin(), x.end(), [](const auto& a, const auto& b) { return a[2] < b[2]; });
  double best = INFINITY;
  for (std::size_t a = 0; a < x.size(); ++a)
    for (std::size_t b = a + 1; b < x.size() && x[b][2] - x[a][2] < 1.0; ++b) {
      const double dx = x[a][0] - x[b][0], dy = x[a][1] - x[b][1], dz = x[a][2] - x[b][2];
      best = std::min(best, std::sqrt(dx * dx + dy * dy + dz * dz));
    }
  return best;
}

TEST(SplitMix64, MatchesPublishedOutputsForSeedZero) {
  SplitMix64 rng(0);
  EXPECT_EQ(rng.next(), 0xe220a8397b1dcdafULL);
  EXPECT_EQ(rng.next(), 0x6e789e6aa1b965f4ULL);
  EXPECT_EQ(rng.next(), 0x06c45d188009454fULL);
  EXPECT_EQ(rng.next(), 0xf88bb8a8724c81ecULL);
}

TEST(SplitMix64, BoundedStaysInRangeAndHitsEveryValue) {
  SplitMix64 rng(42);
  constexpr std::uint64_t n = 7;
  std::vector<int> hits(n, 0);
  for (int t = 0; t < 7000; ++t) {
    const std::uint64_t v = rng.bounded(n);
    ASSERT_LT(v, n);
    ++hits[v];
  }
  for (std::uint64_t v = 0; v < n; ++v) {
    EXPECT_GT(hits[v], 800) << "value " << v;
    EXPECT_LT(hits[v], 1200) << "value " << v;
  }
  for (int t = 0; t < 100; ++t) EXPECT_EQ(rng.bounded(1), 0u);
}

TEST(SplitMix64, BoundedStaysInRangeForHugeN) {
  // n near 2^64 makes the rejection branch likely.
  SplitMix64 rng(3);
  for (std::uint64_t n : {0xFFFFFFFFFFFFFFFFULL, 0x8000000000000001ULL, 0xC000000000000000ULL})
    for (int t = 0; t < 1000; ++t) ASSERT_LT(rng.bounded(n), n);
}

TEST(Jet, TwoLayersHold161SitesForDiameter10) {
  EXPECT_EQ(jet_layer_sites(10, 0).size() + jet_layer_sites(10, 1).size(), 161u);
  EXPECT_EQ(jet_layer_sites(10, 2).size(), jet_layer_sites(10, 0).size());
}

TEST(Jet, LayerSitesAreInCylinderWithEvenParityOrderedByJThenI) {
  for (std::int64_t k : {0, 1, 2, 7}) {
    const auto layer = jet_layer_sites(10, k);
    ASSERT_FALSE(layer.empty());
    for (std::size_t n = 0; n < layer.size(); ++n) {
      const auto& s = layer[n];
      EXPECT_EQ(s.k, k);
      EXPECT_EQ((s.i + s.j + s.k) % 2, 0);
      EXPECT_LE(s.i * s.i + s.j * s.j, 50);
      if (n > 0) {
        EXPECT_LT(std::tie(layer[n - 1].j, layer[n - 1].i), std::tie(s.j, s.i));
      }
    }
  }
  // Inclusive boundary: i^2 + j^2 = 50 (7^2 + 1^2) is kept.
  const auto layer = jet_layer_sites(10, 0);
  EXPECT_TRUE(std::any_of(layer.begin(), layer.end(), [](const JetSite& s) { return s.i == 7 && s.j == 1; }));
}

TEST(Jet, KeepsExactlyNGrains) {
  for (std::int64_t n : {1, 2, 10, 161, 2000, 20000}) {
    EXPECT_EQ(static_cast<std::int64_t>(jet_choose_sites(10, 0.5, n, 1).size()), n) << "N = " << n;
    EXPECT_EQ(static_cast<std::int64_t>(jet_positions(4.5, 0.7, n, 2, 1.5).size()), n) << "N = " << n;
  }
}

TEST(Jet, KeptFractionMatchesPhiTildeWithinOnePercent) {
  for (double phi : {0.5, 0.3, 0.9}) {
    const JetLayout l = jet_layout(10, phi, 20000, 1.5);
    const double kept = 20000.0 / static_cast<double>(l.sites);
    EXPECT_NEAR(kept, phi, 0.01 * phi) << "phi_tilde = " << phi;
  }
}

TEST(Jet, LayerCountIsMinimal) {
  for (double phi : {0.3, 0.5, 0.9, 1.0})
    for (std::int64_t n : {1, 10, 161, 20000}) {
      const JetLayout l = jet_layout(10, phi, n, 1.5);
      ASSERT_GE(l.layers, 1);
      EXPECT_EQ(l.sites, sites_below(10, l.layers));
      EXPECT_GE(phi * static_cast<double>(l.sites), static_cast<double>(n));
      EXPECT_LT(phi * static_cast<double>(sites_below(10, l.layers - 1)), static_cast<double>(n))
          << "phi = " << phi << ", N = " << n;
    }
}

TEST(Jet, LayoutGeometryFollowsSpacing) {
  const JetLayout l = jet_layout(10, 0.5, 20000, 1.5);
  EXPECT_DOUBLE_EQ(l.spacing * std::sqrt(2.0), 1.0 + 1e-9);
  EXPECT_EQ(l.z_start, 1.5);
  EXPECT_DOUBLE_EQ(l.z_top, 1.5 + static_cast<double>(l.layers - 1) * l.spacing);
}

TEST(Jet, NoTwoGrainsCloserThanDRheologyCase) {
  const auto x = jet_positions(10, 0.5, 20000, 1, 1.5);
  const double dmin = min_distance_sorted(x);
  EXPECT_GE(dmin, 1.0);
  EXPECT_LT(dmin, 1.0 + 1e-6);  // neighbours do exist at l
}

TEST(Jet, NoTwoGrainsCloserThanDBruteForce) {
  const auto x = jet_positions(4.5, 0.9, 2000, 5, 1.5);
  double dmin = INFINITY;
  for (std::size_t a = 0; a < x.size(); ++a)
    for (std::size_t b = a + 1; b < x.size(); ++b) {
      const double dx = x[a][0] - x[b][0], dy = x[a][1] - x[b][1], dz = x[a][2] - x[b][2];
      dmin = std::min(dmin, std::sqrt(dx * dx + dy * dy + dz * dz));
    }
  EXPECT_GE(dmin, 1.0);
  EXPECT_EQ(dmin, min_distance_sorted(x));
}

TEST(Jet, KeptSitesAreDistinct) {
  const auto t = as_tuples(jet_choose_sites(10, 0.5, 20000, 1));
  EXPECT_EQ(std::set<Site>(t.begin(), t.end()).size(), t.size());
}

TEST(Jet, SameSeedSameJetOtherSeedOtherJet) {
  const auto a = jet_positions(10, 0.5, 2000, 1, 1.5);
  EXPECT_EQ(a, jet_positions(10, 0.5, 2000, 1, 1.5));
  EXPECT_NE(a, jet_positions(10, 0.5, 2000, 2, 1.5));
}

TEST(Jet, IdsFollowFisherYatesOverOrderedSites) {
  // Restate SPEC §6 directly on the enumerated list, then compare id by id.
  const double d_jet = 10, phi = 0.5;
  const std::int64_t n = 3000;
  const JetLayout l = jet_layout(d_jet, phi, n, 1.5);
  std::vector<JetSite> all;
  for (std::int64_t k = 0; k < l.layers; ++k) {
    const auto layer = jet_layer_sites(d_jet, k);
    all.insert(all.end(), layer.begin(), layer.end());
  }
  for (std::size_t a = 1; a < all.size(); ++a)
    ASSERT_LT(std::tie(all[a - 1].k, all[a - 1].j, all[a - 1].i), std::tie(all[a].k, all[a].j, all[a].i));
  SplitMix64 rng(9);
  const auto s = static_cast<std::uint64_t>(all.size());
  for (std::uint64_t i = 0; i < static_cast<std::uint64_t>(n); ++i) std::swap(all[i], all[i + rng.bounded(s - i)]);
  all.resize(static_cast<std::size_t>(n));
  EXPECT_EQ(as_tuples(jet_choose_sites(d_jet, phi, n, 9)), as_tuples(all));

  const auto x = jet_positions(d_jet, phi, n, 9, 1.5);
  for (std::size_t id = 0; id < all.size(); ++id) {
    EXPECT_EQ(x[id][0], static_cast<double>(all[id].i) * l.spacing);
    EXPECT_EQ(x[id][1], static_cast<double>(all[id].j) * l.spacing);
    EXPECT_EQ(x[id][2], 1.5 + static_cast<double>(all[id].k) * l.spacing);
  }
}

TEST(Jet, MatchesIndependentReferenceForSmallCase) {
  // From an independent Python 3 implementation of SPEC §6 (arbitrary-precision
  // ints masked to 64 bits): D_jet = 2, phi~ = 0.5, N = 10, seed = 7.
  const std::vector<Site> expected = {{0, 1, 1},  {1, -1, 0}, {0, 0, 4},  {0, -1, 3}, {-1, 1, 2},
                                      {-1, -1, 2}, {1, 1, 2},  {1, 1, 0},  {1, -1, 2}, {-1, 1, 0}};
  const JetLayout l = jet_layout(2, 0.5, 10, 1.5);
  EXPECT_EQ(l.layers, 5);
  EXPECT_EQ(l.sites, 23);
  EXPECT_EQ(as_tuples(jet_choose_sites(2, 0.5, 10, 7)), expected);
  const auto x = jet_positions(2, 0.5, 10, 7, 1.5);
  ASSERT_EQ(x.size(), expected.size());
  EXPECT_EQ(x[2][2], 1.5 + 4 * l.spacing);
}

TEST(Jet, RejectsZeroSiteCylinderAndBadParameters) {
  EXPECT_THROW(jet_layout(0, 0.5, 10, 1.5), std::invalid_argument);
  EXPECT_THROW(jet_layout(-1, 0.5, 10, 1.5), std::invalid_argument);
  EXPECT_THROW(jet_layout(NAN, 0.5, 10, 1.5), std::invalid_argument);
  EXPECT_THROW(jet_layout(10, 0.0, 10, 1.5), std::invalid_argument);
  EXPECT_THROW(jet_layout(10, 1.5, 10, 1.5), std::invalid_argument);
  EXPECT_THROW(jet_layout(10, 0.5, 0, 1.5), std::invalid_argument);
  EXPECT_THROW(jet_choose_sites(0, 0.5, 10, 1), std::invalid_argument);
  EXPECT_TRUE(jet_layer_sites(0, 0).empty());
}

TEST(Jet, ThinJetIsASingleFileColumn) {
  // 0 < D < sqrt(2): bound 0, only the axis site of each even layer.
  const JetLayout l = jet_layout(1, 1.0, 3, 1.5);
  EXPECT_EQ(l.layers, 5);
  EXPECT_EQ(l.sites, 3);
}

}  // namespace
}  // namespace granjet
