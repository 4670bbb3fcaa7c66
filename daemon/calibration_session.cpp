#include "daemon/calibration_session.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "daemon/calibration_quality.hpp"
#include "daemon/realtime.hpp"

namespace imu::daemon {
namespace {

fusion::Vec3 vec3(const double (&v)[3]) { return {v[0], v[1], v[2]}; }

}  // namespace

const char* to_string(CalibrationKind kind) {
  switch (kind) {
    case CalibrationKind::gyro: return "gyro";
    case CalibrationKind::accel: return "accel";
    case CalibrationKind::mag: return "mag";
  }
  return "?";
}

std::optional<CalibrationKind> parse_calibration_kind(const std::string& text) {
  if (text == "gyro") return CalibrationKind::gyro;
  if (text == "accel") return CalibrationKind::accel;
  if (text == "mag") return CalibrationKind::mag;
  return std::nullopt;
}

const char* calibration_instructions(CalibrationKind kind) {
  switch (kind) {
    case CalibrationKind::gyro:
      return "Hold the board still: leave it untouched on a steady surface until the bar is full.";
    case CalibrationKind::accel:
      return "Rest the board still on each of its six faces (+x, -x, +y, -y, +z, -z up) for 2 s each, "
             "moving it in between.";
    case CalibrationKind::mag:
      return "Tumble the board slowly through every orientation (turn it about all three axes), away from "
             "steel and magnets.";
  }
  return "";
}

double default_calibration_duration_s(CalibrationKind kind) {
  switch (kind) {
    case CalibrationKind::gyro: return 10.0;
    case CalibrationKind::accel: return 120.0;
    case CalibrationKind::mag: return 120.0;
  }
  return 10.0;
}

struct CalibrationSession::PerSensor {
  CalibrationSessionOptions::Sensor sensor;
  std::unique_ptr<fusion::GyroBiasCalibrator> gyro;
  std::unique_ptr<fusion::AccelPoseCollector> accel;
  std::unique_ptr<fusion::MagCalibrationCollector> mag;
  std::uint64_t samples = 0;
};

CalibrationSession::CalibrationSession(CalibrationSessionOptions options) : options_(std::move(options)) {
  const double rate = options_.rate_hz > 0 ? options_.rate_hz : 100.0;
  for (const auto& s : options_.sensors) {
    auto p = std::make_unique<PerSensor>();
    p->sensor = s;
    switch (options_.kind) {
      case CalibrationKind::gyro: {
        fusion::GyroBiasParams params;
        // Still samples needed: half the collection time (at most 5 s), so a short run is
        // still judged and a disturbed half of a long one does not fail it.
        const double still_s = std::min(5.0, 0.5 * options_.duration_s);
        params.min_still_samples = static_cast<std::int64_t>(std::ceil(still_s * rate));
        p->gyro = std::make_unique<fusion::GyroBiasCalibrator>(params);
        break;
      }
      case CalibrationKind::accel: p->accel = std::make_unique<fusion::AccelPoseCollector>(); break;
      case CalibrationKind::mag: p->mag = std::make_unique<fusion::MagCalibrationCollector>(); break;
    }
    sensors_.push_back(std::move(p));
  }
  last_record_s_ = options_.start_s;
}

CalibrationSession::~CalibrationSession() { wait_for_fit(); }

void CalibrationSession::wait_for_fit() {
  std::thread worker;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    worker.swap(fit_thread_);
  }
  if (worker.joinable()) worker.join();
}

void CalibrationSession::add_sample_locked(PerSensor& p, const SensorCycleData& d) {
  if (d.state == SensorState::failed || d.state == SensorState::absent || d.state == SensorState::retrying) return;
  // The records carry raw samples: the fits estimate the raw-to-calibrated map directly,
  // whatever calibration is in force meanwhile.
  fusion::ImuSample raw;
  raw.t_s = d.t_s;
  raw.has_gyro = d.has_gyro;
  raw.has_accel = d.has_accel;
  raw.has_mag = d.has_mag;
  raw.gyro_radps = vec3(d.gyro_radps);
  raw.accel_mps2 = vec3(d.accel_mps2);
  raw.field_uT = vec3(d.field_uT);
  raw.temperature_degC = d.temperature_degC;
  switch (options_.kind) {
    case CalibrationKind::gyro:
      if (!raw.has_gyro) return;
      p.gyro->add(raw);
      break;
    case CalibrationKind::accel:
      if (!raw.has_accel) return;
      p.accel->add(raw);
      break;
    case CalibrationKind::mag:
      if (!raw.has_mag) return;
      p.mag->add(raw.field_uT);
      break;
  }
  ++p.samples;
}

