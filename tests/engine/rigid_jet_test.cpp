// run.rigid_jet (SPEC §6, §11): the untouched upstream jet held as a rigid
// block and released before anything could reach it gives the same run as
// simulating every grain: the dynamics bitwise (only sums whose order follows
// the memory order differ, in their last bits), the tables within errors.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <string>
#include <tuple>
#include <vector>

#include "engine/config.hpp"
#include "engine/derived.hpp"
#include "engine/io_hdf5.hpp"
#include "engine/simulation.hpp"
#include "tests/scenes/scenes.hpp"

namespace granjet {
namespace {

namespace fs = std::filesystem;

Config small_jet(bool rigid, const std::vector<std::string>& extra = {}) {
  ConfigBuilder b;
  b.preset("rheology");
  for (const char* s : {"jet.grains=2000", "jet.diameter=8", "target.diameter=12", "run.t_max=30"}) b.set(s);
  b.set(std::string("run.rigid_jet=") + (rigid ? "true" : "false"));
  for (const auto& s : extra) b.set(s);
  return b.resolve();
}

struct GrainState {
  std::array<double, 9> xvw;
};

// Every live grain's x, v, w by id.
std::map<std::uint32_t, GrainState> by_id(const Simulation& sim) {
  std::map<std::uint32_t, GrainState> m;
  const auto& ps = sim.particles();
  for (std::size_t s = ps.n_wall; s < ps.size(); ++s)
    if (ps.alive[s])
      m[ps.id[s]] = {{ps.x[s], ps.y[s], ps.z[s], ps.vx[s], ps.vy[s], ps.vz[s], ps.wx[s], ps.wy[s], ps.wz[s]}};
  return m;
}

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

void expect_same_grains(const Simulation& a, const Simulation& b, const std::string& when) {
  const auto ma = by_id(a), mb = by_id(b);
  ASSERT_EQ(ma.size(), mb.size()) << when;
  std::size_t diff = 0;
  for (const auto& [id, s] : ma) {
    const auto it = mb.find(id);
    ASSERT_NE(it, mb.end()) << when << ": grain " << id;
    for (int c = 0; c < 9; ++c) diff += !same_bits(s.xvw[std::size_t(c)], it->second.xvw[std::size_t(c)]);
  }
  EXPECT_EQ(diff, 0u) << when << ": components of x, v, w that differ";
}

std::vector<std::tuple<double, std::uint32_t, double, double, double>> removals(const Simulation& sim) {
  std::vector<std::tuple<double, std::uint32_t, double, double, double>> r;
  for (const auto& e : sim.removals()) r.emplace_back(e.t, e.id, e.x[0], e.v[0], e.v[2]);
  std::sort(r.begin(), r.end());
  return r;
}

}  // namespace

TEST(RigidJet, DynamicsAreBitwiseThoseOfSimulatingEveryGrain) {
  scenes::ThreadCount one(1);
  const Config cf = small_jet(false), cr = small_jet(true);
  Simulation full(cf, derive(cf)), rigid(cr, derive(cr));
  ASSERT_EQ(rigid.grains_in_run(), full.grains_in_run());
  EXPECT_GT(rigid.rigid_grains(), 1900) << "the whole jet starts rigid (z_start = 1.5 d is out of reach)";
  EXPECT_EQ(full.rigid_grains(), 0);
  std::int64_t min_active = rigid.active_particles(), max_rigid_seen = rigid.rigid_grains(), max_parked = 0;
  bool released = false;
  while (!full.done()) {
    full.step();
    rigid.step();
    max_parked = std::max(max_parked, rigid.parked_grains());
    ASSERT_EQ(full.parked_grains(), 0) << "parking goes with run.rigid_jet";
    ASSERT_EQ(rigid.grains_in_run(), full.grains_in_run()) << "t = " << full.time();
    ASSERT_EQ(rigid.contacts(), full.contacts()) << "t = " << full.time();
    if (!released && rigid.rigid_grains() < max_rigid_seen) {
      released = true;
      expect_same_grains(full, rigid, "at the first release, t = " + std::to_string(full.time()));
    }
    if (full.step_index() % 2500 == 0) expect_same_grains(full, rigid, "t = " + std::to_string(full.time()));
    min_active = std::min(min_active, rigid.active_particles());
  }
  EXPECT_TRUE(released);
  EXPECT_EQ(rigid.done(), true);
  expect_same_grains(full, rigid, "at the end");
  EXPECT_EQ(removals(full), removals(rigid));
  EXPECT_GT(full.removals().size(), 0u);
  // The point of it: most grains were never stepped, and far ejecta were parked.
  EXPECT_LT(min_active, full.active_particles() / 4);
  EXPECT_GT(max_parked, 100) << "outgoing ejecta beyond " << rigid.park_radius();
}

// The parked slots' deferred drift (Simulation::parked_window): within the
// window the far ones wait, and catch up before anyone reads them. Against
// the same run with every parked slot stepped: the rebuilds at the same
// steps (a window that misses the rebuild criterion of a parked grain, the
// fastest ones against the reference drift, ends late), the removals at the
// same steps with the same records (one that misses R_out), and the grains
// bitwise the same whenever they are read, mid-window too (particles() and
// the observer catch up; the near ones are not advanced twice).
TEST(RigidJet, DeferredDriftOfParkedGrainsChangesNothing) {
  scenes::ThreadCount one(1);
  const Config c = small_jet(true, {"run.t_max=60"});
  Simulation lazy(c, derive(c)), every(c, derive(c));
  every.set_deferred_drift_for_tests(false);
  std::int64_t observed = 0;
  std::map<std::uint32_t, GrainState> seen_lazy, seen_every;
  lazy.set_observer([&](const Simulation& s) { seen_lazy = by_id(s), ++observed; },
                    [](std::int64_t step) { return step % 37 == 0; });
  every.set_observer([&](const Simulation& s) { seen_every = by_id(s); }, [](std::int64_t step) { return step % 37 == 0; });
  std::int64_t max_parked = 0, checks = 0;
  while (!every.done()) {
    lazy.step();
    every.step();
    ASSERT_EQ(lazy.neighbours().rebuilds(), every.neighbours().rebuilds()) << "t = " << every.time();
    ASSERT_EQ(lazy.grains_in_run(), every.grains_in_run()) << "t = " << every.time();
    ASSERT_EQ(lazy.parked_grains(), every.parked_grains()) << "t = " << every.time();
    max_parked = std::max(max_parked, lazy.parked_grains());
    if (lazy.step_index() % 37 == 1) {
      ASSERT_EQ(seen_lazy.size(), seen_every.size());
      std::size_t diff = 0;
      for (const auto& [id, st] : seen_lazy)
        for (int k = 0; k < 9; ++k) diff += !same_bits(st.xvw[std::size_t(k)], seen_every.at(id).xvw[std::size_t(k)]);
      ASSERT_EQ(diff, 0u) << "what the observer read at t = " << every.time();
    }
    if (lazy.step_index() % 1001 == 0) expect_same_grains(lazy, every, "t = " + std::to_string(every.time())), ++checks;
  }
  expect_same_grains(lazy, every, "at the end");
  EXPECT_EQ(removals(lazy), removals(every));
  EXPECT_GT(every.removals().size(), 100u) << "grains crossed R_out";
  EXPECT_GT(max_parked, 300);
  EXPECT_GT(observed, 500);
  EXPECT_EQ(every.parked_steps_deferred(), 0);
  // Most steps left the far parked grains alone.
  EXPECT_GT(lazy.parked_steps_deferred(), lazy.step_index() / 2);
}

// Far grains on paths that meet (Simulation::park_candidates, Neighbours::settle_parked): each pair must
// be back in the simulation before it touches, whoever parked it, a pair
// flying side by side stays parked, and a grain that had a force at the last
// steps is not parked. The run is bitwise the one that parks
// nothing (a missed contact changes it: the pairs below collide head-on).
TEST(RigidJet, ParkedGrainsReturnBeforeAnyContactAndTheRunDoesNotChange) {
  scenes::ThreadCount one(1);
  InitialGrains g;
  auto add = [&](std::array<double, 3> x, std::array<double, 3> v) {
    g.id.push_back(std::uint32_t(g.id.size()));
    g.x.push_back(x), g.v.push_back(v), g.w.push_back({0.0, 0.0, 0.0});
  };
  add({18.0, -1.6, 3.0}, {0.5, 0.12, 0.0});  // 0, 1: both parked, converging: the ray test returns them
  add({18.0, 1.6, 3.0}, {0.5, -0.12, 0.0});
  add({20.0, 6.0, 1.0}, {0.4, 0.1, 0.05});   // 2, 3: side by side 1.1 apart: parked together to the end
  add({20.0, 7.1, 1.0}, {0.4, 0.1, 0.05});
  const double ux = 16.0 / std::sqrt(320.0), uy = -8.0 / std::sqrt(320.0);
  add({16.0, -8.0, 2.0}, {0.1 * ux, 0.1 * uy, 0.0});  // 4: slow, parked; 5 starts inside the park radius and
  add({16.0 - 6.0 * ux, -8.0 - 6.0 * uy, 2.0}, {0.6 * ux, 0.6 * uy, 0.0});  // catches it up on the same line
  add({0.0, 18.0, 3.0}, {0.0, 0.05, 0.0});   // 6: parked, hit by 7, which moves inward and is never parked
  add({0.0, 25.0, 3.0}, {0.0, -0.4, 0.0});
  auto config = [](bool park) {
    return scenes::config_with_target(22, {"run.steps=14000", std::string("run.rigid_jet=") + (park ? "true" : "false")});
  };
  const Config cp = config(true), cf = config(false);
  Simulation parked(cp, scenes::derived_for_initial(cp), &g), full(cf, scenes::derived_for_initial(cf), &g);
  ASSERT_LT(parked.park_radius(), 16.0);
  ASSERT_GT(parked.park_radius(), std::hypot(g.x[5][0], g.x[5][1])) << "grain 5 starts inside";
  std::int64_t max_parked = 0, onsets = 0, last_contacts = 0;
  std::vector<std::uint8_t> was_parked(g.id.size(), 0);
  auto parked_ids = [&]() {
    std::vector<std::uint32_t> ids;
    const auto& ps = parked.particles();
    for (std::size_t s = ps.n_simulated(); s < ps.n_active(); ++s) ids.push_back(ps.id[s]);
    return ids;
  };
  while (!full.done()) {
    full.step();
    parked.step();
    ASSERT_EQ(parked.contacts(), full.contacts()) << "t = " << full.time();
    max_parked = std::max(max_parked, parked.parked_grains());
    onsets += full.contacts() > last_contacts;
    // A rebuild just after a contact ends: grains forced a step ago must not be
    // parked (their AB2 history is not yet that of free flight).
    if (full.contacts() < last_contacts) parked.release_all_rigid();
    last_contacts = full.contacts();
    for (const std::uint32_t id : parked_ids()) was_parked[id] = 1;
    if (full.step_index() % 1000 == 0) expect_same_grains(full, parked, "t = " + std::to_string(full.time()));
  }
  expect_same_grains(full, parked, "at the end");
  EXPECT_GE(onsets, 3) << "three collisions";
  EXPECT_GE(max_parked, 7);
  for (std::uint32_t id = 0; id < 7; ++id) EXPECT_TRUE(was_parked[id]) << "grain " << id << " was never parked";
  EXPECT_FALSE(was_parked[7]) << "an inward grain is never parked";
  const auto ids = parked_ids();
  EXPECT_NE(std::find(ids.begin(), ids.end(), 2u), ids.end()) << "2 and 3 fly side by side, parked";
  EXPECT_NE(std::find(ids.begin(), ids.end(), 3u), ids.end());
  // Each collision changed the velocities (so the runs' equality says something).
  const auto& ps = full.particles();
  for (std::size_t s = ps.n_wall; s < ps.size(); ++s) {
    if (ps.id[s] == 1) EXPECT_GT(ps.vy[s], -0.11) << "grain 1 bounced off grain 0";
    if (ps.id[s] == 4) EXPECT_GT(std::hypot(ps.vx[s], ps.vy[s]), 0.2) << "grain 5 hit grain 4";
    if (ps.id[s] == 6) EXPECT_LT(ps.vy[s], 0.0) << "grain 7 hit grain 6";
  }
}

TEST(RigidJet, ReleasedRunMatchesAFullRunFromTheSameState) {
  // release_all_rigid() mid-run continues exactly as the full run.
  scenes::ThreadCount one(1);
  const Config cf = small_jet(false), cr = small_jet(true);
  Simulation full(cf, derive(cf)), rigid(cr, derive(cr));
  for (int k = 0; k < 6000; ++k) full.step(), rigid.step();
  ASSERT_GT(rigid.rigid_grains(), 0);
  rigid.release_all_rigid();
  for (int k = 0; k < 1500; ++k) full.step(), rigid.step();
  EXPECT_EQ(rigid.rigid_grains(), 0);
  expect_same_grains(full, rigid, "1500 steps after releasing everything");
}

TEST(RigidJet, KineticEnergyAndMomentumCountTheRigidTailAsItsGrainsMove) {
  // kinetic_energy and grain_momentum_z take the tail's share at once; the
  // sums over every grain, slot by slot, must agree to their round-off.
  scenes::ThreadCount one(1);
  const Config c = small_jet(true);
  Simulation sim(c, derive(c));
  for (int k = 0; k < 2000; ++k) sim.step();
  ASSERT_GT(sim.rigid_grains(), 300) << "the test needs a rigid tail";
  ASSERT_GT(sim.contacts(), 0) << "and grains that are no longer in free flight";
  const auto& ps = sim.particles();
  double e = 0, p = 0, e_tail = 0;
  for (std::size_t s = ps.n_wall; s < ps.size(); ++s) {
    if (!ps.alive[s]) continue;
    const double ke = 0.5 * (ps.vx[s] * ps.vx[s] + ps.vy[s] * ps.vy[s] + ps.vz[s] * ps.vz[s]) +
                      0.5 * 0.1 * (ps.wx[s] * ps.wx[s] + ps.wy[s] * ps.wy[s] + ps.wz[s] * ps.wz[s]);
    e += ke, p += ps.vz[s];
    if (s >= ps.n_active()) e_tail += ke;
  }
  EXPECT_EQ(e_tail, 0.5 * double(sim.rigid_grains())) << "every rigid grain at (0, 0, -u0) without spin";
  EXPECT_NEAR(sim.kinetic_energy(), e, 1e-12 * e);
  // One grain's share of the tail (0.5, or 1 in momentum) is far outside these tolerances.
  EXPECT_NEAR(sim.grain_momentum_z(), p, 1e-12 * std::fabs(p));
}

TEST(RigidJet, TwoThreadsAndScalarGiveTheSameRun) {
  // To t = 30: the impact, with far ejecta parked (on the last thread's
  // slots) and the pairs across the threads' cut read through mirrors.
  const Config c1 = small_jet(true), cs = small_jet(true, {"run.kernel=scalar"});
  Simulation a(c1, derive(c1)), b(c1, derive(c1)), s(cs, derive(cs));
  b.set_min_slots_per_thread(1);  // 2 threads however few the active slots
  s.set_min_slots_per_thread(1);
  {
    scenes::ThreadCount one(1);
    while (!a.done()) a.step();
  }
  std::int64_t parked = 0;
  std::size_t mirrored = 0;
  {
    scenes::ThreadCount two(2);
    while (!b.done()) {
      b.step();
      parked = std::max(parked, b.parked_grains()), mirrored = std::max(mirrored, b.mirrored_slots());
    }
    while (!s.done()) s.step();
  }
  EXPECT_GT(parked, 50) << "no grain was parked on 2 threads";
  EXPECT_GT(mirrored, 20u) << "no pair was read through a mirror";
  expect_same_grains(a, b, "1 vs 2 threads");
  expect_same_grains(a, s, "simd vs scalar");
  EXPECT_EQ(a.contacts(), b.contacts());
}

// Through the binary: a jet long enough for a non-empty default window
// (6000 grains: the window runs from t = 20.5 to the run's end at 45).
namespace {

int run_granjet(const std::string& args) {
  const std::string cmd = std::string(GRANJET_BINARY) + " " + args + " >/dev/null 2>&1";
  const int st = std::system(cmd.c_str());
  return WIFEXITED(st) ? WEXITSTATUS(st) : 128;
}

}  // namespace

TEST(RigidJet, ProfilesEjectaAndSnapshotsAgreeWithSimulatingEveryGrain) {
  char tmpl[] = "/tmp/granjet_rigid_XXXXXX";
  const fs::path dir = mkdtemp(tmpl);
  const std::string base =
      "run --preset rheology --set jet.grains=6000 --set run.t_max=45 --set output.snapshot_every=20 "
      "--set output.checkpoint_every=0 --threads 1 --quiet --overwrite ";
  const auto full = (dir / "full.h5").string(), rigid = (dir / "rigid.h5").string();
  ASSERT_EQ(run_granjet(base + "--output " + full), 0);
  ASSERT_EQ(run_granjet(base + "--set run.rigid_jet=true --output " + rigid), 0);
  auto ff = h5::File::open_read(full), fr = h5::File::open_read(rigid);
  ASSERT_TRUE(ff.exists("profiles/phi")) << "the window should not be empty";

  // Exact: bookkeeping, contacts, every snapshot (rigid grains at x0 + v t
  // with bitwise the positions of the full run), the final state, ejecta.
  for (const char* n : {"timeseries/grains", "timeseries/contacts", "ejecta/psi_counts", "final/id"})
    EXPECT_EQ(ff.read_int(n), fr.read_int(n)) << n;
  for (const char* n : {"snapshots/000000/x", "snapshots/000001/x", "snapshots/000001/v", "snapshots/000002/x",
                        "final/x", "final/v", "final/w", "ejecta/removed/t"}) {
    const auto a = ff.read_double(n), b = fr.read_double(n);
    ASSERT_EQ(a.size(), b.size()) << n;
    std::size_t diff = 0;
    for (std::size_t k = 0; k < a.size(); ++k) diff += !same_bits(a[k], b[k]);
    EXPECT_EQ(diff, 0u) << n;
  }
  // Within errors (they are equal but for the order of floating-point sums).
  std::size_t compared = 0;
  for (const char* n : {"phi", "v_r", "v_z", "T_g", "P", "D_rz", "mu_star", "I"}) {
    const auto a = ff.read_double(std::string("profiles/") + n), b = fr.read_double(std::string("profiles/") + n);
    const auto ea = ff.read_double(std::string("profiles/") + n + "_err");
    const auto eb = fr.read_double(std::string("profiles/") + n + "_err");
    ASSERT_EQ(a.size(), b.size()) << n;
    for (std::size_t k = 0; k < a.size(); ++k) {
      if (std::isnan(a[k]) || std::isnan(b[k])) {
        EXPECT_EQ(std::isnan(a[k]), std::isnan(b[k])) << n << "[" << k << "]";
        continue;
      }
      const double tol = 3.0 * std::hypot(ea[k], eb[k]) + 1e-12 * (std::fabs(a[k]) + 1.0);
      EXPECT_LE(std::fabs(a[k] - b[k]), tol) << n << "[" << k << "]: " << a[k] << " vs " << b[k];
      EXPECT_NEAR(a[k], b[k], 1e-9 * (std::fabs(a[k]) + 1e-3)) << n << "[" << k << "] (same dynamics)";
      ++compared;
    }
  }
  EXPECT_GT(compared, 30u);
  const auto ej_f = ff.open_group("ejecta"), ej_r = fr.open_group("ejecta");
  EXPECT_EQ(ej_f.attr_int("removed"), ej_r.attr_int("removed"));
  EXPECT_NEAR(ej_f.attr_double("psi_mean"), ej_r.attr_double("psi_mean"), 1e-12);
  fs::remove_all(dir);
}

}  // namespace granjet

