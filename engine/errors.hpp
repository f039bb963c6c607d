// Error classes that map onto the exit codes of SPEC §11.
#pragma once
#include <stdexcept>
#include <string>
#include <vector>

namespace granjet {

/// Bad input: exit status 2. Holds one message per bad key or file, each
/// naming the key or file and what is allowed.
class BadInput : public std::runtime_error {
 public:
  explicit BadInput(std::vector<std::string> messages)
      : std::runtime_error(join(messages)), messages_(std::move(messages)) {}
  explicit BadInput(const std::string& message) : BadInput(std::vector<std::string>{message}) {}
  const std::vector<std::string>& messages() const { return messages_; }

 private:
  static std::string join(const std::vector<std::string>& m) {
    std::string s;
    for (const auto& x : m) s += (s.empty() ? "" : "\n") + x;
    return s;
  }
  std::vector<std::string> messages_;
};

/// Numerical blow-up or another failure of the run itself: exit status 1.
class RunFailure : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace granjet
