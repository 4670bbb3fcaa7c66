#include "fusion/sensor_calibration.hpp"

#include <Eigen/SVD>

namespace imu::fusion {

namespace {

// Reciprocal condition estimate good enough to reject a matrix that is numerically singular
// or absurd (a calibration that shrinks one axis a million times more than another).
bool well_conditioned(const Mat3& m) {
  if (!m.allFinite()) return false;
  const Eigen::JacobiSVD<Mat3> svd(m);
  const Vec3 s = svd.singularValues();
  return s(2) > 0.0 && s(2) > 1e-6 * s(0);
}

}  // namespace

bool is_usable(const SensorCalibration& c) {
  return c.gyro_bias_radps.allFinite() && c.accel_bias_mps2.allFinite() && c.hard_iron_uT.allFinite() &&
         well_conditioned(c.accel_correction) && well_conditioned(c.soft_iron);
}

}  // namespace imu::fusion
