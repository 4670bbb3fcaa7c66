// A test executable can also be a helper process of its own tests (e.g. a DDS participant that
// must live in a process of its own). Register a function by name; `IMU_TEST_CHILD=<name> exe`
// runs that function instead of the tests (tests/support/test_main.cpp), so the helper is not
// a test of its own and never shows in ctest as one.
#pragma once

namespace imu::test {

using ChildEntry = int (*)();
bool register_child_entry(const char* name, ChildEntry entry);

}  // namespace imu::test

#define IMU_TEST_CHILD_ENTRY(name)                                      \
  static int imu_test_child_##name();                                   \
  [[maybe_unused]] static const bool imu_test_child_registered_##name = \
      ::imu::test::register_child_entry(#name, &imu_test_child_##name); \
  static int imu_test_child_##name()
