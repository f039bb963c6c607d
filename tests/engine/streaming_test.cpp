// Streaming analysis against an offline recomputation (SPEC §9): a real jet's
// samples dumped inside the step and re-summed here by a plain implementation;
// and a real `granjet run` whose /profiles are finite under the target, read
// back by `granjet analyse` and drawn by `granjet plot` (SPEC §10, §11).
#include <gtest/gtest.h>
#include <omp.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <string>
#include <vector>

#include "engine/analyser.hpp"
#include "engine/sampling.hpp"
#include "engine/config.hpp"
#include "engine/derived.hpp"
#include "engine/io_hdf5.hpp"
#include "engine/rheology.hpp"
#include "engine/simulation.hpp"

namespace granjet {
namespace {

namespace fs = std::filesystem;
using V3 = std::array<double, 3>;

// ---- the sample dumps ----

/// One sample as the observer saw it: every live particle by id (grains with
/// their velocity), and the touching pairs with the force on i and the
/// contact point, all at the force time level.
struct Dump {
  double t = 0;
  std::int64_t global_step = 0;
  std::vector<std::uint32_t> grain_id;
  std::vector<V3> grain_x, grain_v;
  std::vector<V3> pos_by_id;           // every live particle, indexed by id (NaN where none)
  std::vector<std::uint8_t> is_wall_by_id;
  struct Contact {
    std::uint32_t id_i, id_j;
    V3 f, midpoint;
  };
  std::vector<Contact> contacts;
};

Dump take_dump(const Simulation& sim) {
  const auto& ps = sim.particles();
  const auto& pl = sim.pairs();
  Dump d;
  d.t = sim.time();
  d.global_step = sim.global_step();
  std::uint32_t max_id = 0;
  for (std::size_t s = 0; s < ps.size(); ++s) max_id = std::max(max_id, ps.id[s]);
  const double nan = std::nan("");
  d.pos_by_id.assign(max_id + 1, V3{nan, nan, nan});
  d.is_wall_by_id.assign(max_id + 1, 0);
  for (std::size_t s = 0; s < ps.size(); ++s) {
    const bool wall = s < ps.n_wall;
    if (!wall && !ps.alive[s]) continue;
    const V3 x{ps.x[s], ps.y[s], ps.z[s]};
    d.pos_by_id[ps.id[s]] = x;
    d.is_wall_by_id[ps.id[s]] = wall ? 1 : 0;
    if (!wall) {
      d.grain_id.push_back(ps.id[s]);
      d.grain_x.push_back(x);
      d.grain_v.push_back({ps.vx[s], ps.vy[s], ps.vz[s]});
    }
  }
  for (std::uint32_t p : pl.touching) {
    const std::uint32_t i = pl.i[p], j = pl.j[p];
    d.contacts.push_back({ps.id[i], ps.id[j], {pl.force[p].fx, pl.force[p].fy, pl.force[p].fz},
                          {0.5 * (ps.x[i] + ps.x[j]), 0.5 * (ps.y[i] + ps.y[j]), 0.5 * (ps.z[i] + ps.z[j])}});
  }
  return d;
}

// ---- the offline recomputation: one contribution at a time, bins by their intervals ----

/// Raw sums plus, per element, the sum of the magnitudes of its contributions
/// (the scale a relative comparison of a sum of signed terms needs).
struct OfflineMesh {
  MeshSums sum, mag;
};
struct Offline {
  std::vector<OfflineMesh> M, H, S;
  std::vector<double> samples;
};

/// Cylindrical components (r, theta, z) of a Cartesian vector at (x, y); on
/// the axis theta = 0 (SPEC §9).
V3 to_cylindrical(const V3& a, double x, double y) {
  const double rho = std::sqrt(x * x + y * y);
  const double c = rho > 0 ? x / rho : 1.0, s = rho > 0 ? y / rho : 0.0;
  return {c * a[0] + s * a[1], -s * a[0] + c * a[1], a[2]};
}

// M: [k dr, (k+1) dr); S: s_0 = [0, dr/2), s_j = [(j - 1/2) dr, (j + 1/2) dr).
int m_bin(double rho, const AnalysisSetup& su) {
  for (int k = 0; k < su.bins; ++k)
    if (rho >= k * su.dr && rho < (k + 1) * su.dr) return k;
  return -1;
}
int s_bin(double rho, const AnalysisSetup& su) {
  if (rho < 0.5 * su.dr) return 0;
  for (int j = 1; j <= su.bins; ++j)
    if (rho >= (j - 0.5) * su.dr && rho < (j + 0.5) * su.dr) return j;
  return -1;
}

void add_grain_to(OfflineMesh& m, int bin, double rho, double z, const V3& v) {
  auto put = [](std::vector<double>& s, std::vector<double>& g, std::size_t k, double val) {
    s[k] += val;
    g[k] += std::abs(val);
  };
  put(m.sum.count, m.mag.count, bin, 1.0);
  put(m.sum.sum_rho, m.mag.sum_rho, bin, rho);
  put(m.sum.sum_z, m.mag.sum_z, bin, z);
  for (int a = 0; a < 3; ++a) {
    put(m.sum.sum_mv, m.mag.sum_mv, 3 * bin + a, v[a]);  // m = 1
    for (int b = 0; b < 3; ++b) put(m.sum.sum_mvv, m.mag.sum_mvv, 9 * bin + 3 * a + b, v[a] * v[b]);
  }
}

void add_fr_to(OfflineMesh& m, int bin, const V3& f, const V3& r) {
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) {
      m.sum.sum_fr[9 * bin + 3 * a + b] += f[a] * r[b];
      m.mag.sum_fr[9 * bin + 3 * a + b] += std::abs(f[a] * r[b]);
    }
}

Offline recompute(const AnalysisSetup& su, const std::vector<Dump>& dumps) {
  Offline off;
  const int K = su.bins, B = su.blocks;
  auto make = [&](std::vector<OfflineMesh>& v, int bins) {
    v.resize(B);
    for (auto& m : v) m.sum.resize(bins), m.mag.resize(bins);
  };
  make(off.M, K);
  make(off.H, 2 * K);
  make(off.S, K + 1);
  off.samples.assign(B, 0.0);
  for (const Dump& d : dumps) {
    const double u = (d.t - su.window_start) / (su.window_end - su.window_start);
    const int b = std::clamp(static_cast<int>(std::floor(u * B)), 0, B - 1);
    off.samples[b] += 1;
    for (std::size_t g = 0; g < d.grain_x.size(); ++g) {
      const V3& x = d.grain_x[g];
      if (!(x[2] > 0 && x[2] < su.dz)) continue;
      const double rho = std::sqrt(x[0] * x[0] + x[1] * x[1]);
      const V3 v = to_cylindrical(d.grain_v[g], x[0], x[1]);
      const int k = m_bin(rho, su), s = s_bin(rho, su);
      if (k >= 0) {
        add_grain_to(off.M[b], k, rho, x[2], v);
        add_grain_to(off.H[b], x[2] < 0.5 * su.dz ? k : K + k, rho, x[2], v);
      }
      if (s >= 0) add_grain_to(off.S[b], s, rho, x[2], v);
    }
    for (const auto& c : d.contacts) {
      const V3 &pi = d.pos_by_id[c.id_i], &pj = d.pos_by_id[c.id_j];
      const V3 mid{0.5 * (pi[0] + pj[0]), 0.5 * (pi[1] + pj[1]), 0.5 * (pi[2] + pj[2])};
      if (!(mid[2] > 0 && mid[2] < su.dz)) continue;
      const V3 r{pi[0] - pj[0], pi[1] - pj[1], pi[2] - pj[2]};
      const double rho = std::sqrt(mid[0] * mid[0] + mid[1] * mid[1]);
      const V3 f = to_cylindrical(c.f, mid[0], mid[1]);
      const V3 rc = to_cylindrical(r, mid[0], mid[1]);
      const int k = m_bin(rho, su), s = s_bin(rho, su);
      if (k >= 0) {
        add_fr_to(off.M[b], k, f, rc);
        add_fr_to(off.H[b], mid[2] < 0.5 * su.dz ? k : K + k, f, rc);
      }
      if (s >= 0) add_fr_to(off.S[b], s, f, rc);
    }
  }
  return off;
}

RawSums raw_of(const Offline& off) {
  RawSums r;
  for (const auto& m : off.M) r.M.push_back(m.sum);
  for (const auto& m : off.H) r.H.push_back(m.sum);
  for (const auto& m : off.S) r.S.push_back(m.sum);
  r.samples = off.samples;
  return r;
}

constexpr double kRel = 1e-12;

// |streamed - offline| <= kRel * (sum of the magnitudes of the contributions).
void expect_sums_equal(const std::vector<double>& streamed, const std::vector<double>& offline,
                       const std::vector<double>& magnitude, const std::string& what, int& compared) {
  ASSERT_EQ(streamed.size(), offline.size()) << what;
  for (std::size_t k = 0; k < streamed.size(); ++k) {
    ++compared;
    EXPECT_LE(std::abs(streamed[k] - offline[k]), kRel * magnitude[k])
        << what << "[" << k << "]: streamed " << streamed[k] << ", offline " << offline[k];
  }
}

// Relative to the element, with the table's largest magnitude as the floor
// for elements that are zero up to round-off (e.g. sigma_r_theta).
void expect_table_equal(const std::vector<double>& a, const std::vector<double>& b, const std::string& what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  double scale = 0;
  for (double v : a)
    if (std::isfinite(v)) scale = std::max(scale, std::abs(v));
  for (std::size_t k = 0; k < a.size(); ++k) {
    if (std::isnan(a[k]) || std::isnan(b[k])) {
      EXPECT_TRUE(std::isnan(a[k]) && std::isnan(b[k])) << what << "[" << k << "]: " << a[k] << " vs " << b[k];
      continue;
    }
    const double tol = kRel * std::max(std::abs(a[k]), 1e-6 * scale);
    EXPECT_LE(std::abs(a[k] - b[k]), tol) << what << "[" << k << "]: " << a[k] << " vs " << b[k];
  }
}

Config small_jet_config() {
  ConfigBuilder b;
  b.preset("rheology");
  for (const char* s : {"jet.grains=1500", "jet.diameter=6", "target.diameter=8", "run.t_max=40",
                        "analysis.window_start=5", "analysis.window_end=35", "analysis.sample_every=0.5",
                        "run.threads=1"})
    b.set(s);
  return b.resolve();
}

AnalysisSetup setup_of(const Config& cfg, const Derived& d) {
  AnalysisSetup a;  // as engine/runner.cpp's analysis_setup()
  a.dz = d.dz;
  a.dr = d.dr;
  a.bins = int(cfg.analysis.bins);
  a.blocks = int(cfg.analysis.blocks);
  a.window_start = d.window_start;
  a.window_end = d.window_end;
  a.e_eff = d.contact.e_eff;
  a.binning = cfg.analysis.contact_binning;
  return a;
}

TEST(Streaming, SumsInsideTheStepEqualAnOfflineRecomputationOfDumpedSamples) {
  // One thread, as the binary does with run.threads = 1 (ctest runs tests
  // side by side on two cores, where a second thread only waits at barriers).
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  struct Restore {
    int n;
    ~Restore() { omp_set_num_threads(n); }
  } restore{threads};
  const Config cfg = small_jet_config();
  const Derived der = derive(cfg);
  Simulation sim(cfg, der);
  const AnalysisSetup su = setup_of(cfg, der);
  Analyser an(su);
  ASSERT_EQ(der.sample_stride, std::llround(0.5 / der.contact.dt));

  std::vector<Dump> dumps;
  SampleBuffers buf;
  sim.set_observer([&](const Simulation& s) {
    if (s.global_step() % der.sample_stride != 0 || an.block_of(s.time()) < 0) return;
    an.sample(s.time(), sample_view(s, buf));
    dumps.push_back(take_dump(s));
  });
  while (!sim.done()) sim.step();

  // The window [5, 35) at 0.5 apart: 60 samples, 6 per block.
  ASSERT_EQ(dumps.size(), 60u);
  EXPECT_EQ(an.samples(), 60);
  for (double s : an.raw().samples) EXPECT_EQ(s, 6.0);

  // The dumps are what the analyser was meant to see: every pair closer than
  // d except wall-wall (bonds only), by brute force over all live particles,
  // and nothing else; forces finite; contact points the midpoints.
  std::size_t grain_wall = 0, grain_grain = 0, in_layer = 0;
  for (const Dump& d : dumps) {
    std::vector<std::uint32_t> ids;
    for (std::uint32_t id = 0; id < d.pos_by_id.size(); ++id)
      if (std::isfinite(d.pos_by_id[id][0])) ids.push_back(id);
    std::vector<std::pair<std::uint32_t, std::uint32_t>> brute, listed;
    for (std::size_t a = 0; a < ids.size(); ++a)
      for (std::size_t b = a + 1; b < ids.size(); ++b) {
        const std::uint32_t i = ids[a], j = ids[b];
        if (d.is_wall_by_id[i] && d.is_wall_by_id[j]) continue;
        const V3 &p = d.pos_by_id[i], &q = d.pos_by_id[j];
        const double r2 = (p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]);
        if (r2 < 1.0) brute.emplace_back(i, j);
      }
    for (const auto& c : d.contacts) {
      ASSERT_LT(c.id_i, c.id_j) << "pairs are stored with i the smaller id (SPEC §3)";
      listed.emplace_back(c.id_i, c.id_j);
      for (int a = 0; a < 3; ++a) {
        ASSERT_TRUE(std::isfinite(c.f[a]));
        EXPECT_EQ(c.midpoint[a], 0.5 * (d.pos_by_id[c.id_i][a] + d.pos_by_id[c.id_j][a]));
      }
      ASSERT_FALSE(d.is_wall_by_id[c.id_i]) << "wall ids follow the grains' (SPEC §6)";
      (d.is_wall_by_id[c.id_j] ? grain_wall : grain_grain) += 1;
      in_layer += c.midpoint[2] > 0 && c.midpoint[2] < su.dz;
    }
    std::sort(listed.begin(), listed.end());
    ASSERT_EQ(listed, brute) << "touching pairs at t = " << d.t;
  }
  EXPECT_GT(grain_wall, 300u);
  EXPECT_GT(grain_grain, 1000u);
  EXPECT_GT(in_layer, 1000u);

