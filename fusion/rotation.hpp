// Rotation conventions used across the project (see shared contracts: frames and units).
#pragma once

#include <algorithm>
#include <cmath>

#include "fusion/types.hpp"

namespace imu::fusion {

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double deg_to_rad(double deg) { return deg * kPi / 180.0; }
inline constexpr double rad_to_deg(double rad) { return rad * 180.0 / kPi; }

// R = Rz(yaw) * Ry(pitch) * Rx(roll), angles in radians (intrinsic z-y'-x'').
inline Mat3 rotation_from_yaw_pitch_roll(double yaw_rad, double pitch_rad, double roll_rad) {
  return (Eigen::AngleAxisd(yaw_rad, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch_rad, Vec3::UnitY()) *
          Eigen::AngleAxisd(roll_rad, Vec3::UnitX()))
      .toRotationMatrix();
}

struct YawPitchRoll {
  double yaw_rad = 0.0;
  double pitch_rad = 0.0;
  double roll_rad = 0.0;
};

// Inverse of rotation_from_yaw_pitch_roll; pitch in [-pi/2, pi/2].
inline YawPitchRoll yaw_pitch_roll_from(const Quat& q) {
  const Quat n = q.normalized();
  const double w = n.w(), x = n.x(), y = n.y(), z = n.z();
  YawPitchRoll out;
  out.yaw_rad = std::atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
  const double s = std::clamp(2.0 * (w * y - z * x), -1.0, 1.0);
  out.pitch_rad = std::asin(s);
  out.roll_rad = std::atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y));
  return out;
}

}  // namespace imu::fusion
