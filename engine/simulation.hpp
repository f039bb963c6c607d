// The state and the step loop (DESIGN.md, data flow of one step). Owns all
// OpenMP parallelism of a run.
#pragma once
#include <algorithm>
#include <array>
#include <cstdint>
#include <functional>
#include <limits>
#include <vector>

#include "engine/config.hpp"
#include "engine/derived.hpp"
#include "engine/kernel_path.hpp"
#include "engine/neighbours.hpp"
#include "engine/particles.hpp"
#include "engine/spin_barrier.hpp"
#include "engine/target.hpp"
#include "kernels/bonds.hpp"
#include "kernels/contact.hpp"
#include "kernels/simd.hpp"

namespace granjet {

/// Grains to start from instead of a jet (--initial), ids kept.
struct InitialGrains {
  std::vector<std::uint32_t> id;
  std::vector<std::array<double, 3>> x, v, w;
  double t = 0;
};

/// One removed grain (SPEC §7): when, who, where, how fast.
struct Removal {
  double t;
  std::uint32_t id;
  std::array<double, 3> x, v;
};

class Simulation {
 public:
  /// Builds the jet (or takes `initial`) and the target.
  Simulation(const Config& cfg, const Derived& derived, const InitialGrains* initial = nullptr);

  /// Called after the forces and before the AB2 update (step 5 of DESIGN.md),
  /// when x, v and the pair forces are all at the same time level: at every
  /// step, or only at the global steps `when` accepts and at every step where
  /// the blow-up pre-check suspects a fault (blowup_suspect()). A step without
  /// an observer call fuses the gather into the AB2 pass and needs no
  /// barrier or serial section for it (the results are bitwise the same).
  using Observer = std::function<void(const Simulation&)>;
  using StepFilter = std::function<bool(std::int64_t global_step)>;
  void set_observer(Observer obs, StepFilter when = {}) {
    observer_ = std::move(obs);
    observe_when_ = std::move(when);
  }
  /// True inside the observer when this step's contact pass saw a touching
  /// pair or wall particle that check_blowup (engine/blowup.hpp) could
  /// reject: a non-finite force or torque, an overlap above the limit, a
  /// speed above it (or NaN). A superset of its failures, evaluated with the
  /// same expressions, so skipping the check when this is false loses nothing.
  bool blowup_suspect() const { return suspect_; }

  void step();

  // State, read-only.
  double time() const { return derived_.t_start + double(step_) * derived_.contact.dt; }
  std::int64_t step_index() const { return step_; }        // steps since t_start
  std::int64_t global_step() const { return step0_ + step_; }  // steps since t = 0
  std::int64_t grains_in_run() const { return grains_alive_; }
  std::int64_t grains_total() const { return grains_total_; }
  /// The particles as of this step (the deferred drifts of the parked slots
  /// and of the rigid tail are applied first: catch_up_deferred).
  const ParticleStore& particles() const {
    catch_up_deferred();
    return ps_;
  }
  std::int64_t wall_particles() const { return std::int64_t(ps_.n_wall); }
  const PairList& pairs() const { return pl_; }
  const TargetLayout& target() const { return target_; }
  const std::vector<Removal>& removals() const { return removals_; }
  const Derived& derived() const { return derived_; }
  const Config& config() const { return cfg_; }
  const Neighbours& neighbours() const { return nb_; }
  KernelPath kernel() const { return kernel_; }
  bool done() const { return step_ >= derived_.steps || grains_alive_ == 0; }

  // Observables at the current force time level (valid inside the observer).
  std::int64_t contacts() const { return std::int64_t(pl_.touching.size()); }
  /// z force the grains exert on the wall particles (sum over grain-wall contacts).
  double target_force_z() const;
  /// Kinetic energy of the grains, translational plus rotational.
  double kinetic_energy() const;
  /// Total z momentum of the grains in the run.
  double grain_momentum_z() const;

