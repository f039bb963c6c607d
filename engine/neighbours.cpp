// Cell grid and pair list (DESIGN.md step 1). The grid is a hash of occupied
// Morton cells, so an open, growing domain costs only what is occupied.
#include "engine/neighbours.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>

#include <immintrin.h>
#include <omp.h>

#include "engine/errors.hpp"
#include "kernels/ab2.hpp"
#include "kernels/morton.hpp"
#include "kernels/pair_search.hpp"

namespace granjet {
namespace {

constexpr std::uint64_t kEmpty = std::numeric_limits<std::uint64_t>::max();

inline std::uint64_t mix(std::uint64_t k) {
  k ^= k >> 33;
  k *= 0xff51afd7ed558ccdULL;
  k ^= k >> 33;
  return k;
}

// Ascending order of a slot's incidence keys (distinct: the partner's id is
// in the high half). Most slots have 2-8 entries. Insertion sort's inner
// loop, whose length is data-dependent, was ~60% of the incidence build
// (perf annotate); up to 8 keys, AVX-512 places each key at its rank (how
// many keys are smaller) without a branch on the data. The same order.
inline void sort_small(std::uint64_t* b, std::uint64_t* e) {
  const std::size_t k = std::size_t(e - b);
#if defined(__AVX512F__)
  if (k >= 2 && k <= 8) {
    const __mmask8 m = __mmask8((1u << k) - 1);
    const __m512i all = _mm512_maskz_loadu_epi64(m, b);
    alignas(64) std::uint64_t key[8], out[8];
    _mm512_store_si512(key, all);
    for (std::size_t l = 0; l < k; ++l)
      out[__builtin_popcount(unsigned(_mm512_mask_cmplt_epu64_mask(m, all, _mm512_set1_epi64(std::int64_t(key[l])))))] = key[l];
    std::copy(out, out + k, b);
    return;
  }
#endif
  for (std::uint64_t* a = b + 1; a < e; ++a) {  // insertion sort
    const std::uint64_t v = *a;
    std::uint64_t* c = a;
    while (c > b && c[-1] > v) {
      *c = c[-1];
      --c;
    }
    *c = v;
  }
}

std::size_t table_size_for(std::size_t n) {
  std::size_t s = 16;
  while (s < 2 * n) s <<= 1;
  return s;
}

}  // namespace

void Neighbours::rebuild(ParticleStore& ps, PairList& pl, int threads, Parking* park) {
  // Keep the surviving contacts' history, keyed by ids: slots change below.
  hist_keys_.assign(table_size_for(pl.touching.size() + 1), kEmpty);
  hist_vals_.resize(3 * hist_keys_.size());
  const std::size_t hmask = hist_keys_.size() - 1;
  // The ids with a history, as bits: most new pairs have none, and two bit
  // tests are cheaper than a probe of the table.
  auto carried = [&](std::uint32_t p) {
    return pl.live[p] && (pl.dtx[p] != 0.0 || pl.dty[p] != 0.0 || pl.dtz[p] != 0.0);
  };
  std::uint32_t id_hi = 0;
  for (std::uint32_t p : pl.touching)
    if (carried(p)) id_hi = std::max({id_hi, ps.id[pl.i[p]], ps.id[pl.j[p]]});
  hist_ids_.assign(id_hi / 64 + 1, 0);
  for (std::uint32_t p : pl.touching) {
    if (!carried(p)) continue;
    const std::uint32_t a = ps.id[pl.i[p]], b = ps.id[pl.j[p]];
    hist_ids_[a >> 6] |= std::uint64_t(1) << (a & 63);
    hist_ids_[b >> 6] |= std::uint64_t(1) << (b & 63);
    const std::uint64_t key = std::uint64_t(a) << 32 | b;
    std::size_t h = mix(key) & hmask;
    while (hist_keys_[h] != kEmpty) h = (h + 1) & hmask;
    hist_keys_[h] = key;
    hist_vals_[3 * h] = pl.dtx[p];
    hist_vals_[3 * h + 1] = pl.dty[p];
    hist_vals_[3 * h + 2] = pl.dtz[p];
  }

  sort_and_bin(ps, threads, park);
  build_pairs(ps, pl, threads);
  if (park) {
    park->steps_apart = std::numeric_limits<std::int64_t>::max();
    if (ps.n_parked > 0) settle_parked(ps, pl, *park);
  }
  build_incidences(ps, pl, threads);

  const std::int64_t np = std::int64_t(pl.size());
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (std::int64_t p = 0; p < np; ++p) {
    const std::uint32_t a = ps.id[pl.i[p]], b = ps.id[pl.j[p]];
    auto has = [&](std::uint32_t id) { return id <= id_hi && (hist_ids_[id >> 6] >> (id & 63) & 1u); };
    const std::uint64_t key = std::uint64_t(a) << 32 | b;
    std::size_t h = mix(key) & hmask;
    double hx = 0, hy = 0, hz = 0;
    if (has(a) && has(b))
      while (hist_keys_[h] != kEmpty) {
        if (hist_keys_[h] == key) {
          hx = hist_vals_[3 * h];
          hy = hist_vals_[3 * h + 1];
          hz = hist_vals_[3 * h + 2];
          break;
        }
        h = (h + 1) & hmask;
      }
    pl.dtx[p] = hx;
    pl.dty[p] = hy;
    pl.dtz[p] = hz;
    // Marked as touching so that the next contact pass erases the history if
    // the pair has separated in the meantime.
    pl.touch[p] = (hx != 0.0 || hy != 0.0 || hz != 0.0);
  }
  pl.touching.reserve(pl.size());

  // The active slots and the rigid tail's first, whose z_ref times the
  // tail's drift (no one reads the other rigid slots' references).
  const std::size_t n = std::min(ps.size(), ps.n_active() + 1);
#pragma omp parallel num_threads(threads) if (threads > 1)
  {
    const std::size_t t = std::size_t(omp_get_thread_num()), nt = std::size_t(omp_get_num_threads());
    const std::size_t b = n * t / nt, e = n * (t + 1) / nt;
    std::copy(ps.x.data() + b, ps.x.data() + e, ps.x_ref.data() + b);
    std::copy(ps.y.data() + b, ps.y.data() + e, ps.y_ref.data() + b);
    std::copy(ps.z.data() + b, ps.z.data() + e, ps.z_ref.data() + b);
  }
  ++rebuilds_;
}

void Neighbours::sort_and_bin(ParticleStore& ps, int threads, const Parking* park) {
  const std::uint8_t* candidates = park ? park->candidates : nullptr;
  const double cell = d_ + skin_;
  const std::size_t n = ps.n_active();
  double lo[3] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                  std::numeric_limits<double>::infinity()};
  double hi[3] = {-lo[0], -lo[1], -lo[2]};
  const double* xyz[3] = {ps.x.data(), ps.y.data(), ps.z.data()};
  for (std::size_t s = 0; s < n; ++s) {
    if (!ps.alive[s]) continue;
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], xyz[a][s]);
      hi[a] = std::max(hi[a], xyz[a][s]);
    }
  }
  for (int a = 0; a < 3; ++a) {
    if (!(hi[a] >= lo[a])) lo[a] = hi[a] = 0.0;  // nothing alive
    origin_[a] = lo[a] - cell;                     // one empty cell of margin each side
    const double extent = (hi[a] - origin_[a]) / cell + 2.0;
    if (!(extent < double(1u << 21)))
      throw RunFailure("the occupied region is too large for the cell grid (" + std::to_string(extent) +
                       " cells along one axis; at most 2^21)");
    dims_[a] = std::uint32_t(extent);
  }

  // The items of the live slots, each thread's slot range at an offset from
  // the counts before it. Their order is immaterial: (code, id) is unique
  // and sort_items orders by it.
  const int T = threads > 1 && n >= 2048 ? threads : 1;  // below that a fork costs about what it splits
  part_.assign(std::size_t(T) + 1, 0);
