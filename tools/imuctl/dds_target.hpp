// Where an imuctl subcommand finds the daemon's DDS topics: `--config FILE` (the domain, topic
// prefix and dds.security the daemon itself uses) or `--domain` / `--prefix` by hand. One
// definition for echo, record and view, so the options read and behave the same everywhere.
#pragma once

#include <CLI/CLI.hpp>

#include <optional>
#include <string>

#include "daemon/config.hpp"

namespace imu::tools {

struct DdsTarget {
  std::string config;  // the daemon's config file; empty = the options below
  int domain_id = 0;
  std::string prefix = "rt/";
  daemon::DdsSecurityConfig security;  // from --config; off without it
};

// Adds --config/-c (described by `config_help`), --domain and --prefix (which exclude
// --config) to `sub`; returns the --config option, for other options to exclude.
CLI::Option* add_dds_target_options(CLI::App* sub, DdsTarget& target, const std::string& config_help);

// With --config: loads the file, fills domain, prefix and security and returns the config
// (for what else a command needs from it); without: nullopt. Throws daemon::ConfigError (or
// std::exception) naming the file and line when the config is bad.
std::optional<daemon::Config> resolve_dds_target(DdsTarget& target);

}  // namespace imu::tools
