// The value of an environment variable the test harness sets (tests/support/test_main.cpp):
// IMU_SOURCE_DIR, IMU_FUSIOND, IMUCTL, ...; empty when unset.
#pragma once

#include <cstdlib>
#include <string>

namespace imu::test {

inline std::string env_or_empty(const char* name) {
  const char* v = std::getenv(name);
  return v ? v : "";
}

}  // namespace imu::test
