// Spring-dashpot normal force and Cundall-Strack tangential history (SPEC §3),
// one body for `double` and `xsimd::batch<double>`.
#pragma once
#include "kernels/simd.hpp"
#include "kernels/vec3.hpp"

namespace granjet::kernels {

struct ContactParams {
  double d = 1.0;  // grain diameter; a = d / 2 is the torque arm
  double k_n = 0, eta_n = 0, k_t = 0, eta_t = 0, mu = 0;
  double dt = 0;
};

/// One pair, i the smaller id: r = r_i - r_j, g = v_i - v_j, w_sum = w_i + w_j.
template <class T> struct PairState {
  Vec3<T> r, g, w_sum;
};

template <class T> struct PairForce {
  Vec3<T> f;       // total force on i (on j: -f)
  Vec3<T> torque;  // torque on i and on j (equal radii)
  T fn;            // signed normal force magnitude, for the |F_t| <= mu |F_n| check
};

/// Contract: the caller has checked r < d for every lane it will keep (lanes
/// out of contact compute garbage that the caller discards). delta_t is the
/// tangential history, advanced in place in SPEC §3's order (exactly
/// LAMMPS's gran/hooke/history). ~90 flops, 1 sqrt, 2 divisions per pair.
template <class T>
inline PairForce<T> contact_force(const ContactParams& p, const PairState<T>& s, Vec3<T>& delta_t) {
  const T r = sqrt_(dot(s.r, s.r));
  const T inv_r = T(1.0) / r;
  const Vec3<T> n = inv_r * s.r;
  const T xi = T(p.d) - r;                      // overlap
  const T fn = T(p.k_n) * xi - T(p.eta_n) * dot(s.g, n);  // no clamping (SPEC §3)
  PairForce<T> out;
  out.fn = fn;
  out.f = fn * n;
  out.torque = {T(0.0), T(0.0), T(0.0)};
  if (p.mu == 0.0) return out;                  // frictionless: no history

  const T a = T(0.5 * p.d);
  const Vec3<T> v_c = s.g - a * cross(s.w_sum, n);  // contact-point relative velocity
  const Vec3<T> v_t = v_c - dot(v_c, n) * n;

  delta_t = delta_t + T(p.dt) * v_t;                // advance, then project: no rescaling
  delta_t = delta_t - dot(delta_t, n) * n;
  Vec3<T> ft = T(-p.k_t) * delta_t - T(p.eta_t) * v_t;  // trial force

  const T ft_mag = sqrt_(dot(ft, ft));
  const T cap = T(p.mu) * abs_(fn);
  const auto slip = ft_mag > cap;
  // Only slipping lanes divide by |F~_t|; others divide by 1 so no lane makes a NaN.
  const T scale = blend(slip, cap / blend(slip, ft_mag, T(1.0)), T(1.0));
  ft = scale * ft;
  const Vec3<T> reset = T(-1.0 / p.k_t) * (ft + T(p.eta_t) * v_t);  // Cundall-Strack spring reset
  delta_t = {blend(slip, reset.x, delta_t.x), blend(slip, reset.y, delta_t.y),
             blend(slip, reset.z, delta_t.z)};

  out.f = out.f + ft;
  out.torque = (-a) * cross(n, ft);
  return out;
}

}  // namespace granjet::kernels
