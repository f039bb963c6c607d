#include "engine/cpu_identity.hpp"

#include <cstdlib>
#include <fstream>

namespace granjet {

CpuIdentity read_cpu_identity(const std::string& cpuinfo) {
  CpuIdentity id;
  std::ifstream in(cpuinfo);
  for (std::string line; std::getline(in, line) && !line.empty();) {
    const auto colon = line.find(':');
    if (colon == std::string::npos || colon == 0) continue;
    const auto key_end = line.find_last_not_of(" \t", colon - 1);
    const std::string key = key_end == std::string::npos ? std::string() : line.substr(0, key_end + 1);
    const auto first = line.find_first_not_of(" \t", colon + 1);
    const std::string value = first == std::string::npos ? std::string() : line.substr(first);
    if (key == "model name") id.model_name = value;
    if (key == "cpu family") id.family = std::strtol(value.c_str(), nullptr, 10);
    if (key == "model") id.model = std::strtol(value.c_str(), nullptr, 10);
  }
  return id;
}

}  // namespace granjet
