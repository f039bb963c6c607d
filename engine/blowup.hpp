// Numerical blow-up detection (SPEC §3, §4): a cheap per-step check of the
// touching pairs and the wall particles, run by the runner's observer.
#pragma once

#include "engine/config.hpp"
#include "engine/simulation.hpp"

namespace granjet {

/// The overlap beyond which a contact has blown up: max(0.3 d, 10 u0
/// sqrt(m / (2 k_n))), the larger of a fixed 0.3 d and the peak overlap of a
/// head-on collision at ten times the jet speed (reduced mass m/2).
double blowup_overlap_limit(const Config& cfg);

/// The speed above which a particle has blown up: 100 u0.
inline constexpr double kBlowupSpeed = 100.0;

/// Throws RunFailure (step, time, ids, positions, velocities) if any touching
/// pair has a non-finite force or torque, an overlap xi = d - r_ij above
/// `xi_limit` or a particle faster than kBlowupSpeed, or if any wall particle
/// is non-finite or faster than kBlowupSpeed. Grains without contacts move at
/// constant velocity and cannot blow up, so they are not visited. Call it
/// from the observer (forces and positions at one time level). Cost: one
/// pass over the touching pairs (~20 flops each, no sqrt unless a check
/// fails) plus one over the wall particles.
void check_blowup(const Simulation& sim, double xi_limit);

}  // namespace granjet
