// The AB2 update (SPEC §4) in ns per grain: the nine components of one grain
// (x, v, w), scalar and SIMD, at the sizes of the active set and of the jet.
#include <benchmark/benchmark.h>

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
BENCHMARK(BM_Ab2Drift)->Arg(16000);
