// The step loop (DESIGN.md): rebuild, contact kernel into pair-indexed
// buffers, fixed-order gather, target, observer, AB2, removal.
#include "engine/simulation.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <limits>
#include <numeric>
#include <utility>

#include "engine/blowup.hpp"
#include "engine/errors.hpp"
#include "engine/jet.hpp"
#include "kernels/ab2.hpp"
#include "kernels/simd.hpp"

namespace granjet {
namespace {

constexpr double kMass = 1.0;           // m = 1 (SPEC §1)
constexpr double kDiameter = 1.0;       // d = 1
constexpr double kInertia = 0.1;        // I_p = m d^2 / 10 (SPEC §2)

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
  {
    // check_blowup's thresholds, in its own form (squares, r < d - limit).
    const double r_min = kDiameter - blowup_overlap_limit(cfg);
    blowup_r2_min_ = r_min > 0 ? r_min * r_min : -1.0;
    blowup_v2_max_ = kBlowupSpeed * kBlowupSpeed;
  }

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
  for (const auto& r : wall_r0_) wall_x0_.push_back(r[0]), wall_y0_.push_back(r[1]), wall_z0_.push_back(r[2]);
  grains_total_ = grains_alive_ = std::int64_t(gx.size());

  // run.rigid_jet: the built jet starts as one rigid block in the last slots,
  // in release order (z, then id); grains already outside R_out stay active.
  rigid_jet_ = cfg.run.rigid_jet && !initial;
  if (rigid_jet_) {
    const double r2_out = derived.R_out * derived.R_out;
    std::vector<std::uint32_t> active, rigid;
    for (std::size_t g = 0; g < gx.size(); ++g) {
      const double rho2 = gx[g][0] * gx[g][0] + gx[g][1] * gx[g][1];
      (rho2 < r2_out && gx[g][2] > derived.z_min ? rigid : active).push_back(std::uint32_t(g));
    }
    std::stable_sort(rigid.begin(), rigid.end(), [&](std::uint32_t a, std::uint32_t b) {
      return gx[a][2] != gx[b][2] ? gx[a][2] < gx[b][2] : gid[a] < gid[b];
    });
    std::vector<std::uint32_t> order = active;
    order.insert(order.end(), rigid.begin(), rigid.end());
    ps_.permute_grains(order);
    ps_.n_rigid = rigid.size();
  }
  // The same switch parks far outgoing grains in ballistic flight (park_candidates):
  // beyond the target (or the jet) by two cells of the grid, so that no wall
  // particle or rigid grain is ever within reach of a parked one.
  parking_ = cfg.run.rigid_jet;
  park_radius_ = std::max(derived.R_tar, derived.R_jet) + 2.0 * (kDiameter + cfg.neighbour.skin);

  // Bonds in SoA, and each wall's bonds ordered by partner (the order in
  // which a serial loop over the sorted bond list adds them).
  for (const auto& b : target_.bonds) bond_i_.push_back(b[0]), bond_j_.push_back(b[1]);
  bfx_.assign(bond_i_.size(), 0.0), bfy_ = bfx_, bfz_ = bfx_;
  bonds_by_wall_ = std::is_sorted(bond_i_.begin(), bond_i_.end());
  {
    std::vector<std::vector<std::pair<std::uint32_t, std::uint32_t>>> per(n_wall);
    for (std::uint32_t k = 0; k < bond_i_.size(); ++k) {
      per[bond_i_[k]].push_back({bond_j_[k], k << 1});
      per[bond_j_[k]].push_back({bond_i_[k], k << 1 | 1u});
    }
    wall_bond_start_.assign(n_wall + 1, 0);
    for (std::size_t w = 0; w < n_wall; ++w) {
      std::sort(per[w].begin(), per[w].end());
      for (const auto& e : per[w]) wall_bond_.push_back(e.second);
      wall_bond_start_[w + 1] = std::uint32_t(wall_bond_.size());
    }
  }
  if (const char* e = std::getenv("GRANJET_MIN_SLOTS_PER_THREAD")) set_min_slots_per_thread(std::atol(e));
  if (const char* e = std::getenv("GRANJET_PHASE_TIMES")) phase_timing_ = std::atoi(e) != 0;
  rebuild();
  rebuild_known_ = true;
}

void Simulation::restore_counters(std::int64_t step, bool first_step, std::int64_t grains_alive) {
  step_ = step;
  first_step_ = first_step;
  grains_alive_ = grains_alive;
  parked_behind_ = rigid_behind_ = 0;  // the checkpoint's positions are its step's
  parked_skip_until_ = kNoParkedSkip;
  rebuild_known_ = xyz4_valid_ = wall_fz_valid_ = tail_r2_valid_ = force_history_valid_ = false;
}

void Simulation::refresh_xyz4(int threads) {
  const std::int64_t na = std::int64_t(ps_.n_active());
  // Never shrunk: the mirror slots' records follow the slots' (plan_mirrors).
  xyz4_.resize(std::max(xyz4_.size(), 4 * ps_.size()));
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (std::int64_t s = 0; s < na; ++s) kernels::store_xyz4(xyz4_.data() + 4 * s, ps_.x[s], ps_.y[s], ps_.z[s]);
  xyz4_valid_ = true;
  mirrors_valid_ = false;
}

void Simulation::rebuild_incidences() {
  nb_.build_incidences(ps_, pl_);
  ++pairs_epoch_;
  rebuild_known_ = false;
}

void Simulation::release_all_rigid() {
  catch_up_deferred();
  parked_skip_until_ = kNoParkedSkip;
  ps_.n_rigid = 0;
  ps_.n_parked = 0;  // the parked slots are simulated ones again (before the tail's, which join them)
  // Due now, also for a decision taken again from the state (after a
  // mutation): the former parked grains have no pairs until that rebuild.
  park_deadline_ = step_;
  rebuild_pending_ = rebuild_known_ = true;
}

namespace {
constexpr double kRigidMargin = 1e-6;  // d: covers the round-off of every distance bound below
}

// A grain in exact rigid free flight: the state a force-free jet grain keeps
// bitwise (SPEC §6). Before the first step only v and w exist.
bool Simulation::lattice_state(std::size_t s) const {
  const bool now = ps_.vx[s] == 0.0 && ps_.vy[s] == 0.0 && ps_.vz[s] == -1.0 && ps_.wx[s] == 0.0 &&
                   ps_.wy[s] == 0.0 && ps_.wz[s] == 0.0;
  if (first_step_ || !now) return now;
  return ps_.vx_prev[s] == 0.0 && ps_.vy_prev[s] == 0.0 && ps_.vz_prev[s] == -1.0 && ps_.ax_prev[s] == 0.0 &&
         ps_.ay_prev[s] == 0.0 && ps_.az_prev[s] == 0.0 && ps_.alx_prev[s] == 0.0 && ps_.aly_prev[s] == 0.0 &&
         ps_.alz_prev[s] == 0.0;
}

// max x^2 + y^2 over the rigid tail. The tail only loses grains at its front
// and its x, y never change, so the maxima over its last m slots, computed
// once, give it at every rebuild (a pass over ~12,000 rigid grains, twice
// per rebuild, before).
double Simulation::rigid_radius2() {
  const std::size_t n = ps_.size(), nr = ps_.n_rigid;
  if (!tail_r2_valid_ || tail_r2_back_.size() < nr + 1) {
    tail_r2_back_.assign(nr + 1, 0.0);
    for (std::size_t m = 1; m <= nr; ++m) {
      const std::size_t s = n - m;
      tail_r2_back_[m] = std::max(tail_r2_back_[m - 1], ps_.x[s] * ps_.x[s] + ps_.y[s] * ps_.y[s]);
    }
    tail_r2_valid_ = true;
  }
  return tail_r2_back_[nr];
}

// How near a rigid grain a particle may come before the grain must be
// released: d + skin/2, with the margin for the bounds' round-off.
double Simulation::rigid_reach() const { return kDiameter + 0.5 * nb_.skin() + kRigidMargin; }

// The rigid block's front within d of z_min: a rebuild is due, so that its
// grains are released before any could be removed.
bool Simulation::rigid_front_near_floor() const {
  return ps_.n_rigid > 0 && ps_.z[ps_.n_active()] < derived_.z_min + kDiameter + kRigidMargin;
}

// Release rule (at a rebuild). A rigid grain may only ever come near a
// particle that is not itself in rigid free flight (two lattice grains keep
// their distance, (1 + 1e-9) d, exactly as in the full run). So release every
// rigid grain within d + skin/2 of such a particle, conservatively: all rigid
// grains lie at z >= z_rigid_min and rho <= R_rigid, so a particle with
// rho >= R_rigid + reach cannot be within reach, and otherwise the vertical
// gap bounds the distance. The plane z_min counts as such a particle (rigid
// grains are released before they could be removed).
void Simulation::release_rigid(int threads) {
  const std::int64_t na = std::int64_t(ps_.n_active());
  const double reach = rigid_reach();
  const double rho_lim = std::sqrt(rigid_radius2()) + reach;
  double z_top = derived_.z_min;  // a maximum: the same whatever the threads' ranges
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1) reduction(max : z_top)
  for (std::int64_t s = 0; s < na; ++s) {
    if (!ps_.alive[s] || ps_.x[s] * ps_.x[s] + ps_.y[s] * ps_.y[s] >= rho_lim * rho_lim) continue;
    if (ps_.z[s] > z_top && !lattice_state(std::size_t(s))) z_top = ps_.z[s];
  }
  const double z_lim = z_top + reach;
  std::size_t k = 0;
  while (k < ps_.n_rigid && ps_.z[na + k] < z_lim) ++k;  // the tail is in ascending z
  ps_.n_rigid -= k;
}

