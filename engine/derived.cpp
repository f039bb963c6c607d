// Derived run constants (SPEC §3, §7, §9): one definition of each default.
#include "engine/derived.hpp"

#include <algorithm>
#include <cmath>

#include "engine/errors.hpp"

namespace granjet {

std::int64_t stride_of(double every, double dt) {
  if (every <= 0) return 0;
  return std::max<std::int64_t>(1, std::llround(every / dt));
}

Derived derive(const Config& cfg, std::optional<double> initial_t) {
  Derived d;
  d.contact = contact_constants(cfg);
  const double dt = d.contact.dt;
  d.R_tar = 0.5 * cfg.target.diameter;
  d.R_jet = 0.5 * cfg.jet.diameter;
  d.R_ref = d.R_tar > 0 ? d.R_tar : d.R_jet;
  d.R_out = cfg.domain.r_out.value_or(std::max(3.0 * d.R_ref, d.R_ref + 10.0));
  d.z_min = cfg.domain.z_min.value_or(-5.0);
  d.dz = cfg.analysis.dz.value_or(5.0);
  d.dr = cfg.analysis.dr.value_or(d.R_ref / 5.0);
  d.t_front = (cfg.jet.z_start - 1.0);

  std::vector<std::string> bad;
  if (initial_t) {
    d.t_start = *initial_t;
    if (!cfg.run.t_max && !cfg.run.steps)
      bad.push_back("run.t_max or run.steps must be given with --initial (the jet's length sets no end)");
  } else {
    try {
      d.jet = jet_layout(cfg.jet.diameter, cfg.jet.phi_tilde, cfg.jet.grains, cfg.jet.z_start);
    } catch (const std::exception& e) {
      throw BadInput(std::string("jet.diameter: ") + e.what());
    }
  }
  if (cfg.run.steps) {
    d.steps = *cfg.run.steps;
    d.t_max = d.t_start + double(d.steps) * dt;
  } else {
    // Default: the jet's tail, moving at u0, reaches the target plane, plus 50 d/u0.
    d.t_max = cfg.run.t_max.value_or(d.jet.z_top + 50.0);
    d.steps = std::max<std::int64_t>(0, std::llround(std::ceil((d.t_max - d.t_start) / dt - 1e-9)));
    if (d.t_max <= d.t_start)
      bad.push_back("run.t_max = " + std::to_string(d.t_max) + " is not after the start time " +
                    std::to_string(d.t_start));
  }
  const double t_end = d.t_start + double(d.steps) * dt;

  // Averaging window (SPEC §9): explicit values are checked, defaults clipped.
  d.window_explicit = cfg.analysis.window_start.has_value() || cfg.analysis.window_end.has_value();
  double ws, we;
  if (initial_t) {
    ws = d.t_start;
    we = t_end;
  } else {
    ws = d.t_front + 20.0;
    we = (d.jet.z_top - d.dz - 20.0);
  }
  if (cfg.analysis.window_start) {
    ws = *cfg.analysis.window_start;
    if (ws < d.t_start || ws >= t_end)
      bad.push_back("analysis.window_start = " + std::to_string(ws) + " lies outside the run [" +
                    std::to_string(d.t_start) + ", " + std::to_string(t_end) + ")");
  }
  if (cfg.analysis.window_end) {
    we = *cfg.analysis.window_end;
    if (we <= d.t_start || we > t_end)
      bad.push_back("analysis.window_end = " + std::to_string(we) + " lies outside the run (" +
                    std::to_string(d.t_start) + ", " + std::to_string(t_end) + "]");
  }
  if (d.window_explicit && we <= ws)
    bad.push_back(std::string(cfg.analysis.window_end ? "analysis.window_end" : "analysis.window_start") +
                  ": the window [" + std::to_string(ws) + ", " + std::to_string(we) + ") is empty");
  if (!bad.empty()) throw BadInput(bad);
  ws = std::max(ws, d.t_start);
  we = std::min(we, t_end);
  d.window_start = ws;
  d.window_end = std::max(we, ws);

  d.sample_stride = stride_of(cfg.analysis.sample_every, dt);
  d.timeseries_stride = stride_of(cfg.output.timeseries_every, dt);
  d.snapshot_stride = stride_of(cfg.output.snapshot_every, dt);
  d.checkpoint_stride = stride_of(cfg.output.checkpoint_every, dt);
  return d;
}

}  // namespace granjet
