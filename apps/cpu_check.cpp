// Compiled for the baseline x86-64 (CMakeLists.txt), whatever the rest of
// the program is compiled for, and kept free of C++ library templates: an
// inline template instantiated here and in a -march=native file is one
// symbol, and the linker may keep the AVX-512 copy. GRANJET_NATIVE_ISA is
// the list of extensions `-march=native` enabled at configure time.
#include "apps/cpu_check.hpp"

#include <unistd.h>
#if defined(__x86_64__) || defined(__i386__)
#include <cpuid.h>
#endif

#include <cstdio>
#include <cstdlib>
#include <cstring>

#ifndef GRANJET_NATIVE_ISA
#define GRANJET_NATIVE_ISA ""
#endif

namespace granjet {

bool cpu_has(const char* n) {
#if defined(__x86_64__) || defined(__i386__)
  // Extensions __builtin_cpu_supports does not name (in both g++ 12 and
  // clang 14), from their CPUID bits. Without LZCNT an lzcnt runs as bsr:
  // wrong results, not SIGILL.
  struct Bit {
    const char* name;
    unsigned leaf, sub;
    int reg;  // eax, ebx, ecx, edx
    unsigned bit;
  };
  static const Bit bits[] = {
      {"lzcnt", 0x80000001u, 0, 2, 5}, {"movbe", 1, 0, 2, 22},     {"f16c", 1, 0, 2, 29},
      {"rdrnd", 1, 0, 2, 30},          {"rdseed", 7, 0, 1, 18},    {"adx", 7, 0, 1, 19},
      {"sha", 7, 0, 1, 29},            {"vaes", 7, 0, 2, 9},       {"avxvnni", 7, 1, 0, 4},
      {"avx512fp16", 7, 0, 3, 23},     {"avx512vp2intersect", 7, 0, 3, 8},
  };
  for (const Bit& b : bits) {
    if (std::strcmp(n, b.name) != 0) continue;
    unsigned r[4] = {0, 0, 0, 0};
    if (!__get_cpuid_count(b.leaf, b.sub, &r[0], &r[1], &r[2], &r[3])) return false;
    return (r[b.reg] >> b.bit) & 1u;
  }
  __builtin_cpu_init();
#define GRANJET_ISA(name) \
  if (std::strcmp(n, name) == 0) return __builtin_cpu_supports(name);
  GRANJET_ISA("sse3") GRANJET_ISA("ssse3") GRANJET_ISA("sse4.1") GRANJET_ISA("sse4.2") GRANJET_ISA("sse4a")
  GRANJET_ISA("popcnt") GRANJET_ISA("avx") GRANJET_ISA("avx2") GRANJET_ISA("fma") GRANJET_ISA("fma4")
  GRANJET_ISA("xop") GRANJET_ISA("bmi") GRANJET_ISA("bmi2") GRANJET_ISA("aes") GRANJET_ISA("pclmul")
  GRANJET_ISA("vpclmulqdq") GRANJET_ISA("gfni") GRANJET_ISA("avx512f") GRANJET_ISA("avx512vl")
  GRANJET_ISA("avx512bw") GRANJET_ISA("avx512dq") GRANJET_ISA("avx512cd") GRANJET_ISA("avx512vbmi")
  GRANJET_ISA("avx512vbmi2") GRANJET_ISA("avx512ifma") GRANJET_ISA("avx512vnni") GRANJET_ISA("avx512bitalg")
  GRANJET_ISA("avx512vpopcntdq") GRANJET_ISA("avx512bf16")
#undef GRANJET_ISA
#endif
  (void)n;
  return false;
}

int missing_isa(const char* built, bool (*has)(const char*), char* out, std::size_t out_size) {
  int count = 0;
  std::size_t used = 0;
  if (out_size > 0) out[0] = '\0';
  char name[32];
  for (const char* p = built; *p;) {
    const char* end = std::strchr(p, ',');
    const std::size_t len = end ? std::size_t(end - p) : std::strlen(p);
    if (len > 0 && len < sizeof name) {
      std::memcpy(name, p, len);
      name[len] = '\0';
      if (!has(name)) {
        if (used + 1 < out_size) {  // room for at least one more character
          const int w = std::snprintf(out + used, out_size - used, "%s%s", count ? ", " : "", name);
          if (w > 0) used = std::size_t(w) < out_size - used ? used + std::size_t(w) : out_size - 1;
        }
        ++count;
      }
    }
    p += len;
    if (*p == ',') ++p;
  }
  return count;
}

namespace {

// GRANJET_TEST_CPU_LACKS (tests only): extensions to treat as absent.
bool has_or_pretend(const char* name) {
  if (const char* lacks = std::getenv("GRANJET_TEST_CPU_LACKS")) {
    const std::size_t n = std::strlen(name);
    for (const char* p = lacks; (p = std::strstr(p, name)) != nullptr; p += n)
      if ((p == lacks || p[-1] == ',') && (p[n] == ',' || p[n] == '\0')) return false;
  }
  return cpu_has(name);
}

// Before every other initializer of the program (priority 101 sorts first
// in .init_array): nothing compiled for the native CPU has run yet.
__attribute__((constructor(101))) void refuse_a_cpu_without_the_built_isa() {
  char missing[512];
  if (missing_isa(GRANJET_NATIVE_ISA, &has_or_pretend, missing, sizeof missing) == 0) return;
  std::fprintf(stderr,
               "granjet: error: this binary was compiled for the CPU of the machine it was built on "
               "(CMake option GRANJET_NATIVE=ON, -march=native) and uses %s, which this CPU does not have. "
               "Configure and build it again on this machine (bash scripts/setup.sh test, or cmake -S . -B build "
               "&& cmake --build build), or configure it with -DGRANJET_NATIVE=OFF for a build that runs on any "
               "x86-64 CPU (scalar kernels).\n",
               missing);
  _exit(1);
}

}  // namespace
}  // namespace granjet
