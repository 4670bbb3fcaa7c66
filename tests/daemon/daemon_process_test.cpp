// imu-fusiond as a process on the simulated board, driven as an integrator would: a ROS-typed
// DDS subscriber, the control socket, signals, a bad config, a corrupt calibration file, a
// subscriber that never takes its samples. Every process gets a temporary state directory and
// socket and a DDS domain of its own (70-79), so tests may run in parallel; every wait is
// bounded.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "RosSensorMsgs.h"
#include "daemon/calibration_store.hpp"
#include "daemon/config.hpp"
#include "daemon/control_server.hpp"
#include "daemon/dds_entities.hpp"
#include "daemon/dds_reader.hpp"
#include "daemon/sim_config.hpp"
#include "fusion/rotation.hpp"
#include "hal/sim/board_physics.hpp"
#include "tests/support/daemon_process.hpp"
#include "tests/support/environment.hpp"
#include "tests/support/fusiond_process.hpp"

namespace {

using namespace std::chrono_literals;
using nlohmann::json;
namespace fs = std::filesystem;
using imu::test::read_text;
using imu::test::TempDir;
using imu::test::write_text;

using Daemon = imu::test::FusiondProcess;
using imu::test::sim_config_path;
using imu::test::source_dir;

double norm4(const geometry_msgs_msg_dds__Quaternion_& q) {
  return std::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
}

// ---------------------------------------------------------------------------------------------

TEST(DaemonProcess, PublishesImuDataAt100HzAndReportsFourSensorsOkSharingTheCombination) {
  TempDir dir("imu-daemon-test");
  Daemon daemon(dir, 71);
  ASSERT_TRUE(daemon.wait_ready()) << daemon.log();
  // A subscriber that knows only the ROS 2 type, with ROS 2's default QoS (reliable, depth 10).
  dds_qos_t* qos = imu::daemon::make_stream_reader_qos(true, 10);
  imu::daemon::DdsReader<sensor_msgs_msg_dds__Imu_> reader(&sensor_msgs_msg_dds__Imu__desc, "rt/imu/data", qos, 71);
  dds_delete_qos(qos);
  ASSERT_NE(reader.take(10s), nullptr) << "no rt/imu/data within 10 s";
  int count = 0;
  double worst_norm_error = 0.0;
  bool covariance_filled = true;
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - t0 < 2s) {
    const sensor_msgs_msg_dds__Imu_* m = reader.take(1s);
    if (m == nullptr) continue;
    ++count;
    worst_norm_error = std::max(worst_norm_error, std::abs(norm4(m->orientation) - 1.0));
    covariance_filled = covariance_filled && m->orientation_covariance[0] > 0.0 &&
                        m->angular_velocity_covariance[0] > 0.0 && m->linear_acceleration_covariance[0] > 0.0;
    EXPECT_STREQ(m->header.frame_id, "imu_link");
  }
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double rate = count / elapsed;
  std::printf("rt/imu/data: %d samples in %.2f s = %.1f Hz, worst | |q| - 1 | = %.2e\n", count, elapsed, rate,
              worst_norm_error);
  EXPECT_GT(rate, 80.0);
  EXPECT_LT(rate, 120.0);
  EXPECT_LT(worst_norm_error, 1e-9);
  EXPECT_TRUE(covariance_filled);

  const json status = daemon.result({{"cmd", "status"}});
  ASSERT_EQ(status["sensors"].size(), 4u);
  for (const auto& s : status["sensors"]) EXPECT_EQ(s["state"], "ok") << s.dump();
  // Every sensor is fused, so each has a share of the combined gyro, accelerometer and field,
  // and the shares, means over about a second, add up to one (a little less for a second after
  // a cycle in which no magnetometer had a new measurement). They need not be equal: while the
  // gyros' turn-on biases are still being learned against each other, one whose residual shows
  // more than its noise is fused with less.
  for (std::size_t q = 0; q < 3; ++q) {
    double sum = 0.0;
    for (const auto& s : status["sensors"]) {
      const double share = s["fused_share"][q].get<double>();
      EXPECT_GT(share, 0.0) << q << " " << s.dump();
      sum += share;
    }
    EXPECT_NEAR(sum, 1.0, 0.05) << q;
  }
  EXPECT_EQ(status["calibration"]["state"], "missing");  // a fresh state directory
  EXPECT_TRUE(status["calibration"]["ok"].get<bool>());
  EXPECT_GE(status["dds"]["subscribers"]["imu"].get<int>(), 0);
  EXPECT_EQ(daemon.terminate(), 0);
}

