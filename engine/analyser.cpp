// Streaming near-wall rheology sums (SPEC §9): every contribution rotated
// into the cylindrical frame at its own position, then added to M, H and S.
#include "engine/analyser.hpp"

#include <cmath>
#include <stdexcept>

#include "kernels/bins.hpp"

namespace granjet {
namespace {

using kernels::CylFrame;
using kernels::Vec3;

// Bins of a point with 0 < z < dz from its bin coordinates
// (kernels::bin_coordinates); -1 where it falls outside a mesh.
struct BinIndex {
  int m = -1, h = -1, s = -1;
};
BinIndex bins_of(const AnalysisSetup& su, double k_mh, double k_s, double z) {
  BinIndex b;
  const int K = su.bins;
  if (k_mh < K) {
    b.m = static_cast<int>(k_mh);
    b.h = z < 0.5 * su.dz ? b.m : K + b.m;
  }
  if (k_s <= K) b.s = static_cast<int>(k_s);
  return b;
}

void add_grain(MeshSums& ms, int bin, double rho, double z, double m, const double v[3]) {
  ms.count[bin] += 1;
  ms.sum_rho[bin] += rho;
  ms.sum_z[bin] += z;
  for (int a = 0; a < 3; ++a) {
    ms.sum_mv[3 * bin + a] += m * v[a];
    for (int c = 0; c < 3; ++c) ms.sum_mvv[9 * bin + 3 * a + c] += m * v[a] * v[c];
  }
}

// F_a r_b in the local frame, times scale (1, or 1/2 per grain centre).
void add_fr(MeshSums& ms, int bin, const double F[3], const double r[3], double scale) {
  for (int a = 0; a < 3; ++a)
    for (int c = 0; c < 3; ++c) ms.sum_fr[9 * bin + 3 * a + c] += scale * (F[a] * r[c]);
}

// One batch of lanes (double or an xsimd batch): the points, which of them
// are in the layer, their frames, bins and rotated vectors, as arrays of
// lanes for the scalar scatter.
template <class T> struct Lanes {
  static constexpr std::size_t W = kernels::LanesOf<T>::value;
  alignas(64) double rho[W], k_mh[W], k_s[W], z[W], a[3][W], b[3][W];
  unsigned in_layer = 0;
  // Points (x, y, z) and one or two vectors to rotate into their frames.
  void compute(const AnalysisSetup& su, const T& X, const T& Y, const T& Z, const Vec3<T>& u, const Vec3<T>* w) {
    in_layer = kernels::lane_bits((Z > T(0.0)) & (Z < T(su.dz)));
    if (!in_layer) return;
    const CylFrame<T> f = kernels::cyl_frame(X, Y);
    T kmh, ks;
    kernels::bin_coordinates(f.rho, su.dr, kmh, ks);
    const Vec3<T> uc = kernels::to_cyl(f, u);
    kernels::store(rho, f.rho), kernels::store(k_mh, kmh), kernels::store(k_s, ks), kernels::store(z, Z);
    kernels::store(a[0], uc.x), kernels::store(a[1], uc.y), kernels::store(a[2], uc.z);
    if (w) {
      const Vec3<T> wc = kernels::to_cyl(f, *w);
      kernels::store(b[0], wc.x), kernels::store(b[1], wc.y), kernels::store(b[2], wc.z);
    }
  }
};

}  // namespace

void MeshSums::resize(std::size_t bins) {
  count.assign(bins, 0.0);
  sum_rho.assign(bins, 0.0);
  sum_z.assign(bins, 0.0);
  sum_mv.assign(3 * bins, 0.0);
  sum_mvv.assign(9 * bins, 0.0);
  sum_fr.assign(9 * bins, 0.0);
}

void MeshSums::add(const MeshSums& o) {
  auto acc = [](std::vector<double>& a, const std::vector<double>& b) {
    if (a.size() != b.size()) throw std::invalid_argument("MeshSums::add: bin counts differ");
    for (std::size_t i = 0; i < a.size(); ++i) a[i] += b[i];
  };
  acc(count, o.count);
  acc(sum_rho, o.sum_rho);
  acc(sum_z, o.sum_z);
  acc(sum_mv, o.sum_mv);
  acc(sum_mvv, o.sum_mvv);
  acc(sum_fr, o.sum_fr);
}

Analyser::Analyser(const AnalysisSetup& setup) : setup_(setup) {
  if (setup_.bins < 1 || setup_.blocks < 1 || !(setup_.dz > 0) || !(setup_.dr > 0))
    throw std::invalid_argument("Analyser: needs bins >= 1, blocks >= 1, dz > 0, dr > 0");
  const auto B = static_cast<std::size_t>(setup_.blocks);
  const auto K = static_cast<std::size_t>(setup_.bins);
  raw_.M.resize(B);
  raw_.H.resize(B);
  raw_.S.resize(B);
  raw_.samples.assign(B, 0.0);
  for (std::size_t b = 0; b < B; ++b) {
    raw_.M[b].resize(K);
    raw_.H[b].resize(2 * K);
    raw_.S[b].resize(K + 1);
  }
}

// Window [start, end) split into B equal blocks.
int Analyser::block_of(double t) const {
  const double t0 = setup_.window_start, t1 = setup_.window_end;
  if (!(t1 > t0) || !(t >= t0) || !(t < t1)) return -1;
  const int b = static_cast<int>(std::floor((t - t0) / (t1 - t0) * setup_.blocks));
  return b < 0 ? 0 : (b >= setup_.blocks ? setup_.blocks - 1 : b);
}

void Analyser::sample(double t, const SampleView& v) {
  const int b = block_of(t);
  if (b < 0) return;
  switch (kernel_) {
#if defined(__AVX512F__)
    case KernelPath::Avx512: sample_lanes<xsimd::batch<double, xsimd::avx512f>>(b, v); break;
#endif
#if defined(__AVX2__)
    case KernelPath::Avx2: sample_lanes<xsimd::batch<double, xsimd::avx2>>(b, v); break;
#endif
    default: sample_lanes<double>(b, v);
  }
  raw_.samples[b] += 1;
}

// W points at a time: the layer test, frames, bins and rotations in lanes;
// then each point of the layer added to its bins, in slot (or contact)
// order, so that every path sums the same numbers in the same order.
template <class T>
void Analyser::sample_lanes(int b, const SampleView& v) {
  constexpr std::size_t W = kernels::LanesOf<T>::value;
  const AnalysisSetup& su = setup_;
  const double m = su.mass;
  using kernels::load;
  Lanes<T> L;
  Lanes<double> L1;
  auto scatter_grains = [&](auto& lanes, unsigned mask) {
    for (; mask; mask &= mask - 1) {
      const std::size_t l = std::size_t(__builtin_ctz(mask));
      const double vc[3] = {lanes.a[0][l], lanes.a[1][l], lanes.a[2][l]};
      const double rho = lanes.rho[l], z = lanes.z[l];
      const BinIndex bi = bins_of(su, lanes.k_mh[l], lanes.k_s[l], z);
      if (bi.m >= 0) add_grain(raw_.M[b], bi.m, rho, z, m, vc);
      if (bi.h >= 0) add_grain(raw_.H[b], bi.h, rho, z, m, vc);
      if (bi.s >= 0) add_grain(raw_.S[b], bi.s, rho, z, m, vc);
    }
  };
  // Grains: count, rho, z, m v, m v v.
  std::size_t s = 0;
  auto grains = [&](auto lanes_type, auto& lanes, std::size_t s0) {
    using V = decltype(lanes_type);
    constexpr std::size_t n = kernels::LanesOf<V>::value;
    const unsigned grain = kernels::byte_bits<n>(v.is_grain + s0);
    if (!grain) return;
    lanes.compute(su, load<V>(v.x + s0), load<V>(v.y + s0), load<V>(v.z + s0),
                  Vec3<V>{load<V>(v.vx + s0), load<V>(v.vy + s0), load<V>(v.vz + s0)}, nullptr);
    scatter_grains(lanes, lanes.in_layer & grain);
  };
  if constexpr (W > 1)
    for (; s + W <= v.n_slots; s += W) grains(T(0.0), L, s);
  for (; s < v.n_slots; ++s) grains(0.0, L1, s);

  // Contacts: F_ij r_ij (F on i, r = r_i - r_j); the product is the same
  // seen from j, so grain_centre gives each end half of one tensor.
  auto add_contact = [&](auto& lanes, std::size_t l, double scale) {
    if (!((lanes.in_layer >> l) & 1u)) return;
    const double F[3] = {lanes.a[0][l], lanes.a[1][l], lanes.a[2][l]};
    const double r[3] = {lanes.b[0][l], lanes.b[1][l], lanes.b[2][l]};
    const BinIndex bi = bins_of(su, lanes.k_mh[l], lanes.k_s[l], lanes.z[l]);
    if (bi.m >= 0) add_fr(raw_.M[b], bi.m, F, r, scale);
    if (bi.h >= 0) add_fr(raw_.H[b], bi.h, F, r, scale);
    if (bi.s >= 0) add_fr(raw_.S[b], bi.s, F, r, scale);
  };
  // Contact c seen at `where`: 0 the contact point, 1 grain i's centre, 2 j's.
  auto at = [&](auto lanes_type, auto& lanes, std::size_t c0, int where) {
    using V = decltype(lanes_type);
    constexpr std::size_t n = kernels::LanesOf<V>::value;
    alignas(64) double in[9][n];
    for (std::size_t l = 0; l < n; ++l) {
      const std::size_t c = c0 + l;
      const std::uint32_t i = v.pair_i[c], j = v.pair_j[c];
      const std::uint32_t k = where == 2 ? j : i;
      in[0][l] = where == 0 ? 0.5 * (v.x[i] + v.x[j]) : v.x[k];
      in[1][l] = where == 0 ? 0.5 * (v.y[i] + v.y[j]) : v.y[k];
      in[2][l] = where == 0 ? 0.5 * (v.z[i] + v.z[j]) : v.z[k];
      in[3][l] = v.fx[c], in[4][l] = v.fy[c], in[5][l] = v.fz[c];
      in[6][l] = v.x[i] - v.x[j], in[7][l] = v.y[i] - v.y[j], in[8][l] = v.z[i] - v.z[j];
    }
    const Vec3<V> r{load<V>(in[6]), load<V>(in[7]), load<V>(in[8])};
    lanes.compute(su, load<V>(in[0]), load<V>(in[1]), load<V>(in[2]),
                  Vec3<V>{load<V>(in[3]), load<V>(in[4]), load<V>(in[5])}, &r);
  };
  const bool point = su.binning == ContactBinning::ContactPoint;
  auto contacts = [&](auto lanes_type, auto& li, auto& lj, std::size_t c0) {
    constexpr std::size_t n = kernels::LanesOf<decltype(lanes_type)>::value;
    at(lanes_type, li, c0, point ? 0 : 1);
    if (!point) at(lanes_type, lj, c0, 2);
    for (std::size_t l = 0; l < n; ++l) {
      add_contact(li, l, point ? 1.0 : 0.5);
      if (!point) add_contact(lj, l, 0.5);
    }
  };
  Lanes<T> Lj;
  Lanes<double> L1j;
  std::size_t c = 0;
  if constexpr (W > 1)
    for (; c + W <= v.n_contacts; c += W) contacts(T(0.0), L, Lj, c);
  for (; c < v.n_contacts; ++c) contacts(0.0, L1, L1j, c);
}

std::int64_t Analyser::samples() const {
  double n = 0;
  for (double s : raw_.samples) n += s;
  return static_cast<std::int64_t>(n);
}

}  // namespace granjet