// After a rebuild (x_ref = x): each active slot's allowed displacement
// relative to the rigid block before a rebuild is due. g is a lower bound on
// its distance to every rigid grain; a lattice grain closer than reach is
// flagged (< 0): due as soon as it leaves rigid free flight, which it does one
// step before its position can (AB2 moves x with the previous velocities).
void Simulation::set_rigid_slack(int threads) {
  if (ps_.n_rigid == 0) return;
  const std::size_t na = ps_.n_active();
  const double reach = rigid_reach();
  const double r_rigid = std::sqrt(rigid_radius2()), z_rigid = ps_.z[na];
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (std::size_t s = 0; s < na; ++s) {
    const double g = std::max(z_rigid - ps_.z[s], std::sqrt(ps_.x[s] * ps_.x[s] + ps_.y[s] * ps_.y[s]) - r_rigid);
    const double slack = g - kDiameter - kRigidMargin;
    ps_.rigid_slack[s] = (g < reach && lattice_state(s)) ? -1.0 : std::max(slack, 0.0);
  }
}

// Far grains in ballistic flight (run.rigid_jet). A grain beyond
// park_radius_ that moves outward (so its straight path stays beyond it) and
// is in the state that free flight leaves (v_prev = v, a_prev = alpha_prev =
// +0, no -0 in v or w: then AB2 without a force moves it by the free-flight
// increment alone and keeps every other bit, kernels::ab2_free_slot) is a
// candidate; the rebuild's pair search then parks the candidates it finds no
// reason to return (Neighbours::settle_parked): out of the pair list, they
// take that increment and the end-of-step checks only. The state, not the
// force history, decides, so a resumed run parks what an uninterrupted one does.
bool Simulation::free_flight_state(std::size_t s) const {
  auto same = [](double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; };
  auto not_minus_zero = [](double a) { return !(a == 0.0 && std::signbit(a)); };
  return same(ps_.vx_prev[s], ps_.vx[s]) && same(ps_.vy_prev[s], ps_.vy[s]) && same(ps_.vz_prev[s], ps_.vz[s]) &&
         same(ps_.ax_prev[s], 0.0) && same(ps_.ay_prev[s], 0.0) && same(ps_.az_prev[s], 0.0) &&
         same(ps_.alx_prev[s], 0.0) && same(ps_.aly_prev[s], 0.0) && same(ps_.alz_prev[s], 0.0) &&
         not_minus_zero(ps_.vx[s]) && not_minus_zero(ps_.vy[s]) && not_minus_zero(ps_.vz[s]) &&
         not_minus_zero(ps_.wx[s]) && not_minus_zero(ps_.wy[s]) && not_minus_zero(ps_.wz[s]);
}

const std::uint8_t* Simulation::park_candidates(int threads) {
  const std::int64_t na = std::int64_t(ps_.n_active());
  const double r2_park = park_radius_ * park_radius_;
  park_.resize(std::size_t(na));
  if (first_step_) return nullptr;  // before the first step only v and w exist
  bool any = false;
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1) reduction(|| : any)
  for (std::int64_t s = 0; s < na; ++s) {
    const double x = ps_.x[s], y = ps_.y[s];
    const bool candidate = std::size_t(s) >= ps_.n_wall && ps_.alive[s] && x * x + y * y > r2_park &&
                           x * ps_.vx[s] + y * ps_.vy[s] > 0.0 && free_flight_state(std::size_t(s));
    park_[std::size_t(s)] = candidate;
    any = any || candidate;
  }
  return any ? park_.data() : nullptr;
}

// u: the centre of the box of the active slots' velocities, a cheap stand-in
// for the centre of their smallest enclosing ball (0.77 against 0.70 u0 in
// the t = 100 state, where the fastest slot moves at 1.04 u0 in the lab).
// Min and max are exact in any order, so u does not depend on the threads.
void Simulation::set_reference_drift(int threads) {
  const std::int64_t na = std::int64_t(ps_.n_active());
  constexpr double inf = std::numeric_limits<double>::infinity();
  double lx = inf, ly = inf, lz = inf, hx = -inf, hy = -inf, hz = -inf;
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1) \
    reduction(min : lx, ly, lz) reduction(max : hx, hy, hz)
  for (std::int64_t s = 0; s < na; ++s) {
    if (!ps_.alive[s]) continue;
    lx = std::min(lx, ps_.vx[s]), ly = std::min(ly, ps_.vy[s]), lz = std::min(lz, ps_.vz[s]);
    hx = std::max(hx, ps_.vx[s]), hy = std::max(hy, ps_.vy[s]), hz = std::max(hz, ps_.vz[s]);
  }
  const double lo[3] = {lx, ly, lz}, hi[3] = {hx, hy, hz};
  // No live slot (or a non-finite velocity, which the blow-up check reports): the lab frame.
  for (int k = 0; k < 3; ++k)
    drift_.u[k] = std::isfinite(lo[k] + hi[k]) && !lab_frame_rebuilds_ ? 0.5 * (lo[k] + hi[k]) : 0.0;
  drift_.step = step_;
}

std::array<double, 3> Simulation::drift_offset(std::int64_t step) const {
  const double t = double(step - drift_.step) * derived_.contact.dt;
  return {drift_.u[0] * t, drift_.u[1] * t, drift_.u[2] * t};
}

namespace {
// parked_window's margin (d) and its longest window (steps). After k free
// steps a coordinate of magnitude below 64 d is off its straight path
// p_ref + k delta by at most k 2^-53 64 d (one rounding per add): < 1e-8 d
// for k < 2^20, and the checks' own arithmetic errs by ~1e-13 d.
constexpr double kParkedWindowMargin = 1e-6;
constexpr std::int64_t kParkedWindowMax = std::int64_t(1) << 20;
}  // namespace

// The window of the parked slots' deferred drift, at a rebuild (x_ref = x,
// drift_.step = step_). For each parked slot, K_s: the steps k < K_s after
// which none of its end-of-step checks can fire, each check taken against
// its straight path p_ref + k delta (delta its free-flight increment) and
// held kParkedWindowMargin inside its bound. The checks are
// end_of_step_checks': the removal bounds (rho > R_out, z < z_min), the
// rebuild criterion (|k delta - u k dt| > skin/2, u the ReferenceDrift) and
// the rigid slack (|k (delta - delta_rigid z)| > slack; a negative slack
// fires at once: a parked grain is never in the lattice state). The window
// H is the K_s of about the 64th part of them that would end it first
// (grains about to cross R_out, at any time a few): those, K_s < H, are
// parked_near_ and take every step; the others wait until step_ + H - 1.
// Returns H (0: no window).
std::int64_t Simulation::parked_window() {
  const std::size_t na = ps_.n_active(), c0 = na - ps_.n_parked;
  const double dt = derived_.contact.dt, e = kParkedWindowMargin;
  const double r_out = derived_.R_out - e, z_low = derived_.z_min + e, lim = 0.5 * nb_.skin() - e;
  const bool rigid = ps_.n_rigid > 0;
  const double d_rigid = kernels::ab2_drift_delta(-1.0, dt), c1 = 1.5 * dt, c0dt = 0.5 * dt;
  if (parked_k_.capacity() < ps_.size()) {  // a bound of the state's: later rebuilds allocate nothing
    parked_k_.reserve(ps_.size()), parked_k_sorted_.reserve(ps_.size()), parked_near_.reserve(ps_.size());
    parked_near_x_.reserve(3 * ps_.size());
  }
  parked_k_.resize(na - c0);
  // K_s of W slots from s on (in SIMD: ~1,800 slots at every rebuild).
  auto window = [&](auto lanes, std::size_t s) {
    using T = decltype(lanes);
    using kernels::blend, kernels::load, kernels::sqrt_;
    const T inf(HUGE_VAL), zero(0.0);
    auto min = [](const T& a, const T& b) { return blend(a < b, a, b); };
    // The first k > 0 at which |k w| reaches b (b <= 0: at once).
    auto linear = [&](const T& b, const T& w2) { return blend(b <= zero, zero, blend(w2 > zero, b / sqrt_(w2), inf)); };
    const T x = load<T>(ps_.x.data() + s), y = load<T>(ps_.y.data() + s), z = load<T>(ps_.z.data() + s);
    auto delta = [&](const StaggeredArray& v) { const T r = load<T>(v.data() + s); return kernels::ab2_bracket<T>(r, r, c1, c0dt); };
    const T dx = delta(ps_.vx), dy = delta(ps_.vy), dz = delta(ps_.vz);
    // |rho + k delta_rho| reaches r_out: the positive root of a k^2 + b k + c
    // (c < 0: the roots have opposite signs), without cancellation.
    const T a = dx * dx + dy * dy, b = T(2.0) * (x * dx + y * dy), c = x * x + y * y - T(r_out * r_out);
    const T root = sqrt_(b * b - T(4.0) * a * c);
    const T q = T(-0.5) * (b + blend(b < zero, -root, root));
    const T big = blend(q / a > c / q, q / a, c / q);
    T k = blend(c >= zero, zero, blend(a > zero, big, inf));
    k = blend(z > T(z_low), blend(dz < zero, min(k, (z - T(z_low)) / -dz), k), zero);
    const T wx = dx - T(drift_.u[0] * dt), wy = dy - T(drift_.u[1] * dt), wz = dz - T(drift_.u[2] * dt);
    k = min(k, linear(T(lim), wx * wx + wy * wy + wz * wz));
    if (rigid) {
      const T slack = load<T>(ps_.rigid_slack.data() + s), qz = dz - T(d_rigid);
      k = blend(slack < zero, zero, min(k, linear(slack - T(e), dx * dx + dy * dy + qz * qz)));
    }
    // A non-finite state (the blow-up checks' business): no window.
    const T probe = (x + y + z + dx + dy + dz) * zero;
    kernels::store<T>(parked_k_.data() + (s - c0), blend(probe == zero, min(k, T(double(kParkedWindowMax))), zero));
  };
  std::size_t s = c0;
  if constexpr (kernels::kSimdWidth > 1)
    for (; s + kernels::kSimdWidth <= na; s += kernels::kSimdWidth) window(kernels::BatchD(0.0), s);
  for (; s < na; ++s) window(0.0, s);
  for (std::size_t t = c0; t < na; ++t)
    if (!ps_.alive[t]) parked_k_[t - c0] = HUGE_VAL;  // no check reads a dead slot
  parked_k_sorted_.assign(parked_k_.begin(), parked_k_.end());
  const std::size_t m = parked_k_sorted_.size() / 64;
  std::nth_element(parked_k_sorted_.begin(), parked_k_sorted_.begin() + std::ptrdiff_t(m), parked_k_sorted_.end());
  const double h = std::floor(std::min(parked_k_sorted_[m], double(kParkedWindowMax)));
  parked_near_.clear();
  for (std::size_t s = c0; s < na; ++s)
    if (parked_k_[s - c0] < h) parked_near_.push_back(std::uint32_t(s));
  return std::int64_t(h);
}

