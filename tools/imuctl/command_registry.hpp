// imuctl's subcommands each live in their own <name>_command.cpp and register themselves
// here at static-initialisation time, so adding a command touches no shared file.
#pragma once

#include <CLI/CLI.hpp>

#include <functional>
#include <string>
#include <vector>

namespace imu::tools {

// Exit codes shared by every subcommand (sysexits where one fits).
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitUsage = 2;
inline constexpr int kExitDataError = 65;      // EX_DATAERR: bad input file
inline constexpr int kExitNoInput = 66;        // EX_NOINPUT: input file missing or unreadable
inline constexpr int kExitUnavailable = 69;    // EX_UNAVAILABLE: daemon not reachable
inline constexpr int kExitCantCreate = 73;     // EX_CANTCREAT: output not writable
inline constexpr int kExitConfig = 78;         // EX_CONFIG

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
