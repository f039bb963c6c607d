// Tables, errors and fits of the near-wall rheology (SPEC §9) and their
// HDF5 groups /analysis, /profiles, /fit (SPEC §11).
#include "engine/rheology.hpp"

#include <Eigen/Dense>
#include <cmath>
#include <numbers>
#include <stdexcept>

namespace granjet {

using std::numbers::pi;

double effective_restitution(double e, double mu) { return e - 0.5 * pi * mu + 4.5 * mu * mu; }

double chi(double phi) {
  if (!(phi < phi_c)) return not_a_number;
  if (phi < phi_f) return (1 - phi / 2) / std::pow(1 - phi, 3);
  return (1 - phi_f / 2) * (phi_c - phi_f) / (std::pow(1 - phi_f, 3) * (phi_c - phi));
}

double eos_ratio(double phi, double e) { return 1 + 2 * phi * (1 + e) * chi(phi); }

double eta_star_fit_form(double phi, double e, double a) {
  return (16 * a / 5) * std::sqrt(6 * phi * eos_ratio(phi, e));
}

GarzoDufty garzo_dufty(double phi, double alpha) {
  const double c = chi(phi), al = alpha;
  GarzoDufty g{};
  g.c_star = 32 * (1 - al) * (1 - 2 * al * al) / (81 - 17 * al + 30 * al * al * (1 - al));
  g.zeta_star = (5.0 / 12) * c * (1 - al * al) * (1 + 3 * g.c_star / 32);
  g.nu_star = c * (1 - (1 - al) * (1 - al) / 4) * (1 - g.c_star / 64);
  g.eta_k = (1 - 0.4 * (1 + al) * (1 - 3 * al) * phi * c) / (g.nu_star - g.zeta_star / 2);
  g.gamma_star = (128 / (5 * pi)) * phi * phi * c * (1 + al) * (1 - g.c_star / 32);
  g.eta_kin = g.eta_k * (1 + 0.8 * phi * c * (1 + al)) + 0.6 * g.gamma_star;
  return g;
}

namespace {

// Field indices, in the order of profile_fields().
enum Field {
  kN, kPhi, kVr, kVtheta, kVz, kTg, kP, kPeos, kSigma, kSigmaK, kSigmaC,
  kDrz, kDrzCentroid, kMu, kI, kEta, kEtaFit, kEtaKin, kFieldCount
};
using Columns = std::vector<std::vector<double>>;  // [field][bin * components]

constexpr const char* kStress = "m u0^2 / d^3";

}  // namespace

const std::vector<ProfileField>& profile_fields() {
  static const std::vector<ProfileField> f = {
      {"n", "1 / d^3", "number density of grains in the bin of M", 1, &Profiles::n},
      {"phi", "1", "volume fraction n pi d^3 / 6", 1, &Profiles::phi},
      {"v_r", "u0", "mean radial velocity (sum m v_r) / (sum m)", 1, &Profiles::v_r},
      {"v_theta", "u0", "mean azimuthal velocity", 1, &Profiles::v_theta},
      {"v_z", "u0", "mean axial velocity", 1, &Profiles::v_z},
      {"T_g", "m u0^2", "granular temperature tr sigma_kinetic / (3 n)", 1, &Profiles::T_g},
      {"P", kStress, "pressure tr sigma / 3 (compression positive)", 1, &Profiles::P},
      {"P_eos", kStress, "n T_g [1 + 2 phi (1 + e_eff) chi(phi)]; NaN where phi >= phi_c", 1, &Profiles::P_eos},
      {"sigma", kStress, "stress sigma_kinetic + sigma_contact, [bin][a][b] in (r, theta, z)", 9, &Profiles::sigma},
      {"sigma_kinetic", kStress, "kinetic stress: m v v about the bin's mean velocity / (V samples)", 9,
       &Profiles::sigma_kinetic},
      {"sigma_contact", kStress, "contact stress sum F_a r_b / (V samples); [a][b] = F_a r_b, not symmetric", 9,
       &Profiles::sigma_contact},
      {"D_rz", "u0 / d", "shear rate dv_r/dz + dv_z/dr with the paper's spacings dz/2 and dr (meshes H, S)", 1,
       &Profiles::D_rz},
      {"D_rz_centroid", "u0 / d", "D_rz with the distances between the bins' measured mean z and mean rho", 1,
       &Profiles::D_rz_centroid},
      {"mu_star", "1", "effective friction -sigma_rz / P (sigma_rz = F_r r_z element)", 1, &Profiles::mu_star},
      {"I", "1", "inertia number D_rz sqrt(m / (P d))", 1, &Profiles::I},
      {"eta_star", "1", "(-sigma_rz / D_rz) / eta0, eta0 = 5 sqrt(m T_g / pi) / (16 d^2)", 1, &Profiles::eta_star},
      {"eta_star_fit", "1", "(16 a / 5) sqrt(6 phi (1 + 2 phi (1 + e_eff) chi)), a from the mu* = a I fit", 1,
       &Profiles::eta_star_fit},
      {"eta_star_kin", "1", "Garzo-Dufty kinetic-theory eta* at alpha = e_eff", 1, &Profiles::eta_star_kin},
  };
  return f;
}

namespace {

double mean_of(const MeshSums& ms, const std::vector<double>& sum, int bin) { return sum[bin] / ms.count[bin]; }
double mean_v(const MeshSums& ms, int bin, int a, double m) { return ms.sum_mv[3 * bin + a] / (m * ms.count[bin]); }

// Every formula of SPEC §9 from one set of sums (a run, a block, a pool).
Columns derive_columns(const AnalysisSetup& su, const MeshSums& M, const MeshSums& H, const MeshSums& S,
                       double samples, double a) {
  const int K = su.bins;
  const double m = su.mass, d = su.diameter, dz = su.dz, dr = su.dr, e = su.e_eff;
  Columns c(kFieldCount);
  for (int f = 0; f < kFieldCount; ++f) c[f].assign(static_cast<std::size_t>(K) * profile_fields()[f].components, 0.0);

  for (int k = 0; k < K; ++k) {
    const double V = pi * (2 * k + 1) * dr * dr * dz;
    const double VS = V * samples;
    const double mass = m * M.count[k];
    const double n = M.count[k] / VS;
    const double phi = n * pi * d * d * d / 6;
    double sk[9], sc[9], s[9];
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        const int ij = 3 * i + j;
        // Fluctuations about this set's own mean velocity of the bin.
        sk[ij] = (M.sum_mvv[9 * k + ij] - M.sum_mv[3 * k + i] * M.sum_mv[3 * k + j] / mass) / VS;
        sc[ij] = M.sum_fr[9 * k + ij] / VS;
        s[ij] = sk[ij] + sc[ij];
      }
    const double T_g = (sk[0] + sk[4] + sk[8]) / (3 * n);
    const double P = (s[0] + s[4] + s[8]) / 3;
    const double sigma_rz = s[2];

    // Paper's spacings: H halves dz/2 apart, S bins dr apart.
    const double dvr = mean_v(H, K + k, 0, m) - mean_v(H, k, 0, m);
    const double dvz = mean_v(S, k + 1, 2, m) - mean_v(S, k, 2, m);
    const double D_rz = dvr / (dz / 2) + dvz / dr;
    const double D_rz_c = dvr / (mean_of(H, H.sum_z, K + k) - mean_of(H, H.sum_z, k)) +
                          dvz / (mean_of(S, S.sum_rho, k + 1) - mean_of(S, S.sum_rho, k));
    const double eta0 = 5 * std::sqrt(m * T_g / pi) / (16 * d * d);

    c[kN][k] = n;
    c[kPhi][k] = phi;
    c[kVr][k] = M.sum_mv[3 * k + 0] / mass;
    c[kVtheta][k] = M.sum_mv[3 * k + 1] / mass;
    c[kVz][k] = M.sum_mv[3 * k + 2] / mass;
    c[kTg][k] = T_g;
    c[kP][k] = P;
    c[kPeos][k] = n * T_g * eos_ratio(phi, e);
    for (int ij = 0; ij < 9; ++ij) {
      c[kSigma][9 * k + ij] = s[ij];
      c[kSigmaK][9 * k + ij] = sk[ij];
      c[kSigmaC][9 * k + ij] = sc[ij];
    }
    c[kDrz][k] = D_rz;
    c[kDrzCentroid][k] = D_rz_c;
    c[kMu][k] = -sigma_rz / P;
    c[kI][k] = D_rz * std::sqrt(m / (P * d));
    c[kEta][k] = (-sigma_rz / D_rz) / eta0;
    c[kEtaFit][k] = eta_star_fit_form(phi, e, a);
    c[kEtaKin][k] = garzo_dufty(phi, e).eta_kin;
  }
  return c;
}

Columns derive_columns(const AnalysisSetup& su, const RawSums& pooled_one_block, double a) {
  return derive_columns(su, pooled_one_block.M[0], pooled_one_block.H[0], pooled_one_block.S[0],
                        pooled_one_block.samples[0], a);
}

// SD / sqrt(n) over the finite values; shifted by the first so that equal
// values give exactly zero.
double standard_error(const std::vector<double>& xs) {
  std::vector<double> v;
  for (double x : xs)
    if (std::isfinite(x)) v.push_back(x);
  if (v.size() < 2) return not_a_number;
  const double x0 = v[0];
  double mean = 0;
  for (double x : v) mean += x - x0;
  mean /= static_cast<double>(v.size());
  double ss = 0;
  for (double x : v) ss += (x - x0 - mean) * (x - x0 - mean);
  const double nv = static_cast<double>(v.size());
  return std::sqrt(ss / (nv - 1) / nv);
}

// Element-wise standard error over a set of Columns.
Columns errors_of(const std::vector<Columns>& sets) {
  Columns out(kFieldCount);
  if (sets.empty()) return out;
  for (int f = 0; f < kFieldCount; ++f) {
    out[f].resize(sets[0][f].size());
    std::vector<double> xs(sets.size());
    for (std::size_t i = 0; i < out[f].size(); ++i) {
      for (std::size_t s = 0; s < sets.size(); ++s) xs[s] = sets[s][f][i];
      out[f][i] = standard_error(xs);
    }
  }
  return out;
}

void check_shape(const AnalysisSetup& su, const RawSums& r) {
  const auto B = static_cast<std::size_t>(su.blocks), K = static_cast<std::size_t>(su.bins);
  bool ok = r.M.size() == B && r.H.size() == B && r.S.size() == B && r.samples.size() == B;
  for (std::size_t b = 0; ok && b < B; ++b)
    ok = r.M[b].count.size() == K && r.H[b].count.size() == 2 * K && r.S[b].count.size() == K + 1;
  if (!ok) throw std::invalid_argument("raw sums do not match the analysis setup (bins, blocks)");
}

}  // namespace

