// One guided calibration run inside the daemon (control request `calibrate`): collects the
// samples the fit needs from the cycle records the publisher thread already takes off the
// sampler's queue, reports progress (sample count, time left, orientation coverage), runs the
// fit on a worker thread of its own once collection ends, and hands the new calibrations to
// the service, which applies them through the sampler's command queue and persists them.
//
// Threads: feed() runs on the publisher thread and only adds samples to the fusion library's
// allocation-free collectors; progress()/result()/cancel() run on the control thread. The two
// share `mutex_`, which the sampling thread never sees. The fits (the magnetometer's takes tens
// of milliseconds) run on the session's worker thread, so neither publishing nor the control
// socket waits for them.
//
// The records carry samples corrected by the calibration in force (sensor axes). The session
// undoes that correction with the calibration in force when it started, so every fit works on
// raw samples and its result has the contract's meaning (m_cal = soft_iron (m_raw - hard_iron)).
#pragma once

#include <atomic>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/control_schema.hpp"
#include "daemon/cycle_record.hpp"
#include "fusion/accel_calibration.hpp"
#include "fusion/gyro_bias_calibration.hpp"
#include "fusion/mag_calibration.hpp"
#include "fusion/sensor_calibration.hpp"

namespace imu::daemon {

enum class CalibrationKind { gyro, accel, mag };
const char* to_string(CalibrationKind kind);
std::optional<CalibrationKind> parse_calibration_kind(const std::string& text);
// What the operator has to do, in one sentence.
const char* calibration_instructions(CalibrationKind kind);
// Collection time limit when the request names none.
double default_calibration_duration_s(CalibrationKind kind);

struct CalibrationSessionOptions {
  CalibrationKind kind = CalibrationKind::gyro;
  struct Sensor {
    int index = 0;
    std::string name;
    fusion::SensorCalibration in_force;  // the calibration the daemon applies now (kept on cancel)
  };
  std::vector<Sensor> sensors;
  double duration_s = 10.0;  // collection ends after this at the latest
  double rate_hz = 100.0;
  double start_s = 0.0;  // monotonic time of the start
  // Records older than start_s + settle_s are ignored: a calibration applied just before the
  // start reaches the sampler at its next cycle, and the queue may still hold older records.
  double settle_s = 0.1;
  // mag: collection ends early once every sensor's fit is ready and covers this share of the
  // sphere's regions; accel: once every sensor has been held still on all six faces.
  double mag_target_coverage = 0.9;
};

class CalibrationSession {
 public:
  enum class State { collecting, fitting, done, cancelled };

  // Per sensor, what the fit gave: `calibration` is the one in force with this kind's terms
  // replaced; quality figures for the store and the operator.
  struct SensorOutcome {
    int index = 0;
    std::string name;
    bool ok = false;
    std::string message;  // why not, naming what is missing
    fusion::SensorCalibration calibration;
    double mag_residual_uT = 0.0;
    double mag_coverage = 0.0;
    double accel_residual_mps2 = 0.0;
    nlohmann::json quality = nlohmann::json::object();
  };

  explicit CalibrationSession(CalibrationSessionOptions options);
  ~CalibrationSession();  // waits for a running fit
  CalibrationSession(const CalibrationSession&) = delete;
  CalibrationSession& operator=(const CalibrationSession&) = delete;

  // Publisher thread, once per record. Ends collection when time is up or coverage is complete.
  void feed(const CycleRecord& record);
  // Ends collection when time is up even if no record arrives (a stalled sampler).
  void poll(double now_s);
  void cancel();

  State state() const;
  CalibrationKind kind() const { return options_.kind; }
  CalibrateProgressReply progress_report(double now_s) const;
  nlohmann::json progress(double now_s) const;  // progress_report() without the session number
  // The outcome per sensor (state done only); `all_ok` when every sensor's fit succeeded.
  std::vector<SensorOutcome> outcomes() const;
  CalibrateResultReply result() const;
  nlohmann::json result_json() const;  // result() without the session number
  bool applied() const { return applied_; }
  void mark_applied() { applied_ = true; }
  // Blocks until a started fit has finished (tests).
  void wait_for_fit();

 private:
  struct PerSensor;
  void add_sample_locked(PerSensor& sensor, const SensorCycleData& data);
  CalibrationSensorProgress sensor_progress_locked(const PerSensor& sensor, double time_fraction) const;
  bool collection_complete_locked(double now_s) const;
  void finish_collection_locked();
  void run_fits();
  static const char* state_name(State state);

  CalibrationSessionOptions options_;
  mutable std::mutex mutex_;
  State state_ = State::collecting;
  std::vector<std::unique_ptr<PerSensor>> sensors_;
  std::vector<SensorOutcome> outcomes_;
  double last_record_s_ = 0.0;
  double end_s_ = 0.0;  // when collection ended
  std::uint64_t records_ = 0;
  std::thread fit_thread_;
  std::atomic<bool> applied_{false};
};

}  // namespace imu::daemon