// The deferred drifts (parked_behind_, rigid_behind_), applied in registers
// (kernels::ab2_drift_n: the same adds as the steps, so the same bits on
// every kernel path).
void Simulation::catch_up_deferred() const {
  if (parked_behind_ == 0 && rigid_behind_ == 0) return;
  auto& ps = const_cast<ParticleStore&>(ps_);  // logically const: see parked_behind_
  const std::size_t na = ps.n_active(), c0 = na - ps.n_parked;
  const double dt = derived_.contact.dt;
  if (rigid_behind_ > 0 && na + 1 < ps.size())
    kernels::ab2_drift_n(ps.z.data(), nullptr, -1.0, dt, na + 1, ps.size(), rigid_behind_);
  rigid_behind_ = 0;
  if (parked_behind_ == 0) return;
  // The near slots took every step: all slots advanced, then theirs put back.
  auto& kept = parked_near_x_;
  kept.clear();
  for (const std::uint32_t s : parked_near_) kept.insert(kept.end(), {ps.x[s], ps.y[s], ps.z[s]});
  kernels::Ab2Slots fields{};
  fields.x = ps.x.data(), fields.y = ps.y.data(), fields.z = ps.z.data();
  fields.vx = ps.vx.data(), fields.vy = ps.vy.data(), fields.vz = ps.vz.data();
  kernels::ab2_free_slots_n(fields, dt, c0, na, parked_behind_);
  for (std::size_t k = 0; k < parked_near_.size(); ++k) {
    const std::uint32_t s = parked_near_[k];
    ps.x[s] = kept[3 * k], ps.y[s] = kept[3 * k + 1], ps.z[s] = kept[3 * k + 2];
  }
  auto& xyz4 = const_cast<kernels::AlignedVector<double>&>(xyz4_);
  if (xyz4.size() >= 4 * na)
    for (std::size_t s = c0; s < na; ++s) kernels::store_xyz4(xyz4.data() + 4 * s, ps.x[s], ps.y[s], ps.z[s]);
  parked_behind_ = 0;
}

void Simulation::rebuild() {
  catch_up_deferred();
  // As many threads as a step takes (the release adds active slots).
  if (rigid_jet_ && ps_.n_rigid > 0) release_rigid(step_threads());
  const int T = step_threads();
  Neighbours::Parking park;
  park.candidates = parking_ ? park_candidates(T) : nullptr;
  park.dt = derived_.contact.dt;
  park.d_min = kDiameter + kRigidMargin;
  park.front_radius = park_radius_ + kDiameter + nb_.skin();
  nb_.rebuild(ps_, pl_, T, &park);
  park_deadline_ = park.steps_apart < std::numeric_limits<std::int64_t>::max() ? step_ + park.steps_apart
                                                                                 : std::numeric_limits<std::int64_t>::max();
  set_reference_drift(T);
  set_rigid_slack(T);
  refresh_xyz4(T);
  parked_skip_until_ = ps_.n_parked > 0 && deferred_drift_ ? step_ + parked_window() - 1 : kNoParkedSkip;
  if (parked_skip_until_ <= step_) parked_near_.clear();  // no window: the parked slots take every step
  ++pairs_epoch_;
  rebuild_pending_ = false;
  split_threads_ = 0;  // plan the thread ranges again for the new lists
  force_history_valid_ = false;  // the slots were permuted
}

// Thread ranges of a step (the results do not depend on them). Each thread
// integrates a slot range and computes the pairs anchored in a slot range
// (anchor = the larger slot, the grain's), so that the positions a thread's
// contact pass reads are mostly those its own AB2 pass wrote, in its own
// cache. The two phases are separated by barriers, so each gets its own cut:
// the contact phase balances an estimate per candidate pair (the touch test),
// per pair with contact history (the kernel) and per wall particle (bonds,
// pre-check); the gather + AB2 phase one per slot, per wall (tether, bond
// sums) and per incidence with history (the gather). Each estimate is then
// scaled by what each thread measurably took per unit of it since the last
// plan: the model's errors (walls and the densest flow sit in the low slots)
// and a vCPU slowed by the host's other tenants both show up there, and a
// fixed model left one thread waiting ~15 us per step at the barrier.
void Simulation::plan_splits(int T) {
  constexpr double kSlot = 5, kWallA = 6, kInc = 3, kWallC = 6, kPair = 2.2, kTouch = 25;
  // The simulated slots (the parked ones go to the last thread: run_step).
  const std::size_t na = ps_.n_simulated(), np = pl_.size(), nw = std::min(ps_.n_wall, na);
  const std::size_t nT = std::size_t(T);
  if (T == 1) {  // one range: nothing to balance, no pass over the pairs (~2% of a 1-thread rebuild)
    split_anchor_.assign({0, na}), split_slots_.assign({0, na}), split_pairs_.assign({0, np});
    split_bonds_.assign({0, bond_i_.size()});
    for (auto& sc : scratch_) sc.meas_c = sc.meas_a = 0, sc.meas_n = 0;
    split_threads_ = 1;
    plan_mirrors(1);
    return;
  }
  // The measured seconds per unit of estimate since the last plan, relative
  // to the threads' mean, smoothed over plans (a plan lasts ~60 steps).
  if (rate_threads_ != T) {
    rate_c_.assign(nT, 1.0), rate_a_.assign(nT, 1.0);
    planned_c_.assign(nT, 0.0), planned_a_.assign(nT, 0.0);
    rate_threads_ = T;
  } else if (T > 1) {
    auto update = [&](std::vector<double>& rate, const std::vector<double>& planned, auto seconds) {
      auto measured = [&](std::size_t t) { return seconds(scratch_[t]) / (double(scratch_[t].meas_n) * planned[t]); };
      double mean = 0;
      for (std::size_t t = 0; t < nT; ++t) {
        const double r = scratch_[t].meas_n > 0 && planned[t] > 0 ? measured(t) : 0.0;
        if (!(r > 0 && std::isfinite(r))) return;  // nothing measured
        mean += r / double(T);
      }
      for (std::size_t t = 0; t < nT; ++t) rate[t] = std::clamp(0.5 * rate[t] + 0.5 * measured(t) / mean, 0.25, 4.0);
    };
    update(rate_c_, planned_c_, [](const ThreadScratch& sc) { return sc.meas_c; });
    update(rate_a_, planned_a_, [](const ThreadScratch& sc) { return sc.meas_a; });
  }
  for (std::size_t t = 0; t < nT; ++t) scratch_[t].meas_c = scratch_[t].meas_a = 0, scratch_[t].meas_n = 0;

  cost_c_.assign(na, 0.0);
  cost_a_.assign(na, kSlot);
  for (std::size_t s = 0; s < nw; ++s) cost_c_[s] += kWallC, cost_a_[s] += kWallA;
  anchored_.assign(na, 0);
  for (std::size_t p = 0; p < np; ++p) {
    const std::uint32_t anchor = pair_anchor(pl_.i[p], pl_.j[p]);
    cost_c_[anchor] += kPair + (pl_.touch[p] ? kTouch : 0.0);
    ++anchored_[anchor];
    if (pl_.touch[p]) cost_a_[pl_.i[p]] += kInc, cost_a_[pl_.j[p]] += kInc;
  }
  // Cut `cost` so that thread t's share times rate[t] is the same for all.
  auto cut = [&](const std::vector<double>& cost, const std::vector<double>& rate, std::vector<std::size_t>& out,
                 std::vector<double>& planned) {
    double total = 0, inv = 0;
    for (std::size_t s = 0; s < na; ++s) total += cost[s];
    for (std::size_t t = 0; t < nT; ++t) inv += 1.0 / rate[t];
    out.assign(nT + 1, na);
    out[0] = 0;
    double run = 0, goal = 0;
    std::size_t s = 0;
    for (std::size_t b = 1; b < nT; ++b) {
      goal += total / (rate[b - 1] * inv);
      while (s < na && run + cost[s] <= goal) run += cost[s++];
      out[b] = s;
    }
    for (std::size_t t = 0; t < nT; ++t) {
      planned[t] = 0;
      for (std::size_t k = out[t]; k < out[t + 1]; ++k) planned[t] += cost[k];
    }
  };
  cut(cost_c_, rate_c_, split_anchor_, planned_c_);
  cut(cost_a_, rate_a_, split_slots_, planned_a_);
  if (T == 2 && test_cut_c_ >= 0) split_anchor_[1] = std::min(na, std::size_t(test_cut_c_ * double(na)));
  if (T == 2 && test_cut_a_ >= 0) split_slots_[1] = std::min(na, std::size_t(test_cut_a_ * double(na)));
  // Pairs [split_pairs_[b], split_pairs_[b+1]) go to thread b: exactly those
  // anchored in its contact range, since the list is in anchor order
  // (Neighbours::build_pairs).
  split_pairs_.assign(nT + 1, np);
  split_pairs_[0] = 0;
  for (std::size_t b = 1; b < nT; ++b)
    split_pairs_[b] = std::accumulate(anchored_.begin(), anchored_.begin() + std::ptrdiff_t(split_anchor_[b]), std::size_t(0));
  // Each thread's walls in the contact phase: their bonds (bond_i_
  // ascending: those listed under them) and their pre-checks.
  split_bonds_.assign(nT + 1, bond_i_.size());
  split_bonds_[0] = 0;
  for (std::size_t b = 1; b < nT; ++b) {
    const std::size_t w = std::min(split_anchor_[b], nw);
    split_bonds_[b] =
        bonds_by_wall_ ? std::size_t(std::lower_bound(bond_i_.begin(), bond_i_.end(), std::uint32_t(w)) - bond_i_.begin())
                       : bond_i_.size() * b / nT;
  }
  split_threads_ = T;
  plan_mirrors(T);
}

