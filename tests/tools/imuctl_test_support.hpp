// Helpers for the imuctl end-to-end tests: run imuctl and collect its output, start the
// daemon on the simulated board on a test's own DDS domain and stop it again.
#pragma once

#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fcntl.h>

#include <chrono>
#include <limits>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/support/environment.hpp"

extern char** environ;

namespace imu::tools::testing_support {

namespace fs = std::filesystem;

struct RunResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};

inline std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

using imu::test::env_or_empty;

// A file of the source tree (IMU_SOURCE_DIR), e.g. source_file("config/sim.yaml").
inline fs::path source_file(const std::string& relative) { return fs::path(env_or_empty("IMU_SOURCE_DIR")) / relative; }

inline fs::path make_temp_dir(const std::string& stem) {
  std::string tmpl = (fs::temp_directory_path() / (stem + "-XXXXXX")).string();
  if (::mkdtemp(tmpl.data()) == nullptr) return {};
  return tmpl;
}

// Runs `program args...` (no shell), stdout/stderr into files in `dir`, with a time limit.
inline RunResult run_program(const fs::path& dir, const std::vector<std::string>& argv, int timeout_s = 120) {
  const fs::path out = dir / "run-stdout.txt";
  const fs::path err = dir / "run-stderr.txt";
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&actions, 2, err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  std::vector<std::string> args = argv;
  std::vector<char*> cargv;
  for (std::string& a : args) cargv.push_back(a.data());
  cargv.push_back(nullptr);
  pid_t pid = 0;
  RunResult r;
  if (posix_spawn(&pid, args[0].c_str(), &actions, nullptr, cargv.data(), environ) != 0) {
    posix_spawn_file_actions_destroy(&actions);
    return r;
  }
  posix_spawn_file_actions_destroy(&actions);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(timeout_s);
  int status = 0;
  while (true) {
    const pid_t done = ::waitpid(pid, &status, WNOHANG);
    if (done == pid) break;
    if (std::chrono::steady_clock::now() > deadline) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      ADD_FAILURE() << args[0] << " did not finish within " << timeout_s << " s";
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = slurp(out);
  r.err = slurp(err);
  return r;
}

// A config for the simulated board on DDS domain `domain`: config/sim.yaml plus a dds section
// and the given extra YAML (top-level keys config/sim.yaml does not have).
inline fs::path write_sim_config(const fs::path& dir, int domain, const std::string& extra = "") {
  const fs::path p = dir / "sim-test.yaml";
  std::ofstream out(p);
  out << slurp(source_file("config/sim.yaml")) << "\ndds:\n  domain_id: " << domain << "\n" << extra;
  return p;
}

// imu-fusiond on the simulated board; SIGTERM and wait in the destructor.
class DaemonProcess {
 public:
  DaemonProcess(const fs::path& dir, const fs::path& config, const std::vector<std::string>& sets = {}) {
    std::vector<std::string> args{env_or_empty("IMU_FUSIOND"),
                                  "--config",
                                  config.string(),
                                  "--state-directory",
                                  (dir / "state").string(),
                                  "--socket",
                                  (dir / "ctl.sock").string()};
    for (const std::string& s : sets) {
      args.push_back("--set");
      args.push_back(s);
    }
    fs::create_directories(dir / "state");
    const fs::path log = dir / "daemon.log";
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&actions, 1, 2);
    std::vector<char*> cargv;
    for (std::string& a : args) cargv.push_back(a.data());
    cargv.push_back(nullptr);
    if (posix_spawn(&pid_, args[0].c_str(), &actions, nullptr, cargv.data(), environ) != 0) pid_ = -1;
    posix_spawn_file_actions_destroy(&actions);
    log_ = log;
  }
  ~DaemonProcess() { stop(); }
  DaemonProcess(const DaemonProcess&) = delete;
  DaemonProcess& operator=(const DaemonProcess&) = delete;

  bool running() const { return pid_ > 0 && ::waitpid(pid_, nullptr, WNOHANG) == 0; }
  std::string log() const { return slurp(log_); }
  void stop() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGTERM);
    int status = 0;
    for (int i = 0; i < 500 && ::waitpid(pid_, &status, WNOHANG) == 0; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (::waitpid(pid_, &status, WNOHANG) == 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, &status, 0);
    }
    pid_ = -1;
  }

 private:
  pid_t pid_ = -1;
  fs::path log_;
};

