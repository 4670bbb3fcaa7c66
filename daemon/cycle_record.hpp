// What the sampling thread hands to the publisher once per cycle, by value through the
// lock-free queue: the estimate, the combined and the per-sensor measurements and the
// counters health is built from. Plain arrays only, so a copy never allocates or throws.
#pragma once

#include <array>
#include <cstdint>
#include <type_traits>

#include "fusion/attitude_ekf.hpp"
#include "fusion/types.hpp"

namespace imu::daemon {

enum class SensorState : std::uint8_t { ok, suspect, excluded, failed, absent, retrying };
const char* to_string(SensorState state);

// The Attitude message's flags (imu_fusion::msg ATTITUDE_*) for an estimate and the board
// sample it came from: DEGRADED when any of the `sensor_count` gyros was not fused. One place
// for the daemon's records and the offline runs (imuctl simulate/replay).
std::uint32_t attitude_flags(const fusion::AttitudeEstimate& estimate, const fusion::BoardSample& board,
                             int sensor_count);

struct SensorCycleData {
  // The sample as read, in the sensor's own axes and SI units, before any calibration: what
  // rt/imu{k}/data_raw carries (REP-145), what `imuctl record` writes and the calibration
  // fits consume. The estimator applies the calibration in force itself.
  double t_s = 0.0;
  double gyro_radps[3]{};
  double accel_mps2[3]{};
  double field_uT[3]{};
  double temperature_degC = 0.0;
  bool has_gyro = false;
  bool has_accel = false;
  bool has_mag = false;  // a fresh magnetometer sample this cycle
  SensorState state = SensorState::absent;
  std::uint64_t samples = 0;  // cumulative counters since start
  std::uint64_t read_errors = 0;
  std::uint64_t mag_overflows = 0;
  std::uint64_t rejections = 0;
  int last_errno = 0;
  double gyro_bias_radps[3]{};  // this sensor's bias estimate, sensor axes
  // Its share of the combined gyro, accelerometer and field, 0-1 (fusion's
  // ChannelHealth::fused_share).
  double fused_share[3]{};
};

struct LoopStatistics {
  std::uint64_t cycles = 0;
  std::uint64_t overruns = 0;     // cycles that started after their deadline + a period
  std::uint64_t queue_drops = 0;  // records the publisher could not take in time
  double period_error_us = 0.0;   // this cycle's wake-up lateness
  double bus_time_us = 0.0;       // time spent in bus transfers this cycle
  double cycle_time_us = 0.0;     // wake-up to hand-off
  double handoff_s = 0.0;         // monotonic time the cycle ended and was handed off (the publisher's pacing)
};

struct CycleRecord {
  std::uint64_t cycle = 0;
  double t_s = 0.0;  // monotonic time of the newest sample fused
  // Estimate
  bool initialised = false;
  double q_world_from_board[4]{1, 0, 0, 0};  // w, x, y, z
  double attitude_cov_rad2[9]{};
  double angular_velocity_radps[3]{};  // board frame, bias corrected
  double gyro_bias_radps[3]{};         // common-mode, board frame
  std::uint32_t flags = 0;             // imu_fusion_msg_ATTITUDE_* bits
  std::uint32_t reset_counter = 0;
  std::uint32_t motion_resets = 0;     // fusion.motion_model bounded/auto: motions taken for travel
  bool motion_bounded = false;         // the output assumes bounded motion (bounded, or auto in sway)
  std::uint32_t motion_switches = 0;   // fusion.motion_model auto: changes of the model followed
  std::uint32_t accel_recoveries = 0;  // tilts relearned after the accelerometer was refused too long
  double field_offset_uT[3]{};         // offset fixed to the board taken out of the field, board axes
  // Combined measurement at the board origin
  double accel_mps2[3]{};
  double field_uT[3]{};
  bool has_field = false;
  double gyro_noise_var_radps2 = 0.0;
  double accel_noise_var_mps2sq = 0.0;
  double field_noise_var_uT2 = 0.0;
  std::uint32_t sensors_used_mask = 0;
  int sensor_count = 0;
  std::array<SensorCycleData, fusion::kMaxSensors> sensors{};
  LoopStatistics loop;
};

static_assert(std::is_trivially_copyable_v<CycleRecord>, "handed over the lock-free queue");

}  // namespace imu::daemon