  const Offline off = recompute(su, dumps);
  const RawSums& st = an.raw();
  int compared = 0;
  for (int b = 0; b < su.blocks; ++b) {
    EXPECT_EQ(st.samples[b], off.samples[b]);
    const std::pair<const std::vector<MeshSums>*, const std::vector<OfflineMesh>*> meshes[] = {
        {&st.M, &off.M}, {&st.H, &off.H}, {&st.S, &off.S}};
    const char* names[] = {"M", "H", "S"};
    for (int m = 0; m < 3; ++m) {
      const MeshSums& s = (*meshes[m].first)[b];
      const OfflineMesh& o = (*meshes[m].second)[b];
      const std::string w = std::string(names[m]) + "[block " + std::to_string(b) + "].";
      EXPECT_EQ(s.count, o.sum.count) << w << "count";
      expect_sums_equal(s.sum_rho, o.sum.sum_rho, o.mag.sum_rho, w + "sum_rho", compared);
      expect_sums_equal(s.sum_z, o.sum.sum_z, o.mag.sum_z, w + "sum_z", compared);
      expect_sums_equal(s.sum_mv, o.sum.sum_mv, o.mag.sum_mv, w + "sum_mv", compared);
      expect_sums_equal(s.sum_mvv, o.sum.sum_mvv, o.mag.sum_mvv, w + "sum_mvv", compared);
      expect_sums_equal(s.sum_fr, o.sum.sum_fr, o.mag.sum_fr, w + "sum_fr", compared);
    }
  }
  EXPECT_EQ(compared, su.blocks * (su.bins + 2 * su.bins + su.bins + 1) * (1 + 1 + 3 + 9 + 9));

