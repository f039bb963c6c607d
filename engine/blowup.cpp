// Numerical blow-up detection (see blowup.hpp).
#include "engine/blowup.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "engine/errors.hpp"

namespace granjet {
namespace {

constexpr double kDiameter = 1.0;  // d = 1 (SPEC §1)
constexpr double kMass = 1.0;      // m = 1

std::string fmt(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", x);
  return buf;
}

std::string vec(double x, double y, double z) { return "(" + fmt(x) + ", " + fmt(y) + ", " + fmt(z) + ")"; }

// "grain 12 at (x, y, z) moving (vx, vy, vz), |v| = s"
std::string describe(const ParticleStore& ps, std::size_t s) {
  const double speed = std::sqrt(ps.vx[s] * ps.vx[s] + ps.vy[s] * ps.vy[s] + ps.vz[s] * ps.vz[s]);
  return std::string(s < ps.n_wall ? "wall particle " : "grain ") + std::to_string(ps.id[s]) + " at " +
         vec(ps.x[s], ps.y[s], ps.z[s]) + " moving " + vec(ps.vx[s], ps.vy[s], ps.vz[s]) + ", |v| = " + fmt(speed);
}

[[noreturn]] void fail(const Simulation& sim, const std::string& what) {
  throw RunFailure("numerical blow-up at step " + std::to_string(sim.global_step()) + ", t = " + fmt(sim.time()) +
                   ": " + what + " (check contact.k_n, integration.dt and the initial state)");
}

bool finite3(double x, double y, double z) { return std::isfinite(x) && std::isfinite(y) && std::isfinite(z); }

}  // namespace

double blowup_overlap_limit(const Config& cfg) {
  return std::max(0.3 * kDiameter, 10.0 * std::sqrt(kMass / (2.0 * cfg.contact.k_n)));
}

void check_blowup(const Simulation& sim, double xi_limit) {
  const ParticleStore& ps = sim.particles();
  const PairList& pl = sim.pairs();
  const double v2_max = kBlowupSpeed * kBlowupSpeed;
  // xi > limit <=> r < d - limit: compare squares, no sqrt per pair. At a
  // limit of d or more no overlap can exceed it (r >= 0).
  const double r_min = kDiameter - xi_limit;
  const double r2_min = r_min > 0 ? r_min * r_min : -1.0;
  auto speed2 = [&](std::size_t s) { return ps.vx[s] * ps.vx[s] + ps.vy[s] * ps.vy[s] + ps.vz[s] * ps.vz[s]; };
  for (const std::uint32_t p : pl.touching) {
    const std::uint32_t i = pl.i[p], j = pl.j[p];
    const double dx = ps.x[i] - ps.x[j], dy = ps.y[i] - ps.y[j], dz = ps.z[i] - ps.z[j];
    const double r2 = dx * dx + dy * dy + dz * dz;
    const double vi2 = speed2(i), vj2 = speed2(j);
    // Written so that a NaN anywhere fails the check (every comparison with NaN is false).
    const PairList::Force& f = pl.force[p];
    const bool ok = finite3(f.fx, f.fy, f.fz) && finite3(f.tx, f.ty, f.tz) &&
                    r2 >= r2_min && vi2 <= v2_max && vj2 <= v2_max;
    if (ok) continue;
    const std::string pair = describe(ps, i) + " and " + describe(ps, j);
    if (!finite3(f.fx, f.fy, f.fz) || !finite3(f.tx, f.ty, f.tz))
      fail(sim, "non-finite contact force " + vec(f.fx, f.fy, f.fz) + " between " + pair);
    if (!(r2 >= r2_min))
      fail(sim, "overlap xi = " + fmt(kDiameter - std::sqrt(r2)) + " d exceeds " + fmt(xi_limit) +
                    " d = max(0.3 d, 10 u0 sqrt(m/(2 k_n))) between " + pair);
    fail(sim, "speed above " + fmt(kBlowupSpeed) + " u0 in a contact between " + pair);
  }
  for (std::size_t w = 0; w < ps.n_wall; ++w) {
    const bool ok = finite3(ps.x[w], ps.y[w], ps.z[w]) && finite3(ps.wx[w], ps.wy[w], ps.wz[w]) &&
                    speed2(w) <= v2_max;  // false for a NaN or infinite velocity
    if (!ok) fail(sim, "non-finite state or speed above " + fmt(kBlowupSpeed) + " u0 of " + describe(ps, w));
  }
}

}  // namespace granjet
