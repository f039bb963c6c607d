// Tethers and bonds of the target (SPEC §5): damped springs on wall particles.
#pragma once
#include "kernels/simd.hpp"
#include "kernels/vec3.hpp"

namespace granjet::kernels {

struct BondParams {
  double k_p = 0, eta_p = 0, d = 1.0;
};

/// Tether to the initial site: F = -k_p (r - r0) - eta_p v.
template <class T>
inline Vec3<T> tether_force(const BondParams& p, const Vec3<T>& r_minus_r0, const Vec3<T>& v) {
  return T(-p.k_p) * r_minus_r0 - T(p.eta_p) * v;
}

/// Bond between lattice neighbours, force on i: [-k_p (r_ij - d) - eta_p (g . n)] n,
/// r = r_i - r_j, g = v_i - v_j.
template <class T>
inline Vec3<T> bond_force(const BondParams& p, const Vec3<T>& r, const Vec3<T>& g) {
  const T rij = sqrt_(dot(r, r));
  const Vec3<T> n = (T(1.0) / rij) * r;
  const T f = T(-p.k_p) * (rij - T(p.d)) - T(p.eta_p) * dot(g, n);
  return f * n;
}

}  // namespace granjet::kernels
