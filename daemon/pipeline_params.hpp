// The configuration mapped onto the algorithms' parameter structs: unit conversions and the
// chip-derived figures (DLPF delay and bandwidth, noise from densities), nothing else. One place,
// used by the daemon, `imuctl replay`, `imuctl simulate` and the benchmarks alike.
#pragma once

#include <vector>

#include "daemon/config.hpp"
#include "daemon/sampler.hpp"
#include "fusion/board_estimator.hpp"
#include "hal/imu_array_reader.hpp"
#include "hal/mpu9250.hpp"

namespace imu::daemon {

// Estimator parameters from the config.
fusion::BoardEstimatorParams estimator_params_from_config(const Config& config);
// The sampling thread's options from the config, all but the data-ready line (the service's
// own GPIO object).
SamplerOptions sampler_options_from_config(const Config& config);
// The chip settings of one sensor; paced_by_data_ready (sampler.data_ready_mode) sets its
// output rate to rate_hz, so that its data-ready edges pace the loop.
hal::Mpu9250Config chip_config_from(const SensorConfig& sensor, double rate_hz, bool paced_by_data_ready = false);
// What the array reader reads, in config order (mux channel -1 when the mux is off).
std::vector<hal::ArraySensorConfig> array_sensor_configs(const Config& config);

// How old sensor k's samples are at their timestamps, in seconds.
struct SensorTiming {
  double gyro_delay_s = 0.0;
  double accel_delay_s = 0.0;
  double mag_age_s = 0.0;
  // 1 σ of the instant a gyro reading was sampled at about gyro_delay_s's: with the implied
  // delay the hold's spread, uniform over one output period (T/√12); 0 for the data-ready
  // reference and for a written delay (it describes its recording's timing).
  double gyro_time_sigma_s = 0.0;
};
// board.sensors[sensor].timing.*, else board.timing.*, else implied: for the gyro and the
// accelerometer the MPU-9250's DLPF group delay for its dlpf_hz (none with sim.chip_timing
// instantaneous) plus half the output period a sample is held for (not for the data-ready
// reference, read as its sample appears); for the field the EKF's default age, or half the
// AK8963's period on the simulated board.
SensorTiming resolved_timing(const Config& config, int sensor);

}  // namespace imu::daemon
