// The boundary between the physics of the simulated board and its register models: the
// register model of sensor k asks for what its transducers output at time t, already
// including the sensor's errors (bias, noise, scale, misalignment, iron), and only
// quantises and saturates it into registers.
#pragma once

#include "fusion/types.hpp"

namespace imu::hal::sim {

struct TransducerOutput {
  fusion::Vec3 gyro_radps = fusion::Vec3::Zero();   // sensor (accel/gyro) axes
  fusion::Vec3 accel_mps2 = fusion::Vec3::Zero();   // sensor axes, specific force
  fusion::Vec3 field_uT = fusion::Vec3::Zero();     // sensor (accel/gyro) axes; the AK8963
                                                    // model maps into its own axes
  double temperature_degC = 25.0;
};

class SignalSource {
 public:
  virtual ~SignalSource() = default;
  // Output of sensor `sensor_index` at simulation time t_s. Calls for one sensor come with
  // non-decreasing t_s; `bandwidth_hz` is the low-pass bandwidth the chip is configured for
  // (it sets how much white noise a sample carries).
  virtual TransducerOutput sample(int sensor_index, double t_s, double gyro_bandwidth_hz,
                                  double accel_bandwidth_hz) = 0;
};

}  // namespace imu::hal::sim