  /// Grains held in the rigid upstream jet (run.rigid_jet), in ps's last slots.
  std::int64_t rigid_grains() const { return std::int64_t(ps_.n_rigid); }
  /// Slots the step integrates: wall particles and active grains (parked ones included).
  std::int64_t active_particles() const { return std::int64_t(ps_.n_active()); }
  /// Far grains parked in ballistic flight (run.rigid_jet; park_candidates).
  std::int64_t parked_grains() const { return std::int64_t(ps_.n_parked); }
  /// The radius beyond which outgoing grains may be parked.
  double park_radius() const { return park_radius_; }
  /// Releases every rigid grain into the simulation and returns every parked
  /// one, at a rebuild before the next step (the dynamics do not change).
  /// Later rebuilds still park far grains unless set_parking(false).
  void release_all_rigid();
  /// run.rigid_jet's parking of far grains at the rebuilds from here on
  /// (benchmarks of a run that simulates every grain switch it off).
  void set_parking(bool on) { parking_ = on; }
  /// Wall seconds per thread in each phase of the steps since timing was
  /// switched on (GRANJET_PHASE_TIMES=1 in the environment, or here), and the
  /// items each handled: for profiling where a step's time goes on 1 and 2
  /// threads (perf/STEP.md). Off, it costs one branch per step.
  struct alignas(64) PhaseTimes {
    double contacts = 0;   // contact pass, bonds and wall checks of the thread's ranges
    double barrier = 0;    // waiting for the other threads after it
    double integrate = 0;  // gather + AB2 + checks (and the observer, on recording steps)
    double rebuild = 0;    // rebuilds (thread 0, before the parallel region)
    double pairs = 0, touching = 0, slots = 0;
    std::int64_t steps = 0;
  };
  void set_phase_timing(bool on) {
    phase_timing_ = on;
    phases_.assign(phases_.size(), PhaseTimes{});
  }
  const std::vector<PhaseTimes>& phase_times() const { return phases_; }
  /// A step runs on min(threads, active slots / n) threads (default 1,000;
  /// also the environment's GRANJET_MIN_SLOTS_PER_THREAD): 1 uses every thread.
  void set_min_slots_per_thread(std::int64_t n) { min_slots_per_thread_ = std::size_t(std::max<std::int64_t>(1, n)); }
  /// At most this many threads per step from now on (engine/thread_governor.hpp);
  /// the results do not depend on it.
  void set_thread_limit(int n) { thread_limit_ = std::max(1, n); }
  /// The threads a step would take without the limit: OpenMP's maximum, or
  /// fewer when there are fewer than min_slots_per_thread active slots per thread.
  int threads_for_work() const;
  /// The threads the last step ran on.
  int last_step_threads() const { return int(threads_in_step_); }
  /// Slots of the current thread plan whose copies the other threads' contact
  /// passes read (plan_mirrors; 0 on one thread).
  std::size_t mirrored_slots() const { return mirror_slot_.size(); }
  /// Tests: on 2 threads, cut the contact phase's slots at fraction `contact`
  /// of the active slots and the gather + AB2 phase's at `integrate`,
  /// instead of the measured plan (negative: the plan). The run must not
  /// change.
  void set_thread_cuts_for_tests(double contact, double integrate) {
    test_cut_c_ = contact, test_cut_a_ = integrate;
    split_threads_ = 0;
  }
  /// Tests: on, the rebuild criterion measures displacements in the lab
  /// (ReferenceDrift u = 0), as before the drift frame. The run must not change.
  void set_lab_frame_rebuilds_for_tests(bool on) {
    lab_frame_rebuilds_ = on;
    if (on) drift_.u = {0.0, 0.0, 0.0};  // also for the constructor's list
    rebuild_known_ = false;
  }
  /// Tests: off, every grain slot takes the full AB2 update, also in free
  /// flight (kernels::ab2_grain_slots). The run must not change.
  void set_free_flight_ab2_for_tests(bool on) { free_flight_ab2_ = on; }
  /// Tests: off, the parked slots take every step (no deferred drift,
  /// parked_window). The run must not change.
  void set_deferred_drift_for_tests(bool on) { deferred_drift_ = on; }
  /// Steps the parked slots skipped so far (their deferred drift).
  std::int64_t parked_steps_deferred() const { return parked_steps_deferred_; }

