// Shared by the reliability tests (tests/reliability/): run the real binary,
// temporary folders, hand-made snapshot files for --initial.
#pragma once
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "engine/io_hdf5.hpp"

namespace granjet::reliability {

namespace fs = std::filesystem;

struct Proc {
  int status;          // exit status, or 128 + signal
  std::string output;  // stdout and stderr together
};

/// Runs a shell command, stdout and stderr captured together.
inline Proc sh(const std::string& cmd) {
  Proc p{0, {}};
  FILE* f = popen((cmd + " 2>&1").c_str(), "r");
  char buf[4096];
  while (std::size_t n = fread(buf, 1, sizeof buf, f)) p.output.append(buf, n);
  const int st = pclose(f);
  p.status = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
  return p;
}

inline const std::string kBinary = GRANJET_BINARY;
inline Proc granjet(const std::string& args) { return sh(kBinary + " " + args); }

class TempDir {
 public:
  TempDir() {
    char tmpl[] = "/tmp/granjet_rel_XXXXXX";
    path_ = mkdtemp(tmpl);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  std::string operator/(const std::string& name) const { return (fs::path(path_) / name).string(); }
  const std::string& path() const { return path_; }
  /// Every file and folder below, relative, sorted.
  std::set<std::string> listing() const {
    std::set<std::string> out;
    for (const auto& e : fs::recursive_directory_iterator(path_))
      out.insert(fs::relative(e.path(), path_).string());
    return out;
  }

 private:
  std::string path_;
};

/// A snapshot group as --initial reads it (SPEC §11).
struct Snapshot {
  std::vector<std::int64_t> id, type;
  std::vector<double> x, v, w;  // N x 3
  std::optional<double> t = 2.0;
  std::size_t size() const { return id.size(); }
  void add(std::int64_t i, std::array<double, 3> xi, std::array<double, 3> vi = {0, 0, -1}, std::int64_t ty = 0) {
    id.push_back(i);
    type.push_back(ty);
    x.insert(x.end(), xi.begin(), xi.end());
    v.insert(v.end(), vi.begin(), vi.end());
    w.insert(w.end(), {0.0, 0.0, 0.0});
  }
};

/// n^3 grains on a cubic lattice of spacing 1.05 d above the target plane, falling at u0.
inline Snapshot grain_block(int n) {
  Snapshot s;
  std::int64_t k = 0;
  for (int a = 0; a < n; ++a)
    for (int b = 0; b < n; ++b)
      for (int c = 0; c < n; ++c) s.add(k++, {1.05 * (a - 0.5 * (n - 1)), 1.05 * (b - 0.5 * (n - 1)), 3.0 + 1.05 * c});
  return s;
}

/// Writes `s` as GROUP of a new file; datasets named in `skip` are left out.
inline void write_snapshot(const std::string& path, const Snapshot& s, const std::string& group = "final",
                           const std::set<std::string>& skip = {}) {
  h5::quiet_errors();
  auto f = h5::File::create(path);
  auto g = f.group(group);
  // N x 3 where the length allows it, else 1-D (a malformed snapshot).
  auto shape = [](const std::vector<double>& a) {
    return a.size() % 3 ? std::vector<hsize_t>{a.size()} : std::vector<hsize_t>{a.size() / 3, 3};
  };
  if (!skip.count("id")) g.write("id", s.id, "1", "particle id");
  if (!skip.count("type")) g.write("type", s.type, "1", "0 grain, 1 wall particle");
  if (!skip.count("x")) g.write("x", s.x, "d", "position", shape(s.x));
  if (!skip.count("v")) g.write("v", s.v, "u0", "velocity", shape(s.v));
  if (!skip.count("w")) g.write("w", s.w, "u0/d", "angular velocity", shape(s.w));
  if (s.t) g.attr("t", *s.t);
  f.flush();
}

/// Lines of a process's output, without empty ones.
inline std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  std::size_t b = 0;
  while (b < text.size()) {
    const std::size_t e = std::min(text.find('\n', b), text.size());
    if (e > b) out.push_back(text.substr(b, e - b));
    b = e + 1;
  }
  return out;
}

}  // namespace granjet::reliability
