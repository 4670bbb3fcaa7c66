// The rest detector on its own (fusion/rest_detector.hpp): known answers for a still board, a
// slow turn below the gyro threshold and a board that is shaken.
#include "fusion/rest_detector.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "tests/support/sensor_constants.hpp"

namespace imu::fusion {
namespace {

using test::kDt;
const Vec3 kGravity(0.0, 0.0, 9.81);
const Vec3 kField(0.0, 21.0, -43.0);

// One cycle: accelerometer and field first (as the filter sees them), then the gyro.
bool step(const RestDetectorParams& p, RestDetectorState& s, const Vec3& gyro, const Vec3& accel, const Vec3& field) {
  rest_detector::update_accel(p, s, accel, kDt);
  rest_detector::update_field(p, s, field, kDt);
  return rest_detector::update_gyro(p, s, gyro, kDt, Vec3::Zero(), 0.0);
}

TEST(RestDetector, AStillBoardIsAtRestAfterTheMinimumDurationAndNotBefore) {
  const RestDetectorParams p;
  RestDetectorState s;
  const int min_steps = static_cast<int>(std::ceil(p.min_duration_s / kDt));
  int first_at_rest = -1;
  for (int i = 0; i < 3 * min_steps; ++i) {
    if (step(p, s, Vec3::Zero(), kGravity, kField) && first_at_rest < 0) first_at_rest = i;
  }
  ASSERT_GE(first_at_rest, 0);
  // The first cycle only anchors the run; every later one adds dt.
  EXPECT_GE((first_at_rest + 1) * kDt, p.min_duration_s - 1e-9);
  EXPECT_LE(first_at_rest, min_steps + 2);
  EXPECT_TRUE(s.at_rest);
}

TEST(RestDetector, ASlowTurnBelowTheGyroThresholdIsNotRestBecauseTheAccelerometerDrifts) {
  const RestDetectorParams p;
  RestDetectorState s;
  const double rate = 0.5 * p.gyro_threshold_radps;  // about x: the accelerometer turns in y-z
  bool ever_at_rest = false;
  for (int i = 0; i < 1000; ++i) {
    const double angle = rate * kDt * i;
    const Vec3 accel(0.0, 9.81 * std::sin(angle), 9.81 * std::cos(angle));
    ever_at_rest |= step(p, s, Vec3(rate, 0.0, 0.0), accel, kField);
  }
  EXPECT_FALSE(ever_at_rest);
}

TEST(RestDetector, ATurnAboutTheVerticalIsNotRestBecauseTheFieldDrifts) {
  const RestDetectorParams p;
  RestDetectorState s;
  // Below the gyro threshold, but fast enough that a 21 µT horizontal field moves by more than
  // the field drift within the minimum duration (the low-pass lags by its time constant).
  const double rate = 0.9 * p.gyro_threshold_radps;
  ASSERT_GT(21.0 * rate * (p.min_duration_s - p.filter_tau_s), p.field_drift_uT);
  bool ever_at_rest = false;
  for (int i = 0; i < 1000; ++i) {
    const double angle = rate * kDt * i;
    const Vec3 field(21.0 * std::sin(angle), 21.0 * std::cos(angle), -43.0);
    ever_at_rest |= step(p, s, Vec3(0.0, 0.0, rate), kGravity, field);
  }
  EXPECT_FALSE(ever_at_rest);
}

TEST(RestDetector, AShakeEndsTheRestAndItTakesTheMinimumDurationAgain) {
  const RestDetectorParams p;
  RestDetectorState s;
  for (int i = 0; i < 300; ++i) step(p, s, Vec3::Zero(), kGravity, kField);
  ASSERT_TRUE(s.at_rest);
  EXPECT_FALSE(step(p, s, Vec3(1.0, 0.0, 0.0), kGravity, kField));  // a knock on the gyro
  EXPECT_EQ(s.time_s, 0.0);
  int steps_to_rest = 0;
  while (!step(p, s, Vec3::Zero(), kGravity, kField) && steps_to_rest < 1000) ++steps_to_rest;
  EXPECT_GE((steps_to_rest + 1) * kDt, p.min_duration_s - 1e-9);
}

TEST(RestDetector, InterruptEndsTheRest) {
  const RestDetectorParams p;
  RestDetectorState s;
  for (int i = 0; i < 300; ++i) step(p, s, Vec3::Zero(), kGravity, kField);
  ASSERT_TRUE(s.at_rest);
  rest_detector::interrupt(s);
  EXPECT_FALSE(s.at_rest);
  EXPECT_EQ(s.time_s, 0.0);
}

}  // namespace
}  // namespace imu::fusion
