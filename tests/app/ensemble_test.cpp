// `granjet ensemble` end to end (SPEC §11): --jobs, mpirun and job arrays give
// bitwise the same combined tables; a killed ensemble resumes; a checkpointed
// run restarts bitwise; a bad sweep starts no run.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>

#include "engine/io_hdf5.hpp"

namespace fs = std::filesystem;
using granjet::h5::File;
using granjet::h5::Node;

namespace {

struct Proc {
  int status;
  std::string output;
};

Proc sh(const std::string& cmd) {
  Proc p{0, {}};
  FILE* f = popen((cmd + " 2>&1").c_str(), "r");
  char buf[4096];
  while (std::size_t n = fread(buf, 1, sizeof buf, f)) p.output.append(buf, n);
  const int st = pclose(f);
  p.status = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
  return p;
}

const std::string kBin = GRANJET_BINARY;

struct Dir {
  std::string path;
  Dir() {
    char t[] = "/tmp/granjet_ens_XXXXXX";
    path = mkdtemp(t);
  }
  ~Dir() { fs::remove_all(path); }
  std::string operator/(const std::string& n) const { return (fs::path(path) / n).string(); }
};

// Four small jets: two densities x two seeds, each a few seconds on one core.
void write_sweep(const std::string& path, const std::string& extra = "") {
  std::ofstream(path) << "preset = \"rheology\"\n[set]\n\"jet.grains\" = 800\n\"jet.diameter\" = 5\n"
                         "\"target.diameter\" = 7\n\"run.t_max\" = 25\n\"analysis.window_start\" = 8\n"
                         "\"analysis.window_end\" = 22\n\"output.checkpoint_every\" = 3\n"
                      << extra << "[axes]\n\"jet.phi_tilde\" = [0.4, 0.6]\n\"jet.seed\" = {from = 1, to = 2}\n";
}

// Every dataset under /cases and every attribute of /fits, compared bytewise.
void compare_nodes(const Node& a, const Node& b, const std::string& where) {
  for (const auto& name : a.children()) {
    const std::string path = where + "/" + name;
    ASSERT_TRUE(b.exists(name)) << path;
    const H5O_type_t type = [&] {
      H5O_info_t info;
      H5Oget_info_by_name(a.id(), name.c_str(), &info, H5P_DEFAULT);
      return info.type;
    }();
    if (type == H5O_TYPE_GROUP) {
      compare_nodes(a.open_group(name), b.open_group(name), path);
    } else {
      const auto va = a.read_double(name), vb = b.read_double(name);
      ASSERT_EQ(va.size(), vb.size()) << path;
      EXPECT_EQ(std::memcmp(va.data(), vb.data(), va.size() * sizeof(double)), 0) << path;
    }
  }
  for (const char* attr : {"a", "a_err", "chi2_dof", "mu_0", "mu_0_err"}) {
    if (!a.has_attr(attr)) continue;
    const double x = a.attr_double(attr), y = b.attr_double(attr);
    EXPECT_TRUE(std::memcmp(&x, &y, sizeof x) == 0) << where << "@" << attr << ": " << x << " vs " << y;
  }
}

void expect_same_combined(const std::string& a, const std::string& b) {
  auto fa = File::open_read(a), fb = File::open_read(b);
  ASSERT_TRUE(fa.exists("cases")) << a;
  compare_nodes(fa.open_group("cases"), fb.open_group("cases"), "/cases");
  compare_nodes(fa.open_group("fits"), fb.open_group("fits"), "/fits");
}

std::string mpi_env() { return "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1 "; }

}  // namespace

TEST(Ensemble, JobsMpirunAndArrayTasksGiveBitwiseIdenticalCombinedTables) {
  Dir d;
  const auto sweep = d / "s.toml";
  write_sweep(sweep);
  auto p = sh(kBin + " ensemble " + sweep + " --jobs 2 --quiet --output " + (d / "jobs"));
  ASSERT_EQ(p.status, 0) << p.output;
  ASSERT_TRUE(fs::exists(d / "jobs/combined.h5"));

  if (sh("command -v mpirun").status == 0) {
    p = sh(mpi_env() + "mpirun -np 2 " + kBin + " ensemble " + sweep + " --quiet --output " + (d / "mpi"));
    ASSERT_EQ(p.status, 0) << p.output;
    expect_same_combined(d / "jobs/combined.h5", d / "mpi/combined.h5");
  } else {
    ADD_FAILURE() << "mpirun not found (the set-up installs openmpi-bin)";
  }

  for (int task = 0; task < 2; ++task) {
    p = sh(kBin + " ensemble " + sweep + " --quiet --array-index " + std::to_string(task) +
           " --array-count 2 --output " + (d / "array"));
    ASSERT_EQ(p.status, 0) << p.output;
    if (task == 0) {
      const auto early = sh(kBin + " ensemble " + sweep + " --merge --output " + (d / "array"));
      EXPECT_EQ(early.status, 1) << "merge with missing runs must fail and list them\n" << early.output;
      EXPECT_NE(early.output.find("jet.seed=2"), std::string::npos) << early.output;
    }
  }
  p = sh(kBin + " ensemble " + sweep + " --merge --quiet --output " + (d / "array"));
  ASSERT_EQ(p.status, 0) << p.output;
  expect_same_combined(d / "jobs/combined.h5", d / "array/combined.h5");

  // Rerunning skips every finished run.
  p = sh(kBin + " ensemble " + sweep + " --jobs 2 --output " + (d / "jobs"));
  EXPECT_EQ(p.status, 0);
  EXPECT_NE(p.output.find("4 already complete"), std::string::npos) << p.output;
}