namespace granjet {

TEST(RigidJet, InterruptedRunResumesToTheSameDatasets) {
  // The rigid tail, the slacks, the parked grains and the rebuild they need
  // are in the checkpoint (the next candidates follow from the state alone):
  // a run interrupted while the jet is still rigid, or once far ejecta are
  // parked, resumes bitwise.
  char tmpl[] = "/tmp/granjet_rigid_XXXXXX";
  const fs::path dir = mkdtemp(tmpl);
  const std::string jet =
      "run --preset rheology --set jet.grains=2000 --set jet.diameter=8 --set target.diameter=12 "
      "--set run.t_max=60 --set output.snapshot_every=10 --set run.rigid_jet=true --threads 1 --quiet ";
  const auto ref = (dir / "ref.h5").string();
  ASSERT_EQ(run_granjet(jet + "--set output.checkpoint_every=0 --output " + ref), 0);
  // Stopped as by SIGINT after step 3,500 (t = 7, a quarter of the jet still rigid)
  // and after step 12,003 (t = 24, hundreds of grains parked, the step not a
  // multiple of the checkpoints' or the samples'): deterministic, however
  // fast the machine (the signal itself: tests/reliability).
  for (const int stop : {3500, 12003}) {
    const auto out = (dir / ("res" + std::to_string(stop) + ".h5")).string();
    const std::string args = jet + "--set output.checkpoint_every=2 --output " + out;
    const int st = std::system(("GRANJET_INTERRUPT_AT_STEP=" + std::to_string(stop) + " " +
                                std::string(GRANJET_BINARY) + " " + args + " >/dev/null 2>&1").c_str());
    ASSERT_EQ(WEXITSTATUS(st), 130);
    ASSERT_TRUE(fs::exists(out + ".ckpt"));
    {
      const auto state = h5::File::open_read(out + ".ckpt").open_group("state");
      if (stop > 10000) {
        EXPECT_GT(state.attr_int("n_parked"), 50) << "far ejecta parked in the checkpoint";
        EXPECT_GT(state.attr_int("park_deadline"), state.attr_int("step")) << "and the rebuild they need";
      } else {
        EXPECT_GT(state.attr_int("n_rigid"), 300);
      }
    }
    if (stop > 10000) {
      // A damaged checkpoint (more parked grains than particles) is refused,
      // naming it, and neither it nor the interrupted file is touched.
      const auto bad = (dir / "bad.h5").string();
      fs::copy_file(out, bad), fs::copy_file(out + ".ckpt", bad + ".ckpt");
      h5::File::open_rw(bad + ".ckpt").open_group("state").attr("n_parked", std::int64_t(1) << 40);
      const auto size = fs::file_size(bad + ".ckpt");
      const auto log = (dir / "bad.log").string();
      const std::string bad_args = jet + "--set output.checkpoint_every=2 --output " + bad;
      const int st = std::system((std::string(GRANJET_BINARY) + " " + bad_args + " >" + log + " 2>&1").c_str());
      EXPECT_EQ(WEXITSTATUS(st), 2);
      std::ifstream in(log);
      const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      EXPECT_NE(text.find("checkpoint " + bad + ".ckpt is damaged"), std::string::npos) << text;
      EXPECT_EQ(fs::file_size(bad + ".ckpt"), size);
      auto bytes = [](const std::string& f) {
        std::ifstream is(f, std::ios::binary);
        return std::string((std::istreambuf_iterator<char>(is)), std::istreambuf_iterator<char>());
      };
      EXPECT_TRUE(bytes(bad) == bytes(out)) << "the interrupted run's file changed";
    }
    ASSERT_EQ(run_granjet(args), 0);
    auto fa = h5::File::open_read(ref), fb = h5::File::open_read(out);
    for (const char* n : {"final/x", "final/v", "final/w", "timeseries/kinetic_energy", "timeseries/contacts",
                          "ejecta/removed/v", "analysis/raw/M/sum_fr"}) {
      const auto a = fa.read_double(n), b = fb.read_double(n);
      ASSERT_EQ(a.size(), b.size()) << n;
      std::size_t diff = 0;
      for (std::size_t k = 0; k < a.size(); ++k) diff += !same_bits(a[k], b[k]);
      EXPECT_EQ(diff, 0u) << n << ", stopped after step " << stop;
    }
  }
  fs::remove_all(dir);
}

}  // namespace granjet