#pragma omp parallel num_threads(T) if (T > 1)
  {
    const std::size_t t = std::size_t(omp_get_thread_num()), nt = std::size_t(omp_get_num_threads());
    const std::size_t b = n * t / nt, e = n * (t + 1) / nt;
    std::size_t live = 0;
    for (std::size_t s = b; s < e; ++s) live += ps.alive[s] != 0;
    part_[t + 1] = live;
#pragma omp barrier
#pragma omp single
    {
      for (std::size_t k = 0; k < nt; ++k) part_[k + 1] += part_[k];
      items_.resize(part_[nt]);
    }
    std::size_t o = part_[t];
    for (std::size_t s = b; s < e; ++s) {
      if (!ps.alive[s]) continue;
      std::uint32_t c[3];
      for (int a = 0; a < 3; ++a) c[a] = std::uint32_t((xyz[a][s] - origin_[a]) / cell);
      items_[o++] = {kernels::morton3(c[0], c[1], c[2]), ps.id[s], std::uint32_t(s)};
    }
  }
  sort_items();

  // Grain permutation (dead grains dropped) and the new slot of every item.
  // Park candidates after the others (both in Morton order): most of them
  // stay parked, the ps.n_parked slots before the tail (settle_parked).
  order_.clear();
  candidate_items_.clear();
  for (std::uint32_t k = 0; k < items_.size(); ++k) {
    Item& it = items_[k];
    if (it.slot < ps.n_wall) continue;
    if (candidates && candidates[it.slot]) {
      candidate_items_.push_back(k);
      continue;
    }
    order_.push_back(it.slot - std::uint32_t(ps.n_wall));
    it.slot = std::uint32_t(ps.n_wall + order_.size() - 1);
  }
  // Those nearer the axis than front_radius first (stable: Morton order within each).
  const double r2_front = park ? park->front_radius * park->front_radius : 0.0;
  auto nearer = [&](std::uint32_t k) {
    const std::uint32_t s = items_[k].slot;
    return ps.x[s] * ps.x[s] + ps.y[s] * ps.y[s] < r2_front;
  };
  std::size_t n_front = 0;
  slot_map_.clear();  // scratch here (settle_parked's later): the others, in order
  for (const std::uint32_t k : candidate_items_) {
    if (nearer(k))
      candidate_items_[n_front++] = k;
    else
      slot_map_.push_back(k);
  }
  std::copy(slot_map_.begin(), slot_map_.end(), candidate_items_.begin() + std::ptrdiff_t(n_front));
  for (const std::uint32_t k : candidate_items_) {
    order_.push_back(items_[k].slot - std::uint32_t(ps.n_wall));
    items_[k].slot = std::uint32_t(ps.n_wall + order_.size() - 1);
  }
  ps.permute_grains(order_, ps.n_rigid, threads);
  ps.n_parked = candidate_items_.size();

  // Cells = runs of equal keys; the items' positions and ids packed in cell
  // order for the search (kernels/pair_search.hpp).
  // Each thread packs an item range and finds the cells starting in it; the
  // cells are then numbered across the ranges in order.
  const std::size_t ni = items_.size();
  cell_slots_.resize(ni);
  item_x_.resize(ni), item_y_.resize(ni), item_z_.resize(ni);
  item_id_.resize(ni);
  auto first_of_cell = [&](std::size_t k) { return k == 0 || items_[k].key != items_[k - 1].key; };
