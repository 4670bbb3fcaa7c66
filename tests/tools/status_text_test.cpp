// imuctl status's text shows what the drivers found (a variant chip, a magnetometer refused),
// each sensor's share of the combination and the stuck-bus recovery (an isolated channel), from
// a control server that answers with a StatusReport as the daemon fills it.
#include <gtest/gtest.h>

#include <string>

#include "daemon/control_schema.hpp"
#include "daemon/control_server.hpp"
#include "tests/tools/imuctl_test_support.hpp"

namespace imu::tools {
namespace {

using nlohmann::json;

class ImuctlStatusText : public test::ImuctlTest {};

daemon::StatusReport report_with_hardware_findings() {
  daemon::StatusReport r;
  r.version = "0.0.0";
  r.state = "running";
  r.board = "simulated";
  for (int k = 0; k < 3; ++k) {
    daemon::StatusReport::Sensor s;
    s.name = "imu" + std::to_string(k);
    s.state = "ok";
    s.chip = "MPU-9250";
    s.who_am_i = "0x71";
    s.magnetometer = "ok";
    r.sensors.push_back(s);
  }
  r.sensors[1].chip = "MPU-925x variant (WHO_AM_I 0x75)";
  r.sensors[1].who_am_i = "0x75";
  r.sensors[1].chip_warning = "WHO_AM_I 0x75: not a documented MPU-9250 value";
  r.sensors[2].magnetometer = "wrong_id";
  r.sensors[2].magnetometer_wia = "0x12";
  // Shares of the combined gyro, accelerometer and field: imu2's field is not fused.
  r.sensors[0].fused_share = {0.5, 1.0 / 3.0, 0.5};
  r.sensors[1].fused_share = {0.25, 1.0 / 3.0, 0.5};
  r.sensors[2].fused_share = {0.25, 1.0 / 3.0, 0.0};
  r.bus.bus_faults = 7;
  r.bus.checks = 2;
  r.bus.stuck = 1;
  r.bus.isolations = 1;
  r.bus.isolated_channels = {4};
  return r;
}

TEST_F(ImuctlStatusText, ShowsTheVariantChipTheRefusedMagnetometerTheSharesAndTheIsolatedChannel) {
  const std::string socket = path("ctl.sock");
  daemon::ControlServerOptions options;
  options.socket_path = socket;
  daemon::ControlServer server(options);
  const daemon::StatusReport sent = report_with_hardware_findings();
  server.add_handler("status", [&sent](const json&) -> json { return sent; });
  server.start();

  const testing_support::RunResult text = run("status --socket " + socket, 60);
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("imu1: WHO_AM_I 0x75: not a documented MPU-9250 value"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("imu2: magnetometer wrong_id (WIA 0x12, not 0x48); accelerometer and gyroscope fused"),
            std::string::npos)
      << text.out;
  EXPECT_NE(text.out.find("isolations 1"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("share g/a/m %"), std::string::npos) << text.out;
  const std::size_t imu2_row = text.out.find("\nimu2 ");
  ASSERT_NE(imu2_row, std::string::npos) << text.out;
  const std::string row = text.out.substr(imu2_row + 1, text.out.find('\n', imu2_row + 1) - imu2_row - 1);
  EXPECT_NE(row.find(" 25  33   0 "), std::string::npos) << row;
  EXPECT_NE(text.out.find("mux channel 4 isolated"), std::string::npos) << text.out;
  EXPECT_EQ(text.out.find("imu0: "), std::string::npos) << "a plain MPU-9250 needs no note\n" << text.out;

  const testing_support::RunResult j = run("status --json --socket " + socket, 60);
  EXPECT_EQ(j.exit_code, 0) << j.err;
  const json parsed = json::parse(j.out);
  EXPECT_EQ(parsed.at("sensors").at(1).at("who_am_i"), "0x75");
  EXPECT_EQ(parsed.at("sensors").at(2).at("magnetometer"), "wrong_id");
  EXPECT_EQ(parsed.at("bus").at("isolated_channels"), json::array({4}));
  server.stop();
}

}  // namespace
}  // namespace imu::tools