  // Every bin under the target holds grains and contacts in every block, so
  // the comparison above is of real sums, not of zeros.
  for (int b = 0; b < su.blocks; ++b)
    for (int k = 0; k * su.dr < 0.5 * cfg.target.diameter && k < su.bins; ++k) {
      EXPECT_GT(st.M[b].count[k], 0) << "block " << b << " bin " << k;
      EXPECT_NE(st.M[b].sum_fr[9 * k + 8], 0) << "block " << b << " bin " << k;
    }

  // The tables derived from either set of sums agree.
  const Profiles ps = derive_profiles(su, {st}), po = derive_profiles(su, {raw_of(off)});
  for (const auto& f : profile_fields()) {
    expect_table_equal((ps.*f.member).value, (po.*f.member).value, f.name);
    expect_table_equal((ps.*f.member).err, (po.*f.member).err, std::string(f.name) + "_err");
  }
  EXPECT_EQ(ps.eos_valid, po.eos_valid);

  // And a few table entries straight from the offline sums (SPEC §9), for
  // the bins under the target.
  MeshSums M = off.M[0].sum, H = off.H[0].sum, S = off.S[0].sum;
  double samples = off.samples[0];
  for (int b = 1; b < su.blocks; ++b) M.add(off.M[b].sum), H.add(off.H[b].sum), S.add(off.S[b].sum), samples += off.samples[b];
  for (int k = 0; (k + 0.5) * su.dr < 0.5 * cfg.target.diameter; ++k) {
    const double V = std::numbers::pi * (2 * k + 1) * su.dr * su.dr * su.dz, N = M.count[k];
    const double n = N / (V * samples);
    double trK = 0, trC = 0;
    for (int a = 0; a < 3; ++a) {
      trK += (M.sum_mvv[9 * k + 4 * a] - M.sum_mv[3 * k + a] * M.sum_mv[3 * k + a] / N) / (V * samples);
      trC += M.sum_fr[9 * k + 4 * a] / (V * samples);
    }
    const double T = trK / (3 * n), P = (trK + trC) / 3;
    const double s_rz = (M.sum_mvv[9 * k + 2] - M.sum_mv[3 * k] * M.sum_mv[3 * k + 2] / N + M.sum_fr[9 * k + 2]) /
                        (V * samples);
    const double vr_up = H.sum_mv[3 * (su.bins + k)] / H.count[su.bins + k], vr_lo = H.sum_mv[3 * k] / H.count[k];
    const double vz_out = S.sum_mv[3 * (k + 1) + 2] / S.count[k + 1], vz_in = S.sum_mv[3 * k + 2] / S.count[k];
    const double D = (vr_up - vr_lo) / (su.dz / 2) + (vz_out - vz_in) / su.dr;
    const double want[][2] = {{n, ps.n.value[k]},
                              {n * std::numbers::pi / 6, ps.phi.value[k]},
                              {M.sum_mv[3 * k] / N, ps.v_r.value[k]},
                              {T, ps.T_g.value[k]},
                              {P, ps.P.value[k]},
                              {D, ps.D_rz.value[k]},
                              {-s_rz / P, ps.mu_star.value[k]},
                              {D * std::sqrt(1 / P), ps.I.value[k]}};
    for (const auto& w : want) EXPECT_NEAR(w[1], w[0], 1e-10 * std::abs(w[0])) << "bin " << k;
    EXPECT_GT(P, 0) << "bin " << k;
  }
}