TEST(DaemonProcess, GyroRecalibrationThroughTheSocketIsAppliedPersistedAndSurvivesRestart) {
  TempDir dir("imu-daemon-test");
  const std::vector<std::string> rest{"sim.motion.kind=rest"};
  // Ground truth: the simulator's turn-on biases, drawn from the config's seed.
  const imu::daemon::Config config =
      imu::daemon::with_overrides(imu::daemon::load_config(sim_config_path()), {"sim.motion.kind=rest"});
  imu::hal::sim::BoardPhysics truth(imu::daemon::simulation_params(config));
  std::vector<std::vector<double>> applied;
  {
    Daemon daemon(dir, 72, rest);
    ASSERT_TRUE(daemon.wait_ready()) << daemon.log();
    const json start = daemon.result(
        {{"cmd", "calibrate"}, {"action", "start"}, {"kind", "gyro"}, {"sensor", "all"}, {"duration_s", 3.0}});
    EXPECT_EQ(start["sensors"].size(), 4u);
    // A second start while one runs is refused, and the first carries on.
    EXPECT_EQ(daemon.request({{"cmd", "calibrate"}, {"action", "start"}, {"kind", "mag"}})["error"]["code"], "busy");
    std::string state = "collecting";
    for (int i = 0; i < 100 && (state == "collecting" || state == "fitting"); ++i) {
      std::this_thread::sleep_for(100ms);
      state = daemon.result({{"cmd", "calibrate"}, {"action", "progress"}})["state"].get<std::string>();
    }
    ASSERT_EQ(state, "done");
    const json result = daemon.result({{"cmd", "calibrate"}, {"action", "result"}});
    ASSERT_TRUE(result["ok"].get<bool>()) << result.dump();
    const json apply = daemon.result({{"cmd", "calibrate"}, {"action", "apply"}});
    EXPECT_EQ(apply["applied"].size(), 4u);

    // The file holds the fitted biases, and they are the simulator's turn-on biases.
    const auto store = imu::daemon::load_calibration_store(dir.file("state/calibration.yaml"));
    ASSERT_EQ(store.state, imu::daemon::CalibrationFileState::loaded) << store.message;
    ASSERT_EQ(store.entries.size(), 4u);
    for (int k = 0; k < 4; ++k) {
      const json& fitted = result["sensors"][static_cast<std::size_t>(k)]["quality"]["gyro_bias_radps"];
      const auto key =
          imu::daemon::calibration_key("sim", true, 0x70, config.board.sensors[static_cast<std::size_t>(k)].mux_channel,
                                       config.board.sensors[static_cast<std::size_t>(k)].address);
      ASSERT_TRUE(store.entries.count(key)) << key;
      const imu::fusion::Vec3 saved = store.entries.at(key).calibration.gyro_bias_radps;
      const imu::fusion::Vec3 expected = truth.error_state(k).gyro_turn_on_bias_radps;
      EXPECT_LT((saved - expected).norm(), imu::fusion::deg_to_rad(0.02)) << "sensor " << k;
      for (int a = 0; a < 3; ++a) EXPECT_DOUBLE_EQ(saved[a], fitted[static_cast<std::size_t>(a)].get<double>());
      applied.push_back({saved[0], saved[1], saved[2]});
    }
    EXPECT_EQ(daemon.result({{"cmd", "status"}})["calibration"]["state"], "loaded");
    EXPECT_EQ(daemon.terminate(), 0);
  }
  // The stop does not overwrite the fresh fit with the estimator's learned biases, and a
  // restart loads it.
  {
    Daemon daemon(dir, 72, rest);
    ASSERT_TRUE(daemon.wait_ready()) << daemon.log();
    EXPECT_EQ(daemon.result({{"cmd", "status"}})["calibration"]["state"], "loaded");
    const auto store = imu::daemon::load_calibration_store(dir.file("state/calibration.yaml"));
    int k = 0;
    for (const auto& [key, entry] : store.entries) {
      (void)key;
      bool found = false;
      for (const auto& a : applied)
        found = found || (std::abs(a[0] - entry.calibration.gyro_bias_radps[0]) < 1e-12 &&
                          std::abs(a[2] - entry.calibration.gyro_bias_radps[2]) < 1e-12);
      EXPECT_TRUE(found) << "entry " << k++ << " changed";
    }
    EXPECT_EQ(daemon.terminate(), 0);
  }
}

