// The step loop (DESIGN.md): rebuild, contact kernel into pair-indexed
// buffers, fixed-order gather, target, observer, AB2, removal.
#include "engine/simulation.hpp"

#include <omp.h>

#include <cmath>

#include "engine/errors.hpp"
#include "engine/jet.hpp"
#include "kernels/ab2.hpp"
#include "kernels/simd.hpp"

namespace granjet {
namespace {

constexpr double kMass = 1.0;           // m = 1 (SPEC §1)
constexpr double kDiameter = 1.0;       // d = 1
constexpr double kInertia = 0.1;        // I_p = m d^2 / 10 (SPEC §2)

template <class T> struct Lanes { static constexpr std::size_t value = 1; };
template <class A> struct Lanes<xsimd::batch<double, A>> {
  static constexpr std::size_t value = xsimd::batch<double, A>::size;
};

}  // namespace

std::vector<KernelPath> available_kernel_paths() {
  std::vector<KernelPath> k;
#if defined(__AVX512F__)
  k.push_back(KernelPath::Avx512);
#endif
#if defined(__AVX2__)
  k.push_back(KernelPath::Avx2);
#endif
  k.push_back(KernelPath::Scalar);
  return k;
}

const char* kernel_path_name(KernelPath k) {
  switch (k) {
    case KernelPath::Scalar: return "scalar";
    case KernelPath::Avx2: return "avx2";
    case KernelPath::Avx512: return "avx512";
  }
  return "?";
}

KernelPath resolve_kernel(KernelChoice choice) {
  const auto avail = available_kernel_paths();
  KernelPath want;
  switch (choice) {
    case KernelChoice::Auto: return avail.front();
    case KernelChoice::Scalar: return KernelPath::Scalar;
    case KernelChoice::Avx2: want = KernelPath::Avx2; break;
    default: want = KernelPath::Avx512; break;
  }
  for (auto k : avail)
    if (k == want) return k;
  std::string list;
  for (auto k : avail) list += std::string(list.empty() ? "" : ", ") + kernel_path_name(k);
  throw BadInput(std::string("run.kernel = \"") + kernel_path_name(want) +
                 "\" is not available in this build; allowed here: auto, " + list);
}

Simulation::Simulation(const Config& cfg, const Derived& derived, const InitialGrains* initial)
    : cfg_(cfg), derived_(derived), kernel_(resolve_kernel(cfg.run.kernel)), nb_(kDiameter, cfg.neighbour.skin) {
  cp_.d = kDiameter;
  cp_.k_n = cfg.contact.k_n;
  cp_.eta_n = cfg.contact.eta_n;
  cp_.k_t = cfg.contact.k_t;
  cp_.eta_t = cfg.contact.eta_t;
  cp_.mu = cfg.contact.mu;
  cp_.dt = derived.contact.dt;
  bp_.k_p = cfg.target.k_p;
  bp_.eta_p = cfg.target.eta_p;
  bp_.d = kDiameter;

  target_ = build_target(cfg.target.diameter);
  const std::size_t n_wall = target_.r0.size();
  std::vector<std::array<double, 3>> gx, gv, gw;
  std::vector<std::uint32_t> gid;
  if (initial) {
    gid = initial->id;
    gx = initial->x;
    gv = initial->v;
    gw = initial->w;
    step0_ = std::llround(initial->t / derived.contact.dt);
  } else {
    gx = jet_positions(cfg.jet.diameter, cfg.jet.phi_tilde, cfg.jet.grains, std::uint64_t(cfg.jet.seed),
                       cfg.jet.z_start);
    gv.assign(gx.size(), {0.0, 0.0, -1.0});  // all grains at -u0 z^: zero temperature
    gw.assign(gx.size(), {0.0, 0.0, 0.0});
    gid.resize(gx.size());
    for (std::size_t k = 0; k < gid.size(); ++k) gid[k] = std::uint32_t(k);
  }
  std::uint32_t next_id = 0;
  for (auto i : gid) next_id = std::max(next_id, i + 1);

  ps_.n_wall = n_wall;
  ps_.resize(n_wall + gx.size());
  for (std::size_t w = 0; w < n_wall; ++w) {
    ps_.id[w] = next_id + std::uint32_t(w);  // wall ids follow the grains' (SPEC §6)
    ps_.x[w] = target_.r0[w][0];
    ps_.y[w] = target_.r0[w][1];
    ps_.z[w] = target_.r0[w][2];
  }
  for (std::size_t g = 0; g < gx.size(); ++g) {
    const std::size_t s = n_wall + g;
    ps_.id[s] = gid[g];
    ps_.x[s] = gx[g][0], ps_.y[s] = gx[g][1], ps_.z[s] = gx[g][2];
    ps_.vx[s] = gv[g][0], ps_.vy[s] = gv[g][1], ps_.vz[s] = gv[g][2];
    ps_.wx[s] = gw[g][0], ps_.wy[s] = gw[g][1], ps_.wz[s] = gw[g][2];
  }
  wall_r0_ = target_.r0;
  grains_total_ = grains_alive_ = std::int64_t(gx.size());
  nb_.rebuild(ps_, pl_);
}

void Simulation::restore_counters(std::int64_t step, bool first_step, std::int64_t grains_alive) {
  step_ = step;
  first_step_ = first_step;
  grains_alive_ = grains_alive;
}

void Simulation::rebuild_incidences() { nb_.build_incidences(ps_, pl_); }

void Simulation::step() {
  if (nb_.needs_rebuild(ps_)) nb_.rebuild(ps_, pl_);
  compute_contacts();
  gather_forces();
  target_forces();
  if (observer_) observer_(*this);
  integrate();
  remove_grains();
  first_step_ = false;
  ++step_;
}

// Phase A: which candidates touch (and erase the history of those that no
// longer do); phase B: the contact kernel over the touching ones, in SIMD
// batches. Each thread owns a contiguous range, so the touching list is in
// pair order whatever the thread count.
void Simulation::compute_contacts() {
  const std::size_t np = pl_.size();
  const double *x = ps_.x.data(), *y = ps_.y.data(), *z = ps_.z.data();
  const double d2 = kDiameter * kDiameter;
  const int nt = omp_get_max_threads();
  chunk_count_.assign(std::size_t(nt) + 1, 0);
  pl_.touching.resize(np);
  std::size_t total = 0;
#pragma omp parallel
  {
    const int t = omp_get_thread_num(), T = omp_get_num_threads();
    const std::size_t b = np * std::size_t(t) / std::size_t(T), e = np * std::size_t(t + 1) / std::size_t(T);
    std::uint32_t cnt = 0;
    for (std::size_t p = b; p < e; ++p) {
      const std::uint32_t i = pl_.i[p], j = pl_.j[p];
      const double dx = x[i] - x[j], dy = y[i] - y[j], dz = z[i] - z[j];
      const bool now = pl_.live[p] && dx * dx + dy * dy + dz * dz < d2;
      if (!now && pl_.touch[p]) pl_.dtx[p] = pl_.dty[p] = pl_.dtz[p] = 0.0;  // erased at r >= d
      pl_.touch[p] = now;
      cnt += now;
    }
    chunk_count_[std::size_t(t) + 1] = cnt;
#pragma omp barrier
#pragma omp single
    {
      for (int k = 0; k < T; ++k) chunk_count_[std::size_t(k) + 1] += chunk_count_[std::size_t(k)];
      total = chunk_count_[std::size_t(T)];
    }
    std::size_t o = chunk_count_[std::size_t(t)];
    for (std::size_t p = b; p < e; ++p)
      if (pl_.touch[p]) pl_.touching[o++] = std::uint32_t(p);
  }
  pl_.touching.resize(total);

  const std::size_t nc = total;
  switch (kernel_) {
#if defined(__AVX512F__)
    case KernelPath::Avx512: {
      using B = xsimd::batch<double, xsimd::avx512f>;
#pragma omp parallel
      {
        const std::size_t t = std::size_t(omp_get_thread_num()), T = std::size_t(omp_get_num_threads());
        const std::size_t W = B::size, nb = (nc + W - 1) / W;
        contact_range<B>(std::min(nc, nb * t / T * W), std::min(nc, nb * (t + 1) / T * W));
      }
      break;
    }
#endif
#if defined(__AVX2__)
    case KernelPath::Avx2: {
      using B = xsimd::batch<double, xsimd::avx2>;
#pragma omp parallel
      {
        const std::size_t t = std::size_t(omp_get_thread_num()), T = std::size_t(omp_get_num_threads());
        const std::size_t W = B::size, nb = (nc + W - 1) / W;
        contact_range<B>(std::min(nc, nb * t / T * W), std::min(nc, nb * (t + 1) / T * W));
      }
      break;
    }
#endif
    default: {
#pragma omp parallel
      {
        const std::size_t t = std::size_t(omp_get_thread_num()), T = std::size_t(omp_get_num_threads());
        contact_range<double>(nc * t / T, nc * (t + 1) / T);
      }
    }
  }
}

// Full batches through T, the remainder through the same function on double:
// both compute bitwise the same (kernels/simd.hpp).
template <class T>
void Simulation::contact_range(std::size_t begin, std::size_t end) {
  constexpr std::size_t W = Lanes<T>::value;
  const std::uint32_t* tp = pl_.touching.data();
  const double *x = ps_.x.data(), *y = ps_.y.data(), *z = ps_.z.data();
  const double *vx = ps_.vx.data(), *vy = ps_.vy.data(), *vz = ps_.vz.data();
  const double *wx = ps_.wx.data(), *wy = ps_.wy.data(), *wz = ps_.wz.data();
  std::size_t k = begin;
  if constexpr (W > 1) {
    alignas(64) double in[12][W];
    alignas(64) double out[9][W];
    for (; k + W <= end; k += W) {
      for (std::size_t l = 0; l < W; ++l) {
        const std::uint32_t p = tp[k + l], i = pl_.i[p], j = pl_.j[p];
        in[0][l] = x[i] - x[j], in[1][l] = y[i] - y[j], in[2][l] = z[i] - z[j];
        in[3][l] = vx[i] - vx[j], in[4][l] = vy[i] - vy[j], in[5][l] = vz[i] - vz[j];
        in[6][l] = wx[i] + wx[j], in[7][l] = wy[i] + wy[j], in[8][l] = wz[i] + wz[j];
        in[9][l] = pl_.dtx[p], in[10][l] = pl_.dty[p], in[11][l] = pl_.dtz[p];
      }
      kernels::PairState<T> s{{T::load_aligned(in[0]), T::load_aligned(in[1]), T::load_aligned(in[2])},
                              {T::load_aligned(in[3]), T::load_aligned(in[4]), T::load_aligned(in[5])},
                              {T::load_aligned(in[6]), T::load_aligned(in[7]), T::load_aligned(in[8])}};
      kernels::Vec3<T> h{T::load_aligned(in[9]), T::load_aligned(in[10]), T::load_aligned(in[11])};
      const auto f = kernels::contact_force<T>(cp_, s, h);
      f.f.x.store_aligned(out[0]), f.f.y.store_aligned(out[1]), f.f.z.store_aligned(out[2]);
      f.torque.x.store_aligned(out[3]), f.torque.y.store_aligned(out[4]), f.torque.z.store_aligned(out[5]);
      h.x.store_aligned(out[6]), h.y.store_aligned(out[7]), h.z.store_aligned(out[8]);
      for (std::size_t l = 0; l < W; ++l) {
        const std::uint32_t p = tp[k + l];
        pl_.fx[p] = out[0][l], pl_.fy[p] = out[1][l], pl_.fz[p] = out[2][l];
        pl_.tx[p] = out[3][l], pl_.ty[p] = out[4][l], pl_.tz[p] = out[5][l];
        if (cp_.mu != 0.0) pl_.dtx[p] = out[6][l], pl_.dty[p] = out[7][l], pl_.dtz[p] = out[8][l];
      }
    }
  }
  for (; k < end; ++k) {
    const std::uint32_t p = tp[k], i = pl_.i[p], j = pl_.j[p];
    kernels::PairState<double> s{{x[i] - x[j], y[i] - y[j], z[i] - z[j]},
                                 {vx[i] - vx[j], vy[i] - vy[j], vz[i] - vz[j]},
                                 {wx[i] + wx[j], wy[i] + wy[j], wz[i] + wz[j]}};
    kernels::Vec3<double> h{pl_.dtx[p], pl_.dty[p], pl_.dtz[p]};
    const auto f = kernels::contact_force<double>(cp_, s, h);
    pl_.fx[p] = f.f.x, pl_.fy[p] = f.f.y, pl_.fz[p] = f.f.z;
    pl_.tx[p] = f.torque.x, pl_.ty[p] = f.torque.y, pl_.tz[p] = f.torque.z;
    if (cp_.mu != 0.0) pl_.dtx[p] = h.x, pl_.dty[p] = h.y, pl_.dtz[p] = h.z;
  }
}

// Each slot sums its touching pairs in partner-id order: the lock-free scatter.
void Simulation::gather_forces() {
  const std::size_t n = ps_.size();
  const std::uint32_t* inc = pl_.inc.data();
  const std::uint32_t* start = pl_.inc_start.data();
  const std::uint8_t* touch = pl_.touch.data();
#pragma omp parallel for schedule(static)
  for (std::size_t s = 0; s < n; ++s) {
    double fx = 0, fy = 0, fz = 0, tx = 0, ty = 0, tz = 0;
    for (std::uint32_t e = start[s]; e < start[s + 1]; ++e) {
      const std::uint32_t p = inc[e] >> 1;
      if (!touch[p]) continue;
      if (inc[e] & 1u) {
        fx -= pl_.fx[p], fy -= pl_.fy[p], fz -= pl_.fz[p];
      } else {
        fx += pl_.fx[p], fy += pl_.fy[p], fz += pl_.fz[p];
      }
      tx += pl_.tx[p], ty += pl_.ty[p], tz += pl_.tz[p];
    }
    ps_.fx[s] = fx, ps_.fy[s] = fy, ps_.fz[s] = fz;
    ps_.tx[s] = tx, ps_.ty[s] = ty, ps_.tz[s] = tz;
  }
}

// Tethers and bonds (SPEC §5): a few hundred wall particles, serial and in a
// fixed order.
void Simulation::target_forces() {
  using V = kernels::Vec3<double>;
  for (std::size_t w = 0; w < ps_.n_wall; ++w) {
    const V f = kernels::tether_force<double>(
        bp_, V{ps_.x[w] - wall_r0_[w][0], ps_.y[w] - wall_r0_[w][1], ps_.z[w] - wall_r0_[w][2]},
        V{ps_.vx[w], ps_.vy[w], ps_.vz[w]});
    ps_.fx[w] += f.x, ps_.fy[w] += f.y, ps_.fz[w] += f.z;
  }
  for (const auto& b : target_.bonds) {
    const std::uint32_t i = b[0], j = b[1];  // wall slots = site indices
    const V f = kernels::bond_force<double>(
        bp_, V{ps_.x[i] - ps_.x[j], ps_.y[i] - ps_.y[j], ps_.z[i] - ps_.z[j]},
        V{ps_.vx[i] - ps_.vx[j], ps_.vy[i] - ps_.vy[j], ps_.vz[i] - ps_.vz[j]});
    ps_.fx[i] += f.x, ps_.fy[i] += f.y, ps_.fz[i] += f.z;
    ps_.fx[j] -= f.x, ps_.fy[j] -= f.y, ps_.fz[j] -= f.z;
  }
}

void Simulation::integrate() {
  const double dt = derived_.contact.dt;
  const std::size_t n = ps_.size();
  if (first_step_) {
    // Forward Euler on the first step: the n-1 values equal the n values.
    for (std::size_t s = 0; s < n; ++s) {
      ps_.vx_prev[s] = ps_.vx[s], ps_.vy_prev[s] = ps_.vy[s], ps_.vz_prev[s] = ps_.vz[s];
      ps_.ax_prev[s] = ps_.fx[s] / kMass, ps_.ay_prev[s] = ps_.fy[s] / kMass, ps_.az_prev[s] = ps_.fz[s] / kMass;
      ps_.alx_prev[s] = ps_.tx[s] / kInertia, ps_.aly_prev[s] = ps_.ty[s] / kInertia,
      ps_.alz_prev[s] = ps_.tz[s] / kInertia;
    }
  }
  // Locked walls keep zero spin: their rotation is simply not integrated.
  const std::size_t w_begin = cfg_.target.rotation == Rotation::Locked ? ps_.n_wall : 0;
  const double inv_m = 1.0 / kMass, inv_i = 1.0 / kInertia;
#pragma omp parallel
  {
    const std::size_t t = std::size_t(omp_get_thread_num()), T = std::size_t(omp_get_num_threads());
    const std::size_t b = n * t / T, e = n * (t + 1) / T;
    kernels::ab2_component(ps_.x.data(), ps_.vx.data(), ps_.vx_prev.data(), dt, b, e);
    kernels::ab2_component(ps_.y.data(), ps_.vy.data(), ps_.vy_prev.data(), dt, b, e);
    kernels::ab2_component(ps_.z.data(), ps_.vz.data(), ps_.vz_prev.data(), dt, b, e);
    kernels::ab2_from_force(ps_.vx.data(), ps_.fx.data(), ps_.ax_prev.data(), inv_m, dt, b, e);
    kernels::ab2_from_force(ps_.vy.data(), ps_.fy.data(), ps_.ay_prev.data(), inv_m, dt, b, e);
    kernels::ab2_from_force(ps_.vz.data(), ps_.fz.data(), ps_.az_prev.data(), inv_m, dt, b, e);
    const std::size_t wb = std::max(b, w_begin);
    if (wb < e) {
      kernels::ab2_from_force(ps_.wx.data(), ps_.tx.data(), ps_.alx_prev.data(), inv_i, dt, wb, e);
      kernels::ab2_from_force(ps_.wy.data(), ps_.ty.data(), ps_.aly_prev.data(), inv_i, dt, wb, e);
      kernels::ab2_from_force(ps_.wz.data(), ps_.tz.data(), ps_.alz_prev.data(), inv_i, dt, wb, e);
    }
  }
}

// SPEC §7: out of the cylinder r < R_out or below z_min, recorded at t(n+1).
void Simulation::remove_grains() {
  const double r2 = derived_.R_out * derived_.R_out, z_min = derived_.z_min;
  const std::size_t b = ps_.n_wall, n = ps_.size();
  const double *x = ps_.x.data(), *y = ps_.y.data(), *z = ps_.z.data();
  const std::uint8_t* alive = ps_.alive.data();
  std::int64_t leaving = 0;
#pragma omp parallel for schedule(static) reduction(+ : leaving)
  for (std::size_t s = b; s < n; ++s)
    leaving += (alive[s] && (x[s] * x[s] + y[s] * y[s] > r2 || z[s] < z_min)) ? 1 : 0;
  if (leaving == 0) return;
  const double t = derived_.t_start + double(step_ + 1) * derived_.contact.dt;
  for (std::size_t s = b; s < n; ++s) {
    if (!(ps_.alive[s] && (x[s] * x[s] + y[s] * y[s] > r2 || z[s] < z_min))) continue;
    ps_.alive[s] = 0;
    removals_.push_back({t, ps_.id[s], {x[s], y[s], z[s]}, {ps_.vx[s], ps_.vy[s], ps_.vz[s]}});
    for (std::uint32_t e = pl_.inc_start[s]; e < pl_.inc_start[s + 1]; ++e) pl_.live[pl_.inc[e] >> 1] = 0;
    --grains_alive_;
  }
}

double Simulation::target_force_z() const {
  double f = 0;
  for (std::uint32_t p : pl_.touching)
    if (pl_.j[p] < ps_.n_wall) f -= pl_.fz[p];  // i is the grain: walls have the larger ids
  return f;
}

double Simulation::kinetic_energy() const {
  double e = 0;
  for (std::size_t s = ps_.n_wall; s < ps_.size(); ++s) {
    if (!ps_.alive[s]) continue;
    e += 0.5 * kMass * (ps_.vx[s] * ps_.vx[s] + ps_.vy[s] * ps_.vy[s] + ps_.vz[s] * ps_.vz[s]) +
         0.5 * kInertia * (ps_.wx[s] * ps_.wx[s] + ps_.wy[s] * ps_.wy[s] + ps_.wz[s] * ps_.wz[s]);
  }
  return e;
}

double Simulation::grain_momentum_z() const {
  double p = 0;
  for (std::size_t s = ps_.n_wall; s < ps_.size(); ++s)
    if (ps_.alive[s]) p += kMass * ps_.vz[s];
  return p;
}

}  // namespace granjet
