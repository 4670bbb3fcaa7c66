// The field's dip as a tilt reference (fusion/attitude_ekf_mag.cpp, fuse_dip): the home dip as
// state 10, its start, its walk while the board turns, what it corrects and what it costs when
// the field changes without the disturbance detector seeing it.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "fusion/attitude_ekf.hpp"
#include "fusion/attitude_error.hpp"
#include "fusion/rotation.hpp"
#include "tests/fusion/motion_boards.hpp"

namespace imu::fusion {
namespace {

double dip_of(const Vec3& field_world_uT) {
  return std::atan2(-field_world_uT.z(), std::hypot(field_world_uT.x(), field_world_uT.y()));
}

// The horizontal world axis across the field: a tilt about it changes the dip.
Vec3 axis_across(const Vec3& field_world_uT) {
  const double h = std::hypot(field_world_uT.x(), field_world_uT.y());
  return Vec3(field_world_uT.y() / h, -field_world_uT.x() / h, 0.0);
}

TEST(AttitudeEkfDip, TheHomeDipStartsAsTheFieldShowsItWithTheTiltsUncertainty) {
  SwayingBoard board;
  board.q_true = Quat(rotation_from_yaw_pitch_roll(0.4, 0.2, -0.3));
  const BoardSample first = board.step(0.01);
  AttitudeEkf ekf;
  ekf.update(first);
  const AttitudeEkfState& s = ekf.state();
  ASSERT_TRUE(s.heading_initialised);
  const Vec3 m_w = s.q_enu_from_board * first.field_uT;
  EXPECT_NEAR(s.field_dip_rad, dip_of(m_w), 1e-12);
  // Seen through the tilt error e, the dip's error is −a·e plus the field's noise.
  const Vec3 a = axis_across(m_w);
  const double noise = ekf.params().mag.noise_sigma_uT / m_w.norm();
  EXPECT_NEAR(s.P(kFieldDipState, kFieldDipState), a.dot(s.P.topLeftCorner<3, 3>() * a) + noise * noise, 1e-15);
  const Vec3 cross = s.P.block<3, 1>(0, kFieldDipState);
  EXPECT_LT((cross + s.P.topLeftCorner<3, 3>() * a).norm(), 1e-15);
  EXPECT_EQ(s.P(kFieldDipState, 3), 0.0) << "no bias error is in a dip seen at once";
}

TEST(AttitudeEkfDip, TurningWalksTheHomeDipByTheResidualPerRootRadian) {
  AttitudeEkfParams params;
  params.mag.heading_residual_rad = 0.01;
  SwayingBoard board;
  AttitudeEkf ekf(params);
  ekf.update(board.step(0.01));
  const double before = ekf.state().P(kFieldDipState, kFieldDipState);
  const Vec3 rate(0.3, -0.4, 1.2);  // 1.3 rad/s, the bias estimate still zero
  for (int i = 0; i < 100; ++i) ASSERT_TRUE(ekf.predict(rate, 0.01));
  const double turned_rad = 1.3 * 1.0;
  EXPECT_NEAR(ekf.state().P(kFieldDipState, kFieldDipState) - before, 0.01 * 0.01 * turned_rad, 1e-12);

  params.mag.heading_residual_rad = 0.0;  // an exact calibration: the home dip stays as known
  AttitudeEkf exact(params);
  exact.update(SwayingBoard().step(0.01));
  const double exact_before = exact.state().P(kFieldDipState, kFieldDipState);
  for (int i = 0; i < 100; ++i) ASSERT_TRUE(exact.predict(rate, 0.01));
  EXPECT_EQ(exact.state().P(kFieldDipState, kFieldDipState), exact_before);
}

TEST(AttitudeEkfDip, AFieldSteeperThanHomeTurnsTheTiltTowardsIt) {
  // A still board, settled; then one field turned 1° about the axis across it (its dip 1°
  // steeper, its heading and norm the same). With the dip the tilt moves so that the field it
  // sees is less steep than before; without, the tilt does not move at all.
  for (const bool dip : {true, false}) {
    SwayingBoard board;
    board.rate_amp_radps = 0.0;
    board.sway_amp_mps2 = 0.0;
    board.gyro_bias_radps.setZero();
    AttitudeEkfParams params;
    params.mag.dip_corrects_tilt = dip;
    AttitudeEkf ekf(params);
    for (int i = 0; i < 500; ++i) ekf.update(board.step(0.01));
    const Vec3 a = axis_across(kMotionFieldEnu_uT);
    const Quat steeper(Eigen::AngleAxisd(deg_to_rad(1.0), -a));
    const Vec3 field_b = board.q_true.conjugate() * (steeper * kMotionFieldEnu_uT);
    ASSERT_NEAR(rad_to_deg(dip_of(steeper * kMotionFieldEnu_uT) - dip_of(kMotionFieldEnu_uT)), 1.0, 1e-9);
    const Quat q_before = ekf.state().q_enu_from_board;
    const double seen_before = dip_of(q_before * field_b) - ekf.state().field_dip_rad;
    ASSERT_TRUE(ekf.update_mag(field_b));
    const Quat q_after = ekf.state().q_enu_from_board;
    const double tilt_moved = attitude_error(q_after, q_before).inclination_rad;
    if (dip) {
      const double seen_after = dip_of(q_after * field_b) - ekf.state().field_dip_rad;
      EXPECT_GT(tilt_moved, 1e-6);
      EXPECT_LT(std::abs(seen_after), std::abs(seen_before));
    } else {
      EXPECT_LT(tilt_moved, 1e-9);
    }
  }
}

struct TiltRun {
  double rms_deg = 0.0;
  double worst_deg = 0.0;
};

// The swaying, turning board under the bounded-motion model for duration_s, the tilt error
// scored after 10 s; the world field turned by `turn` from turn_from_s to turn_to_s.
TiltRun run_swaying(bool dip, double residual_rad, double duration_s, const Quat& turn = Quat::Identity(),
                    double turn_from_s = 0.0, double turn_to_s = 0.0) {
  SwayingBoard board;
  AttitudeEkfParams params;
  params.bounded.enabled = true;
  params.mag.dip_corrects_tilt = dip;
  params.mag.heading_residual_rad = residual_rad;
  AttitudeEkf ekf(params);
  ekf.update(board.step(0.01));
  double sum2 = 0.0;
  long n = 0;
  TiltRun r;
  while (board.t_s < duration_s) {
    board.field_turn = (board.t_s >= turn_from_s && board.t_s < turn_to_s) ? turn : Quat::Identity();
    ekf.update(board.step(0.01));
    if (board.t_s < 10.0) continue;
    const double e = rad_to_deg(attitude_error(ekf.estimate().q_world_from_board, board.q_true).inclination_rad);
    sum2 += e * e;
    ++n;
    r.worst_deg = std::max(r.worst_deg, e);
  }
  r.rms_deg = std::sqrt(sum2 / static_cast<double>(n));
  return r;
}

TEST(AttitudeEkfDip, OnASwayingBoardTheDipCutsTheTiltErrorAtTheDefaultResidual) {
  // Sway of 2 m/s² that the bounded model must tell from tilt, turns of 1 rad/s and a raw gyro
  // bias of 0.03 rad/s: the dip corrects the tilt across the field even though its reference
  // walks by the default 1° per √rad (measured 0.90° against 1.01° RMS, worst 2.6° against 4.3°).
  const double residual = AttitudeEkfParams{}.mag.heading_residual_rad;
  const TiltRun with = run_swaying(true, residual, 60.0);
  const TiltRun without = run_swaying(false, residual, 60.0);
  EXPECT_LT(with.rms_deg, 0.95 * without.rms_deg) << with.rms_deg << " vs " << without.rms_deg;
  EXPECT_LT(with.worst_deg, 0.7 * without.worst_deg) << with.worst_deg << " vs " << without.worst_deg;
}

TEST(AttitudeEkfDip, AFieldTurnedUnseenCostsTheTiltNothingUnlessTheCalibrationIsDeclaredExact) {
  // The world field turned 2° steeper or shallower for 30 s: norm and dip within the detector's
  // tolerances, so the field stays "clean". Its reference walking by the residual as the board
  // turns, the dip follows the change; declared exact (residual 0), the home dip stays put and
  // the changed field pulls the tilt. Measured RMS tilt: 0.78° with the dip, 0.87° without,
  // 0.95° (steeper) and 1.30° (shallower) declared exact.
  const double residual = AttitudeEkfParams{}.mag.heading_residual_rad;
  for (const double deg : {2.0, -2.0}) {
    const Quat turn(Eigen::AngleAxisd(deg_to_rad(deg), -axis_across(kMotionFieldEnu_uT)));
    const TiltRun with = run_swaying(true, residual, 80.0, turn, 20.0, 50.0);
    const TiltRun without = run_swaying(false, residual, 80.0, turn, 20.0, 50.0);
    const TiltRun exact = run_swaying(true, 0.0, 80.0, turn, 20.0, 50.0);
    EXPECT_LT(with.rms_deg, without.rms_deg) << deg;
    EXPECT_GT(exact.rms_deg, without.rms_deg) << deg;
  }
}

}  // namespace
}  // namespace imu::fusion
