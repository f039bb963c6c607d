// Streaming near-wall rheology sums (SPEC §9): every contribution rotated
// into the cylindrical frame at its own position, then added to M, H and S.
#include "engine/analyser.hpp"

#include <Eigen/Dense>
#include <cmath>
#include <stdexcept>

namespace granjet {
namespace {

// Rows r^, theta^, z^ of the frame at (x, y); on the axis theta = 0.
struct Frame {
  Eigen::Matrix3d R;
  double rho;
};
Frame frame_at(double x, double y) {
  const double rho = std::hypot(x, y);
  const double c = rho > 0 ? x / rho : 1.0, s = rho > 0 ? y / rho : 0.0;
  Eigen::Matrix3d R;
  R << c, s, 0, -s, c, 0, 0, 0, 1;
  return {R, rho};
}

// Bins of a point with 0 < z < dz; -1 where it falls outside a mesh.
struct BinIndex {
  int m = -1, h = -1, s = -1;
};
BinIndex bins_of(const AnalysisSetup& su, double rho, double z) {
  BinIndex b;
  const int K = su.bins;
  const double km = std::floor(rho / su.dr);
  if (km < K) {
    b.m = static_cast<int>(km);
    b.h = z < 0.5 * su.dz ? b.m : K + b.m;
  }
  // s_0 = [0, dr/2), s_j = [(j - 1/2) dr, (j + 1/2) dr)
  const double ks = std::floor((rho + 0.5 * su.dr) / su.dr);
  if (ks <= K) b.s = static_cast<int>(ks);
  return b;
}

bool in_layer(const AnalysisSetup& su, double z) { return z > 0 && z < su.dz; }

void add_grain(MeshSums& ms, int bin, double rho, double z, double m, const Eigen::Vector3d& v) {
  ms.count[bin] += 1;
  ms.sum_rho[bin] += rho;
  ms.sum_z[bin] += z;
  for (int a = 0; a < 3; ++a) {
    ms.sum_mv[3 * bin + a] += m * v[a];
    for (int c = 0; c < 3; ++c) ms.sum_mvv[9 * bin + 3 * a + c] += m * v[a] * v[c];
  }
}

// fr is F_a r_b in the local frame, already scaled (1 or 1/2).
void add_fr(MeshSums& ms, int bin, const Eigen::Matrix3d& fr) {
  for (int a = 0; a < 3; ++a)
    for (int c = 0; c < 3; ++c) ms.sum_fr[9 * bin + 3 * a + c] += fr(a, c);
}

void add_fr_at(RawSums& raw, int block, const AnalysisSetup& su, double x, double y, double z,
               const Eigen::Vector3d& F, const Eigen::Vector3d& r, double scale) {
  if (!in_layer(su, z)) return;
  const Frame f = frame_at(x, y);
  const Eigen::Matrix3d fr = scale * ((f.R * F) * (f.R * r).transpose());
  const BinIndex b = bins_of(su, f.rho, z);
  if (b.m >= 0) add_fr(raw.M[block], b.m, fr);
  if (b.h >= 0) add_fr(raw.H[block], b.h, fr);
  if (b.s >= 0) add_fr(raw.S[block], b.s, fr);
}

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
  const AnalysisSetup& su = setup_;
  const double m = su.mass;

  // Grains: count, rho, z, m v, m v v.
  for (std::size_t s = 0; s < v.n_slots; ++s) {
    if (!v.is_grain[s] || !in_layer(su, v.z[s])) continue;
    const Frame f = frame_at(v.x[s], v.y[s]);
    const Eigen::Vector3d vc = f.R * Eigen::Vector3d(v.vx[s], v.vy[s], v.vz[s]);
    const BinIndex bi = bins_of(su, f.rho, v.z[s]);
    if (bi.m >= 0) add_grain(raw_.M[b], bi.m, f.rho, v.z[s], m, vc);
    if (bi.h >= 0) add_grain(raw_.H[b], bi.h, f.rho, v.z[s], m, vc);
    if (bi.s >= 0) add_grain(raw_.S[b], bi.s, f.rho, v.z[s], m, vc);
  }

  // Contacts: F_ij r_ij (F on i, r = r_i - r_j); the product is the same
  // seen from j, so grain_centre gives each end half of one tensor.
  for (std::size_t c = 0; c < v.n_contacts; ++c) {
    const std::uint32_t i = v.pair_i[c], j = v.pair_j[c];
    const Eigen::Vector3d F(v.fx[c], v.fy[c], v.fz[c]);
    const Eigen::Vector3d r(v.x[i] - v.x[j], v.y[i] - v.y[j], v.z[i] - v.z[j]);
    if (su.binning == ContactBinning::ContactPoint) {
      add_fr_at(raw_, b, su, 0.5 * (v.x[i] + v.x[j]), 0.5 * (v.y[i] + v.y[j]), 0.5 * (v.z[i] + v.z[j]), F, r,
                1.0);
    } else {
      add_fr_at(raw_, b, su, v.x[i], v.y[i], v.z[i], F, r, 0.5);
      add_fr_at(raw_, b, su, v.x[j], v.y[j], v.z[j], F, r, 0.5);
    }
  }
  raw_.samples[b] += 1;
}

std::int64_t Analyser::samples() const {
  double n = 0;
  for (double s : raw_.samples) n += s;
  return static_cast<std::int64_t>(n);
}

}  // namespace granjet