namespace granjet {
namespace {

// A run resumed between a rebuild that parked two converging grains and the
// rebuild their straight paths need (park_deadline, ahead of any skin
// rebuild here) takes that rebuild at the same step: without it the pair
// would have no list entry when they touch. Grains 0 and 1 close at 0.06 u0
// from 1.25 d apart (contact at step ~2,084); grain 2 leaves the domain
// fast, so that a rebuild parks them early, after which only the deadline
// comes before their contact.
TEST(RigidJet, ResumedRunKeepsTheRebuildParkedGrainsNeed) {
  char tmpl[] = "/tmp/granjet_deadline_XXXXXX";
  const fs::path dir = mkdtemp(tmpl);
  const std::string initial = (dir / "three.h5").string();
  {
    auto f = h5::File::create(initial);
    auto g = f.group("final");
    g.write("id", std::vector<std::int64_t>{0, 1, 2}, "1", "grain id");
    g.write("type", std::vector<std::int64_t>{0, 0, 0}, "1", "0: grain");
    g.write("x", std::vector<double>{18.0, -0.625, 0.0, 18.0, 0.625, 0.0, 0.0, 19.7, 0.0}, "d", "position", {3, 3});
    g.write("v", std::vector<double>{0.02, 0.03, 0.0, 0.02, -0.03, 0.0, 0.0, 1.0, 0.0}, "u0", "velocity", {3, 3});
    g.write("w", std::vector<double>(9, 0.0), "u0/d", "spin", {3, 3});
    g.attr("t", 0.0);
  }
  const std::string run =
      "run --preset rheology --set target.diameter=0 --set domain.r_out=20 --set domain.z_min=-1000 "
      "--set analysis.e_eff=0.6 --set run.steps=4000 --set run.rigid_jet=true --set output.snapshot_every=0 "
      "--threads 1 --quiet --initial " + initial + " ";
  const auto ref = (dir / "ref.h5").string(), out = (dir / "resumed.h5").string();
  ASSERT_EQ(run_granjet(run + "--set output.checkpoint_every=0 --output " + ref), 0);
  const std::string args = run + "--output " + out;
  const int st = std::system(("GRANJET_INTERRUPT_AT_STEP=1000 " + std::string(GRANJET_BINARY) + " " + args +
                              " >/dev/null 2>&1").c_str());
  ASSERT_EQ(WEXITSTATUS(st), 130);
  {
    const auto state = h5::File::open_read(out + ".ckpt").open_group("state");
    EXPECT_EQ(state.attr_int("n_parked"), 2) << "grains 0 and 1 parked";
    EXPECT_GT(state.attr_int("park_deadline"), 2000) << "their rebuild ahead";
    EXPECT_LT(state.attr_int("park_deadline"), 2100);
  }
  ASSERT_EQ(run_granjet(args), 0);
  auto fa = h5::File::open_read(ref), fb = h5::File::open_read(out);
  const auto contacts = fa.read_double("timeseries/contacts");
  EXPECT_GT(*std::max_element(contacts.begin(), contacts.end()), 0.0) << "0 and 1 collide";
  for (const char* n : {"final/x", "final/v", "final/w", "timeseries/contacts"}) {
    const auto a = fa.read_double(n), b = fb.read_double(n);
    ASSERT_EQ(a.size(), b.size()) << n;
    std::size_t diff = 0;
    for (std::size_t k = 0; k < a.size(); ++k) diff += !same_bits(a[k], b[k]);
    EXPECT_EQ(diff, 0u) << n;
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace granjet
