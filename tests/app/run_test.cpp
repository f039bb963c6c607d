// End to end through the real `granjet` binary: small jets, output and
// resume rules, determinism across threads and kernels, bad input (SPEC §11).
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>

#include <hdf5.h>

#include "engine/cpu_identity.hpp"
#include "engine/io_hdf5.hpp"
#include "engine/thread_governor.hpp"

namespace fs = std::filesystem;
using granjet::h5::File;

namespace {

struct Proc {
  int status;
  std::string output;  // stdout and stderr together
};

Proc run(const std::string& args) {
  const std::string cmd = std::string(GRANJET_BINARY) + " " + args + " 2>&1";
  Proc p{0, {}};
  FILE* f = popen(cmd.c_str(), "r");
  char buf[4096];
  while (std::size_t n = fread(buf, 1, sizeof buf, f)) p.output.append(buf, n);
  const int st = pclose(f);
  p.status = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
  return p;
}

class TempDir {
 public:
  TempDir() {
    char tmpl[] = "/tmp/granjet_test_XXXXXX";
    path_ = mkdtemp(tmpl);
  }
  ~TempDir() { fs::remove_all(path_); }
  std::string operator/(const std::string& name) const { return (fs::path(path_) / name).string(); }
  std::size_t entries() const {
    return std::size_t(std::distance(fs::directory_iterator(path_), fs::directory_iterator()));
  }

 private:
  std::string path_;
};

// A small jet that reaches the target, spreads and loses grains within t = 30.
const std::string kSmallJet =
    "run --preset rheology --set jet.grains=2000 --set jet.diameter=8 --set target.diameter=12 "
    "--set run.t_max=30 --set output.snapshot_every=10 --set output.checkpoint_every=0 --quiet ";
// One thread unless a test is about threads: ctest runs tests side by side on 2 cores.
const std::string kOneThread = "--threads 1 ";

void expect_same_datasets(const std::string& a, const std::string& b, const std::vector<std::string>& names) {
  auto fa = File::open_read(a), fb = File::open_read(b);
  for (const auto& n : names) {
    const auto va = fa.read_double(n), vb = fb.read_double(n);
    ASSERT_EQ(va.size(), vb.size()) << n;
    for (std::size_t k = 0; k < va.size(); ++k)
      ASSERT_TRUE(std::memcmp(&va[k], &vb[k], sizeof(double)) == 0)
          << n << "[" << k << "]: " << va[k] << " vs " << vb[k];
  }
}

const std::vector<std::string> kCompared = {
    "final/x", "final/v", "final/w", "final/id", "timeseries/kinetic_energy", "timeseries/target_force_z",
    "timeseries/contacts", "ejecta/removed/v", "ejecta/psi_counts", "analysis/raw/M/sum_fr"};

}  // namespace

