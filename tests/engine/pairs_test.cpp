// The pair list of DESIGN.md step 1 (Neighbours::rebuild): equal to a brute
// force search, canonical, with ordered incidences; contact history carried
// by ids; forces independent of the skin; bitwise determinism across thread
// counts and kernel paths.
#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <map>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "engine/jet.hpp"
#include "engine/neighbours.hpp"
#include "engine/simulation.hpp"
#include "engine/target.hpp"
#include "kernels/morton.hpp"
#include "tests/scenes/scenes.hpp"

namespace granjet {
namespace {

using scenes::V3;
using IdPair = std::pair<std::uint32_t, std::uint32_t>;

/// A store with the walls in slots [0, n_wall) (ids after the grains', as in
/// SPEC §6) and the grains after them, grain ids a permutation of 0..n-1 so
/// that the input order is not the id order.
ParticleStore make_store(const std::vector<V3>& walls, const std::vector<V3>& grains, std::uint64_t seed) {
  ParticleStore ps;
  ps.n_wall = walls.size();
  ps.resize(walls.size() + grains.size());
  std::vector<std::uint32_t> ids(grains.size());
  for (std::size_t k = 0; k < ids.size(); ++k) ids[k] = std::uint32_t(k);
  SplitMix64 rng(seed);
  for (std::size_t k = ids.size(); k > 1; --k) std::swap(ids[k - 1], ids[rng.bounded(k)]);
  for (std::size_t w = 0; w < walls.size(); ++w) {
    ps.id[w] = std::uint32_t(grains.size() + w);
    ps.x[w] = walls[w][0], ps.y[w] = walls[w][1], ps.z[w] = walls[w][2];
  }
  for (std::size_t g = 0; g < grains.size(); ++g) {
    const std::size_t s = walls.size() + g;
    ps.id[s] = ids[g];
    ps.x[s] = grains[g][0], ps.y[s] = grains[g][1], ps.z[s] = grains[g][2];
  }
  return ps;
}

std::vector<V3> random_grains(std::size_t n, double box, std::uint64_t seed) {
  scenes::Uniform u(seed);
  std::vector<V3> out(n);
  for (auto& p : out) p = {u.in(0, box), u.in(0, box), u.in(0, box)};
  return out;
}

/// Every pair of live particles closer than d + skin, except wall-wall, as
/// (smaller id, larger id), by an O(N^2) search with the same arithmetic.
std::set<IdPair> brute_force(const ParticleStore& ps, double skin) {
  const double rc = 1.0 + skin, rc2 = rc * rc;
  std::set<IdPair> out;
  for (std::size_t a = 0; a < ps.size(); ++a)
    for (std::size_t b = a + 1; b < ps.size(); ++b) {
      if (!ps.alive[a] || !ps.alive[b]) continue;
      if (a < ps.n_wall && b < ps.n_wall) continue;
      const double dx = ps.x[a] - ps.x[b], dy = ps.y[a] - ps.y[b], dz = ps.z[a] - ps.z[b];
      if (dx * dx + dy * dy + dz * dz < rc2) out.insert({std::min(ps.id[a], ps.id[b]), std::max(ps.id[a], ps.id[b])});
    }
  return out;
}

/// The pair list equals the brute-force set, each pair canonical and listed
/// once, and each slot's incidences list its pairs, ordered by partner id.
void expect_valid_pair_list(const ParticleStore& ps, const PairList& pl, double skin, const char* what) {
  SCOPED_TRACE(what);
  std::set<IdPair> listed;
  for (std::size_t p = 0; p < pl.size(); ++p) {
    const std::uint32_t a = ps.id[pl.i[p]], b = ps.id[pl.j[p]];
    ASSERT_LT(a, b) << "pair " << p << " is not canonical (id of i < id of j)";
    ASSERT_TRUE(listed.insert({a, b}).second) << "pair (" << a << ", " << b << ") listed twice";
  }
  const std::set<IdPair> expect = brute_force(ps, skin);
  EXPECT_EQ(listed.size(), expect.size());
  std::vector<IdPair> missing, extra;
  std::set_difference(expect.begin(), expect.end(), listed.begin(), listed.end(), std::back_inserter(missing));
  std::set_difference(listed.begin(), listed.end(), expect.begin(), expect.end(), std::back_inserter(extra));
  EXPECT_TRUE(missing.empty()) << missing.size() << " pairs missing, e.g. (" << (missing.empty() ? 0 : missing[0].first)
                               << ", " << (missing.empty() ? 0 : missing[0].second) << ")";
  EXPECT_TRUE(extra.empty()) << extra.size() << " pairs beyond d + skin or wall-wall";

  ASSERT_EQ(pl.inc_start.size(), ps.size() + 1);
  ASSERT_EQ(pl.inc.size(), 2 * pl.size());
  std::vector<int> seen(pl.size(), 0);
  for (std::size_t s = 0; s < ps.size(); ++s) {
    std::int64_t last = -1;
    for (std::uint32_t e = pl.inc_start[s]; e < pl.inc_start[s + 1]; ++e) {
      const std::uint32_t p = pl.inc[e] >> 1;
      const bool as_j = pl.inc[e] & 1u;
      ASSERT_LT(p, pl.size());
      ASSERT_EQ(as_j ? pl.j[p] : pl.i[p], s) << "incidence of slot " << s << " names another slot";
      const std::uint32_t partner = ps.id[as_j ? pl.i[p] : pl.j[p]];
      ASSERT_GT(std::int64_t(partner), last) << "incidences of slot " << s << " not ordered by partner id";
      last = partner;
      seen[p] += as_j ? 2 : 1;
    }
  }
  for (std::size_t p = 0; p < pl.size(); ++p) ASSERT_EQ(seen[p], 3) << "pair " << p << " not listed once as i and once as j";
}

std::size_t slot_of_id(const ParticleStore& ps, std::uint32_t id) {
  return std::size_t(std::find(ps.id.begin(), ps.id.end(), id) - ps.id.begin());
}

/// The grains' ids in slot order.
std::vector<std::uint32_t> slot_ids(const ParticleStore& ps) { return {ps.id.begin() + long(ps.n_wall), ps.id.end()}; }

TEST(PairList, EqualsBruteForceOnRandomGrainsForEverySkin) {
  for (double skin : {0.05, 0.3, 1.0}) {
    ParticleStore ps = make_store({}, random_grains(1500, 14.0, 1), 2);
    const auto ids_before = slot_ids(ps);
    PairList pl;
    Neighbours nb(1.0, skin);
    nb.rebuild(ps, pl);
    EXPECT_NE(slot_ids(ps), ids_before) << "the Morton sort did not reorder anything";
    expect_valid_pair_list(ps, pl, skin, ("random, skin " + std::to_string(skin)).c_str());
    EXPECT_GT(pl.size(), 1000u);
  }
}

TEST(PairList, EqualsBruteForceOnJetOverTarget) {
  // The cone geometry with its bottom layer 1.05 d above the wall plane, so
  // that grain-wall candidates exist; wall-wall pairs must not be listed.
  const auto grains = jet_positions(4.5, 0.5, 1200, 3, 1.05);
  const TargetLayout t = build_target(3.6);
  ParticleStore ps = make_store(t.r0, grains, 4);
  PairList pl;
  Neighbours nb(1.0, 0.3);
  nb.rebuild(ps, pl);
  expect_valid_pair_list(ps, pl, 0.3, "jet over target");
  std::size_t grain_wall = 0;
  for (std::size_t p = 0; p < pl.size(); ++p) grain_wall += pl.j[p] < ps.n_wall;
  EXPECT_GT(grain_wall, 10u) << "no grain-wall candidates exercised";
  for (std::size_t w = 0; w < ps.n_wall; ++w) EXPECT_EQ(ps.id[w], grains.size() + w) << "walls never move in memory";
}

TEST(PairList, SortIsIndependentOfThePreviousSlotOrder) {
  // The same particles in two different slot orders give the same slots and
  // the same pair list: ties in the Morton key are broken by id.
  const auto pts = random_grains(800, 10.0, 5);
  ParticleStore a = make_store({}, pts, 6), b = make_store({}, pts, 6);
  // Reverse b's slots (same id -> position map).
  std::vector<std::uint32_t> rev(b.n_grain_slots());
  for (std::size_t k = 0; k < rev.size(); ++k) rev[k] = std::uint32_t(rev.size() - 1 - k);
  b.permute_grains(rev);
  ASSERT_NE(slot_ids(a), slot_ids(b));
  PairList pa, pb;
  Neighbours na(1.0, 0.3), nb(1.0, 0.3);
  na.rebuild(a, pa);
  nb.rebuild(b, pb);
  EXPECT_EQ(slot_ids(a), slot_ids(b));
  EXPECT_EQ(pa.i, pb.i);
  EXPECT_EQ(pa.j, pb.j);
  // A second rebuild of the sorted store changes nothing.
  const auto ids = slot_ids(a);
  const auto pi = pa.i, pj = pa.j;
  na.rebuild(a, pa);
  EXPECT_EQ(slot_ids(a), ids);
  EXPECT_EQ(pa.i, pi);
  EXPECT_EQ(pa.j, pj);
  expect_valid_pair_list(a, pa, 0.3, "rebuilt after sorting");
}

// The grain slots after a rebuild, in the order the test derives from the
// positions: ascending (Morton code of the cell, id), the grid's origin one
// cell below the lowest live particle (Neighbours::sort_and_bin).
void expect_morton_then_id_order(const ParticleStore& ps, double cell, const char* what) {
  double lo[3] = {1e300, 1e300, 1e300};
  const StaggeredArray* xyz[3] = {&ps.x, &ps.y, &ps.z};
  for (std::size_t s = 0; s < ps.size(); ++s)
    for (int a = 0; a < 3; ++a)
      if (ps.alive[s]) lo[a] = std::min(lo[a], (*xyz[a])[s]);
  auto key = [&](std::size_t s) {
    std::uint32_t c[3];
    for (int a = 0; a < 3; ++a) c[a] = std::uint32_t(((*xyz[a])[s] - (lo[a] - cell)) / cell);
    return std::pair{kernels::morton3(c[0], c[1], c[2]), ps.id[s]};
  };
  std::size_t shared_cells = 0;
  for (std::size_t s = ps.n_wall + 1; s < ps.size(); ++s) {
    ASSERT_LT(key(s - 1), key(s)) << what << ": slots " << s - 1 << " and " << s;
    shared_cells += key(s - 1).first == key(s).first;
  }
  EXPECT_GT(shared_cells, 10u) << what << ": too few cells with two grains to test the ties";
}

TEST(PairList, SlotsFollowTheMortonCodeThenTheId) {
  // A dense cluster (many cells hold several grains, so the ids decide), and
  // the same with four grains far out on each axis: a code of ~60 bits,
  // which with the ids' bits takes the comparison sort instead of the radix
  // sort.
  auto pts = random_grains(3000, 9.0, 11);
  for (int pass = 0; pass < 2; ++pass) {
    ParticleStore ps = make_store(build_target(3.0).r0, pts, 12);
    PairList pl;
    Neighbours nb(1.0, 0.3);
    nb.rebuild(ps, pl);
    expect_morton_then_id_order(ps, 1.3, pass == 0 ? "cluster" : "cluster and far grains");
    expect_valid_pair_list(ps, pl, 0.3, pass == 0 ? "cluster" : "cluster and far grains");
    // Nudged by less than a cell: the next rebuild starts from a nearly sorted order.
    for (std::size_t s = ps.n_wall; s < ps.size(); ++s) ps.x[s] += 0.4 * std::sin(double(s)), ps.z[s] -= 0.3;
    nb.rebuild(ps, pl);
    expect_morton_then_id_order(ps, 1.3, "nudged");
    pts.push_back({1.2e6, 0.0, 0.0}), pts.push_back({0.0, 1.2e6, 0.0}), pts.push_back({0.0, 0.0, 1.2e6});
    pts.push_back({-1.0e6, -1.0e6, -1.0e6});
  }
}

TEST(ParticleStore, CompactionMovesTheRigidTailWithItsLatticeState) {
  // permute_grains with a tail (the rigid jet): grains dropped in front of
  // it, the tail's positions and references move, its lattice state (the
  // same in every tail slot) is there in every tail slot after the move.
  ParticleStore ps;
  ps.n_wall = 2;
  const std::size_t grains = 40, tail = 25;
  ps.resize(ps.n_wall + grains + tail);
  ps.n_rigid = tail;
  for (std::size_t s = 0; s < ps.size(); ++s) {
    ps.id[s] = std::uint32_t(1000 - s);
    std::size_t k = 0;
    ps.for_each_double_field([&](StaggeredArray& a) { a[s] = double(s) + 0.01 * double(k++); });
  }
  const std::size_t tail_from = ps.size() - tail;
  for (std::size_t s = tail_from; s < ps.size(); ++s) {  // the lattice state
    ps.vx[s] = ps.vy[s] = 0.0, ps.vz[s] = -1.0, ps.wx[s] = ps.wy[s] = ps.wz[s] = 0.0;
    ps.fx[s] = ps.fy[s] = ps.fz[s] = ps.tx[s] = ps.ty[s] = ps.tz[s] = 0.0;
    ps.vx_prev[s] = ps.vy_prev[s] = 0.0, ps.vz_prev[s] = -1.0;
    ps.ax_prev[s] = ps.ay_prev[s] = ps.az_prev[s] = ps.alx_prev[s] = ps.aly_prev[s] = ps.alz_prev[s] = 0.0;
  }
  ParticleStore before = ps;
  for (std::size_t kept : {grains, grains - 7, std::size_t(3)}) {  // no move, a short move, a move past the tail's length
    ParticleStore p = before;
    std::vector<std::uint32_t> order;
    for (std::size_t k = 0; k < kept; ++k) order.push_back(std::uint32_t((7 * k + 3) % grains));  // distinct
    p.permute_grains(order, tail, 2);
    ASSERT_EQ(p.size(), p.n_wall + kept + tail);
    for (std::size_t k = 0; k < kept; ++k) EXPECT_EQ(p.id[p.n_wall + k], before.id[p.n_wall + order[k]]);
    for (std::size_t t = 0; t < tail; ++t) {
      const std::size_t s = p.n_wall + kept + t, o = tail_from + t;
      EXPECT_EQ(p.id[s], before.id[o]);
      EXPECT_EQ(p.alive[s], before.alive[o]);
      std::vector<double> got, want;
      p.for_each_double_field([&](StaggeredArray& a) { got.push_back(a[s]); });
      before.for_each_double_field([&](StaggeredArray& a) { want.push_back(a[o]); });
      EXPECT_EQ(got, want) << "kept " << kept << ", tail slot " << t;
    }
  }
}

TEST(PairList, EqualsBruteForceAfterGridGrowth) {
  ParticleStore ps = make_store({}, random_grains(1000, 10.0, 7), 8);
  PairList pl;
  Neighbours nb(1.0, 0.3);
  nb.rebuild(ps, pl);
  expect_valid_pair_list(ps, pl, 0.3, "before growth");
  const auto cells_before = nb.cells();
  // Send every tenth grain far away (some in small groups that still touch),
  // and spread the rest 3-fold.
  scenes::Uniform u(9);
  for (std::size_t s = 0; s < ps.size(); ++s) {
    if (s % 10 == 0) {
      const double k = double(s % 7);
      ps.x[s] = 400.0 + 0.9 * k + 1e-3 * u(), ps.y[s] = -250.0 + 0.5 * double(s % 3), ps.z[s] = 1000.0 * double(s % 2);
    } else {
      ps.x[s] *= 3.0, ps.y[s] *= 3.0, ps.z[s] *= 3.0;
    }
  }
  nb.rebuild(ps, pl);
  expect_valid_pair_list(ps, pl, 0.3, "after growth");
  EXPECT_GT(nb.cells(), cells_before) << "the grid did not grow";
}

TEST(PairList, RebuildCarriesEveryFieldWithItsId) {
  ParticleStore ps = make_store(build_target(2.0).r0, random_grains(300, 8.0, 10), 11);
  auto value = [](std::uint32_t id, int field) { return 1000.0 * field + id + 0.25; };
  auto fill = [&](ParticleStore& p) {
    int f = 0;
    p.for_each_double_field([&](StaggeredArray& a) {
      if (f >= 3) {  // x, y, z decide the order; every other field is a label
        for (std::size_t s = 0; s < p.size(); ++s) a[s] = value(p.id[s], f);
      }
      ++f;
    });
  };
  fill(ps);
  std::map<std::uint32_t, V3> where;
  for (std::size_t s = 0; s < ps.size(); ++s) where[ps.id[s]] = {ps.x[s], ps.y[s], ps.z[s]};
  PairList pl;
  Neighbours nb(1.0, 0.3);
  nb.rebuild(ps, pl);
  int f = 0;
  ps.for_each_double_field([&](StaggeredArray& a) {
    for (std::size_t s = 0; s < ps.size(); ++s) {
      const std::uint32_t id = ps.id[s];
      if (f < 3) ASSERT_EQ(a[s], where[id][std::size_t(f)]) << "position of id " << id;
      else if (f >= 24 && f < 27) ASSERT_EQ(a[s], where[id][std::size_t(f - 24)]) << "reference position of id " << id;
      else ASSERT_EQ(a[s], value(id, f)) << "field " << ParticleStore::double_field_names()[std::size_t(f)] << " of id " << id;
    }
    ++f;
  });
}

// The rebuild on 2 threads (parallel search, permutation of the fields and
// incidence lists) gives the 1-thread rebuild's store and lists exactly,
// on a list long enough (>= 4,096 pairs) for the threaded incidence build.
TEST(PairList, TwoThreadRebuildEqualsOneThreadRebuild) {
  ParticleStore a = make_store(build_target(3.0).r0, random_grains(4000, 13.0, 21), 22);
  int f = 0;
  a.for_each_double_field([&](StaggeredArray& arr) {
    if (f++ >= 3)
      for (std::size_t s = 0; s < a.size(); ++s) arr[s] = 1000.0 * f + a.id[s] + 0.25;
  });
  ParticleStore b = a;
  PairList pa, pb;
  Neighbours na(1.0, 0.3), nb(1.0, 0.3);
  na.rebuild(a, pa, 1);
  nb.rebuild(b, pb, 2);
  ASSERT_GE(pb.size(), 4096u) << "too few pairs for the threaded incidence build";
  expect_valid_pair_list(b, pb, 0.3, "two threads");
  EXPECT_EQ(a.id, b.id);
  std::vector<const StaggeredArray*> fa, fb;
  a.for_each_double_field([&](StaggeredArray& arr) { fa.push_back(&arr); });
  b.for_each_double_field([&](StaggeredArray& arr) { fb.push_back(&arr); });
  for (std::size_t k = 0; k < fa.size(); ++k)
    for (std::size_t s = 0; s < a.size(); ++s)
      ASSERT_EQ((*fa[k])[s], (*fb[k])[s]) << ParticleStore::double_field_names()[k] << " slot " << s;
  EXPECT_EQ(pa.i, pb.i);
  EXPECT_EQ(pa.j, pb.j);
  EXPECT_EQ(pa.inc_start, pb.inc_start);
  EXPECT_EQ(pa.inc, pb.inc);
  EXPECT_EQ(pa.inc_of_i, pb.inc_of_i);
  EXPECT_EQ(pa.inc_of_j, pb.inc_of_j);
}

/// Fake history of pair (a, b), never zero.
V3 history_of(std::uint32_t a, std::uint32_t b) { return {1e-3 * a + 1e-6, -1e-3 * b, 1e-7 * (a + b) + 1e-9}; }

TEST(PairList, TwoThreadRebuildsEqualOneThreadRebuildsAfterRemovalsAndMoves) {
  // The threaded binning: each thread's live slots at an offset from the
  // counts before it, its cells numbered after the ranges before it, and the
  // last rebuild's dense-grid entries cleared before this one's are set.
  // Dead grains (dropped by the rebuild) and a second rebuild over moved
  // grains exercise all three; the store and the lists must match one thread's.
  // The lists must also be in anchor order (the larger slot non-decreasing):
  // the step gives each thread the pairs anchored in its slot range as one range.
  ParticleStore a = make_store(build_target(3.0).r0, random_grains(4000, 13.0, 31), 32);
  ParticleStore b = a;
  PairList pa, pb;
  Neighbours na(1.0, 0.3), nb(1.0, 0.3);
  for (int round = 0; round < 3; ++round) {
    for (ParticleStore* ps : {&a, &b})
      for (std::size_t s = ps->n_wall; s < ps->size(); ++s) {
        const std::uint32_t id = ps->id[s];
        if ((id + std::uint32_t(round)) % 7 == 0) ps->alive[s] = 0;  // removed since the last rebuild
        ps->x[s] += 0.01 * double(round) * std::sin(double(id));  // moved since it
        ps->z[s] += 0.1 * double(round);
      }
    na.rebuild(a, pa, 1);
    nb.rebuild(b, pb, 2);
    SCOPED_TRACE("rebuild " + std::to_string(round));
    ASSERT_LT(a.size(), 4000u + a.n_wall) << "the dead grains were dropped";
    ASSERT_GT(a.size(), 2048u) << "enough slots for the threaded binning";
    expect_valid_pair_list(b, pb, 0.3, "two threads");
    ASSERT_EQ(a.id, b.id);
    for (std::size_t s = 0; s < a.size(); ++s) ASSERT_EQ(a.x[s], b.x[s]) << "slot " << s;
    ASSERT_EQ(pa.i, pb.i);
    ASSERT_EQ(pa.j, pb.j);
    ASSERT_EQ(pa.inc, pb.inc);
    std::size_t descents = 0;
    for (std::size_t p = 1; p < pa.size(); ++p)
      descents += std::max(pa.i[p], pa.j[p]) < std::max(pa.i[p - 1], pa.j[p - 1]);
    EXPECT_EQ(descents, 0u) << "not in anchor order";
  }
}

TEST(PairList, HistorySurvivesRebuildKeyedByIds) {
  const InitialGrains g = scenes::fcc_cluster(200, 0.99, 0.01, 0, 0, 12);
  std::vector<V3> pts(g.x.begin(), g.x.end());
  ParticleStore ps = make_store({}, pts, 13);
  PairList pl;
  Neighbours nb(1.0, 0.3);
  nb.rebuild(ps, pl);
  // As a contact pass would: touching pairs carry a history; one grain is
  // removed (its pairs no longer live), whose history must not survive.
  const std::uint32_t removed_id = 17;
  std::set<IdPair> touching;
  for (std::size_t p = 0; p < pl.size(); ++p) {
    const std::uint32_t i = pl.i[p], j = pl.j[p];
    const double dx = ps.x[i] - ps.x[j], dy = ps.y[i] - ps.y[j], dz = ps.z[i] - ps.z[j];
    if (dx * dx + dy * dy + dz * dz >= 1.0) continue;
    const std::uint32_t a = ps.id[i], b = ps.id[j];
    pl.touch[p] = 1;
    pl.touching.push_back(std::uint32_t(p));
    const V3 h = history_of(a, b);
    pl.dtx[p] = h[0], pl.dty[p] = h[1], pl.dtz[p] = h[2];
    if (a == removed_id || b == removed_id) pl.live[p] = 0;
    else touching.insert({a, b});
  }
  ASSERT_GT(touching.size(), 300u);
  ps.alive[slot_of_id(ps, removed_id)] = 0;
  // Move everything by a fraction of a cell: the Morton order changes.
  const auto ids_before = slot_ids(ps);
  for (std::size_t s = 0; s < ps.size(); ++s) ps.x[s] += 0.61, ps.y[s] += 0.37, ps.z[s] -= 0.83;
  nb.rebuild(ps, pl);
  EXPECT_NE(slot_ids(ps), ids_before) << "the slots did not change: the test would not test keying by ids";
  EXPECT_EQ(ps.n_grain_slots(), 199u) << "the removed grain is still stored";
  std::size_t carried = 0;
  for (std::size_t p = 0; p < pl.size(); ++p) {
    const std::uint32_t a = ps.id[pl.i[p]], b = ps.id[pl.j[p]];
    ASSERT_NE(a, removed_id);
    ASSERT_NE(b, removed_id);
    const bool had = touching.count({a, b}) != 0;
    const V3 h = had ? history_of(a, b) : V3{0, 0, 0};
    ASSERT_EQ(pl.dtx[p], h[0]) << "pair (" << a << ", " << b << ")";
    ASSERT_EQ(pl.dty[p], h[1]);
    ASSERT_EQ(pl.dtz[p], h[2]);
    ASSERT_EQ(bool(pl.touch[p]), had) << "a carried history must be marked touching (erased if it separated)";
    carried += had;
  }
  EXPECT_EQ(carried, touching.size());
  expect_valid_pair_list(ps, pl, 0.3, "after history carry");
}

// --- the step loop ---------------------------------------------------------

// --- the rebuild criterion's frame (Simulation::ReferenceDrift) ------------

// Rebuilds of `steps` steps of a run from `g`, in the drift frame or the lab's.
std::int64_t rebuilds_of(const InitialGrains& g, const Config& cfg, std::int64_t steps, bool lab) {
  Simulation sim(cfg, scenes::derived_for_initial(cfg), &g);
  sim.set_lab_frame_rebuilds_for_tests(lab);
  const std::int64_t before = sim.neighbours().rebuilds();
  for (std::int64_t k = 0; k < steps; ++k) sim.step();
  return sim.neighbours().rebuilds() - before;
}

TEST(ReferenceDrift, ACloudInUniformMotionIsNeverRebuiltInItsFrame) {
  // 30 grains 1.5 apart (no contact) all at V = (3, 1, 0.5): every slot's
  // displacement is the frame's, up to the round-off of the AB2 sums. In the
  // lab they move skin/2 = 0.15 every ceil(0.15 / (|V| dt)) steps.
  const scenes::ThreadCount one_thread(1);
  const Config cfg = scenes::config_without_target({"run.steps=1000000"});
  InitialGrains g = scenes::fcc_cluster(30, 1.5, 0.05, 0.0, 0.0, 3);
  for (auto& v : g.v) v = {3.0, 1.0, 0.5};
  const double dt = scenes::derived_for_initial(cfg).contact.dt;
  const std::int64_t steps = 2000;
  const std::int64_t every = std::int64_t(std::ceil(0.15 / (std::sqrt(10.25) * dt)));
  EXPECT_EQ(rebuilds_of(g, cfg, steps, false), 0);
  EXPECT_NEAR(double(rebuilds_of(g, cfg, steps, true)), double(steps / every), 1.0) << "every " << every;
}

TEST(ReferenceDrift, ACollisionIsTheSameBitForBitAsWithTheLabFrame) {
  // A cluster at rest hit by one shot at (-2, 0.3, 0): the frame moves at
  // about half the shot's velocity, and the runs differ in when they rebuild
  // but in no bit of the dynamics (a missed pair would change them).
  const scenes::ThreadCount one_thread(1);
  const Config cfg = scenes::config_without_target({"run.steps=1000000"});
  InitialGrains g = scenes::fcc_cluster(60, 1.0, 0.02, 0.1, 0.1, 5);
  const InitialGrains shot = scenes::fcc_cluster(20, 1.0, 0.02, 0.1, 0.1, 6);
  for (std::size_t k = 0; k < shot.id.size(); ++k) {
    g.id.push_back(shot.id[k] + 60);
    g.x.push_back({shot.x[k][0] + 6.5, shot.x[k][1], shot.x[k][2]});
    g.v.push_back({shot.v[k][0] - 2.0, shot.v[k][1] + 0.3, shot.v[k][2]});
    g.w.push_back(shot.w[k]);
  }
  std::vector<std::vector<double>> final_state;
  std::vector<std::int64_t> rebuilds, touching;
  for (bool lab : {false, true}) {
    Simulation sim(cfg, scenes::derived_for_initial(cfg), &g);
    sim.set_lab_frame_rebuilds_for_tests(lab);
    std::int64_t touch = 0;
    sim.set_observer([&](const Simulation& s) { touch += s.contacts(); });
    const std::int64_t before = sim.neighbours().rebuilds();
    for (int k = 0; k < 3000; ++k) sim.step();
    rebuilds.push_back(sim.neighbours().rebuilds() - before);
    touching.push_back(touch);
    const ParticleStore& ps = sim.particles();
    std::vector<double> st(7 * g.id.size(), 0.0);
    for (std::size_t s = 0; s < ps.size(); ++s) {
      const double f[] = {ps.x[s], ps.y[s], ps.z[s], ps.vx[s], ps.vy[s], ps.vz[s], ps.wx[s]};
      for (int c = 0; c < 7; ++c) st[7 * ps.id[s] + std::size_t(c)] = f[c];
    }
    final_state.push_back(st);
  }
  double shot_vx = 0;  // the shot's mean x velocity at the end, -2 before the hit
  for (std::size_t k = 60; k < g.id.size(); ++k) shot_vx += final_state[0][7 * k + 3] / double(g.id.size() - 60);
  EXPECT_GT(shot_vx, -1.5) << "the shot must hit the cluster";
  RecordProperty("rebuilds", std::to_string(rebuilds[0]) + " (lab " + std::to_string(rebuilds[1]) + ")");
  EXPECT_LT(rebuilds[0], rebuilds[1]) << "the frame should rebuild less often than the lab";
  EXPECT_EQ(touching[0], touching[1]);
  for (std::size_t k = 0; k < final_state[0].size(); ++k)
    ASSERT_EQ(final_state[0][k], final_state[1][k]) << "grain " << k / 7 << " field " << k % 7;
}

TEST(StickingContact, ForcesAreTheSameWhateverTheSkin) {
  // A soft contact (k_n = 5: t_c = 1, 200 steps at dt = 0.005 t_c) pressed at
  // 0.05 and sheared at 0.005 while the pair moves fast (|V| = 3.2), so that
  // it is rebuilt every other step with skin 0.05 and every ~60 with skin 1;
  // spectator grains change the Morton order around it.
  const scenes::ThreadCount one_thread(1);
  std::vector<std::vector<V3>> forces;
  std::vector<std::int64_t> rebuilds;
  std::vector<std::int64_t> sticking_steps;
  for (double skin : {0.05, 0.3, 1.0}) {
    const Config cfg = scenes::config_without_target({"contact.k_n=5", "contact.eta_n=0.1", "contact.mu=0.5",
                                                      "integration.dt_fraction=0.005", "run.steps=1000000",
                                                      "neighbour.skin=" + std::to_string(skin)});
    const Derived der = scenes::derived_for_initial(cfg);
    InitialGrains g = scenes::two_grains({1.0, 0.0, 0.0}, {-0.05, 0.005, 0.002});
    const V3 common{3.0, 1.0, 0.5};
    for (auto& v : g.v)
      for (int c = 0; c < 3; ++c) v[std::size_t(c)] += common[std::size_t(c)];
    const InitialGrains spect = scenes::fcc_cluster(30, 1.3, 0.05, 1.0, 1.0, 14);
    for (std::size_t k = 0; k < spect.id.size(); ++k) {
      g.id.push_back(spect.id[k] + 2);
      g.x.push_back({spect.x[k][0], spect.x[k][1] - 10.0, spect.x[k][2]});
      g.v.push_back(spect.v[k]);
      g.w.push_back(spect.w[k]);
    }
    Simulation sim(cfg, der, &g);
    std::vector<V3> f;
    std::int64_t stick = 0;
    sim.set_observer([&](const Simulation& s) {
      const ParticleStore& ps = s.particles();
      const PairList& pl = s.pairs();
      V3 fp{0, 0, 0};
      for (std::uint32_t p : pl.touching)
        if (ps.id[pl.i[p]] == 0 && ps.id[pl.j[p]] == 1) {
          fp = {pl.force[p].fx, pl.force[p].fy, pl.force[p].fz};
          const double dx = ps.x[pl.i[p]] - ps.x[pl.j[p]], dy = ps.y[pl.i[p]] - ps.y[pl.j[p]],
                       dz = ps.z[pl.i[p]] - ps.z[pl.j[p]];
          const double r = std::sqrt(dx * dx + dy * dy + dz * dz);
          const double fn = (fp[0] * dx + fp[1] * dy + fp[2] * dz) / r;
          const double ft2 = fp[0] * fp[0] + fp[1] * fp[1] + fp[2] * fp[2] - fn * fn;
          stick += std::sqrt(std::max(ft2, 0.0)) < 0.999 * cfg.contact.mu * std::fabs(fn);
        }
      f.push_back(fp);
    });
    const std::int64_t steps = std::llround(1.2 * der.contact.t_c / der.contact.dt);
    for (std::int64_t k = 0; k < steps; ++k) sim.step();
    forces.push_back(f);
    rebuilds.push_back(sim.neighbours().rebuilds());
    sticking_steps.push_back(stick);
  }
  // The pair moves at |V| = 3.2 and the spectators are at rest, so the
  // rebuild criterion's frame (Simulation::ReferenceDrift) moves at V/2:
  // skin/2 = 0.025 in ~3 steps of 1.6 dt = 0.008, ~80 rebuilds in 240 steps
  // (~150 in the lab frame).
  EXPECT_GT(rebuilds[0], 60) << "skin 0.05 should rebuild every few steps";
  EXPECT_LT(rebuilds[1], rebuilds[0]);
  EXPECT_LT(rebuilds[2], rebuilds[1]);
  RecordProperty("rebuilds", std::to_string(rebuilds[0]) + " " + std::to_string(rebuilds[1]) + " " +
                                 std::to_string(rebuilds[2]));
  RecordProperty("sticking_steps", std::to_string(sticking_steps[0]));
  EXPECT_GT(sticking_steps[0], 150) << "the contact is not a long sticking one";
  double fmax = 0;
  for (const auto& v : forces[0]) fmax = std::max({fmax, std::fabs(v[0]), std::fabs(v[1]), std::fabs(v[2])});
  ASSERT_GT(fmax, 0.0);
  for (std::size_t s = 1; s < forces.size(); ++s) {
    ASSERT_EQ(forces[s].size(), forces[0].size());
    for (std::size_t k = 0; k < forces[0].size(); ++k)
      for (int c = 0; c < 3; ++c)
        ASSERT_NEAR(forces[s][k][std::size_t(c)], forces[0][k][std::size_t(c)], 1e-12 * fmax)
            << "skin case " << s << ", step " << k << ", axis " << c;
  }
}

TEST(ContactHistory, IsErasedWhenThePairSeparates) {
  // An oblique frictional collision builds a tangential history; once r >= d
  // the history is zero while the pair is still a candidate (SPEC §3).
  const scenes::ThreadCount one_thread(1);
  const Config cfg = scenes::config_without_target({"contact.mu=0.5", "run.steps=1000000"});
  const Derived der = scenes::derived_for_initial(cfg);
  const InitialGrains g = scenes::two_grains({1.001, -0.01, 0.0}, {-0.2, 0.1, 0.05}, {0, 0, 1}, {0, 0, -0.5});
  Simulation sim(cfg, der, &g);
  int touching_steps = 0, separated_steps = 0;
  bool had_history = false;
  sim.set_observer([&](const Simulation& s) {
    const PairList& pl = s.pairs();
    ASSERT_EQ(pl.size(), 1u) << "the pair left the candidate list: the test checks nothing";
    const bool history = pl.dtx[0] != 0 || pl.dty[0] != 0 || pl.dtz[0] != 0;
    if (pl.touch[0]) {
      ++touching_steps;
      had_history = had_history || history;
    } else if (touching_steps > 0) {
      ++separated_steps;
      EXPECT_FALSE(history) << "history kept after separation, step " << s.step_index();
    }
  });
  const std::int64_t steps = std::llround(2 * der.contact.t_c / der.contact.dt);
  for (std::int64_t k = 0; k < steps && !::testing::Test::HasFatalFailure(); ++k) sim.step();
  EXPECT_GT(touching_steps, 20);
  EXPECT_GT(separated_steps, 10);
  EXPECT_TRUE(had_history);
}

TEST(PhaseTimes, CountEveryStepAndItemOnlyWhileSwitchedOn) {
  // Two grains colliding: one candidate pair, touching for part of the run.
  const scenes::ThreadCount one_thread(1);
  const Config cfg = scenes::config_without_target({"run.steps=1000000"});
  const Derived der = scenes::derived_for_initial(cfg);
  const InitialGrains g = scenes::two_grains({1.001, 0.0, 0.0}, {-0.2, 0.0, 0.0}, {0, 0, 1}, {0, 0, -0.5});
  Simulation sim(cfg, der, &g);
  for (int k = 0; k < 10; ++k) sim.step();
  EXPECT_TRUE(sim.phase_times().empty() || sim.phase_times()[0].steps == 0) << "counted while off";
  sim.set_phase_timing(true);
  std::int64_t touching = 0;
  const int steps = 200;
  for (int k = 0; k < steps; ++k) {
    sim.step();
    touching += sim.contacts();
  }
  ASSERT_FALSE(sim.phase_times().empty());
  const auto& ph = sim.phase_times()[0];
  EXPECT_EQ(ph.steps, steps);
  EXPECT_EQ(ph.pairs, double(steps) * double(sim.pairs().size()));
  EXPECT_EQ(ph.touching, double(touching));
  EXPECT_GT(touching, 0);
  EXPECT_EQ(ph.slots, double(steps) * double(sim.active_particles()));
  EXPECT_GT(ph.contacts + ph.integrate, 0.0);
  EXPECT_GE(ph.barrier, 0.0);
  sim.set_phase_timing(false);
  sim.step();
  EXPECT_EQ(sim.phase_times()[0].steps, 0) << "switching off clears and stops the counts";
}

/// Every live particle's id, x, v, w, ordered by id.
std::vector<double> state_by_id(const ParticleStore& ps) {
  std::map<std::uint32_t, std::array<double, 9>> by_id;
  for (std::size_t s = 0; s < ps.size(); ++s)
    if (ps.alive[s])
      by_id[ps.id[s]] = {ps.x[s], ps.y[s], ps.z[s], ps.vx[s], ps.vy[s], ps.vz[s], ps.wx[s], ps.wy[s], ps.wz[s]};
  std::vector<double> out;
  for (const auto& [id, v] : by_id) {
    out.push_back(double(id));
    out.insert(out.end(), v.begin(), v.end());
  }
  return out;
}

/// Every grain's x, v, w after `steps` steps, ordered by id.
std::vector<double> final_state(const Config& cfg, const InitialGrains* g, int threads, std::int64_t steps) {
  const int saved = omp_get_max_threads();
  omp_set_num_threads(threads);
  const Derived der = g ? scenes::derived_for_initial(cfg) : derive(cfg);
  Simulation sim(cfg, der, g);
  for (std::int64_t k = 0; k < steps; ++k) sim.step();
  omp_set_num_threads(saved);
  return state_by_id(sim.particles());
}

std::vector<std::string> kernel_choices() {
  std::vector<std::string> k{"scalar", "auto"};
  for (KernelPath p : available_kernel_paths())
    if (p != KernelPath::Scalar) k.push_back(kernel_path_name(p));
  return k;
}

void expect_bitwise_same_runs(const std::vector<std::string>& sets, bool with_initial) {
  const InitialGrains g = scenes::fcc_cluster(100, 0.99, 0.01, 0.5, 2.0, 15);
  std::vector<double> ref;
  std::string ref_name;
  for (const auto& kernel : kernel_choices())
    for (int threads : {1, 2}) {
      std::vector<std::string> all = sets;
      all.push_back("run.kernel=\"" + kernel + "\"");
      if (with_initial) {
        const Config cfg = scenes::config_without_target(all);
        const auto st = final_state(cfg, &g, threads, 500);
        if (ref.empty()) ref = st, ref_name = kernel + "/1";
        ASSERT_EQ(st.size(), ref.size());
        EXPECT_EQ(std::memcmp(st.data(), ref.data(), st.size() * sizeof(double)), 0)
            << kernel << " on " << threads << " threads differs from " << ref_name;
      } else {
        ConfigBuilder b;
        b.preset("cone");
        for (const auto& s : all) b.set(s);
        const Config cfg = b.resolve();
        const auto st = final_state(cfg, nullptr, threads, 500);
        if (ref.empty()) ref = st, ref_name = kernel + "/1";
        ASSERT_EQ(st.size(), ref.size()) << kernel << " on " << threads << " threads removed other grains";
        EXPECT_EQ(std::memcmp(st.data(), ref.data(), st.size() * sizeof(double)), 0)
            << kernel << " on " << threads << " threads differs from " << ref_name;
      }
    }
}

TEST(Determinism, ClusterIsBitwiseTheSameOnOneAndTwoThreadsAndEveryKernel) {
  expect_bitwise_same_runs({"contact.mu=0.5", "run.steps=500"}, true);
}

TEST(Determinism, JetOnTargetIsBitwiseTheSameOnOneAndTwoThreadsAndEveryKernel) {
  // Walls, tethers, bonds and grain-wall contacts too: a 300-grain cone jet
  // starting 0.05 d above contact.
  expect_bitwise_same_runs({"jet.grains=300", "jet.z_start=1.05", "run.steps=500"}, false);
}

TEST(Determinism, ThreadCutsDoNotChangeTheRun) {
  // The cone jet on its target (walls, bonds, grain-wall contacts) on 2
  // threads with the two phases cut anywhere: apart from each other (so
  // that one thread gathers the pairs the other computed), and with either
  // thread given nothing. Every run is bitwise the 1-thread run.
  ConfigBuilder b;
  b.preset("cone");
  for (const char* s : {"jet.grains=300", "jet.z_start=1.05", "run.steps=500"}) b.set(s);
  const Config cfg = b.resolve();
  // Apart, each thread's contact pass reads slots the other integrates,
  // through their mirrors (Simulation::plan_mirrors): how many, at most.
  std::size_t mirrored = 0;
  auto run = [&](int threads, double contact, double integrate, std::int64_t* second_thread_steps) {
    const scenes::ThreadCount count(threads);
    Simulation sim(cfg, derive(cfg));
    sim.set_min_slots_per_thread(1);
    sim.set_thread_cuts_for_tests(contact, integrate);
    sim.set_phase_timing(true);
    mirrored = 0;
    for (int k = 0; k < 500; ++k) sim.step(), mirrored = std::max(mirrored, sim.mirrored_slots());
    if (second_thread_steps) *second_thread_steps = sim.phase_times().size() > 1 ? sim.phase_times()[1].steps : 0;
    return state_by_id(sim.particles());
  };
  const auto ref = run(1, -1, -1, nullptr);
  EXPECT_EQ(mirrored, 0u) << "one thread reads no mirrors";
  const std::pair<double, double> cuts[] = {{0.0, 0.0}, {1.0, 1.0}, {0.2, 0.7}, {0.8, 0.1}, {0.0, 1.0}};
  for (const auto& [c, a] : cuts) {
    std::int64_t second = 0;
    const auto st = run(2, c, a, &second);
    EXPECT_EQ(second, 500) << "the second thread did not take part";
    if (c != a) EXPECT_GT(mirrored, 50u) << "cuts " << c << ", " << a << ": no pairs read through mirrors";
    ASSERT_EQ(st.size(), ref.size()) << "cuts " << c << ", " << a;
    EXPECT_EQ(std::memcmp(st.data(), ref.data(), st.size() * sizeof(double)), 0) << "cuts " << c << ", " << a;
  }
}

TEST(Determinism, MirrorsFollowChangesMadeBetweenSteps) {
  // The cone jet on its target on 2 threads with the phases cut apart, so
  // that most pairs are read through mirror slots; between steps every
  // grain's velocity and position is changed (as a test or a restore may),
  // and the next step's contact pass must see the new values, not the
  // mirrors of the old ones. Bitwise the 1-thread run with the same changes.
  ConfigBuilder b;
  b.preset("cone");
  for (const char* s : {"jet.grains=300", "jet.z_start=1.05", "run.steps=600"}) b.set(s);
  const Config cfg = b.resolve();
  auto run = [&](int threads) {
    const scenes::ThreadCount count(threads);
    Simulation sim(cfg, derive(cfg));
    sim.set_min_slots_per_thread(1);
    sim.set_thread_cuts_for_tests(0.3, 0.7);
    for (int k = 0; k < 600; ++k) {
      if (k % 150 == 149) {
        ParticleStore& ps = sim.particles_mut();
        for (std::size_t s = ps.n_wall; s < ps.n_active(); ++s) ps.vx[s] += 1e-3, ps.z[s] -= 1e-4;
      }
      sim.step();
    }
    return state_by_id(sim.particles());
  };
  const auto ref = run(1), two = run(2);
  ASSERT_EQ(two.size(), ref.size());
  EXPECT_EQ(std::memcmp(two.data(), ref.data(), two.size() * sizeof(double)), 0);
}

TEST(Determinism, FreeFlightAb2DoesNotChangeTheRun) {
  // The cone jet on its target: grains in free flight above it, then
  // contacts, ejecta and removals. AB2's free-flight path (kernels::
  // ab2_grain_slots) on and off, on 1 and 2 threads: bitwise the same.
  ConfigBuilder b;
  b.preset("cone");
  for (const char* s : {"jet.grains=300", "jet.z_start=1.05", "run.steps=800"}) b.set(s);
  const Config cfg = b.resolve();
  auto run = [&](int threads, bool free_flight) {
    const scenes::ThreadCount count(threads);
    Simulation sim(cfg, derive(cfg));
    sim.set_min_slots_per_thread(1);
    sim.set_free_flight_ab2_for_tests(free_flight);
    for (int k = 0; k < 800; ++k) sim.step();
    return state_by_id(sim.particles());
  };
  const auto ref = run(1, false);
  for (int threads : {1, 2}) {
    const auto st = run(threads, true);
    ASSERT_EQ(st.size(), ref.size()) << threads << " threads";
    EXPECT_EQ(std::memcmp(st.data(), ref.data(), st.size() * sizeof(double)), 0) << threads << " threads";
  }
}

}  // namespace
}  // namespace granjet
