// Reading and writing the replay CSV format (shared/design/contracts.md, "Replay CSV"):
// a header row, column `t` [s], per sensor k gyr{k}_x..z [rad/s], acc{k}_x..z [m/s^2],
// mag{k}_x..z [uT] in that sensor's axes; empty or `nan` = no sample of that quantity.
// Plain or gzip-compressed (by content, not by name).
#pragma once

#include <array>
#include <cstddef>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "fusion/types.hpp"

namespace imu::hal {

// A refused input: names the file, the 1-based line and the column where known.
class ReplayCsvError : public std::runtime_error {
 public:
  ReplayCsvError(const std::string& message, std::size_t line, std::string column)
      : std::runtime_error(message), line_(line), column_(std::move(column)) {}
  std::size_t line() const { return line_; }
  const std::string& column() const { return column_; }

 private:
  std::size_t line_;
  std::string column_;
};

struct ReplayRow {
  double t_s = 0.0;
  int sensor_count = 0;
  // sensors[k].has_gyro/has_accel/has_mag say which quantities this row carries;
  // each sample's t_s equals the row's t_s.
  std::array<fusion::ImuSample, fusion::kMaxSensors> sensors{};
};

class ReplayCsvReader {
 public:
  // Opens `path` and reads the header. Looks for sensors 0..sensor_count-1; a sensor whose
  // gyr/acc columns are all missing is an error (ReplayCsvError naming the column); a
  // missing mag{k} triple means that sensor has no magnetometer.
  ReplayCsvReader(const std::string& path, int sensor_count);
  ~ReplayCsvReader();
  ReplayCsvReader(const ReplayCsvReader&) = delete;
  ReplayCsvReader& operator=(const ReplayCsvReader&) = delete;

  // Reads the next row; false at the end of the file. Throws ReplayCsvError for a cell that
  // is not a number, a short row, or a t that does not increase.
  bool next(ReplayRow& row);
  std::size_t line_number() const;  // of the row last returned
  const std::string& path() const;
  bool has_mag(int sensor) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Reads a whole truth/estimate file with columns t,qw,qx,qy,qz (more columns ignored;
// empty quaternion cells = no value, returned as NaN). Throws ReplayCsvError.
struct QuaternionSeries {
  std::vector<double> t_s;
  std::vector<fusion::Quat> q;       // NaN components where absent
  std::vector<double> movement;      // the `movement` column if present, else empty
};
QuaternionSeries read_quaternion_csv(const std::string& path);

}  // namespace imu::hal