TEST(EndToEnd, SmallJetConservesGrainsAndMomentum) {
  TempDir dir;
  const auto out = dir / "small.h5";
  const auto p = run(kSmallJet + kOneThread + "--output " + out);
  ASSERT_EQ(p.status, 0) << p.output;
  auto f = File::open_read(out);
  EXPECT_EQ(f.attr_string("status"), "complete");
  const auto grains = f.read_int("timeseries/grains");
  const auto t = f.read_double("timeseries/t");
  const auto removed_t = f.read_double("ejecta/removed/t");
  ASSERT_GT(removed_t.size(), 0u) << "the small jet should lose grains by t = 30";
  for (std::size_t k = 0; k < t.size(); ++k) {
    const auto gone = std::count_if(removed_t.begin(), removed_t.end(), [&](double r) { return r <= t[k] + 1e-12; });
    ASSERT_EQ(grains[k] + gone, 2000) << "at t = " << t[k];
  }
  // The impulse delivered to the target equals the grains' loss of z momentum.
  const auto imp = f.read_double("timeseries/target_impulse_z");
  const auto pz = f.read_double("timeseries/grain_momentum_z");
  const double p0 = pz.front();
  EXPECT_NEAR(p0, -2000.0, 1e-9);
  double scale = 0;
  for (double v : imp) scale = std::max(scale, std::fabs(v));
  ASSERT_GT(scale, 100.0) << "the jet should push the target";
  for (std::size_t k = 0; k < pz.size(); ++k)
    ASSERT_NEAR(pz[k] - p0, -imp[k], 1e-3 * scale) << "at t = " << t[k];
  // The XDMF sidecar names the file's snapshot groups.
  std::ifstream x(dir / "small.xdmf");
  std::string xdmf((std::istreambuf_iterator<char>(x)), std::istreambuf_iterator<char>());
  EXPECT_NE(xdmf.find("small.h5:/snapshots/000000/x"), std::string::npos);
  EXPECT_NE(xdmf.find("small.h5:/final/x"), std::string::npos);
  EXPECT_TRUE(f.exists("snapshots/000002/x"));  // t = 0, 10, 20
  // A real reader resolves every DataItem of the sidecar with its declared shape.
  const std::string check = std::string("/usr/bin/python3 ") + GRANJET_SOURCE_DIR + "/tests/tools/check_xdmf.py " +
                            (dir / "small.xdmf");
  const auto xc = [&] {
    Proc p{0, {}};
    FILE* h = popen((check + " 2>&1").c_str(), "r");
    char buf[1024];
    while (std::size_t n = fread(buf, 1, sizeof buf, h)) p.output.append(buf, n);
    p.status = pclose(h);
    return p;
  }();
  EXPECT_EQ(xc.status, 0) << xc.output;
}

TEST(EndToEnd, OneAndTwoThreadsAndScalarAndSimdAreBitwiseIdentical) {
  TempDir dir;
  // A step uses one thread per 1,000 active slots by default; make this small
  // jet really use both.
  setenv("GRANJET_MIN_SLOTS_PER_THREAD", "1", 1);
  // ctest runs tests side by side on 2 cores: waiting threads sleep rather
  // than spin, or an oversubscribed barrier costs milliseconds.
  setenv("OMP_WAIT_POLICY", "passive", 1);
  // Every step of the 2-thread runs on both (no governor's probe windows on one).
  setenv("GRANJET_FIXED_THREADS", "1", 1);
  const std::string kSmallJet = ::kSmallJet + "--set run.t_max=12 --set analysis.window_start=4 "
                                              "--set analysis.window_end=12 ";
  ASSERT_EQ(run(kSmallJet + "--threads 1 --output " + (dir / "t1.h5")).status, 0);
  ASSERT_EQ(run(kSmallJet + "--threads 2 --output " + (dir / "t2.h5")).status, 0);
  ASSERT_EQ(run(kSmallJet + "--threads 2 --set run.kernel=scalar --output " + (dir / "scalar.h5")).status, 0);
  expect_same_datasets(dir / "t1.h5", dir / "t2.h5", kCompared);
  expect_same_datasets(dir / "t1.h5", dir / "scalar.h5", kCompared);
  ASSERT_EQ(run(kSmallJet + "--threads 2 --set run.rigid_jet=false --output " + (dir / "full.h5")).status, 0);
  unsetenv("GRANJET_MIN_SLOTS_PER_THREAD");
  unsetenv("OMP_WAIT_POLICY");
  // The rigid jet moves every grain bitwise as simulating every grain does.
  expect_same_datasets(dir / "t1.h5", dir / "full.h5", {"final/x", "final/v", "final/w", "final/id",
                                                         "ejecta/removed/v", "timeseries/contacts"});
}