  // Mutable access for tests and checkpoints (invalidates the cached
  // rebuild decision: the next step recomputes it from the state).
  ParticleStore& particles_mut() {
    catch_up_deferred();
    parked_skip_until_ = kNoParkedSkip;  // the window assumed the rebuild's state
    rebuild_known_ = xyz4_valid_ = wall_fz_valid_ = tail_r2_valid_ = force_history_valid_ = false;
    return ps_;
  }
  PairList& pairs_mut() {
    rebuild_known_ = wall_fz_valid_ = force_history_valid_ = false;
    ++pairs_epoch_;
    return pl_;
  }
  std::vector<Removal>& removals_mut() { return removals_; }
  /// After a checkpoint was read into particles_mut()/pairs_mut().
  void restore_counters(std::int64_t step, bool first_step, std::int64_t grains_alive);
  /// The frame in which the rebuild criterion measures displacements. A
  /// pair outside d + skin at a rebuild is still apart while every slot's
  /// displacement differs from one common vector c by at most skin/2 (the
  /// triangle inequality: |d_i - d_j| <= |d_i - c| + |d_j - c|), whatever c
  /// is. The lab's c = 0 lets the fastest grains (the column falling at
  /// ~u0) force a rebuild every ~66 steps; c = u (n - step) dt, with u the
  /// centre of the box of the active slots' velocities at the rebuild,
  /// makes the same test pass for longer (perf/STEP.md, eleventh session).
  struct ReferenceDrift {
    std::array<double, 3> u{};  // u0
    std::int64_t step = 0;      // step_index() of the rebuild
  };
  const ReferenceDrift& reference_drift() const { return drift_; }
  /// After a checkpoint (before restore_counters: both drop the cached rebuild decision).
  void restore_reference_drift(const ReferenceDrift& d) {
    drift_ = d;
    rebuild_known_ = false;
  }
  bool first_step_pending() const { return first_step_; }
  /// The step by which a rebuild is due for two parked grains closing in
  /// (Neighbours::settle_parked); a checkpoint keeps it.
  std::int64_t park_deadline() const { return park_deadline_; }
  void restore_park_deadline(std::int64_t step) {
    park_deadline_ = step;
    rebuild_known_ = false;
  }
  /// Recomputes the incidence lists of the current pair list (after a restore).
  void rebuild_incidences();

 private:
  struct alignas(64) ThreadScratch {
    std::vector<std::uint32_t> touching;   // this thread's touching pairs, ascending
    std::vector<double> wall_fz;           // fz of its grain-wall pairs among them, in that order
    std::vector<std::uint64_t> bits;       // its touching incidences (bit e of inc)
    std::int64_t bits_epoch = -1;          // the pair list the bits and `touching` belong to
    std::vector<std::uint32_t> leaving_slots;  // the grains that left the domain this step
    kernels::AlignedVector<double> force;  // a chunk's forces and torques (6 x kChunk), in L1
    std::int64_t leaving = 0;              // grains that left the domain this step
    double meas_c = 0, meas_a = 0;         // seconds in the two phases since the last plan_splits
    std::int64_t meas_n = 0;               // over this many steps (without an observer)
    bool moved = false;                    // a rebuild is due
    bool suspect = false;                  // the blow-up pre-check fired in this thread's ranges
  };
  void rebuild();
  void plan_splits(int T);
  void collect_touching(std::size_t nt);
  void release_rigid(int threads);
  void set_rigid_slack(int threads);
  const std::uint8_t* park_candidates(int threads);
  bool free_flight_state(std::size_t s) const;
  bool lattice_state(std::size_t s) const;
  double rigid_radius2();
  double rigid_reach() const;
  bool rigid_front_near_floor() const;
  bool rebuild_due_serial() const;
  std::array<double, 3> drift_offset(std::int64_t step) const;  // c at positions of step `step`
  void set_reference_drift(int threads);
  int step_threads() const;
  template <class B> void run_step();
  template <class T>
  void contact_pass(ThreadScratch& sc, std::size_t begin, std::size_t end, const std::uint32_t* pi,
                    const std::uint32_t* pj);
  void plan_mirrors(int T);
  void fill_mirrors(std::size_t begin, std::size_t end);
  template <class T> void bond_pass(std::size_t begin, std::size_t end);
  // Forces and torques of the slots [begin, end): f[k][s - begin] for fx, fy,
  // fz, tx, ty, tz; ps_'s own fields or a chunk buffer.
  using SlotForces = std::array<double*, 6>;
  SlotForces store_forces(std::size_t begin);
  template <class B> void gather(std::size_t begin, std::size_t end, std::size_t nt, const SlotForces& f);
  template <class B>
  void integrate(ThreadScratch& sc, std::size_t begin, std::size_t end, double dz_rigid, const SlotForces& f);
  template <class B>
  void integrate_parked(ThreadScratch& sc, std::size_t begin, std::size_t end, double dz_rigid, bool near_only);
  template <class B>
  void end_of_step_checks(ThreadScratch& sc, std::size_t begin, std::size_t end, double dz_rigid,
                          const std::uint32_t* list = nullptr);
  void first_step_history(std::size_t begin, std::size_t end, const SlotForces& f);
  template <class B> void wall_precheck(ThreadScratch& sc, std::size_t begin, std::size_t end) const;
  void remove_grains();
  void refresh_xyz4(int threads = 1);
  std::int64_t parked_window();
  void catch_up_deferred() const;

