// imuctl status: the daemon's state, per sensor and overall, as a table or JSON.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <thread>

#include "tools/imuctl/command_registry.hpp"
#include "tools/imuctl/daemon_connection.hpp"
#include "tools/imuctl/terminal.hpp"

namespace imu::tools {
namespace {

struct StatusOptions {
  DaemonConnection connection;
  bool json = false;
  bool watch = false;
  double interval_s = 1.0;
  int count = 0;  // --watch iterations, 0 = until Ctrl-C
};

double element(const nlohmann::json& array, std::size_t index) {
  return array.is_array() && index < array.size() && array[index].is_number() ? array[index].get<double>() : 0.0;
}

void print_table(const nlohmann::json& s, bool colour) {
  const char* bold = colour ? "\033[1m" : "";
  const char* reset = colour ? "\033[0m" : "";
  const char* green = colour ? "\033[32m" : "";
  const char* red = colour ? "\033[31m" : "";
  std::printf("%simu-fusiond %s%s  state %s  uptime %.0f s  board %s\n", bold,
              s.value("version", "?").c_str(), reset, s.value("state", "?").c_str(), s.value("uptime_s", 0.0),
              s.value("board", "?").c_str());
  const auto& loop = s["loop"];
  std::printf("loop   rate %.2f Hz (target %.0f)  jitter p50 %.0f us  p99 %.0f us  max %.0f us  overruns %llu  "
              "queue drops %llu  bus %.0f us/cycle\n",
              loop.value("rate_hz", 0.0), loop.value("target_rate_hz", 0.0), loop.value("jitter_p50_us", 0.0),
              loop.value("jitter_p99_us", 0.0), loop.value("jitter_max_us", 0.0),
              static_cast<unsigned long long>(loop.value("overruns", 0ULL)),
              static_cast<unsigned long long>(loop.value("queue_drops", 0ULL)), loop.value("bus_time_us", 0.0));
  const auto& f = s["filter"];
  std::printf("filter yaw %+.2f  pitch %+.2f  roll %+.2f deg  bias [%+.4f %+.4f %+.4f] deg/s  resets %u  flags %s\n",
              f.value("yaw_deg", 0.0), f.value("pitch_deg", 0.0), f.value("roll_deg", 0.0),
              element(f["gyro_bias_dps"], 0), element(f["gyro_bias_dps"], 1), element(f["gyro_bias_dps"], 2),
              f.value("reset_counter", 0u), f.value("flags_text", std::string("")).c_str());
  const std::string motion_model = f.value("motion_model", std::string("free"));
  if (motion_model == "bounded") {
    std::printf("motion model bounded (%u motions forgotten as travel)", f.value("motion_resets", 0u));
  } else if (motion_model == "auto") {
    std::printf("motion model auto, following %s (%u switches, %u motions taken for travel)",
                f.value("motion_followed", std::string("?")).c_str(), f.value("motion_switches", 0u),
                f.value("motion_resets", 0u));
  } else {
    std::printf("motion model %s", motion_model.c_str());
  }
  std::printf(", %u tilts relearned after the accelerometer was refused too long\n", f.value("accel_recoveries", 0u));
  std::printf("\n%-8s %-9s %4s %5s %10s %8s %8s %8s  %-24s %s\n", "sensor", "state", "chan", "addr", "samples",
              "errors", "rejects", "mag ovf", "gyro bias [deg/s]", "calibration");
  for (const auto& sensor : s["sensors"]) {
    const std::string state = sensor.value("state", "?");
    const char* c = state == "ok" ? green : red;
    std::printf("%-8s %s%-9s%s %4d  0x%02x %10llu %8llu %8llu %8llu  [%+6.3f %+6.3f %+6.3f]  %s\n",
                sensor.value("name", "?").c_str(), c, state.c_str(), reset, sensor.value("mux_channel", 0),
                sensor.value("address", 0), static_cast<unsigned long long>(sensor.value("samples", 0ULL)),
                static_cast<unsigned long long>(sensor.value("read_errors", 0ULL)),
                static_cast<unsigned long long>(sensor.value("rejections", 0ULL)),
                static_cast<unsigned long long>(sensor.value("mag_overflows", 0ULL)),
                element(sensor["gyro_bias_dps"], 0), element(sensor["gyro_bias_dps"], 1),
                element(sensor["gyro_bias_dps"], 2), sensor.value("calibration", std::string("")).c_str());
  }
  if (s.contains("dds")) {
    const auto& d = s["dds"];
    std::printf("\nDDS domain %d  subscribers: imu %d  attitude %d  mag %d  raw %d  health %d\n",
                d.value("domain_id", 0), d["subscribers"].value("imu", 0), d["subscribers"].value("attitude", 0),
                d["subscribers"].value("mag", 0), d["subscribers"].value("raw", 0), d["subscribers"].value("health", 0));
  }
  if (s.contains("calibration")) {
    std::printf("calibration %s (%s)\n", s["calibration"].value("state", "?").c_str(),
                s["calibration"].value("file", "").c_str());
  }
}

const RegisterCommand kStatus{"status", 10, [](CLI::App& app) -> CommandRunner {
  auto o = std::make_shared<StatusOptions>();
  CLI::App* sub = app.add_subcommand("status", "Show the running daemon's sensors, filter, loop and DDS state");
  sub->footer("Examples:\n  imuctl status\n  imuctl status --json | jq '.sensors[].state'\n"
              "  imuctl status --watch --socket /tmp/imu.sock");
  o->connection.add_options(*sub);
  sub->add_flag("--json", o->json, "One JSON object (contract: sensors[].name/state)");
  sub->add_flag("--watch", o->watch, "Refresh in place until Ctrl-C");
  sub->add_option("--interval", o->interval_s, "Refresh period for --watch [s]")->check(CLI::PositiveNumber);
  sub->add_option("--count", o->count, "Stop --watch after this many refreshes");
  return [o]() -> int {
    const bool tty = ::isatty(STDOUT_FILENO) == 1;
    for (int i = 0; o->count == 0 || i < o->count; ++i) {
      const nlohmann::json reply = o->connection.request({{"v", 1}, {"cmd", "status"}});
      if (reply.is_null()) return kExitUnavailable;
      if (!reply.value("ok", false)) {
        std::fprintf(stderr, "imuctl status: %s\n", reply["error"].value("message", "failed").c_str());
        return kExitFailure;
      }
      if (o->json) {
        std::printf("%s\n", reply["result"].dump().c_str());
      } else {
        if (o->watch && tty) std::printf("\033[H\033[2J");
        print_table(reply["result"], colour_allowed(STDOUT_FILENO));
      }
      std::fflush(stdout);
      if (!o->watch) break;
      std::this_thread::sleep_for(std::chrono::duration<double>(o->interval_s));
    }
    return kExitOk;
  };
}};

}  // namespace
}  // namespace imu::tools
