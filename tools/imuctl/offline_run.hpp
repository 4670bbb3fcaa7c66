// The offline forms of the daemon's pipeline, shared by `imuctl replay`, `imuctl simulate`,
// the simulated-accuracy benchmark and the tools tests (header-only: imuctl, the benchmarks
// and the tests are separate executables that all link imu_daemon_core).
//
// SimulatedDaemonRun is the daemon's sampling path with the wall clock replaced by a
// ManualClock: the register-level SimulatedBoard (hal/sim) behind the config's mux, read by
// the real drivers through hal::ImuArrayReader, handed by the real daemon::Sampler (failure
// counting, retries, re-initialisation) to the BoardEstimator built by
// daemon::estimator_params_from_config. Quantisation, DLPF, the magnetometer's own rate and
// every sim.faults entry are therefore exactly as in imu-fusiond on a simulated board; only
// time is stepped by a period per cycle instead of being waited for.
//
// The estimate's CSV columns (estimate_columns()) are written by replay and by simulate
// alike, so the two outputs can be compared row by row.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "ImuFusion.h"
#include "daemon/accounting_bus.hpp"
#include "daemon/config.hpp"
#include "daemon/cycle_record.hpp"
#include "daemon/sampler.hpp"
#include "daemon/sim_config.hpp"
#include "daemon/service.hpp"
#include "fusion/board_estimator.hpp"
#include "fusion/rotation.hpp"
#include "hal/clock.hpp"
#include "hal/imu_array_reader.hpp"
#include "hal/sim/board_physics.hpp"
#include "hal/sim/simulated_board.hpp"
#include "hal/sleeper.hpp"
#include "hal/tca9548a.hpp"

namespace imu::tools {

// ---- Estimate output columns -------------------------------------------------------------

// After t,qw,qx,qy,qz: the same attitude as yaw/pitch/roll (R = Rz·Ry·Rx, degrees, of
// q_world_from_board in the configured world frame), the status flags with the bits of the
// DDS Attitude message (imu_fusion_msg_ATTITUDE_*: 1 initialised, 2 at rest, 4 magnetic
// disturbance, 8 magnetometer unused, 16 accelerometer rejected, 32 degraded = a configured
// sensor's gyro not fused), the reset counter, the common gyro bias (board axes) and the mask
// of sensors whose gyro was fused.
inline std::vector<std::string> estimate_columns() {
  return {"yaw_deg",          "pitch_deg",        "roll_deg",         "flags",        "reset_counter",
          "gyro_bias_x_radps", "gyro_bias_y_radps", "gyro_bias_z_radps", "sensors_used"};
}
inline constexpr std::size_t kEstimateColumnCount = 9;

inline std::uint32_t estimate_flags(const fusion::AttitudeEstimate& e, const fusion::BoardSample& b,
                                    int sensor_count) {
  return daemon::attitude_flags(e, b, sensor_count);
}

inline std::array<double, kEstimateColumnCount> estimate_extras(const fusion::AttitudeEstimate& e,
                                                               const fusion::BoardSample& b, int sensor_count) {
  const fusion::YawPitchRoll ypr = fusion::yaw_pitch_roll_from(e.q_world_from_board);
  return {fusion::rad_to_deg(ypr.yaw_rad),
          fusion::rad_to_deg(ypr.pitch_rad),
          fusion::rad_to_deg(ypr.roll_rad),
          static_cast<double>(estimate_flags(e, b, sensor_count)),
          static_cast<double>(e.reset_counter),
          e.gyro_bias_radps.x(),
          e.gyro_bias_radps.y(),
          e.gyro_bias_radps.z(),
          static_cast<double>(b.gyro_sensor_mask)};
}

// ---- The simulated daemon ------------------------------------------------------------------

class SimulatedDaemonRun {
 public:
  // `config.sim.params` (motion, seed, errors, faults) defines the run; board.kind is not
  // looked at (this is always the simulated board). No calibration is loaded: the estimator
  // starts with identity calibrations, like a daemon without a calibration store, until
  // set_calibration() is called. `tune`, when given, may change the estimator's parameters
  // after they are derived from the config (experiments in the benchmarks). Throws
  // std::runtime_error when the board cannot be built.
  explicit SimulatedDaemonRun(const daemon::Config& config,
                              const std::function<void(fusion::BoardEstimatorParams&)>& tune = {})
      : config_(config),
        physics_(daemon::simulation_params(config_)),
        sleeper_(clock_) {
    const daemon::BoardConfig& board = config_.board;
    std::vector<hal::ArraySensorConfig> sensors = daemon::array_sensor_configs(config_);
    board_ = daemon::make_simulated_board(config_, physics_, clock_);  // as the daemon builds it
    bus_ = std::make_unique<daemon::AccountingBus>(board_->bus(), static_cast<double>(board.bus_speed_hz));
    // The mux RESET line is wired as in the daemon, so a mux_hang fault recovers the same way.
    if (board.mux.enabled)
      mux_ = std::make_unique<hal::Tca9548a>(*bus_, static_cast<std::uint16_t>(board.mux.address),
                                             &board_->mux_reset_line());
    reader_ = std::make_unique<hal::ImuArrayReader>(*bus_, mux_.get(), std::move(sensors));
    init_results_ = reader_->initialise(sleeper_);  // advances the manual clock by the chips' waits
    fusion::BoardEstimatorParams estimator_params = daemon::estimator_params_from_config(config_);
    if (tune) tune(estimator_params);
    estimator_ = std::make_unique<fusion::BoardEstimator>(estimator_params);
    daemon::SamplerOptions so;
    so.rate_hz = config_.fusion.rate_hz;
    so.error_limit = config_.fusion.fault_detection.error_limit;
    so.retry_period_s = config_.fusion.fault_detection.retry_period_s;
    sampler_ = std::make_unique<daemon::Sampler>(*reader_, *bus_, *estimator_, clock_, sleeper_, so);
    period_s_ = 1.0 / config_.fusion.rate_hz;
  }