TEST(DaemonProcess, CancelKeepsTheOldCalibration) {
  TempDir dir("imu-daemon-test");
  Daemon daemon(dir, 73, {"sim.motion.kind=rest"});
  ASSERT_TRUE(daemon.wait_ready()) << daemon.log();
  daemon.result({{"cmd", "calibrate"}, {"action", "start"}, {"kind", "gyro"}, {"duration_s", 30.0}});
  std::this_thread::sleep_for(300ms);
  EXPECT_TRUE(daemon.result({{"cmd", "calibrate"}, {"action", "cancel"}})["cancelled"].get<bool>());
  EXPECT_EQ(daemon.result({{"cmd", "calibrate"}, {"action", "progress"}})["state"], "cancelled");
  const json apply = daemon.request({{"cmd", "calibrate"}, {"action", "apply"}});
  EXPECT_FALSE(apply["ok"].get<bool>());
  EXPECT_FALSE(fs::exists(dir.file("state/calibration.yaml")));
  // Malformed requests get an error and the daemon carries on.
  EXPECT_EQ(daemon.request({{"cmd", "calibrate"}, {"action", "start"}, {"kind", "compass"}})["error"]["code"],
            "bad_request");
  EXPECT_EQ(
      daemon.request({{"cmd", "calibrate"}, {"action", "start"}, {"kind", "gyro"}, {"sensor", 9}})["error"]["code"],
      "bad_request");
  // A field of the wrong type is the request's fault too, not a failure of the daemon.
  for (const json& mistyped : {json{{"cmd", "calibrate"}, {"action", "start"}, {"kind", 7}},
                               json{{"cmd", "calibrate"}, {"action", "start"}, {"kind", "gyro"}, {"duration_s", "10"}},
                               json{{"cmd", "sim_motion"}, {"motion", "rest"}, {"ramp_s", "fast"}}}) {
    const json reply = daemon.request(mistyped);
    EXPECT_EQ(reply["error"].value("code", ""), "bad_request") << mistyped.dump() << " -> " << reply.dump();
  }
  EXPECT_EQ(daemon.terminate(), 0);
}

TEST(DaemonProcess, SighupReloadsAndSaysWhatNeedsARestartThenSigtermExitsQuickly) {
  TempDir dir("imu-daemon-test");
  const std::string config = dir.file("sim.yaml");
  std::string text = read_text(sim_config_path());
  write_text(config, text);
  Daemon daemon(dir, 74, {}, config);
  ASSERT_TRUE(daemon.wait_ready()) << daemon.log();
  // A live-appliable change (log level) and one that needs a restart (the rate).
  const auto rate = text.find("rate_hz: 100");
  ASSERT_NE(rate, std::string::npos);
  text.replace(rate, 12, "rate_hz: 50");
  text += "\nlogging:\n  level: debug\n";
  write_text(config, text);
  daemon.signal(SIGHUP);
  std::string log;
  for (int i = 0; i < 50; ++i) {
    std::this_thread::sleep_for(100ms);
    log = daemon.log();
    if (log.find("needs a restart") != std::string::npos) break;
  }
  EXPECT_NE(log.find("reload: needs a restart, not applied: fusion.rate_hz"), std::string::npos) << log;
  EXPECT_NE(log.find("reload: applied logging.level"), std::string::npos) << log;
  // The command line's --socket, --state-directory and --set are re-applied, so unchanged.
  for (const char* key : {"control.socket_path", "storage.state_directory", "dds.domain_id"})
    EXPECT_EQ(log.find(std::string("not applied: ") + key), std::string::npos) << log;
  // The same over the socket, as data.
  const json reload = daemon.result({{"cmd", "reload"}});
  EXPECT_TRUE(reload["reloaded"].get<bool>());
  // Still sampling at the old rate.
  const json status = daemon.result({{"cmd", "status"}});
  EXPECT_DOUBLE_EQ(status["loop"]["target_rate_hz"].get<double>(), 100.0);

  double seconds = 0.0;
  const int rc = daemon.terminate(&seconds);
  std::printf("SIGTERM to exit: %.3f s (exit status %d)\n", seconds, rc);
  EXPECT_EQ(rc, 0);
  EXPECT_LT(seconds, 3.0);  // the target is 1 s; margin for a loaded machine
  EXPECT_NE(daemon.log().find("learned gyro biases saved"), std::string::npos);
  EXPECT_TRUE(fs::exists(dir.file("state/calibration.yaml")));
}

