// Running imu-fusiond as a child of a test: a private temp directory for its config, state and
// control socket, the environment it gets (e.g. LD_PRELOAD of the i2c shim), its output in a
// log file the test can show on failure, and a bounded stop (SIGTERM, then SIGKILL).
// Header-only; tests/support/fusiond_process.hpp adds the control socket on top.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace imu::test {

// A fresh directory under the system temp dir, removed with everything in it at destruction.
class TempDir {
 public:
  explicit TempDir(const std::string& prefix) {
    std::string pattern = (std::filesystem::temp_directory_path() / (prefix + "-XXXXXX")).string();
    if (::mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp failed for " + pattern);
    path_ = pattern;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

inline void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::trunc);
  out << text;
  if (!out) throw std::runtime_error("cannot write " + path);
}

inline std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// One child process; stdout and stderr go to `log_path`.
class ChildProcess {
 public:
  // `environment`: NAME=VALUE entries added to (or replacing those of) this process's
  // environment; a bare NAME removes the variable.
  ChildProcess(const std::vector<std::string>& argv, const std::vector<std::string>& environment, std::string log_path)
      : log_path_(std::move(log_path)) {
    std::vector<std::string> env_strings;
    for (char** e = environ; *e != nullptr; ++e) {
      const std::string entry(*e);
      const std::string name = entry.substr(0, entry.find('='));
      bool replaced = false;
      for (const std::string& extra : environment) replaced = replaced || extra.substr(0, extra.find('=')) == name;
      if (!replaced) env_strings.push_back(entry);
    }
    for (const std::string& extra : environment)
      if (extra.find('=') != std::string::npos) env_strings.push_back(extra);

    std::vector<char*> args, envp;
    std::vector<std::string> argv_copy = argv;
    for (std::string& a : argv_copy) args.push_back(a.data());
    args.push_back(nullptr);
    for (std::string& e : env_strings) envp.push_back(e.data());
    envp.push_back(nullptr);

    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, log_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&actions, 1, 2);
    posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
    const int rc = posix_spawn(&pid_, args[0], &actions, nullptr, args.data(), envp.data());
    posix_spawn_file_actions_destroy(&actions);
    if (rc != 0) throw std::runtime_error(std::string("cannot start ") + argv.at(0) + ": " + std::strerror(rc));
  }
  ~ChildProcess() { stop(); }
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  // Whether it still runs (reaps it if it ended; exit_status() then says how).
  bool running() {
    if (pid_ <= 0) return false;
    int status = 0;
    const pid_t r = ::waitpid(pid_, &status, WNOHANG);
    if (r == pid_) {
      pid_ = -1;
      status_ = status;
      return false;
    }
    return r == 0;
  }

  // Waits up to `timeout` for it to end by itself; true if it did.
  bool wait_exit(std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (running()) {
      if (std::chrono::steady_clock::now() >= deadline) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return true;
  }

  // SIGTERM, up to `grace` to finish, then SIGKILL. Returns the wait status (or -1).
  int stop(std::chrono::milliseconds grace = std::chrono::milliseconds(10000)) {
    if (running()) {
      ::kill(pid_, SIGTERM);
      if (!wait_exit(grace) && pid_ > 0) {
        ::kill(pid_, SIGKILL);
        wait_exit(std::chrono::milliseconds(5000));
      }
    }
    return status_;
  }

  int exit_status() const { return status_; }  // raw wait status, -1 while running
  // "exit N" / "signal N" / "running".
  std::string describe_status() const {
    if (status_ < 0) return "running";
    if (WIFEXITED(status_)) return "exit " + std::to_string(WEXITSTATUS(status_));
    if (WIFSIGNALED(status_)) return "signal " + std::to_string(WTERMSIG(status_));
    return "status " + std::to_string(status_);
  }
  std::string log() const { return read_text(log_path_); }
  pid_t pid() const { return pid_; }

 private:
  std::string log_path_;
  pid_t pid_ = -1;
  int status_ = -1;
};

// The daemon's executable (the test main puts it in IMU_FUSIOND).
inline std::string fusiond_path() {
  const char* p = std::getenv("IMU_FUSIOND");
  if (p == nullptr) throw std::runtime_error("IMU_FUSIOND is not set (run through the test main)");
  return p;
}

// imu-fusiond --config CONFIG with its state and socket inside `dir`, on `domain_id`.
inline std::vector<std::string> fusiond_argv(const TempDir& dir, const std::string& config_path, int domain_id,
                                             const std::vector<std::string>& extra_sets = {}) {
  std::vector<std::string> argv = {
      fusiond_path(),           "--config",        config_path,
      "--state-directory",      dir.file("state"), "--socket",
      dir.file("control.sock"), "--set",           "dds.domain_id=" + std::to_string(domain_id)};
  for (const std::string& s : extra_sets) {
    argv.push_back("--set");
    argv.push_back(s);
  }
  return argv;
}

}  // namespace imu::test
