// The offline forms of the daemon's pipeline, shared by `imuctl replay`, `imuctl simulate`,
// the accuracy benchmarks and the tools tests (library imu_offline).
//
// OfflineReplay is what `imuctl replay` runs per input row: the BoardEstimator built by
// daemon::estimator_params_from_config, fed one cycle's samples, its estimate turned into the
// estimate CSV's row. run_replay() runs a whole recording through it; accuracy_benchmark
// scores BROAD with it, so the benchmark and `imuctl replay` are one evaluation path.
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
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "daemon/config.hpp"
#include "daemon/cycle_record.hpp"
#include "daemon/sim_config.hpp"
#include "fusion/attitude_error.hpp"
#include "fusion/board_estimator.hpp"
#include "hal/clock.hpp"
#include "hal/imu_array_reader.hpp"
#include "hal/recording/replay_csv.hpp"
#include "hal/sim/board_physics.hpp"
#include "hal/sim/simulated_board.hpp"
#include "hal/sleeper.hpp"

namespace imu::daemon {
class AccountingBus;
class Sampler;
}  // namespace imu::daemon
namespace imu::hal {
class Tca9548a;
}  // namespace imu::hal

namespace imu::tools {

// ---- Estimate output columns -------------------------------------------------------------

// After t,qw,qx,qy,qz: the same attitude as yaw/pitch/roll (R = Rz·Ry·Rx, degrees, of
// q_world_from_board in the configured world frame), the status flags with the bits of the
// DDS Attitude message (imu_fusion_msg_ATTITUDE_*: 1 initialised, 2 at rest, 4 magnetic
// disturbance, 8 magnetometer unused, 16 accelerometer rejected, 32 degraded = a configured
// sensor's gyro not fused), the reset counter, the common gyro bias (board axes), the mask
// of sensors whose gyro was fused, and the attitude error's 1 sigma about the world axes x, y,
// z in degrees (the filter's own covariance, AttitudeEstimate::attitude_covariance_rad2, the
// one rt/imu/data publishes as orientation_covariance; empty while not initialised).
std::vector<std::string> estimate_columns();
inline constexpr std::size_t kEstimateColumnCount = 12;
inline constexpr std::size_t kSigmaColumn = 9;  // extras[9..11]: att_sigma_{x,y,z}_deg
using EstimateExtras = std::array<double, kEstimateColumnCount>;

std::uint32_t estimate_flags(const fusion::AttitudeEstimate& e, const fusion::BoardSample& b, int sensor_count);
EstimateExtras estimate_extras(const fusion::AttitudeEstimate& e, const fusion::BoardSample& b, int sensor_count);

// ---- Replay ---------------------------------------------------------------------------------

// One row of the estimate CSV: the row's time, q_world_from_board (normalised, as written)
// and the columns of estimate_columns().
struct EstimateRow {
  double t_s = 0.0;
  fusion::Quat q_world_from_board = fusion::Quat::Identity();
  EstimateExtras extras{};
};

// A whole replay CSV in memory: row i's samples are samples[i*sensor_count ...+sensor_count).
struct ReplayRecording {
  std::string path;
  int sensor_count = 0;
  std::vector<double> t_s;
  std::vector<fusion::ImuSample> samples;
  std::size_t rows() const { return t_s.size(); }
  std::span<const fusion::ImuSample> row(std::size_t i) const {
    const auto n = static_cast<std::size_t>(sensor_count);
    return {samples.data() + i * n, n};
  }
};
// Reads `path` (hal::ReplayCsvReader's rules) for sensors 0..sensor_count-1. Throws
// hal::ReplayCsvError.
ReplayRecording read_replay_recording(const std::string& path, int sensor_count);

// The daemon's estimator on recorded cycles, one update() per input row. Calibrations are
// identity until estimator().set_calibration() is called.
class OfflineReplay {
 public:
  explicit OfflineReplay(const daemon::Config& config);
  const EstimateRow& update(double t_s, std::span<const fusion::ImuSample> samples);
  fusion::BoardEstimator& estimator() { return *estimator_; }
  const fusion::BoardEstimator& estimator() const { return *estimator_; }
  int sensor_count() const { return sensor_count_; }

