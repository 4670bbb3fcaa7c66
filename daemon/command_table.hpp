// The control commands: one list of names, help texts and whether DDS may carry them
// (control_commands()), and the table that maps each name to its handler. The control
// socket dispatches every request through a CommandTable; DDS requests reach the same table
// through the socket (dds_command_bridge.hpp), which refuses those not marked over_dds. The
// names dds.commands.allow accepts (config's control_command_names()) are these; a test
// holds the two equal.
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/control_protocol.hpp"

namespace imu::daemon {

struct CommandSpec {
  std::string name;
  std::string help;       // one line, for `imuctl` and the man page
  bool over_dds = false;  // dds.commands.allow may list it
};

// Every command imu-fusiond answers, sorted by name.
const std::vector<CommandSpec>& control_commands();
const CommandSpec* find_control_command(const std::string& name);

class CommandTable {
 public:
  // Takes the request object (its "cmd" and arguments); returns the reply's result or throws
  // ControlFailure (any other exception answers "failed").
  using Handler = std::function<nlohmann::json(const nlohmann::json& request)>;

  void add(const std::string& name, Handler handler);
  bool contains(const std::string& name) const { return handlers_.count(name) != 0; }
  std::vector<std::string> names() const;
  // The reply to one parsed request (parse_control_request()): result, or error with the
  // failure's code; unknown_command names the known ones. `failed` counts error replies.
  nlohmann::json dispatch(const nlohmann::json& request, bool* failed = nullptr) const;

 private:
  std::map<std::string, Handler> handlers_;
};

}  // namespace imu::daemon
