// Test-local SignalSource for the HAL tests: per-sensor constant outputs plus an optional
// linear ramp in time, recording how the models call it (times, bandwidths) so tests can
// check that sampling happens at the right instants and that time never runs backwards.
#pragma once

#include <array>
#include <cstdint>

#include "fusion/types.hpp"
#include "hal/sim/signal_source.hpp"

namespace imu::hal::test {

class TestSource final : public sim::SignalSource {
 public:
  static constexpr int kSensors = 8;

  TestSource() {
    // Eigen vectors are not zeroed by default construction.
    gyro_ramp_per_s.fill(fusion::Vec3::Zero());
    accel_ramp_per_s.fill(fusion::Vec3::Zero());
    field_ramp_per_s.fill(fusion::Vec3::Zero());
    for (int k = 0; k < kSensors; ++k) {
      auto& o = base[static_cast<std::size_t>(k)];
      // Distinct per sensor so routing mistakes show up.
      o.gyro_radps = fusion::Vec3(0.01 * (k + 1), -0.02 * (k + 1), 0.03);
      o.accel_mps2 = fusion::Vec3(0.1 * k, -0.05 * k, fusion::kStandardGravity_mps2);
      o.field_uT = fusion::Vec3(20.0 + 2.0 * k, -5.0 - k, -40.0 + 3.0 * k);
      o.temperature_degC = 25.0 + k;
    }
  }

  sim::TransducerOutput sample(int sensor, double t_s, double gyro_bw_hz, double accel_bw_hz) override {
    const auto k = static_cast<std::size_t>(sensor);
    ++calls[k];
    if (t_s < last_t_s[k]) ++time_reversals;
    last_t_s[k] = t_s;
    last_gyro_bw_hz = gyro_bw_hz;
    last_accel_bw_hz = accel_bw_hz;
    sim::TransducerOutput o = base[k];
    o.gyro_radps += gyro_ramp_per_s[k] * t_s;
    o.accel_mps2 += accel_ramp_per_s[k] * t_s;
    o.field_uT += field_ramp_per_s[k] * t_s;
    return o;
  }

  // Sets sensor k's outputs to exactly these values (no ramps).
  void set(int sensor, const sim::TransducerOutput& out) {
    const auto k = static_cast<std::size_t>(sensor);
    base[k] = out;
    gyro_ramp_per_s[k] = accel_ramp_per_s[k] = field_ramp_per_s[k] = fusion::Vec3::Zero();
  }

  std::array<sim::TransducerOutput, kSensors> base{};
  std::array<fusion::Vec3, kSensors> gyro_ramp_per_s{};
  std::array<fusion::Vec3, kSensors> accel_ramp_per_s{};
  std::array<fusion::Vec3, kSensors> field_ramp_per_s{};
  std::array<std::uint64_t, kSensors> calls{};
  std::array<double, kSensors> last_t_s{-1e300, -1e300, -1e300, -1e300, -1e300, -1e300, -1e300, -1e300};
  int time_reversals = 0;
  double last_gyro_bw_hz = 0.0;
  double last_accel_bw_hz = 0.0;
};

}  // namespace imu::hal::test
