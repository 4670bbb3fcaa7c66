#include "fusion/board_estimator.hpp"

#include <cmath>

namespace imu::fusion {

double combined_gyro_error_share(const SensorArrayParams& array) {
  const int n = std::clamp(array.sensor_count, 1, kMaxSensors);
  double w_sum = 0.0, w_sq_sum = 0.0;
  for (int k = 0; k < n; ++k) {
    const double var = array.noise[static_cast<std::size_t>(k)].gyro_var_radps2;
    if (!(var > 0.0) || !std::isfinite(var)) return 1.0;
    const double w = 1.0 / var;
    w_sum += w;
    w_sq_sum += w * w;
  }
  return std::sqrt(w_sq_sum / (w_sum * w_sum));
}

AttitudeEkfParams combined_gyro_ekf_params(const BoardEstimatorParams& params) {
  AttitudeEkfParams ekf = params.ekf;
  const double share = combined_gyro_error_share(params.array);
  ekf.gyro.bias_initial_sigma_radps *= share;
  ekf.gyro.scale_residual *= share;
  return ekf;
}

BoardEstimator::BoardEstimator(const BoardEstimatorParams& params)
    : params_(params),
      sensor_count_(params.array.sensor_count),
      array_(params.array),
      ekf_(combined_gyro_ekf_params(params), params.switch_motion_model, params.motion_switching) {}

void BoardEstimator::set_calibration(int sensor, const SensorCalibration& calibration) {
  if (sensor < 0 || sensor >= sensor_count_) return;
  SensorCalibration& old = calibrations_[static_cast<std::size_t>(sensor)];
  if (old.gyro_bias_radps != calibration.gyro_bias_radps) array_.forget_relative_bias(sensor, Quantity::gyro);
  if (old.accel_bias_mps2 != calibration.accel_bias_mps2 || old.accel_correction != calibration.accel_correction)
    array_.forget_relative_bias(sensor, Quantity::accel);
  if (old.hard_iron_uT != calibration.hard_iron_uT || old.soft_iron != calibration.soft_iron)
    array_.forget_relative_bias(sensor, Quantity::mag);
  old = calibration;
}

const AttitudeEstimate& BoardEstimator::update(std::span<const ImuSample> raw_samples) {
  const std::size_t n = std::min(raw_samples.size(), static_cast<std::size_t>(sensor_count_));
  for (std::size_t k = 0; k < n; ++k) calibrated_[k] = apply_calibration(calibrations_[k], raw_samples[k]);
  for (std::size_t k = n; k < static_cast<std::size_t>(sensor_count_); ++k) calibrated_[k] = ImuSample{};
  const std::span<const ImuSample> calibrated(calibrated_.data(), static_cast<std::size_t>(sensor_count_));
  board_sample_ = array_.combine(calibrated);
  ekf_.update(board_sample_);
  const std::uint32_t resets_before = estimate_.reset_counter;
  estimate_ = ekf_.estimate();
  const std::uint32_t filter_count = estimate_.reset_counter;
  if (settling_) {
    // The filter starting again after reset_filter() (its tilt, then its heading from the first
    // field) is the reset's jump, already counted.
    reset_offset_ -= static_cast<std::int64_t>(filter_count) - static_cast<std::int64_t>(filter_count_);
    if (settle_until_s_ < 0.0) settle_until_s_ = board_sample_.t_s + kResetSettle_s;
    const AttitudeEkfState& s = ekf_.followed().state();
    const bool heading_known = s.heading_initialised || !params_.ekf.use_magnetometer;
    if ((s.initialised && heading_known) || board_sample_.t_s >= settle_until_s_) settling_ = false;
  }
  filter_count_ = filter_count;
  estimate_.reset_counter = static_cast<std::uint32_t>(static_cast<std::int64_t>(filter_count) + reset_offset_);
  // The counter never goes backwards, whatever the filter's own bookkeeping does.
  if (estimate_.reset_counter < resets_before) {
    estimate_.reset_counter = resets_before;
    reset_offset_ = static_cast<std::int64_t>(resets_before) - static_cast<std::int64_t>(filter_count);
  }
  return estimate_;
}

void BoardEstimator::reset_filter() {
  const std::uint32_t before = estimate_.reset_counter;
  ekf_.reset();
  estimate_ = ekf_.estimate();
  filter_count_ = estimate_.reset_counter;
  estimate_.reset_counter = before + 1;  // one jump, however the filter counts its restart
  reset_offset_ = static_cast<std::int64_t>(estimate_.reset_counter) - static_cast<std::int64_t>(filter_count_);
  settling_ = true;
  settle_until_s_ = -1.0;
}

Vec3 BoardEstimator::sensor_gyro_bias_radps(int sensor) const {
  if (sensor < 0 || sensor >= sensor_count_) return Vec3::Zero();
  return calibrations_[static_cast<std::size_t>(sensor)].gyro_bias_radps +
         array_.gyro_bias_sensor_radps(sensor, estimate_.gyro_bias_radps);
}

}  // namespace imu::fusion
