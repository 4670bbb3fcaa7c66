// The status report crosses the control socket as JSON and comes back as the same struct
// (daemon and imuctl share daemon/control_schema.hpp): every field survives, and the JSON
// keeps the shape scripts rely on.
#include "daemon/status_report.hpp"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "ImuFusion.h"
#include "daemon/config.hpp"
#include "daemon/control_schema.hpp"

namespace {

using imu::daemon::StatusReport;

// Every field set, each to a value no other field has and no default equals.
StatusReport every_field_set() {
  double next = 1.25;
  const auto d = [&next] { return next += 1.5; };
  std::uint64_t counter = 10;
  const auto u = [&counter] { return ++counter; };
  StatusReport r;
  r.version = "9.8.7";
  r.state = "degraded";
  r.uptime_s = d();
  r.board = "/dev/i2c-7";
  for (int k = 0; k < 2; ++k) {
    StatusReport::Sensor s;
    s.name = "imu" + std::to_string(k);
    s.state = k == 0 ? "ok" : "retrying";
    s.mux_channel = 3 + k;
    s.address = 0x68 + k;
    s.samples = u();
    s.read_errors = u();
    s.rejections = u();
    s.mag_overflows = u();
    s.last_errno = -5 - k;
    s.temperature_degC = d();
    s.gyro_bias_dps = {d(), -d(), d()};
    s.fused_share = {0.25 + 0.01 * k, 0.5, 1.0 / 3.0};
    s.calibration = "2026-01-0" + std::to_string(k + 1) + "T00:00:00Z mag 0.42 uT";
    s.chip = k == 0 ? "MPU-9250" : "MPU-925x variant (WHO_AM_I 0x75)";
    s.who_am_i = k == 0 ? "0x71" : "0x75";
    s.chip_warning = k == 0 ? "" : "WHO_AM_I 0x75: not a documented value";
    s.magnetometer = k == 0 ? "ok" : "wrong_id";
    s.magnetometer_wia = k == 0 ? "" : "0x12";
    r.sensors.push_back(s);
  }
  StatusReport::Filter& f = r.filter;
  f.initialised = true;
  f.q_world_from_board = {0.5, -0.5, 0.5, 0.5};
  f.yaw_deg = d();
  f.pitch_deg = -d();
  f.roll_deg = d();
  f.gyro_bias_dps = {d(), d(), -d()};
  f.flags = 0x41u;
  f.flags_text = "initialised,degraded";
  f.reset_counter = 17;
  f.sensors_used_mask = 0x5u;
  f.world_frame = "ned";
  f.motion_model = "auto";
  f.motion_followed = "bounded";
  f.motion_switches = 19;
  f.motion_resets = 23;
  f.accel_recoveries = 29;
  f.field_offset_uT = {d(), -d(), d()};
  StatusReport::Loop& l = r.loop;
  l.target_rate_hz = d();
  l.rate_hz = d();
  l.cycles = u();
  l.overruns = u();
  l.queue_drops = u();
  l.publisher_wakeups = u();
  l.jitter_p50_us = d();
  l.jitter_p99_us = d();
  l.jitter_max_us = d();
  l.bus_time_us = d();
  l.realtime = true;
  l.memory_locked = true;
  StatusReport::Faults& x = r.faults;
  x.sensor_failures = u();
  x.sensor_retries = u();
  x.sensor_recoveries = u();
  x.sensor_resumes = u();
  x.mux_hangs = u();
  x.mux_resets = u();
  x.mux_reset_failures = u();
  StatusReport::Bus& b = r.bus;
  b.bus_faults = u();
  b.checks = u();
  b.stuck = u();
  b.mux_resets = u();
  b.isolations = u();
  b.releases = u();
  b.held = u();
  b.reopens = u();
  b.budget_skips = u();
  b.zero_bursts = u();
  b.mux_mismatches = u();
  b.isolated_channels = {2, 5};
  b.held_now = true;
  r.dds.domain_id = 42;
  r.dds.topic_prefix = "rt/lab/";
  r.dds.subscribers = {31, 37, 41, 43, 47, 53};
  r.calibration = {"mismatched", true, "no entry for this board", "/var/lib/imu/calibration.yaml"};
  return r;
}

TEST(StatusReport, RoundTripsThroughJsonWithEveryField) {
  const StatusReport sent = every_field_set();
  const nlohmann::json wire = nlohmann::json::parse(nlohmann::json(sent).dump());
  const StatusReport received = wire.get<StatusReport>();
  EXPECT_EQ(received, sent);
  // And back to the same text: nothing dropped or added on the way.
  EXPECT_EQ(nlohmann::json(received).dump(), nlohmann::json(sent).dump());
}

TEST(StatusReport, EachFieldIsReadBackFromItsOwnKey) {
  // A field written but not read (or read from another key) would come back as its default.
  const StatusReport sent = every_field_set();
  const StatusReport defaults;
  const StatusReport received = nlohmann::json(sent).get<StatusReport>();
  EXPECT_NE(received.filter, defaults.filter);
  EXPECT_NE(received.loop, defaults.loop);
  EXPECT_NE(received.faults, defaults.faults);
  EXPECT_NE(received.bus, defaults.bus);
  EXPECT_NE(received.dds, defaults.dds);
  EXPECT_NE(received.calibration, defaults.calibration);
  ASSERT_EQ(received.sensors.size(), sent.sensors.size());
  EXPECT_EQ(received.sensors[1].last_errno, sent.sensors[1].last_errno);
  EXPECT_EQ(received.sensors[1].who_am_i, sent.sensors[1].who_am_i);
  EXPECT_EQ(received.sensors[1].magnetometer_wia, sent.sensors[1].magnetometer_wia);
}

TEST(StatusReport, JsonKeepsTheContractShape) {
  const nlohmann::json j = every_field_set();
  ASSERT_TRUE(j["sensors"].is_array());
  EXPECT_EQ(j["sensors"][1]["name"], "imu1");
  EXPECT_EQ(j["sensors"][1]["state"], "retrying");
  EXPECT_TRUE(j["sensors"][0]["gyro_bias_dps"].is_array());
  EXPECT_EQ(j["filter"]["q_world_from_board"].size(), 4u);
  EXPECT_TRUE(j["dds"]["subscribers"].contains("calibration"));
  EXPECT_TRUE(j["calibration"]["ok"].is_boolean());
  EXPECT_TRUE(j["loop"]["cycles"].is_number_unsigned());
}

TEST(StatusReport, AMissingOrMistypedFieldIsRefusedNotDefaulted) {
  nlohmann::json j = every_field_set();
  j["loop"].erase("overruns");
  EXPECT_THROW(j.get<StatusReport>(), nlohmann::json::exception);
  j = every_field_set();
  j["sensors"][0]["samples"] = "many";
  EXPECT_THROW(j.get<StatusReport>(), nlohmann::json::exception);
}

TEST(StatusReport, IsFilledFromThePublishedStateAndSaysStartingBeforeTheFirstRecord) {
  imu::daemon::Config config = imu::daemon::default_config();
  imu::daemon::PublishedState published;
  const imu::daemon::StatusSources sources{.config = config,
                                           .published = published,
                                           .events = {},
                                           .publisher_wakeups = 0,
                                           .realtime = false,
                                           .memory_locked = false,
                                           .sensor_calibrations = {},
                                           .calibration = {},
                                           .uptime_s = 1.0};
  StatusReport r = imu::daemon::make_status_report(sources);
  EXPECT_EQ(r.state, "starting");
  ASSERT_EQ(r.sensors.size(), config.board.sensors.size());
  for (const auto& s : r.sensors) EXPECT_EQ(s.state, "starting");

  published.have_latest = true;
  published.latest.flags = imu_fusion_msg_ATTITUDE_DEGRADED | imu_fusion_msg_ATTITUDE_INITIALISED;
  published.latest.gyro_bias_radps[2] = 0.01;
  published.latest.loop.cycles = 1234;
  published.latest.sensors[1].fused_share[0] = 0.125;  // its share of the combined gyro
  published.latest.sensors[1].fused_share[2] = 0.5;
  published.rate_hz = 99.5;
  r = imu::daemon::make_status_report(sources);
  EXPECT_EQ(r.state, "degraded");
  EXPECT_EQ(r.filter.flags_text, "initialised,degraded");
  EXPECT_NEAR(r.filter.gyro_bias_dps[2], 0.01 * 180.0 / 3.14159265358979323846, 1e-12);
  EXPECT_EQ(r.loop.cycles, 1234u);
  EXPECT_EQ(r.sensors[1].fused_share, (std::array<double, 3>{0.125, 0.0, 0.5}));
  EXPECT_EQ(r.loop.rate_hz, 99.5);
  EXPECT_EQ(r.loop.target_rate_hz, config.fusion.rate_hz);
  EXPECT_EQ(r.sensors[0].calibration, "identity");  // nothing stored
}

}  // namespace
