// Publishes the service's topics on Cyclone DDS. Runs on the publisher thread only; the
// sampling thread never calls into DDS.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "daemon/cycle_record.hpp"
#include "daemon/dds_command_bridge.hpp"
#include "daemon/dds_entities.hpp"

namespace imu::daemon {

struct DdsPublisherOptions {
  int domain_id = 0;
  std::string topic_prefix = "rt/";
  std::string frame_id = "imu_link";
  std::string world_frame = "enu";
  std::vector<std::string> sensor_names;  // one raw topic each
  bool publish_raw = true;
  bool publish_mag = true;
  DdsSecurityConfig security;  // applied to the participant when enabled
  // dds.commands: when enabled, a DdsCommandBridge on the same participant (one security
  // handshake per peer); when not, no command reader exists.
  bool commands_enabled = false;
  DdsCommandBridgeOptions commands;
};

struct SensorHealthInfo {
  std::string name;
  unsigned mux_channel = 0;
  unsigned address = 0;
};

struct HealthInfo {
  std::string state = "running";
  double rate_hz = 0.0;
  double period_jitter_p99_us = 0.0;
  double period_jitter_max_us = 0.0;
  double bus_time_per_cycle_us = 0.0;
  std::string calibration_state = "identity";
};

struct CalibrationInfo {
  std::string source = "identity";
  struct Sensor {
    std::string name, key;
    double gyro_bias_radps[3]{};
    double accel_bias_mps2[3]{};
    double accel_correction[9]{1, 0, 0, 0, 1, 0, 0, 0, 1};
    double hard_iron_uT[3]{};
    double soft_iron[9]{1, 0, 0, 0, 1, 0, 0, 0, 1};
    double mag_residual_uT = 0.0;
  };
  std::vector<Sensor> sensors;
};

class DdsPublisher {
 public:
  // Creates the participant, topics and writers; throws std::runtime_error on failure.
  explicit DdsPublisher(const DdsPublisherOptions& options);
  ~DdsPublisher();
  DdsPublisher(const DdsPublisher&) = delete;
  DdsPublisher& operator=(const DdsPublisher&) = delete;

  // rt/imu/data, the attitude topic, and (when present) rt/imu/mag and rt/imu{k}/data_raw.
  void publish_cycle(const CycleRecord& record, std::int64_t realtime_ns);
  void publish_health(const CycleRecord& latest, const HealthInfo& info, const std::vector<SensorHealthInfo>& sensors,
                      std::int64_t realtime_ns);
  void publish_calibration(const CalibrationInfo& info, std::int64_t realtime_ns);

  // Matched subscriptions per topic, for status.
  struct Subscribers {
    std::uint32_t imu = 0, mag = 0, attitude = 0, health = 0, calibration = 0, raw = 0;
  };
  Subscribers subscribers() const;
  std::uint64_t write_errors() const { return write_errors_; }
  // The command bridge, or null when dds.commands is off.
  const DdsCommandBridge* command_bridge() const { return commands_.get(); }

  // Stream samples built and written so far, and those left out because no reader had
  // matched their topic (for the benchmarks and tests).
  std::uint64_t stream_writes() const { return stream_writes_; }
  std::uint64_t stream_skips() const { return stream_skips_; }

 private:
  // A stream topic's writer and how many readers it has matched, kept by a Cyclone listener.
  // A stream sample nobody has subscribed to is neither built nor written: the topics are
  // VOLATILE, so a reader that matches later would not have received it anyway. (The state
  // topics, TRANSIENT_LOCAL, are always written: a late joiner gets the latest.)
  struct StreamWriter {
    dds_entity_t handle = 0;
    std::atomic<std::uint32_t> readers{0};
  };
  std::unique_ptr<StreamWriter> make_stream_writer(const dds_topic_descriptor_t* type, const std::string& name,
                                                   const dds_qos_t* qos);
  // True when `w` exists and has a reader; counts the skip otherwise.
  bool wanted(const std::unique_ptr<StreamWriter>& w);
  void write(dds_entity_t writer, const void* sample);

  DdsPublisherOptions options_;
  DdsEntity participant_;
  std::unique_ptr<StreamWriter> imu_, mag_, attitude_;
  std::vector<std::unique_ptr<StreamWriter>> raw_, raw_mag_;
  dds_entity_t health_writer_ = 0, calibration_writer_ = 0;
  std::uint64_t write_errors_ = 0;
  std::uint64_t stream_writes_ = 0;
  std::uint64_t stream_skips_ = 0;
  std::unique_ptr<DdsCommandBridge> commands_;  // after participant_: stopped before it is deleted
};

// Wall-clock nanoseconds split the ROS way.
struct RosTime {
  std::int32_t sec;
  std::uint32_t nanosec;
};
RosTime to_ros_time(std::int64_t realtime_ns);

}  // namespace imu::daemon
