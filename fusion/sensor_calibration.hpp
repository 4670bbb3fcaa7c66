// The per-sensor correction model: what one sensor's calibration file holds, and the
// allocation-free function that applies it to a sample. Meanings follow the shared contract
// ("Calibration file of one sensor"): every correction acts in the sensor's own axes.
#pragma once

#include "fusion/types.hpp"

namespace imu::fusion {

struct SensorCalibration {
  // gyro_cal = gyro_raw - gyro_bias. A rate gyro's bias is the dominant error; its scale and
  // misalignment (< 3 % for an MPU-9250) are not estimated by any routine of ours.
  Vec3 gyro_bias_radps = Vec3::Zero();
  // accel_cal = accel_correction * (accel_raw - accel_bias); accel_correction combines the
  // per-axis scale and the misalignment of the sensing axes relative to the board's faces.
  Vec3 accel_bias_mps2 = Vec3::Zero();
  Mat3 accel_correction = Mat3::Identity();
  // field_cal = soft_iron * (field_raw - hard_iron). The fits return a symmetric positive
  // definite soft_iron (like MATLAB magcal, whose (m - b) * A is the same product).
  Vec3 hard_iron_uT = Vec3::Zero();
  Mat3 soft_iron = Mat3::Identity();
};

// True when every number is finite and both matrices are invertible (well away from
// singular): a calibration worth loading. A singular correction would collapse a direction.
bool is_usable(const SensorCalibration& calibration);

// Single-quantity forms, for callers that hold bare vectors.
inline Vec3 calibrate_gyro(const SensorCalibration& c, const Vec3& gyro_raw_radps) {
  return gyro_raw_radps - c.gyro_bias_radps;
}
inline Vec3 calibrate_accel(const SensorCalibration& c, const Vec3& accel_raw_mps2) {
  return c.accel_correction * (accel_raw_mps2 - c.accel_bias_mps2);
}
inline Vec3 calibrate_field(const SensorCalibration& c, const Vec3& field_raw_uT) {
  return c.soft_iron * (field_raw_uT - c.hard_iron_uT);
}

// The corrected sample. Only quantities the sample carries (has_*) are touched; the rest,
// time and temperature are copied. No allocation.
inline ImuSample apply_calibration(const SensorCalibration& calibration, const ImuSample& raw) {
  ImuSample out = raw;
  if (raw.has_gyro) out.gyro_radps = calibrate_gyro(calibration, raw.gyro_radps);
  if (raw.has_accel) out.accel_mps2 = calibrate_accel(calibration, raw.accel_mps2);
  if (raw.has_mag) out.field_uT = calibrate_field(calibration, raw.field_uT);
  return out;
}

}  // namespace imu::fusion
