// Constants several tests share, defined once so that an area's test files can be compiled
// together (IMU_MERGE_TESTS): standard gravity, the 100 Hz sample period and the MPU-9250's white noise per sample at
// 100 Hz (the thesis's variances: gyro 3.046e-6 rad^2/s^2, accelerometer 0.006 (m/s^2)^2).
#pragma once

#include "fusion/types.hpp"

namespace imu::test {

inline constexpr double kG = fusion::kStandardGravity_mps2;
inline constexpr double kDt = 0.01;  // s: the sample period at 100 Hz
inline constexpr double kGyroSigma_radps = 1.75e-3;
inline constexpr double kAccelSigma_mps2 = 0.077;

}  // namespace imu::test
