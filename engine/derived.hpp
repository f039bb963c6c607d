// Everything a run derives from its configuration once (SPEC §3-§9): the
// contact constants, the geometry's defaults, the cadences in steps.
#pragma once
#include <cstdint>
#include <optional>

#include "engine/config.hpp"
#include "engine/jet.hpp"

namespace granjet {

struct Derived {
  ContactConstants contact;  // e, t_c, omega, dt, e_eff
  double R_tar = 0, R_jet = 0, R_ref = 0, R_out = 0, z_min = 0;
  JetLayout jet;             // empty (layers = 0) with --initial
  double t_start = 0;        // the initial time (an --initial group's t, else 0)
  double t_front = 0;        // first grain-wall contact: (z_start - d) / u0
  double t_max = 0;          // absolute end time
  std::int64_t steps = 0;    // steps from t_start to the end
  double dz = 5, dr = 0;
  double window_start = 0, window_end = 0;
  bool window_explicit = false;
  std::int64_t sample_stride = 1, timeseries_stride = 1, snapshot_stride = 0, checkpoint_stride = 0;
};

/// Computes the derived values. `initial_t` is set when the run starts from
/// an --initial snapshot (then jet.* is ignored and t_max or steps must be
/// given). Throws BadInput for a window given explicitly that is empty or
/// outside the run, or a missing t_max/steps with --initial.
Derived derive(const Config& cfg, std::optional<double> initial_t = std::nullopt);

/// Steps of a cadence given in time units: round(every / dt), at least 1; 0 for 0.
std::int64_t stride_of(double every, double dt);

}  // namespace granjet
