// Configuration of SPEC §11: keys, presets (§8), layering, ranges, canonical
// text and config_hash. One table of keys drives parsing, config_keys() and
// canonical_text(), so a key cannot be known to one and missing from another.
#include "engine/config.hpp"

#include <algorithm>
#include <array>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <span>
#include <sstream>
#include <string_view>
#include <toml.hpp>
#include <type_traits>
#include <utility>
#include <variant>

#include "engine/errors.hpp"
#include "engine/rheology.hpp"

namespace granjet {
namespace {

using Value = std::variant<double, std::int64_t, bool, std::string>;
enum class Kind { Float, Int, Bool, String, Choice };

// Indexed by the enum's value.
constexpr std::array<std::string_view, 2> kRotationNames{"free", "locked"};
constexpr std::array<std::string_view, 4> kKernelNames{"auto", "scalar", "avx2", "avx512"};
constexpr std::array<std::string_view, 2> kBinningNames{"contact_point", "grain_centre"};

template <class T>
constexpr std::span<const std::string_view> names_of() {
  if constexpr (std::is_same_v<T, Rotation>) return kRotationNames;
  else if constexpr (std::is_same_v<T, KernelChoice>) return kKernelNames;
  else if constexpr (std::is_same_v<T, ContactBinning>) return kBinningNames;
  else return {};
}

template <class T>
constexpr Kind kind_of() {
  if constexpr (std::is_same_v<T, double> || std::is_same_v<T, std::optional<double>>)
    return Kind::Float;
  else if constexpr (std::is_same_v<T, std::int64_t> ||
                     std::is_same_v<T, std::optional<std::int64_t>>)
    return Kind::Int;
  else if constexpr (std::is_same_v<T, bool>) return Kind::Bool;
  else if constexpr (std::is_same_v<T, std::string>) return Kind::String;
  else return Kind::Choice;
}

template <class T>
void assign(T& field, const Value& v) {
  if constexpr (std::is_enum_v<T>) {
    const auto names = names_of<T>();
    const auto& s = std::get<std::string>(v);
    field = static_cast<T>(std::find(names.begin(), names.end(), s) - names.begin());
  } else if constexpr (kind_of<T>() == Kind::Float) {
    field = std::get<double>(v);
  } else if constexpr (kind_of<T>() == Kind::Int) {
    field = std::get<std::int64_t>(v);
  } else if constexpr (kind_of<T>() == Kind::Bool) {
    field = std::get<bool>(v);
  } else {
    field = std::get<std::string>(v);
  }
}

template <class T>
std::optional<Value> read(const T& field) {
  if constexpr (std::is_enum_v<T>) {
    return Value{std::string(names_of<T>()[static_cast<std::size_t>(field)])};
  } else if constexpr (std::is_same_v<T, std::optional<double>> ||
                       std::is_same_v<T, std::optional<std::int64_t>>) {
    if (!field) return std::nullopt;
    return Value{*field};
  } else {
    return Value{field};
  }
}

struct KeyDef {
  std::string_view name;  // "section.key"
  Kind kind;
  std::span<const std::string_view> choices;
  bool hashed;  // false: run.threads, run.kernel, output.* (SPEC §11)
  void (*put)(Config&, const Value&);
  std::optional<Value> (*get)(const Config&);