// ---- the real binary ----

struct Proc {
  int status;
  std::string output;  // stdout and stderr together
};

Proc run_command(const std::string& cmd) {
  Proc p{0, {}};
  FILE* f = popen((cmd + " 2>&1").c_str(), "r");
  if (!f) return {127, "popen failed"};
  char buf[4096];
  while (std::size_t n = fread(buf, 1, sizeof buf, f)) p.output.append(buf, n);
  const int st = pclose(f);
  p.status = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
  return p;
}
Proc granjet(const std::string& args) { return run_command(std::string(GRANJET_BINARY) + " " + args); }

class TempDir {
 public:
  TempDir() {
    char tmpl[] = "/tmp/granjet_streaming_XXXXXX";
    path_ = mkdtemp(tmpl);
  }
  ~TempDir() { fs::remove_all(path_); }
  std::string operator/(const std::string& name) const { return (fs::path(path_) / name).string(); }

 private:
  std::string path_;
};

bool python_can_plot() {
  return run_command("/usr/bin/python3 -c 'import matplotlib, numpy, h5py'").status == 0;
}

TEST(Streaming, LeavingTheRigidJetAboveTheLayerOutOfTheViewChangesNoSum) {
  // sample_view leaves the rigid jet's slots out when its front is at or
  // above the layer's top: every sum must be bitwise that of the whole view,
  // and the shorter view must have been taken (while the jet was still
  // rigid) and refused when the front was below the top.
  const Config cfg = small_jet_config();
  const Derived der = derive(cfg);
  Simulation sim(cfg, der);
  const AnalysisSetup su = setup_of(cfg, der);
  Analyser whole(su), cut(su);
  SampleBuffers b1, b2, b3;
  std::size_t shorter = 0, refused = 0;
  sim.set_observer([&](const Simulation& s) {
    if (s.global_step() % der.sample_stride != 0 || whole.block_of(s.time()) < 0) return;
    const SampleView all = sample_view(s, b1), part = sample_view(s, b2, su.dz);
    whole.sample(s.time(), all);
    cut.sample(s.time(), part);
    const auto& ps = s.particles();
    ASSERT_EQ(all.n_slots, ps.size());
    if (part.n_slots < all.n_slots) {
      ++shorter;
      ASSERT_EQ(part.n_slots, ps.n_active());
      // Just above the front: the front's grain could be in such a layer.
      refused += sample_view(s, b3, std::nextafter(ps.z[ps.n_active()], 1e300)).n_slots == ps.size();
    }
  });
  while (!sim.done()) sim.step();
  EXPECT_GT(shorter, 10u) << "the rigid jet was never left out";
  EXPECT_EQ(refused, shorter);
  auto same = [](const std::vector<double>& a, const std::vector<double>& b) {
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
  };
  const RawSums &w = whole.raw(), &c = cut.raw();
  EXPECT_TRUE(same(w.samples, c.samples));
  auto same_mesh = [&](const MeshSums& a, const MeshSums& b) {
    return same(a.count, b.count) && same(a.sum_rho, b.sum_rho) && same(a.sum_z, b.sum_z) &&
           same(a.sum_mv, b.sum_mv) && same(a.sum_mvv, b.sum_mvv) && same(a.sum_fr, b.sum_fr);
  };
  for (std::size_t b = 0; b < std::size_t(su.blocks); ++b)
    EXPECT_TRUE(same_mesh(w.M[b], c.M[b]) && same_mesh(w.H[b], c.H[b]) && same_mesh(w.S[b], c.S[b])) << "block " << b;
}