RawSums pool_blocks(const RawSums& run) {
  RawSums out;
  out.M.resize(1);
  out.H.resize(1);
  out.S.resize(1);
  out.samples.assign(1, 0.0);
  for (std::size_t b = 0; b < run.M.size(); ++b) {
    if (b == 0) {
      out.M[0] = run.M[0];
      out.H[0] = run.H[0];
      out.S[0] = run.S[0];
    } else {
      out.M[0].add(run.M[b]);
      out.H[0].add(run.H[b]);
      out.S[0].add(run.S[b]);
    }
    out.samples[0] += run.samples[b];
  }
  return out;
}

RawSums pool_runs(const std::vector<RawSums>& runs) {
  if (runs.empty()) throw std::invalid_argument("pool_runs: no runs");
  RawSums out = runs[0];
  for (std::size_t r = 1; r < runs.size(); ++r) {
    if (runs[r].M.size() != out.M.size()) throw std::invalid_argument("pool_runs: block counts differ");
    for (std::size_t b = 0; b < out.M.size(); ++b) {
      out.M[b].add(runs[r].M[b]);
      out.H[b].add(runs[r].H[b]);
      out.S[b].add(runs[r].S[b]);
      out.samples[b] += runs[r].samples[b];
    }
  }
  return out;
}

