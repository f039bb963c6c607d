// The fuzz target's entry point (fuzz/fuzz_config.cpp), shared with the
// corpus replay test: configuration text + resolve, --set lines and sweep
// text (SPEC §11). BadInput is the only exception a parser may throw.
#pragma once
#include <cstddef>
#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "engine/config.hpp"
#include "engine/errors.hpp"
#include "engine/sweep.hpp"

namespace granjet::fuzz {

/// A property of the parsers that does not hold: as much a finding as a crash.
struct PropertyViolated : std::logic_error {
  using std::logic_error::logic_error;
};

/// A resolved configuration's canonical text must read back to the same
/// configuration and hash (it is what run files store and resume from).
inline void check_round_trip(const Config& cfg) {
  const Config back = config_from_canonical(canonical_text(cfg));
  if (!(back == cfg) || config_hash(back) != config_hash(cfg))
    throw PropertyViolated("canonical_text does not read back to the same configuration:\n" + canonical_text(cfg));
}

/// Feeds one input to every parser. Returns how many accepted it; BadInput
/// is caught, anything else (or a crash) escapes.
inline int parse_all(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  int accepted = 0;
  try {
    ConfigBuilder b;
    b.text(text, "fuzz.toml");
    check_round_trip(b.resolve());
    ++accepted;
  } catch (const BadInput&) {
  }
  try {
    // A relative `config` resolves into a folder that does not exist: the
    // fuzzer reads no file of the machine.
    const Sweep sw = load_sweep_text(text, "/nonexistent/granjet-fuzz/sweep.toml");
    for (std::size_t r = 0; r < sw.runs.size() && r < 4; ++r) check_round_trip(sw.runs[r].cfg);
    ++accepted;
  } catch (const BadInput&) {
  }
  // Each of the first lines as a --set, in order, then one resolve if any
  // was taken (toml11 is slow: ~1 ms a parse, so no needless round trips).
  ConfigBuilder b;
  int taken = 0;
  std::size_t begin = 0;
  for (int line = 0; line < 16 && begin < text.size(); ++line) {
    const std::size_t end = std::min(text.find('\n', begin), text.size());
    try {
      b.set(text.substr(begin, end - begin));
      ++taken;
    } catch (const BadInput&) {
    }
    begin = end + 1;
  }
  try {
    if (taken > 0) {
      check_round_trip(b.resolve());
      ++accepted;
    }
  } catch (const BadInput&) {
  }
  return accepted;
}

}  // namespace granjet::fuzz