// The status names the motion model (the default, auto), the one its output follows and how
// often the bounded one took a motion for travel. A still board never travels.
TEST(DaemonProcess, StatusNamesTheMotionModelAndCountsWhatItForgot) {
  TempDir dir("imu-daemon-test");
  Daemon daemon(dir, 79, {"sim.motion.kind=rest"});
  ASSERT_TRUE(daemon.wait_ready()) << daemon.log();
  json status;
  for (int i = 0; i < 50; ++i) {  // until the filter has started
    status = daemon.result({{"cmd", "status"}});
    if (status["filter"]["initialised"].get<bool>()) break;
    std::this_thread::sleep_for(100ms);
  }
  EXPECT_TRUE(status["filter"]["initialised"].get<bool>());
  EXPECT_EQ(status["filter"]["motion_model"], "auto");
  EXPECT_EQ(status["filter"]["motion_followed"], "bounded");
  EXPECT_EQ(status["filter"]["motion_switches"].get<std::uint32_t>(), 0u);
  EXPECT_EQ(status["filter"]["motion_resets"].get<std::uint32_t>(), 0u);
  EXPECT_EQ(status["filter"]["accel_recoveries"].get<std::uint32_t>(), 0u);  // still: gravity never refused
  EXPECT_LT(std::abs(status["filter"]["pitch_deg"].get<double>()), 1.0) << status.dump();  // sim.yaml's rest is level
  EXPECT_LT(std::abs(status["filter"]["roll_deg"].get<double>()), 1.0) << status.dump();
  // imuctl status says it too.
  const std::string imuctl = imu::test::env_or_empty("IMUCTL");
  if (!imuctl.empty()) {
    imu::test::ChildProcess text({imuctl, "status", "--socket", dir.file("control.sock")}, {}, dir.file("status.out"));
    ASSERT_TRUE(text.wait_exit(20s));
    EXPECT_NE(text.log().find("motion model auto, following bounded (0 switches, 0 motions taken for travel), 0 "
                              "tilts relearned"),
              std::string::npos)
        << text.log();
  }
  EXPECT_EQ(daemon.terminate(), 0);
}

TEST(DaemonProcess, BadConfigExits78WithFileAndLine) {
  TempDir dir("imu-daemon-test");
  const std::string config = dir.file("bad.yaml");
  // The shipped simulated config with one bad value; the error must name its line.
  std::string text = read_text(sim_config_path());
  const auto at = text.find("world_frame: enu");
  ASSERT_NE(at, std::string::npos);
  text.replace(at, 16, "world_frame: upside_down");
  const long line = 1 + std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(at), '\n');
  write_text(config, text);
  Daemon daemon(dir, 75, {}, config);
  EXPECT_EQ(daemon.wait_exit(10s), 78);
  const std::string log = daemon.log();
  EXPECT_EQ(log.rfind(config + ":" + std::to_string(line) + ":", 0), 0u) << log;
  EXPECT_NE(log.find("enu"), std::string::npos) << "the allowed values: " << log;
  EXPECT_NE(log.find("world_frame"), std::string::npos) << log;
}

// The Cpus_allowed_list of a /proc status file ("0", "0-1", ...).
std::string cpus_allowed(const fs::path& status_file) {
  std::istringstream status(read_text(status_file));
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("Cpus_allowed_list:", 0) == 0) return line.substr(line.find_first_not_of(" \t", 18));
  }
  return "";
}

// The daemon's threads by name (/proc/PID/task/*/comm) with the CPUs each may run on.
std::vector<std::pair<std::string, std::string>> threads_and_cpus(pid_t pid) {
  std::vector<std::pair<std::string, std::string>> out;
  const fs::path tasks = "/proc/" + std::to_string(pid) + "/task";
  std::error_code ec;
  for (const auto& task : fs::directory_iterator(tasks, ec)) {
    std::string name = read_text(task.path() / "comm");
    while (!name.empty() && name.back() == '\n') name.pop_back();
    out.emplace_back(name, cpus_allowed(task.path() / "status"));
  }
  return out;
}

