// The pair search's inner test (engine/neighbours.cpp): one particle a
// against a run of particles [e0, e1) of the grid's packed item arrays,
// appending every pair within the cutoff in run order as (slot of the smaller
// id, slot of the larger id). Wall-wall pairs are skipped (bonds only,
// SPEC §5).
//
// Why a kernel: the grid's cells hold ~1.4 particles on average in the jet
// impact, so a loop per cell pair with a branch per candidate mispredicts at
// nearly every cell. The AVX-512 form tests up to 8 candidates with masked
// loads and appends the hits by compressing them in a register, with no
// branch per candidate or per cell. Both forms append exactly the same pairs in the same
// order: the distance is the same IEEE expression, (dx*dx + dy*dy) + dz*dz,
// compared the same way (a pair is kept unless d2 >= rc2).
#pragma once
#include <cstddef>
#include <cstdint>
#if defined(__AVX512F__) && defined(__AVX512VL__)
#include <immintrin.h>
#endif

namespace granjet::kernels {

/// The grid's particles in cell order: positions, slots and ids.
struct SearchItems {
  const double *x, *y, *z;
  const std::uint32_t *slot, *id;
};

/// The particle a of the search: its position, slot, id, and whether it is
/// a wall particle.
struct SearchProbe {
  double x, y, z;
  std::uint32_t slot, id;
  bool wall;
};

/// Scalar reference. out_i and out_j have room for n + (e1 - e0) + 8
/// entries (the SIMD form writes whole vectors; entries past the returned
/// count are scratch); returns the new count.
inline std::size_t append_pairs_scalar(const SearchProbe& a, const SearchItems& it, std::size_t e0, std::size_t e1,
                                       double rc2, std::uint32_t n_wall, std::uint32_t* out_i, std::uint32_t* out_j,
                                       std::size_t n) {
  for (std::size_t v = e0; v < e1; ++v) {
    const std::uint32_t b = it.slot[v];
    if (a.wall && b < n_wall) continue;
    const double dx = a.x - it.x[v], dy = a.y - it.y[v], dz = a.z - it.z[v];
    if (dx * dx + dy * dy + dz * dz >= rc2) continue;
    const bool a_first = a.id < it.id[v];
    out_i[n] = a_first ? a.slot : b;
    out_j[n] = a_first ? b : a.slot;
    ++n;
  }
  return n;
}

#if defined(__AVX512F__) && defined(__AVX512VL__)
/// AVX-512: the same pairs, 8 candidates per iteration.
inline std::size_t append_pairs_avx512(const SearchProbe& a, const SearchItems& it, std::size_t e0, std::size_t e1,
                                       double rc2, std::uint32_t n_wall, std::uint32_t* out_i, std::uint32_t* out_j,
                                       std::size_t n) {
  const __m512d ax = _mm512_set1_pd(a.x), ay = _mm512_set1_pd(a.y), az = _mm512_set1_pd(a.z), rc = _mm512_set1_pd(rc2);
  const __m256i aslot = _mm256_set1_epi32(int(a.slot)), aid = _mm256_set1_epi32(int(a.id));
  const __m256i walls = _mm256_set1_epi32(int(n_wall));
  for (std::size_t v = e0; v < e1; v += 8) {
    const std::size_t left = e1 - v;
    const __mmask8 in = left >= 8 ? __mmask8(0xff) : __mmask8((1u << left) - 1);
    const __m512d dx = _mm512_sub_pd(ax, _mm512_maskz_loadu_pd(in, it.x + v));
    const __m512d dy = _mm512_sub_pd(ay, _mm512_maskz_loadu_pd(in, it.y + v));
    const __m512d dz = _mm512_sub_pd(az, _mm512_maskz_loadu_pd(in, it.z + v));
    const __m512d d2 = _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)), _mm512_mul_pd(dz, dz));
    __mmask8 keep = _mm512_mask_cmp_pd_mask(in, d2, rc, _CMP_NGE_UQ);  // not (d2 >= rc2), as the scalar test
    const __m256i b = _mm256_maskz_loadu_epi32(in, it.slot + v);
    if (a.wall) keep &= __mmask8(~_mm256_cmplt_epu32_mask(b, walls));
    const __m256i bid = _mm256_maskz_loadu_epi32(in, it.id + v);
    const __mmask8 a_first = _mm256_cmplt_epu32_mask(aid, bid);
    const __m256i i = _mm256_mask_blend_epi32(a_first, b, aslot), j = _mm256_mask_blend_epi32(a_first, aslot, b);
    // Compress in a register and store all 8 lanes: the compress-store to
    // memory is microcoded on AMD's cores. Lanes past the kept ones land in
    // the room after n that the caller provides (8 entries).
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out_i + n), _mm256_maskz_compress_epi32(keep, i));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out_j + n), _mm256_maskz_compress_epi32(keep, j));
    n += std::size_t(__builtin_popcount(unsigned(keep)));
  }
  return n;
}
#endif

/// The fastest form this build has.
inline std::size_t append_pairs(const SearchProbe& a, const SearchItems& it, std::size_t e0, std::size_t e1, double rc2,
                                std::uint32_t n_wall, std::uint32_t* out_i, std::uint32_t* out_j, std::size_t n) {
#if defined(__AVX512F__) && defined(__AVX512VL__)
  return append_pairs_avx512(a, it, e0, e1, rc2, n_wall, out_i, out_j, n);
#else
  return append_pairs_scalar(a, it, e0, e1, rc2, n_wall, out_i, out_j, n);
#endif
}

}  // namespace granjet::kernels
