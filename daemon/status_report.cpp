#include "daemon/status_report.hpp"

#include <chrono>
#include <cstdio>
#include <utility>

#include "ImuFusion.h"
#include "fusion/rotation.hpp"

namespace imu::daemon {
namespace {

// The record's plain triples as the report's arrays.
std::array<double, 3> triple(const double (&v)[3]) { return {v[0], v[1], v[2]}; }

std::array<double, 3> degrees(const double (&radians)[3]) {
  return {fusion::rad_to_deg(radians[0]), fusion::rad_to_deg(radians[1]), fusion::rad_to_deg(radians[2])};
}

std::string hex_byte(std::uint8_t value) {
  char text[8];
  std::snprintf(text, sizeof text, "0x%02x", value);
  return text;
}

void fill_chip(StatusReport::Sensor& out, const SensorChipReport& chip) {
  out.chip = hal::to_string(chip.chip);
  out.who_am_i = chip.who_am_i != 0 ? hex_byte(chip.who_am_i) : "";
  const char* warning = hal::variant_warning(chip.chip);
  out.chip_warning = warning != nullptr ? warning : "";
  out.magnetometer = chip.initialised ? magnetometer_status_name(chip.magnetometer) : "unknown";
  out.magnetometer_wia =
      chip.initialised && chip.magnetometer == hal::MagnetometerState::wrong_id ? hex_byte(chip.magnetometer_wia) : "";
}

std::vector<StatusReport::Sensor> sensor_reports(const StatusSources& in) {
  std::vector<StatusReport::Sensor> sensors;
  for (std::size_t k = 0; k < in.config.board.sensors.size(); ++k) {
    const SensorConfig& s = in.config.board.sensors[k];
    const SensorCycleData& d = in.published.latest.sensors[k];
    StatusReport::Sensor out;
    out.name = s.name;
    out.state = in.published.have_latest ? to_string(d.state) : "starting";
    out.mux_channel = s.mux_channel;
    out.address = s.address;
    out.samples = d.samples;
    out.read_errors = d.read_errors;
    out.rejections = d.rejections;
    out.mag_overflows = d.mag_overflows;
    out.last_errno = d.last_errno;
    out.temperature_degC = d.temperature_degC;
    out.gyro_bias_dps = degrees(d.gyro_bias_radps);
    out.fused_share = triple(d.fused_share);
    out.calibration = k < in.sensor_calibrations.size() ? in.sensor_calibrations[k] : "identity";
    if (k < in.events.chips.size()) fill_chip(out, in.events.chips[k]);
    sensors.push_back(std::move(out));
  }
  return sensors;
}

StatusReport::Filter filter_report(const Config& config, const CycleRecord& r) {
  StatusReport::Filter f;
  const fusion::YawPitchRoll ypr = fusion::yaw_pitch_roll_from(
      fusion::Quat(r.q_world_from_board[0], r.q_world_from_board[1], r.q_world_from_board[2], r.q_world_from_board[3]));
  f.initialised = r.initialised;
  f.q_world_from_board = {r.q_world_from_board[0], r.q_world_from_board[1], r.q_world_from_board[2],
                          r.q_world_from_board[3]};
  f.yaw_deg = fusion::rad_to_deg(ypr.yaw_rad);
  f.pitch_deg = fusion::rad_to_deg(ypr.pitch_rad);
  f.roll_deg = fusion::rad_to_deg(ypr.roll_rad);
  f.gyro_bias_dps = degrees(r.gyro_bias_radps);
  f.flags = r.flags;
  f.flags_text = attitude_flags_text(r.flags);
  f.reset_counter = r.reset_counter;
  f.sensors_used_mask = r.sensors_used_mask;
  f.world_frame = world_frame_name(config.fusion.world_frame);
  f.motion_model = motion_model_name(config.fusion.motion_model);
  f.motion_followed = r.motion_bounded ? "bounded" : "free";
  f.motion_switches = r.motion_switches;
  f.motion_resets = r.motion_resets;
  f.accel_recoveries = r.accel_recoveries;
  f.field_offset_uT = triple(r.field_offset_uT);
  return f;
}

StatusReport::Loop loop_report(const StatusSources& in) {
  const CycleRecord& r = in.published.latest;
  StatusReport::Loop l;
  l.target_rate_hz = in.config.fusion.rate_hz;
  l.rate_hz = in.published.rate_hz;
  l.cycles = r.loop.cycles;
  l.overruns = r.loop.overruns;
  l.queue_drops = r.loop.queue_drops;
  l.publisher_wakeups = in.publisher_wakeups;
  l.jitter_p50_us = in.published.jitter_p50_us;
  l.jitter_p99_us = in.published.jitter_p99_us;
  l.jitter_max_us = in.published.jitter_max_us;
  l.bus_time_us = in.published.bus_time_us;
  const hal::CycleBudget budget = bus_cycle_budget(in.config);
  l.bus_model_us = budget.bus_time_s * 1e6;
  l.bus_budget_us = budget.allowed_time_s * 1e6;
  l.bus_headroom_us = l.bus_budget_us - l.bus_time_us;
  l.realtime = in.realtime;
  l.memory_locked = in.memory_locked;
  return l;
}

StatusReport::Faults faults_report(const SamplerEvents& e) {
  StatusReport::Faults f;
  f.sensor_failures = e.sensor_failures;
  f.sensor_retries = e.sensor_retries;
  f.sensor_recoveries = e.sensor_recoveries;
  f.sensor_resumes = e.sensor_resumes;
  f.mux_hangs = e.mux_hangs;
  f.mux_resets = e.mux_resets;
  f.mux_reset_failures = e.mux_reset_failures;
  return f;
}

StatusReport::Bus bus_report(const SamplerEvents& e) {
  StatusReport::Bus b;
  static_cast<hal::BusRecoveryCounters&>(b) = e.bus_recovery;
  for (int channel = 0; channel < 8; ++channel)
    if ((e.isolated_channels >> channel) & 1U) b.isolated_channels.push_back(channel);
  b.held_now = e.bus_held;
  return b;
}

}  // namespace

const char* magnetometer_status_name(hal::MagnetometerState state) {
  switch (state) {
    case hal::MagnetometerState::off: return "off";
    case hal::MagnetometerState::active: return "ok";
    case hal::MagnetometerState::not_in_chip: return "not_in_chip";
    case hal::MagnetometerState::absent: return "absent";
    case hal::MagnetometerState::wrong_id: return "wrong_id";
    case hal::MagnetometerState::bad_fuse_rom: return "bad_fuse_rom";
    case hal::MagnetometerState::failed: return "failed";
  }
  return "failed";
}

std::string attitude_flags_text(std::uint32_t flags) {
  std::string out;
  const std::pair<std::uint32_t, const char*> names[] = {
      {imu_fusion_msg_ATTITUDE_INITIALISED, "initialised"},       {imu_fusion_msg_ATTITUDE_AT_REST, "at_rest"},
      {imu_fusion_msg_ATTITUDE_MAG_DISTURBED, "mag_disturbed"},   {imu_fusion_msg_ATTITUDE_MAG_UNUSED, "mag_unused"},
      {imu_fusion_msg_ATTITUDE_ACCEL_REJECTED, "accel_rejected"}, {imu_fusion_msg_ATTITUDE_DEGRADED, "degraded"},
      {imu_fusion_msg_ATTITUDE_BIAS_BOUNDED, "bias_bounded"},     {imu_fusion_msg_ATTITUDE_COASTING, "coasting"}};
  for (const auto& [bit, name] : names) {
    if ((flags & bit) == 0) continue;
    if (!out.empty()) out += ',';
    out += name;
  }
  return out;
}

StatusReport make_status_report(const StatusSources& in) {
  const CycleRecord& r = in.published.latest;
  StatusReport report;
  report.version = IMU_VERSION;
  report.state =
      !in.published.have_latest ? "starting" : ((r.flags & imu_fusion_msg_ATTITUDE_DEGRADED) ? "degraded" : "running");
  report.uptime_s = in.uptime_s;
  report.board = in.config.board.kind == BoardKind::simulated ? "simulated" : in.config.board.i2c_device;
  report.sensors = sensor_reports(in);
  report.filter = filter_report(in.config, r);
  report.loop = loop_report(in);
  report.faults = faults_report(in.events);
  report.bus = bus_report(in.events);
  report.dds.domain_id = in.config.dds.domain_id;
  report.dds.topic_prefix = in.config.dds.topic_prefix;
  report.dds.subscribers = in.published.subscribers;
  report.calibration = in.calibration;
  return report;
}

}  // namespace imu::daemon