// Mirror slots. On 2 threads the contact pass of one reads the slots of ~1,000
// pairs whose other end the other thread integrates (~8% of the pairs; ~400
// slots spread over its whole range, in Morton order). Read in place, each of
// those slots' lines (6 arrays and the packed positions) goes back and forth
// between the cores at every step: the owner writes it, the reader pulls it,
// and the owner's next write has to take it back. At ~200 ns a transfer (a
// host phase where a line's round trip between the two vCPUs took ~400 ns)
// that cost ~24 us per step in perf/micro/mirror_slots.cpp, against ~5 us
// when the owner copies those slots to contiguous mirrors after its AB2 pass
// and the reader reads the copies (perf/STEP.md, fifteenth session). The
// copies are the same bits, so the contact pass computes the same forces.
void Simulation::plan_mirrors(int T) {
  mirror_slot_.clear();
  mirror_epoch_ = pairs_epoch_;
  mirrors_valid_ = false;
  if (T < 2) return;
  const std::size_t ns = ps_.n_simulated(), np = pl_.size(), nT = std::size_t(T);
  owner_.resize(ns);
  for (std::size_t t = 0; t < nT; ++t)
    std::fill(owner_.begin() + std::ptrdiff_t(split_slots_[t]), owner_.begin() + std::ptrdiff_t(split_slots_[t + 1]),
              std::uint8_t(t));
  mirror_of_.assign(ns, 0);
  mirror_slot_.reserve(ns);  // the bound (below), not the count, sets the capacity
  const std::uint32_t *pi = pl_.i.data(), *pj = pl_.j.data();
  for (std::size_t t = 0; t < nT; ++t)
    for (std::size_t p = split_pairs_[t]; p < split_pairs_[t + 1]; ++p) {
      if (owner_[pi[p]] != t) mirror_of_[pi[p]] = 1;
      if (owner_[pj[p]] != t) mirror_of_[pj[p]] = 1;
    }
  for (std::size_t s = 0; s < ns; ++s)
    if (mirror_of_[s]) {
      mirror_slot_.push_back(std::uint32_t(s));
      mirror_of_[s] = std::uint32_t(mirror_slot_.size());  // its mirror + 1
    }
  mirror_begin_.assign(nT + 1, mirror_slot_.size());
  for (std::size_t t = 0; t < nT; ++t)
    mirror_begin_[t] = std::size_t(std::lower_bound(mirror_slot_.begin(), mirror_slot_.end(), split_slots_[t]) -
                                   mirror_slot_.begin());
  // Room for as many mirrors as there are slots, their bound: how many there
  // are follows the cut, which follows measured times, and a warm run must
  // not allocate (tests/engine/allocation_test.cpp).
  const std::size_t base = ps_.mirror_base();
  ps_.reserve_mirror_slots(ns);
  if (xyz4_.size() < 4 * (base + ns)) xyz4_.resize(4 * (base + ns));
  mirror_i_.resize(np), mirror_j_.resize(np);
  for (std::size_t t = 0; t < nT; ++t)
    for (std::size_t p = split_pairs_[t]; p < split_pairs_[t + 1]; ++p) {
      const std::uint32_t i = pi[p], j = pj[p];
      mirror_i_[p] = owner_[i] != t ? std::uint32_t(base + mirror_of_[i] - 1) : i;
      mirror_j_[p] = owner_[j] != t ? std::uint32_t(base + mirror_of_[j] - 1) : j;
    }
}

// The mirrors [begin, end) take their slots' kernel inputs: the packed
// position, the velocity and the spin.
void Simulation::fill_mirrors(std::size_t begin, std::size_t end) {
  const std::size_t base = ps_.mirror_base();
  double* const fields[] = {ps_.vx.data(), ps_.vy.data(), ps_.vz.data(), ps_.wx.data(), ps_.wy.data(), ps_.wz.data()};
  for (double* a : fields)
    for (std::size_t k = begin; k < end; ++k) a[base + k] = a[mirror_slot_[k]];
  double* xyz4 = xyz4_.data();
  for (std::size_t k = begin; k < end; ++k)
    std::memcpy(xyz4 + 4 * (base + k), xyz4 + 4 * std::size_t(mirror_slot_[k]), 4 * sizeof(double));
}

// The rebuild decision of the end of a step, from the state alone (after a
// restore or a mutation); the step computes the same inside its AB2 pass.
bool Simulation::rebuild_due_serial() const {
  catch_up_deferred();
  const std::size_t na = ps_.n_active();
  const double lim2 = 0.25 * nb_.skin() * nb_.skin();
  const bool rigid = ps_.n_rigid > 0;
  const double dz_rigid = rigid ? ps_.z[na] - ps_.z_ref[na] : 0.0;
  if (rigid_front_near_floor() || step_ >= park_deadline_) return true;
  const auto c = drift_offset(step_);
  for (std::size_t s = 0; s < na; ++s) {
    if (!ps_.alive[s]) continue;
    const double dx = ps_.x[s] - ps_.x_ref[s], dy = ps_.y[s] - ps_.y_ref[s], dz = ps_.z[s] - ps_.z_ref[s];
    const double ex = dx - c[0], ey = dy - c[1], ez = dz - c[2];
    if (ex * ex + ey * ey + ez * ez > lim2) return true;
    if (!rigid) continue;
    const double slack = ps_.rigid_slack[s], dzr = dz - dz_rigid;
    if (slack >= 0.0 ? dx * dx + dy * dy + dzr * dzr > slack * slack : !lattice_state(s)) return true;
  }
  return false;
}

void Simulation::step() {
  if (!rebuild_known_) rebuild_pending_ = rebuild_due_serial();
  if (rebuild_pending_) {
    const double t0 = phase_timing_ ? omp_get_wtime() : 0.0;
    rebuild();
    if (phase_timing_) {
      if (phases_.empty()) phases_.resize(1);
      phases_[0].rebuild += omp_get_wtime() - t0;
    }
  }
  switch (kernel_) {
#if defined(__AVX512F__)
    case KernelPath::Avx512: run_step<xsimd::batch<double, xsimd::avx512f>>(); break;
#endif
#if defined(__AVX2__)
    case KernelPath::Avx2: run_step<xsimd::batch<double, xsimd::avx2>>(); break;
#endif
    default: run_step<double>();
  }
  std::int64_t leaving = 0;
  bool due = false;
  for (const auto& sc : scratch_) leaving += sc.leaving, due = due || sc.moved;
  if (leaving > 0) remove_grains();
  rebuild_pending_ = due || rigid_front_near_floor() || step_ + 1 >= park_deadline_;
  rebuild_known_ = true;
  first_step_ = false;
  ++step_;
}

// Threads only where they pay: below ~1,000 active slots per thread the
// fork, join and barrier (~5 us at 2 cores, MACHINE.md) cost more than the
// work they split. 2,500 until the fifth session; 1,000 made the impact
// window t = 20..70 7% faster on 2 threads (perf/STEP.md). The results do
// not depend on the thread count.
int Simulation::threads_for_work() const {
  return std::max(1, std::min(omp_get_max_threads(), int(ps_.n_active() / min_slots_per_thread_)));
}

int Simulation::step_threads() const { return std::min(threads_for_work(), thread_limit_); }