  std::string_view section() const { return name.substr(0, name.find('.')); }
  std::string_view leaf() const { return name.substr(name.find('.') + 1); }
};

template <auto Sec, auto Mem>
constexpr KeyDef make_key(std::string_view name, bool hashed) {
  using T = std::remove_cvref_t<decltype(std::declval<Config&>().*Sec.*Mem)>;
  return {name, kind_of<T>(), names_of<T>(), hashed,
          [](Config& c, const Value& v) { assign(c.*Sec.*Mem, v); },
          [](const Config& c) { return read(c.*Sec.*Mem); }};
}

// The name is spelled from the member, so key and field cannot drift apart.
#define GRANJET_KEY(sec, key, hashed) \
  make_key<&Config::sec, &decltype(Config::sec)::key>(#sec "." #key, hashed)

constexpr std::array kKeys{
    GRANJET_KEY(analysis, bins, true),
    GRANJET_KEY(analysis, blocks, true),
    GRANJET_KEY(analysis, contact_binning, true),
    GRANJET_KEY(analysis, dr, true),
    GRANJET_KEY(analysis, dz, true),
    GRANJET_KEY(analysis, e_eff, true),
    GRANJET_KEY(analysis, psi_bins, true),
    GRANJET_KEY(analysis, sample_every, true),
    GRANJET_KEY(analysis, window_end, true),
    GRANJET_KEY(analysis, window_start, true),
    GRANJET_KEY(contact, eta_n, true),
    GRANJET_KEY(contact, eta_t, true),
    GRANJET_KEY(contact, k_n, true),
    GRANJET_KEY(contact, k_t, true),
    GRANJET_KEY(contact, mu, true),
    GRANJET_KEY(domain, r_out, true),
    GRANJET_KEY(domain, z_min, true),
    GRANJET_KEY(integration, dt, true),
    GRANJET_KEY(integration, dt_fraction, true),
    GRANJET_KEY(jet, diameter, true),
    GRANJET_KEY(jet, grains, true),
    GRANJET_KEY(jet, phi_tilde, true),
    GRANJET_KEY(jet, seed, true),
    GRANJET_KEY(jet, z_start, true),
    GRANJET_KEY(neighbour, skin, true),
    GRANJET_KEY(output, checkpoint_every, false),
    GRANJET_KEY(output, file, false),
    GRANJET_KEY(output, snapshot_every, false),
    GRANJET_KEY(output, timeseries_every, false),
    GRANJET_KEY(run, kernel, false),
    GRANJET_KEY(run, rigid_jet, true),
    GRANJET_KEY(run, steps, true),
    GRANJET_KEY(run, t_max, true),
    GRANJET_KEY(run, threads, false),
    GRANJET_KEY(target, diameter, true),
    GRANJET_KEY(target, eta_p, true),
    GRANJET_KEY(target, k_p, true),
    GRANJET_KEY(target, rotation, true),
};
#undef GRANJET_KEY

// Sorted, so canonical_text groups sections and orders keys by walking it.
static_assert(std::is_sorted(kKeys.begin(), kKeys.end(),
                             [](const KeyDef& a, const KeyDef& b) { return a.name < b.name; }));

const KeyDef* find_key(std::string_view name) {
  for (const auto& d : kKeys)
    if (d.name == name) return &d;
  return nullptr;
}

bool is_section(std::string_view s) {
  return std::any_of(kKeys.begin(), kKeys.end(), [&](const KeyDef& d) { return d.section() == s; });
}

std::string sections_list() {
  std::string out;
  std::string_view last;
  for (const auto& d : kKeys)
    if (d.section() != last) {
      out += (out.empty() ? "[" : ", [") + std::string(d.section()) + "]";
      last = d.section();
    }
  return out;
}

std::string join(std::span<const std::string_view> xs, std::string_view sep = ", ") {
  std::string out;
  for (const auto& x : xs) out += (out.empty() ? "" : std::string(sep)) + std::string(x);
  return out;
}

std::string quoted_list(std::span<const std::string_view> xs) {
  std::string out;
  for (const auto& x : xs) out += (out.empty() ? "\"" : ", \"") + std::string(x) + "\"";
  return out;
}

// Exclusive pairs (SPEC §11): a later layer's key drops the earlier partner.
constexpr std::array<std::pair<std::string_view, std::string_view>, 2> kExclusive{{
    {"integration.dt", "integration.dt_fraction"},
    {"run.t_max", "run.steps"},
}};

std::optional<std::string_view> partner_of(std::string_view key) {
  for (const auto& [a, b] : kExclusive) {
    if (key == a) return b;
    if (key == b) return a;
  }
  return std::nullopt;
}

struct PresetDef {
  std::string_view name;
  double jet_diameter, target_diameter;
  std::int64_t grains;
  double phi_tilde, mu;
};
// SPEC §8; target diameters fixed values, not ratios.
constexpr std::array<PresetDef, 3> kPresets{{
    {"cone", 4.5, 3.6, 4000, 0.5, 0.2},
    {"rheology", 10.0, 22.0, 20000, 0.5, 0.2},
    {"sheet", 4.5, 11.25, 4000, 0.5, 0.2},
}};

// --- formatting -----------------------------------------------------------

// Shortest round-trip form; always reads back as a TOML float.
std::string shortest(double x) {
  if (std::isnan(x)) return "nan";
  if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, x);
  std::string s(buf, r.ptr);
  if (s.find_first_of(".e") == std::string::npos) s += ".0";
  return s;
}

std::string quote(std::string_view s) {
  std::string out = "\"";
  for (const char c : s) {
    const auto u = static_cast<unsigned char>(c);
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\b': out += "\\b"; break;
      case '\t': out += "\\t"; break;
      case '\n': out += "\\n"; break;
      case '\f': out += "\\f"; break;
      case '\r': out += "\\r"; break;
      default:
        if (u < 0x20 || u == 0x7f) {
          char buf[8];
          std::snprintf(buf, sizeof buf, "\\u%04x", u);
          out += buf;
        } else {
          out += c;
        }
    }
  }
  return out + "\"";
}

std::string format_value(const Value& v) {
  return std::visit(
      [](const auto& x) -> std::string {
        using T = std::decay_t<decltype(x)>;
        if constexpr (std::is_same_v<T, double>) return shortest(x);
        else if constexpr (std::is_same_v<T, std::int64_t>) return std::to_string(x);
        else if constexpr (std::is_same_v<T, bool>) return x ? "true" : "false";
        else return quote(x);
      },
      v);
}

// --- suggestions ------------------------------------------------------------

// Optimal string alignment distance: edits plus adjacent transpositions.
std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::vector<std::size_t>> d(a.size() + 1, std::vector<std::size_t>(b.size() + 1));
  for (std::size_t i = 0; i <= a.size(); ++i) d[i][0] = i;
  for (std::size_t j = 0; j <= b.size(); ++j) d[0][j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i)
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t cost = a[i - 1] == b[j - 1] ? 0 : 1;
      d[i][j] = std::min({d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1])
        d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
    }
  return d[a.size()][b.size()];
}