TEST(DaemonProcess, ThreadsAreNamedAndTheSamplerAndPublisherRunOnTheirConfiguredCpu) {
  // CPU 0 exists everywhere; the control thread is left to the scheduler (all CPUs).
  TempDir dir("imu-daemon-test");
  Daemon daemon(dir, 78, {"sampler.cpu=0", "sampler.publisher_cpu=0"});
  ASSERT_TRUE(daemon.wait_ready()) << daemon.log();
  const std::string all_cpus = cpus_allowed("/proc/self/status");
  std::map<std::string, std::string> cpus_by_name;
  for (const auto& [name, cpus] : threads_and_cpus(daemon.pid())) cpus_by_name[name] = cpus;
  ASSERT_TRUE(cpus_by_name.count("imu-sampler")) << daemon.log();
  ASSERT_TRUE(cpus_by_name.count("imu-publisher"));
  ASSERT_TRUE(cpus_by_name.count("imu-control"));
  EXPECT_EQ(cpus_by_name["imu-sampler"], "0");
  EXPECT_EQ(cpus_by_name["imu-publisher"], "0");
  EXPECT_EQ(cpus_by_name["imu-control"], all_cpus);
  EXPECT_EQ(daemon.log().find("cannot pin"), std::string::npos) << daemon.log();
  EXPECT_EQ(daemon.terminate(), 0);
}

// `imu-fusiond ARGS...` to its end (bounded); its exit code and what it printed.
std::pair<int, std::string> run_fusiond(const TempDir& dir, const std::vector<std::string>& args,
                                        const std::string& log_name) {
  std::vector<std::string> argv{imu::test::fusiond_path()};
  argv.insert(argv.end(), args.begin(), args.end());
  imu::test::ChildProcess child(argv, {}, dir.file(log_name));
  if (!child.wait_exit(20s)) return {-1, child.log()};
  const int status = child.exit_status();
  return {WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status), child.log()};
}

// --check-config runs the checks start-up runs: a file the service would refuse is refused by
// the check too, both with exit 78 and the same error at the key's FILE:LINE. The README's
// example (four sensors with magnetometers at 100 kHz) and a control.socket_group that does
// not exist (at start-up 78 too, so systemd stops instead of restarting it in a loop).
TEST(DaemonProcess, CheckConfigRefusesWhatStartUpRefusesBothWith78AtTheKeysLine) {
  TempDir dir("imu-daemon-test");
  const std::string sim = read_text(sim_config_path());
  const auto line_of = [](const std::string& text, const std::string& needle) {
    const auto at = text.find(needle);
    return at == std::string::npos ? -1L : 1 + std::count(text.begin(), text.begin() + static_cast<long>(at), '\n');
  };
  struct Case {
    std::string name, text, key, needle;
  };
  std::string slow_bus = sim;
  slow_bus.replace(slow_bus.find("  kind: simulated\n"), 18, "  kind: simulated\n  bus_speed_hz: 100000\n");
  const std::string no_group = sim + "\ncontrol:\n  socket_group: imu-no-such-group-4711\n";
  const std::vector<Case> cases{{"slow_bus.yaml", slow_bus, "fusion.rate_hz", "rate_hz: 100"},
                                {"no_group.yaml", no_group, "control.socket_group", "socket_group:"}};
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const std::string path = dir.file(c.name);
    write_text(path, c.text);
    const std::string at = path + ":" + std::to_string(line_of(c.text, c.needle)) + ":";
    const auto [check_rc, check_out] = run_fusiond(dir, {"--check-config", path}, c.name + ".check");
    EXPECT_EQ(check_rc, 78) << check_out;
    EXPECT_EQ(check_out.rfind(at, 0), 0u) << check_out;
    EXPECT_NE(check_out.find(c.key), std::string::npos) << check_out;
    std::vector<std::string> start = imu::test::fusiond_argv(dir, path, 75);
    start.erase(start.begin());  // the program itself
    const auto [start_rc, start_out] = run_fusiond(dir, start, c.name + ".start");
    EXPECT_EQ(start_rc, 78) << start_out;
    EXPECT_NE(start_out.find(check_out.substr(0, check_out.find('\n'))), std::string::npos)
        << "start-up said something else:\n"
        << start_out;
  }
  // The bus message advises what helps, not the bus speed the file already has.
  const auto [rc, out] = run_fusiond(dir, {"--check-config", dir.file("slow_bus.yaml")}, "advice.check");
  EXPECT_NE(out.find("board.bus_speed_hz: 400000 (reaches"), std::string::npos) << out;
  std::string fast_but_too_often = sim;
  fast_but_too_often.replace(fast_but_too_often.find("rate_hz: 100"), 12, "rate_hz: 400");
  write_text(dir.file("fast.yaml"), fast_but_too_often);
  const auto [fast_rc, fast_out] = run_fusiond(dir, {"--check-config", dir.file("fast.yaml")}, "fast.check");
  EXPECT_EQ(fast_rc, 78) << fast_out;
  EXPECT_EQ(fast_out.find("bus_speed_hz: 400000"), std::string::npos) << fast_out;
  EXPECT_EQ(fast_out.find("bus_speed_hz to 400000"), std::string::npos) << fast_out;
}

