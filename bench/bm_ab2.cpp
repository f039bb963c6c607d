// The AB2 update (SPEC §4) in ns per grain: the nine components of one grain
// (x, v, w), scalar and SIMD, at the sizes of the active set and of the jet;
// the step's fused pass, forced and in free flight.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdint>
#include <vector>

#include "engine/particles.hpp"
#include "kernels/ab2.hpp"

namespace {

template <class B>
void BM_Ab2(benchmark::State& st) {
  const std::size_t n = std::size_t(st.range(0));
  granjet::ParticleStore ps;  // staggered SoA fields, as in a run
  ps.resize(n);
  for (std::size_t s = 0; s < n; ++s) ps.vz[s] = -1.0, ps.fx[s] = 1e-3 * double(s % 7);
  const double dt = 0.002;
  for (auto _ : st) {
    granjet::kernels::ab2_component<B>(ps.x.data(), ps.vx.data(), ps.vx_prev.data(), dt, 0, n);
    granjet::kernels::ab2_component<B>(ps.y.data(), ps.vy.data(), ps.vy_prev.data(), dt, 0, n);
    granjet::kernels::ab2_component<B>(ps.z.data(), ps.vz.data(), ps.vz_prev.data(), dt, 0, n);
    granjet::kernels::ab2_from_force<B>(ps.vx.data(), ps.fx.data(), ps.ax_prev.data(), 1.0, dt, 0, n);
    granjet::kernels::ab2_from_force<B>(ps.vy.data(), ps.fy.data(), ps.ay_prev.data(), 1.0, dt, 0, n);
    granjet::kernels::ab2_from_force<B>(ps.vz.data(), ps.fz.data(), ps.az_prev.data(), 1.0, dt, 0, n);
    granjet::kernels::ab2_from_force<B>(ps.wx.data(), ps.tx.data(), ps.alx_prev.data(), 10.0, dt, 0, n);
    granjet::kernels::ab2_from_force<B>(ps.wy.data(), ps.ty.data(), ps.aly_prev.data(), 10.0, dt, 0, n);
    granjet::kernels::ab2_from_force<B>(ps.wz.data(), ps.tz.data(), ps.alz_prev.data(), 10.0, dt, 0, n);
    benchmark::DoNotOptimize(ps.x.data());
    benchmark::ClobberMemory();
  }
  st.counters["ns_per_grain"] =
      benchmark::Counter(double(n) * 1e-9, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  // 9 components x 32 bytes per grain: the traffic the bound of perf/STEP.md counts.
  st.counters["bytes_per_s"] = benchmark::Counter(double(n) * 288.0, benchmark::Counter::kIsIterationInvariantRate);
}

// The fused per-slot pass of the step (kernels::ab2_slots, x, v and w of a
// grain in one pass) against the free-flight path a grain block takes after
// three steps without force (kernels::ab2_grain_slots with zero histories).
template <int kMode>  // 0: ab2_slots, 1: ab2_grain_slots forced, 2: ab2_grain_slots in free flight
void BM_Ab2Slots(benchmark::State& st) {
  constexpr bool kFree = kMode == 2;
  const std::size_t n = std::size_t(st.range(0));
  granjet::ParticleStore ps;
  ps.resize(n);
  for (std::size_t s = 0; s < n; ++s) ps.vz[s] = ps.vz_prev[s] = -1.0;
  std::vector<std::uint8_t> history(n, kFree ? 0 : 1);
  const granjet::kernels::Ab2Slots a{ps.x.data(),   ps.y.data(),   ps.z.data(),   ps.vx.data(),  ps.vy.data(),
                                     ps.vz.data(),  ps.vx_prev.data(), ps.vy_prev.data(), ps.vz_prev.data(),
                                     ps.fx.data(),  ps.fy.data(),  ps.fz.data(),  ps.ax_prev.data(),
                                     ps.ay_prev.data(), ps.az_prev.data(), ps.wx.data(), ps.wy.data(),
                                     ps.wz.data(),  ps.tx.data(),  ps.ty.data(),  ps.tz.data(),
                                     ps.alx_prev.data(), ps.aly_prev.data(), ps.alz_prev.data()};
  for (auto _ : st) {
    if constexpr (kMode == 0) {
      granjet::kernels::ab2_slots(a, 1.0, 10.0, 0.002, true, 0, n);
    } else {
      if (!kFree) std::fill(history.begin(), history.end(), std::uint8_t(1));  // forced at every step
      granjet::kernels::ab2_grain_slots(a, history.data(), 1.0, 10.0, 0.002, 0, n);
    }
    benchmark::ClobberMemory();
  }
  st.counters["ns_per_grain"] =
      benchmark::Counter(double(n) * 1e-9, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  // Full: 24 fields read, 18 written (336 bytes); free flight: x and v read, x written (72).
  st.counters["bytes_per_s"] = benchmark::Counter(double(n) * (kFree ? 72.0 : 336.0), benchmark::Counter::kIsIterationInvariantRate);
}

void BM_Ab2Drift(benchmark::State& st) {  // the rigid jet: z only, 16 bytes per grain
  const std::size_t n = std::size_t(st.range(0));
  std::vector<double> z(n, 100.0);
  for (auto _ : st) {
    granjet::kernels::ab2_drift(z.data(), -1.0, 0.002, 0, n);
    benchmark::ClobberMemory();
  }
  st.counters["ns_per_grain"] =
      benchmark::Counter(double(n) * 1e-9, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

}  // namespace

BENCHMARK(BM_Ab2<double>)->Name("BM_Ab2/scalar")->Arg(5000)->Arg(20000)->Arg(200000);
#if defined(__AVX2__)
BENCHMARK(BM_Ab2<xsimd::batch<double, xsimd::avx2>>)->Name("BM_Ab2/avx2")->Arg(5000)->Arg(20000)->Arg(200000);
#endif
#if defined(__AVX512F__)
BENCHMARK(BM_Ab2<xsimd::batch<double, xsimd::avx512f>>)->Name("BM_Ab2/avx512")->Arg(5000)->Arg(20000)->Arg(200000);
#endif
BENCHMARK(BM_Ab2Slots<0>)->Name("BM_Ab2Slots/fused")->Arg(5000)->Arg(20000);
BENCHMARK(BM_Ab2Slots<1>)->Name("BM_Ab2Slots/forced")->Arg(5000)->Arg(20000);
BENCHMARK(BM_Ab2Slots<2>)->Name("BM_Ab2Slots/free_flight")->Arg(5000)->Arg(20000);
BENCHMARK(BM_Ab2Drift)->Arg(16000);
