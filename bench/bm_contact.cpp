// The contact kernel (SPEC §3) in ns per touching pair: scalar, avx2 and
// avx512 over the same random touching pairs (SoA in, SoA out).
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdint>
#include <vector>

#include "engine/jet.hpp"
#include "kernels/contact.hpp"

namespace {

using granjet::kernels::ContactParams;
using granjet::kernels::PairState;
using granjet::kernels::Vec3;

struct Pairs {
  std::size_t n = 0;
  std::vector<double> in[12], out[9];
};

// n touching pairs with overlaps up to 0.05 d, O(1) relative velocities and
// spins, half of them with a tangential history (some slipping).
const Pairs& pairs(std::size_t n) {
  static Pairs p;
  if (p.n == n) return p;
  p.n = n;
  granjet::SplitMix64 g(7);
  auto u = [&](double lo, double hi) { return lo + (hi - lo) * double(g.next() >> 11) * 0x1.0p-53; };
  for (auto& a : p.in) a.assign(n, 0.0);
  for (auto& a : p.out) a.assign(n, 0.0);
  for (std::size_t k = 0; k < n; ++k) {
    const double th = u(0, M_PI), ph = u(0, 2 * M_PI), r = 1.0 - u(0, 0.05);
    p.in[0][k] = r * std::sin(th) * std::cos(ph), p.in[1][k] = r * std::sin(th) * std::sin(ph), p.in[2][k] = r * std::cos(th);
    for (int c = 3; c < 9; ++c) p.in[c][k] = u(-1, 1);
    if (k % 2) for (int c = 9; c < 12; ++c) p.in[c][k] = u(-0.01, 0.01);
  }
  return p;
}

ContactParams params() {
  ContactParams c;
  c.k_n = 498, c.eta_n = 2.88, c.k_t = 0.2 * 498, c.eta_t = 1.44, c.mu = 0.2, c.dt = 0.002;
  return c;
}

template <class T>
void BM_Contact(benchmark::State& st) {
  const std::size_t n = std::size_t(st.range(0));
  Pairs p = pairs(n);  // a copy: the history is advanced in place
  const ContactParams cp = params();
  constexpr std::size_t W = [] {
    if constexpr (std::is_same_v<T, double>) return std::size_t(1); else return std::size_t(T::size);
  }();
  for (auto _ : st) {
    for (std::size_t k = 0; k + W <= n; k += W) {
      using granjet::kernels::load;
      using granjet::kernels::store;
      PairState<T> s{{load<T>(&p.in[0][k]), load<T>(&p.in[1][k]), load<T>(&p.in[2][k])},
                     {load<T>(&p.in[3][k]), load<T>(&p.in[4][k]), load<T>(&p.in[5][k])},
                     {load<T>(&p.in[6][k]), load<T>(&p.in[7][k]), load<T>(&p.in[8][k])}};
      Vec3<T> h{load<T>(&p.in[9][k]), load<T>(&p.in[10][k]), load<T>(&p.in[11][k])};
      const auto f = granjet::kernels::contact_force<T>(cp, s, h);
      store<T>(&p.out[0][k], f.f.x), store<T>(&p.out[1][k], f.f.y), store<T>(&p.out[2][k], f.f.z);
      store<T>(&p.out[3][k], f.torque.x), store<T>(&p.out[4][k], f.torque.y), store<T>(&p.out[5][k], f.torque.z);
      store<T>(&p.in[9][k], h.x), store<T>(&p.in[10][k], h.y), store<T>(&p.in[11][k], h.z);
    }
    benchmark::ClobberMemory();
  }
  st.counters["ns_per_pair"] =
      benchmark::Counter(double(n) * 1e-9, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

}  // namespace

BENCHMARK(BM_Contact<double>)->Name("BM_Contact/scalar")->Arg(1024)->Arg(65536);
#if defined(__AVX2__)
BENCHMARK(BM_Contact<xsimd::batch<double, xsimd::avx2>>)->Name("BM_Contact/avx2")->Arg(1024)->Arg(65536);
#endif
#if defined(__AVX512F__)
BENCHMARK(BM_Contact<xsimd::batch<double, xsimd::avx512f>>)->Name("BM_Contact/avx512")->Arg(1024)->Arg(65536);
#endif
