// The seeded fcc jet of SPEC §6 (see jet.hpp): exact integer cylinder test,
// fewest layers with phi~ S >= N, SplitMix64 + Lemire partial Fisher-Yates.
#include "engine/jet.hpp"

#include <cmath>
#include <stdexcept>
#include <utility>

namespace granjet {

std::uint64_t SplitMix64::next() {
  state_ += 0x9E3779B97F4A7C15ULL;
  std::uint64_t z = state_;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

std::uint64_t SplitMix64::bounded(std::uint64_t n) {
  // Lemire (2019): the high word of next() * n, rejecting the low words
  // below 2^64 mod n so every value in [0, n) is equally likely.
  unsigned __int128 m = static_cast<unsigned __int128>(next()) * n;
  auto l = static_cast<std::uint64_t>(m);
  if (l < n) {
    const std::uint64_t t = (-n) % n;
    while (l < t) {
      m = static_cast<unsigned __int128>(next()) * n;
      l = static_cast<std::uint64_t>(m);
    }
  }
  return static_cast<std::uint64_t>(m >> 64);
}

namespace {

// Past 2^53 the double floor is no longer exact, and i^2 + j^2 could overflow.
constexpr double kMaxRadius2 = 9007199254740992.0;

// floor(2 R_jet^2 / d^2 + 1e-9), d = 1, computed once in double. 0 < D only.
std::int64_t cylinder_bound(double diameter) {
  const double r_jet = diameter / 2;
  const double bound = std::floor(2 * r_jet * r_jet + 1e-9);
  if (!(bound < kMaxRadius2)) throw std::invalid_argument("jet: diameter too large");
  return static_cast<std::int64_t>(bound);
}

// Largest b with b^2 <= m, exact for m < 2^53.
std::int64_t isqrt(std::int64_t m) {
  auto b = static_cast<std::int64_t>(std::sqrt(static_cast<double>(m)));
  while (b * b > m) --b;
  while ((b + 1) * (b + 1) <= m) ++b;
  return b;
}

std::int64_t layer_count(std::int64_t m, std::int64_t k) {
  const std::int64_t b = isqrt(m);
  std::int64_t n = 0;
  for (std::int64_t j = -b; j <= b; ++j)
    for (std::int64_t i = -b; i <= b; ++i)
      if (((i + j + k) & 1) == 0 && i * i + j * j <= m) ++n;
  return n;
}

double spacing() { return (1.0 + 1e-9) / std::sqrt(2.0); }

}  // namespace

std::vector<JetSite> jet_layer_sites(double diameter, std::int64_t k) {
  std::vector<JetSite> out;
  // D <= 0 is the zero-site cylinder (mirrors target diameter = 0: empty).
  if (!(diameter > 0)) return out;
  const std::int64_t m = cylinder_bound(diameter);
  const std::int64_t b = isqrt(m);
  for (std::int64_t j = -b; j <= b; ++j)
    for (std::int64_t i = -b; i <= b; ++i)
      if (((i + j + k) & 1) == 0 && i * i + j * j <= m) out.push_back({i, j, k});
  return out;
}

JetLayout jet_layout(double diameter, double phi_tilde, std::int64_t grains, double z_start) {
  if (!(diameter > 0)) throw std::invalid_argument("jet: diameter must be > 0 (zero-site cylinder)");
  // phi~ > 1 could ask for more grains than sites.
  if (!(phi_tilde > 0 && phi_tilde <= 1)) throw std::invalid_argument("jet: need 0 < phi_tilde <= 1");
  if (grains < 1) throw std::invalid_argument("jet: need grains >= 1");
  const std::int64_t m = cylinder_bound(diameter);
  // A layer's count depends only on the parity of k.
  const std::int64_t per_layer[2] = {layer_count(m, 0), layer_count(m, 1)};
  if (per_layer[0] + per_layer[1] == 0) throw std::invalid_argument("jet: zero-site cylinder");

  JetLayout out;
  out.spacing = spacing();
  out.z_start = z_start;
  while (!(phi_tilde * static_cast<double>(out.sites) >= static_cast<double>(grains))) {
    out.sites += per_layer[out.layers & 1];
    ++out.layers;
  }
  out.z_top = z_start + static_cast<double>(out.layers - 1) * out.spacing;
  return out;
}

std::vector<JetSite> jet_choose_sites(double diameter, double phi_tilde, std::int64_t grains,
                                      std::uint64_t seed) {
  const JetLayout layout = jet_layout(diameter, phi_tilde, grains, 0.0);
  std::vector<JetSite> sites;
  sites.reserve(static_cast<std::size_t>(layout.sites));
  for (std::int64_t k = 0; k < layout.layers; ++k) {
    const auto layer = jet_layer_sites(diameter, k);
    sites.insert(sites.end(), layer.begin(), layer.end());
  }
  // Partial Fisher-Yates: one draw per kept grain, even the last (n = 1 when
  // N = S), so the stream and the result are fixed by the seed alone.
  SplitMix64 rng(seed);
  const auto s = static_cast<std::uint64_t>(sites.size());
  const auto n = static_cast<std::uint64_t>(grains);
  for (std::uint64_t i = 0; i < n; ++i) {
    const std::uint64_t j = i + rng.bounded(s - i);
    std::swap(sites[i], sites[j]);
  }
  sites.resize(static_cast<std::size_t>(n));
  return sites;
}

std::vector<std::array<double, 3>> jet_positions(double diameter, double phi_tilde, std::int64_t grains,
                                                 std::uint64_t seed, double z_start) {
  const double s = spacing();
  const auto sites = jet_choose_sites(diameter, phi_tilde, grains, seed);
  std::vector<std::array<double, 3>> out;
  out.reserve(sites.size());
  for (const auto& site : sites)
    out.push_back({static_cast<double>(site.i) * s, static_cast<double>(site.j) * s,
                   z_start + static_cast<double>(site.k) * s});
  return out;
}

}  // namespace granjet
