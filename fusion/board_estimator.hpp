// The whole estimator for one board, as the daemon and the offline replay both run it:
// per-sensor calibration -> array combination (board frame, lever arms, weights, voting,
// relative biases) -> error-state EKF. One call per sampling cycle; no allocation, no clock.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <span>

#include "fusion/attitude_ekf.hpp"
#include "fusion/motion_switching_ekf.hpp"
#include "fusion/sensor_array.hpp"
#include "fusion/sensor_calibration.hpp"
#include "fusion/types.hpp"

namespace imu::fusion {

struct BoardEstimatorParams {
  SensorArrayParams array;  // geometry and noise of each sensor
  AttitudeEkfParams ekf;
  // fusion.motion_model auto: ekf is the free filter's, and its bounded-motion twin runs beside
  // it (MotionSwitchingEkf); the output follows whichever model the motion fits.
  bool switch_motion_model = false;
  MotionSwitchingParams motion_switching;
};

// The share of one chip's independent gyro error (its turn-on bias, its scale and axis errors)
// that remains in the array's combined output: the output is the inverse-variance mean of N
// chips' rates, so the error's standard deviation is σ·√(Σw²)/Σw (1/√N for equal sensors;
// exactly 1 for one).
double combined_gyro_error_share(const SensorArrayParams& array);
// The filter's parameters for the combined output: params.ekf with the gyro-bias prior and the
// scale residual (gyro.bias_initial_sigma_radps, gyro.scale_residual: one chip's) scaled by
// combined_gyro_error_share().
AttitudeEkfParams combined_gyro_ekf_params(const BoardEstimatorParams& params);

class BoardEstimator {
 public:
  explicit BoardEstimator(const BoardEstimatorParams& params);

  // A quantity whose calibration changes loses the relative bias the array learned on top of
  // the old one (the new calibration is what is in use; learning starts again from it).
  void set_calibration(int sensor, const SensorCalibration& calibration);
  const SensorCalibration& calibration(int sensor) const { return calibrations_[static_cast<std::size_t>(sensor)]; }

  // One cycle: raw samples of sensors 0..N-1 in their own axes (absent quantities have
  // has_* false). Returns the estimate after the update.
  const AttitudeEstimate& update(std::span<const ImuSample> raw_samples);

  // Clears the filter (the output jumps: the reset counter increments) but keeps the
  // calibrations and the learned per-sensor relative biases.
  void reset_filter();

  const AttitudeEstimate& estimate() const { return estimate_; }
  const BoardSample& board_sample() const { return board_sample_; }
  const SensorArray& array() const { return array_; }
  // The filter the output comes from (with motion model switching, the one followed now).
  const AttitudeEkf& ekf() const { return ekf_.followed(); }
  int sensor_count() const { return sensor_count_; }
  // Sensor k's total gyro bias in its own axes: its calibrated bias, the array's relative
  // bias and the EKF's common-mode bias.
  Vec3 sensor_gyro_bias_radps(int sensor) const;

 private:
  BoardEstimatorParams params_;
  int sensor_count_;
  std::array<SensorCalibration, kMaxSensors> calibrations_{};
  std::array<ImuSample, kMaxSensors> calibrated_{};
  SensorArray array_;
  MotionModelEkf ekf_;
  BoardSample board_sample_{};
  AttitudeEstimate estimate_{};
  // The published reset counter is the filter's plus reset_offset_. After reset_filter() the
  // filter's jumps while it starts again are the reset's (settling_), for at most kResetSettle_s.
  static constexpr double kResetSettle_s = 1.0;
  std::int64_t reset_offset_ = 0;
  std::uint32_t filter_count_ = 0;  // the filter's own count at the last update
  bool settling_ = false;
  double settle_until_s_ = -1.0;  // sample time; < 0 until the first update after the reset
};

}  // namespace imu::fusion
