// The analyser's view of a Simulation at the force time level (SPEC §9):
// live grains flagged, the touching pairs with their forces in pair order.
#pragma once
#include <cstdint>
#include <vector>

#include "engine/analyser.hpp"
#include "engine/simulation.hpp"

namespace granjet {

/// The buffers a SampleView points into; reused from sample to sample.
struct SampleBuffers {
  std::vector<std::uint32_t> i, j;
  std::vector<double> fx, fy, fz;
  std::vector<std::uint8_t> is_grain;
};

/// Valid until the next step or the next call with the same buffers.
SampleView sample_view(const Simulation& sim, SampleBuffers& b);

}  // namespace granjet
