// Sweep parsing and expansion (SPEC §11, "Sweep file of granjet ensemble").
#include "engine/sweep.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <toml.hpp>

#include "engine/errors.hpp"

namespace granjet {
namespace {

// A TOML scalar as TOML text, numbers in their shortest round-trip form.
std::string toml_text(const toml::value& v, const std::string& where) {
  if (v.is_integer()) return std::to_string(v.as_integer());
  if (v.is_floating()) {
    const double d = v.as_floating();
    if (!std::isfinite(d)) throw BadInput(where + ": not a finite number");
    char buf[64];
    auto r = std::to_chars(buf, buf + sizeof buf, d);
    std::string s(buf, r.ptr);
    if (s.find_first_of(".eE") == std::string::npos) s += ".0";  // stays a float
    return s;
  }
  if (v.is_boolean()) return v.as_boolean() ? "true" : "false";
  if (v.is_string()) {
    std::string out = "\"";
    for (char c : v.as_string().str) {
      if (c == '"' || c == '\\') out += '\\';
      out += c;
    }
    return out + "\"";
  }
  throw BadInput(where + ": expected a number, a boolean or a string");
}

bool known_key(const std::string& key) {
  const auto& keys = config_keys();
  return std::binary_search(keys.begin(), keys.end(), key);
}

}  // namespace

std::string name_value(const std::string& t) {
  if (t.size() >= 2 && t.front() == '"' && t.back() == '"') return t.substr(1, t.size() - 2);
  // A float written as "2.0" keeps its shortest form "2" in a name.
  if (t.size() > 2 && t.compare(t.size() - 2, 2, ".0") == 0 && t.find_first_of("eE") == std::string::npos)
    return t.substr(0, t.size() - 2);
  return t;
}

Sweep load_sweep(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw BadInput("sweep file " + path + ": is a directory, not a sweep file (TOML)");
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  if (in) text << in.rdbuf();
  if (!in || in.bad()) throw BadInput("sweep file " + path + ": cannot be read");
  return load_sweep_text(text.str(), path);
}

Sweep load_sweep_text(const std::string& text, const std::string& path) {
  namespace fs = std::filesystem;
  Sweep sw;
  sw.path = path;
  toml::value root;
  try {
    std::istringstream in(text);
    root = toml::parse(in, path);
  } catch (const std::exception& e) {
    throw BadInput("sweep file " + path + ": not valid TOML: " + toml_error_line(e.what()));
  }
  std::vector<std::string> bad;
  const std::string where = "sweep file " + path;
  if (!root.is_table()) throw BadInput(where + ": expected a TOML table");
  for (const auto& [k, v] : root.as_table()) {
    if (k == "preset") {
      if (!v.is_string()) bad.push_back(where + ": preset must be a string (rheology, cone, sheet)");
      else sw.preset = v.as_string().str;
    } else if (k == "config") {
      if (!v.is_string()) bad.push_back(where + ": config must be a string (a TOML file relative to the sweep file)");
      else sw.config = (fs::path(path).parent_path() / v.as_string().str).lexically_normal().string();
    } else if (k == "replicate") {
      if (!v.is_string()) bad.push_back(where + ": replicate must be a string naming a key, e.g. \"jet.seed\"");
      else sw.replicate = v.as_string().str;
    } else if (k == "set" || k == "axes") {
      if (!v.is_table()) {
        bad.push_back(where + ": [" + k + "] must be a table of \"section.key\" = value");
        continue;
      }
      for (const auto& [key, val] : v.as_table()) {
        const std::string kw = where + ": " + k + " \"" + key + "\"";
        if (!known_key(key)) {
          bad.push_back(kw + ": unknown key (keys are section.key, e.g. jet.phi_tilde; see granjet's README)");
          continue;
        }
        try {
          if (k == "set") {
            sw.set.emplace_back(key, toml_text(val, kw));
          } else if (val.is_array()) {
            std::vector<std::string> values;
            for (const auto& e : val.as_array()) values.push_back(toml_text(e, kw));
            if (values.empty()) bad.push_back(kw + ": empty axis (give at least one value)");
            else sw.axes.emplace_back(key, values);
          } else if (val.is_table()) {
            std::int64_t from = 0, to = 0, step = 1;
            for (const auto& [rk, rv] : val.as_table()) {
              if (!rv.is_integer()) {
                bad.push_back(kw + "." + rk + ": a range takes integers (from, to, step)");
                continue;
              }
              if (rk == "from") from = rv.as_integer();
              else if (rk == "to") to = rv.as_integer();
              else if (rk == "step") step = rv.as_integer();
              else bad.push_back(kw + ": unknown range key '" + rk + "' (allowed: from, to, step)");
            }
            if (!val.as_table().count("from") || !val.as_table().count("to"))
              bad.push_back(kw + ": a range needs from and to");
            else if (step <= 0)
              bad.push_back(kw + ": step must be a positive integer");
            else if (to < from)
              bad.push_back(kw + ": empty axis (to < from)");
            else if ((static_cast<std::uint64_t>(to) - static_cast<std::uint64_t>(from)) /
                         static_cast<std::uint64_t>(step) >= kMaxSweepRuns)
              bad.push_back(kw + ": the range {from = " + std::to_string(from) + ", to = " + std::to_string(to) +
                            ", step = " + std::to_string(step) + "} has more than " +
                            std::to_string(kMaxSweepRuns) + " values (at most " + std::to_string(kMaxSweepRuns) +
                            " runs in a sweep)");
            else {
              // Counted, not stepped to `to`: x += step may not pass INT64_MAX.
              const std::uint64_t n =
                  (static_cast<std::uint64_t>(to) - static_cast<std::uint64_t>(from)) / static_cast<std::uint64_t>(step) + 1;
              std::vector<std::string> values;
              for (std::uint64_t k = 0; k < n; ++k)
                values.push_back(std::to_string(static_cast<std::int64_t>(static_cast<std::uint64_t>(from) +
                                                                          k * static_cast<std::uint64_t>(step))));
              sw.axes.emplace_back(key, values);
            }
          } else {
            bad.push_back(kw + ": an axis is an array of values or a range {from = a, to = b}");
          }
        } catch (const BadInput& e) {
          bad.push_back(e.what());
        }
      }
    } else {
      bad.push_back(where + ": unknown key '" + k + "' (allowed: preset, config, replicate, [set], [axes])");
    }
  }
  if (!known_key(sw.replicate)) bad.push_back(where + ": replicate = \"" + sw.replicate + "\" is not a configuration key");
  // [set] is one layer and so are the axes: an exclusive pair in either is
  // bad input (SPEC §11), not settled by key order.
  auto check_exclusive = [&](const auto& table, const std::string& what) {
    for (const auto& entry : table) {
      const std::string p = exclusive_partner(entry.first);
      if (entry.first < p &&
          std::any_of(table.begin(), table.end(), [&](const auto& e) { return e.first == p; }))
        bad.push_back(where + ": " + what + " gives both \"" + entry.first + "\" and \"" + p +
                      "\"; give only one of them");
    }
  };
  check_exclusive(sw.set, "[set]");
  check_exclusive(sw.axes, "[axes]");
  // Each run needs its own name (its file): repeated values, or two spellings
  // of one value (0.5 and 5e-1, 2 and 2.0), would make two runs write one file.
  std::size_t total_runs = 1;
  for (auto& [key, values] : sw.axes) {
    std::vector<std::string> names;
    for (const auto& v : values) names.push_back(name_value(v));
    std::sort(names.begin(), names.end());
    const auto dup = std::adjacent_find(names.begin(), names.end());
    if (dup != names.end())
      bad.push_back(where + ": axis \"" + key + "\" repeats the value " + *dup +
                    " (each run needs its own name and file)");
    total_runs = std::min(total_runs * values.size(), kMaxSweepRuns + 1);  // no overflow: both factors bounded
  }
  if (total_runs > kMaxSweepRuns)
    bad.push_back(where + ": the axes expand to more than " + std::to_string(kMaxSweepRuns) +
                  " runs; at most " + std::to_string(kMaxSweepRuns) + " runs in a sweep");
  if (!bad.empty()) throw BadInput(bad);
  std::sort(sw.set.begin(), sw.set.end());
  std::sort(sw.axes.begin(), sw.axes.end());

  // Cartesian product, first axis (in key order) slowest.
  std::vector<std::size_t> idx(sw.axes.size(), 0);
  std::size_t total = 1;
  for (const auto& a : sw.axes) total *= a.second.size();
  for (std::size_t r = 0; r < total; ++r) {
    std::size_t rem = r;
    for (std::size_t a = sw.axes.size(); a-- > 0;) {
      idx[a] = rem % sw.axes[a].second.size();
      rem /= sw.axes[a].second.size();
    }
    SweepRun run;
    run.sets = sw.set;
    std::string name, case_name, group_name;
    for (std::size_t a = 0; a < sw.axes.size(); ++a) {
      const auto& [key, values] = sw.axes[a];
      const std::string part = key + "=" + name_value(values[idx[a]]);
      name += (name.empty() ? "" : "__") + part;
      if (key != sw.replicate) {
        case_name += (case_name.empty() ? "" : "__") + part;
        if (key != "jet.phi_tilde") group_name += (group_name.empty() ? "" : "__") + part;
      }
      run.sets.emplace_back(key, values[idx[a]]);
    }
    run.name = name.empty() ? "all" : name;
    run.case_name = case_name.empty() ? "all" : case_name;
    run.group_name = group_name.empty() ? "all" : group_name;
    try {
      ConfigBuilder b;
      b.preset(sw.preset);
      if (!sw.config.empty()) b.file(sw.config);
      for (const auto& [k, v] : run.sets) b.set_value(k, v, where);
      run.cfg = b.resolve();
    } catch (const BadInput& e) {
      for (const auto& m : e.messages()) bad.push_back(where + ", run " + run.name + ": " + m);
    }
    sw.runs.push_back(std::move(run));
  }
  if (!bad.empty()) {
    // One message per distinct problem: a bad [set] value fails every run alike.
    std::sort(bad.begin(), bad.end());
    bad.erase(std::unique(bad.begin(), bad.end()), bad.end());
    if (bad.size() > 20) {
      const auto n = bad.size();
      bad.resize(20);
      bad.push_back("... and " + std::to_string(n - 20) + " more");
    }
    throw BadInput(bad);
  }
  return sw;
}

}  // namespace granjet