#pragma omp parallel num_threads(T) if (T > 1)
  {
    const std::size_t t = std::size_t(omp_get_thread_num()), nt = std::size_t(omp_get_num_threads());
    const std::size_t b = ni * t / nt, e = ni * (t + 1) / nt;
    std::size_t cells = 0;
    for (std::size_t k = b; k < e; ++k) {
      const std::uint32_t slot = items_[k].slot;
      cell_slots_[k] = slot;
      item_x_[k] = ps.x[slot], item_y_[k] = ps.y[slot], item_z_[k] = ps.z[slot];
      item_id_[k] = items_[k].id;
      cells += first_of_cell(k);
    }
    part_[t + 1] = cells;
#pragma omp barrier
#pragma omp single
    {
      for (std::size_t k = 0; k < nt; ++k) part_[k + 1] += part_[k];  // part_[0] is still 0
      const std::size_t nc = part_[nt];
      cell_start_.resize(nc + 1), cell_key_.resize(nc);
      cell_cx_.resize(nc), cell_cy_.resize(nc), cell_cz_.resize(nc);
      cell_start_[nc] = std::uint32_t(ni);
    }
    std::size_t c = part_[t];
    for (std::size_t k = b; k < e; ++k) {
      if (!first_of_cell(k)) continue;
      cell_start_[c] = std::uint32_t(k);
      cell_key_[c] = items_[k].key;
      cell_cx_[c] = std::uint32_t((item_x_[k] - origin_[0]) / cell);
      cell_cy_[c] = std::uint32_t((item_y_[k] - origin_[1]) / cell);
      cell_cz_[c] = std::uint32_t((item_z_[k] - origin_[2]) / cell);
      ++c;
    }
  }
  n_cells_ = std::int64_t(cell_key_.size());
  // Cell c + 1's items are [cell_range_[c + 1], cell_range_[c + 2]); 0 is an
  // empty cell, so that a lookup of an empty position needs no branch.
  cell_range_.resize(cell_start_.size() + 1);
  cell_range_[0] = 0;
  std::copy(cell_start_.begin(), cell_start_.end(), cell_range_.begin() + 1);

  // Dense lookup when the grid has at most kDenseCells positions (a few MB),
  // else the hash of occupied cells.
  constexpr std::uint64_t kDenseCells = std::uint64_t(1) << 21;
  // The dense grid has one more empty layer of positions on every side, so
  // that each of a cell's 26 neighbours is at a fixed offset of its index
  // (build_pairs), whatever the rounding at the grid's edges.
  const std::uint64_t positions = std::uint64_t(dims_[0] + 2) * (dims_[1] + 2) * (dims_[2] + 2);
  const bool dense = positions <= kDenseCells;
  if (dense && dense_.size() < positions) dense_.resize(positions, 0);
  const std::size_t nc = cell_key_.size(), used = dense_used_.size();
  const std::uint32_t p0 = dims_[0] + 2, p1 = dims_[1] + 2;
  // The last rebuild's entries cleared, then this one's set (cell c's
  // position is dense_used_[c]).
