// The fuzz target's entry point (fuzz/fuzz_entry.hpp) in the ordinary suite:
// the seeds and the malformed-input corpus replayed, then a bounded,
// deterministic mutation run; only BadInput may come out of the parsers.
#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <iterator>

#include "engine/jet.hpp"
#include "fuzz/fuzz_entry.hpp"
#include "tests/reliability/harness.hpp"

namespace granjet::reliability {
namespace {

std::vector<std::string> inputs() {
  std::vector<std::string> out;
  const fs::path src(GRANJET_SOURCE_DIR);
  for (const char* d : {"fuzz/corpus", "tests/corpus/config", "tests/corpus/sweep"})
    for (const auto& e : fs::directory_iterator(src / d)) {
      std::ifstream in(e.path(), std::ios::binary);
      out.emplace_back(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    }
  return out;
}

int feed(const std::string& s) { return fuzz::parse_all(reinterpret_cast<const std::uint8_t*>(s.data()), s.size()); }

TEST(FuzzReplay, SeedsAndCorpusRaiseOnlyBadInput) {
  const auto all = inputs();
  ASSERT_GE(all.size(), 50u);
  int accepted = 0;
  for (const auto& s : all) {
    try {
      accepted += feed(s);
    } catch (const std::exception& e) {
      ADD_FAILURE() << "not BadInput: " << e.what() << "\ninput:\n" << s;
    }
  }
  EXPECT_GT(accepted, 0) << "the seeds are valid inputs";
}

// Byte flips, insertions of TOML punctuation, deletions and splices of the
// seeds: a few thousand inputs in a few seconds, the same on every machine.
TEST(FuzzReplay, DeterministicMutationsRaiseOnlyBadInput) {
  const auto seeds = inputs();
  SplitMix64 rng(20240611);
  auto below = [&](std::size_t n) { return n == 0 ? 0 : std::size_t(rng.next() % n); };
  const std::string tokens[] = {"[", "]", "=", "\"", "'", "{", "}", ",", ".", "\n", "nan", "inf", "-", "1e999",
                                "9223372036854775807", "0x", "[[", "\"jet.seed\" = ", "from = ", "[axes]\n",
                                "[set]\n", "\"\"\"", "#", "\\u0000", "true", "2024-01-01T00:00:00Z"};
  const auto t0 = std::chrono::steady_clock::now();
  int n = 0;
  for (; n < 4000 && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(20); ++n) {
    std::string s = seeds[below(seeds.size())];
    for (int m = 0, k = 1 + int(below(4)); m < k; ++m) {
      const std::size_t at = below(s.size() + 1);
      switch (below(4)) {
        case 0:
          if (!s.empty()) s[std::min(at, s.size() - 1)] = char(rng.next());
          break;
        case 1: s.insert(at, tokens[below(std::size(tokens))]); break;
        case 2: s.erase(at, below(8)); break;
        default: {
          const std::string& o = seeds[below(seeds.size())];
          const std::size_t from = below(o.size() + 1);
          s.insert(at, o.substr(from, below(64)));
        }
      }
    }
    try {
      feed(s);
    } catch (const std::exception& e) {
      ADD_FAILURE() << "not BadInput: " << e.what() << "\ninput:\n" << s;
      break;
    }
  }
  RecordProperty("inputs", n);
}

}  // namespace
}  // namespace granjet::reliability
