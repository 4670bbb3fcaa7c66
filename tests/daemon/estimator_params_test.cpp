// What the daemon tells the estimator: the gyro reading's age follows the configured DLPF on
// real MPU-9250s and is zero for the simulated ones; every fusion.* key reaches the filter or
// the array, and the default config is the filter's own defaults (which the benchmarks run).
// And what it tells the sampling thread: every fault-detection and sampler key.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <limits>

#include "daemon/config.hpp"
#include "daemon/service.hpp"
#include "daemon/sim_config.hpp"
#include "fusion/sensor_array.hpp"

namespace imu::daemon {
namespace {

Config board_with_dlpf(BoardKind kind, int dlpf_hz) {
  Config c = default_config();
  c.board.kind = kind;
  c.board.sensors.resize(4);
  for (SensorConfig& s : c.board.sensors) s.dlpf_hz = dlpf_hz;
  return c;
}

TEST(SamplerOptionsFromConfig, EveryFaultDetectionAndSamplerKeyReachesTheSamplingThread) {
  Config c = default_config();
  c.fusion.rate_hz = 250.0;
  c.sampler.realtime_priority = 42;
  c.sampler.lock_memory = false;
  c.sampler.cpu = 1;
  c.sampler.publisher_wake = PublisherWake::every_cycle;
  FaultDetectionConfig& fd = c.fusion.fault_detection;
  fd.error_limit = 7;
  fd.frozen_read_limit = 11;
  fd.retry_period_s = 0.25;
  fd.retry_max_s = 5.0;
  fd.retry_stable_s = 3.5;
  const SamplerOptions o = sampler_options_from_config(c);
  EXPECT_EQ(o.rate_hz, 250.0);
  EXPECT_EQ(o.realtime.fifo_priority, 42);
  EXPECT_FALSE(o.realtime.lock_memory);
  EXPECT_EQ(o.realtime.cpu, 1);
  EXPECT_TRUE(o.ring_every_cycle);
  EXPECT_EQ(o.error_limit, 7);
  EXPECT_EQ(o.frozen_read_limit, 11);
  EXPECT_EQ(o.retry_period_s, 0.25);
  EXPECT_EQ(o.retry_max_s, 5.0);
  EXPECT_EQ(o.retry_stable_s, 3.5);
  EXPECT_EQ(o.data_ready, nullptr) << "the line is the service's to give";
  // The default config is the sampler's own defaults.
  const SamplerOptions d = sampler_options_from_config(default_config());
  const SamplerOptions built_in;
  EXPECT_EQ(d.error_limit, built_in.error_limit);
  EXPECT_EQ(d.frozen_read_limit, built_in.frozen_read_limit);
  EXPECT_EQ(d.retry_period_s, built_in.retry_period_s);
  EXPECT_EQ(d.retry_max_s, built_in.retry_max_s);
  EXPECT_EQ(d.retry_stable_s, built_in.retry_stable_s);
}

// A reading is on average half the sampler's 1 kHz output period older than its DLPF's delay.
constexpr double kHeld_s = 0.5e-3;

TEST(EstimatorParams, GyroDelayIsTheDatasheetGroupDelayOfTheConfiguredDlpfAndTheHold) {
  // MPU-9250 register map, CONFIG: DLPF_CFG 3 (41 Hz) 5.9 ms, 2 (92 Hz) 3.9 ms, 5 (10 Hz) 17.85 ms.
  EXPECT_DOUBLE_EQ(estimator_params_from_config(board_with_dlpf(BoardKind::linux_i2c, 41)).ekf.gyro.delay_s,
                   5.9e-3 + kHeld_s);
  EXPECT_DOUBLE_EQ(estimator_params_from_config(board_with_dlpf(BoardKind::linux_i2c, 92)).ekf.gyro.delay_s,
                   3.9e-3 + kHeld_s);
  EXPECT_DOUBLE_EQ(estimator_params_from_config(board_with_dlpf(BoardKind::linux_i2c, 10)).ekf.gyro.delay_s,
                   17.85e-3 + kHeld_s);
  // Sensors set differently: their mean.
  Config mixed = board_with_dlpf(BoardKind::linux_i2c, 41);
  mixed.board.sensors[0].dlpf_hz = 92;
  EXPECT_NEAR(estimator_params_from_config(mixed).ekf.gyro.delay_s, (3.9e-3 + 3 * 5.9e-3) / 4 + kHeld_s, 1e-15);
}

TEST(EstimatorParams, SimulatedChipsDelayAsTheirDlpfRowUnlessInstantaneousAndAreHeldAlike) {
  // With datasheet timing (the default) the simulated MPU-9250 delays as a real one; with
  // instantaneous timing it latches the truth of its output tick, whatever its DLPF. Either way
  // the registers hold that sample until the next tick.
  EXPECT_DOUBLE_EQ(estimator_params_from_config(board_with_dlpf(BoardKind::simulated, 41)).ekf.gyro.delay_s,
                   5.9e-3 + kHeld_s);
  EXPECT_DOUBLE_EQ(estimator_params_from_config(board_with_dlpf(BoardKind::simulated, 5)).ekf.gyro.delay_s,
                   33.48e-3 + kHeld_s);
  Config instantaneous = board_with_dlpf(BoardKind::simulated, 41);
  instantaneous.sim.params().chip_timing = hal::sim::ChipTiming::instantaneous;
  EXPECT_EQ(estimator_params_from_config(instantaneous).ekf.gyro.delay_s, kHeld_s);
}

TEST(EstimatorParams, TheFieldIsHalfAMagnetometerPeriodOldOnTheSimulatedChips) {
  // The AK8963 runs free at 100 Hz and is read at unrelated instants: 5 ms old on average. The
  // simulated chips have no conversion time on top; real ones keep the filter's default, which
  // allows for it (and the read).
  EXPECT_DOUBLE_EQ(estimator_params_from_config(board_with_dlpf(BoardKind::simulated, 41)).ekf.mag.age_s, 0.005);
  EXPECT_DOUBLE_EQ(estimator_params_from_config(board_with_dlpf(BoardKind::linux_i2c, 41)).ekf.mag.age_s,
                   fusion::AttitudeEkfParams{}.mag.age_s);
}

TEST(EstimatorParams, BoundedMotionSwitchesTheVelocityModelOn) {
  Config c = board_with_dlpf(BoardKind::simulated, 41);
  c.fusion.motion_model = MotionModel::free;
  const fusion::BoardEstimatorParams free_model = estimator_params_from_config(c);
  EXPECT_FALSE(free_model.ekf.bounded.enabled);
  EXPECT_FALSE(free_model.switch_motion_model);
  c.fusion.motion_model = MotionModel::bounded;
  c.fusion.bounded_velocity_sigma_mps = 0.8;
  c.fusion.bounded_position_sigma_m = 0.3;
  const fusion::AttitudeEkfParams bounded = estimator_params_from_config(c).ekf;
  EXPECT_TRUE(bounded.bounded.enabled);
  EXPECT_EQ(bounded.bounded.velocity_sigma_mps, 0.8);
  EXPECT_EQ(bounded.bounded.position_sigma_m, 0.3);
  EXPECT_FALSE(estimator_params_from_config(c).switch_motion_model);
}

// auto: the free filter's parameters (its bounded twin is derived from them in fusion), with
// the switch on and the travel threshold and hold from the config; the defaults agree with
// fusion's own.
TEST(EstimatorParams, AutoMotionRunsTheFreeFilterWithItsBoundedTwin) {
  Config c = board_with_dlpf(BoardKind::simulated, 41);
  ASSERT_EQ(c.fusion.motion_model, MotionModel::automatic);
  const fusion::BoardEstimatorParams by_default = estimator_params_from_config(c);
  EXPECT_TRUE(by_default.switch_motion_model);
  EXPECT_FALSE(by_default.ekf.bounded.enabled);
  const fusion::MotionSwitchingParams own;
  EXPECT_EQ(by_default.motion_switching.travel_sigma, own.travel_sigma);
  EXPECT_EQ(by_default.motion_switching.travel_hold_s, own.travel_hold_s);
  EXPECT_EQ(by_default.motion_switching.travel_replay_s, own.travel_replay_s);
  // Two 30 s windows at 100 Hz, and 5 % for jitter.
  EXPECT_GE(by_default.motion_switching.free_replay_capacity, 6300);
  EXPECT_LT(by_default.motion_switching.free_replay_capacity, 6400);
  c.fusion.travel_sigma = 4.5;
  c.fusion.travel_hold_s = 12.0;
  c.fusion.travel_replay_s = 0.0;
  c.fusion.bounded_velocity_sigma_mps = 0.7;
  const fusion::BoardEstimatorParams set = estimator_params_from_config(c);
  EXPECT_EQ(set.motion_switching.travel_sigma, 4.5);
  EXPECT_EQ(set.motion_switching.travel_hold_s, 12.0);
  EXPECT_EQ(set.motion_switching.travel_replay_s, 0.0);  // both run on every sample
  EXPECT_EQ(set.ekf.bounded.velocity_sigma_mps, 0.7);    // the twin's, through bounded_motion_params
  EXPECT_TRUE(fusion::bounded_motion_params(set.ekf).bounded.enabled);
}

// On the timer the chips run at 1 kHz whatever the loop's rate (a read finds a sample younger
// than 1 ms); paced by their data-ready edges they run at the loop's rate, one edge a cycle.
TEST(EstimatorParams, DataReadyPacingSetsTheChipsOutputRateToTheLoopRate) {
  const SensorConfig sensor = default_sensor(0);
  EXPECT_EQ(chip_config_from(sensor, 100.0).sample_rate_divider, 0);
  EXPECT_DOUBLE_EQ(hal::output_data_rate_hz(chip_config_from(sensor, 100.0)), 1000.0);
  EXPECT_EQ(chip_config_from(sensor, 100.0, true).sample_rate_divider, 9);
  EXPECT_DOUBLE_EQ(hal::output_data_rate_hz(chip_config_from(sensor, 100.0, true)), 100.0);
  EXPECT_DOUBLE_EQ(hal::output_data_rate_hz(chip_config_from(sensor, 250.0, true)), 250.0);
  Config c = board_with_dlpf(BoardKind::linux_i2c, 41);
  c.sampler.data_ready_mode = true;
  // Only the reference (board.data_ready_gpio.sensor) runs at the loop's rate.
  const std::vector<hal::ArraySensorConfig> paced = array_sensor_configs(c);
  for (std::size_t k = 0; k < paced.size(); ++k) EXPECT_EQ(paced[k].chip.sample_rate_divider, k == 0 ? 9 : 0) << k;
}

// The shipped defaults are the filter's own: the BROAD benchmark (AttitudeEkfParams{}) scores
// what the daemon runs.
TEST(EstimatorParams, TheDefaultConfigGivesTheFilterItsOwnDefaults) {
  const fusion::AttitudeEkfParams ekf = estimator_params_from_config(board_with_dlpf(BoardKind::linux_i2c, 41)).ekf;
  const fusion::AttitudeEkfParams own;
  EXPECT_EQ(ekf.use_magnetometer, own.use_magnetometer);
  EXPECT_DOUBLE_EQ(ekf.accel.norm_tolerance_mps2, own.accel.norm_tolerance_mps2);
  EXPECT_DOUBLE_EQ(ekf.accel.gate_chi2, own.accel.gate_chi2);
  EXPECT_DOUBLE_EQ(ekf.accel.max_rejection_time_s, own.accel.max_rejection_time_s);
  EXPECT_DOUBLE_EQ(ekf.mag.norm_tolerance, own.mag.norm_tolerance);
  EXPECT_NEAR(ekf.mag.dip_tolerance_rad, own.mag.dip_tolerance_rad, 1e-4);  // 10 deg
  EXPECT_DOUBLE_EQ(ekf.mag.gate_chi2, own.mag.gate_chi2);
  EXPECT_DOUBLE_EQ(ekf.mag.min_undisturbed_time_s, own.mag.min_undisturbed_time_s);
  EXPECT_DOUBLE_EQ(ekf.mag.max_rejection_time_s, own.mag.max_rejection_time_s);
  EXPECT_NEAR(ekf.rest.gyro_threshold_radps, own.rest.gyro_threshold_radps, 2e-4);  // 2 deg/s
  EXPECT_DOUBLE_EQ(ekf.rest.accel_threshold_mps2, own.rest.accel_threshold_mps2);
  EXPECT_DOUBLE_EQ(ekf.rest.min_duration_s, own.rest.min_duration_s);
  EXPECT_DOUBLE_EQ(ekf.gyro.rotation_noise_rad_rtrad, own.gyro.rotation_noise_rad_rtrad);
  EXPECT_DOUBLE_EQ(ekf.gyro.scale_residual, own.gyro.scale_residual);
}

TEST(EstimatorParams, TheGyroRotationNoiseKeyReachesTheFilter) {
  Config c = board_with_dlpf(BoardKind::linux_i2c, 41);
  c.fusion.gyro_rotation_noise_rad_rtrad = 0.0025;
  EXPECT_DOUBLE_EQ(estimator_params_from_config(c).ekf.gyro.rotation_noise_rad_rtrad, 0.0025);
}

TEST(EstimatorParams, TheGyroScaleResidualKeyReachesTheFilter) {
  Config c = board_with_dlpf(BoardKind::linux_i2c, 41);
  c.fusion.gyro_scale_residual = 0.004;
  EXPECT_DOUBLE_EQ(estimator_params_from_config(c).ekf.gyro.scale_residual, 0.004);
}

TEST(EstimatorParams, TheAccelDelaySigmaKeyReachesTheFilter) {
  Config c = board_with_dlpf(BoardKind::linux_i2c, 41);
  EXPECT_DOUBLE_EQ(estimator_params_from_config(c).ekf.accel.delay_sigma_s, 0.003);
  c.fusion.accel_delay_sigma_s = 0.0;
  EXPECT_DOUBLE_EQ(estimator_params_from_config(c).ekf.accel.delay_sigma_s, 0.0);
}

TEST(EstimatorParams, TheFieldOffsetWindowKeyReachesTheFilterAndGoesWithTheRejection) {
  Config c = board_with_dlpf(BoardKind::linux_i2c, 41);
  EXPECT_DOUBLE_EQ(estimator_params_from_config(c).ekf.mag.offset.window_s, 10.0);
  c.fusion.magnetic_rejection.offset_window_s = 3.0;
  EXPECT_DOUBLE_EQ(estimator_params_from_config(c).ekf.mag.offset.window_s, 3.0);
  // Without the rejection no field is refused, so none is fitted for an offset.
  c.fusion.magnetic_rejection.enabled = false;
  EXPECT_DOUBLE_EQ(estimator_params_from_config(c).ekf.mag.offset.window_s, 0.0);
}

TEST(EstimatorParams, TheRepeatedFieldKeyReachesTheFilterAndIsOffByDefault) {
  Config c = board_with_dlpf(BoardKind::linux_i2c, 41);
  EXPECT_FALSE(estimator_params_from_config(c).ekf.mag.skip_repeated) << "the drivers give new fields only";
  c.fusion.mag_skip_repeated = true;
  EXPECT_TRUE(estimator_params_from_config(c).ekf.mag.skip_repeated);
}

TEST(EstimatorParams, TheDipKeyReachesTheFilterAndIsOnByDefault) {
  Config c = board_with_dlpf(BoardKind::linux_i2c, 41);
  EXPECT_TRUE(estimator_params_from_config(c).ekf.mag.dip_corrects_tilt);
  c.fusion.mag_dip_corrects_tilt = false;
  EXPECT_FALSE(estimator_params_from_config(c).ekf.mag.dip_corrects_tilt);
}

TEST(EstimatorParams, EveryRejectionAndDetectionKeyReachesTheFilter) {
  Config c = board_with_dlpf(BoardKind::linux_i2c, 41);
  FusionConfig& f = c.fusion;
  f.use_magnetometer = false;
  f.magnetic_rejection.norm_tolerance_percent = 9.0;
  f.magnetic_rejection.dip_tolerance_deg = 20.0;
  f.magnetic_rejection.min_undisturbed_time_s = 2.0;
  f.magnetic_rejection.max_rejection_time_s = 45.0;
  f.accel_rejection.norm_tolerance_mps2 = 1.5;
  f.accel_rejection.max_rejection_time_s = 4.0;
  f.rest_detection.gyro_threshold_dps = 1.0;
  f.rest_detection.accel_threshold_mps2 = 0.2;
  f.rest_detection.min_duration_s = 3.0;
  const fusion::AttitudeEkfParams ekf = estimator_params_from_config(c).ekf;
  EXPECT_FALSE(ekf.use_magnetometer);
  EXPECT_DOUBLE_EQ(ekf.mag.norm_tolerance, 0.09);
  EXPECT_DOUBLE_EQ(ekf.mag.dip_tolerance_rad, 20.0 * std::acos(-1.0) / 180.0);
  EXPECT_DOUBLE_EQ(ekf.mag.min_undisturbed_time_s, 2.0);
  EXPECT_DOUBLE_EQ(ekf.mag.max_rejection_time_s, 45.0);
  EXPECT_DOUBLE_EQ(ekf.accel.norm_tolerance_mps2, 1.5);
  EXPECT_DOUBLE_EQ(ekf.accel.max_rejection_time_s, 4.0);
  EXPECT_DOUBLE_EQ(ekf.rest.gyro_threshold_radps, std::acos(-1.0) / 180.0);
  EXPECT_DOUBLE_EQ(ekf.rest.accel_threshold_mps2, 0.2);
  EXPECT_DOUBLE_EQ(ekf.rest.min_duration_s, 3.0);
}

TEST(EstimatorParams, SwitchedOffRejectionsFuseEverySampleAndNoRestIsDetected) {
  Config c = board_with_dlpf(BoardKind::linux_i2c, 41);
  c.fusion.magnetic_rejection.enabled = false;
  c.fusion.accel_rejection.enabled = false;
  c.fusion.rest_detection.enabled = false;
  const fusion::AttitudeEkfParams ekf = estimator_params_from_config(c).ekf;
  constexpr double kInf = std::numeric_limits<double>::infinity();
  EXPECT_EQ(ekf.mag.norm_tolerance, kInf);
  EXPECT_EQ(ekf.mag.dip_tolerance_rad, kInf);
  EXPECT_EQ(ekf.mag.gate_chi2, kInf);
  EXPECT_EQ(ekf.accel.norm_tolerance_mps2, kInf);
  EXPECT_EQ(ekf.accel.gate_chi2, kInf);
  EXPECT_EQ(ekf.rest.min_duration_s, kInf);
}

// fault_detection.enabled false: a sensor far from the others is fused all the same (it is
// voted out with the default config).
TEST(EstimatorParams, WithoutFaultDetectionADisagreeingSensorStaysFused) {
  auto mask_after = [](bool enabled) {
    Config c = board_with_dlpf(BoardKind::simulated, 41);
    c.fusion.fault_detection.enabled = enabled;
    fusion::SensorArray array(estimator_params_from_config(c).array);
    std::uint32_t mask = 0;
    for (int i = 0; i < 300; ++i) {
      std::array<fusion::ImuSample, 4> samples{};
      for (int k = 0; k < 4; ++k) {
        fusion::ImuSample& s = samples[static_cast<std::size_t>(k)];
        s.t_s = 0.01 * i;
        // Tiny per-sensor wobble so that no sensor reads bit-identical samples (stuck).
        const double w = 1e-4 * std::sin(0.37 * i + k);
        s.gyro_radps = fusion::Vec3(w, -w, 0.5 * w);
        if (k == 2 && i >= 100) s.gyro_radps.x() += 0.5;  // 29 deg/s off the others
        s.accel_mps2 = fusion::Vec3(w, w, 9.80665);
        s.has_gyro = s.has_accel = true;
      }
      mask = array.combine(samples).gyro_sensor_mask;
    }
    return mask;
  };
  EXPECT_EQ(mask_after(true), 0b1011u);
  EXPECT_EQ(mask_after(false), 0b1111u);
}

}  // namespace
}  // namespace imu::daemon