// One step in one parallel region (MACHINE.md: a barrier costs ~30,000 grains
// of work at 2 cores): contacts and bonds over pair ranges | barrier | gather
// over slot ranges | [barrier, observer on the master thread, barrier] | AB2
// with the removal and rebuild checks over the same slot ranges.
template <class B>
void Simulation::run_step() {
  const int T = step_threads();
  if (scratch_.size() < std::size_t(T)) scratch_.resize(std::size_t(T));  // grows once; entries past T idle
  if (phase_timing_ && phases_.size() < std::size_t(T)) phases_.resize(std::size_t(T));
  const bool timing = phase_timing_;
  const std::size_t words = (2 * pl_.size() + 63) / 64;
  for (auto& sc : scratch_) {
    sc.bits.resize(words);
    // Room for any split: the thread ranges follow measured times, so a
    // thread's share is not reproducible, but these bounds are.
    if (sc.touching.capacity() < pl_.size()) sc.touching.reserve(pl_.size()), sc.wall_fz.reserve(pl_.size());
    if (sc.leaving_slots.capacity() < ps_.n_active()) sc.leaving_slots.reserve(ps_.n_active());
    sc.leaving = 0;
    sc.leaving_slots.clear();
    sc.moved = false;
    sc.suspect = false;
  }
  std::exception_ptr failure;
  wall_fz_valid_ = true;  // the threads' lists, once the contact pass below has run
  const bool planned = observer_ && (!observe_when_ || observe_when_(global_step()));
  // The rigid block's drift since the rebuild after this step (its z are
  // advanced after the AB2 pass, by this increment).
  const std::size_t na0 = ps_.n_active();
  const double dz_rigid =
      ps_.n_rigid > 0 ? (ps_.z[na0] + kernels::ab2_drift_delta(-1.0, derived_.contact.dt)) - ps_.z_ref[na0] : 0.0;
  bool observed = false;
  // Planned at a rebuild; again whenever the lists changed under it (a restore, a test's mutation).
  if (split_threads_ != T || split_slots_.back() != ps_.n_simulated() || split_pairs_.back() != pl_.size() ||
      mirror_epoch_ != pairs_epoch_)
    plan_splits(T);
  // Within the window the parked slots wait (parked_skip_until_); past it
  // they catch up and take every step again.
  const bool skip_parked = step_ < parked_skip_until_ && ps_.n_parked > 0;
  if (!skip_parked && parked_behind_ > 0) catch_up_deferred();
  if (!xyz4_valid_) refresh_xyz4();
  if (!mirrors_valid_) fill_mirrors(0, mirror_slot_.size());
  if (!force_history_valid_ || force_history_.size() != ps_.n_active()) {
    force_history_.assign(ps_.n_active(), kernels::kForceUnknown);
    force_history_valid_ = true;
  }
  auto body = [&]() {
    const std::size_t t = std::size_t(omp_get_thread_num()), nt = std::size_t(omp_get_num_threads());
    if (t == 0) threads_in_step_ = nt;
    ThreadScratch& sc = scratch_[t];
    const std::size_t np = pl_.size(), nbond = bond_i_.size(), na = ps_.n_active(), nr = ps_.n_rigid;
    const std::size_t ns = ps_.n_simulated();
    // The splits assume T threads; with fewer, the plain even split.
    const bool planned_split = nt == std::size_t(T);
    const std::size_t sb = planned_split ? split_slots_[t] : ns * t / nt;
    const std::size_t se = planned_split ? split_slots_[t + 1] : ns * (t + 1) / nt;
    // The parked slots go to the last thread, whose range they continue (a
    // cut inside them cost both cores their shared lines; the plan's measured
    // rates move slots away from that thread to make up for them).
    const std::size_t pb = t + 1 == nt ? ns : na, pe = na;
    const std::size_t nw = std::min(ps_.n_wall, ns);
    const bool clock = timing || (planned_split && nt > 1);  // plan_splits' feedback
    const double a0 = clock ? omp_get_wtime() : 0.0;
    // The planned team reads the other threads' slots through their mirrors.
    const bool mirrored = planned_split && nt > 1;
    if (planned_split) {
      contact_pass<B>(sc, split_pairs_[t], split_pairs_[t + 1], mirrored ? mirror_i_.data() : pl_.i.data(),
                      mirrored ? mirror_j_.data() : pl_.j.data());
      bond_pass<B>(split_bonds_[t], split_bonds_[t + 1]);
      wall_precheck<B>(sc, std::min(split_anchor_[t], nw), std::min(split_anchor_[t + 1], nw));
    } else {
      contact_pass<B>(sc, np * t / nt, np * (t + 1) / nt, pl_.i.data(), pl_.j.data());
      bond_pass<B>(nbond * t / nt, nbond * (t + 1) / nt);
      wall_precheck<B>(sc, ps_.n_wall * t / nt, ps_.n_wall * (t + 1) / nt);
    }
    const double a1 = clock ? omp_get_wtime() : 0.0;
    if (nt > 1) step_barrier_.wait(unsigned(nt));  // not an OpenMP barrier: engine/spin_barrier.hpp
    const double a2 = clock ? omp_get_wtime() : 0.0;
    bool suspect = false;
    for (std::size_t k = 0; k < nt; ++k) suspect = suspect || scratch_[k].suspect;
    const bool observe = bool(observer_) && (planned || suspect);
    if (first_step_) first_step_history(na + nr * t / nt, na + nr * (t + 1) / nt, store_forces(na + nr * t / nt));
    if (observe) {
      gather<B>(sb, se, nt, store_forces(sb));
      if (nt > 1) step_barrier_.wait(unsigned(nt));
#pragma omp master
      {
        observed = true;
        suspect_ = suspect;
        collect_touching(nt);
        try {
          observer_(*this);
        } catch (...) {
          failure = std::current_exception();
        }
      }
      if (nt > 1) step_barrier_.wait(unsigned(nt));
      if (!failure) integrate<B>(sc, sb, se, dz_rigid, store_forces(sb)), integrate_parked<B>(sc, pb, pe, dz_rigid, skip_parked);
      if (mirrored && !failure) fill_mirrors(mirror_begin_[t], mirror_begin_[t + 1]);
    } else {
      // Gather and AB2 chunk by chunk, the forces in a buffer that stays in
      // L1 (no one reads them after AB2 at a step without an observer).
      constexpr std::size_t kChunk = 256;
      sc.force.resize(6 * kChunk);
      double* buf = sc.force.data();
      const SlotForces f{buf, buf + kChunk, buf + 2 * kChunk, buf + 3 * kChunk, buf + 4 * kChunk, buf + 5 * kChunk};
      for (std::size_t cb = sb; cb < se; cb += kChunk) {
        const std::size_t ce = std::min(se, cb + kChunk);
        gather<B>(cb, ce, nt, f);
        integrate<B>(sc, cb, ce, dz_rigid, f);
      }
      integrate_parked<B>(sc, pb, pe, dz_rigid, skip_parked);
      // This thread's slots that the others read, for the next step (its
      // AB2 pass and checks have written them).
      if (mirrored) fill_mirrors(mirror_begin_[t], mirror_begin_[t + 1]);
      if (clock && !first_step_) sc.meas_c += a1 - a0, sc.meas_a += omp_get_wtime() - a2, ++sc.meas_n;
    }
    if (timing) {
      PhaseTimes& ph = phases_[t];
      ph.contacts += a1 - a0, ph.barrier += a2 - a1, ph.integrate += omp_get_wtime() - a2;
      ph.pairs += double(planned_split ? split_pairs_[t + 1] - split_pairs_[t] : np * (t + 1) / nt - np * t / nt);
      ph.touching += double(sc.touching.size()), ph.slots += double(se - sb), ++ph.steps;
    }
    // The rigid block's front drifts at every step (dz_rigid and the
    // front's tests read it); the rest of the tail's drift is deferred.
    if (!failure && nr > 0 && t == 0) kernels::ab2_drift<double>(ps_.z.data(), -1.0, derived_.contact.dt, na, na + 1);
  };
  if (T > 1 || omp_in_parallel()) {
#pragma omp parallel num_threads(T)
    body();
  } else {
    // One thread: no team at all. A team of one still makes libgomp wake
    // its barrier's futex at the region's barriers and at its end, ~2
    // system calls per step (~3% of a 1-thread run on this VM, strace -c);
    // the barriers in body() find no team and return at once.
    body();
  }
  // Without the planned team no thread refreshed its mirrors.
  mirrors_valid_ = mirror_slot_.empty() || (threads_in_step_ == std::size_t(T) && !failure);
  if (failure) std::rethrow_exception(failure);
  if (skip_parked) ++parked_behind_, ++parked_steps_deferred_;
  if (ps_.n_rigid > 1) ++rigid_behind_;
  if (!observed) {
    suspect_ = false;
    collect_touching(threads_in_step_);
  }
}

// The step's touching pairs, ascending: the threads' lists in thread order.
void Simulation::collect_touching(std::size_t nt) {
  std::size_t total = 0;
  for (std::size_t k = 0; k < nt; ++k) total += scratch_[k].touching.size();
  pl_.touching.resize(total);
  std::size_t o = 0;
  for (std::size_t k = 0; k < nt; ++k) {
    const auto& tl = scratch_[k].touching;
    std::copy(tl.begin(), tl.end(), pl_.touching.begin() + std::ptrdiff_t(o));
    o += tl.size();
  }
}

// The blow-up pre-check of the wall particles (check_blowup's wall test).
// In SIMD lanes: |a| <= DBL_MAX is isfinite(a) (false for NaN and inf).
template <class B>
void Simulation::wall_precheck(ThreadScratch& sc, std::size_t begin, std::size_t end) const {
  bool bad = false;
  auto lanes = [&](auto lane, std::size_t w) {
    using T = decltype(lane);
    using kernels::load;
    const T big(std::numeric_limits<double>::max());
    auto finite = [&](const StaggeredArray& a) { return kernels::abs_(load<T>(a.data() + w)) <= big; };
    const T vx = load<T>(ps_.vx.data() + w), vy = load<T>(ps_.vy.data() + w), vz = load<T>(ps_.vz.data() + w);
    const auto ok = finite(ps_.x) && finite(ps_.y) && finite(ps_.z) && finite(ps_.wx) && finite(ps_.wy) &&
                    finite(ps_.wz) && (vx * vx + vy * vy + vz * vz <= T(blowup_v2_max_));
    constexpr unsigned full = (1u << kernels::LanesOf<T>::value) - 1;
    bad = bad || kernels::lane_bits(ok) != full;
  };
  std::size_t w = begin;
  if constexpr (!std::is_same_v<B, double>)
    for (; w + B::size <= end; w += B::size) lanes(B(0.0), w);
  for (; w < end; ++w) lanes(0.0, w);
  sc.suspect = sc.suspect || bad;
}