// The nearest full keys, plus the same leaf in another section (jet.mu ->
// contact.mu); at most three.
std::vector<std::string_view> suggestions(std::string_view full) {
  const auto dot = full.find('.');
  const std::string_view leaf = dot == std::string_view::npos ? full : full.substr(dot + 1);
  std::size_t best = SIZE_MAX;
  for (const auto& d : kKeys) best = std::min(best, edit_distance(full, d.name));
  const std::size_t limit = std::max<std::size_t>(2, full.size() / 4);
  std::vector<std::string_view> out;
  for (const auto& d : kKeys)
    if ((best <= limit && edit_distance(full, d.name) == best) || d.leaf() == leaf)
      out.push_back(d.name);
  if (out.size() > 3) out.resize(3);
  return out;
}

std::string unknown_key_message(std::string_view full, const std::string& origin) {
  const auto dot = full.find('.');
  const std::string_view section = full.substr(0, dot);
  std::string msg;
  if (dot == std::string_view::npos)
    msg = "'" + std::string(full) + "' (" + origin + "): unknown top-level key; keys belong in a section: " +
          sections_list();
  else if (!is_section(section))
    msg = std::string(full) + " (" + origin + "): unknown section [" + std::string(section) + "]";
  else
    msg = std::string(full) + " (" + origin + "): unknown key in [" + std::string(section) + "]";
  const auto near = suggestions(full);
  if (!near.empty()) {
    msg += "; did you mean " + join(near, " or ") + "?";
  } else if (dot != std::string_view::npos && !is_section(section)) {
    msg += "; sections are " + sections_list();
  } else if (dot != std::string_view::npos) {
    std::vector<std::string_view> leaves;
    for (const auto& d : kKeys)
      if (d.section() == section) leaves.push_back(d.leaf());
    msg += "; valid keys are " + join(leaves);
  }
  return msg;
}

// --- conversion -------------------------------------------------------------

const char* type_name(const toml::value& v) {
  switch (v.type()) {
    case toml::value_t::boolean: return "boolean";
    case toml::value_t::integer: return "integer";
    case toml::value_t::floating: return "float";
    case toml::value_t::string: return "string";
    case toml::value_t::offset_datetime:
    case toml::value_t::local_datetime:
    case toml::value_t::local_date:
    case toml::value_t::local_time: return "date/time";
    case toml::value_t::array: return "array";
    case toml::value_t::table: return "table";
    default: return "empty value";
  }
}

// The value as written in its source.
std::string source_token(const toml::value& v) {
  const auto loc = v.location();
  const std::string line = loc.line_str();
  if (loc.column() == 0 || loc.column() > line.size()) return {};
  return line.substr(loc.column() - 1, loc.region());
}

std::string strip_underscores(std::string s) {
  s.erase(std::remove(s.begin(), s.end(), '_'), s.end());
  return s;
}

// toml11 reads numbers with operator>> and ignores its failbit: an overflow
// becomes DBL_MAX or INT64_MAX silently. Re-read the token to catch it.
bool float_token_overflows(const std::string& token) {
  const std::string s = strip_underscores(token);
  errno = 0;
  char* end = nullptr;
  const double x = std::strtod(s.c_str(), &end);
  return end != s.c_str() && errno == ERANGE && std::isinf(x);
}

