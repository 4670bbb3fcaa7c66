#include "daemon/control_schema.hpp"

#include <cmath>

namespace imu::daemon {
namespace {

// The field lists below are macro calls without separators, which clang-format does not lay
// out stably: it leaves them as written.
// clang-format off
// One key per member, named as the member: the writer and the reader list the same fields.
#define IMU_PUT(field) j[#field] = r.field;
#define IMU_GET(field) j.at(#field).get_to(r.field);

template <typename T>
void put_if(nlohmann::json& j, const char* key, const std::optional<T>& value) {
  if (value) j[key] = *value;
}
template <typename T>
void get_if(const nlohmann::json& j, const char* key, std::optional<T>& value) {
  const auto it = j.find(key);
  value = it == j.end() ? std::nullopt : std::optional<T>(it->template get<T>());
}

// Above any board's sensor count: larger indices are kept out of range (-1), not narrowed.
constexpr std::uint64_t kMaxSensorIndex = 1000;

// A request's optional number: absent, or a finite number.
std::optional<double> request_number(const nlohmann::json& j, const char* key) {
  const auto it = j.find(key);
  if (it == j.end()) return std::nullopt;
  if (!it->is_number() || !std::isfinite(it->get<double>()))
    throw ControlFailure{"bad_request", std::string("'") + key + "' must be a number, not " + it->dump()};
  return it->get<double>();
}

std::string request_string(const nlohmann::json& j, const char* key, const std::string& refusal) {
  const auto it = j.find(key);
  if (it == j.end()) return {};
  if (!it->is_string()) throw ControlFailure{"bad_request", refusal + ", not " + it->dump()};
  return it->get<std::string>();
}

}  // namespace

std::string json_type_error_text(const nlohmann::json::exception& e) {
  std::string text = e.what();
  const auto prefix_end = text.find("] ");
  if (text.rfind("[json.exception.", 0) == 0 && prefix_end != std::string::npos) text.erase(0, prefix_end + 2);
  return "a field of the request has the wrong type: " + text;
}

double request_number_in(const std::optional<double>& value, const char* key, double fallback, double lo, double hi) {
  if (!value) return fallback;
  if (*value < lo || *value > hi)
    throw ControlFailure{"bad_request", std::string("'") + key + "' must be a number in [" + std::to_string(lo) + ", " +
                                            std::to_string(hi) + "]"};
  return *value;
}

void to_json(nlohmann::json& j, const ControlErrorBody& r) { IMU_PUT(code) IMU_PUT(message) }
void from_json(const nlohmann::json& j, ControlErrorBody& r) { IMU_GET(code) IMU_GET(message) }
void to_json(nlohmann::json& j, const VersionReply& r) { IMU_PUT(version) IMU_PUT(protocol) }
void from_json(const nlohmann::json& j, VersionReply& r) { IMU_GET(version) IMU_GET(protocol) }
void to_json(nlohmann::json& j, const ResetFilterReply& r) { IMU_PUT(reset) }
void from_json(const nlohmann::json& j, ResetFilterReply& r) { IMU_GET(reset) }

void to_json(nlohmann::json& j, const ReloadReply& r) {
  IMU_PUT(reloaded) IMU_PUT(file) if (r.reloaded) { IMU_PUT(applied) IMU_PUT(needs_restart) }
  else if (!r.error.empty()) {
    IMU_PUT(error)
  }
}
void from_json(const nlohmann::json& j, ReloadReply& r) {
  IMU_GET(reloaded) IMU_GET(file) r.applied = j.value("applied", std::vector<std::string>{});
  r.needs_restart = j.value("needs_restart", std::vector<std::string>{});
  r.error = j.value("error", std::string());
}

void to_json(nlohmann::json& j, const CalibrateRequest& r) {
  j = nlohmann::json{{"action", r.action}};
  if (r.action != "start") return;  // the others take no arguments
  j["kind"] = r.kind;
  if (r.all_sensors) {
    j["sensor"] = "all";
  } else {
    j["sensor"] = r.sensor;
  }
  put_if(j, "duration_s", r.duration_s);
}
void from_json(const nlohmann::json& j, CalibrateRequest& r) {
  const auto action = j.find("action");
  if (action == j.end() || !action->is_string())
    throw ControlFailure{"bad_request", "'action' (string) must be one of start, progress, cancel, result, apply"};
  r.action = action->get<std::string>();
  r.kind = request_string(j, "kind", "'kind' must be gyro, accel or mag");
  const auto sensor = j.find("sensor");
  r.all_sensors = sensor == j.end() || (sensor->is_string() && *sensor == "all");
  r.sensor = -1;
  if (!r.all_sensors) {
    if (!sensor->is_number_integer())
      throw ControlFailure{"bad_request", "'sensor' must be \"all\" or an integer sensor index, not " + sensor->dump()};
    // Read at full width: an index beyond int is out of range, never wrapped into it.
    const bool in_range = sensor->is_number_unsigned() ? sensor->get<std::uint64_t>() <= kMaxSensorIndex
                                                       : sensor->get<std::int64_t>() >= 0 &&
                                                             sensor->get<std::int64_t>() <= std::int64_t{kMaxSensorIndex};
    if (in_range) r.sensor = static_cast<int>(sensor->get<std::int64_t>());
  }
  r.duration_s = request_number(j, "duration_s");
}

void to_json(nlohmann::json& j, const CalibrateStartReply& r) {
  IMU_PUT(session) IMU_PUT(kind) IMU_PUT(sensors) IMU_PUT(duration_s) IMU_PUT(instructions)
}
void from_json(const nlohmann::json& j, CalibrateStartReply& r) {
  IMU_GET(session) IMU_GET(kind) IMU_GET(sensors) IMU_GET(duration_s) IMU_GET(instructions)
}
void to_json(nlohmann::json& j, const CalibrateCancelReply& r) { IMU_PUT(session) IMU_PUT(cancelled) IMU_PUT(state) }
void from_json(const nlohmann::json& j, CalibrateCancelReply& r) { IMU_GET(session) IMU_GET(cancelled) IMU_GET(state) }
void to_json(nlohmann::json& j, const CalibrateSkipped& r) { IMU_PUT(name) IMU_PUT(error) }
void from_json(const nlohmann::json& j, CalibrateSkipped& r) { IMU_GET(name) IMU_GET(error) }
void to_json(nlohmann::json& j, const CalibrateApplyReply& r) {
  IMU_PUT(applied) IMU_PUT(skipped) IMU_PUT(file) IMU_PUT(session)
}
void from_json(const nlohmann::json& j, CalibrateApplyReply& r) {
  IMU_GET(applied) IMU_GET(skipped) IMU_GET(file) IMU_GET(session)
}

#define IMU_PROGRESS_OPTIONAL(X) \
  X(still_samples)               \
  X(still_fraction)              \
  X(ready) X(faces_done) X(faces_missing) X(holding_still) X(poses) X(coverage) X(regions_hit) X(regions) X(missing)
#define IMU_PUT_IF(field) put_if(j, #field, r.field);
#define IMU_GET_IF(field) get_if(j, #field, r.field);

void to_json(nlohmann::json& j, const CalibrationSensorProgress& r) {
  IMU_PUT(index) IMU_PUT(name) IMU_PUT(samples) IMU_PUT(percent) IMU_PROGRESS_OPTIONAL(IMU_PUT_IF)
}
void from_json(const nlohmann::json& j, CalibrationSensorProgress& r) {
  IMU_GET(index) IMU_GET(name) IMU_GET(samples) IMU_GET(percent) IMU_PROGRESS_OPTIONAL(IMU_GET_IF)
}
void to_json(nlohmann::json& j, const CalibrateProgressReply& r) {
  IMU_PUT(state)
  IMU_PUT(kind)
  IMU_PUT(elapsed_s) IMU_PUT(duration_s) IMU_PUT(time_left_s) IMU_PUT(percent) IMU_PUT(sensors) IMU_PUT(session)
}
void from_json(const nlohmann::json& j, CalibrateProgressReply& r) {
  IMU_GET(state)
  IMU_GET(kind)
  IMU_GET(elapsed_s) IMU_GET(duration_s) IMU_GET(time_left_s) IMU_GET(percent) IMU_GET(sensors) IMU_GET(session)
}
void to_json(nlohmann::json& j, const CalibrationSensorResult& r) {
  IMU_PUT(index) IMU_PUT(name) IMU_PUT(ok) IMU_PUT(quality) IMU_PUT_IF(error)
}
void from_json(const nlohmann::json& j, CalibrationSensorResult& r) {
  IMU_GET(index) IMU_GET(name) IMU_GET(ok) IMU_GET(quality) IMU_GET_IF(error)
}
void to_json(nlohmann::json& j, const CalibrateResultReply& r) {
  IMU_PUT(state) IMU_PUT(kind) IMU_PUT(ok) IMU_PUT(applied) IMU_PUT(sensors) IMU_PUT(session)
}
void from_json(const nlohmann::json& j, CalibrateResultReply& r) {
  IMU_GET(state) IMU_GET(kind) IMU_GET(ok) IMU_GET(applied) IMU_GET(sensors) IMU_GET(session)
}

void to_json(nlohmann::json& j, const SimMotionRequest& r) {
  j = nlohmann::json{{"motion", r.motion}};
  put_if(j, "ramp_s", r.ramp_s);
  put_if(j, "tumble_period_s", r.tumble_period_s);
  put_if(j, "max_rate_dps", r.max_rate_dps);
  put_if(j, "hold_s", r.hold_s);
}
void from_json(const nlohmann::json& j, SimMotionRequest& r) {
  r.motion = request_string(j, "motion", "'motion' must be rest, tumble, rotation or faces");
  r.ramp_s = request_number(j, "ramp_s");
  r.tumble_period_s = request_number(j, "tumble_period_s");
  r.max_rate_dps = request_number(j, "max_rate_dps");
  r.hold_s = request_number(j, "hold_s");
}
void to_json(nlohmann::json& j, const SimMotionReply& r) {
  j = nlohmann::json{{"motion", r.motion}};
  put_if(j, "tumble_period_s", r.tumble_period_s);
  put_if(j, "max_rate_dps", r.max_rate_dps);
  put_if(j, "duration_s", r.duration_s);
  put_if(j, "hold_s", r.hold_s);
}
void from_json(const nlohmann::json& j, SimMotionReply& r) {
  IMU_GET(motion)
  get_if(j, "tumble_period_s", r.tumble_period_s);
  get_if(j, "max_rate_dps", r.max_rate_dps);
  get_if(j, "duration_s", r.duration_s);
  get_if(j, "hold_s", r.hold_s);
}

#define IMU_SENSOR_FIELDS(X)                                                                                           \
  X(name)                                                                                                              \
  X(state)                                                                                                             \
  X(mux_channel) X(address) X(samples) X(read_errors) X(rejections) X(mag_overflows) X(last_errno) X(temperature_degC) \
      X(gyro_bias_dps) X(fused_share) X(calibration) X(chip) X(who_am_i) X(chip_warning) X(magnetometer) X(magnetometer_wia)
#define IMU_FILTER_FIELDS(X)                                                                                        \
  X(initialised)                                                                                                    \
  X(q_world_from_board)                                                                                             \
  X(yaw_deg) X(pitch_deg) X(roll_deg) X(gyro_bias_dps) X(flags) X(flags_text) X(reset_counter) X(sensors_used_mask) \
      X(world_frame) X(motion_model) X(motion_followed) X(motion_switches) X(motion_resets) X(accel_recoveries) \
      X(field_offset_uT)
#define IMU_LOOP_FIELDS(X)                                                                                     \
  X(target_rate_hz)                                                                                            \
  X(rate_hz)                                                                                                   \
  X(cycles) X(overruns) X(queue_drops) X(publisher_wakeups) X(jitter_p50_us) X(jitter_p99_us) X(jitter_max_us) \
      X(bus_time_us) X(bus_model_us) X(bus_budget_us) X(bus_headroom_us) X(realtime) X(memory_locked)
#define IMU_FAULTS_FIELDS(X) \
  X(sensor_failures)         \
  X(sensor_retries) X(sensor_recoveries) X(sensor_resumes) X(mux_hangs) X(mux_resets) X(mux_reset_failures)
#define IMU_BUS_FIELDS(X) \
  X(bus_faults) X(checks) X(stuck) X(mux_resets) X(isolations) X(releases) X(held) X(reopens) X(budget_skips) \
      X(zero_bursts) X(mux_mismatches) X(isolated_channels) X(held_now)
#define IMU_SUBSCRIBERS_FIELDS(X) X(imu) X(attitude) X(mag) X(raw) X(health) X(calibration)
#define IMU_DDS_FIELDS(X) X(domain_id) X(topic_prefix) X(subscribers)
#define IMU_CALIBRATION_FIELDS(X) X(state) X(ok) X(message) X(file)
#define IMU_STATUS_FIELDS(X) \
  X(version) X(state) X(uptime_s) X(board) X(sensors) X(filter) X(loop) X(faults) X(bus) X(dds) X(calibration)

#define IMU_SCHEMA(Type, FIELDS)                                     \
  void to_json(nlohmann::json& j, const Type& r) { FIELDS(IMU_PUT) } \
  void from_json(const nlohmann::json& j, Type& r) { FIELDS(IMU_GET) }

IMU_SCHEMA(StatusReport::Sensor, IMU_SENSOR_FIELDS)
IMU_SCHEMA(StatusReport::Filter, IMU_FILTER_FIELDS)
IMU_SCHEMA(StatusReport::Loop, IMU_LOOP_FIELDS)
IMU_SCHEMA(StatusReport::Faults, IMU_FAULTS_FIELDS)
IMU_SCHEMA(StatusReport::Bus, IMU_BUS_FIELDS)
IMU_SCHEMA(StatusReport::Subscribers, IMU_SUBSCRIBERS_FIELDS)
IMU_SCHEMA(StatusReport::Dds, IMU_DDS_FIELDS)
IMU_SCHEMA(StatusReport::Calibration, IMU_CALIBRATION_FIELDS)
IMU_SCHEMA(StatusReport, IMU_STATUS_FIELDS)

// clang-format on

}  // namespace imu::daemon