 private:
  std::unique_ptr<fusion::BoardEstimator> estimator_;
  int sensor_count_ = 0;
  EstimateRow row_;
};

// Every row of `recording` through an OfflineReplay of `config` (its sensor count must be the
// recording's; else std::invalid_argument). `calibrations[k]`, where given, is sensor k's.
struct OfflineReplayResult {
  std::vector<EstimateRow> rows;
  fusion::AttitudeEstimate last;  // the estimate after the last row (counters)
};
OfflineReplayResult run_replay(const daemon::Config& config, const ReplayRecording& recording,
                               std::span<const fusion::SensorCalibration> calibrations = {});

// A dataset's config for one of its recordings: `dataset` (the IMU: rate, noise, chip settings,
// fusion.*) with the recording's sensors placed as `recording` says (each sensor's name,
// position_m and rotation_deg; its other settings are the dataset's sensor k, or its last
// one when the dataset lists fewer).
daemon::Config config_for_recording(const daemon::Config& dataset, const daemon::Config& recording);

// ---- Scoring (the rule of `imuctl evaluate`) ----------------------------------------------

// An estimate scored against a truth by fusion::score_attitude (the BROAD rule): truth rows
// from the first truth t + skip_s on, each paired with the nearest estimate row within
// max_offset_s (< 0: half the estimate's mean period).
struct EstimateScore {
  fusion::AttitudeScore score;
  std::size_t truth_rows = 0;  // after the skip
  double max_offset_s = 0.0;   // the one used
};
EstimateScore score_estimate(std::span<const double> est_t_s, std::span<const fusion::Quat> est_q,
                             const hal::QuaternionSeries& truth, double skip_s = 0.0, double max_offset_s = -1.0);

// How honest the reported covariance is (fusion::AttitudeSigmaRatio), over the rows
// score_estimate pairs with a truth that also carry a finite sigma.
using SigmaRatio = fusion::AttitudeSigmaRatio;
// est_sigma_deg[i]: row i's att_sigma_{x,y,z}_deg (NaN where absent).
SigmaRatio sigma_ratio(std::span<const double> est_t_s, std::span<const fusion::Quat> est_q,
                       std::span<const fusion::Vec3> est_sigma_deg, const hal::QuaternionSeries& truth,
                       double skip_s = 0.0, double max_offset_s = -1.0);
// The att_sigma_{x,y,z}_deg cells of an estimate CSV (plain or gzip), one entry per data row
// (NaN for empty cells); empty when the file has none of those columns. Throws
// hal::ReplayCsvError for an unreadable file or a cell that is not a number.
std::vector<fusion::Vec3> read_sigma_columns(const std::string& path);

// A replayed recording scored against its truth, with what the filter did (accuracy_benchmark's
// per-trial row). The fractions are of the rows (the field's: of the rows carrying a field).
struct ReplayScore {
  EstimateScore scored;
  SigmaRatio sigma;  // error over reported sigma
  std::size_t rows = 0;
  double mag_used_fraction = 0.0;        // flags bit 8 clear where a field came in
  double accel_rejected_fraction = 0.0;  // flags bit 16
  double rest_fraction = 0.0;            // flags bit 2
  std::uint32_t resets = 0;              // reset_counter at the end: the output's jumps
  std::uint32_t travel = 0;              // motion_resets at the end: motions taken for travel
};
ReplayScore score_replay(const ReplayRecording& recording, const OfflineReplayResult& replay,
                         const hal::QuaternionSeries& truth);

// ---- Held-out parameter choice (accuracy_benchmark --folds/--fit) -------------------------

// score[g][t]: trial t's figure (lower is better) with grid point g. fold_of_trial[t]: the fold
// trial t is held out in. For each fold the grid point with the lowest mean over the other
// folds' trials is chosen; held_out[t] is trial t's figure with the point chosen without it.
// in_sample_point is the best point on all trials. Of equals, the one with the most values at
// their defaults wins (agreement[g]: how many of point g's are; empty: none), then the first:
// a key the trials do not exercise keeps its default. Throws std::invalid_argument for an empty
// grid, or a row or an agreement whose size is not the trials' or the grid's.
struct HeldOutChoice {
  std::vector<std::size_t> chosen_point;  // per fold
  std::vector<double> held_out;           // per trial
  std::size_t in_sample_point = 0;
};
HeldOutChoice choose_held_out(const std::vector<std::vector<double>>& score, const std::vector<int>& fold_of_trial,
                              const std::vector<int>& agreement = {});
// The grid point with the lowest mean over the trials `use` selects (of equals, the one with
// the highest agreement, then the first).
std::size_t best_point(const std::vector<std::vector<double>>& score, const std::vector<bool>& use,
                       const std::vector<int>& agreement = {});
// How far a reported covariance is from honest on every axis, as a score to choose by: the
// mean over the world axes of |ln(RMS error / RMS reported sigma)| (0: honest on each; a
// claim twice too tight or too loose scores the same).
double sigma_dishonesty(const SigmaRatio& r);

// ---- The simulated daemon ------------------------------------------------------------------

class SimulatedDaemonRun {
 public:
  // `config.sim.params()` (motion, seed, errors, faults) defines the run; board.kind is not
  // looked at (this is always the simulated board). No calibration is loaded: the estimator
  // starts with identity calibrations, like a daemon without a calibration store, until
  // set_calibration() is called. Throws std::runtime_error when the board cannot be built.
  explicit SimulatedDaemonRun(const daemon::Config& config);
  ~SimulatedDaemonRun();
  SimulatedDaemonRun(const SimulatedDaemonRun&) = delete;
  SimulatedDaemonRun& operator=(const SimulatedDaemonRun&) = delete;

  // Advances the clock by one period and runs one daemon cycle. The returned record holds the
  // estimate and, per sensor, the sample as read (in the sensor's axes, with the estimator's
  // calibration applied: the raw reading while the calibration is identity).
  const daemon::CycleRecord& step();

  // The samples of the last cycle as the estimator received them (absent ones with has_*
  // false), rebuilt from the record (sensor axes, time = the cycle's read time).
  std::array<fusion::ImuSample, fusion::kMaxSensors> last_samples() const;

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
