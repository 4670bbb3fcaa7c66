#include "tools/imuctl/recording_series.hpp"

#include <algorithm>

#include "hal/recording/replay_csv.hpp"

namespace imu::tools {

double SensorSeries::median_period_s() const {
  if (t_s.size() < 2) return 0.0;
  std::vector<double> dt(t_s.size() - 1);
  for (std::size_t i = 1; i < t_s.size(); ++i) dt[i - 1] = t_s[i] - t_s[i - 1];
  std::nth_element(dt.begin(), dt.begin() + static_cast<std::ptrdiff_t>(dt.size() / 2), dt.end());
  return dt[dt.size() / 2];
}

std::size_t SensorSeries::gaps() const {
  const double period = median_period_s();
  std::size_t n = 0;
  for (std::size_t i = 1; i < t_s.size(); ++i)
    if (t_s[i] - t_s[i - 1] > 1.5 * period) ++n;
  return n;
}

int count_recorded_sensors(const std::string& path) {
  // The reader refuses a header that lacks a requested sensor's columns, naming the first
  // one missing; the largest count it accepts is the number of sensors recorded.
  for (int n = fusion::kMaxSensors; n > 1; --n) {
    try {
      hal::ReplayCsvReader probe(path, n);
      return n;
    } catch (const hal::ReplayCsvError&) {
    }
  }
  hal::ReplayCsvReader probe(path, 1);  // throws the precise reason (unreadable, gyr0_x missing)
  return 1;
}

Recording load_recording(const std::string& path, int sensor_count) {
  const int n = sensor_count > 0 ? sensor_count : count_recorded_sensors(path);
  hal::ReplayCsvReader reader(path, n);
  Recording rec;
  rec.path = path;
  rec.sensors.resize(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) rec.sensors[static_cast<std::size_t>(k)].has_mag_columns = reader.has_mag(k);
  hal::ReplayRow row;
  while (reader.next(row)) {
    ++rec.rows;
    for (int k = 0; k < n; ++k) {
      const fusion::ImuSample& s = row.sensors[static_cast<std::size_t>(k)];
      SensorSeries& out = rec.sensors[static_cast<std::size_t>(k)];
      if (s.has_gyro && s.has_accel) {
        out.t_s.push_back(row.t_s);
        out.gyro_radps.push_back(s.gyro_radps);
        out.accel_mps2.push_back(s.accel_mps2);
      }
      if (s.has_mag) {
        out.mag_t_s.push_back(row.t_s);
        out.field_uT.push_back(s.field_uT);
      }
    }
  }
  return rec;
}

}  // namespace imu::tools
