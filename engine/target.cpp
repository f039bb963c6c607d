// The target disk of SPEC §5 (see target.hpp): exact integer disk test on a
// triangular lattice, sites by q then p, each neighbour bond once.
#include "engine/target.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace granjet {

TargetLayout build_target(double diameter) {
  TargetLayout out;
  if (diameter == 0) return out;
  if (!(diameter > 0)) throw std::invalid_argument("target: diameter must be >= 0");
  const double r_tar = diameter / 2;
  const double bound = std::floor(r_tar * r_tar + 1e-9);
  // Below 2^32 sites indices fit in uint32 and p^2 + p q + q^2 cannot overflow.
  if (!(bound < 1e9)) throw std::invalid_argument("target: diameter too large");
  const auto m = static_cast<std::int64_t>(bound);

  // p^2 + p q + q^2 >= 3 q^2 / 4, so |q| <= sqrt(4 m / 3); same for p.
  const auto b = static_cast<std::int64_t>(std::sqrt(4.0 * static_cast<double>(m) / 3.0)) + 1;
  auto inside = [m](std::int64_t p, std::int64_t q) { return p * p + p * q + q * q <= m; };

  // Rows are contiguous in p (the disk is convex): index = row_start + p - p_min.
  const auto rows = static_cast<std::size_t>(2 * b + 1);
  std::vector<std::int64_t> p_min(rows, 0), p_max(rows, -1), row_start(rows, 0);
  const double h = std::sqrt(3.0) / 2;
  for (std::int64_t q = -b; q <= b; ++q) {
    const auto r = static_cast<std::size_t>(q + b);
    row_start[r] = static_cast<std::int64_t>(out.sites.size());
    bool first = true;
    for (std::int64_t p = -b; p <= b; ++p) {
      if (!inside(p, q)) continue;
      if (first) p_min[r] = p;
      first = false;
      p_max[r] = p;
      out.sites.push_back({p, q});
      out.r0.push_back({static_cast<double>(p) + static_cast<double>(q) / 2, static_cast<double>(q) * h, 0.0});
    }
  }

  auto index = [&](std::int64_t p, std::int64_t q) -> std::int64_t {
    if (q < -b || q > b) return -1;
    const auto r = static_cast<std::size_t>(q + b);
    if (p < p_min[r] || p > p_max[r]) return -1;
    return row_start[r] + (p - p_min[r]);
  };
  constexpr std::int64_t offsets[3][2] = {{1, 0}, {0, 1}, {1, -1}};
  for (std::size_t n = 0; n < out.sites.size(); ++n) {
    const auto [p, q] = out.sites[n];
    for (const auto& o : offsets) {
      const std::int64_t other = index(p + o[0], q + o[1]);
      if (other < 0) continue;
      const auto a = static_cast<std::uint32_t>(n), c = static_cast<std::uint32_t>(other);
      out.bonds.push_back({std::min(a, c), std::max(a, c)});
    }
  }
  std::sort(out.bonds.begin(), out.bonds.end());
  return out;
}

}  // namespace granjet
