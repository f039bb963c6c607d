// Second-order Adams-Bashforth update of SPEC §4 on SoA spans: one body for
// `double` and `xsimd::batch<double, A>`, bitwise equal (no FMA, no reordering).
#pragma once
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <type_traits>

#include "kernels/simd.hpp"

namespace granjet::kernels {

/// q(n+1) = q(n) + [c1 r(n) - c0 r(n-1)], c1 = 3/2 dt, c0 = 1/2 dt: the one
/// place the AB2 arithmetic lives (also for a drift, where r(n) = r(n-1)).
template <class T> inline T ab2_bracket(const T& r, const T& r_prev, double c1, double c0) {
  return T(c1) * r - T(c0) * r_prev;
}
template <class T> inline T ab2_advance(const T& q, const T& r, const T& r_prev, double c1, double c0) {
  return q + ab2_bracket<T>(r, r_prev, c1, c0);
}

/// q(n+1) = q(n) + dt [3/2 r(n) - 1/2 r(n-1)] for one component, where r is
/// the rate of q; `rate_prev` becomes r(n). On the first step the caller
/// passes rate_prev equal to rate (forward Euler). B is `double` (scalar) or
/// an xsimd batch: full batches, then the remainder on double.
/// ~3 flops, 32 bytes per element (read q, r, r_prev; write q, r_prev).
template <class B = BatchD>
inline void ab2_component(double* q, const double* rate, double* rate_prev, double dt, std::size_t begin,
                          std::size_t end) {
  const double c1 = 1.5 * dt, c0 = 0.5 * dt;
  std::size_t i = begin;
  if constexpr (!std::is_same_v<B, double>) {
    constexpr std::size_t W = B::size;
    for (; i + W <= end; i += W) {
      const B r = B::load_unaligned(rate + i);
      ab2_advance<B>(B::load_unaligned(q + i), r, B::load_unaligned(rate_prev + i), c1, c0).store_unaligned(q + i);
      r.store_unaligned(rate_prev + i);
    }
  }
  for (; i < end; ++i) {
    const double r = rate[i];
    q[i] = ab2_advance<double>(q[i], r, rate_prev[i], c1, c0);
    rate_prev[i] = r;
  }
}

/// Velocity from a force: v += dt [3/2 F/m - 1/2 a_prev]; a_prev = F/m.
template <class B = BatchD>
inline void ab2_from_force(double* v, const double* f, double* a_prev, double inv_m, double dt,
                           std::size_t begin, std::size_t end) {
  const double c1 = 1.5 * dt, c0 = 0.5 * dt;
  std::size_t i = begin;
  if constexpr (!std::is_same_v<B, double>) {
    constexpr std::size_t W = B::size;
    for (; i + W <= end; i += W) {
      const B a = B::load_unaligned(f + i) * B(inv_m);
      ab2_advance<B>(B::load_unaligned(v + i), a, B::load_unaligned(a_prev + i), c1, c0).store_unaligned(v + i);
      a.store_unaligned(a_prev + i);
    }
  }
  for (; i < end; ++i) {
    const double a = f[i] * inv_m;
    v[i] = ab2_advance<double>(v[i], a, a_prev[i], c1, c0);
    a_prev[i] = a;
  }
}

/// A drift at a constant rate r (rate(n) = rate(n-1) = r): q + (c1 r - c0 r),
/// bitwise what ab2_component gives then, with the bracket evaluated once.
/// The rigid jet's z (SPEC §6: r = -u0). ~1 flop, 16 bytes per element.
inline double ab2_drift_delta(double rate, double dt) {
  const double c1 = 1.5 * dt, c0 = 0.5 * dt;
  return ab2_bracket<double>(rate, rate, c1, c0);
}
template <class B = BatchD>
inline void ab2_drift(double* q, double rate, double dt, std::size_t begin, std::size_t end) {
  const double delta = ab2_drift_delta(rate, dt);
  std::size_t i = begin;
  if constexpr (!std::is_same_v<B, double>) {
    constexpr std::size_t W = B::size;
    for (; i + W <= end; i += W) (B::load_unaligned(q + i) + B(delta)).store_unaligned(q + i);
  }
  for (; i < end; ++i) q[i] = q[i] + delta;
}

/// Every AB2 update of a slot in one pass (SPEC §4): x from v(n), v from
/// F/m, and, with `rotate`, w from torque/I; each field is read and written
/// once instead of in nine passes. Bitwise ab2_component + ab2_from_force.
struct Ab2Slots {
  double *x, *y, *z, *vx, *vy, *vz, *vx_prev, *vy_prev, *vz_prev;
  const double *fx, *fy, *fz;
  double *ax_prev, *ay_prev, *az_prev;
  double *wx, *wy, *wz;
  const double *tx, *ty, *tz;
  double *alx_prev, *aly_prev, *alz_prev;
};
template <class T> inline void ab2_slot(const Ab2Slots& a, std::size_t i, double c1, double c0, double inv_m,
                                        double inv_i, bool rotate) {
  auto position = [&](double* q, double* v, double* v_prev) {
    const T r = load<T>(v + i);
    store<T>(q + i, ab2_advance<T>(load<T>(q + i), r, load<T>(v_prev + i), c1, c0));
    store<T>(v_prev + i, r);
  };
  auto velocity = [&](double* v, const double* f, double* a_prev, double inv) {
    const T acc = load<T>(f + i) * T(inv);
    store<T>(v + i, ab2_advance<T>(load<T>(v + i), acc, load<T>(a_prev + i), c1, c0));
    store<T>(a_prev + i, acc);
  };
  position(a.x, a.vx, a.vx_prev), position(a.y, a.vy, a.vy_prev), position(a.z, a.vz, a.vz_prev);
  velocity(a.vx, a.fx, a.ax_prev, inv_m), velocity(a.vy, a.fy, a.ay_prev, inv_m), velocity(a.vz, a.fz, a.az_prev, inv_m);
  if (rotate)
    velocity(a.wx, a.tx, a.alx_prev, inv_i), velocity(a.wy, a.ty, a.aly_prev, inv_i),
        velocity(a.wz, a.tz, a.alz_prev, inv_i);
}
template <class B = BatchD>
inline void ab2_slots(const Ab2Slots& fields, double inv_m, double inv_i, double dt, bool rotate, std::size_t begin,
                      std::size_t end) {
  // A local copy: the stores through the fields may alias the caller's
  // struct, so its pointers would be reloaded at every batch (24 loads).
  const Ab2Slots a = fields;
  const double c1 = 1.5 * dt, c0 = 0.5 * dt;
  std::size_t i = begin;
  if constexpr (!std::is_same_v<B, double>) {
    for (; i + B::size <= end; i += B::size) ab2_slot<B>(a, i, c1, c0, inv_m, inv_i, rotate);
  }
  for (; i < end; ++i) ab2_slot<double>(a, i, c1, c0, inv_m, inv_i, rotate);
}

/// A slot in free flight: no force at this step nor at the two before. Then
/// F = T = 0, a_prev = alpha_prev = 0 (stored as 0 * inv_m) and v_prev = v
/// bit for bit (v(n) = v(n-1) + (c1 0 - c0 0)), so ab2_slot would move x by
/// c1 v - c0 v and write back into v, w, v_prev, a_prev and alpha_prev the
/// bits they hold. (v + 0 is v unless v is -0, and no AB2 step yields -0: a
/// sum is -0 only if both terms are, and the bracket of a step without force
/// is +0. The two full steps before the first free one clear any -0 a state
/// was loaded with.) 48 bytes read and 24 written, against 192 and 144.
template <class T> inline void ab2_free_slot(const Ab2Slots& a, std::size_t i, double c1, double c0) {
  auto position = [&](double* q, const double* v) {
    const T r = load<T>(v + i);
    store<T>(q + i, ab2_advance<T>(load<T>(q + i), r, r, c1, c0));
  };
  position(a.x, a.vx), position(a.y, a.vy), position(a.z, a.vz);
}

/// Force history of a slot: bit k set when it had a force k steps ago (bit 0
/// is set by the gather of this step). After a rebuild every slot starts at
/// kForceUnknown, as if forced at the step before: the free path then waits
/// for three free steps, the first two of them full updates.
inline constexpr std::uint8_t kForceUnknown = 2;
inline std::uint8_t force_history_next(std::uint8_t h) { return std::uint8_t((h << 1) & 6); }

/// ab2_free_slot over [begin, end): full batches, then the remainder on double.
template <class B = BatchD>
inline void ab2_free_slots(const Ab2Slots& fields, double dt, std::size_t begin, std::size_t end) {
  const Ab2Slots a = fields;  // as in ab2_slots
  const double c1 = 1.5 * dt, c0 = 0.5 * dt;
  std::size_t i = begin;
  if constexpr (!std::is_same_v<B, double>) {
    for (; i + B::size <= end; i += B::size) ab2_free_slot<B>(a, i, c1, c0);
  }
  for (; i < end; ++i) ab2_free_slot<double>(a, i, c1, c0);
}

/// q[i] + d[i] added n times over [begin, end), d the AB2 bracket of a
/// constant rate (rate[i], or rate0 where rate is null): eight batches at a
/// time in registers, so that eight add chains hide their latency. The same
/// adds in the same order per element as n drift steps, so the same bits,
/// without n passes over the array.
template <class B = BatchD>
inline void ab2_drift_n(double* q, const double* rate, double rate0, double dt, std::size_t begin, std::size_t end,
                        std::int64_t n) {
  const double c1 = 1.5 * dt, c0 = 0.5 * dt;
  auto run = [&](auto lanes, std::size_t i, auto batches) {
    using T = decltype(lanes);
    constexpr std::size_t W = LanesOf<T>::value, NB = decltype(batches)::value;
    T v[NB], d[NB];
    for (std::size_t b = 0; b < NB; ++b) {
      const T r = rate ? load<T>(rate + i + b * W) : T(rate0);
      v[b] = load<T>(q + i + b * W), d[b] = ab2_bracket<T>(r, r, c1, c0);
    }
    for (std::int64_t k = 0; k < n; ++k)
      for (std::size_t b = 0; b < NB; ++b) v[b] = v[b] + d[b];
    for (std::size_t b = 0; b < NB; ++b) store<T>(q + i + b * W, v[b]);
  };
  using One = std::integral_constant<std::size_t, 1>;
  std::size_t i = begin;
  if constexpr (!std::is_same_v<B, double>) {
    for (; i + 8 * B::size <= end; i += 8 * B::size) run(B(0.0), i, std::integral_constant<std::size_t, 8>{});
    for (; i + B::size <= end; i += B::size) run(B(0.0), i, One{});
  }
  for (; i < end; ++i) run(0.0, i, One{});
}

/// n steps of ab2_free_slots over [begin, end) at once (ab2_drift_n on x, y
/// and z at the slots' velocities): the bits of n calls.
template <class B = BatchD>
inline void ab2_free_slots_n(const Ab2Slots& a, double dt, std::size_t begin, std::size_t end, std::int64_t n) {
  ab2_drift_n<B>(a.x, a.vx, 0.0, dt, begin, end, n);
  ab2_drift_n<B>(a.y, a.vy, 0.0, dt, begin, end, n);
  ab2_drift_n<B>(a.z, a.vz, 0.0, dt, begin, end, n);
}

/// ab2_slots with rotation over grain slots, each W-slot block whose force
/// histories are all zero through ab2_free_slot, bitwise the same (most
/// ejecta and released jet grains touch nothing); then shifts the histories.
/// `history` is indexed like the fields. Runs of blocks of one kind go to
/// one tight loop each: a branch per block around a call per block made the
/// forced blocks ~1.7x slower than ab2_slots (bm_ab2).
template <class B = BatchD>
inline void ab2_grain_slots(const Ab2Slots& a, std::uint8_t* history, double inv_m, double inv_i, double dt,
                            std::size_t begin, std::size_t end) {
  constexpr std::size_t W = LanesOf<B>::value;
  static_assert(W <= sizeof(std::uint64_t), "a block's histories are read as one word");
  auto quiet = [&](std::size_t i) {  // the block at i (fewer than W slots at the end) is in free flight
    const std::size_t w = std::min(W, end - i);
    std::uint64_t h = 0;
    if (w == W) {
      std::memcpy(&h, history + i, W);
    } else {
      for (std::size_t l = 0; l < w; ++l) h |= history[i + l];
    }
    return h == 0;
  };
  std::size_t i = begin;
  while (i < end) {
    const bool free = quiet(i);
    std::size_t j = std::min(end, i + W);
    while (j < end && quiet(j) == free) j = std::min(end, j + W);
    if (free) {
      ab2_free_slots<B>(a, dt, i, j);  // the histories stay zero
    } else {
      ab2_slots<B>(a, inv_m, inv_i, dt, true, i, j);
      for (std::size_t k = i; k < j; ++k) history[k] = force_history_next(history[k]);
    }
    i = j;
  }
}

}  // namespace granjet::kernels
