// Tests of the target disk (SPEC §5): site count, order, symmetry, and the
// bond set against a brute-force search for pairs at distance d.
#include "engine/target.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <stdexcept>
#include <tuple>
#include <utility>

namespace granjet {
namespace {

double dist(const std::array<double, 3>& a, const std::array<double, 3>& b) {
  return std::hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);
}

TEST(Target, Diameter22Has439Sites) {
  const TargetLayout t = build_target(22);
  EXPECT_EQ(t.sites.size(), 439u);
  EXPECT_EQ(t.r0.size(), 439u);
}

TEST(Target, OriginIsASite) {
  const TargetLayout t = build_target(22);
  std::size_t n = 0;
  for (std::size_t a = 0; a < t.sites.size(); ++a)
    if (t.sites[a][0] == 0 && t.sites[a][1] == 0) {
      ++n;
      EXPECT_EQ(t.r0[a][0], 0.0);
      EXPECT_EQ(t.r0[a][1], 0.0);
    }
  EXPECT_EQ(n, 1u);
}

TEST(Target, SitesOrderedByQThenPWithLatticePositions) {
  const TargetLayout t = build_target(22);
  for (std::size_t a = 0; a < t.sites.size(); ++a) {
    const auto [p, q] = t.sites[a];
    EXPECT_LE(p * p + p * q + q * q, 121);
    EXPECT_EQ(t.r0[a][0], static_cast<double>(p) + static_cast<double>(q) / 2);
    EXPECT_DOUBLE_EQ(t.r0[a][1], static_cast<double>(q) * std::sqrt(3.0) / 2);
    EXPECT_EQ(t.r0[a][2], 0.0);
    if (a > 0) {
      EXPECT_LT(std::tie(t.sites[a - 1][1], t.sites[a - 1][0]), std::tie(q, p));
    }
  }
}

TEST(Target, BondCountMatchesIndependentCount) {
  // 1242 from an independent Python enumeration of the three offsets.
  EXPECT_EQ(build_target(22).bonds.size(), 1242u);
}

TEST(Target, BondsAreUniqueOrderedAndOfLengthD) {
  const TargetLayout t = build_target(22);
  for (std::size_t b = 0; b < t.bonds.size(); ++b) {
    const auto [i, j] = t.bonds[b];
    ASSERT_LT(i, j);
    ASSERT_LT(j, t.sites.size());
    EXPECT_NEAR(dist(t.r0[i], t.r0[j]), 1.0, 1e-12);
    if (b > 0) {
      EXPECT_LT(t.bonds[b - 1], t.bonds[b]);
    }
  }
}

TEST(Target, EveryPairAtDistanceDIsBonded) {
  const TargetLayout t = build_target(22);
  std::set<std::pair<std::uint32_t, std::uint32_t>> bonded;
  for (const auto& b : t.bonds) bonded.emplace(b[0], b[1]);
  std::size_t pairs = 0;
  for (std::uint32_t i = 0; i < t.r0.size(); ++i)
    for (std::uint32_t j = i + 1; j < t.r0.size(); ++j)
      if (std::abs(dist(t.r0[i], t.r0[j]) - 1.0) < 1e-9) {
        ++pairs;
        EXPECT_TRUE(bonded.count({i, j})) << i << " " << j;
      }
  EXPECT_EQ(pairs, t.bonds.size());
}

TEST(Target, DiskIsSymmetricUnderSixtyDegreeRotation) {
  const TargetLayout t = build_target(22);
  const double c = 0.5, s = std::sqrt(3.0) / 2;
  for (const auto& r : t.r0) {
    const std::array<double, 3> rot = {c * r[0] - s * r[1], s * r[0] + c * r[1], 0.0};
    bool found = false;
    for (const auto& o : t.r0) found = found || dist(rot, o) < 1e-9;
    EXPECT_TRUE(found) << r[0] << " " << r[1];
  }
}

TEST(Target, PresetDiametersGiveIndependentCounts) {
  // (D_tar, sites, bonds) from the same independent Python enumeration.
  for (const auto& [d, sites, bonds] :
       {std::tuple{3.6, 13u, 24u}, std::tuple{11.25, 121u, 324u}, std::tuple{1.0, 1u, 0u}}) {
    const TargetLayout t = build_target(d);
    EXPECT_EQ(t.sites.size(), sites) << "D_tar = " << d;
    EXPECT_EQ(t.bonds.size(), bonds) << "D_tar = " << d;
  }
}

TEST(Target, DiameterZeroIsEmpty) {
  const TargetLayout t = build_target(0);
  EXPECT_TRUE(t.sites.empty());
  EXPECT_TRUE(t.r0.empty());
  EXPECT_TRUE(t.bonds.empty());
}

TEST(Target, NegativeDiameterThrows) {
  EXPECT_THROW(build_target(-1), std::invalid_argument);
  EXPECT_THROW(build_target(NAN), std::invalid_argument);
}

}  // namespace
}  // namespace granjet