bool int_token_overflows(const std::string& token) {
  std::string s = strip_underscores(token);
  bool neg = false;
  if (!s.empty() && (s[0] == '+' || s[0] == '-')) {
    neg = s[0] == '-';
    s.erase(0, 1);
  }
  int base = 10;
  if (s.size() > 2 && s[0] == '0' && (s[1] == 'x' || s[1] == 'o' || s[1] == 'b')) {
    base = s[1] == 'x' ? 16 : s[1] == 'o' ? 8 : 2;
    s.erase(0, 2);
  }
  if (neg) s.insert(0, "-");
  std::int64_t x = 0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), x, base);
  return r.ec == std::errc::result_out_of_range;
}

std::string non_finite(std::string_view key, const std::string& shown, const std::string& origin) {
  return std::string(key) + " = " + shown + " (" + origin + "): not a finite number";
}

// Converts a parsed TOML value for `def`; on failure returns the message.
std::variant<Value, std::string> convert(const KeyDef& def, const toml::value& v,
                                         const std::string& origin) {
  const std::string key(def.name);
  const std::string token = source_token(v);
  const std::string got = std::string(type_name(v)) + (token.empty() ? "" : " " + token);
  auto wrong = [&](const std::string& expected) {
    return key + " (" + origin + "): expected " + expected + ", got " + got;
  };
  switch (def.kind) {
    case Kind::Float:
      if (v.is_floating()) {
        const double x = v.as_floating();
        if (!std::isfinite(x) || float_token_overflows(token))
          return non_finite(key, token.empty() ? shortest(x) : token, origin);
        return Value{x};
      }
      if (v.is_integer()) {
        if (int_token_overflows(token))
          return key + " = " + token + " (" + origin + "): integer outside the 64-bit range";
        return Value{static_cast<double>(v.as_integer())};
      }
      return wrong("a number");
    case Kind::Int:
      if (v.is_integer()) {
        if (int_token_overflows(token))
          return key + " = " + token + " (" + origin + "): integer outside the 64-bit range";
        return Value{static_cast<std::int64_t>(v.as_integer())};
      }
      if (v.is_floating() && (!std::isfinite(v.as_floating()) || float_token_overflows(token)))
        return non_finite(key, token.empty() ? shortest(v.as_floating()) : token, origin);
      return wrong("an integer");
    case Kind::Bool:
      if (v.is_boolean()) return Value{v.as_boolean()};
      return wrong("true or false");
    case Kind::String:
      if (v.is_string()) return Value{v.as_string().str};
      return wrong("a string");
    case Kind::Choice:
      if (v.is_string()) {
        const std::string s = v.as_string().str;
        if (std::find(def.choices.begin(), def.choices.end(), s) != def.choices.end()) return Value{s};
        return key + " = " + quote(s) + " (" + origin + "): must be one of " + quoted_list(def.choices);
      }
      return wrong("one of " + quoted_list(def.choices));
  }
  return wrong("a value");
}

// A --set value that is not TOML: taken as a string.
std::variant<Value, std::string> convert_raw(const KeyDef& def, const std::string& raw,
                                             const std::string& origin) {
  const std::string key(def.name);
  switch (def.kind) {
    case Kind::String: return Value{raw};
    case Kind::Choice:
      if (std::find(def.choices.begin(), def.choices.end(), raw) != def.choices.end()) return Value{raw};
      return key + " = " + quote(raw) + " (" + origin + "): must be one of " + quoted_list(def.choices);
    case Kind::Float:
    case Kind::Int:
      if (float_token_overflows(raw)) return non_finite(key, raw, origin);
      return key + " (" + origin + "): expected " + (def.kind == Kind::Int ? "an integer" : "a number") +
             ", got " + quote(raw) + " (not a TOML number)";
    case Kind::Bool: break;
  }
  return key + " (" + origin + "): expected true or false, got " + quote(raw);
}

// --- layers -----------------------------------------------------------------

struct Entry {
  const KeyDef* def;
  Value value;
};

struct Layer {
  std::string origin;
  std::vector<Entry> entries;
};

template <class F>
void for_sorted(const toml::table& t, F&& f) {
  std::vector<std::string> names;
  names.reserve(t.size());
  for (const auto& kv : t) names.push_back(kv.first);
  std::sort(names.begin(), names.end());
  for (const auto& n : names) f(n, t.at(n));
}