Profiles derive_profiles(const AnalysisSetup& su, const std::vector<RawSums>& runs, double a) {
  for (const auto& r : runs) check_shape(su, r);
  const RawSums blockwise = pool_runs(runs);
  const RawSums total = pool_blocks(blockwise);
  const Columns value = derive_columns(su, total, a);

  std::vector<Columns> per_block;
  for (int b = 0; b < su.blocks; ++b)
    per_block.push_back(derive_columns(su, blockwise.M[b], blockwise.H[b], blockwise.S[b], blockwise.samples[b], a));
  const Columns err_block = errors_of(per_block);
  Columns err = err_block;
  if (runs.size() > 1) {
    std::vector<Columns> per_run;
    for (const auto& r : runs) per_run.push_back(derive_columns(su, pool_blocks(r), a));
    err = errors_of(per_run);
  }

  Profiles p;
  p.bins = su.bins;
  p.runs = static_cast<int>(runs.size());
  p.blocks = su.blocks;
  p.samples = total.samples[0];
  const auto& fields = profile_fields();
  for (int f = 0; f < kFieldCount; ++f) {
    Quantity& q = p.*(fields[f].member);
    q.value = value[f];
    q.err = err[f];
    q.err_block = err_block[f];
  }
  for (int k = 0; k < su.bins; ++k) {
    p.r_center.push_back((k + 0.5) * su.dr);
    p.eos_valid.push_back(p.phi.value[k] < phi_c ? 1 : 0);
  }
  return p;
}

