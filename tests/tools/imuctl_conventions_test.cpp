// imuctl's conventions: every subcommand has --help with an example, --version
// works, an unknown subcommand is a usage error (2), and a daemon that is not there gives 69
// with the socket path and how to start the daemon. The manual pages (imuctl.1, imu-fusiond.8)
// describe every option the programs' --help lists, and render without groff warnings.
#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <utility>
#include <regex>
#include <sstream>

#include "tests/tools/imuctl_test_support.hpp"

namespace imu::tools {
namespace {

using namespace testing_support;

class ImuctlConventions : public test::ImuctlTest {};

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

// The long options of a --help text: "--name" at the start of an option line or after a comma.
std::vector<std::string> long_options(const std::string& help) {
  std::vector<std::string> names;
  const std::regex option(R"(^\s+(?:-[a-zA-Z],)?(--[a-z][a-z0-9-]*))");
  std::stringstream ss(help);
  std::string line;
  while (std::getline(ss, line)) {
    std::smatch m;
    if (std::regex_search(line, m, option) && m[1] != "--help") names.push_back(m[1]);
  }
  return names;
}

// A manual page of the source tree as text: roff's "\-" is a hyphen, font escapes dropped.
std::string man_page_text(const std::string& page) {
  const std::string text = std::regex_replace(slurp(source_file(page)), std::regex(R"(\\f[BIRP])"), "");
  return std::regex_replace(text, std::regex(R"(\\-)"), "-");
}

bool names_option(const std::string& text, const std::string& option) {
  return std::regex_search(text, std::regex(option + "(?![a-z0-9-])"));
}

// The page's ".SS imuctl NAME ..." sections by NAME.
std::map<std::string, std::string> subcommand_sections(const std::string& page) {
  std::map<std::string, std::string> sections;
  const std::regex header(R"(^\.SS imuctl ([a-z]+))");
  std::stringstream ss(page);
  std::string line, current;
  while (std::getline(ss, line)) {
    std::smatch m;
    if (line.rfind(".SH", 0) == 0) current.clear();
    if (std::regex_search(line, m, header))
      current = m[1];
    else if (!current.empty())
      sections[current] += line + "\n";
  }
  return sections;
}

TEST_F(ImuctlConventions, ManPageDescribesEveryOptionOfEverySubcommand) {
  const std::string page = man_page_text("tools/imuctl/imuctl.1");
  ASSERT_NE(page.find(".TH IMUCTL 1"), std::string::npos);
  const std::map<std::string, std::string> sections = subcommand_sections(page);
  const RunResult top = run_program(dir_, {imuctl_, "--help"});
  ASSERT_EQ(top.exit_code, 0);
  const std::vector<std::string> names = subcommands(top.out);
  ASSERT_GE(names.size(), 9u);
  for (const std::string& name : names) {
    ASSERT_TRUE(sections.count(name)) << "imuctl.1 has no section .SS imuctl " << name;
    const RunResult help = run_program(dir_, {imuctl_, name, "--help"});
    ASSERT_EQ(help.exit_code, 0) << name;
    // (command, its --help): nested subcommands (calibrate mag/gyro/accel) share their parent's section.
    std::vector<std::pair<std::string, std::string>> helps;
    const std::vector<std::string> nested = subcommands(help.out);
    if (nested.empty()) helps.emplace_back(name, help.out);
    for (const std::string& sub : nested) {
      const RunResult r = run_program(dir_, {imuctl_, name, sub, "--help"});
      ASSERT_EQ(r.exit_code, 0) << name << " " << sub;
      helps.emplace_back(name + " " + sub, r.out);
    }
    for (const auto& [command, text] : helps) {
      const std::vector<std::string> options = long_options(text);
      EXPECT_FALSE(options.empty()) << command;
      for (const std::string& option : options)
        EXPECT_TRUE(names_option(sections.at(name), option))
            << "imuctl.1, section " << name << " (" << command << "): " << option;
    }
  }
}

TEST_F(ImuctlConventions, DaemonManPageDescribesEveryOption) {
  const std::string page = man_page_text("daemon/imu-fusiond.8");
  const std::size_t options_at = page.find(".SH OPTIONS");
  ASSERT_NE(options_at, std::string::npos);
  const std::string options_section = page.substr(options_at, page.find(".SH", options_at + 1) - options_at);
  const RunResult r = run_program(dir_, {env_or_empty("IMU_FUSIOND"), "--help"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::vector<std::string> options = long_options(r.out);
  EXPECT_GE(options.size(), 6u) << r.out;
  for (const std::string& option : options)
    EXPECT_TRUE(names_option(options_section, option)) << "imu-fusiond.8, OPTIONS: " << option;
}

TEST_F(ImuctlConventions, ManPagesRenderWithoutWarnings) {
  if (!fs::exists("/usr/bin/groff")) GTEST_SKIP() << "no groff (Debian package groff-base)";
  for (const char* page : {"tools/imuctl/imuctl.1", "daemon/imu-fusiond.8"}) {
    const RunResult r =
        run_program(dir_, {"/usr/bin/groff", "-man", "-Tutf8", "-ww", "-z", source_file(page).string()});
    EXPECT_EQ(r.exit_code, 0) << page;
    EXPECT_TRUE(r.err.empty()) << page << ":\n" << r.err;
  }
}

TEST_F(ImuctlConventions, NoColourWhenNotATerminal) {
  // stdout is a file here: no escape sequences even from the human-readable outputs.
  const RunResult r = run_program(dir_, {imuctl_, "--help"});
  EXPECT_EQ(r.out.find('\033'), std::string::npos);
}

}  // namespace
}  // namespace imu::tools
