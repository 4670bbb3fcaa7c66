#include "daemon/control_protocol.hpp"

#include "daemon/control_schema.hpp"

namespace imu::daemon {

bool parse_control_request(const std::string& line, nlohmann::json& request, ControlError& error) {
  request = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
  if (request.is_discarded()) {
    error = {"bad_request", "request is not valid JSON"};
    return false;
  }
  if (!request.is_object()) {
    error = {"bad_request", "request must be a JSON object"};
    return false;
  }
  const auto v = request.find("v");
  if (v != request.end()) {
    if (!v->is_number_integer()) {
      error = {"bad_request", "field 'v' must be an integer protocol version"};
      return false;
    }
    if (v->get<long long>() != kControlProtocolVersion) {
      error = {"unsupported_version", "protocol version " + v->dump() + " not supported; this daemon speaks v" +
                                          std::to_string(kControlProtocolVersion)};
      return false;
    }
  }
  const auto cmd = request.find("cmd");
  if (cmd == request.end() || !cmd->is_string()) {
    error = {"bad_request", "field 'cmd' (string) is required"};
    return false;
  }
  return true;
}

nlohmann::json make_control_reply(const nlohmann::json& id, const nlohmann::json& result) {
  nlohmann::json reply = {{"v", kControlProtocolVersion}, {"ok", true}, {"result", result}};
  if (!id.is_null()) reply["id"] = id;
  return reply;
}

nlohmann::json make_control_error(const nlohmann::json& id, const ControlError& error) {
  nlohmann::json reply = {
      {"v", kControlProtocolVersion}, {"ok", false}, {"error", ControlErrorBody{error.code, error.message}}};
  if (!id.is_null()) reply["id"] = id;
  return reply;
}

}  // namespace imu::daemon
