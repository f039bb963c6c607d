// The analyser's view of a Simulation at the force time level (SPEC §9):
// live grains flagged, the touching pairs with their forces in pair order.
#pragma once
#include <cstdint>
#include <limits>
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
/// `layer_top`: the analyser's layer ends there (AnalysisSetup::dz); the
/// rigid jet's slots are left out of the view when all of them lie at or
/// above it (it holds them in ascending z), since no sample can count them.
SampleView sample_view(const Simulation& sim, SampleBuffers& b,
                       double layer_top = std::numeric_limits<double>::infinity());

}  // namespace granjet
