// One run from configuration to a complete HDF5 file (SPEC §10, §11): output
// and resume rules, checkpoints, progress, signals, the end-of-run summary.
#pragma once
#include <iosfwd>
#include <optional>
#include <string>

#include "engine/config.hpp"
#include "engine/simulation.hpp"

namespace granjet {

struct RunRequest {
  Config cfg;
  std::string output;                   // the run file (cfg.output.file unless --output)
  std::optional<std::string> initial;   // --initial SNAPSHOT.h5
  std::string initial_group = "/final";
  bool overwrite = false;
  bool quiet = false;
  std::string label;                    // prefix of progress lines (ensembles)
};

struct RunResult {
  int exit_code = 0;          // SPEC §11 exit codes
  bool already_complete = false;
  bool resumed = false;
};

/// Runs (or resumes, or skips) one simulation. Progress and messages go to
/// `err`, the summary to `out`. BadInput is thrown before anything is written.
RunResult run_simulation(const RunRequest& req, std::ostream& out, std::ostream& err);

/// Reads the grains (type 0) of GROUP in an HDF5 snapshot; throws BadInput
/// naming the file and what is wrong.
InitialGrains read_initial(const std::string& path, const std::string& group);

/// The canonical configuration and hash stored in a run or checkpoint file;
/// nullopt if the file does not exist or is not a granjet file.
struct FileStatus {
  std::string status, config_hash;
};
std::optional<FileStatus> read_file_status(const std::string& path);

}  // namespace granjet
