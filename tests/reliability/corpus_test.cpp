// Malformed inputs (tests/corpus/INDEX.tsv) through the real binary: each is
// refused with exit 2 and one `granjet: error:` line naming the key or file,
// and nothing is written (SPEC §11 exit codes).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <hdf5.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <sstream>

#include "tests/reliability/harness.hpp"

namespace granjet::reliability {
namespace {

const std::string kCorpus = std::string(GRANJET_SOURCE_DIR) + "/tests/corpus";

struct Case {
  std::string file, kind, expected, args;
};

std::vector<Case> read_index() {
  std::vector<Case> cases;
  std::ifstream in(kCorpus + "/INDEX.tsv");
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> col;
    std::stringstream s(line);
    for (std::string c; std::getline(s, c, '\t');) col.push_back(c);
    col.resize(4);
    cases.push_back({col[0], col[1], col[2], col[3]});
  }
  return cases;
}

// The HDF5 cases of INDEX.tsv, made at run time: a valid block of grains
// with one thing wrong.
using Maker = std::function<void(const std::string& path)>;

void write_string_x(const std::string& path) {
  Snapshot s = grain_block(2);
  write_snapshot(path, s, "final", {"x"});
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  const hid_t t = H5Tcopy(H5T_C_S1);
  H5Tset_size(t, 8);
  const hsize_t n = s.size();
  const hid_t sp = H5Screate_simple(1, &n, nullptr);
  const hid_t d = H5Dcreate2(f, "/final/x", t, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  std::vector<char> text(8 * n, 'a');
  H5Dwrite(d, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, text.data());
  H5Dclose(d), H5Sclose(sp), H5Tclose(t), H5Fclose(f);
}

const std::map<std::string, Maker>& makers() {
  static const std::map<std::string, Maker> m = [] {
    std::map<std::string, Maker> m;
    auto with = [](std::function<void(Snapshot&)> edit, std::set<std::string> skip = {}, int n = 2) {
      return [=](const std::string& path) {
        Snapshot s = grain_block(n);
        edit(s);
        write_snapshot(path, s, "final", skip);
      };
    };
    auto same = [](Snapshot&) {};
    m["truncated"] = [](const std::string& path) {
      write_snapshot(path, grain_block(10));
      fs::resize_file(path, fs::file_size(path) / 2);
    };
    m["no_final"] = [](const std::string& path) { write_snapshot(path, grain_block(2), "snapshots/000000"); };
    for (const char* d : {"id", "type", "x", "v", "w"}) m[std::string("missing_") + d] = with(same, {d});
    const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
    m["nan_x"] = with([=](Snapshot& s) { s.x[4] = nan; });
    m["inf_v"] = with([=](Snapshot& s) { s.v[7] = -inf; });
    m["nan_w"] = with([=](Snapshot& s) { s.w[0] = nan; });
    m["duplicate_ids"] = with([](Snapshot& s) { s.id[5] = s.id[2]; });
    m["negative_id"] = with([](Snapshot& s) { s.id[3] = -4; });
    m["huge_id"] = with([](Snapshot& s) { s.id[3] = 3000000000LL; });
    // Grain 1 moved to 0.6 d from grain 0 along the lattice row: overlap 0.4 d.
    m["overlap_04"] = with([](Snapshot& s) { s.x[5] = s.x[2] + 0.6; });
    m["coincident"] = with([](Snapshot& s) { std::copy(s.x.begin(), s.x.begin() + 3, s.x.begin() + 9); });
    // Either side of a cell boundary (x = 1): a grid that missed neighbouring cells would miss it.
    m["overlap_across_cells"] = [](const std::string& path) {
      Snapshot s;
      s.add(0, {0.98, 0.02, 4.0});
      s.add(1, {1.30, -0.01, 4.03});
      s.add(2, {-5.0, 0.0, 4.0});
      write_snapshot(path, s);
    };
    // One grain of 512 pushed into its neighbour.
    m["overlap_in_block"] = with([](Snapshot& s) { s.x[3 * 300 + 1] += 0.7; }, {}, 8);
    m["only_walls"] = with([](Snapshot& s) { std::fill(s.type.begin(), s.type.end(), 1); });
    m["t_nan"] = with([=](Snapshot& s) { s.t = nan; });
    m["type_short"] = with([](Snapshot& s) { s.type.pop_back(); });
    m["x_two_columns"] = with([](Snapshot& s) {
      std::vector<double> xy;
      for (std::size_t k = 0; k < s.size(); ++k) xy.insert(xy.end(), {s.x[3 * k], s.x[3 * k + 1]});
      s.x = xy;
    });
    m["v_short"] = with([](Snapshot& s) { s.v.resize(s.v.size() - 3); });
    m["x_strings"] = write_string_x;
    m["group_is_dataset"] = with(same);
    m["no_such_group"] = with(same);
    return m;
  }();
  return m;
}

std::string case_name(const testing::TestParamInfo<Case>& info) {
  std::string n = info.param.kind + "_" + info.param.file;
  for (char& c : n)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  return n;
}

class Corpus : public testing::TestWithParam<Case> {};

TEST_P(Corpus, ExitsTwoWithOneMessageNamingTheProblemAndWritesNothing) {
  const Case& c = GetParam();
  TempDir dir;
  std::string input = kCorpus + "/" + c.file, cmd;
  if (c.kind == "config") {
    cmd = "run " + input + " --quiet --output " + (dir / "out.h5");  // no --threads: it would mend run.threads
  } else if (c.kind == "sweep") {
    cmd = "ensemble " + input + " --quiet --jobs 1 --output " + (dir / "ensemble");
  } else {
    ASSERT_EQ(c.kind, "initial") << c.file;
    if (!fs::exists(input)) {
      input = dir / fs::path(c.file).filename().string();
      const auto it = makers().find(fs::path(c.file).stem().string());
      if (it != makers().end()) it->second(input);
    }
    cmd = "run --initial " + input + " --quiet --threads 1 --set target.diameter=0 --set run.t_max=3 --output " +
          (dir / "out.h5");
  }
  cmd += " " + c.args;
  const auto before = dir.listing();
  // A case the binary wrongly accepts would run a whole jet: cut it short
  // (60 s; GRANJET_TEST_TIME_SCALE stretches it for slow builds, e.g. ASan).
  const char* scale_env = std::getenv("GRANJET_TEST_TIME_SCALE");
  const double scale = scale_env ? std::max(1.0, std::atof(scale_env)) : 1.0;
  const Proc p = sh("timeout -s KILL " + std::to_string(int(60 * scale)) + " " + kBinary + " " + cmd);
  EXPECT_EQ(p.status, 2) << cmd << "\n" << p.output;
  const auto lines = lines_of(p.output);
  ASSERT_EQ(lines.size(), 1u) << "one message for a single-problem input:\n" << cmd << "\n" << p.output;
  EXPECT_EQ(lines[0].rfind("granjet: error: ", 0), 0u) << p.output;
  EXPECT_NE(lines[0].find(c.expected), std::string::npos) << "must name '" << c.expected << "':\n" << p.output;
  EXPECT_LT(lines[0].size(), 600u) << "a message, not a dump:\n" << p.output;
  EXPECT_EQ(dir.listing(), before) << "bad input must write nothing: " << cmd;
}

INSTANTIATE_TEST_SUITE_P(Index, Corpus, testing::ValuesIn(read_index()), case_name);

TEST(CorpusIndex, HoldsAtLeastFiftyCasesOfEveryKind) {
  std::map<std::string, int> per_kind;
  for (const auto& c : read_index()) {
    ++per_kind[c.kind];
    if (c.kind != "initial") {
      EXPECT_TRUE(fs::exists(kCorpus + "/" + c.file)) << c.file;
    }
  }
  EXPECT_GE(per_kind["config"] + per_kind["sweep"] + per_kind["initial"], 50);
  EXPECT_GE(per_kind["config"], 20);
  EXPECT_GE(per_kind["sweep"], 20);
  EXPECT_GE(per_kind["initial"], 20);
  // Every stored file is listed, so none is silently skipped.
  for (const char* sub : {"config", "sweep", "initial"})
    for (const auto& e : fs::directory_iterator(kCorpus + "/" + sub)) {
      const std::string rel = std::string(sub) + "/" + e.path().filename().string();
      const auto all = read_index();
      EXPECT_TRUE(std::any_of(all.begin(), all.end(), [&](const Case& c) { return c.file == rel; })) << rel;
    }
}

// The check that refuses overlapping grains accepts what a real run leaves:
// its /final after impact, contacts and all.
TEST(InitialOverlap, RealRunFinalStateIsAccepted) {
  TempDir dir;
  const auto first = dir / "first.h5";
  auto p = granjet("run --quiet --threads 1 --set jet.grains=1500 --set jet.diameter=8 --set target.diameter=10 "
                   "--set run.t_max=6 --set output.checkpoint_every=0 --set output.snapshot_every=0 --output " + first);
  ASSERT_EQ(p.status, 0) << p.output;
  const auto next = dir / "next.h5";
  p = granjet("run --quiet --threads 1 --set target.diameter=10 --set run.t_max=6.5 --initial " + first +
              " --output " + next);
  EXPECT_EQ(p.status, 0) << p.output;
  EXPECT_EQ(h5::File::open_read(next).attr_string("status"), "complete");
}

TEST(InitialOverlap, HandMadeBlockWithoutOverlapIsAccepted) {
  TempDir dir;
  write_snapshot(dir / "block.h5", grain_block(6));
  const auto p = granjet("run --quiet --threads 1 --set target.diameter=0 --set run.t_max=2.2 --initial " +
                         (dir / "block.h5") + " --output " + (dir / "out.h5"));
  EXPECT_EQ(p.status, 0) << p.output;
}

}  // namespace
}  // namespace granjet::reliability
