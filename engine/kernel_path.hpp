// Which SIMD kernels a run uses (run.kernel, SPEC §11): every path gives the
// same results bit for bit; the choice only changes the time.
#pragma once
#include <vector>

#include "engine/config.hpp"

namespace granjet {

enum class KernelPath { Scalar, Avx2, Avx512 };
/// The kernel paths this build was compiled with, best first.
std::vector<KernelPath> available_kernel_paths();
const char* kernel_path_name(KernelPath k);
/// Resolves run.kernel; throws BadInput naming run.kernel if unavailable.
KernelPath resolve_kernel(KernelChoice choice);

}  // namespace granjet
