// Thin shim over xsimd so one kernel body serves `double` and
// `xsimd::batch<double>` (DESIGN.md: scalar and SIMD agree bitwise).
#pragma once
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <new>
#include <type_traits>
#include <vector>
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
inline double floor_(double x) { return std::floor(x); }
template <class A> xsimd::batch<double, A> floor_(const xsimd::batch<double, A>& x) { return xsimd::floor(x); }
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

/// Allocator of 64-byte aligned storage (a cache line; any SIMD load of a
/// 32-byte record at a multiple of 32 stays within one line).
template <class T> struct Aligned64 {
  using value_type = T;
  Aligned64() = default;
  template <class U> Aligned64(const Aligned64<U>&) {}
  T* allocate(std::size_t n) { return static_cast<T*>(::operator new(n * sizeof(T), std::align_val_t(64))); }
  void deallocate(T* p, std::size_t) { ::operator delete(p, std::align_val_t(64)); }
  template <class U> bool operator==(const Aligned64<U>&) const { return true; }
};
template <class T> using AlignedVector = std::vector<T, Aligned64<T>>;

/// Packed positions: slot s at xyz4[4s .. 4s+3] = (x, y, z, 0), written by the
/// step with the new positions so that the touch test loads one 32-byte
/// record per particle instead of gathering three SoA fields. Lanes of X, Y, Z
/// are the slots s .. s+W-1.
template <class T> inline void store_xyz4(double* xyz4, const T& X, const T& Y, const T& Z) {
  if constexpr (std::is_same_v<T, double>) {
    xyz4[0] = X, xyz4[1] = Y, xyz4[2] = Z, xyz4[3] = 0.0;
#if defined(__AVX512F__)
  } else if constexpr (std::is_same_v<T, xsimd::batch<double, xsimd::avx512f>>) {
    const __m512d zero = _mm512_setzero_pd();
    const __m512d xy_lo = _mm512_unpacklo_pd(X, Y), xy_hi = _mm512_unpackhi_pd(X, Y);  // x0 y0 x2 y2 ..
    const __m512d z_lo = _mm512_unpacklo_pd(Z, zero), z_hi = _mm512_unpackhi_pd(Z, zero);
    const __m512i first = _mm512_setr_epi64(0, 1, 8, 9, 2, 3, 10, 11), second = _mm512_setr_epi64(4, 5, 12, 13, 6, 7, 14, 15);
    const __m512d s02 = _mm512_permutex2var_pd(xy_lo, first, z_lo), s46 = _mm512_permutex2var_pd(xy_lo, second, z_lo);
    const __m512d s13 = _mm512_permutex2var_pd(xy_hi, first, z_hi), s57 = _mm512_permutex2var_pd(xy_hi, second, z_hi);
    _mm512_storeu_pd(xyz4, _mm512_shuffle_f64x2(s02, s13, 0x44));
    _mm512_storeu_pd(xyz4 + 8, _mm512_shuffle_f64x2(s02, s13, 0xEE));
    _mm512_storeu_pd(xyz4 + 16, _mm512_shuffle_f64x2(s46, s57, 0x44));
    _mm512_storeu_pd(xyz4 + 24, _mm512_shuffle_f64x2(s46, s57, 0xEE));
#endif
#if defined(__AVX2__)
  } else if constexpr (std::is_same_v<T, xsimd::batch<double, xsimd::avx2>>) {
    const __m256d zero = _mm256_setzero_pd();
    const __m256d t0 = _mm256_unpacklo_pd(X, Y), t1 = _mm256_unpackhi_pd(X, Y);  // x0 y0 x2 y2 | x1 y1 x3 y3
    const __m256d t2 = _mm256_unpacklo_pd(Z, zero), t3 = _mm256_unpackhi_pd(Z, zero);
    _mm256_storeu_pd(xyz4, _mm256_permute2f128_pd(t0, t2, 0x20));
    _mm256_storeu_pd(xyz4 + 4, _mm256_permute2f128_pd(t1, t3, 0x20));
    _mm256_storeu_pd(xyz4 + 8, _mm256_permute2f128_pd(t0, t2, 0x31));
    _mm256_storeu_pd(xyz4 + 12, _mm256_permute2f128_pd(t1, t3, 0x31));
#endif
  } else {
    alignas(64) double x[T::size], y[T::size], z[T::size];
    X.store_aligned(x), Y.store_aligned(y), Z.store_aligned(z);
    for (std::size_t l = 0; l < T::size; ++l) store_xyz4(xyz4 + 4 * l, x[l], y[l], z[l]);
  }
}