// Which candidates of [begin, end) touch (erasing the history of those that
// no longer do), then the contact kernel over the touching ones in SIMD
// batches (the remainder through the same function on double: bitwise the
// same, kernels/simd.hpp), then their incidence bits for the gather.
// pi and pj: the pairs' slots, or their mirrors (plan_mirrors).
template <class T>
void Simulation::contact_pass(ThreadScratch& sc, std::size_t begin, std::size_t end, const std::uint32_t* pi,
                              const std::uint32_t* pj) {
  constexpr std::size_t W = kernels::LanesOf<T>::value;
  // Positions from the packed records (one line per particle, and the same
  // bits as x, y, z), velocities and spins from their arrays.
  const double *vx = ps_.vx.data(), *vy = ps_.vy.data(), *vz = ps_.vz.data();
  const double *wx = ps_.wx.data(), *wy = ps_.wy.data(), *wz = ps_.wz.data();
  const double* xyz4 = xyz4_.data();
  const std::uint8_t* live = pl_.live.data();
  std::uint8_t* touch = pl_.touch.data();
  const double d2 = kDiameter * kDiameter;
  const double r2_min = blowup_r2_min_, v2_max = blowup_v2_max_;
  bool suspect = false, finite = true;
  auto& tl = sc.touching;
  // This thread's incidence bits are those of its last touching list: clear
  // just their words (a whole-array clear would also take every line the
  // other threads read from this array away from them, at every step).
  std::uint64_t* bits = sc.bits.data();
  const std::uint32_t *ei = pl_.inc_of_i.data(), *ej = pl_.inc_of_j.data();
  if (sc.bits_epoch != pairs_epoch_) {
    std::fill(sc.bits.begin(), sc.bits.end(), 0);
    sc.bits_epoch = pairs_epoch_;
  } else {
    for (const std::uint32_t p : tl) bits[ei[p] >> 6] = 0, bits[ej[p] >> 6] = 0;
  }
  tl.clear();
  // Phase A, W candidates at a time (packed positions): which touch now;
  // a pair that stopped touching has its history erased (r >= d).
  auto phase_a = [&](auto lanes, std::size_t p) {
    using V = decltype(lanes);
    constexpr std::size_t L = kernels::LanesOf<V>::value;
    V dx, dy, dz;
    kernels::pair_deltas<V>(xyz4, pi + p, pj + p, dx, dy, dz);
    const unsigned now = kernels::lane_bits(dx * dx + dy * dy + dz * dz < V(d2)) & kernels::byte_bits<L>(live + p);
    const unsigned was = kernels::byte_bits<L>(touch + p);
    if (now != was)
      for (std::size_t l = 0; l < L; ++l) {
        const bool n = (now >> l) & 1u;
        if (!n && touch[p + l]) pl_.dtx[p + l] = pl_.dty[p + l] = pl_.dtz[p + l] = 0.0;  // erased at r >= d
        touch[p + l] = n;
      }
    for (unsigned m = now; m; m &= m - 1) tl.push_back(std::uint32_t(p + std::size_t(__builtin_ctz(m))));
  };
  std::size_t p = begin;
  if constexpr (W > 1)
    for (; p + W <= end; p += W) phase_a(T(0.0), p);
  for (; p < end; ++p) phase_a(0.0, p);
  // check_blowup's pair tests on r and the speeds (a NaN fails them), on
  // the values the kernel's inputs are loaded from.
  auto blowup_test = [&](std::uint32_t i, std::uint32_t j, double dx, double dy, double dz) {
    const double r2 = dx * dx + dy * dy + dz * dz;
    const double vi2 = vx[i] * vx[i] + vy[i] * vy[i] + vz[i] * vz[i];
    const double vj2 = vx[j] * vx[j] + vy[j] * vy[j] + vz[j] * vz[j];
    return !(r2 >= r2_min && vi2 <= v2_max && vj2 <= v2_max);
  };
  const std::size_t nc = tl.size();
  const std::uint32_t* tp = tl.data();
  std::size_t k = 0;
  if constexpr (W > 1) {
    // Blocks of kBlock pairs: the scalar loads fill the block's inputs
    // first, and only then does the kernel read them as vectors. Filled and
    // read W at a time, every vector load waited for the W scalar stores
    // just before it (no store-to-load forwarding from narrow stores into a
    // wide load). This section took 20 ns per touching pair then, and takes
    // ~16 (TSC, 1 thread), of which the kernel is ~3 and the fill's 18
    // scalar loads from 9 arrays most of the rest (perf/STEP.md); the
    // positions now come from the packed records (2 of the 18 loads' lines
    // per particle fewer, and no x, y, z mirrors to write).
    constexpr std::size_t kBlock = 64;
    static_assert(kBlock % W == 0);
    alignas(64) double in[12][kBlock];
    alignas(64) double out[9][kBlock];
    for (; k + W <= nc;) {
      const std::size_t nb = std::min(kBlock, (nc - k) / W * W);
      for (std::size_t l = 0; l < nb; ++l) {
        const std::uint32_t p = tp[k + l], i = pi[p], j = pj[p];
        const double *ri = xyz4 + 4 * std::size_t(i), *rj = xyz4 + 4 * std::size_t(j);
        in[0][l] = ri[0] - rj[0], in[1][l] = ri[1] - rj[1], in[2][l] = ri[2] - rj[2];
        suspect = blowup_test(i, j, in[0][l], in[1][l], in[2][l]) || suspect;
        in[3][l] = vx[i] - vx[j], in[4][l] = vy[i] - vy[j], in[5][l] = vz[i] - vz[j];
        in[6][l] = wx[i] + wx[j], in[7][l] = wy[i] + wy[j], in[8][l] = wz[i] + wz[j];
        in[9][l] = pl_.dtx[p], in[10][l] = pl_.dty[p], in[11][l] = pl_.dtz[p];
      }
      for (std::size_t b = 0; b < nb; b += W) {
        auto ld = [&](int c) { return T::load_aligned(in[c] + b); };
        kernels::PairState<T> s{{ld(0), ld(1), ld(2)}, {ld(3), ld(4), ld(5)}, {ld(6), ld(7), ld(8)}};
        kernels::Vec3<T> h{ld(9), ld(10), ld(11)};
        const auto f = kernels::contact_force<T>(cp_, s, h);
        f.f.x.store_aligned(out[0] + b), f.f.y.store_aligned(out[1] + b), f.f.z.store_aligned(out[2] + b);
        f.torque.x.store_aligned(out[3] + b), f.torque.y.store_aligned(out[4] + b);
        f.torque.z.store_aligned(out[5] + b);
        h.x.store_aligned(out[6] + b), h.y.store_aligned(out[7] + b), h.z.store_aligned(out[8] + b);
      }
      for (std::size_t l = 0; l < nb; ++l) {
        const std::uint32_t p = tp[k + l];
        pl_.force[p] = {out[0][l], out[1][l], out[2][l], out[3][l], out[4][l], out[5][l]};
        if (cp_.mu != 0.0) pl_.dtx[p] = out[6][l], pl_.dty[p] = out[7][l], pl_.dtz[p] = out[8][l];
        // Non-finite if any of the six is (or, harmlessly, if the sum overflows).
        finite = finite && std::isfinite(out[0][l] + out[1][l] + out[2][l] + out[3][l] + out[4][l] + out[5][l]);
      }
      k += nb;
    }
  }
  for (; k < nc; ++k) {
    const std::uint32_t p = tp[k], i = pi[p], j = pj[p];
    const double *ri = xyz4 + 4 * std::size_t(i), *rj = xyz4 + 4 * std::size_t(j);
    suspect = blowup_test(i, j, ri[0] - rj[0], ri[1] - rj[1], ri[2] - rj[2]) || suspect;
    kernels::PairState<double> s{{ri[0] - rj[0], ri[1] - rj[1], ri[2] - rj[2]},
                                 {vx[i] - vx[j], vy[i] - vy[j], vz[i] - vz[j]},
                                 {wx[i] + wx[j], wy[i] + wy[j], wz[i] + wz[j]}};
    kernels::Vec3<double> h{pl_.dtx[p], pl_.dty[p], pl_.dtz[p]};
    const auto f = kernels::contact_force<double>(cp_, s, h);
    pl_.force[p] = {f.f.x, f.f.y, f.f.z, f.torque.x, f.torque.y, f.torque.z};
    if (cp_.mu != 0.0) pl_.dtx[p] = h.x, pl_.dty[p] = h.y, pl_.dtz[p] = h.z;
    finite = finite && std::isfinite(f.f.x + f.f.y + f.f.z + f.torque.x + f.torque.y + f.torque.z);
  }
  sc.suspect = suspect || !finite;
  // The z forces of the grain-wall pairs (the wall is j: walls have the
  // larger ids), for target_force_z: the runner sums them after every step,
  // and from this thread's own records it reads two lines instead of one
  // record per pair written by either core.
  sc.wall_fz.clear();
  const std::size_t n_wall = ps_.n_wall;
  const std::uint32_t* slot_j = pl_.j.data();  // not a mirror's index
  for (std::size_t q = 0; q < nc; ++q)
    if (slot_j[tp[q]] < n_wall) sc.wall_fz.push_back(pl_.force[tp[q]].fz);
  for (std::size_t q = 0; q < nc; ++q) {
    const std::uint32_t p = tp[q];
    bits[ei[p] >> 6] |= std::uint64_t(1) << (ei[p] & 63);
    bits[ej[p] >> 6] |= std::uint64_t(1) << (ej[p] & 63);
  }
}

