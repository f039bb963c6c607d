// `granjet analyse` (SPEC §11): run files grouped into cases and fit groups,
// pooled (SPEC §9), and printed as near-wall tables and mu*(I) fits.
#pragma once
#include <iosfwd>
#include <string>
#include <vector>

#include "engine/config.hpp"
#include "engine/rheology.hpp"

namespace granjet {

/// One run file's analysis as read back.
struct RunInput {
  std::string file;
  Config cfg;
  AnalysisRecord analysis;
};

/// Runs equal but for jet.seed, run.* and output.* (SPEC §11).
struct CaseResult {
  std::string name;   // differing keys as key=value joined by "__", or "all"
  std::string group;  // name without jet.phi_tilde, or "all"
  std::vector<std::size_t> runs;        // indices into the inputs of the pooled runs
  std::vector<std::size_t> empty_runs;  // runs with an empty window, left out
  bool empty = true;  // no run with samples
  AnalysisSetup setup;
  Profiles profiles;  // eta_star_fit from the fit group's a
};
struct FitGroupResult {
  std::string name;
  std::vector<std::size_t> cases;
  MuIFit fit;
};
struct PooledRuns {
  std::vector<CaseResult> cases;
  std::vector<FitGroupResult> groups;
};

/// Groups, pools and fits; throws BadInput if the runs of one case have
/// different meshes or blocks.
PooledRuns pool_cases(const std::vector<RunInput>& runs);

/// "0.1234(56)": the error in units of the value's last digit, 1 significant
/// digit (2 when it starts with 1); "-" for NaN, "(?)" for an unknown error.
std::string value_with_error(double value, double error);

/// The near-wall table (r, phi, v_r, sqrt(T_g/m), P, P_eos, D_rz, mu*, I,
/// eta*, eta*_kin, each with its error), aligned columns.
void print_profiles(std::ostream& out, const Profiles& p, double mass = 1.0);
void print_fit(std::ostream& out, const MuIFit& fit);

/// The command: returns 0, or 2 (message naming each bad file on `err`) if a
/// file is missing, unreadable, has no /analysis (nor /cases) or a newer
/// schema_version.
int analyse_files(const std::vector<std::string>& files, std::ostream& out, std::ostream& err);

}  // namespace granjet
