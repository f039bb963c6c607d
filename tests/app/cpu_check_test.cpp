// The start-up refusal of a CPU that lacks an extension the binary was
// compiled for (apps/cpu_check.cpp): its list logic, and the real binary
// refusing to run, with its message and exit status, before writing anything.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>

#include "apps/cpu_check.hpp"

namespace {

bool no_avx512(const char* name) { return std::strncmp(name, "avx512", 6) != 0; }

TEST(CpuCheck, ListsTheBuiltExtensionsThisCpuLacksInTheirOrder) {
  char out[128];
  EXPECT_EQ(granjet::missing_isa("avx2,fma,avx512f,bmi2,avx512bw", &no_avx512, out, sizeof out), 2);
  EXPECT_STREQ(out, "avx512f, avx512bw");
  EXPECT_EQ(granjet::missing_isa("avx2,fma", &no_avx512, out, sizeof out), 0);
  EXPECT_STREQ(out, "");
  EXPECT_EQ(granjet::missing_isa("", &no_avx512, out, sizeof out), 0);  // a portable build
  EXPECT_STREQ(out, "");
}

TEST(CpuCheck, ATooSmallBufferIsTruncatedAndTerminatedButEveryNameCounted) {
  char out[8];
  std::memset(out, 'x', sizeof out);
  EXPECT_EQ(granjet::missing_isa("avx512f,avx512bw,avx512dq", &no_avx512, out, sizeof out), 3);
  EXPECT_EQ(std::strlen(out), sizeof out - 1);
  EXPECT_EQ(std::string(out), "avx512f");
}

TEST(CpuCheck, KnowsTheRunningCpuAndNoUnknownName) {
  __builtin_cpu_init();
  EXPECT_EQ(granjet::cpu_has("avx2"), bool(__builtin_cpu_supports("avx2")));
  EXPECT_EQ(granjet::cpu_has("avx512f"), bool(__builtin_cpu_supports("avx512f")));
  // The CPUID-bit names agree with /proc/cpuinfo's flags.
  std::string flags;
  {
    FILE* f = std::fopen("/proc/cpuinfo", "r");
    char line[8192];
    while (f && flags.empty() && std::fgets(line, sizeof line, f))
      if (std::strncmp(line, "flags", 5) == 0) flags = std::string(" ") + line;
    if (f) std::fclose(f);
  }
  for (const char* name : {"movbe", "f16c", "adx", "sha", "vaes", "rdseed"}) {
    const std::string linux_name = std::strcmp(name, "sha") == 0 ? "sha_ni" : name;
    if (flags.empty()) continue;
    EXPECT_EQ(granjet::cpu_has(name), flags.find(" " + linux_name + " ") != std::string::npos ||
                                          flags.find(" " + linux_name + "\n") != std::string::npos)
        << name;
  }
  EXPECT_FALSE(granjet::cpu_has("no-such-extension"));
  // What this binary was built for runs here (else this test would not run).
  char out[256];
  EXPECT_EQ(granjet::missing_isa(GRANJET_NATIVE_ISA, &granjet::cpu_has, out, sizeof out), 0) << out;
}

// GRANJET_TEST_CPU_LACKS makes the real binary believe its CPU lacks one
// extension it was compiled for.
TEST(CpuCheck, TheBinaryRefusesACpuWithoutAnExtensionItWasBuiltFor) {
  const std::string isa = GRANJET_NATIVE_ISA;
  if (isa.empty()) GTEST_SKIP() << "a portable build (GRANJET_NATIVE=OFF): nothing to refuse";
  const std::string first = isa.substr(0, isa.find(','));
  char tmpl[] = "/tmp/granjet_cpu_XXXXXX";
  const std::filesystem::path dir = mkdtemp(tmpl);
  const std::string out = (dir / "run.h5").string();
  const std::string cmd = "GRANJET_TEST_CPU_LACKS=" + first + " " + GRANJET_BINARY +
                          " run --set jet.grains=200 --set run.steps=10 --quiet --output " + out + " 2>&1";
  std::string text;
  FILE* f = popen(cmd.c_str(), "r");
  char buf[4096];
  while (std::size_t n = fread(buf, 1, sizeof buf, f)) text.append(buf, n);
  const int st = pclose(f);
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 1) << text;
  EXPECT_NE(text.find("uses " + first + ", which this CPU does not have"), std::string::npos) << text;
  EXPECT_NE(text.find("-DGRANJET_NATIVE=OFF"), std::string::npos) << text;
  EXPECT_FALSE(std::filesystem::exists(out));
  EXPECT_TRUE(std::filesystem::is_empty(dir));  // no temporary either
  // A pretence that names no built extension exactly (a part of one, or
  // others around it) refuses nothing.
  const std::string part = first.substr(1);
  for (const std::string& lacks : {std::string(), part, "no-such," + part + ",x" + first, first + "x"}) {
    SCOPED_TRACE(lacks);
    const std::string ok = "GRANJET_TEST_CPU_LACKS='" + lacks + "' " + GRANJET_BINARY + " info > /dev/null 2>&1";
    EXPECT_EQ(WEXITSTATUS(std::system(ok.c_str())), 0);
  }
  // And one that names it among others refuses.
  const std::string among = "GRANJET_TEST_CPU_LACKS=no-such," + first + ",x " + GRANJET_BINARY + " info > /dev/null 2>&1";
  EXPECT_EQ(WEXITSTATUS(std::system(among.c_str())), 1);
  std::filesystem::remove_all(dir);
}

}  // namespace
