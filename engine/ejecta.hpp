// Ejecta statistics (SPEC §9): the angle psi of each removed grain's velocity
// to the target plane, its histogram, mean and spread.
#pragma once
#include <array>
#include <cstdint>
#include <vector>

namespace granjet {

/// psi in degrees: positive toward the jet source (v_z > 0), negative past the target.
double ejecta_angle(const std::array<double, 3>& v);

struct EjectaStats {
  std::vector<double> edges;          // psi_bins + 1, from -90 to 90
  std::vector<std::int64_t> counts;   // psi_bins
  double mean = 0, std = 0;           // NaN when no grain was removed
  std::int64_t n = 0;
};
EjectaStats ejecta_stats(const std::vector<std::array<double, 3>>& velocities, int psi_bins);

}  // namespace granjet
