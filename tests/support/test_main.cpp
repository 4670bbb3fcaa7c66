// GoogleTest entry point for every test executable. CMake's gtest_discover_tests (3.25) cannot
// forward a multi-entry ENVIRONMENT, so the paths the tests need are compiled in here and put
// into the environment before any test (and any DDS participant) starts. A value already set
// by the caller wins, so a test can still be pointed elsewhere by hand.
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>

#include <gtest/gtest.h>

#include "tests/support/child_entry.hpp"

namespace imu::test {
namespace {
std::map<std::string, ChildEntry>& child_entries() {
  static std::map<std::string, ChildEntry> entries;  // filled during static initialisation
  return entries;
}
}  // namespace

bool register_child_entry(const char* name, ChildEntry entry) {
  child_entries()[name] = entry;
  return true;
}

}  // namespace imu::test

int main(int argc, char** argv) {
  setenv("CYCLONEDDS_URI", IMU_TEST_CYCLONEDDS_URI, 0);
  setenv("IMU_SOURCE_DIR", IMU_TEST_SOURCE_DIR, 0);
  setenv("IMU_SHARED_DIR", IMU_TEST_SHARED_DIR, 0);
  setenv("IMU_BINARY_DIR", IMU_TEST_BINARY_DIR, 0);
  setenv("IMU_FUSIOND", IMU_TEST_FUSIOND, 0);
  setenv("IMUCTL", IMU_TEST_IMUCTL, 0);
  if (const char* child = std::getenv("IMU_TEST_CHILD"); child != nullptr && *child != '\0') {
    const auto& entries = imu::test::child_entries();
    const auto it = entries.find(child);
    if (it == entries.end()) {
      std::fprintf(stderr, "%s: IMU_TEST_CHILD=%s is not a child entry of this executable\n", argv[0], child);
      return 2;
    }
    return it->second();
  }
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
