// Morton (Z-order) codes of cell coordinates: the sort key that keeps
// neighbouring grains near each other in memory (DESIGN.md, step 1).
#pragma once
#include <cstdint>

namespace granjet::kernels {

/// Spreads the low 21 bits of v so that two zero bits separate each.
inline std::uint64_t spread_bits_3(std::uint64_t v) {
  v &= 0x1fffffULL;
  v = (v | v << 32) & 0x1f00000000ffffULL;
  v = (v | v << 16) & 0x1f0000ff0000ffULL;
  v = (v | v << 8) & 0x100f00f00f00f00fULL;
  v = (v | v << 4) & 0x10c30c30c30c30c3ULL;
  v = (v | v << 2) & 0x1249249249249249ULL;
  return v;
}

/// Interleaves three 21-bit cell coordinates into a 63-bit key.
inline std::uint64_t morton3(std::uint32_t cx, std::uint32_t cy, std::uint32_t cz) {
  return spread_bits_3(cx) | spread_bits_3(cy) << 1 | spread_bits_3(cz) << 2;
}

}  // namespace granjet::kernels
