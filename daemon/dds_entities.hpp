// Small RAII and naming layer over the Cyclone DDS C API, shared by the daemon's publisher,
// imuctl's subscribers and the tests, so topic names and QoS are defined once.
#pragma once

#include <dds/dds.h>

#include <memory>
#include <string>

#include "daemon/config.hpp"

namespace imu::daemon {

// Owns one DDS entity (participant, topic, writer, reader, waitset...); deleting a
// participant deletes its children too.
class DdsEntity {
 public:
  DdsEntity() = default;
  explicit DdsEntity(dds_entity_t handle) : handle_(handle) {}
  ~DdsEntity() { reset(); }
  DdsEntity(DdsEntity&& other) noexcept : handle_(other.release()) {}
  DdsEntity& operator=(DdsEntity&& other) noexcept {
    if (this != &other) {
      reset();
      handle_ = other.release();
    }
    return *this;
  }
  DdsEntity(const DdsEntity&) = delete;
  DdsEntity& operator=(const DdsEntity&) = delete;

  dds_entity_t get() const { return handle_; }
  explicit operator bool() const { return handle_ > 0; }
  dds_entity_t release() {
    const dds_entity_t h = handle_;
    handle_ = 0;
    return h;
  }
  void reset() {
    if (handle_ > 0) dds_delete(handle_);
    handle_ = 0;
  }

 private:
  dds_entity_t handle_ = 0;
};

// Owns a QoS object (dds_create_qos and the make_*_qos below).
struct DdsQosDeleter {
  void operator()(dds_qos_t* qos) const { dds_delete_qos(qos); }
};
using DdsQos = std::unique_ptr<dds_qos_t, DdsQosDeleter>;

// Throws std::runtime_error naming `what` and Cyclone's message when `rc` is an error;
// returns rc otherwise (entity handles are positive return codes).
dds_return_t dds_check(dds_return_t rc, const std::string& what);

// Topic names: ROS 2 names are "rt/" + the ROS topic (rmw_cyclonedds), the prefix is
// configurable (dds.topic_prefix).
struct TopicNames {
  std::string prefix = "rt/";
  std::string imu() const { return prefix + "imu/data"; }
  std::string mag() const { return prefix + "imu/mag"; }
  std::string raw(int sensor) const { return prefix + "imu" + std::to_string(sensor) + "/data_raw"; }
  // Sensor k's own magnetometer, raw, in its axes (the data_raw of the field).
  std::string raw_mag(int sensor) const { return prefix + "imu" + std::to_string(sensor) + "/mag_raw"; }
  std::string attitude() const { return prefix + "imu_fusion/attitude"; }
  std::string health() const { return prefix + "imu_fusion/health"; }
  std::string calibration() const { return prefix + "imu_fusion/calibration"; }
  // Control requests over DDS (dds.commands) and their replies.
  std::string command() const { return prefix + "imu_fusion/command"; }
  std::string command_reply() const { return prefix + "imu_fusion/command_reply"; }
};

// The one way participants are made (daemon, imuctl, tests): on `domain_id` (CYCLONEDDS_URI
// applies), with the dds.security properties when security.enabled. Throws
// std::runtime_error naming `who`, the domain and Cyclone's own explanation of a refusal (a
// certificate that does not verify, a key that does not match, an unsigned permissions
// file...).
DdsEntity make_participant(int domain_id, const DdsSecurityConfig& security, const std::string& who);

// Streams (imu, mag, raw, attitude): RELIABLE + VOLATILE + KEEP_LAST, which both the ROS 2
// sensor-data profile (BEST_EFFORT, KEEP_LAST 5) and the default profile (RELIABLE,
// KEEP_LAST 10) match. KEEP_LAST means a slow reader never makes the writer block.
dds_qos_t* make_stream_writer_qos();
// State (health, calibration): RELIABLE + TRANSIENT_LOCAL + KEEP_LAST 1 so a late joiner
// receives the latest sample.
dds_qos_t* make_state_qos();
// Readers used by imuctl and tests.
dds_qos_t* make_stream_reader_qos(bool reliable, int depth);
// Command requests and replies (both directions, both ends): RELIABLE + VOLATILE + KEEP_LAST
// 16 — a request is for the daemon running now, never replayed to a late joiner.
dds_qos_t* make_command_qos();

}  // namespace imu::daemon
