// The unit quaternion of a rotation vector (exact exponential map), for the synthetic boards of
// the fusion tests: they integrate their true attitude with it.
#pragma once

#include <cmath>

#include "fusion/types.hpp"

namespace imu::test {

inline fusion::Quat quat_from_rotation_vector(const fusion::Vec3& v) {
  const double a = v.norm();
  if (a < 1e-12) return fusion::Quat(1.0, 0.5 * v.x(), 0.5 * v.y(), 0.5 * v.z()).normalized();
  const double s = std::sin(0.5 * a) / a;
  return fusion::Quat(std::cos(0.5 * a), s * v.x(), s * v.y(), s * v.z());
}

}  // namespace imu::test