void append_fit_points(const Profiles& p, std::vector<FitPoint>& points) {
  for (int k = 0; k < p.bins; ++k) {
    const double I = p.I.value[k], mu = p.mu_star.value[k], e = p.mu_star.err[k];
    if (!p.eos_valid[k] || !std::isfinite(I) || !std::isfinite(mu) || !std::isfinite(e)) continue;
    if (!(I > 0) || !(e > 0)) continue;
    points.push_back({I, mu, e});
  }
}

MuIFit fit_mu_I(const std::vector<FitPoint>& pts) {
  MuIFit fit;
  fit.n_points = static_cast<std::int64_t>(pts.size());
  if (pts.empty()) return fit;
  // Weighted normal equations for y = c0 + c1 x; the through-origin fit
  // is the (1,1) block alone.
  Eigen::Matrix2d A = Eigen::Matrix2d::Zero();
  Eigen::Vector2d rhs = Eigen::Vector2d::Zero();
  for (const auto& q : pts) {
    const double w = 1 / (q.mu_star_err * q.mu_star_err);
    A(0, 0) += w;
    A(0, 1) += w * q.I;
    A(1, 1) += w * q.I * q.I;
    rhs(0) += w * q.mu_star;
    rhs(1) += w * q.I * q.mu_star;
  }
  A(1, 0) = A(0, 1);
  fit.a = rhs(1) / A(1, 1);
  fit.a_err = 1 / std::sqrt(A(1, 1));
  if (pts.size() > 1) {
    double chi2 = 0;
    for (const auto& q : pts) chi2 += std::pow((q.mu_star - fit.a * q.I) / q.mu_star_err, 2);
    fit.chi2_dof = chi2 / static_cast<double>(pts.size() - 1);
    if (A.determinant() > 0) {
      const Eigen::Matrix2d cov = A.inverse();
      const Eigen::Vector2d c = cov * rhs;
      fit.mu_0 = c(0);
      fit.a_free = c(1);
      fit.mu_0_err = std::sqrt(cov(0, 0));
      fit.a_free_err = std::sqrt(cov(1, 1));
    }
  }
  return fit;
}

