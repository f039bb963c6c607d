// Refuses to start on a CPU that lacks an instruction-set extension the
// binary was compiled for (GRANJET_NATIVE=ON builds with -march=native).
// Without it such a binary dies with SIGILL ("Illegal instruction") at the
// first AVX-512 instruction it meets, with no word of why: the build VM of
// this project has been a Zen 5 with AVX-512 one day and a Zen 3 without it
// the next, under the same CPU name, and a binary built on one cluster node
// is often run on another.
#pragma once
#include <cstddef>

namespace granjet {

/// Writes into `out` (comma-separated, NUL-terminated, truncated to
/// out_size) the names in `built` (comma-separated names as cpu_has knows
/// them, e.g. "avx2,fma,avx512f") for which has(name) is false, and
/// returns how many there are. Plain C on purpose: this runs before any
/// other code of the program (see cpu_check.cpp).
int missing_isa(const char* built, bool (*has)(const char* name), char* out, std::size_t out_size);

/// Whether this CPU has the extension, for every name CMakeLists.txt may
/// list (__builtin_cpu_supports, or the CPUID bit for the names it does not
/// know); false for any other name.
bool cpu_has(const char* name);

}  // namespace granjet
