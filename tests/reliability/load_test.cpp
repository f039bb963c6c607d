// Load: a 50-run ensemble of small jets with --jobs 2 finishes with every
// result present, complete and readable, and a combined file over all of it.
#include <gtest/gtest.h>

#include <chrono>
#include <fstream>

#include "tests/reliability/harness.hpp"

namespace granjet::reliability {
namespace {

TEST(Load, FiftyRunEnsembleWithTwoJobsLeavesEveryResultValid) {
  TempDir dir;
  const auto sweep = dir / "load.toml";
  // 300 grains each; 25 seeds x 2 densities = 50 runs, two cases.
  std::ofstream(sweep) << "preset = \"rheology\"\n[set]\n\"jet.grains\" = 300\n\"jet.diameter\" = 4\n"
                          "\"target.diameter\" = 6\n\"run.t_max\" = 14\n\"analysis.window_start\" = 4\n"
                          "\"analysis.window_end\" = 13\n\"output.snapshot_every\" = 0\n"
                          "\"output.checkpoint_every\" = 5\n"
                          "[axes]\n\"jet.phi_tilde\" = [0.5, 0.7]\n\"jet.seed\" = {from = 1, to = 25}\n";
  const auto t0 = std::chrono::steady_clock::now();
  const auto p = sh(kBinary + " ensemble " + sweep + " --jobs 2 --threads-per-run 1 --quiet --output " + (dir / "out"));
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(p.status, 0) << p.output;
  RecordProperty("seconds", std::to_string(secs));
  int runs = 0;
  for (const char* phi : {"0.5", "0.7"})
    for (int seed = 1; seed <= 25; ++seed) {
      const auto path = dir / ("out/runs/jet.phi_tilde=" + std::string(phi) + "__jet.seed=" + std::to_string(seed) + ".h5");
      ASSERT_TRUE(fs::exists(path)) << path;
      auto f = h5::File::open_read(path);
      EXPECT_EQ(f.attr_string("status"), "complete") << path;
      EXPECT_EQ(f.read_int("final/id").size() + f.read_int("ejecta/removed/id").size(),
                300u + std::size_t(f.open_group("constants").attr_int("wall_particles")))
          << "every grain is in the run or removed: " << path;
      EXPECT_FALSE(f.read_double("timeseries/t").empty()) << path;
      EXPECT_FALSE(fs::exists(path + ".ckpt")) << "checkpoint left behind: " << path;
      ++runs;
    }
  EXPECT_EQ(runs, 50);
  for (const auto& e : fs::recursive_directory_iterator(dir / "out"))
    EXPECT_EQ(e.path().string().find(".tmp-"), std::string::npos) << "temporary file left: " << e.path();
  auto c = h5::File::open_read(dir / "out/combined.h5");
  EXPECT_TRUE(c.attr_strings("failed").empty());
  for (const char* cs : {"jet.phi_tilde=0.5", "jet.phi_tilde=0.7"}) {
    ASSERT_TRUE(c.exists(std::string("cases/") + cs)) << cs;
    EXPECT_EQ(c.open_group(std::string("cases/") + cs).attr_strings("runs").size(), 25u) << cs;
  }
  EXPECT_LT(secs, 150.0) << "the load test should stay under ~2 minutes";
}

}  // namespace
}  // namespace granjet::reliability