bool window_empty(const AnalysisSetup& su, const RawSums& raw) {
  double n = 0;
  for (double s : raw.samples) n += s;
  return !(su.window_end > su.window_start) || n <= 0;
}

RunAnalysis analyse_run(const AnalysisSetup& su, const RawSums& raw) {
  RunAnalysis ra;
  ra.empty = window_empty(su, raw);
  if (ra.empty) return ra;
  // eta_star_fit needs the fit's a, the fit needs mu* and I: derive twice.
  std::vector<FitPoint> pts;
  append_fit_points(derive_profiles(su, {raw}), pts);
  ra.fit = fit_mu_I(pts);
  ra.profiles = derive_profiles(su, {raw}, ra.fit.a);
  return ra;
}

// ---- HDF5 ----

namespace {

const char* binning_name(ContactBinning b) {
  return b == ContactBinning::GrainCentre ? "grain_centre" : "contact_point";
}

struct RawField {
  const char* name;
  const char* unit;
  const char* description;
  int components;
  std::vector<double> MeshSums::*member;
};
const RawField kRawFields[] = {
    {"count", "1", "grain count summed over the block's samples", 1, &MeshSums::count},
    {"sum_rho", "d", "sum of rho over the counted grains", 1, &MeshSums::sum_rho},
    {"sum_z", "d", "sum of z over the counted grains", 1, &MeshSums::sum_z},
    {"sum_mv", "m u0", "sum of m v, (r, theta, z) at each grain", 3, &MeshSums::sum_mv},
    {"sum_mvv", "m u0^2", "sum of m v_a v_b, (r, theta, z) at each grain", 9, &MeshSums::sum_mvv},
    {"sum_fr", "m u0^2", "sum of F_a r_b over contacts (F on i, r = r_i - r_j), frame at the binning point", 9,
     &MeshSums::sum_fr},
};

std::vector<hsize_t> dims_of(std::size_t lead, std::size_t bins, int components) {
  std::vector<hsize_t> d = {lead, bins};
  if (components == 3) d.push_back(3);
  if (components == 9) {
    d.push_back(3);
    d.push_back(3);
  }
  return d;
}

void write_mesh(h5::Node& g, const std::vector<MeshSums>& blocks, std::size_t bins, const std::string& what) {
  for (const auto& f : kRawFields) {
    std::vector<double> flat;
    for (const auto& b : blocks) flat.insert(flat.end(), (b.*f.member).begin(), (b.*f.member).end());
    g.write(f.name, flat, f.unit, std::string(f.description) + "; mesh " + what + ", [block][bin]...",
            dims_of(blocks.size(), bins, f.components));
  }
}

std::vector<MeshSums> read_mesh(const h5::Node& g, std::size_t blocks, std::size_t bins, const std::string& what) {
  std::vector<MeshSums> out(blocks);
  for (auto& m : out) m.resize(bins);
  for (const auto& f : kRawFields) {
    std::vector<hsize_t> dims;
    const auto flat = g.read_double(f.name, &dims);
    if (dims != dims_of(blocks, bins, f.components))
      throw std::runtime_error("/analysis/raw/" + what + "/" + f.name + " has the wrong shape");
    const std::size_t per = bins * f.components;
    for (std::size_t b = 0; b < blocks; ++b)
      (out[b].*f.member).assign(flat.begin() + b * per, flat.begin() + (b + 1) * per);
  }
  return out;
}

}  // namespace