// mlockall's outcome is what status says (the daemon locks its memory by default; as root, or
// with an RLIMIT_MEMLOCK that allows it, it succeeds), and one reset_filter raises the reset
// counter by one (the filter starting again, its heading snapping to the field, is part of it).
TEST(DaemonProcess, StatusSaysWhetherMemoryIsLockedAndAResetIsCountedOnce) {
  TempDir dir("imu-daemon-test");
  Daemon daemon(dir, 76, {"sim.motion.kind=rest"});
  ASSERT_TRUE(daemon.wait_ready()) << daemon.log();
  const json status = daemon.result({{"cmd", "status"}});
  const bool refused = daemon.log().find("mlockall failed") != std::string::npos;
  EXPECT_EQ(status["loop"]["memory_locked"].get<bool>(), !refused) << daemon.log();
  // The bus time measured against the budget.
  EXPECT_GT(status["loop"]["bus_budget_us"].get<double>(), status["loop"]["bus_model_us"].get<double>());
  EXPECT_NEAR(status["loop"]["bus_headroom_us"].get<double>(),
              status["loop"]["bus_budget_us"].get<double>() - status["loop"]["bus_time_us"].get<double>(), 1e-6);

  std::uint32_t counter = status["filter"]["reset_counter"].get<std::uint32_t>();
  for (int reset = 1; reset <= 2; ++reset) {
    EXPECT_TRUE(daemon.result({{"cmd", "reset_filter"}})["reset"].get<bool>());
    std::uint32_t now = counter;
    for (int i = 0; i < 30 && now == counter; ++i) {
      std::this_thread::sleep_for(100ms);
      now = daemon.result({{"cmd", "status"}})["filter"]["reset_counter"].get<std::uint32_t>();
    }
    std::this_thread::sleep_for(500ms);  // the filter re-initialised: nothing more is counted
    now = daemon.result({{"cmd", "status"}})["filter"]["reset_counter"].get<std::uint32_t>();
    EXPECT_EQ(now, counter + 1) << "reset " << reset;
    counter = now;
  }
  EXPECT_EQ(daemon.terminate(), 0);
}

// Run by hand as `imu-fusiond --config config/sim.yaml`, the socket's runtime directory (made by
// systemd's RuntimeDirectory for the unit) is made by the daemon, mode 0750.
TEST(DaemonProcess, AMissingSocketDirectoryIsCreatedLikeTheUnitsRuntimeDirectory) {
  TempDir dir("imu-daemon-test");
  fs::create_directories(dir.file("run"));
  const std::string socket = dir.file("run/imu-fusion/control.sock");
  std::vector<std::string> argv = imu::test::fusiond_argv(dir, sim_config_path(), 77);
  for (std::size_t i = 0; i + 1 < argv.size(); ++i)
    if (argv[i] == "--socket") argv[i + 1] = socket;
  imu::test::ChildProcess daemon(argv, {}, dir.file("daemon.log"));
  json reply = json::object();
  for (int i = 0; i < 100 && !reply.value("ok", false) && daemon.running(); ++i) {
    std::this_thread::sleep_for(100ms);
    try {
      reply = imu::daemon::control_request(socket, {{"v", 1}, {"cmd", "status"}}, 2000);
    } catch (const imu::daemon::ControlUnavailable&) {
    }
  }
  EXPECT_TRUE(reply.value("ok", false)) << daemon.log();
  const fs::perms perms = fs::status(dir.file("run/imu-fusion")).permissions();
  EXPECT_EQ(perms & fs::perms::all, fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec);
  ::kill(daemon.pid(), SIGTERM);
  EXPECT_TRUE(daemon.wait_exit(10s));
}

