// imuctl status: the daemon's state, per sensor and overall, as a table or JSON.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <thread>

#include "daemon/control_schema.hpp"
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

void print_header(const daemon::StatusReport& s, const char* bold, const char* reset) {
  std::printf("%simu-fusiond %s%s  state %s  uptime %.0f s  board %s\n", bold, s.version.c_str(), reset,
              s.state.c_str(), s.uptime_s, s.board.c_str());
  const daemon::StatusReport::Loop& loop = s.loop;
  std::printf(
      "loop   rate %.2f Hz (target %.0f)  jitter p50 %.0f us  p99 %.0f us  max %.0f us  overruns %llu  "
      "queue drops %llu  bus %.0f us/cycle (model %.0f, budget %.0f, headroom %.0f)\n",
      loop.rate_hz, loop.target_rate_hz, loop.jitter_p50_us, loop.jitter_p99_us, loop.jitter_max_us,
      static_cast<unsigned long long>(loop.overruns), static_cast<unsigned long long>(loop.queue_drops),
      loop.bus_time_us, loop.bus_model_us, loop.bus_budget_us, loop.bus_headroom_us);
  const daemon::StatusReport::Filter& f = s.filter;
  std::printf("filter yaw %+.2f  pitch %+.2f  roll %+.2f deg  bias [%+.4f %+.4f %+.4f] deg/s  resets %u  flags %s\n",
              f.yaw_deg, f.pitch_deg, f.roll_deg, f.gyro_bias_dps[0], f.gyro_bias_dps[1], f.gyro_bias_dps[2],
              f.reset_counter, f.flags_text.c_str());
  if (f.motion_model == "bounded") {
    std::printf("motion model bounded (%u motions forgotten as travel)", f.motion_resets);
  } else if (f.motion_model == "auto") {
    std::printf("motion model auto, following %s (%u switches, %u motions taken for travel)", f.motion_followed.c_str(),
                f.motion_switches, f.motion_resets);
  } else {
    std::printf("motion model %s", f.motion_model.c_str());
  }
  std::printf(", %u tilts relearned after the accelerometer was refused too long\n", f.accel_recoveries);
  const auto& o = f.field_offset_uT;
  if (o[0] != 0.0 || o[1] != 0.0 || o[2] != 0.0)
    std::printf("field  offset fixed to the board taken out [%+.2f %+.2f %+.2f] uT\n", o[0], o[1], o[2]);
}

void print_bus(const daemon::StatusReport::Bus& b, const char* red, const char* reset) {
  const auto u = [](std::uint64_t v) { return static_cast<unsigned long long>(v); };
  std::printf(
      "bus    faults %llu  recoveries %llu (stuck %llu)  mux resets %llu  isolations %llu  releases %llu  held "
      "%llu  reopens %llu  budget skips %llu  zero bursts %llu  mux mismatches %llu\n",
      u(b.bus_faults), u(b.checks), u(b.stuck), u(b.mux_resets), u(b.isolations), u(b.releases), u(b.held),
      u(b.reopens), u(b.budget_skips), u(b.zero_bursts), u(b.mux_mismatches));
  if (!b.isolated_channels.empty()) {
    std::string channels;
    for (int c : b.isolated_channels) channels += (channels.empty() ? "" : ", ") + std::to_string(c);
    std::printf("%sbus    mux channel%s %s isolated: the slave there holds SDA%s\n", red,
                b.isolated_channels.size() > 1 ? "s" : "", channels.c_str(), reset);
  }
  if (b.held_now) std::printf("%sbus    held low with no mux channel connected%s\n", red, reset);
}

// What the drivers found that is not a plain MPU-9250/9255 with its magnetometer.
void print_chip_notes(const daemon::StatusReport& s) {
  for (const daemon::StatusReport::Sensor& sensor : s.sensors) {
    if (!sensor.chip_warning.empty()) std::printf("%s: %s\n", sensor.name.c_str(), sensor.chip_warning.c_str());
    const std::string& m = sensor.magnetometer;
    if (m == "ok" || m == "off" || m == "unknown") continue;
    const std::string wia = sensor.magnetometer_wia.empty() ? "" : " (WIA " + sensor.magnetometer_wia + ", not 0x48)";
    std::printf("%s: magnetometer %s%s; accelerometer and gyroscope fused\n", sensor.name.c_str(), m.c_str(),
                wia.c_str());
  }
}