void write_profiles(h5::Node& g, const Profiles& p, bool with_err_block) {
  const auto K = static_cast<std::size_t>(p.bins);
  g.write("r_center", p.r_center, "d", "radial centre (k + 1/2) dr of the bin of M");
  for (const auto& f : profile_fields()) {
    const Quantity& q = p.*(f.member);
    const auto dims = f.components == 9 ? std::vector<hsize_t>{K, 3, 3} : std::vector<hsize_t>{K};
    const std::string name = f.name;
    g.write(name, q.value, f.unit, f.description, dims);
    g.write(name + "_err", q.err, f.unit,
            std::string("error of ") + f.name +
                (p.runs > 1 ? ": SD / sqrt(n) of the per-run values" : ": SD / sqrt(B) of the block values"),
            dims);
    if (with_err_block)
      g.write(name + "_err_block", q.err_block, f.unit,
              std::string("error of ") + f.name + ": SD / sqrt(B) of the blockwise pooled block values", dims);
  }
  g.write("eos_valid", p.eos_valid, "1", "1 where phi < phi_c (P_eos, eta_star_fit, eta_star_kin defined)");
  g.attr("runs", static_cast<std::int64_t>(p.runs));
  g.attr("blocks", static_cast<std::int64_t>(p.blocks));
  g.attr("samples", static_cast<std::int64_t>(p.samples));
}

void write_fit(h5::Node& g, const MuIFit& fit) {
  g.attr("a", fit.a);
  g.attr("a_err", fit.a_err);
  g.attr("chi2_dof", fit.chi2_dof);
  g.attr("mu_0", fit.mu_0);
  g.attr("mu_0_err", fit.mu_0_err);
  g.attr("a_free", fit.a_free);
  g.attr("a_free_err", fit.a_free_err);
  g.attr("n_points", fit.n_points);
}

RunAnalysis write_analysis(h5::Node& root, const AnalysisSetup& su, const RawSums& raw) {
  check_shape(su, raw);
  RunAnalysis ra = analyse_run(su, raw);
  h5::Node an = root.group("analysis");
  double samples = 0;
  for (double s : raw.samples) samples += s;
  an.attr("window_start", su.window_start);
  an.attr("window_end", su.window_end);
  an.attr("samples", static_cast<std::int64_t>(samples));
  an.attr("window", std::string(ra.empty ? "empty" : "ok"));
  an.attr("dz", su.dz);
  an.attr("dr", su.dr);
  an.attr("bins", static_cast<std::int64_t>(su.bins));
  an.attr("blocks", static_cast<std::int64_t>(su.blocks));
  an.attr("e_eff", su.e_eff);
  an.attr("mass", su.mass);
  an.attr("diameter", su.diameter);
  an.attr("contact_binning", std::string(binning_name(su.binning)));

  h5::Node rg = an.group("raw");
  const auto K = static_cast<std::size_t>(su.bins);
  h5::Node gm = rg.group("M"), gh = rg.group("H"), gs = rg.group("S");
  write_mesh(gm, raw.M, K, "M (bins k = 0..K-1)");
  write_mesh(gh, raw.H, 2 * K, "H (lower halves k = 0..K-1, then upper halves)");
  write_mesh(gs, raw.S, K + 1, "S (shifted bins s_0..s_K)");
  rg.write("samples", raw.samples, "1", "samples taken in each block");

  if (!ra.empty) {
    h5::Node pg = root.group("profiles");
    write_profiles(pg, ra.profiles, false);
    h5::Node fg = root.group("fit");
    write_fit(fg, ra.fit);
  }
  return ra;
}

std::string string_attribute(const h5::Node& node, const std::string& name) {
  const hid_t a = H5Aopen(node.id(), name.c_str(), H5P_DEFAULT);
  if (a < 0) throw std::runtime_error("no attribute " + name);
  h5::Handle ah(a, H5Aclose);
  h5::Handle ft(H5Aget_type(a), H5Tclose);
  if (H5Tget_class(ft.id()) != H5T_STRING) throw std::runtime_error("attribute " + name + " is not a string");
  h5::Handle mt(H5Tcopy(ft.id()), H5Tclose);
  if (H5Tis_variable_str(ft.id()) > 0) {
    char* p = nullptr;
    if (H5Aread(a, mt.id(), &p) < 0) throw std::runtime_error("cannot read attribute " + name);
    std::string s = p ? p : "";
    H5free_memory(p);
    return s;
  }
  std::vector<char> buf(H5Tget_size(ft.id()) + 1, '\0');
  if (H5Aread(a, mt.id(), buf.data()) < 0) throw std::runtime_error("cannot read attribute " + name);
  return std::string(buf.data());
}