/// x_i - x_j, y_i - y_j, z_i - z_j of the pairs (i[l], j[l]) from packed
/// positions: two 32-byte loads per pair and a transposition instead of six
/// gathered elements; each lane the scalar difference exactly.
template <class T>
inline void pair_deltas(const double* xyz4, const std::uint32_t* i, const std::uint32_t* j, T& dx, T& dy, T& dz) {
  if constexpr (std::is_same_v<T, double>) {
    const double *a = xyz4 + 4 * std::size_t(*i), *b = xyz4 + 4 * std::size_t(*j);
    dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
#if defined(__AVX512F__)
  } else if constexpr (std::is_same_v<T, xsimd::batch<double, xsimd::avx512f>>) {
    auto two = [&](const std::uint32_t* k) {  // the records of k[0] and k[1] in one register
      return _mm512_insertf64x4(_mm512_castpd256_pd512(_mm256_loadu_pd(xyz4 + 4 * std::size_t(k[0]))),
                                _mm256_loadu_pd(xyz4 + 4 * std::size_t(k[1])), 1);
    };
    const __m512d a01 = _mm512_sub_pd(two(i), two(j)), a23 = _mm512_sub_pd(two(i + 2), two(j + 2));
    const __m512d a45 = _mm512_sub_pd(two(i + 4), two(j + 4)), a67 = _mm512_sub_pd(two(i + 6), two(j + 6));
    const __m512i xy = _mm512_setr_epi64(0, 4, 8, 12, 1, 5, 9, 13), zw = _mm512_setr_epi64(2, 6, 10, 14, 3, 7, 11, 15);
    const __m512d p = _mm512_permutex2var_pd(a01, xy, a23), q = _mm512_permutex2var_pd(a01, zw, a23);  // x0-3 y0-3 | z0-3
    const __m512d r = _mm512_permutex2var_pd(a45, xy, a67), s = _mm512_permutex2var_pd(a45, zw, a67);
    dx = _mm512_shuffle_f64x2(p, r, 0x44), dy = _mm512_shuffle_f64x2(p, r, 0xEE), dz = _mm512_shuffle_f64x2(q, s, 0x44);
#endif
#if defined(__AVX2__)
  } else if constexpr (std::is_same_v<T, xsimd::batch<double, xsimd::avx2>>) {
    auto d = [&](int l) {
      return _mm256_sub_pd(_mm256_loadu_pd(xyz4 + 4 * std::size_t(i[l])), _mm256_loadu_pd(xyz4 + 4 * std::size_t(j[l])));
    };
    const __m256d a0 = d(0), a1 = d(1), a2 = d(2), a3 = d(3);
    const __m256d t0 = _mm256_unpacklo_pd(a0, a1), t1 = _mm256_unpackhi_pd(a0, a1);  // x0 x1 z0 z1 | y0 y1 w0 w1
    const __m256d t2 = _mm256_unpacklo_pd(a2, a3), t3 = _mm256_unpackhi_pd(a2, a3);
    dx = _mm256_permute2f128_pd(t0, t2, 0x20), dy = _mm256_permute2f128_pd(t1, t3, 0x20),
    dz = _mm256_permute2f128_pd(t0, t2, 0x31);
#endif
  } else {
    alignas(64) double x[T::size], y[T::size], z[T::size];
    for (std::size_t l = 0; l < T::size; ++l) pair_deltas(xyz4, i + l, j + l, x[l], y[l], z[l]);
    dx = T::load_aligned(x), dy = T::load_aligned(y), dz = T::load_aligned(z);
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
