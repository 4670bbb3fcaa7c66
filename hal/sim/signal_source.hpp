// The boundary between the physics of the simulated board and its register models: the
// register model of sensor k asks for what its transducers output at time t, already
// including the sensor's errors (bias, noise, scale, misalignment, iron), and only
// quantises and saturates it into registers.
#pragma once

#include "fusion/types.hpp"
#include "hal/sim/chip_timing.hpp"

namespace imu::hal::sim {

struct TransducerOutput {
  fusion::Vec3 gyro_radps = fusion::Vec3::Zero();  // sensor (accel/gyro) axes
  fusion::Vec3 accel_mps2 = fusion::Vec3::Zero();  // sensor axes, specific force
  fusion::Vec3 field_uT = fusion::Vec3::Zero();    // sensor (accel/gyro) axes; the AK8963
                                                   // model maps into its own axes
  double temperature_degC = 25.0;
};

class SignalSource {
 public:
  virtual ~SignalSource() = default;
  // Output of sensor `sensor_index` at simulation time t_s. Calls for one sensor come with
  // non-decreasing t_s; the bandwidths set how much white noise a sample carries (density ·
  // sqrt(bandwidth)): the configured DLPF bandwidth, or with datasheet timing the noise
  // bandwidth the filter's input needs (docs/design/simulated-board.md).
  virtual TransducerOutput sample(int sensor_index, double t_s, double gyro_bandwidth_hz,
                                  double accel_bandwidth_hz) = 0;
  // How sensor `sensor_index`'s chips behave in time; asked once, when its register model is
  // built. The default is the instantaneous timing.
  virtual ChipTimingParams chip_timing(int sensor_index) const {
    (void)sensor_index;
    return {};
  }
};

}  // namespace imu::hal::sim