// Bonds of the target (SPEC §5) into bond-indexed buffers, SIMD like contacts.
template <class T>
void Simulation::bond_pass(std::size_t begin, std::size_t end) {
  constexpr std::size_t W = kernels::LanesOf<T>::value;
  using V = kernels::Vec3<T>;
  const double *x = ps_.x.data(), *y = ps_.y.data(), *z = ps_.z.data();
  const double *vx = ps_.vx.data(), *vy = ps_.vy.data(), *vz = ps_.vz.data();
  std::size_t k = begin;
  if constexpr (W > 1) {
    // Positions from the packed records, as the touch test (the same
    // differences, bit for bit); velocities gathered element by element.
    alignas(64) double in[3][W];
    for (; k + W <= end; k += W) {
      V r;
      kernels::pair_deltas<T>(xyz4_.data(), bond_i_.data() + k, bond_j_.data() + k, r.x, r.y, r.z);
      for (std::size_t l = 0; l < W; ++l) {
        const std::uint32_t i = bond_i_[k + l], j = bond_j_[k + l];
        in[0][l] = vx[i] - vx[j], in[1][l] = vy[i] - vy[j], in[2][l] = vz[i] - vz[j];
      }
      const V f = kernels::bond_force<T>(bp_, r, V{T::load_aligned(in[0]), T::load_aligned(in[1]), T::load_aligned(in[2])});
      f.x.store_unaligned(bfx_.data() + k), f.y.store_unaligned(bfy_.data() + k), f.z.store_unaligned(bfz_.data() + k);
    }
  }
  for (; k < end; ++k) {
    const std::uint32_t i = bond_i_[k], j = bond_j_[k];
    const auto f = kernels::bond_force<double>(bp_, kernels::Vec3<double>{x[i] - x[j], y[i] - y[j], z[i] - z[j]},
                                               kernels::Vec3<double>{vx[i] - vx[j], vy[i] - vy[j], vz[i] - vz[j]});
    bfx_[k] = f.x, bfy_[k] = f.y, bfz_[k] = f.z;
  }
}

// Each slot of [begin, end) sums its touching pairs in partner-id order (the
// incidence order), walking only the set bits of the threads' incidence
// bitsets: the lock-free scatter, O(touching) instead of O(pairs). Wall
// particles then add their tether and bonds (SPEC §5) in partner order.
Simulation::SlotForces Simulation::store_forces(std::size_t begin) {
  return {ps_.fx.data() + begin, ps_.fy.data() + begin, ps_.fz.data() + begin,
          ps_.tx.data() + begin, ps_.ty.data() + begin, ps_.tz.data() + begin};
}

template <class B>
void Simulation::gather(std::size_t begin, std::size_t end, std::size_t nt, const SlotForces& f) {
  if (begin >= end) return;
  for (double* a : f) std::fill(a, a + (end - begin), 0.0);
  const std::uint32_t* start = pl_.inc_start.data();
  const std::uint32_t* inc = pl_.inc.data();
  const std::uint32_t* inc_slot = pl_.inc_slot.data();
  const std::uint32_t e0 = start[begin], e1 = start[end];
  std::size_t s = begin;
  double fx = 0, fy = 0, fz = 0, tx = 0, ty = 0, tz = 0;
  bool any = false;
  auto flush = [&]() {
    if (any) {
      const std::size_t k = s - begin;
      f[0][k] = fx, f[1][k] = fy, f[2][k] = fz, f[3][k] = tx, f[4][k] = ty, f[5][k] = tz;
      force_history_[s] |= 1u;
    }
    fx = fy = fz = tx = ty = tz = 0;
    any = false;
  };
  if (e0 < e1) {
    for (std::uint32_t w = e0 >> 6; w <= (e1 - 1) >> 6; ++w) {
      std::uint64_t m = 0;
      for (std::size_t k = 0; k < nt; ++k) m |= scratch_[k].bits[w];
      if (w == e0 >> 6) m &= ~std::uint64_t(0) << (e0 & 63);
      if (w == (e1 - 1) >> 6 && (e1 & 63)) m &= ~(~std::uint64_t(0) << (e1 & 63));
      while (m) {
        const std::uint32_t e = w * 64 + std::uint32_t(__builtin_ctzll(m));
        m &= m - 1;
        // The entry's slot from the table: no scan over the slots without
        // a touching pair (most of them), no branch per slot.
        if (inc_slot[e] != s) {
          flush();
          s = inc_slot[e];
        }
        // x - f is x + (-f) exactly: a sign multiply instead of a branch
        // that mispredicts half the time, bitwise the same.
        const PairList::Force& pf = pl_.force[inc[e] >> 1];
        const double sg = (inc[e] & 1u) ? -1.0 : 1.0;
        fx += sg * pf.fx, fy += sg * pf.fy, fz += sg * pf.fz;
        tx += pf.tx, ty += pf.ty, tz += pf.tz;
        any = true;
      }
    }
    flush();
  }
  // Wall particles: the tether (SIMD over walls), then the bonds in partner order.
  const std::size_t we = std::min(end, ps_.n_wall);
  auto tether = [&](auto lanes, std::size_t w) {
    using T = decltype(lanes);
    using V = kernels::Vec3<T>;
    using kernels::load;
    const V ft = kernels::tether_force<T>(
        bp_,
        V{load<T>(ps_.x.data() + w) - load<T>(wall_x0_.data() + w), load<T>(ps_.y.data() + w) - load<T>(wall_y0_.data() + w),
          load<T>(ps_.z.data() + w) - load<T>(wall_z0_.data() + w)},
        V{load<T>(ps_.vx.data() + w), load<T>(ps_.vy.data() + w), load<T>(ps_.vz.data() + w)});
    double *gx = f[0] + (w - begin), *gy = f[1] + (w - begin), *gz = f[2] + (w - begin);
    kernels::store<T>(gx, load<T>(gx) + ft.x);
    kernels::store<T>(gy, load<T>(gy) + ft.y);
    kernels::store<T>(gz, load<T>(gz) + ft.z);
  };
  std::size_t w = begin;
  if constexpr (!std::is_same_v<B, double>)
    for (; w + B::size <= we; w += B::size) tether(B(0.0), w);
  for (; w < we; ++w) tether(0.0, w);
  for (w = begin; w < we; ++w) {
    const std::size_t k = w - begin;
    double gx = f[0][k], gy = f[1][k], gz = f[2][k];
    for (std::uint32_t e = wall_bond_start_[w]; e < wall_bond_start_[w + 1]; ++e) {
      const std::uint32_t k = wall_bond_[e] >> 1;
      const double sg = (wall_bond_[e] & 1u) ? -1.0 : 1.0;
      gx += sg * bfx_[k], gy += sg * bfy_[k], gz += sg * bfz_[k];
    }
    f[0][k] = gx, f[1][k] = gy, f[2][k] = gz;
  }
}

// AB2 over the slots [begin, end), then the checks the end of the step needs,
// on the new positions: grains leaving the domain (SPEC §7) and whether a
// rebuild is due (skin/2 relative to the ReferenceDrift; the rigid slack
// relative to the rigid block).
template <class B>
void Simulation::integrate(ThreadScratch& sc, std::size_t begin, std::size_t end, double dz_rigid,
                           const SlotForces& f) {
  const double dt = derived_.contact.dt;
  if (first_step_) first_step_history(begin, end, f);
  // Locked walls keep zero spin: their rotation is simply not integrated.
  const std::size_t w_begin = cfg_.target.rotation == Rotation::Locked ? ps_.n_wall : 0;
  const double inv_m = 1.0 / kMass, inv_i = 1.0 / kInertia;
  // Every field from slot `begin` on, so that index k is slot begin + k (the
  // forces may be a chunk buffer).
  auto at = [begin](StaggeredArray& a) { return a.data() + begin; };
  const kernels::Ab2Slots fields{at(ps_.x),        at(ps_.y),        at(ps_.z),        at(ps_.vx),
                                 at(ps_.vy),       at(ps_.vz),       at(ps_.vx_prev),  at(ps_.vy_prev),
                                 at(ps_.vz_prev),  f[0],             f[1],             f[2],
                                 at(ps_.ax_prev),  at(ps_.ay_prev),  at(ps_.az_prev),  at(ps_.wx),
                                 at(ps_.wy),       at(ps_.wz),       f[3],             f[4],
                                 f[5],             at(ps_.alx_prev), at(ps_.aly_prev), at(ps_.alz_prev)};
  // Walls [0, nw) (w_begin is 0 or n_wall), then the grains, which may be in
  // free flight (a wall always has its tether's force).
  const std::size_t nw = std::clamp(ps_.n_wall, begin, end) - begin, n = end - begin;
  const std::size_t wb = std::min(std::clamp(w_begin, begin, end) - begin, nw);
  if (0 < wb) kernels::ab2_slots<B>(fields, inv_m, inv_i, dt, false, 0, wb);
  if (wb < nw) kernels::ab2_slots<B>(fields, inv_m, inv_i, dt, true, wb, nw);
  if (nw < n) {
    if (free_flight_ab2_)
      kernels::ab2_grain_slots<B>(fields, force_history_.data() + begin, inv_m, inv_i, dt, nw, n);
    else
      kernels::ab2_slots<B>(fields, inv_m, inv_i, dt, true, nw, n);
  }
  end_of_step_checks<B>(sc, begin, end, dz_rigid);
}

