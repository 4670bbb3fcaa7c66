// How subcommands that talk to the running daemon find it: --socket PATH, or --config FILE
// (its control.socket_path), or the installed default.
#pragma once

#include <CLI/CLI.hpp>

#include <nlohmann/json.hpp>

#include <string>

namespace imu::tools {

struct DaemonConnection {
  std::string socket_path;
  std::string config_path;
  int timeout_ms = 5000;

  void add_options(CLI::App& sub);
  // The socket path to use; throws CLI-style std::runtime_error when the config is bad.
  std::string resolve_socket() const;
  // Sends one request. On an unreachable daemon prints the path and how to start it to
  // stderr and returns a null json (the caller exits kExitUnavailable).
  nlohmann::json request(const nlohmann::json& request_body, std::string* error_out = nullptr) const;
};

inline constexpr const char* kDefaultSocketPath = "/run/imu-fusion/control.sock";

}  // namespace imu::tools
