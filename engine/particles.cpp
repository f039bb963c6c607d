// SoA particle store (DESIGN.md: particle store).
#include "engine/particles.hpp"

#include <algorithm>
#include <array>

#include <omp.h>

namespace granjet {

void StaggeredArray::resize(std::size_t n) {
  size_ = n;
  buf_.resize(offset_ + n + 8 + spare_, 0.0);
}

void StaggeredArray::reserve_spare(std::size_t n) {
  if (n <= spare_) return;
  spare_ = n;
  buf_.resize(offset_ + size_ + 8 + spare_, 0.0);
}

ParticleStore::ParticleStore() {
  unsigned k = 0;
  for_each_double_field([&](StaggeredArray& a) { a = StaggeredArray(k++ * 5); });
}

const std::vector<const char*>& ParticleStore::double_field_names() {
  static const std::vector<const char*> names = {
      "x",        "y",        "z",        "vx",      "vy",      "vz",      "wx",      "wy",      "wz",
      "fx",       "fy",       "fz",       "tx",      "ty",      "tz",      "vx_prev", "vy_prev", "vz_prev",
      "ax_prev",  "ay_prev",  "az_prev",  "alx_prev", "aly_prev", "alz_prev", "x_ref", "y_ref",   "z_ref",
      "rigid_slack"};
  return names;
}

void ParticleStore::reserve_mirror_slots(std::size_t n) {
  for (StaggeredArray* a : {&vx, &vy, &vz, &wx, &wy, &wz}) a->reserve_spare(n);
}

void ParticleStore::resize(std::size_t n) {
  for_each_double_field([&](StaggeredArray& a) { a.resize(n); });
  id.resize(n);
  alive.resize(n, 1);
}

void ParticleStore::permute_grains(std::span<const std::uint32_t> order, std::size_t tail, int threads) {
  // Scratch buffers keep their capacity, so a rebuild allocates nothing once warm.
  const std::size_t m = order.size(), tail_from = size() - tail;
  std::array<StaggeredArray*, 32> fields{};  // no allocation in a rebuild
  std::size_t n_fields = 0;
  for_each_double_field([&](StaggeredArray& a) { fields.at(n_fields++) = &a; });
  threads = std::max(1, threads);
  if (scratch_.size() < std::size_t(threads)) scratch_.resize(std::size_t(threads));
  const std::int64_t nf = std::int64_t(n_fields);
  // The tail moves down by the grains dropped. Only its positions and their
  // references vary along it (the rigid jet's lattice state, see the
  // header): every other field needs only the slots that were not tail
  // before, [n_wall + m, tail_from), set to the tail's value. The whole
  // tail's 29 fields were ~2 MB of copies per rebuild early in a run.
  const auto varies = [this](const StaggeredArray* a) {
    return a == &x || a == &y || a == &z || a == &x_ref || a == &y_ref || a == &z_ref || a == &rigid_slack;
  };
  const std::size_t tail_to = n_wall + m;
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (std::int64_t f = 0; f < nf; ++f) {
    std::vector<double>& scratch = scratch_[std::size_t(omp_get_thread_num())];
    scratch.resize(m);
    StaggeredArray& a = *fields[std::size_t(f)];
    double* g = a.data() + n_wall;
    for (std::size_t k = 0; k < m; ++k) scratch[k] = g[order[k]];
    std::copy(scratch.begin(), scratch.end(), g);
    if (tail > 0 && tail_to != tail_from) {
      if (varies(&a))
        std::copy(a.data() + tail_from, a.data() + tail_from + tail, a.data() + tail_to);
      else
        std::fill(a.data() + tail_to, a.data() + std::min(tail_from, tail_to + tail), a.data()[tail_from]);
    }
    a.resize(n_wall + m + tail);
  }
  scratch_id_.resize(m);
  scratch_alive_.resize(m);
  for (std::size_t k = 0; k < m; ++k) {
    scratch_id_[k] = id[n_wall + order[k]];
    scratch_alive_[k] = alive[n_wall + order[k]];
  }
  std::copy(scratch_id_.begin(), scratch_id_.end(), id.begin() + std::ptrdiff_t(n_wall));
  std::copy(scratch_alive_.begin(), scratch_alive_.end(), alive.begin() + std::ptrdiff_t(n_wall));
  if (tail > 0 && tail_to != tail_from) {
    std::copy(id.begin() + std::ptrdiff_t(tail_from), id.end(), id.begin() + std::ptrdiff_t(tail_to));
    std::copy(alive.begin() + std::ptrdiff_t(tail_from), alive.end(), alive.begin() + std::ptrdiff_t(tail_to));
  }
  id.resize(n_wall + m + tail);
  alive.resize(n_wall + m + tail);
}

}  // namespace granjet
