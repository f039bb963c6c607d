// Morton-sorted cell grid over the occupied region and the pair list with a
// skin (DESIGN.md step 1); contact history is carried across rebuilds by the
// grains' ids.
#pragma once
#include <cstddef>
#include <algorithm>
#include <cstdint>
#include <limits>
#include <vector>

#include "engine/particles.hpp"

namespace granjet {

/// The slot a pair is anchored at: the larger one (a grain's; walls hold the
/// low slots). The pair list is in anchor order, and a step's thread computes
/// the pairs anchored in its slot range (Simulation::plan_splits).
inline std::uint32_t pair_anchor(std::uint32_t i, std::uint32_t j) { return std::max(i, j); }

/// Candidate pairs within d + skin, each stored canonically (i the smaller
/// id), in anchor order (the larger slot; within an anchor, the Morton
/// cells' search order), never dependent on the thread count.
struct PairList {
  std::vector<std::uint32_t> i, j;           // slots
  std::vector<double> dtx, dty, dtz;         // tangential history delta_t (SPEC §3)
  std::vector<std::uint8_t> live;            // 0 once a partner has been removed
  std::vector<std::uint8_t> touch;           // r_ij < d at this step
  // Force on i and torque on i and on j at this step (valid where touch), one
  // cache line per pair: the contact pass writes and the gather reads all six.
  struct alignas(64) Force {
    double fx, fy, fz, tx, ty, tz;
  };
  std::vector<Force> force;
  std::vector<std::uint32_t> touching;       // touching pair indices, ascending
  // Incidences of each slot, ordered by partner id: the fixed-order gather.
  // Entry = pair index << 1 | (slot is j).
  std::vector<std::uint32_t> inc_start, inc;
  std::vector<std::uint32_t> inc_slot;       // the slot of each entry (the gather finds it without a scan)
  // Position in inc of each pair's entry for i and for j: a touching pair sets
  // these bits, and the gather walks only the set bits (DESIGN.md step 3).
  std::vector<std::uint32_t> inc_of_i, inc_of_j;

  std::size_t size() const { return i.size(); }
};

/// Builds and rebuilds the pair list. Owns every scratch buffer so that a
/// rebuild allocates nothing once the buffers have grown.
class Neighbours {
 public:
  Neighbours(double diameter, double skin) : d_(diameter), skin_(skin) {}

  /// Removes dead grains, sorts grains stably by (Morton code of their cell,
  /// id), rebuilds the grid over the occupied box and the pair list, carries
  /// history by ids and resets the reference positions. The rigid tail
  /// (ps.n_rigid slots) keeps its place and takes no part in the grid.
  /// `threads` > 1 splits the pair search and the per-pair and per-slot
  /// loops over that many OpenMP threads; the result does not depend on it.
  void rebuild(ParticleStore& ps, PairList& pl, int threads = 1) { rebuild(ps, pl, threads, nullptr); }

  /// run.rigid_jet's far grains in ballistic flight (Simulation::park_candidates).
  struct Parking {
    const std::uint8_t* candidates = nullptr;  // per active slot (null: none)
    double dt = 0;                             // the increments of their straight paths are ab2_drift_delta(v, dt)
    double d_min = 1;                          // d plus the margin for their round-off
    double horizon = 256;                      // steps (see settle_parked)
    /// Candidates nearer the axis than this are listed first: the pair search
    /// returns most of those within reach of the grains inside the park
    /// radius, and returned grains already in front need no swap.
    double front_radius = 0;
    /// Out: the fewest steps before two parked grains could come within d_min (max: never).
    std::int64_t steps_apart = std::numeric_limits<std::int64_t>::max();
  };
  /// With `park`, the candidates are searched like every grain, then those
  /// that settle_parked keeps are the ps.n_parked slots before the rigid
  /// tail, with no pair in pl.
  void rebuild(ParticleStore& ps, PairList& pl, int threads, Parking* park);

  /// The incidence lists of pl over the slots of ps (also after a restore).
  void build_incidences(const ParticleStore& ps, PairList& pl, int threads = 1);

  std::int64_t rebuilds() const { return rebuilds_; }
  std::int64_t cells() const { return n_cells_; }
  double skin() const { return skin_; }

 private:
  void sort_and_bin(ParticleStore& ps, int threads, const Parking* park);
  void settle_parked(ParticleStore& ps, PairList& pl, Parking& park);
  void sort_items();
  void build_pairs(const ParticleStore& ps, PairList& pl, int threads);
  std::uint32_t find_cell(std::uint64_t key) const;

  std::vector<std::uint32_t> anchor_count_;  // build_pairs: the counting sort by anchor slot
  std::vector<std::uint8_t> keep_parked_;     // settle_parked: per candidate slot
  std::vector<std::uint32_t> slot_map_, candidate_items_;
  std::vector<std::uint64_t> tail_keys_;
  std::vector<double> tail_steps_;
  double d_, skin_;
  std::int64_t rebuilds_ = 0, n_cells_ = 0;
  double origin_[3] = {0, 0, 0};
  std::uint32_t dims_[3] = {0, 0, 0};
  struct Item {
    std::uint64_t key;
    std::uint32_t id, slot;
  };
  std::vector<Item> items_, radix_items_;
  std::vector<std::size_t> part_;  // sort_and_bin: per-thread counts, then offsets
  std::vector<std::uint32_t> radix_count_;
  std::vector<std::uint32_t> order_;
  std::vector<std::uint64_t> inc_keys_;  // build_incidences: partner id << 32 | entry
  std::vector<std::uint32_t> inc_cursor_;  // build_incidences: per thread and slot
  std::vector<std::uint32_t> cell_slots_, cell_start_;
  std::vector<std::uint32_t> cell_range_;  // cell_start_ behind one empty cell (see sort_and_bin)
  std::vector<double> item_x_, item_y_, item_z_;  // the items' positions in cell order
  std::vector<std::uint32_t> item_id_;
  std::vector<std::uint64_t> cell_key_;
  std::vector<std::uint32_t> cell_cx_, cell_cy_, cell_cz_;
  std::vector<std::uint64_t> hash_keys_;
  std::vector<std::uint32_t> hash_vals_;
  // 1 + the cell of each grid position (0: empty) when the grid is small
  // enough to hold densely (most rebuilds: an index instead of a hash probe
  // per lookup); dense_used_ lists the entries set, in cell order (cell c's
  // position is dense_used_[c], which build_pairs offsets to its
  // neighbours), and clears them at the next rebuild.
  std::vector<std::uint32_t> dense_, dense_used_;
  struct alignas(64) ThreadPairs {
    std::vector<std::uint32_t> i, j;  // the first n entries are this thread's pairs
    std::size_t n = 0;
  };
  std::vector<ThreadPairs> thread_pairs_;
  bool use_dense_ = false;
  // History carried across a rebuild, keyed by (id_i << 32 | id_j).
  std::vector<std::uint64_t> hist_keys_;
  std::vector<double> hist_vals_;
  std::vector<std::uint64_t> hist_ids_;  // bit id: the id is in some carried history
};

}  // namespace granjet
