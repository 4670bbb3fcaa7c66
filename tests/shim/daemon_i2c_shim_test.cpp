// imu-fusiond with board.kind linux_i2c, unmodified, on /dev/i2c-57 played by the LD_PRELOAD
// i2c shim (the simulated thesis board behind a real open/ioctl(I2C_RDWR) path): it must
// publish rt/imu/data with unit quaternions that match the board's true attitude, report its
// sensors through the control socket, and say clearly why when the adapter cannot be opened.
// DDS domains 50 and 53 (this file's own).
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "RosSensorMsgs.h"
#include "daemon/dds_entities.hpp"
#include "daemon/dds_reader.hpp"
#include "fusion/rotation.hpp"
#include "fusion/types.hpp"
#include "tests/support/daemon_process.hpp"

namespace {

using namespace std::chrono_literals;
using imu::test::ChildProcess;
using imu::test::TempDir;

constexpr const char* kConfig = R"(board:
  kind: linux_i2c
  i2c_device: /dev/i2c-57
  sensors:
    - name: imu0
      position_m: [0, 0, 0]
    - name: imu1
      position_m: [0.0254, 0, 0]
    - name: imu2
      position_m: [0, 0.03556, 0]
    - name: imu3
      position_m: [0.0254, 0.03556, 0]
fusion:
  rate_hz: 100
  world_frame: enu
sampler:
  realtime_priority: 0
  lock_memory: false
dds:
  frame_id: shim_board_link
)";

// The board's true attitude in the shim: yaw 30, pitch 10, roll -20 (deg), ENU.
constexpr const char* kYprDeg = "30,10,-20";
imu::fusion::Quat true_attitude() {
  using imu::fusion::deg_to_rad;
  return imu::fusion::Quat(
      imu::fusion::rotation_from_yaw_pitch_roll(deg_to_rad(30.0), deg_to_rad(10.0), deg_to_rad(-20.0)));
}

std::vector<std::string> shim_environment(const std::string& extra = {}) {
  std::vector<std::string> env = {std::string("LD_PRELOAD=") + IMU_I2C_SHIM_PATH, "IMU_SHIM_BUS=57",
                                  std::string("IMU_SHIM_YPR_DEG=") + kYprDeg, "IMU_SHIM_SEED=5"};
  if (!extra.empty()) env.push_back(extra);
  return env;
}

struct DaemonRun {
  explicit DaemonRun(int domain, const std::string& extra_env = {})
      : dir("imu-shim-daemon"),
        config_path((imu::test::write_text(dir.file("config.yaml"), kConfig), dir.file("config.yaml"))),
        daemon(imu::test::fusiond_argv(dir, config_path, domain), shim_environment(extra_env), dir.file("daemon.log")) {
  }
  TempDir dir;
  std::string config_path;
  ChildProcess daemon;
};

double angle_between_deg(const imu::fusion::Quat& a, const imu::fusion::Quat& b) {
  const double dot = std::abs(a.normalized().dot(b.normalized()));
  return imu::fusion::rad_to_deg(2.0 * std::acos(std::min(1.0, dot)));
}

// `imuctl status --json` through the daemon's socket (bounded by imuctl's own timeouts).
nlohmann::json status_json(const TempDir& dir) {
  const char* imuctl = std::getenv("IMUCTL");
  if (imuctl == nullptr) return {};
  ChildProcess status({imuctl, "status", "--json", "--socket", dir.file("control.sock")}, {"LD_PRELOAD"},
                      dir.file("status.out"));
  if (!status.wait_exit(20s)) return {};
  const std::string out = status.log();
  const auto begin = out.find('{');
  if (begin == std::string::npos) return {};
  return nlohmann::json::parse(out.substr(begin), nullptr, false);
}

