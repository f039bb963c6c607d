// Near-wall rheology derived from the analyser's raw sums (SPEC §9): tables,
// block and seed errors, mu*(I) fits, and the /analysis, /profiles and /fit
// groups of the HDF5 layout (SPEC §11).
#pragma once
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "engine/analyser.hpp"
#include "engine/io_hdf5.hpp"

namespace granjet {

inline constexpr double not_a_number = std::numeric_limits<double>::quiet_NaN();
inline constexpr double phi_f = 0.49;  // freezing: chi switches branch
inline constexpr double phi_c = 0.64;  // chi diverges; EOS and kinetic theory invalid at or above

/// e_bar = e - (pi/2) mu + (9/2) mu^2 (Jenkins & Zhang 2002).
double effective_restitution(double e, double mu);
/// Radial distribution function at contact, SPEC §9; NaN for phi >= phi_c.
double chi(double phi);
/// P_eos / (n T_g) = 1 + 2 phi (1 + e) chi(phi).
double eos_ratio(double phi, double e);
/// (16 a / 5) sqrt(6 phi (1 + 2 phi (1 + e) chi)), the paper's fitted eta*.
double eta_star_fit_form(double phi, double e, double a);

/// Garzo & Dufty (1999), first Sonine approximation; all NaN for phi >= phi_c.
struct GarzoDufty {
  double c_star, zeta_star, nu_star, eta_k, gamma_star, eta_kin;
};
GarzoDufty garzo_dufty(double phi, double alpha);

/// One table column: per bin (times 9 for a tensor, row-major r theta z).
/// err is the error the SPEC asks for (seed error for several runs, else
/// block error); err_block the pooled block error.
struct Quantity {
  std::vector<double> value, err, err_block;
};

/// The near-wall table of one case (one run, or the pooled runs of a case).
struct Profiles {
  int bins = 0;
  int runs = 0;            // runs pooled
  int blocks = 0;
  double samples = 0;      // over all runs and blocks
  std::vector<double> r_center;
  Quantity n, phi, v_r, v_theta, v_z, T_g, P, P_eos, sigma, sigma_kinetic, sigma_contact, D_rz, D_rz_centroid,
      mu_star, I, eta_star, eta_star_fit, eta_star_kin;
  std::vector<std::uint8_t> eos_valid;  // phi < phi_c
};

/// Every Quantity of Profiles, in output order, with its HDF5 name, unit,
/// description and components per bin (1 or 9).
struct ProfileField {
  const char* name;
  const char* unit;
  const char* description;
  int components;
  Quantity Profiles::*member;
};
const std::vector<ProfileField>& profile_fields();

/// Sum of the blocks of one run: one block holding the whole window.
RawSums pool_blocks(const RawSums& run);
/// Blockwise sum over runs (block b of the result = sum of the runs' block b).
RawSums pool_runs(const std::vector<RawSums>& runs);

/// The table of one case from the raw sums of its runs (one for a single
/// run), all with the same setup. Values from the pooled sums; err: SD/sqrt(n)
/// of the per-run values if there are several runs, else the block error;
/// err_block: SD/sqrt(B) of the values of the blockwise pooled blocks. Blocks
/// or runs whose value is NaN (no grains, no samples) are left out of an
/// error; fewer than two finite values give a NaN error. `a` is the slope
/// of mu* = a I used by eta_star_fit (NaN: not known).
Profiles derive_profiles(const AnalysisSetup& setup, const std::vector<RawSums>& runs,
                         double a = not_a_number);

/// mu* = a I (through the origin) and mu* = mu_0 + a_free I, weighted by
/// 1 / mu_star_err^2. NaN where too few points.
struct MuIFit {
  double a = not_a_number, a_err = not_a_number, chi2_dof = not_a_number;
  double mu_0 = not_a_number, mu_0_err = not_a_number;
  double a_free = not_a_number, a_free_err = not_a_number;  // slope of the free-intercept fit
  std::int64_t n_points = 0;
};
struct FitPoint {
  double I, mu_star, mu_star_err;
};
/// Appends the bins of a case that enter a fit: eos_valid, mu*, I and the
/// mu* error finite, I > 0, error > 0.
void append_fit_points(const Profiles& p, std::vector<FitPoint>& points);
MuIFit fit_mu_I(const std::vector<FitPoint>& points);

/// A run's own analysis: profiles with eta_star_fit from the run's own fit.
struct RunAnalysis {
  bool empty = true;  // window empty or no samples: no profiles, no fit
  Profiles profiles;
  MuIFit fit;
};
bool window_empty(const AnalysisSetup& setup, const RawSums& raw);
RunAnalysis analyse_run(const AnalysisSetup& setup, const RawSums& raw);

/// Writes /analysis (attributes, raw sums) and, unless the window is empty,
/// /profiles and /fit under `root` (the file). Returns what it wrote.
RunAnalysis write_analysis(h5::Node& root, const AnalysisSetup& setup, const RawSums& raw);
/// The datasets of a Profiles (NAME, NAME_err, and NAME_err_block if asked).
void write_profiles(h5::Node& group, const Profiles& p, bool with_err_block);
/// The attributes of a fit group.
void write_fit(h5::Node& group, const MuIFit& fit);

/// Reads back /analysis under `root`; throws std::runtime_error naming what is missing.
struct AnalysisRecord {
  AnalysisSetup setup;
  RawSums raw;
  std::string window;  // "ok" or "empty"
};
AnalysisRecord read_analysis(const h5::Node& root);
/// Reads a group written by write_profiles (err_block = err if absent).
Profiles read_profiles(const h5::Node& group);
MuIFit read_fit(const h5::Node& group);

/// A string attribute, fixed or variable length, ASCII or UTF-8 (the memory
/// type copies the file's, so no character-set conversion is asked for).
std::string string_attribute(const h5::Node& node, const std::string& name);

}  // namespace granjet