#pragma omp parallel num_threads(T) if (T > 1)
  {
    const std::size_t t = std::size_t(omp_get_thread_num()), nt = std::size_t(omp_get_num_threads());
    for (std::size_t k = used * t / nt; k < used * (t + 1) / nt; ++k) dense_[dense_used_[k]] = 0;
#pragma omp barrier
#pragma omp single
    dense_used_.resize(dense ? nc : 0);
    if (dense)
      for (std::size_t c = nc * t / nt; c < nc * (t + 1) / nt; ++c) {
        const std::uint32_t u = ((cell_cz_[c] + 1) * p1 + cell_cy_[c] + 1) * p0 + cell_cx_[c] + 1;
        dense_[u] = std::uint32_t(c) + 1;
        dense_used_[c] = u;
      }
  }
  use_dense_ = dense;
  if (use_dense_) return;
  hash_keys_.assign(table_size_for(cell_key_.size()), kEmpty);
  hash_vals_.resize(hash_keys_.size());
  const std::size_t mask = hash_keys_.size() - 1;
  for (std::size_t c = 0; c < cell_key_.size(); ++c) {
    std::size_t h = mix(cell_key_[c]) & mask;
    while (hash_keys_[h] != kEmpty) h = (h + 1) & mask;
    hash_keys_[h] = cell_key_[c];
    hash_vals_[h] = std::uint32_t(c);
  }
}

// By (Morton code, id): ties broken by id, so the order never depends on the
// previous one. (code, id) is unique, so an LSD radix sort of code << b | id
// (b = the ids' bits) over its significant bits gives std::sort's order,
// in O(n): 3 passes for the impact flow's ~33 bits, against ~n log n
// comparisons (11% of a 1-thread rebuild, perf/STEP.md sixth session).
void Neighbours::sort_items() {
  std::uint64_t key_max = 0;
  std::uint32_t id_max = 0;
  for (const Item& it : items_) key_max = std::max(key_max, it.key), id_max = std::max(id_max, it.id);
  const int id_bits = std::bit_width(id_max), bits = id_bits + std::bit_width(key_max);
  if (bits > 64) {
    std::sort(items_.begin(), items_.end(), [](const Item& a, const Item& b) {
      return a.key != b.key ? a.key < b.key : a.id < b.id;
    });
    return;
  }
  constexpr int kDigit = 11;
  constexpr std::size_t kBuckets = std::size_t(1) << kDigit;
  const int passes = (bits + kDigit - 1) / kDigit;
  for (Item& it : items_) it.key = it.key << id_bits | it.id;
  radix_count_.assign(kBuckets * std::size_t(passes), 0);
  for (const Item& it : items_)
    for (int d = 0; d < passes; ++d) ++radix_count_[std::size_t(d) * kBuckets + (it.key >> (kDigit * d) & (kBuckets - 1))];
  radix_items_.resize(items_.size());
  for (int d = 0; d < passes; ++d) {
    std::uint32_t* c = radix_count_.data() + std::size_t(d) * kBuckets;
    std::uint32_t sum = 0;
    for (std::size_t b = 0; b < kBuckets; ++b) {
      const std::uint32_t k = c[b];
      c[b] = sum;
      sum += k;
    }
    for (const Item& it : items_) radix_items_[c[it.key >> (kDigit * d) & (kBuckets - 1)]++] = it;
    items_.swap(radix_items_);
  }
  for (Item& it : items_) it.key >>= id_bits;
}

std::uint32_t Neighbours::find_cell(std::uint64_t key) const {
  const std::size_t mask = hash_keys_.size() - 1;
  std::size_t h = mix(key) & mask;
  while (hash_keys_[h] != kEmpty) {
    if (hash_keys_[h] == key) return hash_vals_[h];
    h = (h + 1) & mask;
  }
  return std::numeric_limits<std::uint32_t>::max();
}

