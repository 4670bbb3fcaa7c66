// The whole estimator on one board: the filter's prior for the array's common gyro bias, a
// quantised noise-free board that stays fused, and what the output does when no sensor is
// fused at all.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "fusion/attitude_error.hpp"
#include "fusion/board_estimator.hpp"
#include "fusion/rotation.hpp"
#include "tests/support/rotation_vector.hpp"
#include "tests/support/sensor_constants.hpp"

namespace imu::fusion {
// Named: the test files of an area are compiled together in batches.
namespace board_estimator_test {
namespace {

using test::kDt;
const Vec3 kFieldEnu_uT(0.0, 21.5, -44.0);

BoardEstimatorParams thesis_params(int sensors) {
  BoardEstimatorParams p;
  p.array.sensor_count = sensors;
  for (int k = 0; k < sensors; ++k)
    p.array.geometry[static_cast<std::size_t>(k)].position_m = Vec3(0.0254 * (k % 2), 0.03556 * (k / 2), 0.0);
  return p;
}

TEST(BoardEstimator, TheFilterPriorsOfTheCombinedGyrosErrorsAreThoseOfTheWeightedMean) {
  // One sensor: its own bias prior and scale residual, exactly. Four equal ones: the mean of
  // four independent chips' errors, σ/2. Unequal ones: σ·√(Σw²)/Σw.
  const BoardEstimatorParams one = thesis_params(1);
  EXPECT_EQ(combined_gyro_error_share(one.array), 1.0);
  EXPECT_EQ(BoardEstimator(one).ekf().params().gyro.bias_initial_sigma_radps, one.ekf.gyro.bias_initial_sigma_radps);
  EXPECT_EQ(BoardEstimator(one).ekf().params().gyro.scale_residual, one.ekf.gyro.scale_residual);

  const BoardEstimatorParams four = thesis_params(4);
  EXPECT_NEAR(combined_gyro_error_share(four.array), 0.5, 1e-15);
  EXPECT_NEAR(BoardEstimator(four).ekf().params().gyro.bias_initial_sigma_radps,
              0.5 * four.ekf.gyro.bias_initial_sigma_radps, 1e-15);
  EXPECT_NEAR(BoardEstimator(four).ekf().params().gyro.scale_residual, 0.5 * four.ekf.gyro.scale_residual, 1e-15);

  BoardEstimatorParams mixed = thesis_params(2);
  mixed.array.noise[1].gyro_var_radps2 = 4.0 * mixed.array.noise[0].gyro_var_radps2;  // weights 1 and 1/4
  EXPECT_NEAR(combined_gyro_error_share(mixed.array), std::sqrt(1.0 + 1.0 / 16.0) / 1.25, 1e-15);
}

// Readings of a rigid board turning at `rate` about z (board axes) from level, heading north,
// quantised to each chip's LSB and without white noise; sensor k's gyro reads a constant bias.
struct QuietBoard {
  BoardEstimatorParams params;
  Vec3 rate_radps = Vec3::Zero();
  Vec3 angular_accel_radps2 = Vec3::Zero();
  Quat q_true = Quat::Identity();  // world (ENU) from board
  double t_s = 0.0;

  explicit QuietBoard(int sensors) : params(thesis_params(sensors)) {}

  static Vec3 quantised(const Vec3& v, double lsb) { return (v / lsb).array().round().matrix() * lsb; }

