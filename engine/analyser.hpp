// Streaming near-wall rheology (SPEC §9): per-block raw sums over the
// meshes M, H and S, filled inside the step; memory O(bins), never O(steps).
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "engine/config.hpp"
#include "engine/io_hdf5.hpp"
#include "engine/kernel_path.hpp"

namespace granjet {

/// What the analyser needs to know, all resolved (SPEC §9 defaults applied).
struct AnalysisSetup {
  double dz = 5.0, dr = 2.2;
  int bins = 6;
  int blocks = 10;
  double window_start = 0, window_end = 0;  // absolute times; empty if end <= start
  double e_eff = 0.75;                      // restitution used by P_eos and eta*_kin
  double mass = 1.0, diameter = 1.0;
  ContactBinning binning = ContactBinning::ContactPoint;
};

/// One sample's data, at one time level (after forces, before AB2).
/// Slots [0, n_slots) hold particles; is_grain marks live grains (walls and
/// removed grains are 0). Contacts are the touching grain-grain and
/// grain-wall pairs (no bonds), in a fixed order; f is the full force on
/// pair_i (normal plus tangential), r_ij = r[pair_i] - r[pair_j].
struct SampleView {
  std::size_t n_slots = 0;
  const double *x = nullptr, *y = nullptr, *z = nullptr;
  const double *vx = nullptr, *vy = nullptr, *vz = nullptr;
  const std::uint8_t* is_grain = nullptr;
  std::size_t n_contacts = 0;
  const std::uint32_t *pair_i = nullptr, *pair_j = nullptr;
  const double *fx = nullptr, *fy = nullptr, *fz = nullptr;
};

/// Raw sums of one mesh (M, H or S) for one block. Bin b; tensors row-major
/// 3x3 in the cylindrical frame (r, theta, z); vectors (r, theta, z).
struct MeshSums {
  std::vector<double> count, sum_rho, sum_z;   // [bins]
  std::vector<double> sum_mv;                  // [bins][3]
  std::vector<double> sum_mvv;                 // [bins][3][3]
  std::vector<double> sum_fr;                  // [bins][3][3], F_a r_b
  void resize(std::size_t bins);
  void add(const MeshSums& o);
};

/// All raw sums: per block, per mesh. H has 2*bins bins (lower k, then upper k);
/// S has bins+1 bins (s_0 .. s_K).
struct RawSums {
  std::vector<MeshSums> M, H, S;  // [blocks]
  std::vector<double> samples;    // [blocks]
};

class Analyser {
 public:
  explicit Analyser(const AnalysisSetup& setup);
  const AnalysisSetup& setup() const { return setup_; }
  /// Block of a sample at time t, or -1 outside the window.
  int block_of(double t) const;
  /// Adds one sample taken at time t (ignored outside the window).
  void sample(double t, const SampleView& view);
  /// The SIMD path of the per-point arithmetic (default: the best this build
  /// has); every path gives the same sums bit for bit.
  void set_kernel(KernelPath k) { kernel_ = k; }
  const RawSums& raw() const { return raw_; }
  RawSums& raw() { return raw_; }
  std::int64_t samples() const;

 private:
  template <class T> void sample_lanes(int block, const SampleView& view);
  AnalysisSetup setup_;
  RawSums raw_;
  KernelPath kernel_ = available_kernel_paths().front();
};

}  // namespace granjet