AnalysisRecord read_analysis(const h5::Node& root) {
  if (!root.exists("analysis")) throw std::runtime_error("no /analysis group");
  const h5::Node an = root.open_group("analysis");
  AnalysisRecord rec;
  AnalysisSetup& su = rec.setup;
  for (const char* a : {"window_start", "window_end", "dz", "dr", "bins", "blocks", "e_eff", "window"})
    if (!an.has_attr(a)) throw std::runtime_error(std::string("/analysis has no attribute ") + a);
  su.window_start = an.attr_double("window_start");
  su.window_end = an.attr_double("window_end");
  su.dz = an.attr_double("dz");
  su.dr = an.attr_double("dr");
  su.bins = static_cast<int>(an.attr_int("bins"));
  su.blocks = static_cast<int>(an.attr_int("blocks"));
  su.e_eff = an.attr_double("e_eff");
  if (an.has_attr("mass")) su.mass = an.attr_double("mass");
  if (an.has_attr("diameter")) su.diameter = an.attr_double("diameter");
  if (an.has_attr("contact_binning"))
    su.binning = string_attribute(an, "contact_binning") == "grain_centre" ? ContactBinning::GrainCentre
                                                                       : ContactBinning::ContactPoint;
  rec.window = string_attribute(an, "window");
  if (su.bins < 1 || su.blocks < 1) throw std::runtime_error("/analysis has bins or blocks < 1");

  const h5::Node rg = an.open_group("raw");
  const auto B = static_cast<std::size_t>(su.blocks), K = static_cast<std::size_t>(su.bins);
  rec.raw.M = read_mesh(rg.open_group("M"), B, K, "M");
  rec.raw.H = read_mesh(rg.open_group("H"), B, 2 * K, "H");
  rec.raw.S = read_mesh(rg.open_group("S"), B, K + 1, "S");
  rec.raw.samples = rg.read_double("samples");
  if (rec.raw.samples.size() != B) throw std::runtime_error("/analysis/raw/samples has the wrong shape");
  return rec;
}

Profiles read_profiles(const h5::Node& g) {
  Profiles p;
  p.r_center = g.read_double("r_center");
  p.bins = static_cast<int>(p.r_center.size());
  for (const auto& f : profile_fields()) {
    Quantity& q = p.*(f.member);
    const std::string name = f.name;
    q.value = g.read_double(name);
    q.err = g.read_double(name + "_err");
    q.err_block = g.exists(name + "_err_block") ? g.read_double(name + "_err_block") : q.err;
    const std::size_t want = static_cast<std::size_t>(p.bins) * f.components;
    if (q.value.size() != want || q.err.size() != want || q.err_block.size() != want)
      throw std::runtime_error("profiles/" + name + " has the wrong shape");
  }
  for (std::int64_t v : g.read_int("eos_valid")) p.eos_valid.push_back(v != 0 ? 1 : 0);
  if (p.eos_valid.size() != static_cast<std::size_t>(p.bins)) throw std::runtime_error("profiles/eos_valid has the wrong shape");
  if (g.has_attr("runs")) p.runs = static_cast<int>(g.attr_int("runs"));
  if (g.has_attr("blocks")) p.blocks = static_cast<int>(g.attr_int("blocks"));
  if (g.has_attr("samples")) p.samples = static_cast<double>(g.attr_int("samples"));
  return p;
}

MuIFit read_fit(const h5::Node& g) {
  MuIFit f;
  auto get = [&](const char* n, double& v) {
    if (g.has_attr(n)) v = g.attr_double(n);
  };
  get("a", f.a);
  get("a_err", f.a_err);
  get("chi2_dof", f.chi2_dof);
  get("mu_0", f.mu_0);
  get("mu_0_err", f.mu_0_err);
  get("a_free", f.a_free);
  get("a_free_err", f.a_free_err);
  if (g.has_attr("n_points")) f.n_points = g.attr_int("n_points");
  return f;
}

}  // namespace granjet