TEST(Streaming, RheologyRunWritesFiniteProfilesThatAnalyseAndPlotRead) {
  TempDir dir;
  const std::string out = dir / "rheology.h5";
  // 6,000 grains: the shortest default jet whose default window is not empty.
  const Proc run = granjet("run --set jet.grains=6000 --set output.checkpoint_every=0 --threads 1 --quiet --output " +
                           out);
  ASSERT_EQ(run.status, 0) << run.output;

  {
    h5::quiet_errors();
    const auto f = h5::File::open_read(out);
    ASSERT_TRUE(f.exists("profiles")) << "window empty? " << run.output;
    const auto an = f.open_group("analysis");
    EXPECT_EQ(string_attribute(an, "window"), "ok");
    EXPECT_GT(an.attr_int("samples"), 100);
    const double R_tar = f.open_group("constants").attr_double("R_tar");
    const auto pg = f.open_group("profiles");
    const auto r = pg.read_double("r_center");
    ASSERT_EQ(r.size(), 6u);

    std::vector<std::string> expected = {"r_center", "eos_valid"};
    for (const auto& fld : profile_fields()) expected.insert(expected.end(), {fld.name, std::string(fld.name) + "_err"});
    auto present = pg.children();
    std::sort(expected.begin(), expected.end());
    EXPECT_EQ(present, expected) << "the datasets of /profiles (SPEC §11)";

    int under = 0;
    for (const auto& name : present) {
      std::vector<hsize_t> dims;
      const auto v = pg.read_double(name, &dims);
      ASSERT_FALSE(dims.empty()) << name;
      ASSERT_EQ(dims[0], r.size()) << name;
      const std::size_t per = v.size() / r.size();
      for (std::size_t k = 0; k < r.size(); ++k) {
        if (!(r[k] < R_tar)) continue;
        under += name == "r_center";
        for (std::size_t c = 0; c < per; ++c)
          EXPECT_TRUE(std::isfinite(v[k * per + c])) << name << " bin " << k << " (r = " << r[k] << ") component " << c;
      }
    }
    EXPECT_EQ(under, 5) << "bins with r_center < R_tar = " << R_tar;
    for (double e : pg.read_double("eos_valid")) EXPECT_EQ(e, 1.0) << "phi_tilde = 0.5 stays below phi_c";
    const auto fit = f.open_group("fit");
    EXPECT_TRUE(std::isfinite(fit.attr_double("a")));
    EXPECT_TRUE(std::isfinite(fit.attr_double("a_err")));
  }

  const Proc analyse = granjet("analyse " + out);
  ASSERT_EQ(analyse.status, 0) << analyse.output;
  EXPECT_NE(analyse.output.find("mu*"), std::string::npos) << analyse.output;
  EXPECT_NE(analyse.output.find("eta*_kin"), std::string::npos) << analyse.output;
  EXPECT_NE(analyse.output.find("mu* = a I"), std::string::npos) << analyse.output;

  if (!python_can_plot()) GTEST_SKIP() << "/usr/bin/python3 lacks matplotlib, numpy or h5py: plot not checked";
  const std::string pngs = dir / "png";
  const Proc plot = granjet("plot " + out + " --output " + pngs);
  ASSERT_EQ(plot.status, 0) << plot.output;
  std::vector<std::string> written;
  for (const auto& e : fs::directory_iterator(pngs)) {
    if (e.path().extension() != ".png") continue;
    written.push_back(e.path().filename().string());
    std::ifstream in(e.path(), std::ios::binary);
    char sig[8] = {};
    in.read(sig, 8);
    EXPECT_EQ(std::string(sig, 8), std::string("\x89PNG\r\n\x1a\n", 8)) << e.path();
    EXPECT_GT(fs::file_size(e.path()), 5000u) << e.path();
    EXPECT_NE(plot.output.find(e.path().filename().string()), std::string::npos)
        << "the PNGs written are listed: " << plot.output;
  }
  std::sort(written.begin(), written.end());
  for (const char* want : {"fig3_mu_I.png", "fig4_eta_phi.png", "rheology_fig1_side_view.png",
                           "rheology_fig2_vr_temperature.png", "rheology_eos.png", "rheology_ejecta.png"})
    EXPECT_TRUE(std::binary_search(written.begin(), written.end(), std::string(want))) << want;

  // A missing file is bad input, named, and nothing is written.
  const std::string none = dir / "none";
  const Proc bad = granjet("plot " + out + " " + (dir / "missing.h5") + " --output " + none);
  EXPECT_EQ(bad.status, 2) << bad.output;
  EXPECT_NE(bad.output.find("missing.h5"), std::string::npos) << bad.output;
  EXPECT_FALSE(fs::exists(none));
}

}  // namespace
}  // namespace granjet
