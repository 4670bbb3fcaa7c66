// What the daemon tells the estimator about its chips: the gyro reading's age follows the
// configured DLPF on real MPU-9250s and is zero for the simulated ones.
#include <gtest/gtest.h>

#include "daemon/config.hpp"
#include "daemon/service.hpp"

namespace imu::daemon {
namespace {

Config board_with_dlpf(BoardKind kind, int dlpf_hz) {
  Config c = default_config();
  c.board.kind = kind;
  c.board.sensors.resize(4);
  for (SensorConfig& s : c.board.sensors) s.dlpf_hz = dlpf_hz;
  return c;
}

TEST(EstimatorParams, GyroDelayIsTheDatasheetGroupDelayOfTheConfiguredDlpf) {
  // MPU-9250 register map, CONFIG: DLPF_CFG 3 (41 Hz) 5.9 ms, 2 (92 Hz) 3.9 ms, 5 (10 Hz) 17.85 ms.
  EXPECT_DOUBLE_EQ(estimator_params_from_config(board_with_dlpf(BoardKind::linux_i2c, 41)).ekf.gyro_delay_s, 5.9e-3);
  EXPECT_DOUBLE_EQ(estimator_params_from_config(board_with_dlpf(BoardKind::linux_i2c, 92)).ekf.gyro_delay_s, 3.9e-3);
  EXPECT_DOUBLE_EQ(estimator_params_from_config(board_with_dlpf(BoardKind::linux_i2c, 10)).ekf.gyro_delay_s, 17.85e-3);
  // Sensors set differently: their mean.
  Config mixed = board_with_dlpf(BoardKind::linux_i2c, 41);
  mixed.board.sensors[0].dlpf_hz = 92;
  EXPECT_NEAR(estimator_params_from_config(mixed).ekf.gyro_delay_s, (3.9e-3 + 3 * 5.9e-3) / 4, 1e-15);
}

TEST(EstimatorParams, SimulatedChipsHaveNoGyroDelay) {
  // The simulated MPU-9250 latches the truth of the latch instant, whatever its DLPF.
  EXPECT_EQ(estimator_params_from_config(board_with_dlpf(BoardKind::simulated, 41)).ekf.gyro_delay_s, 0.0);
  EXPECT_EQ(estimator_params_from_config(board_with_dlpf(BoardKind::simulated, 5)).ekf.gyro_delay_s, 0.0);
}

TEST(EstimatorParams, TheFieldIsHalfAMagnetometerPeriodOldOnTheSimulatedChips) {
  // The AK8963 runs free at 100 Hz and is read at unrelated instants: 5 ms old on average. The
  // simulated chips have no conversion time on top; real ones keep the filter's default, which
  // allows for it (and the read).
  EXPECT_DOUBLE_EQ(estimator_params_from_config(board_with_dlpf(BoardKind::simulated, 41)).ekf.mag_delay_s, 0.005);
  EXPECT_DOUBLE_EQ(estimator_params_from_config(board_with_dlpf(BoardKind::linux_i2c, 41)).ekf.mag_delay_s,
                   fusion::AttitudeEkfParams{}.mag_delay_s);
}

TEST(EstimatorParams, BoundedMotionSwitchesTheVelocityModelOnAndTheFieldsBiasCorrectionOff) {
  Config c = board_with_dlpf(BoardKind::simulated, 41);
  const fusion::AttitudeEkfParams free_ekf = estimator_params_from_config(c).ekf;
  EXPECT_FALSE(free_ekf.bounded_motion);
  EXPECT_TRUE(free_ekf.mag_corrects_bias);
  c.fusion.motion_model = MotionModel::bounded;
  c.fusion.bounded_velocity_sigma_mps = 0.8;
  c.fusion.bounded_position_sigma_m = 0.3;
  const fusion::AttitudeEkfParams bounded = estimator_params_from_config(c).ekf;
  EXPECT_TRUE(bounded.bounded_motion);
  EXPECT_EQ(bounded.bounded_velocity_std_mps, 0.8);
  EXPECT_EQ(bounded.bounded_position_std_m, 0.3);
  EXPECT_FALSE(bounded.mag_corrects_bias);
}

}  // namespace
}  // namespace imu::daemon
