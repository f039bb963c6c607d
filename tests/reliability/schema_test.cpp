// schema_version (SPEC §11 root attributes): `granjet analyse` refuses run
// files and combined files of a newer schema, naming the file, exit 2.
#include <gtest/gtest.h>

#include <fstream>

#include "tests/reliability/harness.hpp"

namespace granjet::reliability {
namespace {

void bump_schema(const std::string& path, std::int64_t to) {
  auto f = h5::File::open_rw(path);
  f.attr("schema_version", to);
  f.flush();
}

TEST(Schema, RunAndCombinedFilesCarrySchemaVersionOneAndNewerAreRefused) {
  TempDir dir;
  const auto sweep = dir / "s.toml";
  std::ofstream(sweep) << "preset = \"rheology\"\n[set]\n\"jet.grains\" = 300\n\"jet.diameter\" = 4\n"
                          "\"target.diameter\" = 6\n\"run.t_max\" = 12\n\"analysis.window_start\" = 4\n"
                          "\"analysis.window_end\" = 11\n\"output.snapshot_every\" = 0\n"
                          "[axes]\n\"jet.seed\" = [1, 2]\n";
  auto p = sh(kBinary + " ensemble " + sweep + " --jobs 2 --quiet --output " + (dir / "e"));
  ASSERT_EQ(p.status, 0) << p.output;
  const auto run = dir / "e/runs/jet.seed=1.h5", combined = dir / "e/combined.h5";
  for (const auto& f : {run, combined}) {
    EXPECT_EQ(h5::File::open_read(f).attr_int("schema_version"), 1) << f;
    p = granjet("analyse " + f);
    EXPECT_EQ(p.status, 0) << f << "\n" << p.output;
  }
  for (const auto& f : {run, combined}) {
    bump_schema(f, 2);
    p = granjet("analyse " + f);
    EXPECT_EQ(p.status, 2) << f << "\n" << p.output;
    EXPECT_NE(p.output.find(f), std::string::npos) << p.output;
    EXPECT_NE(p.output.find("schema_version 2"), std::string::npos) << p.output;
    EXPECT_NE(p.output.find("newer granjet"), std::string::npos) << p.output;
  }
  // Refused among readable files too: nothing printed but the error.
  p = granjet("analyse " + (dir / "e/runs/jet.seed=2.h5") + " " + run);
  EXPECT_EQ(p.status, 2) << p.output;
  EXPECT_EQ(p.output.find("case "), std::string::npos) << p.output;
}

}  // namespace
}  // namespace granjet::reliability
