// Second-order Adams-Bashforth update of SPEC §4 on SoA spans: one body for
// `double` and `xsimd::batch<double, A>`, bitwise equal (no FMA, no reordering).
#pragma once
#include <cstddef>

#include "kernels/simd.hpp"

namespace granjet::kernels {

/// q(n+1) = q(n) + [c1 r(n) - c0 r(n-1)], c1 = 3/2 dt, c0 = 1/2 dt: the one
/// place the AB2 arithmetic lives (also for a drift, where r(n) = r(n-1)).
template <class T> inline T ab2_advance(const T& q, const T& r, const T& r_prev, double c1, double c0) {
  return q + (T(c1) * r - T(c0) * r_prev);
}

/// q(n+1) = q(n) + dt [3/2 r(n) - 1/2 r(n-1)] for one component, where r is
/// the rate of q; `rate_prev` becomes r(n). On the first step the caller
/// passes rate_prev equal to rate (forward Euler). B is `double` (scalar) or
/// an xsimd batch: full batches, then the remainder on double.
/// ~3 flops, 32 bytes per element (read q, r, r_prev; write q, r_prev).
template <class B = BatchD>
inline void ab2_component(double* q, const double* rate, double* rate_prev, double dt, std::size_t begin,
                          std::size_t end) {
  const double c1 = 1.5 * dt, c0 = 0.5 * dt;
  std::size_t i = begin;
  if constexpr (!std::is_same_v<B, double>) {
    constexpr std::size_t W = B::size;
    for (; i + W <= end; i += W) {
      const B r = B::load_unaligned(rate + i);
      ab2_advance<B>(B::load_unaligned(q + i), r, B::load_unaligned(rate_prev + i), c1, c0).store_unaligned(q + i);
      r.store_unaligned(rate_prev + i);
    }
  }
  for (; i < end; ++i) {
    const double r = rate[i];
    q[i] = ab2_advance<double>(q[i], r, rate_prev[i], c1, c0);
    rate_prev[i] = r;
  }
}

/// Velocity from a force: v += dt [3/2 F/m - 1/2 a_prev]; a_prev = F/m.
template <class B = BatchD>
inline void ab2_from_force(double* v, const double* f, double* a_prev, double inv_m, double dt,
                           std::size_t begin, std::size_t end) {
  const double c1 = 1.5 * dt, c0 = 0.5 * dt;
  std::size_t i = begin;
  if constexpr (!std::is_same_v<B, double>) {
    constexpr std::size_t W = B::size;
    for (; i + W <= end; i += W) {
      const B a = B::load_unaligned(f + i) * B(inv_m);
      ab2_advance<B>(B::load_unaligned(v + i), a, B::load_unaligned(a_prev + i), c1, c0).store_unaligned(v + i);
      a.store_unaligned(a_prev + i);
    }
  }
  for (; i < end; ++i) {
    const double a = f[i] * inv_m;
    v[i] = ab2_advance<double>(v[i], a, a_prev[i], c1, c0);
    a_prev[i] = a;
  }
}

/// A drift at a constant rate r (rate(n) = rate(n-1) = r): q + (c1 r - c0 r),
/// bitwise what ab2_component gives then, with the bracket evaluated once.
/// The rigid jet's z (SPEC §6: r = -u0). ~1 flop, 16 bytes per element.
inline double ab2_drift_delta(double rate, double dt) {
  const double c1 = 1.5 * dt, c0 = 0.5 * dt;
  return c1 * rate - c0 * rate;  // the bracket of ab2_advance
}
template <class B = BatchD>
inline void ab2_drift(double* q, double rate, double dt, std::size_t begin, std::size_t end) {
  const double delta = ab2_drift_delta(rate, dt);
  std::size_t i = begin;
  if constexpr (!std::is_same_v<B, double>) {
    constexpr std::size_t W = B::size;
    for (; i + W <= end; i += W) (B::load_unaligned(q + i) + B(delta)).store_unaligned(q + i);
  }
  for (; i < end; ++i) q[i] = q[i] + delta;
}

}  // namespace granjet::kernels