void print_table(const daemon::StatusReport& s, bool colour) {
  const char* bold = colour ? "\033[1m" : "";
  const char* reset = colour ? "\033[0m" : "";
  const char* green = colour ? "\033[32m" : "";
  const char* red = colour ? "\033[31m" : "";
  print_header(s, bold, reset);
  print_bus(s.bus, red, reset);
  std::printf("\n%-8s %-9s %4s %5s %4s %-12s %10s %8s %8s %8s  %-24s %-13s %s\n", "sensor", "state", "chan", "addr",
              "id", "magnetometer", "samples", "errors", "rejects", "mag ovf", "gyro bias [deg/s]", "share g/a/m %",
              "calibration");
  for (const daemon::StatusReport::Sensor& sensor : s.sensors) {
    const char* c = sensor.state == "ok" ? green : red;
    std::printf(
        "%-8s %s%-9s%s %4d  0x%02x %4s %-12s %10llu %8llu %8llu %8llu  [%+6.3f %+6.3f %+6.3f]  %3.0f %3.0f %3.0f   "
        "%s\n",
        sensor.name.c_str(), c, sensor.state.c_str(), reset, sensor.mux_channel, sensor.address,
        sensor.who_am_i.empty() ? "-" : sensor.who_am_i.c_str(), sensor.magnetometer.c_str(),
        static_cast<unsigned long long>(sensor.samples), static_cast<unsigned long long>(sensor.read_errors),
        static_cast<unsigned long long>(sensor.rejections), static_cast<unsigned long long>(sensor.mag_overflows),
        sensor.gyro_bias_dps[0], sensor.gyro_bias_dps[1], sensor.gyro_bias_dps[2], 100.0 * sensor.fused_share[0],
        100.0 * sensor.fused_share[1], 100.0 * sensor.fused_share[2], sensor.calibration.c_str());
  }
  print_chip_notes(s);
  const daemon::StatusReport::Subscribers& subscribers = s.dds.subscribers;
  std::printf("\nDDS domain %d  subscribers: imu %u  attitude %u  mag %u  raw %u  health %u\n", s.dds.domain_id,
              subscribers.imu, subscribers.attitude, subscribers.mag, subscribers.raw, subscribers.health);
  std::printf("calibration %s (%s)\n", s.calibration.state.c_str(), s.calibration.file.c_str());
}

// The reply's result as the shared StatusReport; a result this imuctl cannot read is refused
// with what did not match.
bool read_report(const nlohmann::json& result, daemon::StatusReport& report) {
  try {
    report = result.get<daemon::StatusReport>();
    return true;
  } catch (const nlohmann::json::exception& e) {
    std::fprintf(stderr,
                 "imuctl status: the daemon's status does not match this imuctl's (%s); is it another "
                 "version?\n",
                 e.what());
    return false;
  }
}

const RegisterCommand kStatus{
    "status", 10, [](CLI::App& app) -> CommandRunner {
      auto o = std::make_shared<StatusOptions>();
      CLI::App* sub = app.add_subcommand("status", "Show the running daemon's sensors, filter, loop and DDS state");
      sub->footer(
          "Examples:\n  imuctl status\n  imuctl status --json | jq '.sensors[].state'\n"
          "  imuctl status --watch --socket /tmp/imu.sock\n"
          "Exit status: 0 shown, 1 the daemon refused, 2 usage, 69 daemon not running (no socket, nothing\n"
          "listening, or it went away), 75 daemon busy or not answering within --timeout-ms, 76 reply\n"
          "unreadable, 77 permission denied on the socket, 78 bad --config.");
      o->connection.add_options(*sub);
      sub->add_flag("--json", o->json, "One JSON object (contract: sensors[].name/state)");
      sub->add_flag("--watch", o->watch, "Refresh in place until Ctrl-C");
      sub->add_option("--interval", o->interval_s, "Refresh period for --watch [s]")->check(CLI::PositiveNumber);
      sub->add_option("--count", o->count, "Stop --watch after this many refreshes");
      return [o]() -> int {
        const bool tty = ::isatty(STDOUT_FILENO) == 1;
        for (int i = 0; o->count == 0 || i < o->count; ++i) {
          const nlohmann::json reply =
              o->connection.request({{"v", daemon::kControlProtocolVersion}, {"cmd", "status"}});
          if (reply.is_null()) return o->connection.failure_exit_status();
          if (!reply.value("ok", false)) {
            const auto error = reply.value("error", nlohmann::json::object());
            std::fprintf(stderr, "imuctl status: %s\n", error.value("message", std::string("failed")).c_str());
            return kExitFailure;
          }
          daemon::StatusReport report;
          if (!read_report(reply["result"], report)) return kExitFailure;
          if (o->json) {
            std::printf("%s\n", nlohmann::json(report).dump().c_str());
          } else {
            if (o->watch && tty) std::printf("\033[H\033[2J");
            print_table(report, colour_allowed(STDOUT_FILENO));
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
