// Configuration (SPEC §11, presets §8): defaults, layering, errors, ranges,
// canonical text, config_hash and the derived contact constants (§3, §9).
#include "engine/config.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <initializer_list>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "engine/errors.hpp"

namespace granjet {
namespace {

Config with_sets(std::initializer_list<const char*> sets, const std::string& preset = "rheology") {
  ConfigBuilder b;
  b.preset(preset);
  for (const char* s : sets) b.set(s);
  return b.resolve();
}

Config from_text(const std::string& text) {
  ConfigBuilder b;
  b.text(text, "test.toml");
  return b.resolve();
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

// The messages of the BadInput that `f` throws; fails the test if none.
template <class F>
std::vector<std::string> bad_input_messages(F&& f) {
  try {
    f();
  } catch (const BadInput& e) {
    return e.messages();
  }
  ADD_FAILURE() << "no BadInput thrown";
  return {};
}

template <class F>
std::string bad_input(F&& f) {
  const auto m = bad_input_messages(f);
  std::string s;
  for (const auto& x : m) s += x + "\n";
  return s;
}

TEST(Config, DefaultsAreSpecValues) {
  const Config c = ConfigBuilder().resolve();
  EXPECT_EQ(c.preset, "rheology");
  EXPECT_DOUBLE_EQ(c.contact.k_n, 498.0);
  EXPECT_DOUBLE_EQ(c.contact.eta_n, 2.88);
  EXPECT_DOUBLE_EQ(c.contact.k_t, 99.6);
  EXPECT_DOUBLE_EQ(c.contact.eta_t, 1.44);
  EXPECT_DOUBLE_EQ(c.contact.mu, 0.2);
  ASSERT_TRUE(c.integration.dt_fraction.has_value());
  EXPECT_DOUBLE_EQ(*c.integration.dt_fraction, 0.02);
  EXPECT_FALSE(c.integration.dt.has_value());
  EXPECT_DOUBLE_EQ(c.neighbour.skin, 0.3);
  EXPECT_DOUBLE_EQ(c.jet.diameter, 10.0);
  EXPECT_DOUBLE_EQ(c.jet.phi_tilde, 0.5);
  EXPECT_EQ(c.jet.grains, 20000);
  EXPECT_EQ(c.jet.seed, 1);
  EXPECT_DOUBLE_EQ(c.jet.z_start, 1.5);
  EXPECT_DOUBLE_EQ(c.target.diameter, 22.0);
  EXPECT_DOUBLE_EQ(c.target.k_p, 10.0);
  EXPECT_DOUBLE_EQ(c.target.eta_p, 14.4);
  EXPECT_EQ(c.target.rotation, Rotation::Free);
  EXPECT_FALSE(c.domain.r_out.has_value());
  EXPECT_FALSE(c.domain.z_min.has_value());
  EXPECT_FALSE(c.run.t_max.has_value());
  EXPECT_FALSE(c.run.steps.has_value());
  EXPECT_EQ(c.run.threads, 0);
  EXPECT_EQ(c.run.kernel, KernelChoice::Auto);
  EXPECT_TRUE(c.run.rigid_jet);
  EXPECT_FALSE(c.analysis.dz.has_value());
  EXPECT_FALSE(c.analysis.dr.has_value());
  EXPECT_EQ(c.analysis.bins, 6);
  EXPECT_DOUBLE_EQ(c.analysis.sample_every, 0.1);
  EXPECT_FALSE(c.analysis.window_start.has_value());
  EXPECT_FALSE(c.analysis.window_end.has_value());
  EXPECT_EQ(c.analysis.blocks, 10);
  EXPECT_FALSE(c.analysis.e_eff.has_value());
  EXPECT_EQ(c.analysis.psi_bins, 90);
  EXPECT_EQ(c.analysis.contact_binning, ContactBinning::ContactPoint);
  EXPECT_EQ(c.output.file, "granjet.h5");
  EXPECT_DOUBLE_EQ(c.output.timeseries_every, 0.1);
  EXPECT_DOUBLE_EQ(c.output.snapshot_every, 100.0);
  EXPECT_DOUBLE_EQ(c.output.checkpoint_every, 50.0);
}

TEST(Config, KeysAreSortedAndCompleteAsSpecLists) {
  const std::vector<std::string> expected{
      "analysis.bins", "analysis.blocks", "analysis.contact_binning", "analysis.dr", "analysis.dz",
      "analysis.e_eff", "analysis.psi_bins", "analysis.sample_every", "analysis.window_end",
      "analysis.window_start", "contact.eta_n", "contact.eta_t", "contact.k_n", "contact.k_t",
      "contact.mu", "domain.r_out", "domain.z_min", "integration.dt", "integration.dt_fraction",
      "jet.diameter", "jet.grains", "jet.phi_tilde", "jet.seed", "jet.z_start", "neighbour.skin",
      "output.checkpoint_every", "output.file", "output.snapshot_every", "output.timeseries_every",
      "run.kernel", "run.rigid_jet", "run.steps", "run.t_max", "run.threads", "target.diameter",
      "target.eta_p", "target.k_p", "target.rotation"};
  auto sorted = expected;
  std::sort(sorted.begin(), sorted.end());
  ASSERT_EQ(sorted, expected);
  EXPECT_EQ(config_keys(), expected);
}

TEST(Config, PresetsSetSpecGeometries) {
  const Config cone = with_sets({}, "cone");
  EXPECT_EQ(cone.preset, "cone");
  EXPECT_DOUBLE_EQ(cone.jet.diameter, 4.5);
  EXPECT_DOUBLE_EQ(cone.target.diameter, 3.6);
  EXPECT_EQ(cone.jet.grains, 4000);
  EXPECT_DOUBLE_EQ(cone.jet.phi_tilde, 0.5);
  EXPECT_DOUBLE_EQ(cone.contact.mu, 0.2);

  const Config sheet = with_sets({}, "sheet");
  EXPECT_EQ(sheet.preset, "sheet");
  EXPECT_DOUBLE_EQ(sheet.jet.diameter, 4.5);
  EXPECT_DOUBLE_EQ(sheet.target.diameter, 11.25);
  EXPECT_EQ(sheet.jet.grains, 4000);
  EXPECT_DOUBLE_EQ(sheet.jet.phi_tilde, 0.5);
  EXPECT_DOUBLE_EQ(sheet.contact.mu, 0.2);

  EXPECT_EQ(with_sets({}, "rheology"), ConfigBuilder().resolve());
}

TEST(Config, UnknownPresetNamesItAndListsValidOnes) {
  const auto msg = bad_input([] { ConfigBuilder().preset("fountain"); });
  EXPECT_TRUE(contains(msg, "fountain")) << msg;
  EXPECT_TRUE(contains(msg, "cone")) << msg;
  EXPECT_TRUE(contains(msg, "rheology")) << msg;
  EXPECT_TRUE(contains(msg, "sheet")) << msg;
}

TEST(Config, LaterLayersReplaceEarlierOnes) {
  ConfigBuilder b;
  b.preset("cone");
  b.text("[jet]\ndiameter = 6.0\ngrains = 500\n[target]\ndiameter = 5.0\n", "a.toml");
  b.text("[jet]\ngrains = 600\n", "b.toml");
  b.set("jet.diameter=7");
  b.set("jet.diameter=8.5");
  const Config c = b.resolve();
  EXPECT_DOUBLE_EQ(c.jet.diameter, 8.5);    // last --set
  EXPECT_EQ(c.jet.grains, 600);             // second file over first
  EXPECT_DOUBLE_EQ(c.target.diameter, 5.0); // file over preset
  EXPECT_DOUBLE_EQ(c.jet.phi_tilde, 0.5);   // preset kept where not overridden
  EXPECT_EQ(c.preset, "cone");
}

TEST(Config, PresetIsTheBaseWhenCalledLast) {
  ConfigBuilder b;
  b.set("jet.diameter=6");
  b.preset("sheet");
  const Config c = b.resolve();
  EXPECT_DOUBLE_EQ(c.jet.diameter, 6.0);
  EXPECT_DOUBLE_EQ(c.target.diameter, 11.25);
}

TEST(Config, FileLayerIsRead) {
  const std::string path = ::testing::TempDir() + "granjet_config_test.toml";
  {
    std::ofstream f(path);
    f << "[contact]\nmu = 0.0\n[run]\nrigid_jet = false\nkernel = \"scalar\"\n";
  }
  ConfigBuilder b;
  b.file(path);
  const Config c = b.resolve();
  std::remove(path.c_str());
  EXPECT_DOUBLE_EQ(c.contact.mu, 0.0);
  EXPECT_FALSE(c.run.rigid_jet);
  EXPECT_EQ(c.run.kernel, KernelChoice::Scalar);
}

TEST(Config, MissingOrMalformedFileNamesTheFile) {
  const std::string missing = ::testing::TempDir() + "granjet_no_such_config.toml";
  const auto m1 = bad_input([&] { ConfigBuilder().file(missing); });
  EXPECT_TRUE(contains(m1, missing)) << m1;
  const auto m2 = bad_input([] { ConfigBuilder().text("[contact\nk_n = 1", "broken.toml"); });
  EXPECT_TRUE(contains(m2, "broken.toml")) << m2;
}

TEST(Config, DerivedDefaultsFollowTheirBase) {
  const Config c = with_sets({"contact.k_n=1000", "contact.eta_n=3"});
  EXPECT_DOUBLE_EQ(c.contact.k_t, 200.0);
  EXPECT_DOUBLE_EQ(c.contact.eta_t, 1.5);
  EXPECT_DOUBLE_EQ(c.target.eta_p, 15.0);
  // Given in an earlier layer: kept when the base changes later.
  const Config d = with_sets({"contact.k_t=50", "contact.eta_t=1", "target.eta_p=2", "contact.k_n=1000"});
  EXPECT_DOUBLE_EQ(d.contact.k_t, 50.0);
  EXPECT_DOUBLE_EQ(d.contact.eta_t, 1.0);
  EXPECT_DOUBLE_EQ(d.target.eta_p, 2.0);
}

TEST(Config, ExclusivePairLaterLayerReplaces) {
  ConfigBuilder b;
  b.text("[integration]\ndt_fraction = 0.01\n[run]\nt_max = 100.0\n", "a.toml");
  b.set("integration.dt=0.001");
  b.set("run.steps=10");
  const Config c = b.resolve();
  EXPECT_FALSE(c.integration.dt_fraction.has_value());
  ASSERT_TRUE(c.integration.dt.has_value());
  EXPECT_DOUBLE_EQ(*c.integration.dt, 0.001);
  EXPECT_FALSE(c.run.t_max.has_value());
  ASSERT_TRUE(c.run.steps.has_value());
  EXPECT_EQ(*c.run.steps, 10);

  const Config d = with_sets({"integration.dt=0.001", "run.steps=10", "integration.dt_fraction=0.05",
                              "run.t_max=3"});
  EXPECT_FALSE(d.integration.dt.has_value());
  EXPECT_DOUBLE_EQ(d.integration.dt_fraction.value_or(0), 0.05);
  EXPECT_FALSE(d.run.steps.has_value());
  EXPECT_DOUBLE_EQ(d.run.t_max.value_or(0), 3.0);
}

TEST(Config, ExclusivePairInOneLayerNamesBothKeys) {
  const auto m1 = bad_input_messages(
      [] { from_text("[integration]\ndt = 0.001\ndt_fraction = 0.01\n"); });
  ASSERT_EQ(m1.size(), 1u);
  EXPECT_TRUE(contains(m1[0], "integration.dt ")) << m1[0];
  EXPECT_TRUE(contains(m1[0], "integration.dt_fraction")) << m1[0];
  const auto m2 = bad_input_messages([] { from_text("[run]\nt_max = 5.0\nsteps = 10\n"); });
  ASSERT_EQ(m2.size(), 1u);
  EXPECT_TRUE(contains(m2[0], "run.t_max")) << m2[0];
  EXPECT_TRUE(contains(m2[0], "run.steps")) << m2[0];
}

TEST(Config, UnknownKeySuggestsTheClosest) {
  const auto m1 = bad_input([] { from_text("[contact]\nkn = 500.0\n"); });
  EXPECT_TRUE(contains(m1, "contact.kn")) << m1;
  EXPECT_TRUE(contains(m1, "did you mean contact.k_n?")) << m1;
  const auto m2 = bad_input([] { with_sets({"jet.mu=0.1"}); });
  EXPECT_TRUE(contains(m2, "contact.mu")) << m2;
  const auto m3 = bad_input([] { from_text("[contct]\nk_n = 500.0\n"); });
  EXPECT_TRUE(contains(m3, "contct")) << m3;
  EXPECT_TRUE(contains(m3, "contact.k_n")) << m3;
  const auto m4 = bad_input([] { from_text("k_n = 500.0\n"); });
  EXPECT_TRUE(contains(m4, "k_n")) << m4;
  EXPECT_TRUE(contains(m4, "contact.k_n")) << m4;
  const auto m5 = bad_input([] { from_text("[nonsense]\n"); });
  EXPECT_TRUE(contains(m5, "nonsense")) << m5;
}

TEST(Config, EveryBadKeyOfAFileGetsItsOwnMessage) {
  const auto m = bad_input_messages([] {
    from_text("[contact]\nkn = 1.0\nmu = \"x\"\n[jet]\ngrains = 1.5\n");
  });
  ASSERT_EQ(m.size(), 3u);
  EXPECT_TRUE(contains(m[0] + m[1] + m[2], "contact.kn"));
  EXPECT_TRUE(contains(m[0] + m[1] + m[2], "contact.mu"));
  EXPECT_TRUE(contains(m[0] + m[1] + m[2], "jet.grains"));
}

TEST(Config, SetNeedsSectionDotKeyEqualsValue) {
  for (const char* arg : {"contact.k_n", "k_n=5"}) {
    const auto m = bad_input([&] { ConfigBuilder().set(arg); });
    EXPECT_TRUE(contains(m, arg)) << m;
    EXPECT_TRUE(contains(m, "section.key=value")) << m;
  }
}

TEST(Config, SetValueIsTomlElseString) {
  const Config c = with_sets({"output.file=runs/a b.h5", "run.kernel=avx2", "target.rotation=\"locked\"",
                              "analysis.contact_binning=grain_centre", "run.rigid_jet=false",
                              "jet.seed=7"});
  EXPECT_EQ(c.output.file, "runs/a b.h5");
  EXPECT_EQ(c.run.kernel, KernelChoice::Avx2);
  EXPECT_EQ(c.target.rotation, Rotation::Locked);
  EXPECT_EQ(c.analysis.contact_binning, ContactBinning::GrainCentre);
  EXPECT_FALSE(c.run.rigid_jet);
  EXPECT_EQ(c.jet.seed, 7);
  EXPECT_EQ(with_sets({"output.file=2024"}).output.file, "2024");
  ConfigBuilder b;
  b.set_value("jet.phi_tilde", "0.7", "axis jet.phi_tilde");
  EXPECT_DOUBLE_EQ(b.resolve().jet.phi_tilde, 0.7);
}

TEST(Config, IntegerAcceptedWhereFloatExpected) {
  const Config c = from_text("[contact]\nk_n = 500\n[target]\ndiameter = 0\n");
  EXPECT_DOUBLE_EQ(c.contact.k_n, 500.0);
  EXPECT_DOUBLE_EQ(c.target.diameter, 0.0);
}

TEST(Config, WrongTypesAreBadInput) {
  struct Case {
    const char* set;
    const char* key;
    const char* says;
  };
  const Case cases[] = {
      {"jet.grains=4000.5", "jet.grains", "integer"},
      {"jet.grains=4000.0", "jet.grains", "integer"},
      {"run.steps=1e3", "run.steps", "integer"},
      {"contact.k_n=abc", "contact.k_n", "number"},
      {"contact.k_n=[1, 2]", "contact.k_n", "number"},
      {"run.rigid_jet=1", "run.rigid_jet", "true or false"},
      {"run.rigid_jet=yes", "run.rigid_jet", "true or false"},
      {"run.kernel=sse", "run.kernel", "\"avx512\""},
      {"target.rotation=fixed", "target.rotation", "\"locked\""},
      {"analysis.contact_binning=centre", "analysis.contact_binning", "\"grain_centre\""},
      {"jet.grains=99999999999999999999", "jet.grains", "64-bit"},
  };
  for (const auto& tc : cases) {
    SCOPED_TRACE(tc.set);
    const auto m = bad_input_messages([&] { with_sets({tc.set}); });
    ASSERT_EQ(m.size(), 1u);
    EXPECT_TRUE(contains(m[0], tc.key)) << m[0];
    EXPECT_TRUE(contains(m[0], tc.says)) << m[0];
  }
  // A --set string key takes the text itself; a file must give a string.
  EXPECT_EQ(with_sets({"output.file=[1]"}).output.file, "[1]");
  for (const char* t : {"[output]\nfile = 3\n", "[output]\nfile = [1]\n", "[run]\nkernel = 2\n"}) {
    const auto m = bad_input([&] { from_text(t); });
    EXPECT_TRUE(contains(m, t[1] == 'o' ? "output.file" : "run.kernel")) << m;
  }
}

TEST(Config, NonFiniteNumbersAreBadInput) {
  for (const char* v : {"nan", "+nan", "-nan", "inf", "-inf", "+inf", "1e400", "-1e400", "1_0e400"}) {
    SCOPED_TRACE(v);
    const std::string set = std::string("contact.k_n=") + v;
    const auto m1 = bad_input_messages([&] { with_sets({set.c_str()}); });
    ASSERT_EQ(m1.size(), 1u);
    EXPECT_TRUE(contains(m1[0], "contact.k_n")) << m1[0];
    EXPECT_TRUE(contains(m1[0], "finite")) << m1[0];
    const auto m2 = bad_input_messages([&] { from_text(std::string("[contact]\nk_n = ") + v + "\n"); });
    ASSERT_EQ(m2.size(), 1u);
    EXPECT_TRUE(contains(m2[0], "contact.k_n")) << m2[0];
    EXPECT_TRUE(contains(m2[0], "finite")) << m2[0];
  }
  const auto m = bad_input([] { with_sets({"jet.grains=inf"}); });
  EXPECT_TRUE(contains(m, "jet.grains")) << m;
}

// One row per rule of SPEC §11; `bad` rows give exactly one message naming
// the key, `ok` rows sit on the allowed side of the boundary.
TEST(Config, RangeRules) {
  struct Row {
    std::vector<const char*> sets;
    const char* key;  // nullptr: accepted
  };
  const Row rows[] = {
      {{"contact.k_n=0"}, "contact.k_n"},
      {{"contact.k_n=-5"}, "contact.k_n"},
      {{"contact.k_t=0"}, "contact.k_t"},
      {{"contact.k_t=0", "contact.mu=0"}, nullptr},
      {{"contact.eta_n=-0.1"}, "contact.eta_n"},
      {{"contact.eta_n=0"}, nullptr},
      {{"contact.eta_t=-1"}, "contact.eta_t"},
      {{"contact.eta_t=0"}, nullptr},
      {{"target.k_p=-1"}, "target.k_p"},
      {{"target.k_p=0"}, nullptr},
      {{"target.eta_p=-1"}, "target.eta_p"},
      {{"contact.mu=-0.1"}, "contact.mu"},
      {{"contact.mu=0"}, nullptr},
      {{"contact.eta_n=40"}, "contact.eta_n"},
      {{"jet.phi_tilde=0"}, "jet.phi_tilde"},
      {{"jet.phi_tilde=1.01"}, "jet.phi_tilde"},
      {{"jet.phi_tilde=1"}, nullptr},
      {{"jet.diameter=0"}, "jet.diameter"},
      {{"target.diameter=-1"}, "target.diameter"},
      {{"target.diameter=0"}, nullptr},
      {{"jet.grains=0"}, "jet.grains"},
      {{"jet.grains=1"}, nullptr},
      {{"jet.seed=-1"}, "jet.seed"},
      {{"jet.seed=0"}, nullptr},
      {{"jet.z_start=1"}, "jet.z_start"},
      {{"jet.z_start=1.01"}, nullptr},
      {{"integration.dt_fraction=0"}, "integration.dt_fraction"},
      {{"integration.dt_fraction=0.11"}, "integration.dt_fraction"},
      {{"integration.dt_fraction=0.1"}, nullptr},
      {{"integration.dt=0"}, "integration.dt"},
      {{"integration.dt=-0.001"}, "integration.dt"},
      {{"integration.dt=0.0101"}, "integration.dt"},  // t_c / 10 = 0.009996
      {{"integration.dt=0.0099"}, nullptr},
      {{"neighbour.skin=0"}, "neighbour.skin"},
      {{"analysis.dz=0"}, "analysis.dz"},
      {{"analysis.dr=-1"}, "analysis.dr"},
      {{"analysis.bins=0"}, "analysis.bins"},
      {{"analysis.blocks=1"}, "analysis.blocks"},
      {{"analysis.blocks=2"}, nullptr},
      {{"analysis.e_eff=0"}, "analysis.e_eff"},
      {{"analysis.e_eff=1.1"}, "analysis.e_eff"},
      {{"analysis.e_eff=1"}, nullptr},
      {{"analysis.psi_bins=0"}, "analysis.psi_bins"},
      {{"analysis.sample_every=0"}, "analysis.sample_every"},
      {{"analysis.window_start=10", "analysis.window_end=5"}, "analysis.window_end"},
      {{"analysis.window_start=10", "analysis.window_end=15"}, nullptr},
      {{"contact.mu=2"}, "analysis.e_eff"},  // e_bar > 1 asks for e_eff
      {{"contact.mu=2", "analysis.e_eff=0.5"}, nullptr},
      {{"contact.eta_n=30"}, "analysis.e_eff"},  // e_bar < 0
      {{"contact.eta_n=30", "contact.mu=0"}, nullptr},
      {{"run.t_max=0"}, "run.t_max"},
      {{"run.steps=0"}, "run.steps"},
      {{"run.steps=1"}, nullptr},
      {{"run.threads=0"}, "run.threads"},
      {{"run.threads=-2"}, "run.threads"},
      {{"run.threads=1"}, nullptr},
      {{"output.timeseries_every=0"}, "output.timeseries_every"},
      {{"output.snapshot_every=-1"}, "output.snapshot_every"},
      {{"output.snapshot_every=0"}, nullptr},
      {{"output.checkpoint_every=-1"}, "output.checkpoint_every"},
      {{"output.checkpoint_every=0"}, nullptr},
      {{"domain.r_out=0"}, "domain.r_out"},
      {{"domain.r_out=0.5", "domain.z_min=-100"}, nullptr},
      {{"output.file=\"\""}, "output.file"},
  };
  for (const auto& row : rows) {
    std::string trace;
    for (const char* s : row.sets) trace += std::string(s) + " ";
    SCOPED_TRACE(trace);
    ConfigBuilder b;
    for (const char* s : row.sets) b.set(s);
    if (!row.key) {
      EXPECT_NO_THROW(b.resolve());
      continue;
    }
    const auto m = bad_input_messages([&] { b.resolve(); });
    ASSERT_EQ(m.size(), 1u) << (m.empty() ? "" : m[0]);
    EXPECT_TRUE(contains(m[0], row.key)) << m[0];
  }
}

TEST(Config, RangeMessageNamesValueAndRule) {
  const auto m = bad_input_messages([] { with_sets({"jet.phi_tilde=1.5"}); });
  ASSERT_EQ(m.size(), 1u);
  EXPECT_TRUE(contains(m[0], "jet.phi_tilde = 1.5")) << m[0];
  EXPECT_TRUE(contains(m[0], "(0, 1]")) << m[0];
  EXPECT_TRUE(contains(m[0], "--set jet.phi_tilde=1.5")) << m[0];
}

TEST(Config, EveryRangeViolationIsReported) {
  const auto m = bad_input_messages([] {
    with_sets({"contact.k_n=-1", "jet.grains=0", "analysis.blocks=1", "output.snapshot_every=-1"});
  });
  EXPECT_EQ(m.size(), 4u);
}

TEST(Config, EtaNAtOrAboveCriticalHasNoBounce) {
  const double k_n = 498.0;
  char at[64];
  std::snprintf(at, sizeof at, "contact.eta_n=%.17g", std::sqrt(2.0 * k_n));
  const auto m = bad_input_messages([&] { with_sets({at}); });
  ASSERT_EQ(m.size(), 1u);
  EXPECT_TRUE(contains(m[0], "contact.eta_n")) << m[0];
  EXPECT_TRUE(contains(m[0], "no bounce")) << m[0];
  // Just below: accepted when mu = 0 (e tends to 0, so e_bar would be < 0).
  ConfigBuilder b;
  b.set_value("contact.eta_n", std::to_string(std::sqrt(2.0 * k_n) - 1e-3), "test");
  b.set("contact.mu=0");
  EXPECT_NO_THROW(b.resolve());
}

Config unusual_config() {
  ConfigBuilder b;
  b.preset("cone");
  b.text(R"([contact]
k_n = 123456789.125
eta_n = 0.30000000000000004
mu = 0.0
[integration]
dt = 1e-7
[jet]
diameter = 10
seed = 42
[domain]
r_out = 1e22
z_min = -5
[run]
steps = 123456
threads = 3
kernel = "avx512"
rigid_jet = true
[analysis]
window_start = 12.5
window_end = 99.75
e_eff = 0.616
contact_binning = "grain_centre"
dz = 4
dr = 2.2
[target]
rotation = "locked"
[output]
file = "out \"q\" \\ dir/é.h5"
snapshot_every = 0
)",
         "unusual.toml");
  return b.resolve();
}

TEST(Config, CanonicalTextRoundTripsExactly) {
  for (const Config& c : {ConfigBuilder().resolve(), unusual_config(), with_sets({}, "sheet")}) {
    const std::string text = canonical_text(c);
    const Config back = config_from_canonical(text);
    EXPECT_EQ(back, c) << text;
    EXPECT_EQ(canonical_text(back), text);
  }
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> k(100.0, 1e4), f(0.001, 1.0);
  for (int i = 0; i < 200; ++i) {
    Config c = ConfigBuilder().resolve();
    c.contact.k_n = k(rng);
    c.contact.k_t = k(rng);
    c.jet.phi_tilde = f(rng);
    c.analysis.sample_every = f(rng) * 1e-3;
    const Config back = config_from_canonical(canonical_text(c));
    ASSERT_EQ(back, c) << canonical_text(c);
  }
}

TEST(Config, CanonicalTextIsSortedTomlWithFloatsAsFloats) {
  const std::string t = canonical_text(ConfigBuilder().resolve());
  EXPECT_EQ(t.rfind("preset = \"rheology\"\n", 0), 0u) << t;
  EXPECT_TRUE(contains(t, "\n[jet]\ndiameter = 10.0\ngrains = 20000\nphi_tilde = 0.5\nseed = 1\nz_start = 1.5\n")) << t;
  EXPECT_TRUE(contains(t, "dt_fraction = 0.02\n")) << t;
  EXPECT_TRUE(contains(t, "rigid_jet = true\n")) << t;
  EXPECT_TRUE(contains(t, "rotation = \"free\"\n")) << t;
  EXPECT_FALSE(contains(t, "threads")) << t;  // 0, all cores: unset
  EXPECT_FALSE(contains(t, "[domain]")) << t;
  std::vector<std::string> sections;
  for (std::size_t p = t.find("\n["); p != std::string::npos; p = t.find("\n[", p + 1))
    sections.push_back(t.substr(p + 2, t.find(']', p) - p - 2));
  EXPECT_TRUE(std::is_sorted(sections.begin(), sections.end()));
  EXPECT_EQ(sections.size(), 8u);

  const std::string h = canonical_text(unusual_config(), true);
  EXPECT_FALSE(contains(h, "[output]")) << h;
  EXPECT_FALSE(contains(h, "threads")) << h;
  EXPECT_FALSE(contains(h, "kernel")) << h;
  EXPECT_TRUE(contains(h, "rigid_jet = true")) << h;
  EXPECT_TRUE(contains(h, "r_out = 1e+22")) << h;
  EXPECT_TRUE(contains(h, "k_n = 123456789.125")) << h;
}

std::string fnv1a64_hex(const std::string& s) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  for (const unsigned char c : s) h = (h ^ c) * 0x100000001b3ull;
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

TEST(Config, HashIsFnv1aOfHashTextAndIgnoresRunAndOutputChoices) {
  const Config base = ConfigBuilder().resolve();
  const std::string h = config_hash(base);
  EXPECT_EQ(h.size(), 16u);
  EXPECT_EQ(h, fnv1a64_hex(canonical_text(base, true)));
  EXPECT_EQ(h, config_hash(ConfigBuilder().resolve()));
  EXPECT_EQ(h, config_hash(config_from_canonical(canonical_text(base))));
  EXPECT_EQ(h, config_hash(with_sets({"run.threads=4", "output.file=x.h5", "run.kernel=scalar",
                                      "output.snapshot_every=0"})));
  EXPECT_NE(h, config_hash(with_sets({"contact.mu=0.25"})));
  EXPECT_NE(h, config_hash(with_sets({"jet.seed=2"})));
  EXPECT_NE(h, config_hash(with_sets({"run.rigid_jet=false"})));
  // Derived values equal to given ones: the same configuration, the same hash.
  char k_t[64];
  std::snprintf(k_t, sizeof k_t, "contact.k_t=%.17g", 0.2 * base.contact.k_n);
  EXPECT_EQ(h, config_hash(with_sets({k_t, "integration.dt_fraction=0.02"})));
}

TEST(ContactConstants, DefaultsGiveSpecRestitutionAndDuration) {
  const Config c = ConfigBuilder().resolve();
  const ContactConstants k = contact_constants(c);
  // SPEC quotes t_c = 0.0999 truncated (0.099962), e = 0.750 rounded (0.74984).
  EXPECT_NEAR(k.e, 0.750, 5e-4);
  EXPECT_EQ(std::floor(k.t_c * 1e4), 999.0);
  EXPECT_NEAR(k.omega * k.t_c, std::numbers::pi, 1e-12);
  EXPECT_DOUBLE_EQ(k.dt, 0.02 * k.t_c);
  // e_bar of the computed e = 0.74984; SPEC's 0.61584 uses e rounded to 0.75.
  EXPECT_NEAR(k.e_eff, 0.6157, 5e-5);
  EXPECT_NEAR(k.e_eff, k.e - std::numbers::pi / 2 * 0.2 + 4.5 * 0.04, 1e-15);
}

TEST(ContactConstants, GivenValuesWinAndFrictionlessUsesE) {
  const ContactConstants f = contact_constants(with_sets({"contact.mu=0"}));
  EXPECT_EQ(f.e_eff, f.e);
  const ContactConstants g = contact_constants(with_sets({"analysis.e_eff=0.616", "integration.dt=0.001"}));
  EXPECT_EQ(g.e_eff, 0.616);
  EXPECT_EQ(g.dt, 0.001);
  const ContactConstants h = contact_constants(with_sets({"integration.dt_fraction=0.05"}));
  EXPECT_DOUBLE_EQ(h.dt, 0.05 * h.t_c);
}

}  // namespace
}  // namespace granjet