  Config cfg_;
  Derived derived_;
  kernels::ContactParams cp_;
  kernels::BondParams bp_;
  KernelPath kernel_;
  ParticleStore ps_;
  // The active slots' positions packed (kernels::store_xyz4) for the touch
  // test: written by the AB2 pass of every step, refreshed whole after a
  // rebuild or a mutation.
  kernels::AlignedVector<double> xyz4_;
  bool xyz4_valid_ = false;
  // Per active slot, its forces over the last three steps (kernels::
  // force_history_next): the gather sets bit 0, and AB2 takes the free-flight
  // path where a block's are all zero. Reset whenever the slots may have moved.
  std::vector<std::uint8_t> force_history_;
  bool force_history_valid_ = false;
  bool free_flight_ab2_ = true;  // set_free_flight_ab2_for_tests
  bool lab_frame_rebuilds_ = false;  // set_lab_frame_rebuilds_for_tests
  std::vector<double> tail_r2_back_;  // rigid_radius2: max x^2 + y^2 over the tail's last m slots
  bool tail_r2_valid_ = false;
  PairList pl_;
  Neighbours nb_;
  TargetLayout target_;
  std::vector<std::array<double, 3>> wall_r0_;
  std::vector<double> wall_x0_, wall_y0_, wall_z0_;  // the same sites in SoA, for the SIMD tether
  std::vector<Removal> removals_;
  std::vector<std::uint32_t> leaving_;  // remove_grains: this step's leaving slots
  std::vector<ThreadScratch> scratch_;
  bool phase_timing_ = false;
  std::vector<PhaseTimes> phases_;
  // Per-thread ranges (plan_splits): the contact phase's anchor slots, pairs
  // and bonds; the gather + AB2 phase's slots.
  std::vector<std::size_t> split_anchor_, split_pairs_, split_bonds_, split_slots_;
  bool bonds_by_wall_ = false;  // bond_i_ ascending: a thread's bonds are those of its walls
  std::vector<double> cost_c_, cost_a_;        // each slot's estimated work in the two phases
  std::vector<std::uint32_t> anchored_;  // plan_splits: pairs anchored at each slot
  double test_cut_c_ = -1, test_cut_a_ = -1;  // set_thread_cuts_for_tests
  SpinBarrier step_barrier_;  // the barriers inside a step's parallel region
  std::vector<double> rate_c_, rate_a_;        // per thread: measured time per unit of estimate
  std::vector<double> planned_c_, planned_a_;  // per thread: the estimate of its range
  int rate_threads_ = 0;                                 // the T the rates were measured for
  int split_threads_ = 0;                                // the T they were planned for; 0: replan
  // Mirror slots (plan_mirrors): copies, after the slots, of the slots one
  // thread integrates and another's contact pass reads, written by their
  // owner at the end of each step; the pair ends as that contact pass reads them.
  std::vector<std::uint32_t> mirror_slot_;    // the mirrored slots, ascending
  std::vector<std::size_t> mirror_begin_;     // per thread: its first entry of mirror_slot_
  std::vector<std::uint32_t> mirror_i_, mirror_j_;  // per pair: i and j, or their mirrors
  std::vector<std::uint32_t> mirror_of_;      // plan_mirrors' scratch: per slot, its mirror + 1
  std::vector<std::uint8_t> owner_;           // plan_mirrors' scratch: per slot, its thread
  std::int64_t mirror_epoch_ = -1;            // the pairs_epoch_ of the plan
  bool mirrors_valid_ = false;                // the copies hold the slots' values
  std::vector<double> bfx_, bfy_, bfz_;                 // bond forces on the first wall of each bond
  std::vector<std::uint32_t> bond_i_, bond_j_;
  std::vector<std::uint32_t> wall_bond_start_, wall_bond_;  // per wall: bond << 1 | (wall is second)
  Observer observer_;
  StepFilter observe_when_;
  double blowup_r2_min_ = -1.0, blowup_v2_max_ = 0.0;  // check_blowup's limits, squared
  bool suspect_ = false;
  ReferenceDrift drift_;
  std::int64_t step_ = 0, step0_ = 0;
  std::int64_t grains_alive_ = 0, grains_total_ = 0;
  std::size_t threads_in_step_ = 1;
  std::size_t min_slots_per_thread_ = 1000;
  int thread_limit_ = std::numeric_limits<int>::max();  // set_thread_limit
  bool first_step_ = true;
  std::int64_t pairs_epoch_ = 0;    // changes whenever pl_ may have changed its layout
  bool rigid_jet_ = false;          // run.rigid_jet with a built jet
  // run.rigid_jet's parking: the candidates' flags handed to the rebuild.
  bool parking_ = false;
  double park_radius_ = 0;
  std::vector<std::uint8_t> park_;
  std::int64_t park_deadline_ = std::numeric_limits<std::int64_t>::max();  // step_index()
  // The parked slots' deferred drift. A step with step_ < parked_skip_until_
  // leaves them alone but for the few near ones: from the rebuild's state
  // the others' checks cannot fire before (parked_window), and nothing else
  // reads them during a step. They then lag parked_behind_ free-flight
  // increments, which catch_up_deferred applies (the same adds, in the same
  // order) before anyone reads them: particles(), a rebuild, the end of the
  // window. Mutable: a read through a const Simulation catches up what is
  // logically already its state.
  static constexpr std::int64_t kNoParkedSkip = std::numeric_limits<std::int64_t>::min();
  std::int64_t parked_skip_until_ = kNoParkedSkip;
  mutable std::int64_t parked_behind_ = 0;
  // The rigid tail's drift, deferred likewise: the front slot n_active()
  // drifts at every step (the rigid slack's dz_rigid, rigid_front_near_floor
  // and the analyser's layer test read it), the others lag rigid_behind_
  // steps. Nothing reads them but a rebuild's release and particles().
  mutable std::int64_t rigid_behind_ = 0;
  std::int64_t parked_steps_deferred_ = 0;
  bool deferred_drift_ = true;  // set_deferred_drift_for_tests
  std::vector<std::uint32_t> parked_near_;  // the window's parked slots that take every step, ascending
  std::vector<double> parked_k_, parked_k_sorted_;  // parked_window's scratch: each slot's K_s
  mutable std::vector<double> parked_near_x_;  // catch_up_deferred's scratch
  bool rebuild_pending_ = false;    // decided at the end of the previous step
  bool rebuild_known_ = false;      // false: decide from the state (after a restore or mutation)
  bool wall_fz_valid_ = false;      // the scratch lists hold this step's grain-wall forces
};

}  // namespace granjet
