// imuctl's subcommands each live in their own <name>_command.cpp and register themselves
// here at static-initialisation time, so adding a command touches no shared file.
#pragma once

#include <CLI/CLI.hpp>

#include <functional>
#include <string>
#include <vector>

#include "daemon/exit_status.hpp"

namespace imu::tools {

// Exit codes shared by every subcommand, and with the daemon (daemon/exit_status.hpp).
using imu::kExitCantCreate;
using imu::kExitConfig;
using imu::kExitDataError;
using imu::kExitFailure;
using imu::kExitNoInput;
using imu::kExitOk;
using imu::kExitUnavailable;
using imu::kExitUsage;

// A command adds its CLI11 subcommand to `app` and returns the function that runs it once
// parsing succeeded; that function returns the process exit code.
using CommandRunner = std::function<int()>;
using CommandSetup = std::function<CommandRunner(CLI::App& app)>;

struct CommandEntry {
  std::string name;
  int order;  // position in --help
  CommandSetup setup;
};

std::vector<CommandEntry>& command_table();

struct RegisterCommand {
  RegisterCommand(std::string name, int order, CommandSetup setup) {
    command_table().push_back({std::move(name), order, std::move(setup)});
  }
};

}  // namespace imu::tools