TEST(DaemonProcess, CorruptCalibrationFileGivesWarningIdentityAndHealthFlag) {
  TempDir dir("imu-daemon-test");
  // Truncated in the middle of an entry.
  fs::create_directories(dir.file("state"));
  write_text(dir.file("state/calibration.yaml"),
             "format: imu-fusion-calibration\nversion: 1\nsensors:\n  - key: sim:mux0x70:ch2:0x68\n    "
             "gyro_bias_radps: [0.01, 0.0");
  Daemon daemon(dir, 76);
  ASSERT_TRUE(daemon.wait_ready()) << daemon.log();
  const json status = daemon.result({{"cmd", "status"}});
  EXPECT_EQ(status["calibration"]["state"], "corrupt") << status["calibration"].dump();
  EXPECT_FALSE(status["calibration"]["ok"].get<bool>());
  EXPECT_NE(status["calibration"]["message"].get<std::string>().find("calibration.yaml"), std::string::npos);
  for (const auto& s : status["sensors"]) EXPECT_EQ(s["calibration"], "identity") << s.dump();
  const std::string log = daemon.log();
  EXPECT_NE(log.find("warn"), std::string::npos) << log;
  EXPECT_NE(log.find("calibration"), std::string::npos) << log;
  EXPECT_EQ(daemon.terminate(), 0);
}

TEST(DaemonProcess, SlowReliableSubscriberDoesNotSlowTheLoop) {
  TempDir dir("imu-daemon-test");
  Daemon daemon(dir, 77);
  ASSERT_TRUE(daemon.wait_ready()) << daemon.log();
  // The sampler never waits for the publisher (a lock-free queue between them), so a reader
  // that holds the writer back can only show as queue drops or a lower rate. Overruns are the
  // machine's own (a shared VM stalls now and then): measured first over the same time
  // without the reader, so that only overruns beyond those count against the reader.
  const json quiet_before = daemon.result({{"cmd", "status"}});
  std::this_thread::sleep_for(3s);
  const json quiet_after = daemon.result({{"cmd", "status"}});
  const auto quiet_overruns =
      quiet_after["loop"]["overruns"].get<std::uint64_t>() - quiet_before["loop"]["overruns"].get<std::uint64_t>();
  // Reliable, KEEP_ALL, never taken: the writer's history fills and it must not wait for us.
  dds_qos_t* qos = dds_create_qos();
  dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, DDS_SECS(10));
  dds_qset_history(qos, DDS_HISTORY_KEEP_ALL, 0);
  dds_qset_resource_limits(qos, 20, DDS_LENGTH_UNLIMITED, DDS_LENGTH_UNLIMITED);
  imu::daemon::DdsReader<sensor_msgs_msg_dds__Imu_> stalled(&sensor_msgs_msg_dds__Imu__desc, "rt/imu/data", qos, 77);
  dds_delete_qos(qos);
  for (int i = 0; i < 100 && stalled.matched_writers() == 0; ++i) std::this_thread::sleep_for(50ms);
  ASSERT_GT(stalled.matched_writers(), 0u);
  const json before = daemon.result({{"cmd", "status"}});
  std::this_thread::sleep_for(3s);
  const json after = daemon.result({{"cmd", "status"}});
  const double cycles = after["loop"]["cycles"].get<double>() - before["loop"]["cycles"].get<double>();
  const double uptime = after["uptime_s"].get<double>() - before["uptime_s"].get<double>();
  const auto overruns =
      after["loop"]["overruns"].get<std::uint64_t>() - before["loop"]["overruns"].get<std::uint64_t>();
  const auto drops =
      after["loop"]["queue_drops"].get<std::uint64_t>() - before["loop"]["queue_drops"].get<std::uint64_t>();
  std::printf(
      "with a stalled reliable reader: %.1f Hz over %.1f s, %llu overruns (%llu without it), %llu queue "
      "drops, rate_hz %.1f\n",
      cycles / uptime, uptime, static_cast<unsigned long long>(overruns),
      static_cast<unsigned long long>(quiet_overruns), static_cast<unsigned long long>(drops),
      after["loop"]["rate_hz"].get<double>());
  EXPECT_GT(cycles / uptime, 95.0);
  EXPECT_GT(after["loop"]["rate_hz"].get<double>(), 95.0);
  EXPECT_LE(overruns, quiet_overruns + 2) << "the loop was late more often with the stalled reader";
  EXPECT_EQ(drops, 0u);
  EXPECT_EQ(daemon.terminate(), 0);
}

}  // namespace