void CalibrationSession::feed(const CycleRecord& record) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (state_ != State::collecting) return;
  if (record.t_s < options_.start_s + options_.settle_s) return;
  last_record_s_ = record.t_s;
  ++records_;
  for (auto& p : sensors_) {
    const int k = p->sensor.index;
    if (k < 0 || k >= record.sensor_count) continue;
    add_sample_locked(*p, record.sensors[static_cast<std::size_t>(k)]);
  }
  // Coverage checks cost O(samples kept); twice a second is enough to end promptly.
  const bool check = (records_ % 50) == 0 || record.t_s >= options_.start_s + options_.duration_s;
  if (check && collection_complete_locked(record.t_s)) finish_collection_locked();
}

void CalibrationSession::poll(double now_s) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (state_ != State::collecting) return;
  // Time is judged on the records' clock; without records for a second, on the caller's.
  if (now_s >= options_.start_s + options_.duration_s + 1.0) finish_collection_locked();
}

bool CalibrationSession::collection_complete_locked(double now_s) const {
  if (now_s >= options_.start_s + options_.duration_s) return true;
  switch (options_.kind) {
    case CalibrationKind::gyro: return false;  // the whole duration: more still samples, less noise
    case CalibrationKind::accel:
      for (const auto& p : sensors_) {
        fusion::AccelPoseCollector copy;
        copy.restore(p->accel->state());
        copy.finish();  // the pose being held counts once it is long enough
        if (copy.faces_missing() != 0) return false;
      }
      return !sensors_.empty();
    case CalibrationKind::mag:
      for (const auto& p : sensors_) {
        if (!p->mag->ready() || p->mag->coverage().fraction < options_.mag_target_coverage) return false;
      }
      return !sensors_.empty();
  }
  return false;
}

void CalibrationSession::finish_collection_locked() {
  state_ = State::fitting;
  end_s_ = last_record_s_;
  if (options_.kind == CalibrationKind::accel)
    for (auto& p : sensors_) p->accel->finish();
  // The collectors are not touched by feed() any more; the worker reads them without the lock.
  fit_thread_ = std::thread([this] {
    name_current_thread("imu-calib-fit");
    run_fits();
  });
}

void CalibrationSession::run_fits() {
  std::vector<SensorOutcome> outcomes;
  for (const auto& p : sensors_) {
    SensorOutcome o;
    o.index = p->sensor.index;
    o.name = p->sensor.name;
    o.calibration = p->sensor.in_force;
    o.quality["samples"] = p->samples;
    switch (options_.kind) {
      case CalibrationKind::gyro: {
        const fusion::GyroBiasEstimate e = p->gyro->estimate();
        o.quality.update(gyro_fit_quality(e));
        if (!e.ready) {
          char text[320];
          std::snprintf(text, sizeof text,
                        "not still long enough: %lld still gyro samples (%.0f %% of %lld), need %lld; leave the "
                        "board untouched on a steady surface",
                        static_cast<long long>(e.still_samples), 100.0 * e.still_fraction,
                        static_cast<long long>(e.total_samples),
                        static_cast<long long>(p->gyro->params().min_still_samples));
          o.message = text;
          break;
        }
        o.ok = true;
        o.calibration.gyro_bias_radps = e.bias_radps;
        o.quality["change_radps"] = json_vec(e.bias_radps - p->sensor.in_force.gyro_bias_radps);
        break;
      }
      case CalibrationKind::accel: {
        const fusion::AccelFitResult fit = fusion::fit_accel_calibration(p->accel->poses());
        o.quality.update(accel_fit_quality(fit));
        if (!fit.ok()) {
          o.message = fit.message;
          break;
        }
        o.ok = true;
        fit.apply_to(o.calibration);
        o.accel_residual_mps2 = fit.residual_mps2;
        break;
      }
      case CalibrationKind::mag: {
        const fusion::MagFitResult fit = p->mag->fit();
        o.quality.update(mag_fit_quality(fit));
        if (!fit.ok()) {
          o.message = fit.message;
          break;
        }
        o.ok = true;
        fit.apply_to(o.calibration);
        o.mag_residual_uT = fit.residual_uT;
        o.mag_coverage = fit.coverage.fraction;
        break;
      }
    }
    if (o.ok && !fusion::is_usable(o.calibration)) {
      o.ok = false;
      o.message = "the fit gave a correction that is not invertible; not applied";
    }
    outcomes.push_back(std::move(o));
  }
  std::lock_guard<std::mutex> lock(mutex_);
  outcomes_ = std::move(outcomes);
  if (state_ == State::fitting) state_ = State::done;
}

