// Rheology formulas, fits and HDF5 groups (SPEC §9, §11): check values,
// hand-built raw sums, synthetic fits, round trips.
#include "engine/rheology.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>
#include <fstream>
#include <random>
#include <set>
#include <sstream>

#include "engine/report.hpp"

namespace granjet {
namespace {

using std::numbers::pi;

TEST(Rheology, CheckValuesOfSpecSection9) {
  // SPEC's check values are for alpha = 0.616 exactly (analysis.e_eff = 0.616).
  const double alpha = 0.616;
  EXPECT_NEAR(chi(0.3), 2.4781, 5e-5);
  EXPECT_NEAR(garzo_dufty(0.3, alpha).eta_k, 0.6820, 5e-5);
  EXPECT_NEAR(garzo_dufty(0.3, alpha).eta_kin, 3.0975, 5e-5);
  EXPECT_NEAR(eos_ratio(0.3, alpha), 3.4028, 5e-5);
  EXPECT_NEAR(chi(0.5), 6.0982, 5e-5);
  EXPECT_NEAR(garzo_dufty(0.5, alpha).eta_k, 0.5260, 5e-5);
  EXPECT_NEAR(garzo_dufty(0.5, alpha).eta_kin, 14.630, 5e-4);
  EXPECT_NEAR(eos_ratio(0.5, alpha), 10.855, 5e-4);
  EXPECT_NEAR(effective_restitution(0.75, 0.2), 0.61584, 5e-6);
  // With the computed e_bar = 0.61584 instead, eta*_kin(0.3) is 3.0971: the
  // check values do pin alpha to 0.616.
  EXPECT_GT(std::abs(garzo_dufty(0.3, effective_restitution(0.75, 0.2)).eta_kin - 3.0975), 2e-4);
}

TEST(Rheology, ChiIsContinuousAtPhiFAndUndefinedFromPhiC) {
  const double below = chi(std::nextafter(phi_f, 0.0)), at = chi(phi_f);
  EXPECT_NEAR(below, at, 1e-12 * at);
  EXPECT_NEAR(chi(0.0), 1.0, 1e-15);
  EXPECT_TRUE(std::isfinite(chi(std::nextafter(phi_c, 0.0))));
  EXPECT_TRUE(std::isnan(chi(phi_c)));
  EXPECT_TRUE(std::isnan(chi(0.7)));
  EXPECT_TRUE(std::isnan(garzo_dufty(0.7, 0.616).eta_kin));
  EXPECT_TRUE(std::isnan(eta_star_fit_form(0.7, 0.616, 0.24)));
  // Elastic limit: eta*_k = 1 / nu* at phi -> 0 (Chapman-Enskog normalisation).
  EXPECT_NEAR(garzo_dufty(1e-12, 1.0).eta_kin, 1.0, 1e-9);
}

// Two identical blocks of hand-chosen sums; bin 1 is checked by hand.
struct HandSums {
  AnalysisSetup su;
  RawSums raw;
  HandSums() {
    su.dz = 4.0, su.dr = 1.5, su.bins = 2, su.blocks = 2;
    su.window_start = 0, su.window_end = 1;
    su.mass = 2.0, su.diameter = 1.3, su.e_eff = 0.7;
    MeshSums M, H, S;
    M.resize(2), H.resize(4), S.resize(3);
    M.count = {20, 20};
    const double mv[3] = {6, 2, -16};
    const double mvv[9] = {5, 0.3, 0.7, 0.3, 4, 0.1, 0.7, 0.1, 9};
    const double fr[9] = {2.5, 0.2, -3.0, -0.1, 1.5, 0.4, -2.0, 0.3, 4.0};
    for (int k = 0; k < 2; ++k) {
      for (int a = 0; a < 3; ++a) M.sum_mv[3 * k + a] = mv[a];
      for (int ab = 0; ab < 9; ++ab) M.sum_mvv[9 * k + ab] = mvv[ab], M.sum_fr[9 * k + ab] = fr[ab];
    }
    // H bin 1: lower (index 1) and upper (index 3) halves; S bins s_1, s_2.
    auto setH = [&](int b, double n, double zbar, double vr) {
      H.count[b] = n, H.sum_z[b] = n * zbar, H.sum_mv[3 * b] = su.mass * n * vr;
    };
    setH(1, 8, 1.2, 0.1), setH(3, 12, 3.1, 0.3);
    auto setS = [&](int b, double n, double rbar, double vz) {
      S.count[b] = n, S.sum_rho[b] = n * rbar, S.sum_mv[3 * b + 2] = su.mass * n * vz;
    };
    setS(1, 15, 1.4, -0.5), setS(2, 14, 3.05, -0.35);
    raw.M = {M, M}, raw.H = {H, H}, raw.S = {S, S};
    raw.samples = {2, 2};
  }
};

TEST(Rheology, DerivedValuesFollowSpecFormulasWithMassAndDiameter) {
  HandSums h;
  const double a = 0.24;
  const Profiles p = derive_profiles(h.su, {h.raw}, a);
  const double m = 2.0, d = 1.3, e = 0.7, S = 4, N = 40, M_b = m * N;
  const double V = pi * 3 * 1.5 * 1.5 * 4.0;
  const double n = N / (V * S), phi = n * pi * d * d * d / 6;
  const double mv[3] = {12, 4, -32}, mvv[9] = {10, 0.6, 1.4, 0.6, 8, 0.2, 1.4, 0.2, 18};
  const double fr[9] = {5, 0.4, -6, -0.2, 3, 0.8, -4, 0.6, 8};
  double sk[9], sc[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      sk[3 * i + j] = (mvv[3 * i + j] - mv[i] * mv[j] / M_b) / (V * S);
      sc[3 * i + j] = fr[3 * i + j] / (V * S);
    }
  const double T = (sk[0] + sk[4] + sk[8]) / (3 * n);
  const double P = (sk[0] + sk[4] + sk[8] + sc[0] + sc[4] + sc[8]) / 3;
  const double srz = sk[2] + sc[2];
  const double chi_v = (1 - phi / 2) / std::pow(1 - phi, 3);
  const double D = (0.3 - 0.1) / 2.0 + (-0.35 + 0.5) / 1.5;
  const double Dc = (0.3 - 0.1) / (3.1 - 1.2) + (-0.35 + 0.5) / (3.05 - 1.4);
  const double eta0 = 5 * std::sqrt(m * T / pi) / (16 * d * d);

  auto near = [](double got, double want, const char* what) {
    EXPECT_NEAR(got, want, 1e-13 * std::abs(want)) << what;
  };
  const int k = 1;
  near(p.r_center[k], 1.5 * 1.5, "r_center");
  near(p.n.value[k], n, "n");
  near(p.phi.value[k], phi, "phi");
  near(p.v_r.value[k], 12 / M_b, "v_r");
  near(p.v_theta.value[k], 4 / M_b, "v_theta");
  near(p.v_z.value[k], -32 / M_b, "v_z");
  for (int ij = 0; ij < 9; ++ij) {
    near(p.sigma_kinetic.value[9 * k + ij], sk[ij], "sigma_kinetic");
    near(p.sigma_contact.value[9 * k + ij], sc[ij], "sigma_contact");
    near(p.sigma.value[9 * k + ij], sk[ij] + sc[ij], "sigma");
  }
  near(p.T_g.value[k], T, "T_g");
  near(p.P.value[k], P, "P");
  near(p.P_eos.value[k], n * T * (1 + 2 * phi * (1 + e) * chi_v), "P_eos");
  near(p.D_rz.value[k], D, "D_rz");
  near(p.D_rz_centroid.value[k], Dc, "D_rz_centroid");
  near(p.mu_star.value[k], -srz / P, "mu_star");
  near(p.I.value[k], D * std::sqrt(m / (P * d)), "I");
  near(p.eta_star.value[k], (-srz / D) / eta0, "eta_star");
  near(p.eta_star_fit.value[k], 16 * a / 5 * std::sqrt(6 * phi * (1 + 2 * phi * (1 + e) * chi_v)), "eta_star_fit");
  near(p.eta_star_kin.value[k], garzo_dufty(phi, e).eta_kin, "eta_star_kin");
  EXPECT_EQ(p.eos_valid[k], 1);
  // Consistency of the paper's eta*_fit: mu* = a I with P = P_eos gives eta* = eta*_fit.
  const double P_eos = p.P_eos.value[k];
  const double eta_if_fit = (a * D * std::sqrt(m * P_eos / d) / D) / eta0;
  near(eta_if_fit, p.eta_star_fit.value[k], "eta_star_fit = eta_star on mu* = a I");
}

TEST(Rheology, DenseBinIsFlaggedAndLeftOutOfFits) {
  HandSums h;
  for (auto& M : h.raw.M) M.count[0] = 1e5;  // phi far above phi_c in bin 0
  for (auto& M : h.raw.M) M.sum_mvv[0] *= 1e4, M.sum_fr[0] *= 1e4;  // keep P > 0
  Profiles p = derive_profiles(h.su, {h.raw}, 0.24);
  EXPECT_GE(p.phi.value[0], phi_c);
  EXPECT_EQ(p.eos_valid[0], 0);
  EXPECT_TRUE(std::isnan(p.P_eos.value[0]));
  EXPECT_TRUE(std::isnan(p.eta_star_fit.value[0]));
  EXPECT_TRUE(std::isnan(p.eta_star_kin.value[0]));
  EXPECT_TRUE(std::isfinite(p.mu_star.value[0]));
  // Give every bin a usable mu* error, then only bin 1 may enter a fit.
  p.mu_star.err = {0.01, 0.01};
  p.I.value[0] = 0.3;  // D_rz of bin 0 is NaN here (empty H, S bins)
  std::vector<FitPoint> pts;
  append_fit_points(p, pts);
  ASSERT_EQ(pts.size(), 1u);
  EXPECT_EQ(pts[0].I, p.I.value[1]);
  // I <= 0, zero error, NaN: left out too.
  p.eos_valid[0] = 1;
  for (auto [I, err] : {std::pair{-0.1, 0.01}, std::pair{0.0, 0.01}, std::pair{0.2, 0.0}, std::pair{not_a_number, 0.01}}) {
    p.I.value[0] = I, p.mu_star.err[0] = err;
    pts.clear();
    append_fit_points(p, pts);
    EXPECT_EQ(pts.size(), 1u) << I << " " << err;
  }
}

std::vector<FitPoint> synthetic(double mu0, double a, std::uint64_t seed, int n) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> U(0, 1);
  std::normal_distribution<double> G(0, 1);
  std::vector<FitPoint> pts;
  for (int i = 0; i < n; ++i) {
    const double I = 0.05 + 0.9 * U(rng), err = 0.005 + 0.02 * U(rng);
    pts.push_back({I, mu0 + a * I + err * G(rng), err});
  }
  return pts;
}

TEST(Rheology, ThroughOriginFitRecoversSlopeWithinItsError) {
  const auto f = fit_mu_I(synthetic(0.0, 0.24, 42, 80));
  EXPECT_EQ(f.n_points, 80);
  EXPECT_LT(std::abs(f.a - 0.24), 2.5 * f.a_err) << f.a << " +- " << f.a_err;
  EXPECT_LT(f.a_err, 0.01);
  EXPECT_GT(f.chi2_dof, 0.6);
  EXPECT_LT(f.chi2_dof, 1.5);
  EXPECT_LT(std::abs(f.mu_0), 2.5 * f.mu_0_err);  // zero yield stress recovered as consistent with 0
  // Noise-free data: exact, chi2 = 0.
  std::vector<FitPoint> exact = {{0.1, 0.024, 0.01}, {0.5, 0.12, 0.02}, {0.9, 0.216, 0.005}};
  const auto g = fit_mu_I(exact);
  EXPECT_NEAR(g.a, 0.24, 1e-14);
  EXPECT_NEAR(g.chi2_dof, 0.0, 1e-24);
  EXPECT_NEAR(g.mu_0, 0.0, 1e-14);
  // Weights: a and its error from 1/err^2 by hand for two points.
  const auto h = fit_mu_I({{1.0, 0.3, 0.1}, {2.0, 0.4, 0.2}});
  const double sxx = 1 / 0.01 + 4 / 0.04, sxy = 0.3 / 0.01 + 0.8 / 0.04;
  EXPECT_NEAR(h.a, sxy / sxx, 1e-14);
  EXPECT_NEAR(h.a_err, 1 / std::sqrt(sxx), 1e-14);
}

TEST(Rheology, FreeInterceptFitFindsTheIntercept) {
  const auto f = fit_mu_I(synthetic(0.05, 0.2, 7, 80));
  EXPECT_LT(std::abs(f.mu_0 - 0.05), 2.5 * f.mu_0_err) << f.mu_0 << " +- " << f.mu_0_err;
  EXPECT_GT(f.mu_0 / f.mu_0_err, 5);  // and the intercept is resolved
  EXPECT_LT(std::abs(f.a_free - 0.2), 2.5 * f.a_free_err);
  EXPECT_GT(f.chi2_dof, 2);  // the through-origin model does not describe these data
  EXPECT_TRUE(std::isnan(fit_mu_I({}).a));
  EXPECT_TRUE(std::isnan(fit_mu_I({{0.5, 0.1, 0.01}}).mu_0));
}

// ---- HDF5 ----

std::string temp_file(const std::string& name) { return testing::TempDir() + "granjet_rheology_" + name + ".h5"; }

RawSums random_raw(const AnalysisSetup& su, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> U(0.5, 2.0);
  RawSums r;
  auto fill = [&](MeshSums& m, int bins) {
    m.resize(bins);
    for (auto* v : {&m.count, &m.sum_rho, &m.sum_z, &m.sum_mv, &m.sum_mvv, &m.sum_fr})
      for (double& x : *v) x = U(rng);
    for (double& c : m.count) c = std::floor(100 * c);
  };
  for (int b = 0; b < su.blocks; ++b) {
    r.M.emplace_back(), r.H.emplace_back(), r.S.emplace_back();
    fill(r.M.back(), su.bins), fill(r.H.back(), 2 * su.bins), fill(r.S.back(), su.bins + 1);
    r.samples.push_back(std::floor(10 * U(rng)));
  }
  return r;
}

bool same(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}

bool dataset_described(const h5::Node& root, const std::string& path) {
  hid_t id = H5Oopen(root.id(), path.c_str(), H5P_DEFAULT);
  if (id < 0) return false;
  h5::Node n(h5::Handle(id, H5Oclose));
  return n.has_attr("unit") && n.has_attr("description") && !string_attribute(n, "description").empty();
}

TEST(RheologyHdf5, RawSumsRoundTripExactly) {
  h5::quiet_errors();
  AnalysisSetup su;
  su.bins = 4, su.blocks = 3, su.dz = 4.5, su.dr = 1.7, su.e_eff = 0.61584073464;
  su.window_start = 21.5, su.window_end = 88.25, su.binning = ContactBinning::GrainCentre;
  const RawSums raw = random_raw(su, 99);
  const std::string path = temp_file("raw");
  {
    auto f = h5::File::create(path);
    write_analysis(f, su, raw);
  }
  auto f = h5::File::open_read(path);
  const AnalysisRecord rec = read_analysis(f);
  EXPECT_EQ(rec.window, "ok");
  EXPECT_EQ(rec.setup.bins, 4);
  EXPECT_EQ(rec.setup.blocks, 3);
  EXPECT_EQ(rec.setup.dz, su.dz);
  EXPECT_EQ(rec.setup.dr, su.dr);
  EXPECT_EQ(rec.setup.e_eff, su.e_eff);
  EXPECT_EQ(rec.setup.window_start, su.window_start);
  EXPECT_EQ(rec.setup.window_end, su.window_end);
  EXPECT_EQ(rec.setup.binning, ContactBinning::GrainCentre);
  EXPECT_TRUE(same(rec.raw.samples, raw.samples));
  for (int b = 0; b < 3; ++b)
    for (auto mesh : {&RawSums::M, &RawSums::H, &RawSums::S}) {
      const MeshSums &x = (rec.raw.*mesh)[b], &y = (raw.*mesh)[b];
      EXPECT_TRUE(same(x.count, y.count) && same(x.sum_rho, y.sum_rho) && same(x.sum_z, y.sum_z) &&
                  same(x.sum_mv, y.sum_mv) && same(x.sum_mvv, y.sum_mvv) && same(x.sum_fr, y.sum_fr))
          << "block " << b;
    }
  // Every dataset carries unit and description; profiles and fit read back.
  for (const char* mesh : {"M", "H", "S"})
    for (const char* d : {"count", "sum_rho", "sum_z", "sum_mv", "sum_mvv", "sum_fr"})
      EXPECT_TRUE(dataset_described(f, std::string("/analysis/raw/") + mesh + "/" + d)) << mesh << "/" << d;
  EXPECT_TRUE(dataset_described(f, "/analysis/raw/samples"));
  EXPECT_TRUE(dataset_described(f, "/profiles/r_center"));
  EXPECT_TRUE(dataset_described(f, "/profiles/eos_valid"));
  for (const auto& fld : profile_fields()) {
    EXPECT_TRUE(dataset_described(f, std::string("/profiles/") + fld.name)) << fld.name;
    EXPECT_TRUE(dataset_described(f, std::string("/profiles/") + fld.name + "_err")) << fld.name;
  }
  std::vector<hsize_t> dims;
  f.open_group("profiles").read_double("sigma", &dims);
  EXPECT_EQ(dims, (std::vector<hsize_t>{4, 3, 3}));
  const RunAnalysis ra = analyse_run(su, raw);
  const Profiles back = read_profiles(f.open_group("profiles"));
  for (const auto& fld : profile_fields()) {
    EXPECT_TRUE(same((back.*fld.member).value, (ra.profiles.*fld.member).value)) << fld.name;
    EXPECT_TRUE(same((back.*fld.member).err, (ra.profiles.*fld.member).err)) << fld.name;
  }
  EXPECT_EQ(back.eos_valid, ra.profiles.eos_valid);
  const MuIFit fit = read_fit(f.open_group("fit"));
  EXPECT_EQ(fit.n_points, ra.fit.n_points);
  EXPECT_TRUE(fit.a == ra.fit.a || (std::isnan(fit.a) && std::isnan(ra.fit.a)));
}

TEST(RheologyHdf5, EmptyWindowWritesNoProfilesAndSaysEmpty) {
  h5::quiet_errors();
  AnalysisSetup su;
  su.window_start = 50, su.window_end = 40;  // a short jet: window end before start
  const std::string path = temp_file("empty");
  RawSums raw;
  {
    Analyser an(su);
    raw = an.raw();
    auto f = h5::File::create(path);
    EXPECT_TRUE(write_analysis(f, su, raw).empty);
  }
  auto f = h5::File::open_read(path);
  EXPECT_EQ(string_attribute(f.open_group("analysis"), "window"), "empty");
  EXPECT_EQ(f.open_group("analysis").attr_int("samples"), 0);
  EXPECT_FALSE(f.exists("profiles"));
  EXPECT_FALSE(f.exists("fit"));
  EXPECT_TRUE(f.exists("analysis/raw/M/count"));
  EXPECT_EQ(read_analysis(f).window, "empty");
  // A window that is open but got no sample is empty too.
  su.window_end = 60;
  EXPECT_TRUE(window_empty(su, raw));
}

// ---- granjet analyse ----

TEST(Report, ValueWithErrorShowsTheErrorInTheLastDigits) {
  EXPECT_EQ(value_with_error(0.12345, 0.0056), "0.123(6)");
  EXPECT_EQ(value_with_error(0.12345, 0.0156), "0.123(16)");
  EXPECT_EQ(value_with_error(-2.5, 0.3), "-2.5(3)");
  EXPECT_EQ(value_with_error(1234.0, 37.0), "1230(40)");
  EXPECT_EQ(value_with_error(3.2e-9, 4e-11), "3.20(4)e-9");
  EXPECT_EQ(value_with_error(not_a_number, 0.1), "-");
  EXPECT_EQ(value_with_error(0.5, not_a_number), "0.5(?)");
  EXPECT_EQ(value_with_error(0.5, 0.0), "0.5(0)");
}

// A sheared, compressed near-wall layer: mu* > 0 and I > 0 in most bins.
RawSums sheared_run(const AnalysisSetup& su, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> U(0, 1);
  std::normal_distribution<double> G(0, 1);
  Analyser an(su);
  const int n = 3000;
  std::vector<double> x(n), y(n), z(n), vx(n), vy(n), vz(n), fx, fy, fz;
  std::vector<std::uint8_t> g(n, 1);
  std::vector<std::uint32_t> ci, cj;
  for (int t = 0; t < 4 * su.blocks; ++t) {
    for (int i = 0; i < n; ++i) {
      const double rho = su.bins * su.dr * std::sqrt(U(rng)), th = 2 * pi * U(rng);
      z[i] = 0.8 + 4 * U(rng);
      const double vr = 0.2 * z[i] + 0.2 * G(rng), vzz = -0.5 + 0.02 * rho + 0.2 * G(rng);
      x[i] = rho * std::cos(th), y[i] = rho * std::sin(th);
      vx[i] = vr * std::cos(th) + 0.2 * G(rng), vy[i] = vr * std::sin(th) + 0.2 * G(rng), vz[i] = vzz;
    }
    ci.clear(), cj.clear(), fx.clear(), fy.clear(), fz.clear();
    for (int i = 0; i + 1 < n; i += 2) {
      // Repulsion along r_ij and a shear force -F_r along r_z: sigma_rz < 0.
      const double rx = x[i] - x[i + 1], ry = y[i] - y[i + 1], rz = z[i] - z[i + 1];
      const double rho = std::hypot(x[i], y[i]) + 1e-9;
      const double s = 0.3 * rz;
      ci.push_back(i), cj.push_back(i + 1);
      fx.push_back(0.05 * rx - s * x[i] / rho), fy.push_back(0.05 * ry - s * y[i] / rho), fz.push_back(0.05 * rz);
    }
    SampleView v;
    v.n_slots = n, v.x = x.data(), v.y = y.data(), v.z = z.data();
    v.vx = vx.data(), v.vy = vy.data(), v.vz = vz.data(), v.is_grain = g.data();
    v.n_contacts = ci.size(), v.pair_i = ci.data(), v.pair_j = cj.data();
    v.fx = fx.data(), v.fy = fy.data(), v.fz = fz.data();
    an.sample(t * 0.25 + 0.1, v);
  }
  return an.raw();
}

Config run_config(const std::vector<std::string>& sets) {
  ConfigBuilder b;
  b.preset("rheology");
  for (const auto& s : sets) b.set(s);
  return b.resolve();
}

AnalysisSetup report_setup() {
  AnalysisSetup su;
  su.blocks = 4, su.window_start = 0, su.window_end = 1, su.e_eff = 0.61584;
  return su;
}

std::string write_run(const std::string& name, const Config& cfg, const RawSums& raw, const AnalysisSetup& su) {
  const std::string path = temp_file(name);
  auto f = h5::File::create(path);
  f.attr("schema_version", std::int64_t{1});
  f.attr("status", std::string("complete"));
  f.attr("config", canonical_text(cfg));
  write_analysis(f, su, raw);
  return path;
}

TEST(Report, RunsArePooledIntoCasesAndFitGroups) {
  h5::quiet_errors();
  const AnalysisSetup su = report_setup();
  const RawSums r1 = sheared_run(su, 1), r2 = sheared_run(su, 2), r3 = sheared_run(su, 3);
  // Seeds 1, 2 pool; phi_tilde 0.7 is another case of the same fit group;
  // run.* and output.* do not split a case.
  std::vector<RunInput> runs = {
      {"a", run_config({"jet.seed=1", "jet.phi_tilde=0.5"}), {su, r1, "ok"}},
      {"b", run_config({"jet.seed=2", "jet.phi_tilde=0.5", "run.t_max=300", "output.file=x.h5"}), {su, r2, "ok"}},
      {"c", run_config({"jet.seed=1", "jet.phi_tilde=0.7"}), {su, r3, "ok"}},
  };
  const PooledRuns pr = pool_cases(runs);
  ASSERT_EQ(pr.cases.size(), 2u);
  ASSERT_EQ(pr.groups.size(), 1u);
  EXPECT_EQ(pr.cases[0].name, "jet.phi_tilde=0.5");
  EXPECT_EQ(pr.cases[1].name, "jet.phi_tilde=0.7");
  EXPECT_EQ(pr.groups[0].name, "all");
  EXPECT_EQ(pr.cases[0].runs, (std::vector<std::size_t>{0, 1}));
  // The fit is over both cases' pooled bins; eta_star_fit takes its a.
  std::vector<FitPoint> pts;
  append_fit_points(derive_profiles(su, {r1, r2}), pts);
  append_fit_points(derive_profiles(su, {r3}), pts);
  ASSERT_GE(pts.size(), 4u);
  const MuIFit fit = fit_mu_I(pts);
  EXPECT_EQ(pr.groups[0].fit.a, fit.a);
  EXPECT_EQ(pr.groups[0].fit.n_points, fit.n_points);
  const Profiles want = derive_profiles(su, {r1, r2}, fit.a);
  for (const auto& f : profile_fields()) {
    EXPECT_TRUE(same((pr.cases[0].profiles.*f.member).value, (want.*f.member).value)) << f.name;
    EXPECT_TRUE(same((pr.cases[0].profiles.*f.member).err, (want.*f.member).err)) << f.name;
  }
  // A friction change makes a second fit group.
  runs.push_back({"d", run_config({"jet.seed=1", "jet.phi_tilde=0.5", "contact.mu=0"}), {su, r1, "ok"}});
  const PooledRuns pr2 = pool_cases(runs);
  ASSERT_EQ(pr2.groups.size(), 2u);
  std::set<std::string> names;
  for (const auto& c : pr2.cases) names.insert(c.name);
  EXPECT_TRUE(names.count("contact.mu=0.0__jet.phi_tilde=0.5") || names.count("contact.mu=0__jet.phi_tilde=0.5"))
      << *names.begin();
}

TEST(Report, AnalysePrintsTablesAndFits) {
  h5::quiet_errors();
  const AnalysisSetup su = report_setup();
  const auto a = write_run("run_a", run_config({"jet.seed=1"}), sheared_run(su, 1), su);
  const auto b = write_run("run_b", run_config({"jet.seed=2"}), sheared_run(su, 2), su);
  AnalysisSetup empty = su;
  empty.window_end = -1;
  const auto c = write_run("run_c", run_config({"jet.seed=1", "jet.phi_tilde=0.9"}), Analyser(empty).raw(), empty);
  std::ostringstream out, err;
  ASSERT_EQ(analyse_files({a, b, c}, out, err), 0) << err.str();
  const std::string o = out.str();
  EXPECT_NE(o.find("case jet.phi_tilde=0.5"), std::string::npos) << o;
  EXPECT_NE(o.find("2 runs (jet.seed 1, 2)"), std::string::npos) << o;
  EXPECT_NE(o.find("SD/sqrt(2) over the runs"), std::string::npos) << o;
  EXPECT_NE(o.find("averaging window empty"), std::string::npos) << o;
  EXPECT_NE(o.find("fit group all"), std::string::npos) << o;
  EXPECT_NE(o.find("sqrt(T_g/m)"), std::string::npos) << o;
  EXPECT_NE(o.find("mu_0 = "), std::string::npos) << o;
  // The same run twice is used once.
  std::ostringstream out2, err2;
  ASSERT_EQ(analyse_files({a, a}, out2, err2), 0);
  EXPECT_NE(err2.str().find("repeats a run"), std::string::npos);
  EXPECT_NE(out2.str().find("1 run (jet.seed 1)"), std::string::npos) << out2.str();
}

TEST(Report, ReadsCombinedFiles) {
  h5::quiet_errors();
  const AnalysisSetup su = report_setup();
  const Profiles p = derive_profiles(su, {sheared_run(su, 1), sheared_run(su, 2)});
  const std::string path = temp_file("combined");
  {
    auto f = h5::File::create(path);
    f.attr("schema_version", std::int64_t{1});
    auto g = f.group("cases/jet.phi_tilde=0.5/profiles");
    write_profiles(g, p, true);
    auto fit = f.group("fits/all");
    MuIFit m;
    m.a = 0.24, m.a_err = 0.01, m.n_points = 6;
    write_fit(fit, m);
  }
  {
    auto f = h5::File::open_read(path);
    const Profiles back = read_profiles(f.open_group("cases/jet.phi_tilde=0.5/profiles"));
    EXPECT_TRUE(same(back.P.err_block, p.P.err_block));
    EXPECT_EQ(back.runs, 2);
  }
  std::ostringstream out, err;
  ASSERT_EQ(analyse_files({path}, out, err), 0) << err.str();
  EXPECT_NE(out.str().find("case jet.phi_tilde=0.5"), std::string::npos) << out.str();
  EXPECT_NE(out.str().find("fit group all"), std::string::npos) << out.str();
  EXPECT_NE(out.str().find("a = 0.240(10)"), std::string::npos) << out.str();
}

TEST(Report, BadFilesAreNamedAndExitTwo) {
  h5::quiet_errors();
  const std::string missing = temp_file("does_not_exist");
  std::remove(missing.c_str());
  const std::string text = temp_file("text");
  std::ofstream(text) << "not hdf5\n";
  const std::string bare = temp_file("bare");
  h5::File::create(bare).close();
  const std::string future = temp_file("future");
  {
    auto f = h5::File::create(future);
    f.attr("schema_version", std::int64_t{2});
  }
  for (const auto& file : {missing, text, bare, future}) {
    std::ostringstream out, err;
    EXPECT_EQ(analyse_files({file}, out, err), 2) << file;
    EXPECT_NE(err.str().find(file), std::string::npos) << err.str();
    EXPECT_TRUE(out.str().empty());
  }
  std::ostringstream out, err;
  analyse_files({future}, out, err);
  EXPECT_NE(err.str().find("schema_version 2"), std::string::npos) << err.str();
  analyse_files({bare}, out, err);
  EXPECT_NE(err.str().find("/analysis"), std::string::npos) << err.str();
  // One bad file among good ones: still 2, and nothing printed.
  const AnalysisSetup su = report_setup();
  const auto good = write_run("good", run_config({}), sheared_run(su, 4), su);
  std::ostringstream o3, e3;
  EXPECT_EQ(analyse_files({good, missing}, o3, e3), 2);
  EXPECT_TRUE(o3.str().empty());
  EXPECT_EQ(analyse_files({}, o3, e3), 2);
}

}  // namespace
}  // namespace granjet
