// Any bytes as a replay CSV (plain or gzip): the reader either reads rows or refuses with a
// ReplayCsvError naming the line; rows it returns have increasing, finite t and only finite
// values in the quantities it says are present.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>

#include "hal/recording/replay_csv.hpp"
#include "tests/fuzz/fuzz_input_file.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static imu::fuzz::ScratchFile file(".csv");
  if (size > 256 * 1024 || !imu::fuzz::write_input(file.path, data, size)) return -1;
  for (const int sensors : {1, 4}) {
    try {
      imu::hal::ReplayCsvReader reader(file.path, sensors);
      imu::hal::ReplayRow row;
      double last_t = -std::numeric_limits<double>::infinity();
      for (int i = 0; i < 100000 && reader.next(row); ++i) {
        if (!std::isfinite(row.t_s) || !(row.t_s > last_t)) __builtin_trap();
        last_t = row.t_s;
        for (int k = 0; k < sensors; ++k) {
          const auto& s = row.sensors[static_cast<std::size_t>(k)];
          if (s.has_gyro && !s.gyro_radps.allFinite()) __builtin_trap();
          if (s.has_accel && !s.accel_mps2.allFinite()) __builtin_trap();
          if (s.has_mag && !s.field_uT.allFinite()) __builtin_trap();
        }
      }
    } catch (const imu::hal::ReplayCsvError&) {
    }
  }
  return 0;
}