TEST(EndToEnd, CompleteOutputIsNotRunAgainAndOtherOutputIsRefused) {
  TempDir dir;
  const auto out = dir / "a.h5";
  ASSERT_EQ(run(kSmallJet + kOneThread + "--set run.t_max=3 --output " + out).status, 0);
  const auto again = run(kSmallJet + kOneThread + "--set run.t_max=3 --output " + out);
  EXPECT_EQ(again.status, 0);
  const auto other = run(kSmallJet + kOneThread + "--set run.t_max=4 --output " + out);
  EXPECT_EQ(other.status, 2);
  EXPECT_NE(other.output.find(out), std::string::npos) << other.output;
  EXPECT_NE(other.output.find("--overwrite"), std::string::npos) << other.output;
  EXPECT_EQ(run(kSmallJet + kOneThread + "--set run.t_max=4 --overwrite --output " + out).status, 0);
  auto f = File::open_read(out);
  EXPECT_NEAR(f.open_group("constants").attr_double("t_max"), 4.0, 1e-12);
}

TEST(EndToEnd, InterruptedRunResumesToTheSameDatasets) {
  TempDir dir;
  const auto ref = dir / "ref.h5";
  const std::string jet = kSmallJet + "--threads 1 --set jet.grains=600 --set run.t_max=200 ";
  ASSERT_EQ(run(jet + "--output " + ref).status, 0);
  // Interrupted as by SIGINT at a fixed step (t = 60), after several
  // checkpoints, then the same command rerun. A real signal after 1 s raced
  // the engine, which now finishes first (the signal path has its own tests
  // in tests/reliability/signal_test.cpp).
  const auto out = dir / "res.h5";
  const std::string args = jet + "--set output.checkpoint_every=5 --output " + out;
  const std::string cmd = "GRANJET_INTERRUPT_AT_STEP=30000 " + std::string(GRANJET_BINARY) + " " + args + " >/dev/null 2>&1";
  const int st = std::system(cmd.c_str());
  ASSERT_EQ(WEXITSTATUS(st), 130);
  auto s = File::open_read(out).attr_string("status");
  EXPECT_EQ(s, "interrupted");
  ASSERT_TRUE(fs::exists(out + ".ckpt"));
  const auto p = run(args);
  ASSERT_EQ(p.status, 0) << p.output;
  EXPECT_FALSE(fs::exists(out + ".ckpt"));
  expect_same_datasets(ref, out, kCompared);
}

