// Second-order Adams-Bashforth update of SPEC §4 on SoA spans.
#pragma once
#include <cstddef>

namespace granjet::kernels {

/// q(n+1) = q(n) + dt [3/2 r(n) - 1/2 r(n-1)] for one component, where r is
/// the rate of q; `rate_prev` becomes r(n). On the first step the caller
/// passes rate_prev equal to rate (forward Euler). ~5 flops, 32 bytes/element.
inline void ab2_component(double* q, const double* rate, double* rate_prev, double dt, std::size_t begin,
                          std::size_t end) {
  const double c1 = 1.5 * dt, c0 = 0.5 * dt;
#pragma omp simd
  for (std::size_t i = begin; i < end; ++i) {
    const double r = rate[i];
    q[i] = q[i] + (c1 * r - c0 * rate_prev[i]);
    rate_prev[i] = r;
  }
}

/// Velocity from a force: v += dt [3/2 F/m - 1/2 a_prev]; a_prev = F/m.
inline void ab2_from_force(double* v, const double* f, double* a_prev, double inv_m, double dt,
                           std::size_t begin, std::size_t end) {
  const double c1 = 1.5 * dt, c0 = 0.5 * dt;
#pragma omp simd
  for (std::size_t i = begin; i < end; ++i) {
    const double a = f[i] * inv_m;
    v[i] = v[i] + (c1 * a - c0 * a_prev[i]);
    a_prev[i] = a;
  }
}

}  // namespace granjet::kernels