// Waits (bounded) until `imuctl echo attitude --once` receives a sample on `domain`.
inline bool wait_until_publishing(const fs::path& dir, int domain, int timeout_s = 30) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(timeout_s);
  while (std::chrono::steady_clock::now() < deadline) {
    const RunResult r = run_program(
        dir,
        {env_or_empty("IMUCTL"), "echo", "attitude", "--once", "--timeout", "2", "--domain", std::to_string(domain)},
        20);
    if (r.exit_code == 0) return true;
  }
  return false;
}

// A CSV with a header and numeric rows (NaN for empty cells).
struct Csv {
  std::vector<std::string> header;
  std::vector<std::vector<double>> rows;
  int column(const std::string& name) const {
    for (std::size_t i = 0; i < header.size(); ++i)
      if (header[i] == name) return static_cast<int>(i);
    return -1;
  }
};

inline Csv read_csv(const fs::path& p) {
  Csv csv;
  std::ifstream in(p);
  std::string line;
  if (!std::getline(in, line)) return csv;
  std::stringstream hs(line);
  for (std::string cell; std::getline(hs, cell, ',');) csv.header.push_back(cell);
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    std::vector<double> row;
    std::size_t start = 0;
    while (true) {
      const std::size_t comma = line.find(',', start);
      const std::string cell = line.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
      row.push_back(cell.empty() ? std::numeric_limits<double>::quiet_NaN() : std::stod(cell));
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
    csv.rows.push_back(std::move(row));
  }
  return csv;
}

}  // namespace imu::tools::testing_support

// The offline-command tests (replay, simulate, evaluate): a fixture with its own temp dir and
// imuctl run through the shell on one command line.
namespace imu::tools::test {

using testing_support::RunResult;
using testing_support::slurp;
namespace fs = std::filesystem;

inline void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  ASSERT_TRUE(out.good()) << "cannot write " << path;
}

inline std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> lines;
  std::stringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

// Cells of one CSV line; empty cells stay (as empty strings).
inline std::vector<std::string> split_csv(const std::string& line) {
  std::vector<std::string> cells;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = line.find(',', start);
    cells.push_back(line.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
    if (comma == std::string::npos) return cells;
    start = comma + 1;
  }
}

// The thesis board's first `sensors` sensors on the simulated bus at 100 Hz, plus `extra`
// top-level YAML (e.g. a sim: section; this config has none of its own).
inline std::string sim_config_yaml(int sensors, const std::string& extra = "") {
  static const char* const kSensors[4] = {
      "  - {name: imu0, position_m: [0, 0, 0], rotation_deg: [0, 0, 0], mux_channel: 2}\n",
      "  - {name: imu1, position_m: [0.0254, 0, 0], rotation_deg: [0, 0, 0], mux_channel: 4}\n",
      "  - {name: imu2, position_m: [0, 0.03556, 0], rotation_deg: [0, 0, 0], mux_channel: 5}\n",
      "  - {name: imu3, position_m: [0.0254, 0.03556, 0], rotation_deg: [0, 0, 0], mux_channel: 7}\n"};
  std::string yaml = "board:\n  kind: simulated\n  mux: {enabled: true, address: 0x70}\n  sensors:\n";
  for (int k = 0; k < sensors && k < 4; ++k) yaml += kSensors[k];
  yaml += "fusion:\n  rate_hz: 100\n  world_frame: enu\n";
  return yaml + extra;
}

class ImuctlTest : public ::testing::Test {
 protected:
  void SetUp() override {
    imuctl_ = testing_support::env_or_empty("IMUCTL");
    if (imuctl_.empty() || !fs::exists(imuctl_)) GTEST_SKIP() << "IMUCTL not set or missing";
    dir_ = testing_support::make_temp_dir("imuctl-offline");
    ASSERT_FALSE(dir_.empty());
  }
  void TearDown() override {
    std::error_code ec;
    if (!dir_.empty() && !HasFailure()) fs::remove_all(dir_, ec);
  }
  // A file name inside this test's directory.
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  // `imuctl ARGS` (ARGS split by the shell; the test's paths hold no spaces).
  RunResult run(const std::string& args, int timeout_s = 240) const {
    return testing_support::run_program(dir_, {"/bin/sh", "-c", "exec '" + imuctl_ + "' " + args}, timeout_s);
  }

 protected:
  std::string imuctl_;
  fs::path dir_;
};

}  // namespace imu::tools::test
