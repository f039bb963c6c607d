// The pair search's inner test (kernels/pair_search.hpp): the SIMD form
// appends exactly the scalar reference's pairs, in its order, and the
// reference itself keeps what the cutoff and the wall rule say.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "kernels/pair_search.hpp"

namespace {

using granjet::kernels::SearchItems;
using granjet::kernels::SearchProbe;

struct Candidates {
  std::vector<double> x, y, z;
  std::vector<std::uint32_t> slot, id;
  SearchItems items() const { return {x.data(), y.data(), z.data(), slot.data(), id.data()}; }
};

// n candidates around the origin within ~1.6 d, some exactly on the cutoff,
// every third a wall (slot < n_wall).
Candidates random_run(std::size_t n, std::uint32_t n_wall, double rc, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Candidates r;
  for (std::size_t k = 0; k < n; ++k) {
    double dx = 1.6 * u(rng), dy = 1.6 * u(rng), dz = 1.6 * u(rng);
    if (k % 7 == 3) dx = rc, dy = 0, dz = 0;  // d2 == rc2: not a pair (the test is d2 < rc2)
    r.x.push_back(dx), r.y.push_back(dy), r.z.push_back(dz);
    r.slot.push_back(k % 3 == 0 ? std::uint32_t(k % n_wall) : n_wall + std::uint32_t(k));
    r.id.push_back(std::uint32_t(rng() % 1000));
  }
  return r;
}

TEST(PairSearch, ScalarKeepsThePairsWithinTheCutoffAndNoWallWallPair) {
  const double rc = 1.3, rc2 = rc * rc;
  const std::uint32_t n_wall = 40;
  std::mt19937_64 rng(7);
  const Candidates r = random_run(200, n_wall, rc, rng);
  for (const bool wall : {false, true}) {
    const SearchProbe a{0.0, 0.0, 0.0, wall ? 5u : 500u, 501u, wall};
    std::vector<std::uint32_t> oi(r.x.size()), oj(r.x.size());
    const std::size_t n = granjet::kernels::append_pairs_scalar(a, r.items(), 0, r.x.size(), rc2, n_wall, oi.data(),
                                                                oj.data(), 0);
    std::size_t expected = 0, k = 0;
    for (std::size_t v = 0; v < r.x.size(); ++v) {
      const double d2 = r.x[v] * r.x[v] + r.y[v] * r.y[v] + r.z[v] * r.z[v];
      if (d2 >= rc2 || (wall && r.slot[v] < n_wall)) continue;
      ++expected;
      ASSERT_LT(k, n);
      const bool a_first = a.id < r.id[v];
      EXPECT_EQ(oi[k], a_first ? a.slot : r.slot[v]);
      EXPECT_EQ(oj[k], a_first ? r.slot[v] : a.slot);
      ++k;
    }
    EXPECT_EQ(n, expected);
    EXPECT_GT(n, 10u) << "the run should hold pairs";
  }
}

TEST(PairSearch, FastestFormAppendsTheScalarPairsInTheScalarOrder) {
  const double rc = 1.3, rc2 = rc * rc;
  const std::uint32_t n_wall = 40;
  std::mt19937_64 rng(11);
  // Runs of every length from 0 to 27 (the SIMD form's masks and its
  // iterations past 8), starting anywhere, appended after earlier pairs.
  for (int trial = 0; trial < 400; ++trial) {
    const Candidates r = random_run(40, n_wall, rc, rng);
    const std::size_t e0 = rng() % 12, len = std::size_t(trial) % 28, e1 = e0 + len;
    const bool wall = trial % 2 == 1;
    const SearchProbe a{0.05 * double(trial % 5), -0.1, 0.2, wall ? 3u : 900u, std::uint32_t(rng() % 1000), wall};
    std::vector<std::uint32_t> si(64, 7u), sj(64, 7u), fi(64, 7u), fj(64, 7u);
    const std::size_t before = std::size_t(trial) % 5;
    const std::size_t ns = granjet::kernels::append_pairs_scalar(a, r.items(), e0, e1, rc2, n_wall, si.data(), sj.data(), before);
    const std::size_t nf = granjet::kernels::append_pairs(a, r.items(), e0, e1, rc2, n_wall, fi.data(), fj.data(), before);
    ASSERT_EQ(nf, ns) << "trial " << trial;
    // Entries past the count are scratch (the SIMD form stores whole vectors).
    for (std::size_t k = 0; k < ns; ++k) {
      EXPECT_EQ(fi[k], si[k]) << "trial " << trial << ", entry " << k;
      EXPECT_EQ(fj[k], sj[k]) << "trial " << trial << ", entry " << k;
    }
  }
}

}  // namespace