void CalibrationSession::cancel() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (state_ == State::collecting || state_ == State::fitting) state_ = State::cancelled;
}

CalibrationSession::State CalibrationSession::state() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return state_;
}

const char* CalibrationSession::state_name(State state) {
  switch (state) {
    case State::collecting: return "collecting";
    case State::fitting: return "fitting";
    case State::done: return "done";
    case State::cancelled: return "cancelled";
  }
  return "?";
}

CalibrationSensorProgress CalibrationSession::sensor_progress_locked(const PerSensor& p, double time_fraction) const {
  CalibrationSensorProgress s;
  s.index = p.sensor.index;
  s.name = p.sensor.name;
  s.samples = p.samples;
  switch (options_.kind) {
    case CalibrationKind::gyro: {
      const fusion::GyroBiasEstimate e = p.gyro->estimate();
      s.still_samples = e.still_samples;
      s.still_fraction = e.still_fraction;
      s.ready = e.ready;
      s.percent = 100.0 * time_fraction;
      break;
    }
    case CalibrationKind::accel: {
      fusion::AccelPoseCollector copy;
      copy.restore(p.accel->state());
      const bool holding = copy.holding_pose();
      copy.finish();
      const fusion::FaceMask seen = copy.faces_seen();
      std::vector<std::string> done;
      for (int f = 0; f < fusion::kAccelFaces; ++f)
        if ((seen & (1u << f)) != 0) done.push_back(fusion::face_name(f));
      s.percent = 100.0 * static_cast<double>(done.size()) / fusion::kAccelFaces;
      s.faces_done = std::move(done);
      s.faces_missing = split_list(fusion::describe_missing_faces(seen));
      s.holding_still = holding;
      s.poses = copy.poses().size();
      break;
    }
    case CalibrationKind::mag: {
      const fusion::CoverageReport c = p.mag->coverage();
      s.coverage = c.fraction;
      s.regions_hit = c.regions_hit;
      s.regions = fusion::kCoverageRegions;
      s.missing = split_list(fusion::describe_missing_regions(c));
      s.ready = p.mag->ready();
      s.percent = std::min(100.0, 100.0 * c.fraction / options_.mag_target_coverage);
      break;
    }
  }
  return s;
}

CalibrateProgressReply CalibrationSession::progress_report(double now_s) const {
  std::lock_guard<std::mutex> lock(mutex_);
  const double t =
      state_ == State::collecting ? std::max(last_record_s_, std::min(now_s, last_record_s_ + 1.0)) : end_s_;
  const double elapsed = std::max(0.0, t - options_.start_s);
  const double time_fraction = std::clamp(elapsed / options_.duration_s, 0.0, 1.0);
  CalibrateProgressReply reply;
  reply.percent = 100.0;
  for (const auto& p : sensors_) {
    reply.sensors.push_back(sensor_progress_locked(*p, time_fraction));
    reply.percent = std::min(reply.percent, reply.sensors.back().percent);
  }
  if (sensors_.empty()) reply.percent = 0.0;
  if (state_ != State::collecting) reply.percent = 100.0;
  reply.state = state_name(state_);
  reply.kind = to_string(options_.kind);
  reply.elapsed_s = elapsed;
  reply.duration_s = options_.duration_s;
  reply.time_left_s = std::max(0.0, options_.duration_s - elapsed);
  return reply;
}

nlohmann::json CalibrationSession::progress(double now_s) const {
  nlohmann::json j = progress_report(now_s);
  j.erase("session");  // the manager's numbering
  return j;
}

std::vector<CalibrationSession::SensorOutcome> CalibrationSession::outcomes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return outcomes_;
}

CalibrateResultReply CalibrationSession::result() const {
  std::lock_guard<std::mutex> lock(mutex_);
  CalibrateResultReply reply;
  bool all_ok = !outcomes_.empty();
  for (const SensorOutcome& o : outcomes_) {
    all_ok = all_ok && o.ok;
    CalibrationSensorResult s{o.index, o.name, o.ok, o.quality, std::nullopt};
    if (!o.ok) s.error = o.message;
    reply.sensors.push_back(std::move(s));
  }
  reply.state = state_name(state_);
  reply.kind = to_string(options_.kind);
  reply.ok = state_ == State::done && all_ok;
  reply.applied = applied_.load();
  return reply;
}

nlohmann::json CalibrationSession::result_json() const {
  nlohmann::json j = result();
  j.erase("session");
  return j;
}

}  // namespace imu::daemon
