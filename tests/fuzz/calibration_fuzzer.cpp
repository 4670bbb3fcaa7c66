// The calibration store and the single-sensor calibration file: whatever the bytes, the
// store loader never throws (it reports the file corrupt or unusable) and the single-sensor
// loader refuses with a std::runtime_error naming the file. Whatever either accepts is
// finite, so it can never put NaN into the filter.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "daemon/calibration_store.hpp"
#include "tests/fuzz/fuzz_input_file.hpp"

namespace {

bool finite(const imu::fusion::SensorCalibration& c) {
  return c.gyro_bias_radps.allFinite() && c.accel_bias_mps2.allFinite() && c.accel_correction.allFinite() &&
         c.hard_iron_uT.allFinite() && c.soft_iron.allFinite();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static imu::fuzz::ScratchFile file(".yaml");
  if (size > 64 * 1024 || !imu::fuzz::write_input(file.path, data, size)) return -1;

  const imu::daemon::CalibrationLoadResult store = imu::daemon::load_calibration_store(file.path);
  if (store.state == imu::daemon::CalibrationFileState::loaded) {
    for (const auto& [key, entry] : store.entries)
      if (!finite(entry.calibration)) __builtin_trap();
  } else if (store.message.empty()) {
    __builtin_trap();  // a refused file always says why
  }

  try {
    const imu::daemon::StoredCalibration one = imu::daemon::load_sensor_calibration_file(file.path);
    if (!finite(one.calibration)) __builtin_trap();
  } catch (const std::runtime_error& e) {
    if (std::string(e.what()).find(file.path) == std::string::npos) __builtin_trap();  // names the file
  }
  return 0;
}