// One file or text: every bad key in one BadInput; nothing kept on error.
Layer parse_layer(const toml::value& root, const std::string& origin) {
  Layer layer{origin, {}};
  std::vector<std::string> errors;
  for_sorted(root.as_table(), [&](const std::string& sec, const toml::value& body) {
    if (!body.is_table()) {
      errors.push_back(unknown_key_message(sec, origin));
      return;
    }
    if (body.as_table().empty() && !is_section(sec)) {
      errors.push_back("[" + sec + "] (" + origin + "): unknown section; sections are " + sections_list());
      return;
    }
    for_sorted(body.as_table(), [&](const std::string& k, const toml::value& v) {
      const std::string full = sec + "." + k;
      const KeyDef* def = find_key(full);
      if (!def) {
        errors.push_back(unknown_key_message(full, origin));
        return;
      }
      auto r = convert(*def, v, origin);
      if (auto* msg = std::get_if<std::string>(&r)) errors.push_back(*msg);
      else layer.entries.push_back({def, std::get<Value>(std::move(r))});
    });
  });
  for (const auto& [a, b] : kExclusive) {
    auto has = [&](std::string_view n) {
      return std::any_of(layer.entries.begin(), layer.entries.end(),
                         [&](const Entry& e) { return e.def->name == n; });
    };
    if (has(a) && has(b))
      errors.push_back(std::string(a) + " and " + std::string(b) + " (" + origin +
                       "): both given in one layer; give only one of them");
  }
  if (!errors.empty()) throw BadInput(errors);
  return layer;
}

toml::value parse_toml(std::istream& in, const std::string& origin) {
  try {
    return toml::parse(in, origin);
  } catch (const std::exception& e) {
    throw BadInput(origin + ": not valid TOML: " + toml_error_line(e.what()));
  }
}

std::string trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string_view::npos) return {};
  const auto e = s.find_last_not_of(" \t\r\n");
  return std::string(s.substr(b, e - b + 1));
}

// One key from a --set or a sweep axis: the value as TOML, else a string.
Layer single_layer(const std::string& key, const std::string& value_text, const std::string& origin) {
  const KeyDef* def = find_key(key);
  if (!def) throw BadInput(unknown_key_message(key, origin));
  std::optional<toml::value> parsed;
  try {
    std::istringstream in("x = " + value_text);
    const toml::value root = toml::parse(in, origin);
    if (root.as_table().size() == 1 && root.contains("x")) parsed = root.at("x");
  } catch (const std::exception&) {
  }
  // A string key takes the text itself when it is not a TOML string (file = 2024).
  const bool raw = !parsed || ((def->kind == Kind::String || def->kind == Kind::Choice) &&
                               !parsed->is_string());
  auto r = raw ? convert_raw(*def, value_text, origin) : convert(*def, *parsed, origin);
  if (auto* msg = std::get_if<std::string>(&r)) throw BadInput(*msg);
  return Layer{origin, {{def, std::get<Value>(std::move(r))}}};
}

// --- resolution ---------------------------------------------------------------

struct Given {
  Value value;
  std::string origin;
};
using Merged = std::map<std::string_view, Given>;