TEST(DaemonOnShimmedI2c, PublishesUnitQuaternionsOfTheTrueAttitude) {
  constexpr int kDomain = 50;
  DaemonRun run(kDomain);
  dds_qos_t* qos = imu::daemon::make_stream_reader_qos(true, 10);
  imu::daemon::DdsReader<sensor_msgs_msg_dds__Imu_> reader(&sensor_msgs_msg_dds__Imu__desc, "rt/imu/data", qos,
                                                           kDomain);
  dds_delete_qos(qos);

  // Take samples for up to ~6 s after the first one: the filter settles on the attitude from
  // gravity and field while it learns the simulated gyro biases.
  int samples = 0;
  double worst_norm_error = 0.0;
  imu::fusion::Quat last = imu::fusion::Quat::Identity();
  std::string frame_id;
  bool covariance_filled = false;
  const auto start = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point first{};
  for (int i = 0; i < 5000; ++i) {
    const auto* msg = reader.take(200ms);
    const auto now = std::chrono::steady_clock::now();
    if (msg == nullptr) {
      ASSERT_TRUE(run.daemon.running()) << "imu-fusiond ended (" << run.daemon.describe_status() << "):\n"
                                        << run.daemon.log();
      ASSERT_LT(now - start, 30s) << "no rt/imu/data within 30 s; daemon log:\n" << run.daemon.log();
      continue;
    }
    if (samples == 0) first = now;
    ++samples;
    const auto& q = msg->orientation;
    worst_norm_error =
        std::max(worst_norm_error, std::abs(std::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z) - 1.0));
    last = imu::fusion::Quat(q.w, q.x, q.y, q.z);
    frame_id = msg->header.frame_id != nullptr ? msg->header.frame_id : "";
    covariance_filled = msg->orientation_covariance[0] > 0.0 && msg->orientation_covariance[4] > 0.0 &&
                        msg->orientation_covariance[8] > 0.0;
    if (now - first > 6s) break;
  }
  ASSERT_GT(samples, 300) << "expected ~100 Hz for 6 s; daemon log:\n" << run.daemon.log();
  EXPECT_LT(worst_norm_error, 1e-6);
  EXPECT_EQ(frame_id, "shim_board_link");
  EXPECT_TRUE(covariance_filled);
  const double error_deg = angle_between_deg(last, true_attitude());
  std::printf("imu-fusiond on the shimmed /dev/i2c-57: %d samples, worst |q| - 1 = %.1e, attitude error %.2f deg\n",
              samples, worst_norm_error, error_deg);
  EXPECT_LT(error_deg, 3.0) << "published " << last.coeffs().transpose() << " (x y z w), true "
                            << true_attitude().coeffs().transpose();

  const nlohmann::json status = status_json(run.dir);
  ASSERT_TRUE(status.is_object() && status.contains("sensors")) << run.dir.file("status.out") << ":\n"
                                                                << imu::test::read_text(run.dir.file("status.out"));
  ASSERT_EQ(status["sensors"].size(), 4U);
  for (const auto& s : status["sensors"]) EXPECT_EQ(s.value("state", "?"), "ok") << s.dump();

  EXPECT_TRUE(run.daemon.running());
  run.daemon.stop();
  EXPECT_EQ(run.daemon.describe_status(), "exit 0") << run.daemon.log();
}

TEST(DaemonOnShimmedI2c, DisconnectedSensorIsReportedWhileTheOthersArePublished) {
  constexpr int kDomain = 53;
  DaemonRun run(kDomain, "IMU_SHIM_FAULTS=2:disconnect:0:inf");
  dds_qos_t* qos = imu::daemon::make_stream_reader_qos(false, 5);
  imu::daemon::DdsReader<sensor_msgs_msg_dds__Imu_> reader(&sensor_msgs_msg_dds__Imu__desc, "rt/imu/data", qos,
                                                           kDomain);
  dds_delete_qos(qos);
  int samples = 0;
  const auto start = std::chrono::steady_clock::now();
  while (samples < 100 && std::chrono::steady_clock::now() - start < 30s) {
    const auto* msg = reader.take(200ms);
    if (msg != nullptr) {
      ++samples;
      const auto& q = msg->orientation;
      EXPECT_NEAR(std::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z), 1.0, 1e-6);
    } else {
      ASSERT_TRUE(run.daemon.running()) << run.daemon.describe_status() << ":\n" << run.daemon.log();
    }
  }
  ASSERT_EQ(samples, 100) << run.daemon.log();
  const nlohmann::json status = status_json(run.dir);
  ASSERT_TRUE(status.is_object() && status.contains("sensors")) << imu::test::read_text(run.dir.file("status.out"));
  ASSERT_EQ(status["sensors"].size(), 4U);
  for (int k = 0; k < 4; ++k) {
    const auto& s = status["sensors"][static_cast<std::size_t>(k)];
    EXPECT_EQ(s.value("name", "?"), "imu" + std::to_string(k));
    if (k == 2) {
      EXPECT_NE(s.value("state", "?"), "ok") << s.dump();
    } else {
      EXPECT_EQ(s.value("state", "?"), "ok") << s.dump();
    }
  }
}

TEST(DaemonOnShimmedI2c, AdapterThatCannotBeOpenedIsNamedInTheError) {
  TempDir dir("imu-shim-daemon");
  imu::test::write_text(dir.file("config.yaml"), kConfig);
  ChildProcess daemon(imu::test::fusiond_argv(dir, dir.file("config.yaml"), 50),
                      shim_environment("IMU_SHIM_OPEN_ERRNO=EACCES"), dir.file("daemon.log"));
  ASSERT_TRUE(daemon.wait_exit(30s)) << daemon.log();
  EXPECT_NE(daemon.describe_status(), "exit 0");
  const std::string log = daemon.log();
  EXPECT_NE(log.find("cannot open I2C bus /dev/i2c-57"), std::string::npos) << log;
  EXPECT_NE(log.find(std::strerror(EACCES)), std::string::npos) << log;
}

}  // namespace
