// Value types shared by every stage of the estimator. Frames and units are in the names:
// a vector is in the frame of the sensor that measured it unless its name says otherwise.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>

namespace imu::fusion {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Quat = Eigen::Quaterniond;  // Hamilton, unit; q_a_from_b maps b-frame vectors into a

// The most sensors one board can hold; sizes every fixed array on the real-time path.
inline constexpr int kMaxSensors = 8;

inline constexpr double kStandardGravity_mps2 = 9.80665;

// One sensor's measurement at one instant, in that sensor's own (accelerometer/gyro) axes,
// SI units except the field in microtesla. A quantity may be absent (a magnetometer slower
// than the gyro, a dropout): its has_* flag is then false and its value is meaningless.
struct ImuSample {
  double t_s = 0.0;  // monotonic seconds, taken when the sample was read
  Vec3 gyro_radps = Vec3::Zero();
  Vec3 accel_mps2 = Vec3::Zero();  // specific force: +g on the up axis at rest
  Vec3 field_uT = Vec3::Zero();
  double temperature_degC = 0.0;
  bool has_gyro = false;
  bool has_accel = false;
  bool has_mag = false;
  bool has_temperature = false;
};

// The whole array combined into one virtual sensor at the board origin, in board axes.
// The variances are per axis and describe the combined measurement's white noise.
struct BoardSample {
  double t_s = 0.0;
  Vec3 gyro_radps = Vec3::Zero();
  Vec3 accel_mps2 = Vec3::Zero();
  Vec3 field_uT = Vec3::Zero();
  double gyro_noise_var_radps2 = 0.0;   // (rad/s)^2
  double accel_noise_var_mps2sq = 0.0;  // (m/s^2)^2
  double field_noise_var_uT2 = 0.0;     // uT^2
  // Variance of the instant the combined gyro reading was sampled at, about the one its delay
  // states, s² (a chip read at instants unrelated to its own output clock: its hold).
  double gyro_time_var_s2 = 0.0;
  bool has_gyro = false;
  bool has_accel = false;
  bool has_mag = false;
  std::uint32_t gyro_sensor_mask = 0;  // bit k: sensor k contributed to the gyro
  std::uint32_t accel_sensor_mask = 0;
  std::uint32_t mag_sensor_mask = 0;
};

}  // namespace imu::fusion
