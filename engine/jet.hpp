// The seeded fcc jet of SPEC §6: site enumeration, layer count and the
// SplitMix64 + Lemire partial Fisher-Yates choice of exactly N sites.
#pragma once
#include <array>
#include <cstdint>
#include <vector>

namespace granjet {

/// SplitMix64 with the standard constants (SPEC §6).
class SplitMix64 {
 public:
  explicit SplitMix64(std::uint64_t seed) : state_(seed) {}
  std::uint64_t next();
  /// Uniform in [0, n), n >= 1: Lemire's 128-bit multiply-shift with rejection.
  std::uint64_t bounded(std::uint64_t n);
  std::uint64_t state() const { return state_; }

 private:
  std::uint64_t state_;
};

struct JetSite {
  std::int64_t i, j, k;  // fcc integer coordinates, i + j + k even
};

struct JetLayout {
  double spacing = 0;          // s = l / sqrt(2), l = (1 + 1e-9) d
  std::int64_t layers = 0;     // fewest layers k = 0..layers-1 with phi~ S >= N
  std::int64_t sites = 0;      // S: sites in those layers
  double z_start = 0;          // height of layer 0
  double z_top = 0;            // height of layer layers-1
};

/// Sites of one layer k inside the cylinder i^2 + j^2 <= floor(2 R_jet^2 / d^2 + 1e-9),
/// ordered by j then i ascending.
std::vector<JetSite> jet_layer_sites(double diameter, std::int64_t k);

/// Throws std::invalid_argument if no finite number of layers suffices.
JetLayout jet_layout(double diameter, double phi_tilde, std::int64_t grains, double z_start);

/// The kept sites, in the order of SPEC §6 (grain id = index).
std::vector<JetSite> jet_choose_sites(double diameter, double phi_tilde, std::int64_t grains,
                                      std::uint64_t seed);

/// Positions of the kept sites, grain id = index: (i s, j s, z_start + k s).
std::vector<std::array<double, 3>> jet_positions(double diameter, double phi_tilde, std::int64_t grains,
                                                 std::uint64_t seed, double z_start);

}  // namespace granjet