void Neighbours::build_pairs(const ParticleStore& ps, PairList& pl, int threads) {
  const double rc = d_ + skin_, rc2 = rc * rc;
  const std::uint32_t n_wall = std::uint32_t(ps.n_wall);
  // Half shell: the 13 forward neighbours of each cell plus the cell itself.
  static constexpr int kForward[13][3] = {{1, 0, 0},  {-1, 1, 0}, {0, 1, 0},  {1, 1, 0},  {-1, -1, 1},
                                          {0, -1, 1}, {1, -1, 1}, {-1, 0, 1}, {0, 0, 1},  {1, 0, 1},
                                          {-1, 1, 1}, {0, 1, 1},  {1, 1, 1}};
  const std::size_t nc = cell_key_.size();
  if (thread_pairs_.size() < std::size_t(threads)) thread_pairs_.resize(std::size_t(threads));
  // Cells split into ranges of about equal particle counts; each thread's
  // pairs in cell order, concatenated in range order: the serial order.
  int used = 1;
#pragma omp parallel num_threads(threads) if (threads > 1)
  {
    const std::size_t t = std::size_t(omp_get_thread_num()), nt = std::size_t(omp_get_num_threads());
    if (t == 0) used = int(nt);
    const std::uint32_t n_items = cell_start_[nc];
    auto first_cell = [&](std::size_t k) {
      const std::uint32_t target = std::uint32_t(std::uint64_t(n_items) * k / nt);
      return std::size_t(std::lower_bound(cell_start_.begin(), cell_start_.begin() + std::ptrdiff_t(nc), target) -
                         cell_start_.begin());
    };
    const std::size_t c_begin = t == 0 ? 0 : first_cell(t), c_end = t + 1 == nt ? nc : first_cell(t + 1);
    ThreadPairs& tp = thread_pairs_[t];
    // Everything the loop reads in locals: the appends' vector stores may
    // alias any memory, so members would be reloaded after every append.
    std::size_t n = 0, cap = tp.i.size();
    std::uint32_t *oi = tp.i.data(), *oj = tp.j.data();
    auto room = [&](std::size_t more) {  // out arrays never shrink: a warm rebuild allocates nothing
      more += 8;  // append_pairs' vector stores
      if (cap < n + more) {
        tp.i.resize(2 * (n + more) + 1024), tp.j.resize(tp.i.size());
        oi = tp.i.data(), oj = tp.j.data(), cap = tp.i.size();
      }
    };
    const kernels::SearchItems it{item_x_.data(), item_y_.data(), item_z_.data(), cell_slots_.data(), item_id_.data()};
    const std::uint32_t *start = cell_start_.data(), *range = cell_range_.data(), *dense = dense_.data();
    const std::uint32_t *ccx = cell_cx_.data(), *ccy = cell_cy_.data(), *ccz = cell_cz_.data();
    const bool use_dense = use_dense_;
    // Offsets of the forward neighbours in the padded dense grid.
    const std::int64_t p0 = std::int64_t(dims_[0]) + 2, p1 = std::int64_t(dims_[1]) + 2;
    std::int64_t offset[13];
    for (int o = 0; o < 13; ++o) offset[o] = (kForward[o][2] * p1 + kForward[o][1]) * p0 + kForward[o][0];
    const std::uint32_t* cell_u = dense_used_.data();
    // The cell at a grid position (1 + its index), 0 outside the grid or empty.
    auto hashed = [&](std::int64_t cx, std::int64_t cy, std::int64_t cz) -> std::uint32_t {
      if (cx < 0 || cy < 0 || cz < 0) return 0;
      const std::uint32_t c = find_cell(kernels::morton3(std::uint32_t(cx), std::uint32_t(cy), std::uint32_t(cz)));
      return c == std::numeric_limits<std::uint32_t>::max() ? 0 : c + 1;
    };
    std::uint32_t e0[13], e1[13];
    for (std::size_t c = c_begin; c < c_end; ++c) {
      const std::uint32_t b0 = start[c], b1 = start[c + 1];
      if (use_dense) {
        const std::uint32_t* here = dense + cell_u[c];
        for (int o = 0; o < 13; ++o) {
          const std::uint32_t k = here[offset[o]];
          e0[o] = range[k], e1[o] = range[k + 1];
        }
      } else {
        for (int o = 0; o < 13; ++o) {
          const std::uint32_t k = hashed(std::int64_t(ccx[c]) + kForward[o][0], std::int64_t(ccy[c]) + kForward[o][1],
                                         std::int64_t(ccz[c]) + kForward[o][2]);
          e0[o] = range[k], e1[o] = range[k + 1];
        }
      }
      auto probe = [&](std::uint32_t u) {
        return kernels::SearchProbe{it.x[u], it.y[u], it.z[u], it.slot[u], it.id[u], it.slot[u] < n_wall};
      };
      if (b1 - b0 == 1) {  // most cells hold one particle
        const kernels::SearchProbe a = probe(b0);
        for (int o = 0; o < 13; ++o) {
          room(e1[o] - e0[o]);
          n = kernels::append_pairs(a, it, e0[o], e1[o], rc2, n_wall, oi, oj, n);
        }
        continue;
      }
      for (std::uint32_t u = b0; u < b1; ++u) {
        room(b1 - u);
        n = kernels::append_pairs(probe(u), it, u + 1, b1, rc2, n_wall, oi, oj, n);
      }
      for (int o = 0; o < 13; ++o)
        for (std::uint32_t u = b0; u < b1; ++u) {
          room(e1[o] - e0[o]);
          n = kernels::append_pairs(probe(u), it, e0[o], e1[o], rc2, n_wall, oi, oj, n);
        }
    }
    tp.n = n;
  }
  std::size_t np = 0;
  for (int t = 0; t < used; ++t) np += thread_pairs_[std::size_t(t)].n;
  pl.i.resize(np);
  pl.j.resize(np);
  // In anchor order (anchor = the larger slot; stable, so the order is the
  // serial search order within an anchor): a step's thread takes the pairs
  // anchored in its slot range as one contiguous range (Simulation::
  // plan_splits). In search order, ~6% of the pairs sat in the other thread's
  // range, and their reads of lines the other core writes every step made
  // each thread's half cost ~0.8 of the whole (perf/STEP.md, ninth session).
  const std::size_t na = ps.n_active();
  anchor_count_.assign(na + 1, 0);
  for (int t = 0; t < used; ++t) {
    const auto& tp = thread_pairs_[std::size_t(t)];
    for (std::size_t k = 0; k < tp.n; ++k) ++anchor_count_[pair_anchor(tp.i[k], tp.j[k]) + 1];
  }
  for (std::size_t s = 0; s < na; ++s) anchor_count_[s + 1] += anchor_count_[s];
  for (int t = 0; t < used; ++t) {
    const auto& tp = thread_pairs_[std::size_t(t)];
    for (std::size_t k = 0; k < tp.n; ++k) {
      const std::uint32_t o = anchor_count_[pair_anchor(tp.i[k], tp.j[k])]++;
      pl.i[o] = tp.i[k], pl.j[o] = tp.j[k];
    }
  }

  // dtx..dtz and touch are set for every pair by the history lookup after
  // this, and a pair's force is read only where it touches, after the
  // contact pass has written it: no fill needed (832 KB per rebuild).
  for (auto* v : {&pl.dtx, &pl.dty, &pl.dtz}) v->resize(np);
  pl.force.resize(np);
  pl.live.assign(np, 1);
  pl.touch.resize(np);
  pl.touching.clear();
}

