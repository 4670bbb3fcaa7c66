// What the timing keys tell the estimator: a written age reaches its parameters exactly, a
// sensor's own timing wins over the board's, and without the keys the ages are those the
// MPU-9250 datasheet gives for the DLPF setting plus half the period a sample is held for (and
// the field age the EKF assumes).
#include <gtest/gtest.h>

#include <cmath>

#include "daemon/config.hpp"
#include "daemon/pipeline_params.hpp"
#include "daemon/sim_config.hpp"
#include "fusion/attitude_ekf.hpp"
#include "hal/mpu9250_registers.hpp"

namespace imu::daemon {
namespace {

Config real_board(int dlpf_hz) {
  Config c = default_config();
  c.board.kind = BoardKind::linux_i2c;
  for (SensorConfig& s : c.board.sensors) s.dlpf_hz = dlpf_hz;
  return c;
}

TEST(TimingConfig, WrittenGyroDelayReachesTheEstimatorExactly) {
  const Config c = parse_config(R"(board:
  kind: linux_i2c
  timing: {gyro_delay_s: 0.0037, mag_age_s: 0.0123}
  sensors:
    - {name: a}
    - {name: b, mux_channel: 3}
    - {name: c, mux_channel: 5}
)",
                                "timing.yaml");
  const fusion::BoardEstimatorParams p = estimator_params_from_config(c);
  EXPECT_EQ(p.ekf.gyro.delay_s, 0.0037);
  EXPECT_EQ(p.ekf.mag.age_s, 0.0123);
}

// Half of the sampler's 1 kHz output period: a reading is on average this old when it is read.
constexpr double kHeldAt1kHz_s = 0.5e-3;

TEST(TimingConfig, AbsentKeysGiveTheDatasheetDelaysOfTheDlpfAndHalfTheOutputPeriod) {
  const Config c = real_board(41);
  for (int k = 0; k < static_cast<int>(c.board.sensors.size()); ++k) {
    const SensorTiming t = resolved_timing(c, k);
    EXPECT_EQ(t.gyro_delay_s, 5.9e-3 + kHeldAt1kHz_s) << k;    // register map, CONFIG: DLPF_CFG 3 (41 Hz)
    EXPECT_EQ(t.accel_delay_s, 4.88e-3 + kHeldAt1kHz_s) << k;  // ACCEL_CONFIG 2: A_DLPF_CFG 3 (44.8 Hz)
    EXPECT_EQ(t.mag_age_s, fusion::AttitudeEkfParams{}.mag.age_s) << k;
  }
  const fusion::BoardEstimatorParams p = estimator_params_from_config(c);
  EXPECT_EQ(p.ekf.gyro.delay_s, 5.9e-3 + kHeldAt1kHz_s);
  EXPECT_EQ(p.ekf.mag.age_s, fusion::AttitudeEkfParams{}.mag.age_s);
  // Another bandwidth, another row: 92 Hz is DLPF_CFG 2.
  EXPECT_EQ(resolved_timing(real_board(92), 0).gyro_delay_s, 3.9e-3 + kHeldAt1kHz_s);
  EXPECT_EQ(resolved_timing(real_board(92), 0).accel_delay_s, 2.88e-3 + kHeldAt1kHz_s);
  // 250 Hz (DLPF_CFG 0) bypasses the divider: the output runs at 8 kHz, held 62.5 µs on average.
  EXPECT_EQ(resolved_timing(real_board(250), 0).gyro_delay_s, 0.97e-3 + 0.5 / 8000.0);
}

TEST(TimingConfig, TheDataReadyReferenceIsReadAsItsSampleAppearsAndTheOthersHalfAPeriodLate) {
  Config c = real_board(41);
  c.sampler.data_ready_mode = true;
  c.board.data_ready_gpio.sensor = 1;
  EXPECT_EQ(resolved_timing(c, 1).gyro_delay_s, 5.9e-3);
  EXPECT_EQ(resolved_timing(c, 1).accel_delay_s, 4.88e-3);
  EXPECT_EQ(resolved_timing(c, 0).gyro_delay_s, 5.9e-3 + kHeldAt1kHz_s);
  EXPECT_EQ(resolved_timing(c, 2).accel_delay_s, 4.88e-3 + kHeldAt1kHz_s);
}

// The hold is uniform over one output period: its spread, T/√12, is the uncertainty of the
// instant a gyro reading belongs to. The data-ready reference has none; a written delay
// describes its recording's timing, so it carries none either.
TEST(TimingConfig, TheImpliedGyroDelayCarriesTheHoldsSpreadAndTheReferenceAndAWrittenDelayNone) {
  Config c = real_board(41);
  EXPECT_DOUBLE_EQ(resolved_timing(c, 0).gyro_time_sigma_s, 1e-3 / std::sqrt(12.0));
  EXPECT_DOUBLE_EQ(resolved_timing(real_board(250), 0).gyro_time_sigma_s, (1.0 / 8000.0) / std::sqrt(12.0));
  c.sampler.data_ready_mode = true;
  c.board.data_ready_gpio.sensor = 1;
  EXPECT_EQ(resolved_timing(c, 1).gyro_time_sigma_s, 0.0);
  EXPECT_DOUBLE_EQ(resolved_timing(c, 2).gyro_time_sigma_s, 1e-3 / std::sqrt(12.0));
  const fusion::BoardEstimatorParams p = estimator_params_from_config(c);
  EXPECT_EQ(p.array.gyro_time_var_s2[1], 0.0);
  EXPECT_DOUBLE_EQ(p.array.gyro_time_var_s2[2], 1e-6 / 12.0);

  Config written = real_board(41);
  written.board.timing.gyro_delay_s = 0.0035;
  written.board.sensors[3].timing.gyro_delay_s = 0.004;
  for (int k = 0; k < 4; ++k) EXPECT_EQ(resolved_timing(written, k).gyro_time_sigma_s, 0.0) << k;
  EXPECT_EQ(estimator_params_from_config(written).array.gyro_time_var_s2[0], 0.0);
}

TEST(TimingConfig, SimulatedChipsWithDatasheetTimingDelayAsTheirDlpfRowAndTheirHold) {
  Config c = default_config();  // DLPF 41 Hz
  c.board.kind = BoardKind::simulated;
  ASSERT_EQ(c.sim.params().chip_timing, hal::sim::ChipTiming::datasheet);
  const SensorTiming t = resolved_timing(c, 0);
  EXPECT_EQ(t.gyro_delay_s, 5.9e-3 + kHeldAt1kHz_s);
  EXPECT_EQ(t.accel_delay_s, 4.88e-3 + kHeldAt1kHz_s);
  EXPECT_EQ(t.mag_age_s, 0.5 / hal::ak8963::kModeContinuous2Hz);
  const fusion::BoardEstimatorParams p = estimator_params_from_config(c);
  EXPECT_EQ(p.ekf.gyro.delay_s, 5.9e-3 + kHeldAt1kHz_s);
  EXPECT_EQ(p.ekf.accel.delay_s, 4.88e-3 + kHeldAt1kHz_s);
  EXPECT_EQ(p.ekf.mag.age_s, 0.5 / hal::ak8963::kModeContinuous2Hz);
}

TEST(TimingConfig, InstantaneousSimulatedChipsHaveNoFilterDelayOnlyTheirHoldAndHalfAPeriodFieldAge) {
  Config c = default_config();
  c.board.kind = BoardKind::simulated;
  c.sim.params().chip_timing = hal::sim::ChipTiming::instantaneous;
  const SensorTiming t = resolved_timing(c, 0);
  EXPECT_EQ(t.gyro_delay_s, kHeldAt1kHz_s);
  EXPECT_EQ(t.accel_delay_s, kHeldAt1kHz_s);
  EXPECT_EQ(t.mag_age_s, 0.5 / hal::ak8963::kModeContinuous2Hz);
  const fusion::BoardEstimatorParams p = estimator_params_from_config(c);
  EXPECT_EQ(p.ekf.gyro.delay_s, kHeldAt1kHz_s);
  EXPECT_EQ(p.ekf.accel.delay_s, kHeldAt1kHz_s);
  EXPECT_EQ(p.ekf.mag.age_s, 0.5 / hal::ak8963::kModeContinuous2Hz);
}

TEST(TimingConfig, SensorTimingWinsOverTheBoardsAndAgesDifferingAreAveraged) {
  Config c = real_board(41);
  c.board.sensors.resize(2);
  c.board.timing.gyro_delay_s = 0.004;
  c.board.timing.accel_delay_s = 0.006;
  c.board.sensors[1].timing.gyro_delay_s = 0.002;
  c.board.sensors[1].timing.mag_age_s = 0.03;
  EXPECT_EQ(resolved_timing(c, 0).gyro_delay_s, 0.004);
  EXPECT_EQ(resolved_timing(c, 1).gyro_delay_s, 0.002);
  EXPECT_EQ(resolved_timing(c, 1).accel_delay_s, 0.006);  // the board's, not the datasheet's
  EXPECT_EQ(resolved_timing(c, 1).mag_age_s, 0.03);
  const fusion::BoardEstimatorParams p = estimator_params_from_config(c);
  EXPECT_EQ(p.ekf.gyro.delay_s, (0.004 + 0.002) / 2);
  EXPECT_EQ(p.ekf.mag.age_s, (fusion::AttitudeEkfParams{}.mag.age_s + 0.03) / 2);
}

}  // namespace
}  // namespace imu::daemon
