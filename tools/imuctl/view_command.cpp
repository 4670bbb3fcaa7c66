// imuctl view: a live attitude page on http://127.0.0.1:PORT/ (tools/imuctl/view_page.cpp):
// the board in 3D, an artificial horizon, a heading tape and per-sensor health, fed by
// Server-Sent Events (GET /events) from the daemon's attitude and health DDS topics. The
// server binds to loopback only and refuses any other address.
//
// Events: `attitude` at most --rate per second, `health` when the daemon publishes it (and
// the latest one to every new subscriber), `stale` once when attitude stops for 2 s.
// stdout: one line with the page's URL (for scripts: --port 0 picks a free port); the rest
// goes to stderr.
#include <chrono>
#include <cstdio>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "ImuFusion.h"
#include "daemon/config.hpp"
#include "daemon/dds_entities.hpp"
#include "daemon/dds_reader.hpp"
#include "tools/imuctl/command_registry.hpp"
#include "tools/imuctl/dds_target.hpp"
#include "tools/imuctl/http_server.hpp"
#include "tools/imuctl/stop_signal.hpp"
#include "tools/imuctl/view_page.hpp"

namespace imu::tools {
namespace {

struct ViewOptions {
  int port = 8765;
  std::string bind = "127.0.0.1";
  DdsTarget dds;  // --config or --domain/--prefix
  double rate_hz = 30.0;
  double duration_s = 0.0;
};

std::string attitude_json(const imu_fusion_msg_Attitude& a) {
  const nlohmann::json j = {
      {"q", {a.q_world_from_board[0], a.q_world_from_board[1], a.q_world_from_board[2], a.q_world_from_board[3]}},
      {"ypr_deg", {a.yaw_pitch_roll_deg[0], a.yaw_pitch_roll_deg[1], a.yaw_pitch_roll_deg[2]}},
      {"world_frame", a.world_frame ? a.world_frame : "enu"},
      {"flags", a.flags},
      {"sensors_used_mask", a.sensors_used_mask},
      {"reset_counter", a.reset_counter},
      {"cycle", a.cycle},
      {"stamp_realtime_ns", a.stamp_realtime_ns}};
  return j.dump();
}

std::string health_json(const imu_fusion_msg_Health& h) {
  nlohmann::json sensors = nlohmann::json::array();
  for (std::uint32_t k = 0; k < h.sensors._length; ++k) {
    const imu_fusion_msg_SensorHealth& s = h.sensors._buffer[k];
    sensors.push_back({{"name", s.name ? s.name : ""},
                       {"state", s.state ? s.state : ""},
                       {"samples", s.samples},
                       {"read_errors", s.read_errors},
                       {"rejections", s.rejections}});
  }
  const nlohmann::json j = {{"state", h.state ? h.state : ""},
                            {"rate_hz", h.rate_hz},
                            {"overruns", h.overruns},
                            {"cycles", h.cycles},
                            {"calibration_state", h.calibration_state ? h.calibration_state : ""},
                            {"sensors", sensors}};
  return j.dump();
}

int run_view(ViewOptions o) {
  if (!is_loopback_address(o.bind)) {
    std::fprintf(stderr,
                 "imuctl view: --bind %s refused: the viewer serves on loopback only (127.0.0.1); to watch from "
                 "another machine forward the port, e.g. ssh -L %d:127.0.0.1:%d HOST\n",
                 o.bind.c_str(), o.port, o.port);
    return kExitUsage;
  }
  try {
    resolve_dds_target(o.dds);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "imuctl view: %s\n", e.what());
    return kExitConfig;
  }
  try {
    const daemon::TopicNames names{o.dds.prefix};
    const daemon::DdsEntity participant = daemon::make_participant(o.dds.domain_id, o.dds.security, "imuctl view");
    dds_qos_t* stream_qos = daemon::make_stream_reader_qos(false, 5);
    dds_qos_t* state_qos = daemon::make_state_qos();
    daemon::DdsReader<imu_fusion_msg_Attitude> attitude(&imu_fusion_msg_Attitude_desc, names.attitude(), stream_qos,
                                                        o.dds.domain_id, participant.get());
    daemon::DdsReader<imu_fusion_msg_Health> health(&imu_fusion_msg_Health_desc, names.health(), state_qos,
                                                    o.dds.domain_id, participant.get());
    dds_delete_qos(stream_qos);
    dds_delete_qos(state_qos);

    std::string latest_health;
    LoopbackHttpServer server(
        o.bind, o.port, "/events",
        [](const std::string& path) -> HttpResponse {
          if (path == "/" || path == "/index.html") return {200, "text/html; charset=utf-8", view_page_html()};
          return {404, "text/plain; charset=utf-8", "not found: " + path + " (the page is /)\n"};
        },
        [&latest_health]() { return latest_health.empty() ? std::string() : sse_event("health", latest_health); });
    std::printf("http://%s:%d/\n", o.bind == "localhost" ? "127.0.0.1" : o.bind.c_str(), server.port());
    std::fflush(stdout);
    std::fprintf(stderr, "imuctl view: serving the attitude of domain %d (%s); open the URL above, Ctrl-C to stop\n",
                 o.dds.domain_id, names.attitude().c_str());

    install_stop_handlers();
    const auto start = std::chrono::steady_clock::now();
    auto last_sent = start - std::chrono::hours(1);
    auto last_attitude = start;
    bool stale_sent = false;
    const auto period = std::chrono::duration<double>(1.0 / o.rate_hz);
    while (!stop_requested()) {
      const auto now = std::chrono::steady_clock::now();
      if (o.duration_s > 0 && now - start > std::chrono::duration<double>(o.duration_s)) break;
      server.poll(10);
      // Only the newest attitude matters for drawing: drain and send the last one.
      std::string newest;
      while (const imu_fusion_msg_Attitude* a = attitude.take(std::chrono::milliseconds(0))) newest = attitude_json(*a);
      if (!newest.empty()) {
        last_attitude = now;
        stale_sent = false;
        if (now - last_sent >= period) {
          last_sent = now;
          server.broadcast("attitude", newest);
        }
      } else if (!stale_sent && now - last_attitude > std::chrono::seconds(2)) {
        stale_sent = true;
        server.broadcast("stale", "{}");
      }
      while (const imu_fusion_msg_Health* h = health.take(std::chrono::milliseconds(0))) {
        latest_health = health_json(*h);
        server.broadcast("health", latest_health);
      }
    }
    return kExitOk;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "imuctl view: %s\n", e.what());
    return kExitFailure;
  }
}

