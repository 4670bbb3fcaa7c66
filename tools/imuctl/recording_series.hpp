// A replay-format recording (contracts.md "Replay CSV") loaded whole into per-sensor series,
// for the analyses that need all samples at once (imuctl allan, imuctl plot mag|allan).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "fusion/types.hpp"

namespace imu::tools {

struct SensorSeries {
  // Rows where the sensor had a gyro and an accelerometer sample (sensor axes).
  std::vector<double> t_s;
  std::vector<fusion::Vec3> gyro_radps;
  std::vector<fusion::Vec3> accel_mps2;
  // Rows with a magnetometer sample (sensor axes).
  std::vector<double> mag_t_s;
  std::vector<fusion::Vec3> field_uT;
  bool has_mag_columns = false;

  // Median spacing of t_s (0 with fewer than two samples), and how many spacings exceed
  // 1.5 times it (dropped samples: the analyses treat the series as uniform regardless).
  double median_period_s() const;
  std::size_t gaps() const;
};

struct Recording {
  std::string path;
  std::size_t rows = 0;
  std::vector<SensorSeries> sensors;  // sensor k = sensors[k]
};

// The number of sensors k = 0, 1, ... whose gyr{k}/acc{k} columns the file's header holds.
// Throws hal::ReplayCsvError when the file cannot be read or holds no sensor at all.
int count_recorded_sensors(const std::string& path);

// Reads sensors 0..sensor_count-1 (all recorded sensors when sensor_count <= 0). Throws
// hal::ReplayCsvError (file, line, column) on bad input.
Recording load_recording(const std::string& path, int sensor_count = 0);

}  // namespace imu::tools