void validate(const Config& c, const Merged& given) {
  std::vector<std::string> errors;
  auto has = [&](std::string_view k) { return given.count(k) != 0; };
  auto origin = [&](std::string_view k) {
    const auto it = given.find(k);
    return it == given.end() ? std::string("default") : it->second.origin;
  };
  auto bad = [&](std::string_view k, const std::string& shown, const std::string& rule) {
    errors.push_back(std::string(k) + " = " + shown + " (" + origin(k) + "): " + rule);
  };
  auto check = [&](std::string_view k, double x, bool ok, const char* rule) {
    if (!ok) bad(k, shortest(x), rule);
  };
  auto check_i = [&](std::string_view k, std::int64_t x, bool ok, const char* rule) {
    if (!ok) bad(k, std::to_string(x), rule);
  };

  const auto& ct = c.contact;
  check("contact.k_n", ct.k_n, ct.k_n > 0, "must be > 0");
  // Derived k_t, eta_t, eta_p follow their base, whose own check reports it.
  if (has("contact.k_t"))
    check("contact.k_t", ct.k_t, !(ct.mu > 0) || ct.k_t > 0, "must be > 0 when contact.mu > 0");
  check("contact.eta_n", ct.eta_n, ct.eta_n >= 0, "must be >= 0");
  if (has("contact.eta_t")) check("contact.eta_t", ct.eta_t, ct.eta_t >= 0, "must be >= 0");
  check("contact.mu", ct.mu, ct.mu >= 0, "must be >= 0");
  check("target.k_p", c.target.k_p, c.target.k_p >= 0, "must be >= 0");
  if (has("target.eta_p")) check("target.eta_p", c.target.eta_p, c.target.eta_p >= 0, "must be >= 0");
  bool contact_ok = ct.k_n > 0 && ct.eta_n >= 0;
  if (contact_ok && !(ct.eta_n < std::sqrt(2.0 * ct.k_n))) {
    contact_ok = false;
    bad("contact.eta_n", shortest(ct.eta_n),
        "must be < sqrt(2 k_n m) = " + shortest(std::sqrt(2.0 * ct.k_n)) + " (k_n = " + shortest(ct.k_n) +
            ", m = 1): at or above it the contact is overdamped, omega^2 = 2 k_n/m - (eta_n/m)^2 <= 0, "
            "and no bounce exists");
  }

  const auto& j = c.jet;
  check("jet.phi_tilde", j.phi_tilde, j.phi_tilde > 0 && j.phi_tilde <= 1, "must be in (0, 1]");
  check("jet.diameter", j.diameter, j.diameter > 0, "must be > 0");
  check_i("jet.grains", j.grains, j.grains >= 1, "must be >= 1");
  check_i("jet.seed", j.seed, j.seed >= 0, "must be >= 0");
  check("jet.z_start", j.z_start, j.z_start > 1, "must be > d = 1");
  check("target.diameter", c.target.diameter, c.target.diameter >= 0, "must be >= 0 (0: no target)");

  const auto& in = c.integration;
  if (in.dt_fraction)
    check("integration.dt_fraction", *in.dt_fraction, *in.dt_fraction > 0 && *in.dt_fraction <= 0.1,
          "must be in (0, 0.1] (dt <= t_c / 10)");
  const ContactConstants k = contact_constants(c);
  if (in.dt) {
    if (!(*in.dt > 0)) check("integration.dt", *in.dt, false, "must be > 0");
    else if (contact_ok && !(*in.dt <= k.t_c / 10))
      bad("integration.dt", shortest(*in.dt),
          "must be <= t_c / 10 = " + shortest(k.t_c / 10) + " (t_c = " + shortest(k.t_c) + ")");
  }
  check("neighbour.skin", c.neighbour.skin, c.neighbour.skin > 0, "must be > 0");
  if (c.domain.r_out) check("domain.r_out", *c.domain.r_out, *c.domain.r_out > 0, "must be > 0");

  const auto& r = c.run;
  if (r.t_max) check("run.t_max", *r.t_max, *r.t_max > 0, "must be > 0");
  if (r.steps) check_i("run.steps", *r.steps, *r.steps > 0, "must be > 0");
  if (has("run.threads"))
    check_i("run.threads", r.threads, r.threads > 0, "must be > 0 (leave it out to use all cores)");

  const auto& a = c.analysis;
  if (a.dz) check("analysis.dz", *a.dz, *a.dz > 0, "must be > 0");
  if (a.dr) check("analysis.dr", *a.dr, *a.dr > 0, "must be > 0");
  check_i("analysis.bins", a.bins, a.bins >= 1, "must be >= 1");
  check_i("analysis.blocks", a.blocks, a.blocks >= 2, "must be >= 2");
  check_i("analysis.psi_bins", a.psi_bins, a.psi_bins >= 1, "must be >= 1");
  check("analysis.sample_every", a.sample_every, a.sample_every > 0, "must be > 0");
  if (a.window_start && a.window_end && !(*a.window_end > *a.window_start))
    bad("analysis.window_end", shortest(*a.window_end),
        "must be > analysis.window_start = " + shortest(*a.window_start) + " (an empty window)");
  if (a.e_eff) {
    check("analysis.e_eff", *a.e_eff, *a.e_eff > 0 && *a.e_eff <= 1, "must be in (0, 1]");
  } else if (contact_ok && ct.mu > 0 && !(k.e_eff > 0 && k.e_eff <= 1)) {
    errors.push_back("analysis.e_eff (not given): the computed e_bar = e - (pi/2) mu + (9/2) mu^2 = " +
                     shortest(k.e_eff) + " (e = " + shortest(k.e) + ", mu = " + shortest(ct.mu) +
                     ") is outside (0, 1]; give analysis.e_eff in (0, 1]");
  }

  const auto& o = c.output;
  if (o.file.empty()) errors.push_back("output.file (" + origin("output.file") + "): must not be empty");
  check("output.timeseries_every", o.timeseries_every, o.timeseries_every > 0, "must be > 0");
  check("output.snapshot_every", o.snapshot_every, o.snapshot_every >= 0, "must be >= 0 (0: none)");
  check("output.checkpoint_every", o.checkpoint_every, o.checkpoint_every >= 0, "must be >= 0 (0: none)");

  if (!errors.empty()) throw BadInput(errors);
}

const PresetDef* find_preset(std::string_view name) {
  for (const auto& p : kPresets)
    if (p.name == name) return &p;
  return nullptr;
}

