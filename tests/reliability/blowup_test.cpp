// Numerical blow-up (engine/blowup.hpp): the per-step check finds runaway
// overlaps, speeds and non-finite forces, and the run is written with status
// failed, exit 1, never resumed (SPEC §11).
#include <gtest/gtest.h>

#include <omp.h>

#include <cmath>
#include <functional>
#include <limits>

#include "engine/blowup.hpp"
#include "engine/errors.hpp"
#include "tests/reliability/harness.hpp"

namespace granjet::reliability {
namespace {

Config small_config(const std::vector<std::string>& sets = {}) {
  ConfigBuilder b;
  b.preset("rheology");
  for (const char* s : {"target.diameter=0", "domain.r_out=1000", "domain.z_min=-1000", "run.steps=3000"}) b.set(s);
  for (const auto& s : sets) b.set(s);
  return b.resolve();
}

// Two grains on the x axis, surface gap `gap`, approaching at v_rel.
InitialGrains head_on(double gap, double v_rel) {
  InitialGrains g;
  g.id = {0, 1};
  g.x = {{-0.5 * (1 + gap), 0, 0}, {0.5 * (1 + gap), 0, 0}};
  g.v = {{0.5 * v_rel, 0, 0}, {-0.5 * v_rel, 0, 0}};
  g.w = {{0, 0, 0}, {0, 0, 0}};
  return g;
}

// Runs to the end with the check in the observer; the failure's text, or "".
// every_step = false: the observer is asked for at no step, so it runs only
// where the engine's pre-check suspects a fault (what the runner relies on).
std::string run_checked_mode(const Config& cfg, const InitialGrains& g, const std::function<void(Simulation&)>& tamper,
                             bool every_step) {
  omp_set_num_threads(1);
  const Derived der = derive(cfg, 0.0);
  Simulation sim(cfg, der, &g);
  if (tamper) tamper(sim);
  const double limit = blowup_overlap_limit(cfg);
  if (every_step)
    sim.set_observer([&](const Simulation& s) { check_blowup(s, limit); });
  else
    sim.set_observer([&](const Simulation& s) { check_blowup(s, limit); }, [](std::int64_t) { return false; });
  try {
    while (!sim.done()) sim.step();
  } catch (const RunFailure& e) {
    return e.what();
  }
  return "";
}

// Both modes must fail at the same step with the same diagnostic.
std::string run_checked(const Config& cfg, const InitialGrains& g,
                        const std::function<void(Simulation&)>& tamper = {}) {
  const std::string every = run_checked_mode(cfg, g, tamper, true);
  EXPECT_EQ(run_checked_mode(cfg, g, tamper, false), every) << "the pre-check missed what the full check finds";
  return every;
}

TEST(BlowupLimit, IsTheLargerOfPointThreeDAndTenU0Overlap) {
  EXPECT_NEAR(blowup_overlap_limit(small_config()), 10.0 / std::sqrt(2.0 * 498.0), 1e-12);
  EXPECT_DOUBLE_EQ(blowup_overlap_limit(small_config({"contact.k_n=5000"})), 0.3);
}

TEST(Blowup, OrdinaryCollisionsPass) {
  // Peak overlaps 0.03 d (u0) and 0.25 d (8 u0), below the 0.317 d limit.
  EXPECT_EQ(run_checked(small_config(), head_on(0.01, 1.0)), "");
  EXPECT_EQ(run_checked(small_config(), head_on(0.01, 8.0)), "");
}

TEST(Blowup, HeadOnAtSixteenU0ExceedsTheOverlapLimit) {
  // Peak overlap 16 sqrt(1/(2 k_n)) = 0.51 d: the grains would pass through each other.
  const std::string e = run_checked(small_config(), head_on(0.01, 16.0));
  ASSERT_NE(e, "");
  EXPECT_NE(e.find("overlap xi = "), std::string::npos) << e;
  EXPECT_NE(e.find("grain 0 at ("), std::string::npos) << e;
  EXPECT_NE(e.find("grain 1 at ("), std::string::npos) << e;
  EXPECT_NE(e.find("step "), std::string::npos) << e;
  EXPECT_NE(e.find("t = "), std::string::npos) << e;
  EXPECT_NE(e.find("moving ("), std::string::npos) << e;
}

TEST(Blowup, SoftContactOverlapLimitFollowsKn) {
  // k_n = 60: limit 10 sqrt(1/120) = 0.91 d; 8 u0 head on peaks at 0.73 d: passes.
  EXPECT_EQ(run_checked(small_config({"contact.k_n=60", "contact.eta_n=0.3"}), head_on(0.01, 8.0)), "");
}

TEST(Blowup, FastGrainInContactFails) {
  const std::string e = run_checked(small_config(), head_on(-0.01, 300.0));  // 150 u0 each
  EXPECT_NE(e.find("speed above 100 u0"), std::string::npos) << e;
}

TEST(Blowup, FastGrainWithoutContactMovesOn) {
  // 150 u0 but nothing to hit: constant velocity, nothing can blow up.
  EXPECT_EQ(run_checked(small_config({"run.steps=200"}), head_on(5.0, -150.0)), "");
}

TEST(Blowup, NonFiniteForceFails) {
  InitialGrains g = head_on(-0.01, 1.0);
  g.v[0][1] = std::numeric_limits<double>::quiet_NaN();
  const std::string e = run_checked(small_config(), g);
  EXPECT_NE(e.find("non-finite contact force"), std::string::npos) << e;
}

TEST(Blowup, RunawayWallParticleFails) {
  const Config cfg = small_config({"target.diameter=0.5"});  // one wall particle at the origin
  const std::string e = run_checked(cfg, head_on(5.0, 0.0), [](Simulation& s) { s.particles_mut().vz[0] = 250.0; });
  EXPECT_NE(e.find("wall particle"), std::string::npos) << e;
  const std::string nan = run_checked(cfg, head_on(5.0, 0.0), [](Simulation& s) {
    s.particles_mut().vx[0] = std::numeric_limits<double>::quiet_NaN();
  });
  EXPECT_NE(nan.find("non-finite state"), std::string::npos) << nan;
}

// Through the binary: exit 1, a valid file with status failed (and its
// checkpoint), and the same command refuses to resume it.
TEST(BlowupEndToEnd, FailedRunIsWrittenAsFailedAndNeverResumed) {
  TempDir dir;
  Snapshot s;
  s.add(0, {-0.505, 0, 5}, {8, 0, 0});
  s.add(1, {0.505, 0, 5}, {-8, 0, 0});  // 16 u0 head on
  s.add(2, {0, 6, 5});
  write_snapshot(dir / "two.h5", s);
  const auto out = dir / "failed.h5";
  const std::string cmd = "run --quiet --threads 1 --set target.diameter=0 --set run.t_max=2.5 "
                          "--set output.checkpoint_every=0.1 --initial " + (dir / "two.h5") + " --output " + out;
  auto p = granjet(cmd);
  ASSERT_EQ(p.status, 1) << p.output;
  EXPECT_NE(p.output.find("numerical blow-up at step "), std::string::npos) << p.output;
  EXPECT_NE(p.output.find("grain 0"), std::string::npos) << p.output;
  {
    auto f = h5::File::open_read(out);
    EXPECT_EQ(f.attr_string("status"), "failed");
    EXPECT_EQ(f.read_int("final/id").size(), 3u);
    EXPECT_EQ(f.read_double("final/x").size(), 9u);
    EXPECT_FALSE(f.read_double("timeseries/t").empty());
    EXPECT_EQ(h5::File::open_read(out + ".ckpt").attr_string("status"), "failed");
  }
  if (sh("/usr/bin/python3 -c 'import h5py'").status == 0) {
    const auto py = sh("/usr/bin/python3 -c \"import h5py; f = h5py.File('" + out +
                       "', 'r'); assert f.attrs['status'] == 'failed'; assert f['final/x'].shape == (3, 3); "
                       "print('h5py ok')\"");
    EXPECT_EQ(py.status, 0) << py.output;
  }
  p = granjet(cmd);
  EXPECT_EQ(p.status, 2) << p.output;
  EXPECT_NE(p.output.find(out), std::string::npos) << p.output;
  EXPECT_NE(p.output.find("status failed"), std::string::npos) << p.output;
  EXPECT_NE(p.output.find("--overwrite"), std::string::npos) << p.output;
  EXPECT_EQ(h5::File::open_read(out).attr_string("status"), "failed") << "a refused rerun leaves the file alone";
  p = granjet(cmd + " --overwrite");
  EXPECT_EQ(p.status, 1) << "starts afresh and fails again:\n" << p.output;
}

}  // namespace
}  // namespace granjet::reliability