// Which park candidates stay parked (run.rigid_jet; the candidates are the
// ps.n_parked slots before the tail, and the pair search found every pair
// within d + skin). Exact for the same reason as the Verlet list: every
// slot, parked or not, still takes the rebuild criterion's test at every
// step, so two particles farther apart than d + skin now stay apart until
// the next rebuild. So a candidate stays parked when each of its pairs is
// with another candidate that stays parked and their straight paths (the
// free-flight increments per step) never come within d_min, or not within
// `horizon` steps: then the rebuild is due before they could (steps_apart;
// pairs in a cluster of ejecta close slowly). A pair with any other particle,
// which may be deflected, returns the candidate, and a returned candidate
// returns its partners in turn. The returned ones are swapped to the front of
// the candidates' slots, and the parked ones' pairs are dropped: none of
// them can touch before the next rebuild.
void Neighbours::settle_parked(ParticleStore& ps, PairList& pl, Parking& park) {
  const std::size_t na = ps.n_active(), c0 = na - ps.n_parked, np = pl.size();
  keep_parked_.assign(ps.n_parked, 1);
  auto kept = [&](std::uint32_t s) { return s >= c0 && keep_parked_[s - c0]; };
  auto drop = [&](std::uint32_t s) {
    if (s >= c0) keep_parked_[s - c0] = 0;
  };
  auto step_of = [&](const StaggeredArray& v, std::uint32_t s) { return kernels::ab2_drift_delta(v[s], park.dt); };
  // Steps before |r + n w| reaches d_min along the two paths (0: now or
  // never apart by d_min; max: never within it).
  auto steps_to_contact = [&](std::uint32_t a, std::uint32_t b) -> double {
    const double r[3] = {ps.x[a] - ps.x[b], ps.y[a] - ps.y[b], ps.z[a] - ps.z[b]};
    const double w[3] = {step_of(ps.vx, a) - step_of(ps.vx, b), step_of(ps.vy, a) - step_of(ps.vy, b),
                         step_of(ps.vz, a) - step_of(ps.vz, b)};
    const double rr = r[0] * r[0] + r[1] * r[1] + r[2] * r[2], rw = r[0] * w[0] + r[1] * w[1] + r[2] * w[2];
    const double ww = w[0] * w[0] + w[1] * w[1] + w[2] * w[2], d2 = park.d_min * park.d_min;
    if (!(rr > d2)) return 0.0;
    if (!(rw < 0.0 && ww > 0.0) || rr - rw * rw / ww > d2) return std::numeric_limits<double>::infinity();
    const double disc = rw * rw - ww * (rr - d2);
    return disc >= 0.0 ? (-rw - std::sqrt(disc)) / ww : 0.0;
  };
  // Pairs anchor at their larger slot: every pair with a candidate is in the
  // list's tail, from the first pair anchored at c0.
  std::size_t tail = np;
  while (tail > 0 && pair_anchor(pl.i[tail - 1], pl.j[tail - 1]) >= c0) --tail;
  tail_steps_.resize(np - tail);  // each pair's steps_to_contact (0 for a pair with a grain that is not a candidate)
  for (std::size_t p = tail; p < np; ++p) {
    const std::uint32_t i = pl.i[p], j = pl.j[p];
    const double n = i < c0 || j < c0 ? 0.0 : steps_to_contact(i, j);
    tail_steps_[p - tail] = n;
    if (n < park.horizon) drop(i), drop(j);
  }
  for (bool changed = true; changed;) {  // the closure: a few passes over the tail
    changed = false;
    for (std::size_t p = tail; p < np; ++p) {
      const std::uint32_t i = pl.i[p], j = pl.j[p];
      if (kept(i) != kept(j) && (kept(i) || kept(j))) drop(i), drop(j), changed = true;
    }
  }
  double soonest = std::numeric_limits<double>::infinity();
  for (std::size_t p = tail; p < np; ++p)
    if (kept(pl.i[p]) && kept(pl.j[p])) soonest = std::min(soonest, tail_steps_[p - tail]);
  if (soonest < 9e18) park.steps_apart = std::max<std::int64_t>(1, std::int64_t(soonest) - 1);

  // The returned ones to the front: each one past the front swaps with a
  // parked one inside it, both in ascending order (deterministic).
  std::size_t returned = 0;
  for (std::uint8_t k : keep_parked_) returned += k == 0;
  const std::size_t front = c0 + returned;
  slot_map_.resize(na);
  for (std::size_t s = c0; s < na; ++s) slot_map_[s] = std::uint32_t(s);
  std::size_t lo = c0;
  for (std::size_t s = front; s < na; ++s) {
    if (keep_parked_[s - c0]) continue;
    while (keep_parked_[lo - c0] == 0) ++lo;  // a parked slot in the front (there are as many as returned ones behind it)
    ps.for_each_double_field([&](StaggeredArray& a) { std::swap(a[lo], a[s]); });
    std::swap(ps.id[lo], ps.id[s]);
    std::swap(ps.alive[lo], ps.alive[s]);
    slot_map_[lo] = std::uint32_t(s), slot_map_[s] = std::uint32_t(lo);
    std::swap(keep_parked_[lo - c0], keep_parked_[s - c0]);
    ++lo;
  }
  // The tail's pairs: those of parked grains dropped, the others' slots
  // mapped and put back in anchor order (stable: the search order within an anchor).
  auto map = [&](std::uint32_t s) { return s >= c0 ? slot_map_[s] : s; };
  // (std::sort of (anchor, index) keys: std::stable_sort allocates a buffer.)
  tail_keys_.clear();
  for (std::size_t p = tail; p < np; ++p) {
    const std::uint32_t i = map(pl.i[p]), j = map(pl.j[p]);
    if (i >= front && j >= front) continue;  // both parked
    pl.i[p] = i, pl.j[p] = j;
    tail_keys_.push_back(std::uint64_t(pair_anchor(i, j)) << 32 | std::uint32_t(p));
  }
  std::sort(tail_keys_.begin(), tail_keys_.end());
  anchor_count_.resize(2 * tail_keys_.size());  // scratch: the kept pairs' slots, in their new order
  for (std::size_t k = 0; k < tail_keys_.size(); ++k) {
    const std::uint32_t p = std::uint32_t(tail_keys_[k]);
    anchor_count_[2 * k] = pl.i[p], anchor_count_[2 * k + 1] = pl.j[p];
  }
  for (std::size_t k = 0; k < tail_keys_.size(); ++k)
    pl.i[tail + k] = anchor_count_[2 * k], pl.j[tail + k] = anchor_count_[2 * k + 1];
  const std::size_t kept_pairs = tail + tail_keys_.size();
  pl.i.resize(kept_pairs), pl.j.resize(kept_pairs);
  for (auto* v : {&pl.dtx, &pl.dty, &pl.dtz}) v->resize(kept_pairs);
  pl.force.resize(kept_pairs);
  pl.live.assign(kept_pairs, 1);
  pl.touch.resize(kept_pairs);
  ps.n_parked = na - front;
}

