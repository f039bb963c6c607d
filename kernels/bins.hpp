// The analyser's per-point arithmetic (SPEC §9): the cylindrical frame at
// (x, y), a vector seen in it, and the bin coordinates of a distance from
// the axis; one body for double and SIMD lanes, so both paths agree bitwise.
// Accumulation into the bins stays a scalar scatter in a fixed order.
#pragma once
#include "kernels/simd.hpp"
#include "kernels/vec3.hpp"

namespace granjet::kernels {

/// Distance from the axis and the frame's rows r^ = (c, s, 0), theta^ =
/// (-s, c, 0); on the axis theta = 0 (c = 1, s = 0).
template <class T> struct CylFrame {
  T rho, c, s;
};
template <class T> inline CylFrame<T> cyl_frame(const T& x, const T& y) {
  const T rho = sqrt_(x * x + y * y);
  const auto off_axis = rho > T(0.0);
  return {rho, blend(off_axis, x / rho, T(1.0)), blend(off_axis, y / rho, T(0.0))};
}
/// (v_r, v_theta, v_z).
template <class T> inline Vec3<T> to_cyl(const CylFrame<T>& f, const Vec3<T>& v) {
  return {f.c * v.x + f.s * v.y, f.c * v.y - f.s * v.x, v.z};
}
/// floor(rho / dr) for M and H (bin k holds [k dr, (k+1) dr)) and
/// floor((rho + dr/2) / dr) for S (s_0 = [0, dr/2), s_j centred on j dr).
template <class T> inline void bin_coordinates(const T& rho, double dr, T& k_mh, T& k_s) {
  k_mh = floor_(rho / T(dr));
  k_s = floor_((rho + T(0.5 * dr)) / T(dr));
}

}  // namespace granjet::kernels
