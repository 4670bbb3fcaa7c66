#include "hal/sim/dlpf_filter.hpp"

#include <algorithm>
#include <cmath>

#include "fusion/rotation.hpp"
#include "hal/mpu9250_registers.hpp"

namespace imu::hal::sim {

namespace reg = hal::mpu9250;

namespace {

// Register map rev 1.6. Gyro, FCHOICE_B = 00, by DLPF_CFG.
constexpr DlpfRow kGyroRows[8] = {
    {8000.0, 250.0, 0.97e-3}, {1000.0, 184.0, 2.9e-3},  {1000.0, 92.0, 3.9e-3},  {1000.0, 41.0, 5.9e-3},
    {1000.0, 20.0, 9.9e-3},   {1000.0, 10.0, 17.85e-3}, {1000.0, 5.0, 33.48e-3}, {8000.0, 3600.0, 0.17e-3},
};
constexpr DlpfRow kGyroFchoiceX1 = {32000.0, 8800.0, 0.064e-3};  // FCHOICE_B = x1
constexpr DlpfRow kGyroFchoice10 = {32000.0, 3600.0, 0.11e-3};   // FCHOICE_B = 10
// Accelerometer, ACCEL_FCHOICE_B = 0, by A_DLPF_CFG; and ACCEL_FCHOICE_B = 1.
constexpr DlpfRow kAccelRows[8] = {
    {1000.0, 218.1, 1.88e-3}, {1000.0, 218.1, 1.88e-3}, {1000.0, 99.0, 2.88e-3},  {1000.0, 44.8, 4.88e-3},
    {1000.0, 21.2, 8.87e-3},  {1000.0, 10.2, 16.83e-3}, {1000.0, 5.05, 32.48e-3}, {1000.0, 420.0, 1.38e-3},
};
constexpr DlpfRow kAccelFchoiceB = {4000.0, 1130.0, 0.75e-3};

}  // namespace

DlpfRow gyro_dlpf_row(std::uint8_t gyro_config, std::uint8_t config) {
  const unsigned fchoice_b = gyro_config & reg::kGyroConfigFchoiceBMask;
  if ((fchoice_b & 1U) != 0) return kGyroFchoiceX1;
  if (fchoice_b == 2U) return kGyroFchoice10;
  return kGyroRows[config & reg::kConfigDlpfMask];
}

DlpfRow accel_dlpf_row(std::uint8_t accel_config2) {
  if ((accel_config2 & reg::kAccelConfig2FchoiceB) != 0) return kAccelFchoiceB;
  return kAccelRows[accel_config2 & reg::kAccelConfig2DlpfMask];
}

DlpfDesign design_dlpf(const DlpfRow& row) {
  DlpfDesign d;
  d.row = row;
  // One pole b = 1 − a with |H(e^jw)|² = a²/(1 − 2b·cos w + b²) = 1/2 at w = 2π·BW/fs:
  // b² − 2(2 − cos w)·b + 1 = 0, the root inside the unit circle.
  const double w = 2.0 * fusion::kPi * row.bandwidth_hz / row.internal_rate_hz;
  const double k = 2.0 - std::cos(w);
  const double b = k - std::sqrt(k * k - 1.0);
  d.pole_gain = 1.0 - b;
  d.noise_power_gain = d.pole_gain / (2.0 - d.pole_gain);
  // The rest of the row's delay: whole samples plus a fraction in [0.5, 1.5) (the range where
  // the first-order Thiran all-pass is well behaved), or all of it if under half a sample.
  const double rest = std::max(0.0, row.group_delay_s * row.internal_rate_hz - b / d.pole_gain);
  const int whole = rest >= 0.5 ? static_cast<int>(std::floor(rest - 0.5)) : 0;
  d.delay_samples = std::min(whole, DlpfFilter::kMaxDelaySamples);
  d.allpass_delay_samples = rest - static_cast<double>(d.delay_samples);
  d.allpass_coefficient = (1.0 - d.allpass_delay_samples) / (1.0 + d.allpass_delay_samples);
  return d;
}

void DlpfFilter::configure(const DlpfDesign& design) {
  design_ = design;
  primed_ = false;
}

const fusion::Vec3& DlpfFilter::step(const fusion::Vec3& x) {
  if (!primed_) {
    lowpass_ = allpass_in_ = allpass_out_ = output_ = x;
    line_.fill(x);
    head_ = 0;
    primed_ = true;
    return output_;
  }
  lowpass_ += design_.pole_gain * (x - lowpass_);
  // Ring of delay_samples + 1 slots: write now, read what was written delay_samples ago.
  const int slots = design_.delay_samples + 1;
  line_[static_cast<std::size_t>(head_)] = lowpass_;
  const int tail = (head_ + 1) % slots;
  const fusion::Vec3 delayed = line_[static_cast<std::size_t>(design_.delay_samples == 0 ? head_ : tail)];
  head_ = tail;
  // y[n] = η·x[n] + x[n−1] − η·y[n−1]
  const double eta = design_.allpass_coefficient;
  output_ = eta * delayed + allpass_in_ - eta * allpass_out_;
  allpass_in_ = delayed;
  allpass_out_ = output_;
  return output_;
}

}  // namespace imu::hal::sim