Layer preset_layer(const PresetDef& p) {
  const std::string origin = "preset " + std::string(p.name);
  return Layer{origin,
               {{find_key("jet.diameter"), Value{p.jet_diameter}},
                {find_key("target.diameter"), Value{p.target_diameter}},
                {find_key("jet.grains"), Value{p.grains}},
                {find_key("jet.phi_tilde"), Value{p.phi_tilde}},
                {find_key("contact.mu"), Value{p.mu}}}};
}

Config resolve_layers(const std::string& preset, const std::vector<Layer>& layers) {
  Merged given;
  auto apply = [&](const Layer& layer) {
    for (const auto& e : layer.entries)
      if (const auto p = partner_of(e.def->name)) given.erase(*p);
    for (const auto& e : layer.entries) given[e.def->name] = Given{e.value, layer.origin};
  };
  apply(preset_layer(*find_preset(preset)));
  for (const auto& l : layers) apply(l);

  Config c;
  c.preset = preset;
  for (const auto& [name, g] : given) find_key(name)->put(c, g.value);
  auto has = [&](std::string_view k) { return given.count(k) != 0; };
  if (!has("contact.k_t")) c.contact.k_t = 0.2 * c.contact.k_n;
  if (!has("contact.eta_t")) c.contact.eta_t = 0.5 * c.contact.eta_n;
  if (!has("target.eta_p")) c.target.eta_p = 5.0 * c.contact.eta_n;
  if (!c.integration.dt && !c.integration.dt_fraction) c.integration.dt_fraction = 0.02;
  validate(c, given);
  return c;
}

}  // namespace

// --- ConfigBuilder ---------------------------------------------------------

struct ConfigBuilder::Impl {
  std::string preset = "rheology";
  std::vector<Layer> layers;
};

ConfigBuilder::ConfigBuilder() : impl_(new Impl) {}
ConfigBuilder::~ConfigBuilder() { delete impl_; }
ConfigBuilder::ConfigBuilder(ConfigBuilder&& o) noexcept : impl_(std::exchange(o.impl_, nullptr)) {}
ConfigBuilder& ConfigBuilder::operator=(ConfigBuilder&& o) noexcept {
  if (this != &o) {
    delete impl_;
    impl_ = std::exchange(o.impl_, nullptr);
  }
  return *this;
}

void ConfigBuilder::preset(const std::string& name) {
  if (!find_preset(name)) {
    std::vector<std::string_view> names;
    for (const auto& p : kPresets) names.push_back(p.name);
    throw BadInput("preset '" + name + "': unknown; valid presets are " + join(names));
  }
  impl_->preset = name;
}

void ConfigBuilder::file(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw BadInput(path + ": is a directory, not a configuration file (TOML)");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw BadInput(path + ": cannot open the configuration file for reading");
  impl_->layers.push_back(parse_layer(parse_toml(in, path), path));
}

void ConfigBuilder::text(const std::string& toml_text, const std::string& origin) {
  std::istringstream in(toml_text);
  impl_->layers.push_back(parse_layer(parse_toml(in, origin), origin));
}

void ConfigBuilder::set(const std::string& assignment) {
  const auto eq = assignment.find('=');
  const std::string key = trim(std::string_view(assignment).substr(0, eq));
  if (eq == std::string::npos || key.find('.') == std::string::npos)
    throw BadInput("--set '" + assignment + "': expected section.key=value (e.g. contact.mu=0.2)");
  impl_->layers.push_back(
      single_layer(key, trim(std::string_view(assignment).substr(eq + 1)), "--set " + assignment));
}

void ConfigBuilder::set_value(const std::string& key, const std::string& toml_value,
                              const std::string& origin) {
  impl_->layers.push_back(single_layer(key, trim(toml_value), origin));
}

Config ConfigBuilder::resolve() const { return resolve_layers(impl_->preset, impl_->layers); }

// --- free functions ---------------------------------------------------------

const std::vector<std::string>& config_keys() {
  static const std::vector<std::string> keys = [] {
    std::vector<std::string> v;
    for (const auto& d : kKeys) v.emplace_back(d.name);
    return v;
  }();
  return keys;
}

