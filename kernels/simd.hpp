// Thin shim over xsimd so one kernel body serves `double` and
// `xsimd::batch<double>` (DESIGN.md: scalar and SIMD agree bitwise).
#pragma once
#include <cmath>
#include <cstddef>
#include <xsimd/xsimd.hpp>

namespace granjet::kernels {

using BatchD = xsimd::batch<double>;
inline constexpr std::size_t kSimdWidth = BatchD::size;

template <class T> struct MaskOf { using type = bool; };
template <class A> struct MaskOf<xsimd::batch<double, A>> {
  using type = typename xsimd::batch<double, A>::batch_bool_type;
};
template <class T> using Mask = typename MaskOf<T>::type;

// IEEE-exact operations only: sqrt and division are correctly rounded in
// both paths, so lanes equal the scalar result bit for bit.
inline double sqrt_(double x) { return std::sqrt(x); }
template <class A> xsimd::batch<double, A> sqrt_(const xsimd::batch<double, A>& x) { return xsimd::sqrt(x); }
inline double abs_(double x) { return std::fabs(x); }
template <class A> xsimd::batch<double, A> abs_(const xsimd::batch<double, A>& x) { return xsimd::abs(x); }

inline double blend(bool m, double a, double b) { return m ? a : b; }
template <class A>
xsimd::batch<double, A> blend(const typename xsimd::batch<double, A>::batch_bool_type& m,
                               const xsimd::batch<double, A>& a, const xsimd::batch<double, A>& b) {
  return xsimd::select(m, a, b);
}

template <class T> inline T load(const double* p) {
  if constexpr (std::is_same_v<T, double>) return *p; else return T::load_unaligned(p);
}
template <class T> inline void store(double* p, const T& v) {
  if constexpr (std::is_same_v<T, double>) *p = v; else v.store_unaligned(p);
}

}  // namespace granjet::kernels
