// The MPU-9250's digital low-pass filters as the simulated chip runs them (datasheet timing):
// one row of the register map's DLPF tables, the digital filter that has that row's -3 dB
// bandwidth and low-frequency group delay at the row's internal rate, and the filter itself.
#pragma once

#include <array>
#include <cstdint>

#include "fusion/types.hpp"

namespace imu::hal::sim {

// One row of a DLPF table (register map rev 1.6: CONFIG/GYRO_CONFIG for the gyro,
// ACCEL_CONFIG 2 for the accelerometer).
struct DlpfRow {
  double internal_rate_hz = 1000.0;  // rate the filter runs at
  double bandwidth_hz = 0.0;         // -3 dB
  double group_delay_s = 0.0;        // the table's "delay"
};

// The gyro row for GYRO_CONFIG (FCHOICE_B bits) and CONFIG (DLPF_CFG bits).
DlpfRow gyro_dlpf_row(std::uint8_t gyro_config, std::uint8_t config);
// The accelerometer row for ACCEL_CONFIG 2 (ACCEL_FCHOICE_B and A_DLPF_CFG bits).
DlpfRow accel_dlpf_row(std::uint8_t accel_config2);

// A one-pole low-pass y += a·(x − y) that sets the -3 dB bandwidth exactly, then a pure delay
// of whole samples and a first-order all-pass (Thiran) for the fractional rest, which together
// bring the low-frequency group delay exactly to the row's. The all-pass has unit gain, so the
// bandwidth is the low-pass's alone. docs/design/simulated-board.md derives it.
struct DlpfDesign {
  DlpfRow row;
  double pole_gain = 1.0;              // a; the low-pass's own delay is (1 − a)/a samples
  int delay_samples = 0;               // whole samples of pure delay
  double allpass_coefficient = 0.0;    // η = (1 − d)/(1 + d) for a fractional delay d
  double allpass_delay_samples = 0.0;  // d
  double noise_power_gain = 1.0;       // Σh² = a/(2 − a): output variance per input variance
};

DlpfDesign design_dlpf(const DlpfRow& row);

// The filter on three axes. The first input after configure() primes it (steady state at that
// value: no start-up transient). No allocation.
class DlpfFilter {
 public:
  static constexpr int kMaxDelaySamples = 8;

  void configure(const DlpfDesign& design);
  const fusion::Vec3& step(const fusion::Vec3& x);
  const fusion::Vec3& output() const { return output_; }
  bool primed() const { return primed_; }
  const DlpfDesign& design() const { return design_; }

 private:
  DlpfDesign design_;
  bool primed_ = false;
  fusion::Vec3 lowpass_ = fusion::Vec3::Zero();
  std::array<fusion::Vec3, kMaxDelaySamples + 1> line_{};  // ring of the pure delay
  int head_ = 0;
  fusion::Vec3 allpass_in_ = fusion::Vec3::Zero();   // previous all-pass input
  fusion::Vec3 allpass_out_ = fusion::Vec3::Zero();  // previous all-pass output
  fusion::Vec3 output_ = fusion::Vec3::Zero();
};

}  // namespace imu::hal::sim
