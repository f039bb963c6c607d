// A full disk or a file-size limit midway (RLIMIT_FSIZE through `ulimit -f`
// in the child): a clear error and exit 1, files already finished intact, no
// truncated file under a final name, and the same command carries on once
// there is room.
#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <iterator>

#include "tests/reliability/harness.hpp"

namespace granjet::reliability {
namespace {

// 500 grains with a snapshot every 0.5: the checkpoint (which carries the
// snapshots) grows from ~0.1 MB to ~2 MB, so a limit in between is hit midway.
const std::string kArgs = "run --quiet --no-table --threads 1 --set jet.grains=500 --set jet.diameter=5 "
                          "--set target.diameter=7 --set run.t_max=20 --set output.snapshot_every=0.5 "
                          "--set output.checkpoint_every=2 ";

// The command under `ulimit -f KIB` (bash counts 1024-byte blocks).
Proc limited(std::size_t kib, const std::string& args) {
  return sh("bash -c 'ulimit -f " + std::to_string(kib) + " && exec " + kBinary + " " + args + "'");
}

std::string bytes_of(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void expect_no_temporaries(const TempDir& dir) {
  for (const auto& f : dir.listing()) EXPECT_EQ(f.find(".tmp-"), std::string::npos) << "left behind: " << f;
}

void expect_same(const std::string& a, const std::string& b) {
  auto fa = h5::File::open_read(a), fb = h5::File::open_read(b);
  for (const char* n : {"final/x", "final/v", "timeseries/kinetic_energy", "ejecta/removed/v", "snapshots/000030/x"}) {
    const auto va = fa.read_double(n), vb = fb.read_double(n);
    ASSERT_EQ(va.size(), vb.size()) << n;
    EXPECT_EQ(std::memcmp(va.data(), vb.data(), va.size() * sizeof(double)), 0) << n;
  }
}

TEST(Disk, FileSizeLimitMidwayFailsCleanlyAndTheSameCommandResumes) {
  TempDir dir;
  const auto ref = dir / "ref.h5";
  ASSERT_EQ(granjet(kArgs + "--output " + ref).status, 0);
  const std::size_t run_kib = fs::file_size(ref) / 1024;
  const auto out = dir / "cut.h5";
  const auto p = limited(run_kib * 6 / 10, kArgs + "--output " + out);
  ASSERT_EQ(p.status, 1) << "a write error is a failure (exit 1), not a crash:\n" << p.output;
  const auto lines = lines_of(p.output);
  ASSERT_EQ(lines.size(), 1u) << p.output;
  EXPECT_NE(lines[0].find("granjet: error: cannot write '" + out), std::string::npos) << p.output;
  EXPECT_NE(lines[0].find("File too large"), std::string::npos) << p.output;
  EXPECT_FALSE(fs::exists(out)) << "no run file under its final name";
  expect_no_temporaries(dir);
  ASSERT_TRUE(fs::exists(out + ".ckpt")) << "the last checkpoint that fitted is kept";
  EXPECT_EQ(h5::File::open_read(out + ".ckpt").attr_string("status"), "running");
  const auto again = granjet(kArgs + "--output " + out);
  ASSERT_EQ(again.status, 0) << again.output;
  EXPECT_FALSE(fs::exists(out + ".ckpt"));
  expect_same(ref, out);
}

TEST(Disk, FailedOverwriteLeavesTheFinishedFileUntouched) {
  TempDir dir;
  const auto out = dir / "done.h5";
  const std::string args = kArgs + "--set output.checkpoint_every=0 --output " + out;
  ASSERT_EQ(granjet(args).status, 0);
  const std::string before = bytes_of(out), xdmf = bytes_of(dir / "done.xdmf");
  const auto p = limited(before.size() / 1024 / 2, args + " --overwrite");
  EXPECT_EQ(p.status, 1) << p.output;
  EXPECT_NE(p.output.find("File too large"), std::string::npos) << p.output;
  EXPECT_TRUE(bytes_of(out) == before) << "the complete file must stay byte for byte";
  EXPECT_TRUE(bytes_of(dir / "done.xdmf") == xdmf);
  EXPECT_EQ(h5::File::open_read(out).attr_string("status"), "complete");
  expect_no_temporaries(dir);
}

TEST(Disk, EnsembleUnderALimitKeepsTheRunsThatFitAndResumesTheOthers) {
  TempDir dir;
  const auto sweep = dir / "s.toml";
  std::ofstream(sweep) << "preset = \"rheology\"\n[set]\n\"jet.grains\" = 500\n\"jet.diameter\" = 5\n"
                          "\"target.diameter\" = 7\n\"output.snapshot_every\" = 0.5\n"
                          "\"output.checkpoint_every\" = 2\n\"analysis.window_start\" = 1\n"
                          "\"analysis.window_end\" = 3.5\n[axes]\n\"run.t_max\" = [4.0, 20.0]\n";
  const auto ens = dir / "e";
  // The t_max = 4 run (~0.5 MB) fits in 1.2 MB; the t_max = 20 one (~2.2 MB) does not.
  auto p = limited(1200, "ensemble " + sweep + " --jobs 2 --output " + ens);
  EXPECT_EQ(p.status, 1) << p.output;
  EXPECT_NE(p.output.find("FAILED run.t_max=20"), std::string::npos) << p.output;
  const auto small = ens + "/runs/run.t_max=4.h5", big = ens + "/runs/run.t_max=20.h5";
  ASSERT_TRUE(fs::exists(small)) << p.output;
  EXPECT_EQ(h5::File::open_read(small).attr_string("status"), "complete");
  EXPECT_FALSE(fs::exists(big)) << "no truncated run file under its final name";
  expect_no_temporaries(dir);
  const auto failed = h5::File::open_read(ens + "/combined.h5").attr_strings("failed");
  EXPECT_EQ(failed, std::vector<std::string>{"run.t_max=20"});
  const std::string small_bytes = bytes_of(small);
  p = sh(kBinary + " ensemble " + sweep + " --jobs 2 --quiet --output " + ens);
  ASSERT_EQ(p.status, 0) << p.output;
  EXPECT_TRUE(bytes_of(small) == small_bytes) << "a finished run is not run again";
  EXPECT_EQ(h5::File::open_read(big).attr_string("status"), "complete");
  EXPECT_TRUE(h5::File::open_read(ens + "/combined.h5").attr_strings("failed").empty());
}

}  // namespace
}  // namespace granjet::reliability
