// Sweep files of `granjet ensemble` (SPEC §11): a base, overrides for every
// run, axes over any key, expanded into runs with deterministic names.
#pragma once
#include <string>
#include <utility>
#include <vector>

#include "engine/config.hpp"

namespace granjet {

/// One run of a sweep: its name (the axis settings), its layers and its
/// resolved configuration.
struct SweepRun {
  std::string name;       // "key=value" per axis, axes sorted by key, joined by "__"
  std::string case_name;  // name without the replicate axis, or "all"
  std::string group_name; // case name without jet.phi_tilde, or "all"
  std::vector<std::pair<std::string, std::string>> sets;  // key, TOML value: [set] then the axes
  Config cfg;
};

struct Sweep {
  std::string path;
  std::string preset = "rheology";
  std::string config;     // base config file, resolved against the sweep's folder ("" = none)
  std::string replicate = "jet.seed";
  std::vector<std::pair<std::string, std::string>> set;                 // [set], sorted by key
  std::vector<std::pair<std::string, std::vector<std::string>>> axes;  // sorted by key; values as TOML
  std::vector<SweepRun> runs;  // in expansion order (first axis slowest)
};

/// Parses and expands a sweep file; resolves every run's configuration.
/// Throws BadInput naming the file and each problem (syntax, unknown key,
/// empty axis, a bad value in any run) before any run starts.
Sweep load_sweep(const std::string& path);
/// As load_sweep, from the file's text; `path` names it in messages and
/// anchors a relative `config` (the fuzz target's entry point).
Sweep load_sweep_text(const std::string& text, const std::string& path);
/// At most this many runs in one sweep (a larger product of axes is bad input).
inline constexpr std::size_t kMaxSweepRuns = 10000;

/// "0.5", "3", "true", "locked": a TOML value as it appears in a run's name.
std::string name_value(const std::string& toml_value);

}  // namespace granjet
