// GoogleTest entry point for every test executable. CMake's gtest_discover_tests (3.25) cannot
// forward a multi-entry ENVIRONMENT, so the paths the tests need are compiled in here and put
// into the environment before any test (and any DDS participant) starts. A value already set
// by the caller wins, so a test can still be pointed elsewhere by hand.
#include <cstdlib>

#include <gtest/gtest.h>

int main(int argc, char** argv) {
  setenv("CYCLONEDDS_URI", IMU_TEST_CYCLONEDDS_URI, 0);
  setenv("IMU_SOURCE_DIR", IMU_TEST_SOURCE_DIR, 0);
  setenv("IMU_SHARED_DIR", IMU_TEST_SHARED_DIR, 0);
  setenv("IMU_BINARY_DIR", IMU_TEST_BINARY_DIR, 0);
  setenv("IMU_FUSIOND", IMU_TEST_FUSIOND, 0);
  setenv("IMUCTL", IMU_TEST_IMUCTL, 0);
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