const RegisterCommand kView{
    "view", 80, [](CLI::App& app) -> CommandRunner {
      auto o = std::make_shared<ViewOptions>();
      CLI::App* sub =
          app.add_subcommand("view", "Live attitude page (3D board, horizon, heading, health) on 127.0.0.1");
      sub->add_option("--port,-p", o->port, "TCP port (0: any free port, printed on stdout)")
          ->check(CLI::Range(0, 65535))
          ->capture_default_str();
      sub->add_option("--bind", o->bind, "Address to listen on; loopback only (127.0.0.1, localhost)")
          ->capture_default_str();
      add_dds_target_options(sub, o->dds, "The daemon's config: DDS domain, topic prefix and dds.security");
      sub->add_option("--rate", o->rate_hz, "Attitude events per second at most")
          ->check(CLI::Range(1.0, 200.0))
          ->capture_default_str();
      sub->add_option("--duration", o->duration_s, "Stop after this many seconds (0: until Ctrl-C)")
          ->check(CLI::NonNegativeNumber);
      sub->footer(
          "Example:\n  imuctl view --config /etc/imu-fusion/imu-fusiond.yaml      then open http://127.0.0.1:8765/\n"
          "  ssh -L 8765:127.0.0.1:8765 vehicle   to watch a remote board from this machine\n"
          "Exit status: 0 stopped, 1 failure (port in use), 2 usage (non-loopback --bind), 78 bad --config.");
      return [o]() { return run_view(*o); };
    }};

}  // namespace
}  // namespace imu::tools
