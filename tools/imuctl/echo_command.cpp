// imuctl echo: live values from the daemon's DDS topics.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "ImuFusion.h"
#include "RosSensorMsgs.h"
#include "daemon/config.hpp"
#include "daemon/dds_entities.hpp"
#include "daemon/dds_reader.hpp"
#include "tools/imuctl/command_registry.hpp"
#include "tools/imuctl/dds_target.hpp"
#include "tools/imuctl/stop_signal.hpp"

namespace imu::tools {
namespace {

struct EchoOptions {
  std::string what = "attitude";
  bool once = false;
  bool json = false;
  double rate_hz = 10.0;    // printing rate; samples in between are skipped
  double duration_s = 0.0;  // 0 = until Ctrl-C
  double timeout_s = 5.0;   // give up when nothing arrives for this long
  int sensor = 0;
  DdsTarget dds;  // --config or --domain/--prefix
};

nlohmann::json to_json(const imu_fusion_msg_Attitude& a) {
  return {{"cycle", a.cycle},
          {"stamp_realtime_ns", a.stamp_realtime_ns},
          {"q_world_from_board",
           {a.q_world_from_board[0], a.q_world_from_board[1], a.q_world_from_board[2], a.q_world_from_board[3]}},
          {"yaw_deg", a.yaw_pitch_roll_deg[0]},
          {"pitch_deg", a.yaw_pitch_roll_deg[1]},
          {"roll_deg", a.yaw_pitch_roll_deg[2]},
          {"gyro_bias_radps", {a.gyro_bias_radps[0], a.gyro_bias_radps[1], a.gyro_bias_radps[2]}},
          {"flags", a.flags},
          {"reset_counter", a.reset_counter},
          {"sensors_used_mask", a.sensors_used_mask},
          {"world_frame", a.world_frame ? a.world_frame : ""}};
}

std::string to_text(const imu_fusion_msg_Attitude& a) {
  char line[256];
  std::snprintf(
      line, sizeof line,
      "q=[%+.4f %+.4f %+.4f %+.4f]  yaw=%+8.2f pitch=%+7.2f roll=%+8.2f deg  sensors=0x%x flags=0x%x resets=%u",
      a.q_world_from_board[0], a.q_world_from_board[1], a.q_world_from_board[2], a.q_world_from_board[3],
      a.yaw_pitch_roll_deg[0], a.yaw_pitch_roll_deg[1], a.yaw_pitch_roll_deg[2], a.sensors_used_mask, a.flags,
      a.reset_counter);
  return line;
}

nlohmann::json to_json(const sensor_msgs_msg_dds__Imu_& m) {
  return {
      {"stamp", {{"sec", m.header.stamp.sec}, {"nanosec", m.header.stamp.nanosec}}},
      {"frame_id", m.header.frame_id ? m.header.frame_id : ""},
      {"orientation", {{"w", m.orientation.w}, {"x", m.orientation.x}, {"y", m.orientation.y}, {"z", m.orientation.z}}},
      {"angular_velocity", {m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z}},
      {"linear_acceleration", {m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z}},
      {"orientation_covariance_diag",
       {m.orientation_covariance[0], m.orientation_covariance[4], m.orientation_covariance[8]}}};
}

std::string to_text(const sensor_msgs_msg_dds__Imu_& m) {
  char line[256];
  std::snprintf(
      line, sizeof line, "q=[%+.4f %+.4f %+.4f %+.4f]  gyro=[%+.4f %+.4f %+.4f] rad/s  accel=[%+.3f %+.3f %+.3f] m/s^2",
      m.orientation.w, m.orientation.x, m.orientation.y, m.orientation.z, m.angular_velocity.x, m.angular_velocity.y,
      m.angular_velocity.z, m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z);
  return line;
}

nlohmann::json to_json(const sensor_msgs_msg_dds__MagneticField_& m) {
  return {{"stamp", {{"sec", m.header.stamp.sec}, {"nanosec", m.header.stamp.nanosec}}},
          {"magnetic_field_T", {m.magnetic_field.x, m.magnetic_field.y, m.magnetic_field.z}}};
}

std::string to_text(const sensor_msgs_msg_dds__MagneticField_& m) {
  char line[160];
  std::snprintf(line, sizeof line, "field=[%+8.2f %+8.2f %+8.2f] uT  |B|=%.2f uT", m.magnetic_field.x * 1e6,
                m.magnetic_field.y * 1e6, m.magnetic_field.z * 1e6,
                std::sqrt(m.magnetic_field.x * m.magnetic_field.x + m.magnetic_field.y * m.magnetic_field.y +
                          m.magnetic_field.z * m.magnetic_field.z) *
                    1e6);
  return line;
}

nlohmann::json to_json(const imu_fusion_msg_Health& h) {
  nlohmann::json sensors = nlohmann::json::array();
  for (std::uint32_t k = 0; k < h.sensors._length; ++k) {
    const auto& s = h.sensors._buffer[k];
    sensors.push_back({{"name", s.name ? s.name : ""},
                       {"state", s.state ? s.state : ""},
                       {"samples", s.samples},
                       {"read_errors", s.read_errors},
                       {"rejections", s.rejections}});
  }
  return {{"state", h.state ? h.state : ""},
          {"rate_hz", h.rate_hz},
          {"cycles", h.cycles},
          {"overruns", h.overruns},
          {"samples_dropped", h.samples_dropped},
          {"period_jitter_p99_us", h.period_jitter_p99_us},
          {"sensors", sensors}};
}

std::string to_text(const imu_fusion_msg_Health& h) {
  std::string out = std::string(h.state ? h.state : "?") + "  rate=" + std::to_string(h.rate_hz) +
                    " Hz  overruns=" + std::to_string(h.overruns) + "  sensors:";
  for (std::uint32_t k = 0; k < h.sensors._length; ++k) {
    const auto& s = h.sensors._buffer[k];
    out += std::string(" ") + (s.name ? s.name : "?") + "=" + (s.state ? s.state : "?");
  }
  return out;
}

template <typename T>
int echo_topic(const dds_topic_descriptor_t* type, const std::string& topic, bool state_topic, const EchoOptions& o) {
  dds_qos_t* qos = state_topic ? daemon::make_state_qos() : daemon::make_stream_reader_qos(false, 5);
  const daemon::DdsEntity participant = daemon::make_participant(o.dds.domain_id, o.dds.security, "imuctl echo");
  daemon::DdsReader<T> reader(type, topic, qos, o.dds.domain_id, participant.get());
  dds_delete_qos(qos);
  install_stop_handlers();
  const auto start = std::chrono::steady_clock::now();
  auto last_print = start - std::chrono::hours(1);
  auto last_sample = start;
  const auto print_period = std::chrono::duration<double>(o.rate_hz > 0 ? 1.0 / o.rate_hz : 0.0);
  std::uint64_t printed = 0;
  while (!stop_requested()) {
    const auto now = std::chrono::steady_clock::now();
    if (o.duration_s > 0 && now - start >= std::chrono::duration<double>(o.duration_s)) break;
    const T* sample = reader.take(std::chrono::milliseconds(200));
    if (sample == nullptr) {
      if (std::chrono::steady_clock::now() - last_sample > std::chrono::duration<double>(o.timeout_s)) {
        std::fprintf(stderr,
                     "imuctl echo: nothing received on %s (domain %d) for %.1f s; is imu-fusiond running? "
                     "(start it with: imu-fusiond --config FILE)\n",
                     topic.c_str(), o.dds.domain_id, o.timeout_s);
        return kExitUnavailable;
      }
      continue;
    }
    last_sample = std::chrono::steady_clock::now();
    if (!o.once && last_sample - last_print < print_period) continue;
    last_print = last_sample;
    if (o.json) {
      std::printf("%s\n", to_json(*sample).dump().c_str());
    } else {
      std::printf("%s\n", to_text(*sample).c_str());
    }
    std::fflush(stdout);
    ++printed;
    if (o.once) break;
  }
  return printed > 0 || !o.once ? kExitOk : kExitFailure;
}

const RegisterCommand kEcho{
    "echo", 30, [](CLI::App& app) -> CommandRunner {
      auto options = std::make_shared<EchoOptions>();
      CLI::App* sub = app.add_subcommand("echo", "Print live values from the daemon's DDS topics");
      sub->footer(
          "Examples:\n  imuctl echo                   attitude, 10 lines a second, until Ctrl-C\n"
          "  imuctl echo imu --once --json one rt/imu/data sample as JSON\n"
          "  imuctl echo raw --sensor 2    rt/imu2/data_raw");
      sub->add_option("topic", options->what, "What to show")
          ->check(CLI::IsMember({"attitude", "imu", "raw", "mag", "health"}))
          ->capture_default_str();
      sub->add_flag("--once", options->once, "Print one sample and exit");
      sub->add_flag("--json", options->json, "One JSON object per line");
      sub->add_option("--rate", options->rate_hz, "Lines per second at most (0: every sample)")
          ->check(CLI::NonNegativeNumber)
          ->capture_default_str();
      sub->add_option("--duration", options->duration_s, "Stop after this many seconds (0: until Ctrl-C)")
          ->check(CLI::NonNegativeNumber);
      sub->add_option("--timeout", options->timeout_s, "Fail (exit 69) when nothing arrives for this long [s]")
          ->check(CLI::PositiveNumber)
          ->capture_default_str();
      add_dds_target_options(sub, options->dds, "The daemon's config: DDS domain, topic prefix and dds.security");
      sub->add_option("--sensor", options->sensor, "Sensor index for 'raw'")->check(CLI::Range(0, 7));
      return [options]() -> int {
        try {
          resolve_dds_target(options->dds);
        } catch (const std::exception& e) {
          std::fprintf(stderr, "imuctl echo: %s\n", e.what());
          return kExitConfig;
        }
        const daemon::TopicNames names{options->dds.prefix};
        try {
          if (options->what == "attitude")
            return echo_topic<imu_fusion_msg_Attitude>(&imu_fusion_msg_Attitude_desc, names.attitude(), false,
                                                       *options);
          if (options->what == "imu")
            return echo_topic<sensor_msgs_msg_dds__Imu_>(&sensor_msgs_msg_dds__Imu__desc, names.imu(), false, *options);
          if (options->what == "raw")
            return echo_topic<sensor_msgs_msg_dds__Imu_>(&sensor_msgs_msg_dds__Imu__desc, names.raw(options->sensor),
                                                         false, *options);
          if (options->what == "mag")
            return echo_topic<sensor_msgs_msg_dds__MagneticField_>(&sensor_msgs_msg_dds__MagneticField__desc,
                                                                   names.mag(), false, *options);
          return echo_topic<imu_fusion_msg_Health>(&imu_fusion_msg_Health_desc, names.health(), true, *options);
        } catch (const std::exception& e) {
          std::fprintf(stderr, "imuctl echo: %s\n", e.what());
          return kExitFailure;
        }
      };
    }};

}  // namespace
}  // namespace imu::tools
