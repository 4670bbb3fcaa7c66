// The control socket: a Unix stream socket speaking daemon/control_protocol.hpp. One thread
// of its own polls the listening socket and the clients; handlers run on that thread (never
// on the sampling thread — they talk to it through the service's lock-free mailboxes).
#pragma once

#include <atomic>
#include <functional>
#include <map>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "daemon/command_table.hpp"
#include "daemon/control_protocol.hpp"

namespace imu::daemon {

struct ControlServerOptions {
  std::string socket_path = "/run/imu-fusion/control.sock";
  unsigned mode = 0660;
  std::string group;  // "" = the process's group
  std::size_t max_request_bytes = 65536;
  int max_clients = 16;
  int max_requests_per_second = 50;  // per client; excess requests get rate_limited
};

class ControlServer {
 public:
  using Handler = CommandTable::Handler;

  explicit ControlServer(ControlServerOptions options);
  ~ControlServer();
  ControlServer(const ControlServer&) = delete;
  ControlServer& operator=(const ControlServer&) = delete;

  // Register before start().
  void add_handler(const std::string& command, Handler handler) { commands_.add(command, std::move(handler)); }
  const CommandTable& commands() const { return commands_; }
  // Binds (replacing a stale socket file), applies mode and group, starts the thread.
  // Throws std::runtime_error with the path and errno text.
  void start();
  void stop();
  std::uint64_t requests() const { return requests_.load(); }
  std::uint64_t rejected() const { return rejected_.load(); }

 private:
  void run();
  std::string handle_line(const std::string& line);

  ControlServerOptions options_;
  CommandTable commands_;
  int listen_fd_ = -1;
  int wake_pipe_[2] = {-1, -1};
  std::thread thread_;
  std::atomic<bool> running_{false};
  std::atomic<std::uint64_t> requests_{0};
  std::atomic<std::uint64_t> rejected_{0};
};

// Client side (imuctl, tests): one request, one reply, with a timeout. Throws
// ControlUnavailable when the socket cannot be reached.
struct ControlUnavailable {
  std::string message;
};
nlohmann::json control_request(const std::string& socket_path, const nlohmann::json& request, int timeout_ms = 5000);

}  // namespace imu::daemon