  // Advances the clock by one period and runs one daemon cycle. The returned record holds the
  // estimate and, per sensor, the sample as read (in the sensor's axes, with the estimator's
  // calibration applied: the raw reading while the calibration is identity).
  const daemon::CycleRecord& step() {
    clock_.advance(period_s_);
    cycle_start_s_ = clock_.now_s();
    sampler_->run_cycles_for_test(1);
    daemon::CycleRecord r;
    while (sampler_->records().try_pop(r)) record_ = r;  // exactly one per cycle
    return record_;
  }

  // The samples of the last cycle as the estimator received them (absent ones with has_*
  // false), rebuilt from the record (sensor axes, time = the cycle's read time).
  std::array<fusion::ImuSample, fusion::kMaxSensors> last_samples() const {
    std::array<fusion::ImuSample, fusion::kMaxSensors> out{};
    for (int k = 0; k < record_.sensor_count; ++k) {
      const daemon::SensorCycleData& s = record_.sensors[static_cast<std::size_t>(k)];
      fusion::ImuSample& o = out[static_cast<std::size_t>(k)];
      o.t_s = cycle_start_s_;
      o.has_gyro = s.has_gyro;
      o.has_accel = s.has_accel;
      o.has_mag = s.has_mag;
      o.gyro_radps = fusion::Vec3(s.gyro_radps[0], s.gyro_radps[1], s.gyro_radps[2]);
      o.accel_mps2 = fusion::Vec3(s.accel_mps2[0], s.accel_mps2[1], s.accel_mps2[2]);
      o.field_uT = fusion::Vec3(s.field_uT[0], s.field_uT[1], s.field_uT[2]);
    }
    return out;
  }

  // When the last cycle read the sensors (= every sample's t_s), seconds of simulation time.
  double cycle_time_s() const { return cycle_start_s_; }
  hal::sim::BoardTruth truth_now() const { return physics_.truth(cycle_start_s_ - board_->epoch_s()); }

  const daemon::CycleRecord& record() const { return record_; }
  fusion::BoardEstimator& estimator() { return *estimator_; }
  hal::sim::BoardPhysics& physics() { return physics_; }
  hal::sim::SimulatedBoard& board() { return *board_; }
  hal::ImuArrayReader& reader() { return *reader_; }
  const std::vector<hal::SensorInitResult>& init_results() const { return init_results_; }
  const daemon::Config& config() const { return config_; }
  int sensor_count() const { return reader_->sensor_count(); }
  double period_s() const { return period_s_; }

 private:
  daemon::Config config_;
  hal::ManualClock clock_{0.0};  // simulation time = clock time (the board's epoch is 0)
  hal::sim::BoardPhysics physics_;
  hal::ManualClockSleeper sleeper_;
  std::unique_ptr<hal::sim::SimulatedBoard> board_;
  std::unique_ptr<daemon::AccountingBus> bus_;
  std::unique_ptr<hal::Tca9548a> mux_;
  std::unique_ptr<hal::ImuArrayReader> reader_;
  std::vector<hal::SensorInitResult> init_results_;
  std::unique_ptr<fusion::BoardEstimator> estimator_;
  std::unique_ptr<daemon::Sampler> sampler_;
  daemon::CycleRecord record_{};
  double period_s_ = 0.01;
  double cycle_start_s_ = 0.0;
};

}  // namespace imu::tools
