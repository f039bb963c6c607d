// Structure-of-arrays particle store with stable ids (DESIGN.md). Slots
// [0, n_wall) hold the target's wall particles, which never move in memory;
// slots [n_wall, n_active()) hold grains, reordered in Morton order at
// rebuilds, then the n_parked far grains in ballistic flight (run.rigid_jet,
// Neighbours::settle_parked); the last n_rigid slots hold the rigid upstream
// jet (run.rigid_jet), in release order (ascending z), every field valid.
#pragma once
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace granjet {

/// A double array whose start is staggered inside its 4 KiB page, so that
/// SoA fields do not alias in the cache (MACHINE.md: 3-4x on a plain AB2 loop).
class StaggeredArray {
 public:
  explicit StaggeredArray(unsigned stagger_index = 0) : offset_(8 * (stagger_index % 64) + 8) {}
  void resize(std::size_t n);
  /// Room for at least `n` doubles from data()[size() + 8] on, kept across
  /// resizes (Simulation's mirror slots; their values are the caller's).
  void reserve_spare(std::size_t n);
  std::size_t size() const { return size_; }
  double* data() { return buf_.data() + offset_; }
  const double* data() const { return buf_.data() + offset_; }
  double& operator[](std::size_t i) { return data()[i]; }
  double operator[](std::size_t i) const { return data()[i]; }

 private:
  std::size_t offset_;
  std::size_t size_ = 0;
  std::size_t spare_ = 0;
  std::vector<double> buf_;
};

struct ParticleStore {
  ParticleStore();
  // Per-particle fields; for_each_double_field lists them once so permute,
  // checkpoint and output cannot forget one.
  StaggeredArray x, y, z, vx, vy, vz, wx, wy, wz;
  StaggeredArray fx, fy, fz, tx, ty, tz;                   // force and torque of this step
  StaggeredArray vx_prev, vy_prev, vz_prev;                // AB2 history (SPEC §4)
  StaggeredArray ax_prev, ay_prev, az_prev;
  StaggeredArray alx_prev, aly_prev, alz_prev;
  StaggeredArray x_ref, y_ref, z_ref;                      // positions at the last rebuild
  // How far (d) this slot may move relative to the rigid jet before a rebuild
  // is due (set at each rebuild; < 0: a lattice grain next to the rigid jet,
  // due as soon as it leaves rigid free flight). Unused without rigid grains.
  StaggeredArray rigid_slack;
  std::vector<std::uint32_t> id;
  std::vector<std::uint8_t> alive;                          // 0 once a grain is removed
  std::size_t n_wall = 0;
  /// The last n_rigid slots: grains of the untouched jet in rigid free flight
  /// at (0, 0, -u0), w = 0, force-free; only z changes, by the same AB2
  /// increment as any grain in free flight (bitwise).
  std::size_t n_rigid = 0;
  /// The n_parked slots before the rigid tail: far grains in ballistic flight
  /// (run.rigid_jet): no partner can reach them before the next rebuild, so
  /// they are out of the grid and the pair list and take the free-flight AB2
  /// update alone. Every field valid; 0 when the rebuild has not parked any.
  std::size_t n_parked = 0;

  std::size_t size() const { return id.size(); }
  std::size_t n_grain_slots() const { return size() - n_wall; }
  std::size_t n_active() const { return size() - n_rigid; }
  /// The slots with contacts to compute: walls and grains, not parked, not rigid.
  std::size_t n_simulated() const { return n_active() - n_parked; }
  void resize(std::size_t n);
  /// Room for `n` mirror slots after the slots of the contact kernel's
  /// inputs v and w, at indices size() + 8 on (Simulation::plan_mirrors).
  void reserve_mirror_slots(std::size_t n);
  std::size_t mirror_base() const { return size() + 8; }

  template <class F> void for_each_double_field(F&& f) {
    StaggeredArray* all[] = {&x,       &y,       &z,       &vx,       &vy,       &vz,       &wx,
                             &wy,      &wz,      &fx,      &fy,       &fz,       &tx,       &ty,
                             &tz,      &vx_prev, &vy_prev, &vz_prev,  &ax_prev,  &ay_prev,  &az_prev,
                             &alx_prev, &aly_prev, &alz_prev, &x_ref,  &y_ref,    &z_ref,
                             &rigid_slack};
    for (auto* a : all) f(*a);
  }
  template <class F> void for_each_double_field(F&& f) const {
    const_cast<ParticleStore*>(this)->for_each_double_field([&](const StaggeredArray& a) { f(a); });
  }
  /// Names of the fields a checkpoint stores, in for_each_double_field order.
  static const std::vector<const char*>& double_field_names();

  /// Applies a permutation of grain slots: new slot n_wall + k takes old
  /// slot n_wall + order[k]; order may be shorter than n_grain_slots()
  /// (compaction). The last `tail` slots are kept, in order, after them;
  /// they must agree in every field but x, y, z, x_ref, y_ref, z_ref and
  /// rigid_slack (the rigid jet's lattice state: n_rigid), which alone move
  /// with them.
  /// `threads` > 1 permutes that many fields at once (OpenMP).
  void permute_grains(std::span<const std::uint32_t> order, std::size_t tail = 0, int threads = 1);

 private:
  std::vector<std::vector<double>> scratch_;  // one per thread
  std::vector<std::uint32_t> scratch_id_;
  std::vector<std::uint8_t> scratch_alive_;
};

}  // namespace granjet