  std::vector<ImuSample> step() {
    t_s += kDt;
    const Vec3 rate_before = rate_radps;
    rate_radps += angular_accel_radps2 * kDt;
    q_true = (q_true * test::quat_from_rotation_vector(0.5 * (rate_before + rate_radps) * kDt)).normalized();
    std::vector<ImuSample> out(static_cast<std::size_t>(params.array.sensor_count));
    for (std::size_t k = 0; k < out.size(); ++k) {
      const SensorRange& range = params.array.range[k];
      const Vec3 r = params.array.geometry[k].position_m;
      const Vec3 bias(0.002 * static_cast<double>(k), -0.001, 0.0015 * static_cast<double>(k % 2));
      ImuSample& s = out[k];
      s.t_s = t_s;
      s.gyro_radps = quantised(rate_radps + bias, range.gyro_range_radps / kFullScaleCounts);
      const Vec3 f = q_true.conjugate() * Vec3(0.0, 0.0, test::kG) + rate_radps.cross(rate_radps.cross(r)) +
                     angular_accel_radps2.cross(r);
      s.accel_mps2 = quantised(f, range.accel_range_mps2 / kFullScaleCounts);
      s.field_uT = quantised(q_true.conjugate() * kFieldEnu_uT, range.field_lsb_uT);
      s.has_gyro = s.has_accel = s.has_mag = true;
    }
    return out;
  }
};

TEST(BoardEstimator, AQuietBoardStaysFused) {
  // A chip whose noise is under one LSB: on a still board every reading repeats from the first
  // cycle on, then under a steady turn about the vertical the gyro and accelerometer readings
  // still repeat while the field turns. Sensors that agree are
  // never excluded, and the output stays on the truth.
  QuietBoard board(4);
  BoardEstimator est(board.params);
  for (int c = 0; c < 6000; ++c) {
    // From 30 s on, 0.5 s of spin-up to 0.1 rad/s (5.7 °/s, above the rest threshold).
    board.angular_accel_radps2 = c >= 3000 && c < 3050 ? Vec3(0.0, 0.0, 0.2) : Vec3::Zero();
    const AttitudeEstimate& e = est.update(board.step());
    const BoardSample& b = est.board_sample();
    ASSERT_EQ(b.gyro_sensor_mask, 0xFu) << c;
    ASSERT_EQ(b.accel_sensor_mask, 0xFu) << c;
    ASSERT_EQ(b.mag_sensor_mask, 0xFu) << c;
    if (c >= 500) {
      ASSERT_LT(rad_to_deg(attitude_error(e.q_world_from_board, board.q_true).total_rad), 0.5) << c;
    }
  }
  for (int k = 0; k < 4; ++k) EXPECT_EQ(est.array().sensor_state(k), SensorState::ok) << k;
}

TEST(BoardEstimator, AllSensorsOutRaisesTheFlagWithinOneCycle) {
  // The board turns steadily; then no sensor delivers anything for half a second. In the first
  // cycle without data the board sample says so (no gyro, empty masks), and the output coasts:
  // it keeps turning at the last rate while its covariance grows every cycle.
  QuietBoard board(4);
  BoardEstimator est(board.params);
  for (int c = 0; c < 2000; ++c) {
    board.angular_accel_radps2 = c >= 500 && c < 800 ? Vec3(0.0, 0.0, 0.1) : Vec3::Zero();  // to 0.3 rad/s
    est.update(board.step());
  }
  ASSERT_EQ(est.board_sample().gyro_sensor_mask, 0xFu);
  const double error_before_deg = rad_to_deg(attitude_error(est.estimate().q_world_from_board, board.q_true).total_rad);
  double trace_before = est.estimate().attitude_covariance_rad2.trace();
  for (int c = 0; c < 50; ++c) {
    std::vector<ImuSample> none = board.step();
    for (ImuSample& s : none) s.has_gyro = s.has_accel = s.has_mag = false;  // stamped, empty
    const AttitudeEstimate& e = est.update(none);
    const BoardSample& b = est.board_sample();
    ASSERT_FALSE(b.has_gyro) << c;
    ASSERT_EQ(b.gyro_sensor_mask, 0u) << c;
    ASSERT_EQ(b.accel_sensor_mask, 0u) << c;
    ASSERT_EQ(b.mag_sensor_mask, 0u) << c;
    const double trace = e.attitude_covariance_rad2.trace();
    ASSERT_GT(trace, trace_before) << c;
    trace_before = trace;
    ASSERT_LT(rad_to_deg(attitude_error(e.q_world_from_board, board.q_true).total_rad), error_before_deg + 0.2) << c;
  }
  est.update(board.step());
  EXPECT_TRUE(est.board_sample().has_gyro);
  EXPECT_EQ(est.board_sample().gyro_sensor_mask, 0xFu);
}

}  // namespace
}  // namespace board_estimator_test
}  // namespace imu::fusion
