// Which CPU this is, as /proc/cpuinfo's first processor entry gives it: for
// the throughput record (/performance) and `granjet info`. The model name
// alone does not tell hosts apart: this project's VM has been "AMD EPYC" as
// a Zen 5 with AVX-512 and as a Zen 3 (family 25, model 1) without it, ~2x
// apart in throughput.
#pragma once
#include <string>

namespace granjet {

struct CpuIdentity {
  std::string model_name;  // "" if unknown
  long family = -1;        // -1 if unknown
  long model = -1;
};

/// Reads the first entry (up to the first blank line) of a cpuinfo file.
CpuIdentity read_cpu_identity(const std::string& cpuinfo = "/proc/cpuinfo");

}  // namespace granjet