void Neighbours::build_incidences(const ParticleStore& ps, PairList& pl, int threads) {
  // Incidence CSR, each slot's entries ordered by partner id. Thread t counts
  // and fills the entries of its own pair range (a cursor per slot and
  // thread); the order within a slot is then the partner ids' whatever the
  // fill order, since a slot's partners are distinct.
  // Pairs join active slots only: the rigid tail's slots have no entries.
  const std::size_t n = ps.n_active(), np = pl.size();
  const int T = np >= 4096 ? std::max(1, threads) : 1;
  pl.inc_start.resize(ps.size() + 1);
  inc_cursor_.assign(std::size_t(T) * n, 0);
  pl.inc.resize(2 * np);
  inc_keys_.resize(2 * np);
  pl.inc_of_i.resize(np);
  pl.inc_of_j.resize(np);
  pl.inc_slot.resize(2 * np);
  const std::uint32_t* id = ps.id.data();
#pragma omp parallel num_threads(T) if (T > 1)
  {
    const std::size_t t = std::size_t(omp_get_thread_num()), nt = std::size_t(omp_get_num_threads());
    const std::size_t p0 = np * t / nt, p1 = np * (t + 1) / nt;
    std::uint32_t* cur = inc_cursor_.data() + t * n;
    for (std::size_t p = p0; p < p1; ++p) ++cur[pl.i[p]], ++cur[pl.j[p]];
#pragma omp barrier
#pragma omp single
    {
      // inc_start, and each thread's first entry of each slot: after the
      // entries of the threads before it.
      std::uint32_t e = 0;
      for (std::size_t s = 0; s < n; ++s) {
        pl.inc_start[s] = e;
        for (std::size_t k = 0; k < nt; ++k) {
          const std::uint32_t c = inc_cursor_[k * n + s];
          inc_cursor_[k * n + s] = e;
          e += c;
        }
      }
      std::fill(pl.inc_start.begin() + std::ptrdiff_t(n), pl.inc_start.end(), e);
    }
    // Each entry keyed by its partner's id in the high half, so that the sort
    // below compares keys in hand.
    for (std::size_t p = p0; p < p1; ++p) {
      const std::uint32_t i = pl.i[p], j = pl.j[p];
      inc_keys_[cur[i]++] = std::uint64_t(id[j]) << 32 | std::uint32_t(p) << 1;
      inc_keys_[cur[j]++] = std::uint64_t(id[i]) << 32 | (std::uint32_t(p) << 1 | 1u);
    }
#pragma omp barrier
    // Slots split by entries: their sorts and the scatter of their entries.
    auto first_slot = [&](std::size_t k) {
      if (k == 0) return std::size_t(0);
      if (k == nt) return n;
      const std::uint32_t target = std::uint32_t(std::uint64_t(2 * np) * k / nt);
      return std::size_t(std::upper_bound(pl.inc_start.begin(), pl.inc_start.begin() + std::ptrdiff_t(n), target) -
                         pl.inc_start.begin()) - 1;
    };
    const std::size_t s0 = first_slot(t), s1 = first_slot(t + 1);
    for (std::size_t s = s0; s < s1; ++s) {
      std::uint64_t* b = inc_keys_.data() + pl.inc_start[s];
      std::uint64_t* e = inc_keys_.data() + pl.inc_start[s + 1];
      std::fill(pl.inc_slot.begin() + pl.inc_start[s], pl.inc_slot.begin() + pl.inc_start[s + 1], std::uint32_t(s));
      sort_small(b, e);
    }
    for (std::size_t e = pl.inc_start[s0]; e < pl.inc_start[s1]; ++e) {
      const std::uint32_t v = std::uint32_t(inc_keys_[e]);
      pl.inc[e] = v;
      ((v & 1u) ? pl.inc_of_j : pl.inc_of_i)[v >> 1] = std::uint32_t(e);
    }
  }
}

}  // namespace granjet
