// Any line a client may send: parse_control_request either accepts an object with a string
// cmd or fills a ControlError with a known code; the reply for it (what the server writes
// back, echoing the request's id) always serialises.
#include <cstddef>
#include <cstdint>
#include <string>

#include "daemon/control_protocol.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size > 70000) return -1;  // the server refuses longer lines before parsing
  const std::string line(reinterpret_cast<const char*>(data), size);
  nlohmann::json request;
  imu::daemon::ControlError error;
  nlohmann::json reply;
  if (imu::daemon::parse_control_request(line, request, error)) {
    if (!request.is_object() || !request["cmd"].is_string()) __builtin_trap();
    const nlohmann::json id = request.contains("id") ? request["id"] : nlohmann::json();
    reply = imu::daemon::make_control_reply(id, {{"echo", request["cmd"]}});
  } else {
    if (error.code != "bad_request" && error.code != "unsupported_version") __builtin_trap();
    reply = imu::daemon::make_control_error(nullptr, error);
  }
  // The server writes replies with dump(); invalid UTF-8 must not make that throw.
  (void)reply.dump(-1, ' ', false, nlohmann::json::error_handler_t::strict);
  return 0;
}
