// Configuration: the keys, defaults, ranges, layering and hash of SPEC §11.
#pragma once
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace granjet {

enum class Rotation { Free, Locked };
enum class KernelChoice { Auto, Scalar, Avx2, Avx512 };
enum class ContactBinning { ContactPoint, GrainCentre };

/// The resolved configuration: every key of SPEC §11 with its value after
/// preset, file and --set layers. A std::optional is a key whose default is
/// derived later from the geometry (see Derived).
struct Config {
  struct Contact {
    double k_n = 498.0, eta_n = 2.88;
    double k_t = 0.2 * 498.0, eta_t = 0.5 * 2.88;  // derived from k_n, eta_n unless given
    double mu = 0.2;
    bool operator==(const Contact&) const = default;
  } contact;
  struct Integration {
    std::optional<double> dt_fraction;  // of t_c; default 0.02 when dt is not given
    std::optional<double> dt;
    bool operator==(const Integration&) const = default;
  } integration;
  struct Neighbour {
    double skin = 0.3;
    bool operator==(const Neighbour&) const = default;
  } neighbour;
  struct Jet {
    double diameter = 10.0, phi_tilde = 0.5;
    std::int64_t grains = 20000, seed = 1;
    double z_start = 1.5;
    bool operator==(const Jet&) const = default;
  } jet;
  struct Target {
    double diameter = 22.0, k_p = 10.0, eta_p = 5.0 * 2.88;  // eta_p = 5 eta_n unless given
    Rotation rotation = Rotation::Free;
    bool operator==(const Target&) const = default;
  } target;
  struct Domain {
    std::optional<double> r_out, z_min;  // defaults: SPEC §7
    bool operator==(const Domain&) const = default;
  } domain;
  struct Run {
    std::optional<double> t_max;
    std::optional<std::int64_t> steps;
    std::int64_t threads = 0;  // 0: all cores
    KernelChoice kernel = KernelChoice::Auto;
    bool rigid_jet = true;  // bitwise the dynamics of simulating every grain (tests/engine/rigid_jet_test.cpp)
    bool operator==(const Run&) const = default;
  } run;
  struct Analysis {
    std::optional<double> dz, dr;  // dz default 5; dr default R_ref / 5
    std::int64_t bins = 6;
    double sample_every = 0.1;
    std::optional<double> window_start, window_end;
    std::int64_t blocks = 10;
    std::optional<double> e_eff;
    std::int64_t psi_bins = 90;
    ContactBinning contact_binning = ContactBinning::ContactPoint;
    bool operator==(const Analysis&) const = default;
  } analysis;
  struct Output {
    std::string file = "granjet.h5";
    double timeseries_every = 0.1, snapshot_every = 100.0, checkpoint_every = 50.0;
    bool operator==(const Output&) const = default;
  } output;
  std::string preset = "rheology";
  bool operator==(const Config&) const = default;
};

/// The layers of SPEC §11, applied in order: preset, file, each --set.
/// Raw values are kept per layer so that an exclusive pair (dt/dt_fraction,
/// t_max/steps) given twice in one layer is an error while a later layer's
/// key replaces an earlier one's. file, text, set and set_value layers apply
/// in the order they are called.
class ConfigBuilder {
 public:
  ConfigBuilder();
  ~ConfigBuilder();
  ConfigBuilder(ConfigBuilder&&) noexcept;
  ConfigBuilder& operator=(ConfigBuilder&&) noexcept;

  /// The base layer, under every other whenever it is called (a second call
  /// replaces the first). Throws BadInput naming the preset and listing the
  /// valid ones.
  void preset(const std::string& name);
  /// A TOML file: throws BadInput naming the file (unreadable, syntax) or
  /// each bad key (unknown section or key, with suggestions; wrong type).
  void file(const std::string& path);
  /// Parsed TOML text, as if it were a file named `origin`.
  void text(const std::string& toml_text, const std::string& origin);
  /// "section.key=value": value read as TOML, else as a string.
  void set(const std::string& assignment);
  /// A single key from a typed source (the ensemble's axes).
  void set_value(const std::string& key, const std::string& toml_value, const std::string& origin);

  /// Applies the layers over the defaults, fills derived defaults
  /// (k_t, eta_t, eta_p), checks every range of SPEC §11 and throws
  /// BadInput listing every bad key.
  Config resolve() const;

 private:
  struct Impl;
  Impl* impl_;
};

/// Every valid key as "section.key", sorted.
const std::vector<std::string>& config_keys();
/// toml11's multi-line parse report as one line: what is wrong, where (line,
/// column and toml11's note on the spot) and its hints on what is allowed;
/// control bytes of the source become '?'.
std::string toml_error_line(const std::string& toml11_what);
/// The other key of an exclusive pair (integration.dt / dt_fraction, run.t_max
/// / steps), or "" when `key` has none.
std::string exclusive_partner(const std::string& key);

/// The canonical TOML text of a resolved configuration: every key, sorted,
/// numbers in their shortest round-trip form; unset optionals are omitted.
/// `for_hash` leaves out run.threads, run.kernel and output.*.
std::string canonical_text(const Config& cfg, bool for_hash = false);
/// Hex digest of canonical_text(cfg, true) (FNV-1a 64).
std::string config_hash(const Config& cfg);
/// Re-reads a canonical text (as written to a run file) into a Config.
Config config_from_canonical(const std::string& text);

/// Contact constants of SPEC §3 with m = 1 (reduced mass m/2):
/// omega^2 = 2 k_n/m - (eta_n/m)^2, t_c = pi/omega, e = exp(-(eta_n/m) t_c);
/// dt = integration.dt, else dt_fraction t_c; e_eff = analysis.e_eff, else
/// e_bar = e - (pi/2) mu + (9/2) mu^2 when mu > 0, else e (SPEC §9).
/// The only place these formulas live; NaN where eta_n >= sqrt(2 k_n m).
struct ContactConstants {
  double e, t_c, omega, dt, e_eff;
};
ContactConstants contact_constants(const Config& cfg);

}  // namespace granjet
