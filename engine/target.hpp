// The target of SPEC §5: a triangular-lattice disk of tethered, bonded wall
// particles in the plane z = 0.
#pragma once
#include <array>
#include <cstdint>
#include <vector>

namespace granjet {

struct TargetLayout {
  std::vector<std::array<std::int64_t, 2>> sites;           // lattice (p, q)
  std::vector<std::array<double, 3>> r0;                    // (p + q/2, q sqrt(3)/2, 0) d
  std::vector<std::array<std::uint32_t, 2>> bonds;          // indices into sites, first < second
};

/// Sites with p^2 + p q + q^2 <= floor(R_tar^2 / d^2 + 1e-9), ordered by q
/// then p ascending; bonds between lattice neighbours (offsets (1,0), (0,1),
/// (1,-1)). diameter = 0 gives an empty target.
TargetLayout build_target(double diameter);

}  // namespace granjet
