// The analyser's view of a Simulation (see sampling.hpp).
#include "engine/sampling.hpp"

namespace granjet {

SampleView sample_view(const Simulation& sim, SampleBuffers& b, double layer_top) {
  const auto& ps = sim.particles();
  const auto& pl = sim.pairs();
  // Half the slots or more during impact are the rigid jet's, far above the layer.
  const bool rigid_above = ps.n_rigid > 0 && ps.z[ps.n_active()] >= layer_top;
  const std::size_t n = rigid_above ? ps.n_active() : ps.size();
  b.is_grain.resize(n);
  for (std::size_t s = 0; s < n; ++s) b.is_grain[s] = (s >= ps.n_wall && ps.alive[s]) ? 1 : 0;
  b.i.clear(), b.j.clear(), b.fx.clear(), b.fy.clear(), b.fz.clear();
  for (std::uint32_t p : pl.touching) {
    b.i.push_back(pl.i[p]), b.j.push_back(pl.j[p]);
    b.fx.push_back(pl.force[p].fx), b.fy.push_back(pl.force[p].fy), b.fz.push_back(pl.force[p].fz);
  }
  SampleView v;
  v.n_slots = n;
  v.x = ps.x.data(), v.y = ps.y.data(), v.z = ps.z.data();
  v.vx = ps.vx.data(), v.vy = ps.vy.data(), v.vz = ps.vz.data();
  v.is_grain = b.is_grain.data();
  v.n_contacts = b.i.size();
  v.pair_i = b.i.data(), v.pair_j = b.j.data();
  v.fx = b.fx.data(), v.fy = b.fy.data(), v.fz = b.fz.data();
  return v;
}

}  // namespace granjet
