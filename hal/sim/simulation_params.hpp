// Everything that defines a simulated board run: the motion, the environment, each
// sensor's error figures and the injected faults. Filled from the `sim:` config section.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "fusion/types.hpp"

namespace imu::hal::sim {

enum class MotionKind {
  rest,         // board still, at `initial_ypr_deg`
  rotation,     // smooth random rotation (band-limited), rates up to max_rate_dps
  translation,  // fixed attitude, band-limited random linear acceleration up to max_accel_mps2
  combined,     // rotation and translation together
  tumble,       // slow rotation through all orientations (for magnetometer/accel calibration)
};

struct MotionParams {
  MotionKind kind = MotionKind::rest;
  std::array<double, 3> initial_ypr_deg{0.0, 0.0, 0.0};
  double max_rate_dps = 100.0;
  double max_accel_mps2 = 2.0;
  double bandwidth_hz = 0.5;  // how quickly the motion changes
};

struct EnvironmentParams {
  // Local field in the world (ENU) frame, microtesla; default: a mid-European field,
  // 49 uT with 64 deg dip.
  fusion::Vec3 field_world_uT{0.0, 21.5, -44.0};
  double gravity_mps2 = fusion::kStandardGravity_mps2;
};

// Error figures of one MPU-9250; defaults from the datasheet (typical values).
struct SensorErrorParams {
  double gyro_noise_density_dps_rthz = 0.01;         // 0.01 dps/sqrt(Hz)
  double gyro_turn_on_bias_dps = 5.0;                // uniform in +-this per axis
  double gyro_bias_random_walk_dps_rts = 0.0005;     // deg/s/sqrt(s)
  double gyro_scale_error = 0.0;                     // fraction, uniform +-
  double accel_noise_density_ug_rthz = 300.0;        // 300 ug/sqrt(Hz)
  double accel_bias_mps2 = 0.0;                      // uniform +- per axis
  double accel_scale_error = 0.0;
  double misalignment_rad = 0.0;                     // uniform +- per off-diagonal term
  double mag_noise_uT = 0.6;                         // white, per sample (1 sigma)
  double mag_hard_iron_uT = 0.0;                     // uniform +- per axis
  double mag_soft_iron = 0.0;                        // uniform +- per matrix term (symmetric)
};

enum class FaultKind { disconnect, stuck, spikes, bias_step, saturation, bus_errors };

struct FaultSpec {
  int sensor = 0;
  FaultKind kind = FaultKind::disconnect;
  double start_s = 0.0;
  double end_s = 1e300;
  double magnitude = 0.0;  // kind-specific: spike size (rad/s), bias step (rad/s), error rate
};

struct SensorPlacement {
  std::string name;
  fusion::Vec3 position_m = fusion::Vec3::Zero();
  fusion::Mat3 R_board_from_sensor = fusion::Mat3::Identity();
};

struct SimulationParams {
  std::uint64_t seed = 1;
  MotionParams motion;
  EnvironmentParams environment;
  SensorErrorParams errors;
  std::vector<SensorPlacement> sensors;  // board geometry, in config order
  std::vector<FaultSpec> faults;
};

}  // namespace imu::hal::sim
