// Thin shim over xsimd so one kernel body serves `double` and
// `xsimd::batch<double>` (DESIGN.md: scalar and SIMD agree bitwise).
#pragma once
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <type_traits>
#include <xsimd/xsimd.hpp>
#if defined(__AVX2__) || defined(__AVX512F__)
#include <immintrin.h>
#endif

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

template <class T> struct LanesOf { static constexpr std::size_t value = 1; };
template <class A> struct LanesOf<xsimd::batch<double, A>> {
  static constexpr std::size_t value = xsimd::batch<double, A>::size;
};

/// base[idx[l]] for each lane l (a hardware gather where the ISA has one;
/// xsimd 8 has no 32-bit-index gather for double). Indices < 2^31.
template <class T> inline T gather(const double* base, const std::uint32_t* idx) {
  if constexpr (std::is_same_v<T, double>) {
    return base[*idx];
#if defined(__AVX512F__)
  } else if constexpr (std::is_same_v<T, xsimd::batch<double, xsimd::avx512f>>) {
    return _mm512_i32gather_pd(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(idx)), base, 8);
#endif
#if defined(__AVX2__)
  } else if constexpr (std::is_same_v<T, xsimd::batch<double, xsimd::avx2>>) {
    return _mm256_i32gather_pd(base, _mm_loadu_si128(reinterpret_cast<const __m128i*>(idx)), 8);
#endif
  } else {
    alignas(64) double v[T::size];
    for (std::size_t l = 0; l < T::size; ++l) v[l] = base[idx[l]];
    return T::load_aligned(v);
  }
}

/// A comparison's lanes as bits (lane l -> bit l).
inline unsigned lane_bits(bool m) { return m ? 1u : 0u; }
template <class A> inline unsigned lane_bits(const xsimd::batch_bool<double, A>& m) {
#if defined(__AVX512F__)
  if constexpr (std::is_same_v<A, xsimd::avx512f>) return unsigned(static_cast<__mmask8>(m));
#endif
#if defined(__AVX2__)
  if constexpr (std::is_same_v<A, xsimd::avx2>) return unsigned(_mm256_movemask_pd(static_cast<__m256d>(m)));
#endif
  unsigned b = 0;
  alignas(64) bool v[xsimd::batch_bool<double, A>::size];
  m.store_aligned(v);
  for (std::size_t l = 0; l < xsimd::batch_bool<double, A>::size; ++l) b |= unsigned(v[l]) << l;
  return b;
}

/// Bits of the W bytes at p that are non-zero (W <= 8): flags stored as bytes.
template <std::size_t W> inline unsigned byte_bits(const std::uint8_t* p) {
  std::uint64_t v = 0;
  std::memcpy(&v, p, W);
  if (v == 0) return 0;
  constexpr std::uint64_t ones = 0x0101010101010101ULL >> (8 * (8 - W));
  if (v == ones) return (1u << W) - 1;
  unsigned b = 0;
  for (std::size_t l = 0; l < W; ++l) b |= unsigned(p[l] != 0) << l;
  return b;
}

}  // namespace granjet::kernels
