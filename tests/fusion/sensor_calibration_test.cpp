// The correction model inverts a planted distortion exactly and touches only what a sample
// carries.
#include "fusion/sensor_calibration.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "fusion/rotation.hpp"

namespace imu::fusion {
namespace {

Mat3 random_matrix_near_identity(std::mt19937_64& rng, double size) {
  std::uniform_real_distribution<double> u(-size, size);
  Mat3 m = Mat3::Identity();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m(i, j) += u(rng);
  return m;
}

Vec3 random_vec(std::mt19937_64& rng, double size) {
  std::uniform_real_distribution<double> u(-size, size);
  return Vec3(u(rng), u(rng), u(rng));
}

TEST(SensorCalibration, DefaultsAreIdentity) {
  const SensorCalibration c;
  ImuSample s;
  s.gyro_radps = Vec3(0.1, -0.2, 0.3);
  s.accel_mps2 = Vec3(0.5, 1.0, 9.7);
  s.field_uT = Vec3(20.0, -5.0, -40.0);
  s.has_gyro = s.has_accel = s.has_mag = true;
  const ImuSample out = apply_calibration(c, s);
  EXPECT_EQ(out.gyro_radps, s.gyro_radps);
  EXPECT_EQ(out.accel_mps2, s.accel_mps2);
  EXPECT_EQ(out.field_uT, s.field_uT);
  EXPECT_TRUE(is_usable(c));
}

TEST(SensorCalibration, InvertsAPlantedDistortion) {
  std::mt19937_64 rng(42);
  for (int trial = 0; trial < 50; ++trial) {
    // The sensor: raw = D (truth) + offset, for each quantity.
    const Vec3 gyro_bias = random_vec(rng, 0.1);
    const Vec3 accel_bias = random_vec(rng, 0.3);
    const Mat3 D_accel = random_matrix_near_identity(rng, 0.03);
    const Vec3 hard_iron = random_vec(rng, 60.0);
    const Mat3 D_mag = random_matrix_near_identity(rng, 0.15);

    SensorCalibration c;
    c.gyro_bias_radps = gyro_bias;
    c.accel_bias_mps2 = accel_bias;
    c.accel_correction = D_accel.inverse();
    c.hard_iron_uT = hard_iron;
    c.soft_iron = D_mag.inverse();
    ASSERT_TRUE(is_usable(c));

    const Vec3 gyro = random_vec(rng, 3.0);
    const Vec3 accel = random_vec(rng, 15.0);
    const Vec3 field = random_vec(rng, 50.0);
    ImuSample raw;
    raw.t_s = 12.5;
    raw.temperature_degC = 31.0;
    raw.has_temperature = true;
    raw.gyro_radps = gyro + gyro_bias;
    raw.accel_mps2 = D_accel * accel + accel_bias;
    raw.field_uT = D_mag * field + hard_iron;
    raw.has_gyro = raw.has_accel = raw.has_mag = true;

    const ImuSample out = apply_calibration(c, raw);
    EXPECT_LT((out.gyro_radps - gyro).norm(), 1e-14);
    EXPECT_LT((out.accel_mps2 - accel).norm(), 1e-12);
    EXPECT_LT((out.field_uT - field).norm(), 1e-11);
    EXPECT_EQ(out.t_s, raw.t_s);
    EXPECT_EQ(out.temperature_degC, raw.temperature_degC);
    EXPECT_TRUE(out.has_gyro && out.has_accel && out.has_mag && out.has_temperature);
    // The single-quantity forms agree.
    EXPECT_EQ(calibrate_field(c, raw.field_uT), out.field_uT);
    EXPECT_EQ(calibrate_accel(c, raw.accel_mps2), out.accel_mps2);
  }
}

TEST(SensorCalibration, AbsentQuantitiesAreLeftAlone) {
  SensorCalibration c;
  c.gyro_bias_radps = Vec3(1, 2, 3);
  c.accel_bias_mps2 = Vec3(1, 1, 1);
  c.hard_iron_uT = Vec3(10, 10, 10);
  c.soft_iron = 2.0 * Mat3::Identity();
  ImuSample s;
  s.gyro_radps = Vec3(5, 5, 5);
  s.accel_mps2 = Vec3(7, 7, 7);
  s.field_uT = Vec3(std::numeric_limits<double>::quiet_NaN(), 0, 0);  // meaningless when absent
  s.has_gyro = true;
  const ImuSample out = apply_calibration(c, s);
  EXPECT_EQ(out.gyro_radps, Vec3(4, 3, 2));
  EXPECT_EQ(out.accel_mps2, s.accel_mps2);
  EXPECT_TRUE(std::isnan(out.field_uT.x()));
  EXPECT_FALSE(out.has_accel);
  EXPECT_FALSE(out.has_mag);
}

TEST(SensorCalibration, UnusableCalibrationsAreRecognised) {
  SensorCalibration c;
  c.hard_iron_uT.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(is_usable(c));
  SensorCalibration singular;
  singular.soft_iron(2, 2) = 0.0;
  EXPECT_FALSE(is_usable(singular));
  SensorCalibration flat;
  flat.accel_correction = Vec3(1.0, 1.0, 1e-9).asDiagonal();
  EXPECT_FALSE(is_usable(flat));
}

}  // namespace
}  // namespace imu::fusion