// A checkpoint from before the rebuild criterion had a drifting frame has no
// /state drift_* attributes: it resumes in the lab frame, which is also exact
// (Simulation::ReferenceDrift), so the dynamics are the same bit for bit; only
// sums that follow the slot order (kinetic energy, the analyser's) may differ
// in their last bits.
TEST(EndToEnd, CheckpointWithoutTheDriftFrameResumesToTheSameDynamics) {
  TempDir dir;
  const auto ref = dir / "ref.h5", out = dir / "old.h5";
  const std::string jet = kSmallJet + kOneThread + "--set jet.grains=600 --set run.t_max=100 ";
  ASSERT_EQ(run(jet + "--output " + ref).status, 0);
  const std::string args = jet + "--set output.checkpoint_every=5 --output " + out;
  const std::string cmd = "GRANJET_INTERRUPT_AT_STEP=20000 " + std::string(GRANJET_BINARY) + " " + args + " >/dev/null 2>&1";
  ASSERT_EQ(WEXITSTATUS(std::system(cmd.c_str())), 130);
  const std::string ckpt = out + ".ckpt";
  ASSERT_TRUE(fs::exists(ckpt));
  {
    const hid_t f = H5Fopen(ckpt.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    const hid_t st = H5Gopen2(f, "state", H5P_DEFAULT);
    ASSERT_GE(st, 0);
    for (const char* a : {"drift_ux", "drift_uy", "drift_uz", "drift_step"}) EXPECT_GE(H5Adelete(st, a), 0) << a;
    H5Gclose(st);
    H5Fclose(f);
  }
  const auto p = run(args);
  ASSERT_EQ(p.status, 0) << p.output;
  expect_same_datasets(ref, out,
                       {"final/x", "final/v", "final/w", "final/id", "timeseries/contacts", "timeseries/grains",
                        "ejecta/removed/t", "ejecta/removed/x", "ejecta/removed/v", "ejecta/psi_counts"});
}

// /performance: what a user tracking throughput reads from the file itself,
// summed over the sessions of a resumed run.
TEST(EndToEnd, RunFileRecordsItsWallTimeThreadsAndThroughputOverSessions) {
  TempDir dir;
  const auto one = dir / "one.h5", two = dir / "two.h5";
  ASSERT_EQ(run(kSmallJet + kOneThread + "--output " + one).status, 0);
  const std::string args = kSmallJet + kOneThread + "--output " + two;
  const std::string first = "GRANJET_INTERRUPT_AT_STEP=2000 " + std::string(GRANJET_BINARY) + " " + args + " >/dev/null 2>&1";
  ASSERT_EQ(WEXITSTATUS(std::system(first.c_str())), 130);
  const double wall_first = File::open_read(two).open_group("performance").attr_double("wall_seconds");
  ASSERT_EQ(run(args).status, 0);
  for (const auto& [path, sessions] : {std::pair{one, 1}, std::pair{two, 2}}) {
    SCOPED_TRACE(path);
    auto g = File::open_read(path).open_group("performance");
    const double wall = g.attr_double("wall_seconds"), ps = g.attr_double("particle_steps");
    EXPECT_EQ(g.attr_int("sessions"), sessions);
    EXPECT_EQ(g.attr_int("threads"), 1);
    EXPECT_FALSE(g.attr_string("kernel").empty());
    // The CPU as /proc/cpuinfo's first processor gives it, family and model
    // too: one model name has been two CPUs ~2x apart in throughput here.
    // (the parser itself: tests/engine/cpu_identity_test.cpp).
    const auto cpu = granjet::read_cpu_identity();
    EXPECT_EQ(g.attr_string("cpu"), cpu.model_name);
    EXPECT_EQ(g.attr_int("cpu_family"), cpu.family);
    EXPECT_EQ(g.attr_int("cpu_model"), cpu.model);
    EXPECT_GT(wall, 0.0);
    // Every grain and wall particle of every step (the summary's count): at
    // least the 2,000 grains over the 15,000 steps to t = 30 less what left.
    EXPECT_GT(ps, 1.0e6);
    EXPECT_NEAR(g.attr_double("particle_steps_per_s"), ps / wall, 1e-9 * ps / wall);
  }
  auto a = File::open_read(one).open_group("performance"), b = File::open_read(two).open_group("performance");
  EXPECT_EQ(a.attr_double("particle_steps"), b.attr_double("particle_steps"));  // the same steps, split in two
  EXPECT_GE(b.attr_double("wall_seconds"), wall_first);
  // The same rebuilds too: the checkpoint carries the rebuild criterion's
  // frame (Simulation::ReferenceDrift), so the resumed run rebuilds where
  // the uninterrupted one did.
  EXPECT_GT(a.attr_int("rebuilds"), 10);
  EXPECT_EQ(a.attr_int("rebuilds"), b.attr_int("rebuilds"));
}

TEST(EndToEnd, TheThreadGovernorChangesNoResultAndRecordsItsStepsOnOneThread) {
  // A 2-thread run whose governor (engine/thread_governor.hpp) runs at least
  // its first probe window on one thread, against one kept on both threads:
  // the same datasets bit for bit, and the steps on one thread recorded.
  TempDir dir;
  setenv("GRANJET_MIN_SLOTS_PER_THREAD", "1", 1);
  setenv("OMP_WAIT_POLICY", "passive", 1);
  const std::string jet = ::kSmallJet + "--set run.t_max=12 --threads 2 ";
  unsetenv("GRANJET_FIXED_THREADS");
  ASSERT_EQ(run(jet + "--output " + (dir / "governed.h5")).status, 0);
  setenv("GRANJET_FIXED_THREADS", "1", 1);
  ASSERT_EQ(run(jet + "--output " + (dir / "fixed.h5")).status, 0);
  unsetenv("GRANJET_FIXED_THREADS");
  expect_same_datasets(dir / "governed.h5", dir / "fixed.h5", kCompared);
  // 6,000 steps: windows of 512, the first two after the start compared, then a probe.
  EXPECT_GE(File::open_read(dir / "governed.h5").open_group("performance").attr_int("steps_on_one_thread"),
            granjet::ThreadGovernor::kWindow);
  EXPECT_EQ(File::open_read(dir / "fixed.h5").open_group("performance").attr_int("steps_on_one_thread"), 0);
}

TEST(EndToEnd, BadInputExitsTwoNamingTheKeyAndWritesNothing) {
  TempDir dir;
  std::ofstream(dir / "both.toml") << "[integration]\ndt = 0.001\ndt_fraction = 0.01\n";
  std::ofstream(dir / "syntax.toml") << "[contact\nk_n = 1\n";
  std::ofstream(dir / "notes.h5") << "not an HDF5 file\n";
  struct Case {
    std::string args, must_name;
  };
  const std::vector<Case> cases = {
      {"--set contact.kn=400", "contact.kn"},
      {"--set nosuch.key=1", "nosuch"},
      {"--set jet.grains=abc", "jet.grains"},
      {"--set contact.k_n=nan", "contact.k_n"},
      {"--set contact.k_n=inf", "contact.k_n"},
      {"--set contact.eta_n=40", "contact.eta_n"},
      {"--set jet.phi_tilde=1.5", "jet.phi_tilde"},
      {"--set analysis.blocks=1", "analysis.blocks"},
      {dir / "both.toml", "dt_fraction"},
      {dir / "syntax.toml", "syntax.toml"},
      {"--initial " + (dir / "notes.h5") + " --set run.t_max=1", "notes.h5"},
      {"--initial " + (dir / "missing.h5") + " --set run.t_max=1", "missing.h5"},
      {"--set run.t_max=5 --set analysis.window_start=100", "analysis.window_start"},
      {"--set run.kernel=avx1024", "run.kernel"},
      {"--preset nosuch", "nosuch"},
  };
  for (const auto& c : cases) {
    const auto out = dir / "out.h5";
    const auto p = run("run " + c.args + " --quiet --output " + out);
    EXPECT_EQ(p.status, 2) << c.args << "\n" << p.output;
    EXPECT_NE(p.output.find(c.must_name), std::string::npos) << c.args << "\n" << p.output;
    EXPECT_FALSE(fs::exists(out)) << c.args;
  }
  const auto p = run("run --quiet --output /nonexistent/dir/out.h5");
  EXPECT_EQ(p.status, 2) << p.output;
  EXPECT_NE(p.output.find("/nonexistent/dir/out.h5"), std::string::npos) << p.output;
  EXPECT_EQ(dir.entries(), 3u) << "bad input must leave no file behind";
}

TEST(EndToEnd, InitialSnapshotContinuesFromItsTime) {
  TempDir dir;
  const auto first = dir / "first.h5";
  ASSERT_EQ(run(kSmallJet + kOneThread + "--set run.t_max=5 --output " + first).status, 0);
  const auto next = dir / "next.h5";
  const auto p = run("run --quiet --threads 1 --set target.diameter=12 --set run.t_max=6 --initial " + first + " --output " + next);
  ASSERT_EQ(p.status, 0) << p.output;
  auto f = File::open_read(next);
  const auto t = f.read_double("timeseries/t");
  ASSERT_FALSE(t.empty());
  const double t0 = File::open_read(first).open_group("final").attr_double("t");
  EXPECT_GE(t.front(), t0 - 1e-9);  // the first row on the global 0.1 cadence
  EXPECT_LE(t.front(), t0 + 0.1 + 1e-9);
  EXPECT_EQ(f.read_int("final/id").size(), File::open_read(first).read_int("final/id").size());
}
