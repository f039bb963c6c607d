// SIGINT and SIGTERM during a run and during an ensemble (SPEC §11): exit
// 128 + signal, a checkpoint and a valid file with status interrupted, and
// the same command resumes to the datasets of an uninterrupted run.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <fstream>
#include <thread>

#include "tests/reliability/harness.hpp"

namespace granjet::reliability {
namespace {

// Starts `argv` with stdout and stderr to /dev/null; returns its pid.
pid_t spawn(const std::vector<std::string>& args) {
  const pid_t pid = fork();
  if (pid == 0) {
    freopen("/dev/null", "w", stdout);
    freopen("/dev/null", "w", stderr);
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

bool any_checkpoint(const std::string& dir) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) return false;
  for (const auto& e : fs::recursive_directory_iterator(dir, ec))
    if (e.path().string().ends_with(".ckpt")) return true;
  return false;
}

// Sends `sig` once a checkpoint exists below `watch`; the exit status, or -1
// if the process finished first.
int interrupt_midway(pid_t pid, const std::string& watch, int sig) {
  for (int k = 0; k < 2400; ++k) {
    int st = 0;
    if (waitpid(pid, &st, WNOHANG) == pid) return -1;
    if (any_checkpoint(watch)) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  kill(pid, sig);
  int st = 0;
  waitpid(pid, &st, 0);
  return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
}

void expect_same(const std::string& a, const std::string& b, const std::vector<std::string>& names) {
  auto fa = h5::File::open_read(a), fb = h5::File::open_read(b);
  for (const auto& n : names) {
    const auto va = fa.read_double(n), vb = fb.read_double(n);
    ASSERT_EQ(va.size(), vb.size()) << n;
    EXPECT_EQ(std::memcmp(va.data(), vb.data(), va.size() * sizeof(double)), 0) << a << " vs " << b << ": " << n;
  }
}

const std::vector<std::string> kRunDatasets = {
    "final/x", "final/v", "final/w", "final/id", "timeseries/t", "timeseries/kinetic_energy",
    "timeseries/target_force_z", "timeseries/contacts", "ejecta/removed/v", "analysis/raw/M/sum_fr"};

std::vector<std::string> run_args(const std::string& out) {
  return {kBinary, "run", "--quiet", "--no-table", "--threads", "1", "--set", "jet.grains=600", "--set",
          "jet.diameter=6", "--set", "target.diameter=8", "--set", "run.t_max=60", "--set",
          "output.checkpoint_every=2", "--set", "output.snapshot_every=20", "--output", out};
}

std::string joined(const std::vector<std::string>& args) {
  std::string s;
  for (std::size_t k = 1; k < args.size(); ++k) s += args[k] + " ";
  return s;
}

TEST(Signals, SigtermDuringARunExits143AndTheSameCommandResumesBitwise) {
  TempDir dir;
  const auto ref = dir / "ref.h5", out = dir / "cut/run.h5";
  ASSERT_EQ(granjet(joined(run_args(ref))).status, 0);
  fs::create_directories(dir / "cut");
  const int code = interrupt_midway(spawn(run_args(out)), dir / "cut", SIGTERM);
  if (code == -1) GTEST_SKIP() << "the run finished before a checkpoint was seen";
  ASSERT_EQ(code, 143);
  ASSERT_TRUE(fs::exists(out + ".ckpt"));
  {
    auto f = h5::File::open_read(out);  // valid HDF5, written whole then renamed
    EXPECT_EQ(f.attr_string("status"), "interrupted");
    EXPECT_FALSE(f.read_double("final/x").empty());
  }
  for (const auto& e : fs::directory_iterator(dir / "cut"))
    EXPECT_EQ(e.path().string().find(".tmp-"), std::string::npos) << e.path();
  const auto p = granjet(joined(run_args(out)));
  ASSERT_EQ(p.status, 0) << p.output;
  EXPECT_FALSE(fs::exists(out + ".ckpt"));
  EXPECT_EQ(h5::File::open_read(out).attr_string("status"), "complete");
  expect_same(ref, out, kRunDatasets);
}

// Two short runs so that both are in flight (--jobs 2) when the signal comes.
void write_sweep(const std::string& path) {
  std::ofstream(path) << "preset = \"rheology\"\n[set]\n\"jet.grains\" = 500\n\"jet.diameter\" = 5\n"
                         "\"target.diameter\" = 7\n\"run.t_max\" = 40\n\"analysis.window_start\" = 8\n"
                         "\"analysis.window_end\" = 35\n\"output.checkpoint_every\" = 2\n"
                         "[axes]\n\"jet.seed\" = [1, 2]\n";
}

class EnsembleSignal : public testing::TestWithParam<int> {};

TEST_P(EnsembleSignal, InterruptedEnsembleExitsWithTheSignalAndResumesToTheSameCombinedFile) {
  const int sig = GetParam();
  TempDir dir;
  const auto sweep = dir / "s.toml";
  write_sweep(sweep);
  auto p = sh(kBinary + " ensemble " + sweep + " --jobs 2 --quiet --output " + (dir / "ref"));
  ASSERT_EQ(p.status, 0) << p.output;
  const std::vector<std::string> args = {kBinary, "ensemble", sweep, "--jobs", "2", "--quiet", "--output", dir / "cut"};
  const int code = interrupt_midway(spawn(args), dir / "cut", sig);
  if (code == -1) GTEST_SKIP() << "the ensemble finished before a checkpoint was seen";
  ASSERT_EQ(code, 128 + sig);
  EXPECT_FALSE(fs::exists(dir / "cut/combined.h5")) << "no combined file from an interrupted ensemble";
  int interrupted = 0;
  for (const char* name : {"jet.seed=1", "jet.seed=2"}) {
    const auto run = dir / "cut/runs/" + std::string(name) + ".h5";
    if (!fs::exists(run)) continue;
    const auto status = h5::File::open_read(run).attr_string("status");
    EXPECT_TRUE(status == "interrupted" || status == "complete") << run << ": " << status;
    if (status == "interrupted") {
      ++interrupted;
      EXPECT_TRUE(fs::exists(run + ".ckpt")) << run;
    }
  }
  EXPECT_GE(interrupted, 1) << "a run in flight is interrupted, not lost";
  p = sh(kBinary + " ensemble " + sweep + " --jobs 2 --quiet --output " + (dir / "cut"));
  ASSERT_EQ(p.status, 0) << p.output;
  for (const char* name : {"jet.seed=1", "jet.seed=2"})
    expect_same(dir / "ref/runs/" + std::string(name) + ".h5", dir / "cut/runs/" + std::string(name) + ".h5",
                kRunDatasets);
  expect_same(dir / "ref/combined.h5", dir / "cut/combined.h5",
              {"cases/all/profiles/P", "cases/all/profiles/phi", "cases/all/ejecta/psi_counts"});
}

INSTANTIATE_TEST_SUITE_P(Signal, EnsembleSignal, testing::Values(SIGINT, SIGTERM),
                         [](const testing::TestParamInfo<int>& i) { return i.param == SIGINT ? "Sigint" : "Sigterm"; });

}  // namespace
}  // namespace granjet::reliability
