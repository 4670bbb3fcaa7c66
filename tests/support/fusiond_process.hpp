// imu-fusiond as a child of a test, with its control socket: start it on a config (the
// simulated board by default) in a private directory, wait until it fuses every sensor, send
// control requests, signal it and collect its exit code. Builds on daemon_process.hpp.
#pragma once

#include <signal.h>
#include <sys/wait.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include "daemon/control_server.hpp"
#include "tests/support/daemon_process.hpp"

namespace imu::test {

inline std::string source_dir() { return std::getenv("IMU_SOURCE_DIR") ? std::getenv("IMU_SOURCE_DIR") : "."; }
inline std::string sim_config_path() { return source_dir() + "/config/sim.yaml"; }

class FusiondProcess {
 public:
  FusiondProcess(const TempDir& dir, int domain, const std::vector<std::string>& sets = {},
                 const std::string& config = sim_config_path())
      : socket_(dir.file("control.sock")),
        process_(fusiond_argv(dir, config, domain, sets), {}, dir.file("daemon.log")) {}

  // Waits until the control socket answers `status`, every sensor is fused and the filter is
  // initialised (bounded).
  bool wait_ready(std::chrono::seconds limit = std::chrono::seconds(20)) {
    const auto deadline = std::chrono::steady_clock::now() + limit;
    while (std::chrono::steady_clock::now() < deadline && process_.running()) {
      try {
        const nlohmann::json s = request({{"cmd", "status"}});
        if (s.value("ok", false)) {
          bool all_ok = !s["result"]["sensors"].empty();
          for (const auto& sensor : s["result"]["sensors"]) all_ok = all_ok && sensor["state"] == "ok";
          if (all_ok && s["result"]["filter"]["initialised"].get<bool>()) return true;
        }
      } catch (const daemon::ControlUnavailable&) {
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return false;
  }

  nlohmann::json request(nlohmann::json body) {
    body["v"] = 1;
    return daemon::control_request(socket_, body, 5000);
  }
  // The reply's result; a failed request fails the calling test (and gives {}).
  nlohmann::json result(nlohmann::json body) {
    const nlohmann::json reply = request(std::move(body));
    EXPECT_TRUE(reply.value("ok", false)) << reply.dump();
    return reply.value("result", nlohmann::json::object());
  }

  pid_t pid() const { return process_.pid(); }
  void signal(int sig) { ::kill(process_.pid(), sig); }
  // Sends SIGTERM and waits (bounded); returns the exit code (-1: did not exit, 128+N: signal
  // N) and the time it took.
  int terminate(double* seconds = nullptr) {
    const auto t0 = std::chrono::steady_clock::now();
    signal(SIGTERM);
    const int rc = wait_exit(std::chrono::seconds(10));
    if (seconds) *seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return rc;
  }
  int wait_exit(std::chrono::seconds limit) {
    if (!process_.wait_exit(limit)) return -1;
    const int status = process_.exit_status();
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }
  std::string log() const { return process_.log(); }

 private:
  std::string socket_;
  ChildProcess process_;
};

}  // namespace imu::test