TEST(Ensemble, KilledWithSigkillResumesToTheSameCombinedTables) {
  Dir d;
  const auto sweep = d / "s.toml";
  write_sweep(sweep);
  ASSERT_EQ(sh(kBin + " ensemble " + sweep + " --jobs 2 --quiet --output " + (d / "ref")).status, 0);

  const pid_t pid = fork();
  if (pid == 0) {
    const std::string out = d / "killed";
    execl(kBin.c_str(), kBin.c_str(), "ensemble", sweep.c_str(), "--jobs", "2", "--quiet", "--output", out.c_str(),
          static_cast<char*>(nullptr));
    _exit(127);
  }
  // Kill once some checkpoint exists, i.e. midway through a run.
  bool midway = false;
  for (int k = 0; k < 400 && !midway; ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
    std::error_code ec;
    if (fs::exists(d / "killed/runs", ec))
      for (const auto& e : fs::directory_iterator(d / "killed/runs", ec))
        if (e.path().string().ends_with(".ckpt")) midway = true;
  }
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  if (!midway) GTEST_SKIP() << "no checkpoint appeared before the ensemble finished";
  EXPECT_FALSE(fs::exists(d / "killed/combined.h5"));
  const auto p = sh(kBin + " ensemble " + sweep + " --jobs 2 --quiet --output " + (d / "killed"));
  ASSERT_EQ(p.status, 0) << p.output;
  expect_same_combined(d / "ref/combined.h5", d / "killed/combined.h5");
}

TEST(Ensemble, RunRestartedAtSeveralPointsIsBitwiseTheUninterruptedRun) {
  Dir d;
  const std::string args = " run --quiet --no-table --threads 1 --set jet.grains=800 --set jet.diameter=5 "
                           "--set target.diameter=7 --set run.t_max=25 --set analysis.window_start=8 "
                           "--set analysis.window_end=22 --set output.checkpoint_every=1 --output ";
  ASSERT_EQ(sh(kBin + args + (d / "ref.h5")).status, 0);
  const auto out = d / "cut.h5";
  for (const char* at : {"700", "3100", "6000", "9500"}) {
    const auto p = sh(std::string("GRANJET_INTERRUPT_AT_STEP=") + at + " " + kBin + args + out);
    ASSERT_EQ(p.status, 130) << "interrupt at local step " << at << "\n" << p.output;
  }
  ASSERT_EQ(sh(kBin + args + out).status, 0);
  auto fa = File::open_read(d / "ref.h5"), fb = File::open_read(out);
  compare_nodes(fa.open_group("final"), fb.open_group("final"), "/final");
  compare_nodes(fa.open_group("profiles"), fb.open_group("profiles"), "/profiles");
  compare_nodes(fa.open_group("timeseries"), fb.open_group("timeseries"), "/timeseries");
  compare_nodes(fa.open_group("ejecta"), fb.open_group("ejecta"), "/ejecta");
}

TEST(Ensemble, BadSweepExitsTwoNamingTheProblemAndStartsNoRun) {
  Dir d;
  struct Case {
    std::string text, must_name;
  };
  const std::vector<Case> cases = {
      {"[axes]\n\"jet.phi_tilde\" = []\n", "empty axis"},
      {"[axes]\n\"jet.phitilde\" = [0.5]\n", "jet.phitilde"},
      {"[set]\n\"contact.k_n\" = -1\n", "contact.k_n"},
      {"[axes]\n\"jet.phi_tilde\" = [0.5, 2.0]\n", "jet.phi_tilde"},
      {"[axes\n\"jet.seed\" = [1]\n", "TOML"},
      {"colour = \"blue\"\n", "colour"},
      {"[axes]\n\"jet.seed\" = {from = 3, to = 1}\n", "empty axis"},
  };
  for (const auto& c : cases) {
    const auto sweep = d / "bad.toml";
    std::ofstream(sweep) << c.text;
    const auto p = sh(kBin + " ensemble " + sweep + " --output " + (d / "out"));
    EXPECT_EQ(p.status, 2) << c.text << p.output;
    EXPECT_NE(p.output.find(c.must_name), std::string::npos) << c.text << p.output;
    EXPECT_FALSE(fs::exists(d / "out")) << c.text;
  }
}
