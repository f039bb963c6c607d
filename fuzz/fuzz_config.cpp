// libFuzzer target over the configuration and sweep parsers (SPEC §11): any
// exception but BadInput, a sanitizer report or a broken round trip is a
// finding. Build and run: fuzz/README.md.
#include <cstddef>
#include <cstdint>

#include "fuzz/fuzz_entry.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  granjet::fuzz::parse_all(data, size);
  return 0;
}
