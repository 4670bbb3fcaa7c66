#include "daemon/dds_command_bridge.hpp"

#include <algorithm>
#include <chrono>
#include <memory>
#include <stdexcept>

#include "ImuFusion.h"
#include "daemon/command_table.hpp"
#include "daemon/control_protocol.hpp"
#include "daemon/control_server.hpp"
#include "daemon/realtime.hpp"

namespace imu::daemon {
namespace {

constexpr int kTakeBatch = 8;

}  // namespace

DdsCommandBridge::DdsCommandBridge(dds_entity_t participant, const TopicNames& names, DdsCommandBridgeOptions options)
    : options_(std::move(options)) {
  const DdsQos qos(make_command_qos());
  const dds_entity_t request_topic = dds_check(
      dds_create_topic(participant, &imu_fusion_msg_CommandRequest_desc, names.command().c_str(), nullptr, nullptr),
      "create topic " + names.command());
  const dds_entity_t reply_topic = dds_check(
      dds_create_topic(participant, &imu_fusion_msg_CommandReply_desc, names.command_reply().c_str(), nullptr, nullptr),
      "create topic " + names.command_reply());
  reader_ =
      dds_check(dds_create_reader(participant, request_topic, qos.get(), nullptr), "create reader " + names.command());
  writer_ = dds_check(dds_create_writer(participant, reply_topic, qos.get(), nullptr),
                      "create writer " + names.command_reply());
  waitset_ = dds_check(dds_create_waitset(participant), "create waitset");
  const dds_entity_t readable = dds_check(dds_create_readcondition(reader_, DDS_ANY_STATE), "create read condition");
  dds_check(dds_waitset_attach(waitset_, readable, reader_), "attach read condition");
  stop_ = dds_check(dds_create_guardcondition(participant), "create guard condition");
  dds_check(dds_waitset_attach(waitset_, stop_, 0), "attach guard condition");
  thread_ = std::thread([this] {
    name_current_thread("imu-dds-command");
    run();
  });
}

DdsCommandBridge::~DdsCommandBridge() {
  running_ = false;
  dds_set_guardcondition(stop_, true);
  if (thread_.joinable()) thread_.join();
  // The entities belong to the participant, deleted by its owner.
}

nlohmann::json DdsCommandBridge::reply_to(const std::string& request_id, const std::string& command,
                                          const std::string& arguments_json) {
  const nlohmann::json id = request_id;
  const CommandSpec* spec = find_control_command(command);
  if (spec == nullptr || !spec->over_dds ||
      std::find(options_.allow.begin(), options_.allow.end(), command) == options_.allow.end()) {
    refused_.fetch_add(1);
    std::string allowed;
    for (const std::string& a : options_.allow) allowed += (allowed.empty() ? "" : ", ") + a;
    return make_control_error(id, {"not_allowed", "command '" + command +
                                                      "' is not allowed over DDS (dds.commands."
                                                      "allow: " +
                                                      (allowed.empty() ? "none" : allowed) + ")"});
  }
  if (arguments_json.size() > options_.max_request_bytes) {
    refused_.fetch_add(1);
    return make_control_error(
        id, {"too_large", "arguments_json exceeds " + std::to_string(options_.max_request_bytes) + " bytes"});
  }
  if (!rate_.admit(std::chrono::steady_clock::now(), options_.max_requests_per_second)) {
    refused_.fetch_add(1);
    return make_control_error(id, {"rate_limited", "more than " + std::to_string(options_.max_requests_per_second) +
                                                       " DDS requests per second"});
  }
  nlohmann::json request = nlohmann::json::object();
  if (!arguments_json.empty()) {
    request = nlohmann::json::parse(arguments_json, nullptr, false);
    if (request.is_discarded() || !request.is_object()) {
      refused_.fetch_add(1);
      return make_control_error(id, {"bad_request", "arguments_json is not a JSON object"});
    }
  }
  // Set last: the arguments cannot smuggle in a different command.
  request["v"] = kControlProtocolVersion;
  request["id"] = request_id;
  request["cmd"] = command;
  executed_.fetch_add(1);
  try {
    return options_.execute(request);
  } catch (const ControlUnavailable& e) {
    return make_control_error(id, {"unavailable", "the control server is not running: " + e.message});
  } catch (const std::exception& e) {
    return make_control_error(id, {"failed", e.what()});
  }
}

void DdsCommandBridge::run() {
  for (int wakeups = 0; running_; ++wakeups) {
    dds_waitset_wait(waitset_, nullptr, 0, DDS_MSECS(500));
    if (!running_) break;
    void* samples[kTakeBatch] = {};
    dds_sample_info_t infos[kTakeBatch];
    const dds_return_t n = dds_take(reader_, samples, infos, kTakeBatch, kTakeBatch);
    for (dds_return_t i = 0; i < n; ++i) {
      if (!infos[i].valid_data) continue;
      const auto* request = static_cast<const imu_fusion_msg_CommandRequest*>(samples[i]);
      const std::string request_id = request->request_id ? request->request_id : "";
      const std::string command = request->command ? request->command : "";
      const nlohmann::json reply =
          reply_to(request_id, command, request->arguments_json ? request->arguments_json : "");
      const std::string text = reply.dump();
      imu_fusion_msg_CommandReply out{};
      out.request_id = const_cast<char*>(request_id.c_str());
      out.command = const_cast<char*>(command.c_str());
      out.ok = reply.value("ok", false);
      out.reply_json = const_cast<char*>(text.c_str());
      dds_write(writer_, &out);
    }
    if (n > 0) dds_return_loan(reader_, samples, n);
  }
}

}  // namespace imu::daemon
