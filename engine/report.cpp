// `granjet analyse` (SPEC §11): cases and fit groups from the resolved
// configurations, pooled as SPEC §9 asks, printed as tables and fits.
#include "engine/report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <ostream>
#include <set>
#include <sstream>

#include "engine/errors.hpp"

namespace granjet {
namespace {

constexpr std::int64_t kSchemaReadable = 1;  // newest schema_version this code reads

// What pooling ignores: the replicate key, run.* and output.* (SPEC §11).
Config case_config(Config c) {
  c.jet.seed = 0;
  c.run = Config::Run{};
  c.output = Config::Output{};
  c.preset = "rheology";
  return c;
}
Config group_config(const Config& c) {
  Config g = case_config(c);
  g.jet.phi_tilde = 1;
  return g;
}

// "section.key" -> value text of a canonical TOML text (labels only; the
// text itself decides equality).
std::map<std::string, std::string> canonical_keys(const std::string& text) {
  std::map<std::string, std::string> out;
  std::istringstream in(text);
  std::string line, section;
  auto trim = [](std::string s) {
    const auto b = s.find_first_not_of(" \t\r"), e = s.find_last_not_of(" \t\r");
    return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
  };
  while (std::getline(in, line)) {
    line = trim(line);
    if (line.empty() || line[0] == '#') continue;
    if (line.front() == '[' && line.back() == ']') {
      section = trim(line.substr(1, line.size() - 2));
      continue;
    }
    const auto eq = line.find('=');
    if (eq == std::string::npos) continue;
    std::string key = trim(line.substr(0, eq)), value = trim(line.substr(eq + 1));
    if (value.size() >= 2 && value.front() == '"' && value.back() == '"') value = value.substr(1, value.size() - 2);
    out[section.empty() ? key : section + "." + key] = value;
  }
  return out;
}

// Names from the keys that differ between the given texts, SPEC §11 style.
std::vector<std::string> names_from_differences(const std::vector<std::string>& texts, const std::string& skip) {
  std::vector<std::map<std::string, std::string>> kv;
  std::set<std::string> keys;
  for (const auto& t : texts) {
    kv.push_back(canonical_keys(t));
    for (const auto& [k, v] : kv.back()) keys.insert(k);
  }
  std::vector<std::string> differing;
  for (const auto& k : keys) {
    if (k == skip) continue;
    std::set<std::string> values;
    for (const auto& m : kv) values.insert(m.count(k) ? m.at(k) : "(unset)");
    if (values.size() > 1) differing.push_back(k);
  }
  std::vector<std::string> names;
  for (const auto& m : kv) {
    std::string n;
    for (const auto& k : differing) n += (n.empty() ? "" : "__") + k + "=" + (m.count(k) ? m.at(k) : "(unset)");
    names.push_back(n.empty() ? "all" : n);
  }
  return names;
}

bool same_mesh(const AnalysisSetup& a, const AnalysisSetup& b) {
  return a.dz == b.dz && a.dr == b.dr && a.bins == b.bins && a.blocks == b.blocks && a.e_eff == b.e_eff &&
         a.binning == b.binning && a.mass == b.mass && a.diameter == b.diameter;
}

bool run_empty(const RunInput& r) { return r.analysis.window == "empty" || window_empty(r.analysis.setup, r.analysis.raw); }

}  // namespace

PooledRuns pool_cases(const std::vector<RunInput>& runs) {
  PooledRuns out;
  // Cases in order of their canonical text (deterministic whatever the file order).
  std::map<std::string, std::vector<std::size_t>> by_case;
  for (std::size_t i = 0; i < runs.size(); ++i) by_case[canonical_text(case_config(runs[i].cfg))].push_back(i);
  std::vector<std::string> case_texts, group_texts;
  for (const auto& [text, idx] : by_case) {
    case_texts.push_back(text);
    group_texts.push_back(canonical_text(group_config(runs[idx[0]].cfg)));
  }
  const auto case_names = names_from_differences(case_texts, "");
  const auto group_names = names_from_differences(case_texts, "jet.phi_tilde");

  std::size_t c = 0;
  for (const auto& [text, idx] : by_case) {
    CaseResult cr;
    cr.name = case_names[c];
    cr.group = group_names[c];
    cr.setup = runs[idx[0]].analysis.setup;
    std::vector<RawSums> raws;
    for (std::size_t i : idx) {
      if (!same_mesh(runs[i].analysis.setup, cr.setup))
        throw BadInput(runs[i].file + ": its analysis mesh (dz, dr, bins, blocks, e_eff, binning) differs from " +
                       runs[idx[0]].file + ", a run of the same case");
      if (run_empty(runs[i])) {
        cr.empty_runs.push_back(i);
        continue;
      }
      cr.runs.push_back(i);
      raws.push_back(runs[i].analysis.raw);
    }
    cr.empty = raws.empty();
    if (!cr.empty) cr.profiles = derive_profiles(cr.setup, raws);
    out.cases.push_back(std::move(cr));
    ++c;
  }

  // Fit groups: one fit over the pooled bins of their cases, whose a then
  // enters each case's eta_star_fit.
  std::map<std::string, std::size_t> group_index;
  for (std::size_t i = 0; i < group_texts.size(); ++i) {
    auto [it, fresh] = group_index.try_emplace(group_texts[i], out.groups.size());
    if (fresh) out.groups.push_back({out.cases[i].group, {}, {}});
    out.groups[it->second].cases.push_back(i);
  }
  for (auto& g : out.groups) {
    std::vector<FitPoint> pts;
    for (std::size_t i : g.cases)
      if (!out.cases[i].empty) append_fit_points(out.cases[i].profiles, pts);
    g.fit = fit_mu_I(pts);
    for (std::size_t i : g.cases) {
      CaseResult& cr = out.cases[i];
      if (cr.empty) continue;
      std::vector<RawSums> raws;
      for (std::size_t r : cr.runs) raws.push_back(runs[r].analysis.raw);
      cr.profiles = derive_profiles(cr.setup, raws, g.fit.a);
    }
  }
  return out;
}

std::string value_with_error(double v, double e) {
  char buf[96];
  if (std::isnan(v)) return "-";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  if (!std::isfinite(e) || e < 0) {
    std::snprintf(buf, sizeof buf, "%.4g(?)", v);
    return buf;
  }
  if (e == 0) {
    std::snprintf(buf, sizeof buf, "%.6g(0)", v);
    return buf;
  }
  const int ex = static_cast<int>(std::floor(std::log10(e)));
  const int digits = e / std::pow(10.0, ex) < 2 ? 2 : 1;
  const int dec = digits - 1 - ex;  // decimals that show `digits` digits of the error
  const double mag = std::max(std::abs(v), e);
  if (dec >= 0 && dec <= 7 && mag < 1e7) {
    std::snprintf(buf, sizeof buf, "%.*f(%ld)", dec, v, std::lround(e * std::pow(10.0, dec)));
  } else if (dec < 0 && mag < 1e9) {
    const double unit = std::pow(10.0, -dec);
    std::snprintf(buf, sizeof buf, "%.0f(%.0f)", std::round(v / unit) * unit, std::round(e / unit) * unit);
  } else {
    const int E = static_cast<int>(std::floor(std::log10(mag)));
    const double s = std::pow(10.0, E), es = e / s;
    const int d2 = std::clamp(digits - 1 - static_cast<int>(std::floor(std::log10(es))), 0, 12);
    std::snprintf(buf, sizeof buf, "%.*f(%ld)e%d", d2, v / s, std::lround(es * std::pow(10.0, d2)), E);
  }
  return buf;
}

void print_profiles(std::ostream& out, const Profiles& p, double mass) {
  const std::vector<std::string> head = {"r",    "phi", "v_r", "sqrt(T_g/m)", "P",       "P_eos",
                                         "D_rz", "mu*", "I",   "eta*",        "eta*_kin"};
  const std::vector<std::string> units = {"[d]",    "", "[u0]", "[u0]", "[m u0^2/d^3]", "[m u0^2/d^3]",
                                          "[u0/d]", "", "",     "",     ""};
  std::vector<std::vector<std::string>> rows = {head, units};
  for (int k = 0; k < p.bins; ++k) {
    char r[32];
    std::snprintf(r, sizeof r, "%.4g", p.r_center[k]);
    const double T = p.T_g.value[k], Te = p.T_g.err[k];
    const double th = std::sqrt(T / mass);
    const double th_err = Te / (2 * mass * th);  // first order in the error of T_g
    auto ve = [&](const Quantity& q) { return value_with_error(q.value[k], q.err[k]); };
    rows.push_back({r, ve(p.phi), ve(p.v_r), value_with_error(th, th_err), ve(p.P), ve(p.P_eos), ve(p.D_rz),
                    ve(p.mu_star), ve(p.I), ve(p.eta_star), ve(p.eta_star_kin)});
  }
  std::vector<std::size_t> width(head.size(), 0);
  for (const auto& row : rows)
    for (std::size_t c = 0; c < row.size(); ++c) width[c] = std::max(width[c], row[c].size());
  for (const auto& row : rows) {
    std::string line;
    for (std::size_t c = 0; c < row.size(); ++c)
      line += std::string(width[c] - row[c].size() + 2, ' ') + row[c];
    out << line << "\n";
  }
}

void print_fit(std::ostream& out, const MuIFit& f) {
  char chi[32];
  std::snprintf(chi, sizeof chi, "%.3g", f.chi2_dof);
  out << "  mu* = a I:          a = " << value_with_error(f.a, f.a_err) << "  (a_err = " << f.a_err
      << ")  chi2/dof = " << chi << "  points = " << f.n_points << "\n";
  out << "  mu* = mu_0 + a I:   mu_0 = " << value_with_error(f.mu_0, f.mu_0_err) << "  (mu_0_err = " << f.mu_0_err
      << ")  a = " << value_with_error(f.a_free, f.a_free_err) << "\n";
}

namespace {

struct CombinedCase {
  std::string file, name;
  bool has_profiles = false;
  Profiles profiles;
};
struct CombinedFit {
  std::string file, name;
  MuIFit fit;
};

std::string error_naming(const std::string& file, const std::string& what) {
  return what.find(file) != std::string::npos ? what : file + ": " + what;
}

std::string error_kind(const Profiles& p) {
  std::ostringstream s;
  if (p.runs > 1)
    s << "errors: SD/sqrt(" << p.runs << ") over the runs";
  else
    s << "errors: SD/sqrt(B) over B = " << p.blocks << " blocks";
  return s.str();
}

}  // namespace

int analyse_files(const std::vector<std::string>& files, std::ostream& out, std::ostream& err) {
  h5::quiet_errors();
  if (files.empty()) {
    err << "granjet analyse: no files given (run files or combined.h5)\n";
    return 2;
  }
  std::vector<RunInput> runs;
  std::vector<CombinedCase> ccases;
  std::vector<CombinedFit> cfits;
  std::vector<std::string> bad;
  for (const auto& path : files) {
    try {
      if (!std::filesystem::exists(path)) {
        bad.push_back(path + ": no such file");
        continue;
      }
      const auto f = h5::File::open_read(path);
      if (f.has_attr("schema_version") && f.attr_int("schema_version") > kSchemaReadable) {
        bad.push_back(path + ": schema_version " + std::to_string(f.attr_int("schema_version")) +
                      " is newer than this granjet reads (up to " + std::to_string(kSchemaReadable) +
                      "); use a newer granjet");
        continue;
      }
      if (f.has_attr("status")) {
        const std::string status = string_attribute(f, "status");
        if (status != "complete") err << "granjet analyse: warning: " << path << " has status '" << status << "'\n";
      }
      if (f.exists("cases")) {
        const auto cases = f.open_group("cases");
        for (const auto& name : cases.children()) {
          CombinedCase cc{path, name, false, {}};
          if (cases.exists(name + "/profiles")) {
            cc.profiles = read_profiles(cases.open_group(name + "/profiles"));
            cc.has_profiles = true;
          }
          ccases.push_back(std::move(cc));
        }
        if (f.exists("fits")) {
          const auto fits = f.open_group("fits");
          for (const auto& name : fits.children()) cfits.push_back({path, name, read_fit(fits.open_group(name))});
        }
        continue;
      }
      if (!f.exists("analysis")) {
        bad.push_back(path + ": has no /analysis group (not a granjet run file, nor a combined.h5 with /cases)");
        continue;
      }
      if (!f.has_attr("config")) {
        bad.push_back(path + ": has no root attribute 'config' (the resolved configuration)");
        continue;
      }
      RunInput in;
      in.file = path;
      in.cfg = config_from_canonical(string_attribute(f, "config"));
      in.analysis = read_analysis(f);
      runs.push_back(std::move(in));
    } catch (const std::exception& e) {
      bad.push_back(error_naming(path, e.what()));
    }
  }
  if (!bad.empty()) {
    for (const auto& b : bad) err << "granjet analyse: " << b << "\n";
    return 2;
  }

  // The same run given twice (same case, same seed) would halve its error.
  {
    std::set<std::pair<std::string, std::int64_t>> seen;
    std::vector<RunInput> unique;
    for (auto& r : runs) {
      if (!seen.insert({canonical_text(case_config(r.cfg)), r.cfg.jet.seed}).second) {
        err << "granjet analyse: warning: " << r.file << " repeats a run already given (same case, jet.seed = "
            << r.cfg.jet.seed << "); left out\n";
        continue;
      }
      unique.push_back(std::move(r));
    }
    runs = std::move(unique);
  }

  PooledRuns pooled;
  try {
    pooled = pool_cases(runs);
  } catch (const BadInput& e) {
    for (const auto& m : e.messages()) err << "granjet analyse: " << m << "\n";
    return 2;
  }

  for (const auto& c : pooled.cases) {
    out << "case " << c.name << "  (fit group " << c.group << ")\n";
    auto seeds_of = [&](const std::vector<std::size_t>& idx) {
      std::vector<std::int64_t> seeds;
      for (std::size_t r : idx) seeds.push_back(runs[r].cfg.jet.seed);
      std::sort(seeds.begin(), seeds.end());
      std::string s;
      for (std::size_t i = 0; i < seeds.size(); ++i) s += (i ? ", " : " ") + std::to_string(seeds[i]);
      return s;
    };
    out << "  " << c.runs.size() << (c.runs.size() == 1 ? " run" : " runs");
    if (!c.runs.empty()) out << " (jet.seed" << seeds_of(c.runs) << ")";
    if (!c.empty_runs.empty())
      out << "; left out, window empty: " << c.empty_runs.size() << " (jet.seed" << seeds_of(c.empty_runs) << ")";
    if (c.empty) {
      out << "\n  averaging window empty: no table\n\n";
      continue;
    }
    out << "; " << static_cast<std::int64_t>(c.profiles.samples) << " samples; near wall 0 < z < " << c.setup.dz
        << ", dr = " << c.setup.dr << "; " << error_kind(c.profiles) << "\n";
    print_profiles(out, c.profiles, c.setup.mass);
    out << "\n";
  }
  for (const auto& g : pooled.groups) {
    out << "fit group " << g.name << "  (cases:";
    for (std::size_t i = 0; i < g.cases.size(); ++i) out << (i ? ", " : " ") << pooled.cases[g.cases[i]].name;
    out << ")\n";
    print_fit(out, g.fit);
    out << "\n";
  }
  for (const auto& c : ccases) {
    out << c.file << ": case " << c.name << "\n";
    if (!c.has_profiles) {
      out << "  no profiles (empty window)\n\n";
      continue;
    }
    out << "  " << c.profiles.runs << (c.profiles.runs == 1 ? " run" : " runs") << "; " << error_kind(c.profiles)
        << "\n";
    print_profiles(out, c.profiles);
    out << "\n";
  }
  for (const auto& g : cfits) {
    out << g.file << ": fit group " << g.name << "\n";
    print_fit(out, g.fit);
    out << "\n";
  }
  return 0;
}

}  // namespace granjet
