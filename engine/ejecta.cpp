// Ejecta-angle histogram (SPEC §9).
#include "engine/ejecta.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace granjet {

double ejecta_angle(const std::array<double, 3>& v) {
  return std::atan2(v[2], std::hypot(v[0], v[1])) * 180.0 / std::numbers::pi;
}

EjectaStats ejecta_stats(const std::vector<std::array<double, 3>>& velocities, int psi_bins) {
  EjectaStats s;
  s.edges.resize(std::size_t(psi_bins) + 1);
  for (int b = 0; b <= psi_bins; ++b) s.edges[std::size_t(b)] = -90.0 + 180.0 * double(b) / double(psi_bins);
  s.counts.assign(std::size_t(psi_bins), 0);
  double sum = 0, sum2 = 0;
  for (const auto& v : velocities) {
    const double psi = ejecta_angle(v);
    // Half-open bins; psi = +90 exactly goes into the last one.
    const int b = std::clamp(int(std::floor((psi + 90.0) / 180.0 * psi_bins)), 0, psi_bins - 1);
    ++s.counts[std::size_t(b)];
    sum += psi;
    sum2 += psi * psi;
  }
  s.n = std::int64_t(velocities.size());
  if (s.n == 0) {
    s.mean = s.std = std::numeric_limits<double>::quiet_NaN();
  } else {
    s.mean = sum / double(s.n);
    s.std = std::sqrt(std::max(0.0, sum2 / double(s.n) - s.mean * s.mean));
  }
  return s;
}

}  // namespace granjet