// The parked slots [begin, end) (park_candidates): force-free by construction,
// so AB2 is the free-flight increment alone; then the same checks.
// Within the window of the deferred drift (parked_window) only the near
// ones, one by one (the scalar path: the same bits).
template <class B>
void Simulation::integrate_parked(ThreadScratch& sc, std::size_t begin, std::size_t end, double dz_rigid,
                                  bool near_only) {
  if (begin >= end) return;
  kernels::Ab2Slots fields{};
  fields.x = ps_.x.data(), fields.y = ps_.y.data(), fields.z = ps_.z.data();
  fields.vx = ps_.vx.data(), fields.vy = ps_.vy.data(), fields.vz = ps_.vz.data();
  if (near_only) {
    for (const std::uint32_t s : parked_near_) kernels::ab2_free_slots<double>(fields, derived_.contact.dt, s, s + 1);
    end_of_step_checks<B>(sc, 0, parked_near_.size(), dz_rigid, parked_near_.data());
    return;
  }
  kernels::ab2_free_slots<B>(fields, derived_.contact.dt, begin, end);
  end_of_step_checks<B>(sc, begin, end, dz_rigid);
}

// The checks the end of the step needs, on the new positions of [begin, end)
// (or of the slots list[begin..end), one by one): grains leaving the domain
// (SPEC §7) and whether a rebuild is due.
template <class B>
void Simulation::end_of_step_checks(ThreadScratch& sc, std::size_t begin, std::size_t end, double dz_rigid,
                                    const std::uint32_t* list) {
  const double r2_out = derived_.R_out * derived_.R_out, z_min = derived_.z_min;
  const double lim2 = 0.25 * nb_.skin() * nb_.skin();
  const auto c = drift_offset(step_ + 1);  // the positions AB2 just wrote are those of step_ + 1
  const bool rigid = ps_.n_rigid > 0;
  const double *x = ps_.x.data(), *y = ps_.y.data(), *z = ps_.z.data();
  const double *xr = ps_.x_ref.data(), *yr = ps_.y_ref.data(), *zr = ps_.z_ref.data();
  const double* slack = ps_.rigid_slack.data();
  const std::uint8_t* alive = ps_.alive.data();
  double* xyz4 = xyz4_.data();
  const std::size_t n_wall = ps_.n_wall;
  std::int64_t leaving = 0;
  bool moved = false;
  // W slots from s on: which leave (grains out of the domain, counted) and
  // whether any live one that stays has moved enough to make a rebuild due.
  // Always inlined: with the near list's loop GCC 12 kept the SIMD instance
  // out of line, a call per block.
  auto check = [&](auto lanes, std::size_t s) __attribute__((always_inline)) {
    using T = decltype(lanes);
    constexpr std::size_t W = kernels::LanesOf<T>::value;
    constexpr unsigned full = (1u << W) - 1;
    const T X = kernels::load<T>(x + s), Y = kernels::load<T>(y + s), Z = kernels::load<T>(z + s);
    kernels::store_xyz4<T>(xyz4 + 4 * s, X, Y, Z);
    const unsigned live = kernels::byte_bits<W>(alive + s);
    if (!live) return;
    const unsigned grain = s >= n_wall ? full : (s + W <= n_wall ? 0u : full & ~((1u << (n_wall - s)) - 1));
    const unsigned out = kernels::lane_bits((X * X + Y * Y > T(r2_out)) | (Z < T(z_min))) & grain & live;
    leaving += __builtin_popcount(out);
    for (unsigned m = out; m; m &= m - 1) sc.leaving_slots.push_back(std::uint32_t(s + unsigned(__builtin_ctz(m))));
    const unsigned keep = live & ~out;
    const T dx = X - kernels::load<T>(xr + s), dy = Y - kernels::load<T>(yr + s), dz = Z - kernels::load<T>(zr + s);
    const T ex = dx - T(c[0]), ey = dy - T(c[1]), ez = dz - T(c[2]);
    unsigned mv = kernels::lane_bits(ex * ex + ey * ey + ez * ez > T(lim2));
    if (rigid) {
      const T sl = kernels::load<T>(slack + s), dzr = dz - T(dz_rigid);
      const unsigned pos = kernels::lane_bits(sl >= T(0.0));
      mv |= pos & kernels::lane_bits(dx * dx + dy * dy + dzr * dzr > sl * sl);
      // slack < 0 (or NaN): due as soon as the grain leaves rigid free flight.
      for (unsigned neg = ~pos & keep & full; neg; neg &= neg - 1) {
        const unsigned l = unsigned(__builtin_ctz(neg));
        if (!lattice_state(s + l)) mv |= 1u << l;
      }
    }
    moved = moved || (mv & keep) != 0;
  };
  std::size_t s = begin;
  if (list)
    for (; s < end; ++s) check(0.0, list[s]);
  if constexpr (!std::is_same_v<B, double>)
    for (; s + B::size <= end; s += B::size) check(B(0.0), s);
  for (; s < end; ++s) check(0.0, s);
  sc.leaving += leaving;
  sc.moved = sc.moved || moved;
}

// Forward Euler on the first step: the n-1 values equal the n values (also
// over the rigid tail, whose forces are zero).
void Simulation::first_step_history(std::size_t begin, std::size_t end, const SlotForces& f) {
  for (std::size_t s = begin; s < end; ++s) {
    const std::size_t k = s - begin;
    ps_.vx_prev[s] = ps_.vx[s], ps_.vy_prev[s] = ps_.vy[s], ps_.vz_prev[s] = ps_.vz[s];
    ps_.ax_prev[s] = f[0][k] / kMass, ps_.ay_prev[s] = f[1][k] / kMass, ps_.az_prev[s] = f[2][k] / kMass;
    ps_.alx_prev[s] = f[3][k] / kInertia, ps_.aly_prev[s] = f[4][k] / kInertia, ps_.alz_prev[s] = f[5][k] / kInertia;
  }
}

// SPEC §7: out of the cylinder r < R_out or below z_min, recorded at t(n+1).
// The slots are those the AB2 pass found leaving (its test is this one): no
// pass over every slot on one thread. Recorded in id order, so that the
// records and the sums over them do not follow the slot order (which the
// rigid jet and the parked grains change).
void Simulation::remove_grains() {
  leaving_.clear();
  for (const auto& sc : scratch_) leaving_.insert(leaving_.end(), sc.leaving_slots.begin(), sc.leaving_slots.end());
  std::sort(leaving_.begin(), leaving_.end(),
            [this](std::uint32_t a, std::uint32_t b) { return ps_.id[a] < ps_.id[b]; });
  const double *x = ps_.x.data(), *y = ps_.y.data(), *z = ps_.z.data();
  const double t = derived_.t_start + double(step_ + 1) * derived_.contact.dt;
  for (const std::uint32_t s : leaving_) {
    ps_.alive[s] = 0;
    removals_.push_back({t, ps_.id[s], {x[s], y[s], z[s]}, {ps_.vx[s], ps_.vy[s], ps_.vz[s]}});
    for (std::uint32_t e = pl_.inc_start[s]; e < pl_.inc_start[s + 1]; ++e) pl_.live[pl_.inc[e] >> 1] = 0;
    --grains_alive_;
  }
}

double Simulation::target_force_z() const {
  // The touching list is the threads' lists in thread order, so summing the
  // threads' wall forces in that order is the same sum, bit for bit.
  double f = 0;
  if (wall_fz_valid_) {
    for (std::size_t k = 0; k < threads_in_step_; ++k)
      for (const double fz : scratch_[k].wall_fz) f -= fz;
    return f;
  }
  for (std::uint32_t p : pl_.touching)
    if (pl_.j[p] < ps_.n_wall) f -= pl_.force[p].fz;  // i is the grain: walls have the larger ids
  return f;
}

// Over the active slots, then the rigid tail at once: its grains all move
// at (0, 0, -u0) without spin (they are never integrated), so each holds
// m u0^2 / 2 = 1/2 and m vz = -1, and n_rigid of them exactly n_rigid / 2 and
// -n_rigid. Summed slot by slot, the tail was ~12,000 of the ~18,000 slots
// each sample visited (1.3% of a 1-thread run).
double Simulation::kinetic_energy() const {
  double e = 0;
  for (std::size_t s = ps_.n_wall; s < ps_.n_active(); ++s) {
    if (!ps_.alive[s]) continue;
    e += 0.5 * kMass * (ps_.vx[s] * ps_.vx[s] + ps_.vy[s] * ps_.vy[s] + ps_.vz[s] * ps_.vz[s]) +
         0.5 * kInertia * (ps_.wx[s] * ps_.wx[s] + ps_.wy[s] * ps_.wy[s] + ps_.wz[s] * ps_.wz[s]);
  }
  return e + 0.5 * kMass * double(ps_.n_rigid);
}

double Simulation::grain_momentum_z() const {
  double p = 0;
  for (std::size_t s = ps_.n_wall; s < ps_.n_active(); ++s)
    if (ps_.alive[s]) p += kMass * ps_.vz[s];
  return p - kMass * double(ps_.n_rigid);
}

}  // namespace granjet
