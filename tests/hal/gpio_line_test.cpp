// GPIO lines: the libgpiod implementation reports a missing chip as an error value (no
// GPIO chip exists on CI machines), and the fakes behave as the drivers expect.
#include <gtest/gtest.h>

#include <chrono>

#include "hal/gpio_line.hpp"

namespace imu::hal {
namespace {

TEST(LibgpiodLines, MissingChipIsAnErrorNotACrash) {
  std::error_code ec;
  auto out = LibgpiodOutput::open("/dev/gpiochip-imu-absent", 3, true, "imu-test", ec);
  EXPECT_EQ(out, nullptr);
  EXPECT_TRUE(ec);
  ec.clear();
  auto in = LibgpiodEdgeInput::open("/dev/gpiochip-imu-absent", 4, "imu-test", ec);
  EXPECT_EQ(in, nullptr);
  EXPECT_TRUE(ec);
}

TEST(FakeGpio, OutputRecordsLevelsAndCallsTheHook) {
  FakeGpioOutput line;
  int hook_calls = 0;
  line.set_on_change([&](bool) { ++hook_calls; });
  ASSERT_FALSE(line.set_active(true));
  ASSERT_FALSE(line.set_active(false));
  EXPECT_EQ(line.history(), (std::vector<bool>{true, false}));
  EXPECT_EQ(hook_calls, 2);
  line.fail_with(std::make_error_code(std::errc::io_error));
  EXPECT_EQ(line.set_active(true), std::errc::io_error);
  EXPECT_FALSE(line.active());
}

TEST(FakeGpio, EdgeInputTimesOutOrDeliversQueuedEdges) {
  FakeGpioEdgeInput line;
  GpioEdgeEvent e;
  EXPECT_EQ(line.wait_edge(std::chrono::milliseconds(5), e), std::errc::timed_out);
  EXPECT_EQ(line.last_timeout(), std::chrono::milliseconds(5));
  line.push_edge({123, true});
  line.push_edge({456, true});
  ASSERT_FALSE(line.wait_edge(std::chrono::milliseconds(5), e));
  EXPECT_EQ(e.timestamp_ns, 123);
  ASSERT_FALSE(line.wait_edge(std::chrono::milliseconds(5), e));
  EXPECT_EQ(e.timestamp_ns, 456);
  EXPECT_EQ(line.wait_edge(std::chrono::milliseconds(5), e), std::errc::timed_out);
  EXPECT_EQ(line.waits(), 4);
}

}  // namespace
}  // namespace imu::hal
