// imuctl's conventions (issue 5 item 8): every subcommand has --help with an example, --version
// works, an unknown subcommand is a usage error (2), and a daemon that is not there gives 69
// with the socket path and how to start the daemon.
#include <gtest/gtest.h>

#include <algorithm>
#include <regex>
#include <sstream>

#include "tests/tools/imuctl_test_support.hpp"

namespace imu::tools {
namespace {

using namespace testing_support;

class ImuctlConventions : public ::testing::Test {
 protected:
  void SetUp() override {
    imuctl_ = env_or_empty("IMUCTL");
    if (imuctl_.empty() || !fs::exists(imuctl_)) GTEST_SKIP() << "IMUCTL not set";
    dir_ = make_temp_dir("imuctl-conventions");
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }
  std::string imuctl_;
  fs::path dir_;
};

// The subcommand names listed under "Subcommands:" in `imuctl --help`.
std::vector<std::string> subcommands(const std::string& help) {
  std::vector<std::string> names;
  const std::size_t start = help.find("Subcommands:");
  if (start == std::string::npos) return names;
  std::stringstream ss(help.substr(start));
  std::string line;
  std::getline(ss, line);
  const std::regex entry(R"(^\s+([a-z][a-z0-9-]*)\s)");
  while (std::getline(ss, line)) {
    if (line.empty()) break;
    std::smatch m;
    if (std::regex_search(line, m, entry)) names.push_back(m[1]);
  }
  return names;
}

TEST_F(ImuctlConventions, EverySubcommandHasHelpWithAnExample) {
  const RunResult top = run_program(dir_, {imuctl_, "--help"});
  ASSERT_EQ(top.exit_code, 0);
  const std::vector<std::string> names = subcommands(top.out);
  for (const char* required : {"status", "calibrate", "echo", "record", "replay", "simulate", "allan", "plot", "view"})
    EXPECT_NE(std::find(names.begin(), names.end(), required), names.end()) << required << " in:\n" << top.out;
  for (const std::string& name : names) {
    const RunResult r = run_program(dir_, {imuctl_, name, "--help"});
    EXPECT_EQ(r.exit_code, 0) << name;
    EXPECT_NE(r.out.find("Example"), std::string::npos) << name << " --help has no example:\n" << r.out;
    EXPECT_TRUE(r.err.empty()) << name << ": help goes to stdout";
  }
}

TEST_F(ImuctlConventions, VersionAndUsageErrors) {
  const RunResult v = run_program(dir_, {imuctl_, "--version"});
  EXPECT_EQ(v.exit_code, 0);
  EXPECT_EQ(v.out.rfind("imuctl ", 0), 0u) << v.out;
  EXPECT_EQ(run_program(dir_, {imuctl_, "nosuch"}).exit_code, 2);
  EXPECT_EQ(run_program(dir_, {imuctl_}).exit_code, 2);
  EXPECT_EQ(run_program(dir_, {imuctl_, "status", "--no-such-option"}).exit_code, 2);
}

TEST_F(ImuctlConventions, DaemonDownExits69WithThePathAndHowToStart) {
  const std::string socket = (dir_ / "absent.sock").string();
  const RunResult r = run_program(dir_, {imuctl_, "status", "--socket", socket});
  EXPECT_EQ(r.exit_code, 69);
  EXPECT_NE(r.err.find(socket), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("imu-fusiond --config"), std::string::npos) << r.err;
  EXPECT_TRUE(r.out.empty()) << "nothing on stdout: " << r.out;
}

TEST_F(ImuctlConventions, NoColourWhenNotATerminal) {
  // stdout is a file here: no escape sequences even from the human-readable outputs.
  const RunResult r = run_program(dir_, {imuctl_, "--help"});
  EXPECT_EQ(r.out.find('\033'), std::string::npos);
}

}  // namespace
}  // namespace imu::tools