std::string toml_error_line(const std::string& what) {
  auto squeeze = [](std::string_view t) {
    std::string o;
    for (const char c : t) {
      const auto u = static_cast<unsigned char>(c);
      const char k = (u < 0x20 || u == 0x7f) ? (c == '\t' ? ' ' : '?') : c;
      if (!(k == ' ' && (o.empty() || o.back() == ' '))) o += k;
    }
    while (!o.empty() && o.back() == ' ') o.pop_back();
    return o;
  };
  // toml11: "[error] toml::parse_x: reason", " --> file", " 12 | source",
  // "    |    ^--- note", "Hint: ...".
  std::string reason, spots, hints, line_no;
  std::istringstream in(what);
  for (std::string line; std::getline(in, line);) {
    if (reason.empty() && line.rfind("[error] ", 0) == 0) {
      std::string_view r = std::string_view(line).substr(8);
      const auto colon = r.find(": ");
      if (colon != std::string_view::npos && r.substr(0, colon).find(' ') == std::string_view::npos &&
          r.substr(0, colon).find_first_of("_:") != std::string_view::npos)
        r.remove_prefix(colon + 2);  // toml11's function name
      reason = squeeze(r);
    } else if (line.rfind("Hint: ", 0) == 0) {
      hints += (hints.empty() ? "" : "; ") + squeeze(std::string_view(line).substr(6));
    } else if (const auto bar = line.find('|'); bar != std::string::npos) {
      const std::string left = trim(std::string_view(line).substr(0, bar));
      const std::string_view right = std::string_view(line).substr(bar + 1);
      const auto mark = right.find_first_of("^~");
      if (!left.empty() && std::all_of(left.begin(), left.end(), [](char c) { return c >= '0' && c <= '9'; })) {
        line_no = left;
      } else if (left.empty() && mark != std::string_view::npos && !line_no.empty()) {
        const auto note = right.find_first_not_of("^~-", mark);
        spots += (spots.empty() ? "" : "; ") + std::string("line ") + line_no + ", column " +
                 std::to_string(mark) + (note == std::string_view::npos ? "" : ": " + squeeze(right.substr(note)));
      }
    }
  }
  if (reason.empty()) return squeeze(what);
  return reason + (spots.empty() ? "" : " (" + spots + ")") + (hints.empty() ? "" : "; hint: " + hints);
}

std::string exclusive_partner(const std::string& key) {
  const auto p = partner_of(key);
  return p ? std::string(*p) : std::string();
}

std::string canonical_text(const Config& cfg, bool for_hash) {
  // The preset is provenance, not physics: two routes to the same values are
  // the same run, so it stays out of the hash.
  std::string out = for_hash ? std::string() : "preset = " + quote(cfg.preset) + "\n";
  std::string_view section;
  for (const auto& d : kKeys) {
    if (for_hash && !d.hashed) continue;
    // threads = 0 is the unset state (all cores); a user may not write it.
    if (d.name == "run.threads" && cfg.run.threads == 0) continue;
    const auto v = d.get(cfg);
    if (!v) continue;
    if (d.section() != section) {
      section = d.section();
      out += "\n[" + std::string(section) + "]\n";
    }
    out += std::string(d.leaf()) + " = " + format_value(*v) + "\n";
  }
  return out;
}

std::string config_hash(const Config& cfg) {
  std::uint64_t h = 14695981039346656037ull;
  for (const unsigned char c : canonical_text(cfg, true)) {
    h ^= c;
    h *= 1099511628211ull;
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

Config config_from_canonical(const std::string& text) {
  const std::string origin = "canonical configuration";
  std::istringstream in(text);
  toml::value root = parse_toml(in, origin);
  std::string preset = "rheology";
  if (root.contains("preset")) {
    const toml::value& p = root.at("preset");
    if (!p.is_string()) throw BadInput("preset (" + origin + "): expected a string");
    preset = p.as_string().str;
    if (!find_preset(preset)) throw BadInput("preset '" + preset + "' (" + origin + "): unknown");
    root.as_table().erase("preset");
  }
  return resolve_layers(preset, {parse_layer(root, origin)});
}

ContactConstants contact_constants(const Config& cfg) {
  constexpr double m = 1.0;
  const auto& c = cfg.contact;
  const double gamma = c.eta_n / m;
  const double omega2 = 2.0 * c.k_n / m - gamma * gamma;
  const double omega = omega2 > 0 ? std::sqrt(omega2) : std::nan("");
  const double t_c = std::numbers::pi / omega;
  const double e = std::exp(-gamma * t_c);
  const double dt = cfg.integration.dt ? *cfg.integration.dt
                                       : cfg.integration.dt_fraction.value_or(0.02) * t_c;
  double e_eff = e;
  if (cfg.analysis.e_eff) e_eff = *cfg.analysis.e_eff;
  else if (c.mu > 0) e_eff = effective_restitution(e, c.mu);  // Jenkins & Zhang (SPEC §9)
  return {e, t_c, omega, dt, e_eff};
}

}  // namespace granjet
