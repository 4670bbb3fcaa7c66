// Control requests over DDS (dds.commands): reads <prefix>imu_fusion/command, runs each
// allow-listed request through `execute` and answers on <prefix>imu_fusion/command_reply.
// Runs on a thread of its own, one request at a time; never touches the sampling thread.
// The service's `execute` hands the request to its own control socket, so DDS requests go
// through the very handler table (and thread) of the control server and are never run
// concurrently with socket requests.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/control_protocol.hpp"
#include "daemon/dds_entities.hpp"

namespace imu::daemon {

struct DdsCommandBridgeOptions {
  std::vector<std::string> allow;  // command names a request may run
  // Runs one control-protocol request ({"v":1,"id":...,"cmd":...,args}) and returns the reply
  // object. May throw; the reply then says "unavailable"/"failed".
  std::function<nlohmann::json(const nlohmann::json& request)> execute;
  // The control socket's limits, applied to DDS requests too: larger arguments_json is
  // refused as too_large, requests beyond the rate (over all writers) as rate_limited.
  std::size_t max_request_bytes = 65536;
  int max_requests_per_second = 20;
};

class DdsCommandBridge {
 public:
  // Creates the reader and writer on `participant` and starts the thread. Throws
  // std::runtime_error when DDS refuses.
  DdsCommandBridge(dds_entity_t participant, const TopicNames& names, DdsCommandBridgeOptions options);
  ~DdsCommandBridge();
  DdsCommandBridge(const DdsCommandBridge&) = delete;
  DdsCommandBridge& operator=(const DdsCommandBridge&) = delete;

  std::uint64_t executed() const { return executed_.load(); }  // passed to execute
  std::uint64_t refused() const { return refused_.load(); }    // not allowed / malformed

  // The reply to one request, without DDS (what the thread publishes); for tests.
  nlohmann::json reply_to(const std::string& request_id, const std::string& command, const std::string& arguments_json);

 private:
  void run();

  DdsCommandBridgeOptions options_;
  dds_entity_t reader_ = 0, writer_ = 0, waitset_ = 0, stop_ = 0;
  std::atomic<bool> running_{true};
  std::atomic<std::uint64_t> executed_{0}, refused_{0};
  ControlRateWindow rate_;  // bridge thread only
  std::thread thread_;
};

}  // namespace imu::daemon
