// The reply to the control command `status`: the service's state in one typed struct, filled
// from the publisher's snapshot, the sampler's counters, the calibration and the config, and
// serialised once (daemon/control_schema.hpp; imuctl reads it back into the same struct).
// The JSON keys are the struct's member names; `sensors[].name/state` are a contract.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "daemon/config.hpp"
#include "daemon/cycle_record.hpp"
#include "daemon/sampler.hpp"

namespace imu::daemon {

struct StatusReport {
  struct Sensor {
    std::string name;
    std::string state;  // a SensorState name, or "starting" before the first record
    int mux_channel = 0;
    int address = 0;
    std::uint64_t samples = 0;
    std::uint64_t read_errors = 0;
    std::uint64_t rejections = 0;
    std::uint64_t mag_overflows = 0;
    int last_errno = 0;
    double temperature_degC = 0.0;
    std::array<double, 3> gyro_bias_dps{};  // sensor axes
    // Its share of the combined gyro, accelerometer and field over about the last second, 0-1
    // (0: not fused): less than its peers' when it is noisier or differs from them by more than
    // its noise.
    std::array<double, 3> fused_share{};
    std::string calibration;  // the stored entry's date (and mag residual), or "identity"
    // The chip as its driver found it: kind, WHO_AM_I ("0x75"; "" when it never answered)
    // and, for a chip run as another, the warning naming the value ("" for an MPU-9250/9255).
    std::string chip;
    std::string who_am_i;
    std::string chip_warning;
    // ok (fused), off (not configured), not_in_chip, absent, wrong_id, bad_fuse_rom, failed,
    // or unknown while the chip is not initialised; magnetometer_wia: the WIA read ("0x..")
    // when wrong_id, else "".
    std::string magnetometer;
    std::string magnetometer_wia;
    bool operator==(const Sensor&) const = default;
  };
  struct Filter {
    bool initialised = false;
    std::array<double, 4> q_world_from_board{1, 0, 0, 0};  // w, x, y, z
    double yaw_deg = 0.0;
    double pitch_deg = 0.0;
    double roll_deg = 0.0;
    std::array<double, 3> gyro_bias_dps{};  // common mode, board frame
    std::uint32_t flags = 0;                // imu_fusion_msg_ATTITUDE_* bits
    std::string flags_text;                 // the set bits' names, comma separated
    std::uint32_t reset_counter = 0;
    std::uint32_t sensors_used_mask = 0;
    std::string world_frame;
    std::string motion_model;     // fusion.motion_model
    std::string motion_followed;  // "bounded" or "free"
    std::uint32_t motion_switches = 0;
    std::uint32_t motion_resets = 0;
    std::uint32_t accel_recoveries = 0;
    std::array<double, 3> field_offset_uT{};  // the magnetometer offset fixed to the board taken out, board axes
    bool operator==(const Filter&) const = default;
  };
  struct Loop {
    double target_rate_hz = 0.0;
    double rate_hz = 0.0;  // measured over the last second
    std::uint64_t cycles = 0;
    std::uint64_t overruns = 0;
    std::uint64_t queue_drops = 0;
    std::uint64_t publisher_wakeups = 0;
    double jitter_p50_us = 0.0;
    double jitter_p99_us = 0.0;
    double jitter_max_us = 0.0;
    double bus_time_us = 0.0;      // measured: the newest cycle's time inside bus transfers
    double bus_model_us = 0.0;     // what the bus budget assumed a cycle takes (bus_cycle_budget)
    double bus_budget_us = 0.0;    // the bus time a cycle may take (kBusMaxUtilisation of the period)
    double bus_headroom_us = 0.0;  // bus_budget_us - bus_time_us; < 0: the bus overruns its budget
    bool realtime = false;         // the sampler runs SCHED_FIFO
    bool memory_locked = false;
    bool operator==(const Loop&) const = default;
  };
  struct Faults {
    std::uint64_t sensor_failures = 0;
    std::uint64_t sensor_retries = 0;
    std::uint64_t sensor_recoveries = 0;
    std::uint64_t sensor_resumes = 0;
    std::uint64_t mux_hangs = 0;
    std::uint64_t mux_resets = 0;
    std::uint64_t mux_reset_failures = 0;
    bool operator==(const Faults&) const = default;
  };
  // The stuck-bus recovery (hal::BusRecoveryCounters since start) and where it stands now.
  struct Bus : hal::BusRecoveryCounters {
    std::vector<int> isolated_channels;  // mux channels cut off now
    bool held_now = false;               // the bus is held now with no channel connected
    bool operator==(const Bus&) const = default;
  };
  struct Subscribers {
    std::uint32_t imu = 0, attitude = 0, mag = 0, raw = 0, health = 0, calibration = 0;
    bool operator==(const Subscribers&) const = default;
  };
  struct Dds {
    int domain_id = 0;
    std::string topic_prefix;
    Subscribers subscribers;
    bool operator==(const Dds&) const = default;
  };
  struct Calibration {
    std::string state;  // loaded, missing, corrupt, unusable, mismatched, identity
    // The health flag: false when the file was corrupt, unusable or for another board
    // (identity in force for the sensors it should have covered).
    bool ok = false;
    std::string message;
    std::string file;
    bool operator==(const Calibration&) const = default;
  };

  std::string version;
  std::string state;  // starting, running, degraded
  double uptime_s = 0.0;
  std::string board;  // "simulated" or the i2c-dev device
  std::vector<Sensor> sensors;
  Filter filter;
  Loop loop;
  Faults faults;
  Bus bus;
  Dds dds;
  Calibration calibration;
  bool operator==(const StatusReport&) const = default;
};

// What the publisher thread last saw (PublisherLoop::published()).
struct PublishedState {
  CycleRecord latest{};
  bool have_latest = false;
  double rate_hz = 0.0;  // records per second over the last window
  double jitter_p50_us = 0.0;
  double jitter_p99_us = 0.0;
  double jitter_max_us = 0.0;
  double bus_time_us = 0.0;  // the newest record's
  StatusReport::Subscribers subscribers;
};

// Everything a status report is made of, gathered by the service.
struct StatusSources {
  const Config& config;
  const PublishedState& published;
  SamplerEvents events;
  std::uint64_t publisher_wakeups = 0;
  bool realtime = false;
  bool memory_locked = false;
  std::vector<std::string> sensor_calibrations;  // per configured sensor
  StatusReport::Calibration calibration;
  double uptime_s = 0.0;
};

StatusReport make_status_report(const StatusSources& sources);

// "initialised,at_rest,..." for imu_fusion_msg_ATTITUDE_* bits.
std::string attitude_flags_text(std::uint32_t flags);

// The status name of a magnetometer state (StatusReport::Sensor::magnetometer).
const char* magnetometer_status_name(hal::MagnetometerState state);

}  // namespace imu::daemon
