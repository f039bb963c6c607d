// `granjet ensemble` (SPEC §11): a sweep's runs on every core as child
// processes, across machines under mpirun or as a Slurm job array, resumable;
// combined.h5 pools each case's replicates and fits each group.
#pragma once
#include <iosfwd>
#include <optional>
#include <string>

#include "engine/sweep.hpp"

namespace granjet {

struct EnsembleOptions {
  std::string sweep_file;
  std::optional<int> jobs, threads_per_run;
  std::string output_dir;           // default: the sweep file's name without .toml
  std::optional<int> array_index, array_count;
  bool merge = false, dry_run = false, quiet = false;
  std::string self_exe;             // the granjet binary, for child runs
};

/// Exit code per SPEC §11: 0 all runs complete; 1 a run failed or (--merge)
/// runs are missing; 2 bad input; 130/143 interrupted.
int run_ensemble(const EnsembleOptions& opt, std::ostream& out, std::ostream& err);

/// combined.h5 from the complete run files of a sweep (written under a
/// temporary name, then renamed). Returns the names of runs left out.
std::vector<std::string> write_combined(const Sweep& sw, const std::string& dir, std::ostream& err);

/// DIR/runs/NAME.h5
std::string run_file(const std::string& dir, const SweepRun& run);

}  // namespace granjet
