// The shipped unit passes `systemd-analyze verify` and its offline security exposure stays at
// or under 2.5. verify needs the ExecStart binary to exist, so it checks a copy of the unit
// pointing at the freshly built imu-fusiond (everything else unchanged); the security figure
// is taken from the shipped file itself. Skipped only where systemd-analyze is not installed.
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>

#include "tests/support/environment.hpp"

namespace {

namespace fs = std::filesystem;

using imu::test::env_or_empty;

// Runs a shell command; returns its exit status and combined output.
int run(const std::string& command, std::string& output) {
  output.clear();
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return -1;
  char buffer[4096];
  while (std::fgets(buffer, sizeof buffer, pipe) != nullptr) output += buffer;
  const int status = ::pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string systemd_analyze() {
  for (const char* candidate : {"/usr/bin/systemd-analyze", "/bin/systemd-analyze"})
    if (::access(candidate, X_OK) == 0) return candidate;
  return "";
}

std::string unit_path() { return env_or_empty("IMU_SOURCE_DIR") + "/systemd/imu-fusiond.service"; }

TEST(SystemdUnit, VerifiesClean) {
  const std::string tool = systemd_analyze();
  if (tool.empty()) GTEST_SKIP() << "systemd-analyze not installed";
  std::ifstream in(unit_path());
  ASSERT_TRUE(in) << unit_path();
  std::stringstream text;
  text << in.rdbuf();
  std::string unit = text.str();
  const std::string installed = "ExecStart=/usr/sbin/imu-fusiond ";
  const auto at = unit.find(installed);
  ASSERT_NE(at, std::string::npos) << "the unit should start /usr/sbin/imu-fusiond";
  unit.replace(at, installed.size(), "ExecStart=" + env_or_empty("IMU_FUSIOND") + " ");
  char pattern[] = "/tmp/imu-unit-XXXXXX";
  const std::string dir = ::mkdtemp(pattern);
  const std::string copy = dir + "/imu-fusiond.service";
  { std::ofstream(copy) << unit; }
  std::string output;
  // --man=no: the man page is installed with the package, not in the build tree.
  const int rc = run(tool + " verify --man=no " + copy, output);
  std::error_code ec;
  fs::remove_all(dir, ec);
  EXPECT_EQ(rc, 0) << output;
  EXPECT_EQ(output.find("imu-fusiond.service:"), std::string::npos) << "warnings about the unit:\n" << output;
}

TEST(SystemdUnit, SecurityExposureAtMost2Point5) {
  const std::string tool = systemd_analyze();
  if (tool.empty()) GTEST_SKIP() << "systemd-analyze not installed";
  std::string output;
  const int rc = run(tool + " security --offline=yes --no-pager " + unit_path(), output);
  ASSERT_EQ(rc, 0) << output;
  const std::regex overall("Overall exposure level for imu-fusiond\\.service: ([0-9]+\\.[0-9])");
  std::smatch match;
  ASSERT_TRUE(std::regex_search(output, match, overall)) << output;
  const double exposure = std::stod(match[1].str());
  std::printf("systemd-analyze security --offline=yes: exposure %.1f\n", exposure);
  EXPECT_LE(exposure, 2.5);
}

}  // namespace
