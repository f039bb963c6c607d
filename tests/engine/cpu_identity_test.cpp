// read_cpu_identity on cpuinfo files of the shapes Linux writes: tab-padded
// keys, "model" beside "model name", one entry per processor.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <string>

#include "engine/cpu_identity.hpp"

namespace {

std::string write_temp(const std::string& text) {
  char tmpl[] = "/tmp/granjet_cpuinfo_XXXXXX";
  const int fd = mkstemp(tmpl);
  close(fd);
  std::ofstream(tmpl) << text;
  return tmpl;
}

TEST(CpuIdentity, ReadsTheFirstProcessorsNameFamilyAndModel) {
  const std::string path = write_temp(
      "processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 25\nmodel\t\t: 1\n"
      "model name\t: AMD EPYC\nstepping\t: 1\nflags\t\t: fpu avx2\n\n"
      "processor\t: 1\ncpu family\t: 26\nmodel\t\t: 2\nmodel name\t: Other\n\n");
  const auto id = granjet::read_cpu_identity(path);
  EXPECT_EQ(id.model_name, "AMD EPYC");
  EXPECT_EQ(id.family, 25);  // not the second entry's 26
  EXPECT_EQ(id.model, 1);    // "model", not "model name"
  std::remove(path.c_str());
}

TEST(CpuIdentity, MissingFieldsAndFilesAreUnknown) {
  const std::string path = write_temp("processor\t: 0\nFeatures\t: fp asimd\nCPU implementer\t: 0x41\n\n");
  const auto id = granjet::read_cpu_identity(path);  // an ARM-like entry
  EXPECT_EQ(id.model_name, "");
  EXPECT_EQ(id.family, -1);
  EXPECT_EQ(id.model, -1);
  std::remove(path.c_str());
  const auto none = granjet::read_cpu_identity("/nonexistent/cpuinfo");
  EXPECT_EQ(none.family, -1);
  EXPECT_EQ(none.model_name, "");
}

}  // namespace
