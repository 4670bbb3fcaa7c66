#include "tools/imuctl/offline_run.hpp"

#include <zlib.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "daemon/accounting_bus.hpp"
#include "daemon/pipeline_params.hpp"
#include "daemon/sampler.hpp"
#include "daemon/service.hpp"
#include "fusion/rotation.hpp"
#include "hal/recording/replay_csv.hpp"
#include "hal/tca9548a.hpp"

namespace imu::tools {

// ---- Estimate output columns -------------------------------------------------------------

std::vector<std::string> estimate_columns() {
  return {"yaw_deg",       "pitch_deg",         "roll_deg",          "flags",
          "reset_counter", "gyro_bias_x_radps", "gyro_bias_y_radps", "gyro_bias_z_radps",
          "sensors_used",  "att_sigma_x_deg",   "att_sigma_y_deg",   "att_sigma_z_deg"};
}

std::uint32_t estimate_flags(const fusion::AttitudeEstimate& e, const fusion::BoardSample& b, int sensor_count) {
  return daemon::attitude_flags(e, b, sensor_count);
}

EstimateExtras estimate_extras(const fusion::AttitudeEstimate& e, const fusion::BoardSample& b, int sensor_count) {
  const fusion::YawPitchRoll ypr = fusion::yaw_pitch_roll_from(e.q_world_from_board);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  auto sigma_deg = [&](int i) {
    return e.initialised ? fusion::rad_to_deg(std::sqrt(std::max(e.attitude_covariance_rad2(i, i), 0.0))) : nan;
  };
  return {fusion::rad_to_deg(ypr.yaw_rad),
          fusion::rad_to_deg(ypr.pitch_rad),
          fusion::rad_to_deg(ypr.roll_rad),
          static_cast<double>(estimate_flags(e, b, sensor_count)),
          static_cast<double>(e.reset_counter),
          e.gyro_bias_radps.x(),
          e.gyro_bias_radps.y(),
          e.gyro_bias_radps.z(),
          static_cast<double>(b.gyro_sensor_mask),
          sigma_deg(0),
          sigma_deg(1),
          sigma_deg(2)};
}

// ---- Replay ---------------------------------------------------------------------------------

ReplayRecording read_replay_recording(const std::string& path, int sensor_count) {
  ReplayRecording rec;
  rec.path = path;
  rec.sensor_count = sensor_count;
  hal::ReplayCsvReader reader(path, sensor_count);
  hal::ReplayRow row;
  const auto n = static_cast<std::size_t>(sensor_count);
  while (reader.next(row)) {
    rec.t_s.push_back(row.t_s);
    rec.samples.insert(rec.samples.end(), row.sensors.begin(), row.sensors.begin() + static_cast<std::ptrdiff_t>(n));
  }
  return rec;
}

OfflineReplay::OfflineReplay(const daemon::Config& config)
    : estimator_(std::make_unique<fusion::BoardEstimator>(daemon::estimator_params_from_config(config))),
      sensor_count_(static_cast<int>(config.board.sensors.size())) {}

const EstimateRow& OfflineReplay::update(double t_s, std::span<const fusion::ImuSample> samples) {
  const fusion::AttitudeEstimate& e = estimator_->update(samples);
  row_.t_s = t_s;
  row_.q_world_from_board = e.q_world_from_board.normalized();
  row_.extras = estimate_extras(e, estimator_->board_sample(), sensor_count_);
  return row_;
}

OfflineReplayResult run_replay(const daemon::Config& config, const ReplayRecording& recording,
                               std::span<const fusion::SensorCalibration> calibrations) {
  OfflineReplay replay(config);
  if (replay.sensor_count() != recording.sensor_count)
    throw std::invalid_argument("run_replay: the config has " + std::to_string(replay.sensor_count()) +
                                " sensor(s), the recording " + std::to_string(recording.sensor_count));
  for (std::size_t k = 0; k < calibrations.size() && k < static_cast<std::size_t>(replay.sensor_count()); ++k)
    replay.estimator().set_calibration(static_cast<int>(k), calibrations[k]);
  OfflineReplayResult out;
  out.rows.reserve(recording.rows());
  for (std::size_t i = 0; i < recording.rows(); ++i)
    out.rows.push_back(replay.update(recording.t_s[i], recording.row(i)));
  out.last = replay.estimator().estimate();
  return out;
}

daemon::Config config_for_recording(const daemon::Config& dataset, const daemon::Config& recording) {
  daemon::Config c = dataset;
  c.board.sensors.clear();
  for (std::size_t k = 0; k < recording.board.sensors.size(); ++k) {
    const daemon::SensorConfig& placed = recording.board.sensors[k];
    daemon::SensorConfig s =
        dataset.board.sensors.empty() ? placed : dataset.board.sensors[std::min(k, dataset.board.sensors.size() - 1)];
    s.name = placed.name;
    s.position_m = placed.position_m;
    s.rotation_deg = placed.rotation_deg;
    c.board.sensors.push_back(s);
  }
  return c;
}

// ---- Scoring --------------------------------------------------------------------------------

EstimateScore score_estimate(std::span<const double> est_t_s, std::span<const fusion::Quat> est_q,
                             const hal::QuaternionSeries& truth, double skip_s, double max_offset_s) {
  EstimateScore out;
  const double t_from = truth.t_s.empty() ? 0.0 : truth.t_s.front() + skip_s;
  const auto first =
      static_cast<std::size_t>(std::lower_bound(truth.t_s.begin(), truth.t_s.end(), t_from) - truth.t_s.begin());
  out.truth_rows = truth.t_s.size() - first;
  const std::span<const double> truth_t(truth.t_s.data() + first, out.truth_rows);
  const std::span<const fusion::Quat> truth_q(truth.q.data() + first, out.truth_rows);
  const std::span<const double> truth_movement =
      truth.movement.empty() ? std::span<const double>()
                             : std::span<const double>(truth.movement.data() + first, out.truth_rows);
  out.max_offset_s = max_offset_s;
  if (out.max_offset_s < 0.0) {
    out.max_offset_s =
        est_t_s.size() > 1 ? 0.5 * (est_t_s.back() - est_t_s.front()) / static_cast<double>(est_t_s.size() - 1) : 1e-3;
  }
  out.score = fusion::score_attitude(est_t_s, est_q, truth_t, truth_q, truth_movement, out.max_offset_s);
  return out;
}

SigmaRatio sigma_ratio(std::span<const double> est_t_s, std::span<const fusion::Quat> est_q,
                       std::span<const fusion::Vec3> est_sigma_deg, const hal::QuaternionSeries& truth, double skip_s,
                       double max_offset_s) {
  const std::size_t n_est = std::min({est_t_s.size(), est_q.size(), est_sigma_deg.size()});
  if (max_offset_s < 0.0)
    max_offset_s = n_est > 1 ? 0.5 * (est_t_s[n_est - 1] - est_t_s[0]) / static_cast<double>(n_est - 1) : 1e-3;
  const double t_from = truth.t_s.empty() ? 0.0 : truth.t_s.front() + skip_s;
  fusion::AttitudeSigmaRatioAccumulator acc;
  std::size_t j = 0;  // the pairing of fusion::score_attitude: one forward walk
  for (std::size_t i = 0; i < truth.t_s.size() && i < truth.q.size(); ++i) {
    const double t = truth.t_s[i];
    if (t < t_from) continue;
    if (!truth.movement.empty() && (i >= truth.movement.size() || !(truth.movement[i] == 1.0))) continue;
    while (j + 1 < n_est && std::abs(est_t_s[j + 1] - t) <= std::abs(est_t_s[j] - t)) ++j;
    if (n_est == 0 || !(std::abs(est_t_s[j] - t) <= max_offset_s)) continue;
    acc.add(est_q[j], truth.q[i], fusion::deg_to_rad(1.0) * est_sigma_deg[j]);
  }
  return acc.result();
}

std::vector<fusion::Vec3> read_sigma_columns(const std::string& path) {
  gzFile file = gzopen(path.c_str(), "rb");
  if (file == nullptr) throw hal::ReplayCsvError(path + ": cannot open", 0, "");
  std::string text;
  std::array<char, 1 << 16> buf{};
  int got = 0;
  while ((got = gzread(file, buf.data(), static_cast<unsigned>(buf.size()))) > 0)
    text.append(buf.data(), static_cast<std::size_t>(got));
  const bool failed = got < 0;
  gzclose(file);
  if (failed) throw hal::ReplayCsvError(path + ": read error", 0, "");

  std::vector<fusion::Vec3> out;
  std::istringstream lines(text);
  std::string line;
  if (!std::getline(lines, line)) return out;
  auto cells_of = [](const std::string& l) {
    std::vector<std::string> cells;
    std::size_t start = 0;
    while (true) {
      const std::size_t comma = l.find(',', start);
      std::string cell = l.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
      while (!cell.empty() && (cell.back() == '\r' || cell.back() == ' ')) cell.pop_back();
      while (!cell.empty() && cell.front() == ' ') cell.erase(cell.begin());
      cells.push_back(cell);
      if (comma == std::string::npos) return cells;
      start = comma + 1;
    }
  };
  const std::vector<std::string> header = cells_of(line);
  std::array<std::size_t, 3> col{};
  const char* names[3] = {"att_sigma_x_deg", "att_sigma_y_deg", "att_sigma_z_deg"};
  for (std::size_t a = 0; a < 3; ++a) {
    const auto it = std::find(header.begin(), header.end(), names[a]);
    if (it == header.end()) return out;
    col[a] = static_cast<std::size_t>(it - header.begin());
  }
  std::size_t line_number = 1;
  while (std::getline(lines, line)) {
    ++line_number;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;  // blank, as the reader skips
    const std::vector<std::string> cells = cells_of(line);
    fusion::Vec3 v = fusion::Vec3::Constant(std::numeric_limits<double>::quiet_NaN());
    for (std::size_t a = 0; a < 3; ++a) {
      const std::string cell = col[a] < cells.size() ? cells[col[a]] : "";
      if (cell.empty() || cell == "nan" || cell == "NaN") continue;
      double x = 0.0;
      const auto r = std::from_chars(cell.data(), cell.data() + cell.size(), x);
      if (r.ec != std::errc() || r.ptr != cell.data() + cell.size())
        throw hal::ReplayCsvError(
            path + ":" + std::to_string(line_number) + ": column '" + names[a] + "': not a number: '" + cell + "'",
            line_number, names[a]);
      v[static_cast<Eigen::Index>(a)] = x;
    }
    out.push_back(v);
  }
  return out;
}

ReplayScore score_replay(const ReplayRecording& recording, const OfflineReplayResult& replay,
                         const hal::QuaternionSeries& truth) {
  ReplayScore out;
  out.rows = replay.rows.size();
  std::vector<double> t_s(out.rows);
  std::vector<fusion::Quat> q(out.rows);
  std::vector<fusion::Vec3> sigma_deg(out.rows);
  std::size_t mag_seen = 0, mag_used = 0, accel_rejected = 0, at_rest = 0;
  for (std::size_t i = 0; i < out.rows; ++i) {
    const EstimateRow& r = replay.rows[i];
    t_s[i] = r.t_s;
    q[i] = r.q_world_from_board;
    sigma_deg[i] = fusion::Vec3(r.extras[kSigmaColumn], r.extras[kSigmaColumn + 1], r.extras[kSigmaColumn + 2]);
    const auto flags = static_cast<std::uint32_t>(r.extras[3]);
    bool has_mag = false;
    if (i < recording.rows())
      for (const fusion::ImuSample& s : recording.row(i)) has_mag = has_mag || s.has_mag;
    mag_seen += has_mag ? 1u : 0u;
    mag_used += (has_mag && (flags & 8u) == 0u) ? 1u : 0u;
    accel_rejected += (flags & 16u) != 0u ? 1u : 0u;
    at_rest += (flags & 2u) != 0u ? 1u : 0u;
  }
  const double n = static_cast<double>(std::max<std::size_t>(out.rows, 1));
  out.mag_used_fraction = static_cast<double>(mag_used) / static_cast<double>(std::max<std::size_t>(mag_seen, 1));
  out.accel_rejected_fraction = static_cast<double>(accel_rejected) / n;
  out.rest_fraction = static_cast<double>(at_rest) / n;
  out.resets = replay.last.reset_counter;
  out.travel = replay.last.motion_resets;
  out.scored = score_estimate(t_s, q, truth);
  out.sigma = sigma_ratio(t_s, q, sigma_deg, truth);
  return out;
}

// ---- Held-out parameter choice -----------------------------------------------------------

std::size_t best_point(const std::vector<std::vector<double>>& score, const std::vector<bool>& use,
                       const std::vector<int>& agreement) {
  if (score.empty()) throw std::invalid_argument("best_point: an empty grid");
  if (!agreement.empty() && agreement.size() != score.size())
    throw std::invalid_argument("best_point: an agreement of the wrong size");
  std::size_t best = 0;
  double best_mean = std::numeric_limits<double>::infinity();
  for (std::size_t g = 0; g < score.size(); ++g) {
    if (score[g].size() != use.size()) throw std::invalid_argument("best_point: a grid row of the wrong size");
    double sum = 0.0;
    std::size_t n = 0;
    for (std::size_t t = 0; t < use.size(); ++t) {
      if (!use[t]) continue;
      sum += score[g][t];
      ++n;
    }
    const double mean = n > 0 ? sum / static_cast<double>(n) : 0.0;
    const bool agrees_more = !agreement.empty() && agreement[g] > agreement[best];
    if (mean < best_mean || (mean == best_mean && agrees_more)) {
      best_mean = mean;
      best = g;
    }
  }
  return best;
}

double sigma_dishonesty(const SigmaRatio& r) {
  return (std::abs(std::log(r.axis[0])) + std::abs(std::log(r.axis[1])) + std::abs(std::log(r.axis[2]))) / 3.0;
}

HeldOutChoice choose_held_out(const std::vector<std::vector<double>>& score, const std::vector<int>& fold_of_trial,
                              const std::vector<int>& agreement) {
  HeldOutChoice out;
  const std::size_t trials = fold_of_trial.size();
  out.in_sample_point = best_point(score, std::vector<bool>(trials, true), agreement);
  const int folds = trials == 0 ? 0 : *std::max_element(fold_of_trial.begin(), fold_of_trial.end()) + 1;
  out.chosen_point.assign(static_cast<std::size_t>(std::max(folds, 0)), 0);
  out.held_out.assign(trials, std::numeric_limits<double>::quiet_NaN());
  for (int f = 0; f < folds; ++f) {
    std::vector<bool> train(trials);
    for (std::size_t t = 0; t < trials; ++t) train[t] = fold_of_trial[t] != f;
    const std::size_t g = best_point(score, train, agreement);
    out.chosen_point[static_cast<std::size_t>(f)] = g;
    for (std::size_t t = 0; t < trials; ++t)
      if (!train[t]) out.held_out[t] = score[g][t];
  }
  return out;
}

// ---- The simulated daemon ------------------------------------------------------------------

SimulatedDaemonRun::SimulatedDaemonRun(const daemon::Config& config)
    : config_(config), physics_(daemon::simulation_params(config_)), sleeper_(clock_) {
  const daemon::BoardConfig& board = config_.board;
  std::vector<hal::ArraySensorConfig> sensors = daemon::array_sensor_configs(config_);
  board_ = daemon::make_simulated_board(config_, physics_, clock_);  // as the daemon builds it
  board_->simulated_bus().set_sleeper(&sleeper_);                    // adapter timeouts pass in simulated time
  bus_ = std::make_unique<daemon::AccountingBus>(board_->bus(), static_cast<double>(board.bus_speed_hz));
  // The mux RESET line is wired as in the daemon, so a mux_hang fault recovers the same way.
  if (board.mux.enabled)
    mux_ = std::make_unique<hal::Tca9548a>(*bus_, static_cast<std::uint16_t>(board.mux.address),
                                           &board_->mux_reset_line());
  reader_ = std::make_unique<hal::ImuArrayReader>(*bus_, mux_.get(), std::move(sensors));
  reader_->set_bus_policy(hal::bus_policy_for_rate(config_.fusion.rate_hz), &sleeper_);
  init_results_ = reader_->initialise(sleeper_);  // advances the manual clock by the chips' waits
  estimator_ = std::make_unique<fusion::BoardEstimator>(daemon::estimator_params_from_config(config_));
  daemon::SamplerOptions so;
  so.rate_hz = config_.fusion.rate_hz;
  so.error_limit = config_.fusion.fault_detection.error_limit;
  so.retry_period_s = config_.fusion.fault_detection.retry_period_s;
  sampler_ = std::make_unique<daemon::Sampler>(*reader_, *bus_, *estimator_, clock_, sleeper_, so);
  period_s_ = 1.0 / config_.fusion.rate_hz;
}

SimulatedDaemonRun::~SimulatedDaemonRun() = default;

const daemon::CycleRecord& SimulatedDaemonRun::step() {
  clock_.advance(period_s_);
  cycle_start_s_ = clock_.now_s();
  sampler_->run_cycles_for_test(1);
  daemon::CycleRecord r;
  while (sampler_->records().try_pop(r)) record_ = r;  // exactly one per cycle
  return record_;
}

std::array<fusion::ImuSample, fusion::kMaxSensors> SimulatedDaemonRun::last_samples() const {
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

}  // namespace imu::tools
