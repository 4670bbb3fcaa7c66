// Simulated accuracy of the whole daemon path: the register-level simulated board
// read by the real drivers and the daemon's sampler with a manual clock, estimated by the
// daemon's BoardEstimator (tools/imuctl/offline_run.hpp, the code behind `imuctl simulate`).
//
//   sim_accuracy_benchmark [--config FILE] [--set KEY=VALUE ...] [--seeds N] [--duration S]
//                          [--motion-model free|bounded|auto] [--bias DPS] [--motion-start S]
//                          [--timing-error gyro|accel|mag=SECONDS ...]
//                          [--diagnose MOTION SENSORS SEED | --quick MOTION[,MOTION...]]
//
// MOTION is a preset (rest, moderate, fast, tumble) or KIND:MAX_RATE_DPS:MAX_ACCEL_MPS2:
// BANDWIDTH_HZ[:RAMP_S] with KIND one of sim.motion.kind's (e.g. combined:30:1:0.05:40, slow
// and large as a vehicle's motion; --duration 120 to see it).
// --config and --set are imu-fusiond's (daemon/config.hpp: the file, then KEY=VALUE overrides,
// validated with the daemon's errors, exit 78); without them every key has its default. The
// scenario sets its own board.kind, sensor count, sim.seed, sim.motion, sim.errors,
// sim.faults and the calibration residuals (fusion.accel_bias_residual_mps2,
// fusion.mag_heading_residual_deg: 0, the calibration is exact) per case; every other key (fusion.*, the sensors'
// settings) is the config's.
// --motion-model M is --set fusion.motion_model=M. --quick prints only the per-seed totals of 1 and 4 sensors for the
// listed motions (and their mean error over reported sigma); --bias changes the turn-on gyro bias of --quick and
// --diagnose (default 2.5 dps). --diagnose runs one case and prints each stage (array gyro and accelerometer, ω̇, EKF
// bias, tilt and heading, voting counters) against the physics' truth instead of the tables; its trace (IMU_DIAG_TRACE)
// also prints the filter's own tilt, heading and bias sigmas, the NEES of the attitude and of the bias (≈3 each when
// the covariance is honest), the home dip's error and sigma, and the count of bias corrections the physical bound
// refused.
// --timing-error KIND=SECONDS (gyro, accel or mag; repeatable) tells every sensor's filter its delay or field age
// SECONDS off what the config resolves (written, else implied by the chips), while the simulated chips keep their
// own timing; --quick prints the timing told. The error is written as the sensors' timing keys, so a gyro error also
// drops the hold's spread, as any written gyro delay does.
//
// Conditions: the thesis board (4 MPU-9250 on a 2x2 grid: lever arms), 100 Hz,
// DLPF 41 Hz, datasheet noise and quantisation; turn-on gyro bias uniform in +-2.5 deg/s per
// axis and sensor, NOT calibrated beforehand; accelerometer bias/scale and magnetometer hard
// and soft iron from the datasheet error preset, removed by their exact calibration (what a
// good `imuctl calibrate` gives). Figures are total RMS errors (BROAD rule) after the first
// 15 s, the mean over the seeds. Prints:
//   1. 4 sensors at rest / moderate / fast against the targets (<= 0.03, 0.20, 0.45 deg), and tumbling
//   2. 1, 2, 3, 4 sensors for each motion; then rest, moderate motion and pure translation
//      without white noise (quantised only), 1 and 4 sensors (<= 0.5 deg, a gyro in every cycle);
//      then moderate and fast motion with the field's calibration residual declared 0.25 and 1
//      deg instead of 0 (the field's dip is a tilt reference only as far as it is exact)
//   3. four sensors against one at rest without gyro bias (ratio, target <= 0.6)
//   4. one faulty sensor among four during the middle third of a moderate run (growth of the
//      RMS error against the same run without the fault, target < 0.1 deg); then a magnet fixed
//      to the board for the same third, with the field's offset fitted out and without
//   5. CPU ns per filter update (BoardEstimator::update on preloaded samples), 1 and 4 sensors
//   6. magnetometer calibration on a tumble (hard iron up to 60 uT, soft iron up to 15 %),
//      scored on a second recording of the same sensor (other motion)
#include <time.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "daemon/config.hpp"
#include "daemon/exit_status.hpp"
#include "daemon/pipeline_params.hpp"
#include "daemon/sim_config.hpp"
#include "fusion/attitude_error.hpp"
#include "fusion/board_estimator.hpp"
#include "fusion/mag_calibration.hpp"
#include "fusion/rotation.hpp"
#include "fusion/sensor_calibration.hpp"
#include "hal/sim/simulation_params.hpp"
#include "tools/imuctl/offline_run.hpp"

namespace {

using imu::daemon::Config;
using imu::fusion::ImuSample;
using imu::fusion::Mat3;
using imu::fusion::Vec3;
using imu::hal::sim::FaultKind;
using imu::hal::sim::FaultSpec;
using imu::tools::SimulatedDaemonRun;

constexpr double kSkip_s = 15.0;

double thread_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// The simulated thesis board with the benchmark's error figures.
// A named motion (motion_preset), or KIND:MAX_RATE_DPS:MAX_ACCEL_MPS2:BANDWIDTH_HZ[:RAMP_S]
// for other regimes, e.g. combined:30:1:0.05 (slow, large, sustained motion as a vehicle's).
std::optional<imu::hal::sim::MotionParams> motion_from_spec(const std::string& spec) {
  if (auto preset = imu::hal::sim::motion_preset(spec)) return preset;
  std::vector<std::string> parts;
  for (std::size_t start = 0; start <= spec.size();) {
    const std::size_t colon = std::min(spec.find(':', start), spec.size());
    parts.push_back(spec.substr(start, colon - start));
    start = colon + 1;
  }
  if (parts.size() < 4 || parts.size() > 5) return std::nullopt;
  const auto kind = imu::hal::sim::motion_kind_from_string(parts[0]);
  if (!kind) return std::nullopt;
  imu::hal::sim::MotionParams m;
  m.kind = *kind;
  double* fields[4] = {&m.max_rate_dps, &m.max_accel_mps2, &m.bandwidth_hz, &m.ramp_s};
  for (std::size_t i = 1; i < parts.size(); ++i) {
    char* end = nullptr;
    const double v = std::strtod(parts[i].c_str(), &end);
    if (end == parts[i].c_str() || *end != '\0' || !std::isfinite(v) || v < 0.0) return std::nullopt;
    *fields[i - 1] = v;
  }
  return m;
}

// The config every case starts from: --config FILE (default: every key's default) with the
// --set KEY=VALUE assignments applied, as imu-fusiond reads its own.
Config g_config = imu::daemon::default_config();

// --timing-error KIND=SECONDS: how far each sensor's delay (gyro, accel) or field age (mag), as
// the config resolves it (daemon/pipeline_params.hpp: written, else implied by the chips), is
// told wrong; the simulated chips' own timing is unchanged.
struct TimingError {
  double gyro_delay_s = 0.0;
  double accel_delay_s = 0.0;
  double mag_age_s = 0.0;
};
TimingError g_timing_error;

// KIND=SECONDS into g_timing_error; false when KIND or SECONDS is not one.
bool parse_timing_error(const std::string& arg) {
  const std::size_t eq = arg.find('=');
  if (eq == std::string::npos) return false;
  const std::string kind = arg.substr(0, eq);
  char* end = nullptr;
  const double v = std::strtod(arg.c_str() + eq + 1, &end);
  if (end == arg.c_str() + eq + 1 || *end != '\0' || !std::isfinite(v)) return false;
  double* field = kind == "gyro"    ? &g_timing_error.gyro_delay_s
                  : kind == "accel" ? &g_timing_error.accel_delay_s
                  : kind == "mag"   ? &g_timing_error.mag_age_s
                                    : nullptr;
  if (field == nullptr) return false;
  *field = v;
  return true;
}

// Sensor k of c told its resolved timing plus g_timing_error (nothing changes without one).
void tell_timing_error(Config& c) {
  for (std::size_t k = 0; k < c.board.sensors.size(); ++k) {
    const imu::daemon::SensorTiming t = imu::daemon::resolved_timing(c, static_cast<int>(k));
    imu::daemon::TimingConfig& told = c.board.sensors[k].timing;
    if (g_timing_error.gyro_delay_s != 0.0) told.gyro_delay_s = t.gyro_delay_s + g_timing_error.gyro_delay_s;
    if (g_timing_error.accel_delay_s != 0.0) told.accel_delay_s = t.accel_delay_s + g_timing_error.accel_delay_s;
    if (g_timing_error.mag_age_s != 0.0) told.mag_age_s = t.mag_age_s + g_timing_error.mag_age_s;
  }
}

// A case: g_config with the scenario's own keys (the simulated board, the sensor count, seed,
// motion, error preset, faults); the rest (fusion.*, the sensors' settings) is the config's.
Config base_config(int sensors, const std::string& motion, std::uint64_t seed, double turn_on_bias_dps) {
  Config c = g_config;
  c.board.kind = imu::daemon::BoardKind::simulated;
  c.board.sensors.resize(static_cast<std::size_t>(sensors));
  c.storage.state_directory = "/nonexistent";  // nothing is loaded or saved
  auto& p = c.sim.params();
  p.seed = seed;
  p.motion = *motion_from_spec(motion);
  p.errors = imu::hal::sim::mpu9250_datasheet_errors();
  p.errors.gyro_turn_on_bias_dps = turn_on_bias_dps;
  // The gyro's own scale and misalignment are not part of the scenario (bias only);
  // misalignment_rad acts on gyro and accelerometer alike, so it is off for both. The filter is
  // told so: no attitude noise or heading residual from them.
  p.errors.gyro_scale_error = 0.0;
  p.errors.misalignment_rad = 0.0;
  c.fusion.gyro_rotation_noise_rad_rtrad = 0.0;
  c.fusion.gyro_scale_residual = 0.0;
  p.faults.clear();
  // The accelerometer and magnetometer are calibrated exactly (calibrate_accel_and_mag): no
  // residual for the published covariance to carry.
  c.fusion.accel_bias_residual_mps2 = 0.0;
  c.fusion.mag_heading_residual_deg = 0.0;
  tell_timing_error(c);
  return c;
}

// Every delay and field age the cases are told is >= 0 s (a negative gyro delay means something
// else to the filter: each reading the rate of the interval ending at it).
bool timing_told_is_an_age() {
  const Config c = base_config(4, "rest", 101, 0.0);
  for (int k = 0; k < static_cast<int>(c.board.sensors.size()); ++k) {
    const imu::daemon::SensorTiming t = imu::daemon::resolved_timing(c, k);
    if (t.gyro_delay_s < 0.0 || t.accel_delay_s < 0.0 || t.mag_age_s < 0.0) return false;
  }
  return true;
}

// Accelerometer and magnetometer calibrated exactly (the physics' own turn-on draws); the
// gyro left raw. Returns what it gave the estimator, sensor by sensor.
std::vector<imu::fusion::SensorCalibration> calibrate_accel_and_mag(SimulatedDaemonRun& run) {
  std::vector<imu::fusion::SensorCalibration> given;
  for (int k = 0; k < run.sensor_count(); ++k) {
    const auto es = run.physics().error_state(k);
    imu::fusion::SensorCalibration cal;
    cal.accel_bias_mps2 = es.accel_bias_mps2;
    cal.accel_correction = es.accel_transform.inverse();
    cal.hard_iron_uT = es.hard_iron_uT;
    cal.soft_iron = es.soft_iron_correction;
    run.estimator().set_calibration(k, cal);
    given.push_back(cal);
  }
  return given;
}

struct RunResult {
  imu::fusion::AttitudeRmseDeg rmse;
  imu::fusion::AttitudeSigmaRatio sigma;  // error over the reported 1 sigma (the published covariance)
  long rows_without_gyro = 0;             // scored cycles in which no sensor's gyro was fused
  // With keep_samples: the samples as the estimator received them (raw: it calibrates them)
  // and the calibration it held, so that the same work can be timed again.
  std::vector<std::array<ImuSample, imu::fusion::kMaxSensors>> samples;
  std::vector<imu::fusion::SensorCalibration> calibrations;
};

// --motion-start S (experiments): the board rests until S s of simulation time, then the
// motion starts (whatever the sensor count's initialisation time).
double g_motion_start_s = -1.0;

void delay_motion(SimulatedDaemonRun& sim, const Config& config) {
  if (g_motion_start_s < 0.0) return;
  sim.physics().set_motion(config.sim.params().motion, g_motion_start_s);
}

Config with_delayed_motion(Config c) {
  if (g_motion_start_s >= 0.0) c.sim.params().motion.kind = imu::hal::sim::MotionKind::rest;
  return c;
}

RunResult run(const Config& config_in, double duration_s, bool keep_samples = false) {
  const Config config = with_delayed_motion(config_in);
  SimulatedDaemonRun sim(config);
  delay_motion(sim, config_in);
  RunResult out;
  out.calibrations = calibrate_accel_and_mag(sim);
  imu::fusion::AttitudeRmseAccumulator acc;
  imu::fusion::AttitudeSigmaRatioAccumulator sigma;
  const long cycles = static_cast<long>(duration_s * config.fusion.rate_hz);
  double t0 = -1.0;
  for (long i = 0; i < cycles; ++i) {
    sim.step();
    const double t = sim.cycle_time_s();
    if (t0 < 0.0) t0 = t;
    if (keep_samples) out.samples.push_back(sim.last_samples());
    if (t - t0 < kSkip_s) continue;
    const imu::fusion::AttitudeEstimate& e = sim.estimator().estimate();
    const imu::fusion::Quat& q_true = sim.truth_now().q_world_from_board;
    acc.add(e.q_world_from_board, q_true);
    sigma.add(e.q_world_from_board, q_true, e.attitude_covariance_rad2.diagonal().cwiseMax(0.0).cwiseSqrt());
    if (sim.estimator().board_sample().gyro_sensor_mask == 0) ++out.rows_without_gyro;
  }
  out.rmse = acc.result();
  out.sigma = sigma.result();
  return out;
}

// The mean over the seeds of a case's figures.
struct MeanResult {
  double total_deg = 0.0;
  double sigma_ratio = 0.0;    // error / reported sigma, total
  long rows_without_gyro = 0;  // summed over the seeds
};

MeanResult mean_result(const std::function<Config(std::uint64_t)>& case_config, int seeds, double duration_s) {
  MeanResult m;
  for (int s = 0; s < seeds; ++s) {
    const RunResult r = run(case_config(static_cast<std::uint64_t>(101 + s)), duration_s);
    m.total_deg += r.rmse.total_deg / seeds;
    m.sigma_ratio += r.sigma.total / seeds;
    m.rows_without_gyro += r.rows_without_gyro;
  }
  return m;
}

MeanResult mean_result(int sensors, const std::string& motion, int seeds, double duration_s, double bias_dps,
                       const std::vector<FaultSpec>& faults = {}) {
  return mean_result(
      [&](std::uint64_t seed) {
        Config c = base_config(sensors, motion, seed, bias_dps);
        c.sim.params().faults = faults;
        return c;
      },
      seeds, duration_s);
}

double mean_total(int sensors, const std::string& motion, int seeds, double duration_s, double bias_dps,
                  const std::vector<FaultSpec>& faults = {}) {
  return mean_result(sensors, motion, seeds, duration_s, bias_dps, faults).total_deg;
}

// A chip whose white noise is below one LSB: readings quantised only (every other error kept).
Config without_white_noise(Config c) {
  auto& e = c.sim.params().errors;
  e.gyro_noise_density_dps_rthz = 0.0;
  e.accel_noise_density_ug_rthz = 0.0;
  e.mag_noise_uT = 0.0;
  return c;
}

// ---- Diagnosis: every stage against the physics' truth (--diagnose MOTION SENSORS SEED) -----

struct Rms {
  double sum = 0.0;
  long n = 0;
  void add(double x) {
    sum += x * x;
    ++n;
  }
  double value() const { return n > 0 ? std::sqrt(sum / static_cast<double>(n)) : 0.0; }
};

double g_bias_dps = 2.5;  // --bias: turn-on gyro bias for --quick and --diagnose

constexpr int kDelays = 11;  // field ages tried by --diagnose: 0, 2, ..., 20 ms

// --diagnose's running sums: every stage against the physics' truth.
struct DiagnosisSums {
  explicit DiagnosisSums(int sensors)
      : sensor_accel(static_cast<std::size_t>(sensors)),
        sensor_gyro(static_cast<std::size_t>(sensors)),
        sample_age(static_cast<std::size_t>(sensors)),
        sensor_field(static_cast<std::size_t>(sensors)),
        sensor_field_delay(static_cast<std::size_t>(sensors)) {}
  Rms gyro_err, gyro_err_latch, accel_err, accel_err_latch, bias_err, tilt, heading, rate, alpha_err,
      horizontal_velocity;
  // Horizontal position about its mean (the tones' sines start at zero, not at their mean).
  Eigen::Vector2d position_sum_m = Eigen::Vector2d::Zero();
  double position_sumsq_m2 = 0.0;
  long position_count = 0;
  std::vector<Rms> sensor_accel, sensor_gyro, sample_age, sensor_field;
  long mag_used = 0, mag_samples = 0, at_rest = 0, accel_rejected = 0;
  long partial_gyro = 0, partial_accel = 0, scored = 0;
  // Combined and per-sensor calibrated field against the truth some delay before the cycle:
  // the delay with the least error is the field's real age (the EKF assumes mag.age_s).
  std::array<Rms, kDelays> field_err_delay{};
  std::vector<std::array<Rms, kDelays>> sensor_field_delay;
};

void print_diagnosis(const DiagnosisSums& d, SimulatedDaemonRun& sim, const std::string& motion, int sensors,
                     std::uint64_t seed, double duration_s, double skip_s) {
  std::printf("diagnosis: motion %s, %d sensor(s), seed %llu, %.0f s (scored after %.0f s, %ld cycles)\n",
              motion.c_str(), sensors, static_cast<unsigned long long>(seed), duration_s, skip_s, d.scored);
  const double position_n = static_cast<double>(std::max(d.position_count, 1L));
  const double position_var_m2 = d.position_sumsq_m2 / position_n - (d.position_sum_m / position_n).squaredNorm();
  std::printf("  truth |omega| RMS %.3f rad/s; per horizontal axis: velocity RMS %.3f m/s, position RMS %.3f m\n",
              d.rate.value(), d.horizontal_velocity.value(), std::sqrt(std::max(0.0, 0.5 * position_var_m2)));
  std::printf("  attitude RMS: tilt %.3f deg, heading %.3f deg\n", imu::fusion::rad_to_deg(d.tilt.value()),
              imu::fusion::rad_to_deg(d.heading.value()));
  std::printf("  combined gyro - true mean bias - truth: at cycle t %.5f rad/s, at mean latch t %.5f rad/s\n",
              d.gyro_err.value(), d.gyro_err_latch.value());
  std::printf("  EKF gyro bias - true mean bias: %.5f rad/s RMS\n", d.bias_err.value());
  std::printf("  combined accel - truth at origin: at cycle t %.4f m/s^2, at mean latch t %.4f m/s^2\n",
              d.accel_err.value(), d.accel_err_latch.value());
  std::printf("  array angular accel - truth: %.3f rad/s^2 RMS\n", d.alpha_err.value());
  std::printf("  mag used %ld of %ld cycles with a field; at rest %ld cycles; accel gated %ld cycles\n", d.mag_used,
              d.mag_samples, d.at_rest, d.accel_rejected);
  std::printf("  cycles with a sensor left out: gyro %ld, accel %ld\n", d.partial_gyro, d.partial_accel);
  std::printf("  field - truth(t - age), uT RMS, age 0..20 ms by 2:\n    combined:");
  for (const Rms& r : d.field_err_delay) std::printf(" %.2f", r.value());
  std::printf("\n");
  for (int k = 0; k < sensors; ++k) {
    std::printf("    sensor %d:", k);
    for (const Rms& r : d.sensor_field_delay[static_cast<std::size_t>(k)]) std::printf(" %.2f", r.value());
    std::printf(" (%ld samples)\n", d.sensor_field_delay[static_cast<std::size_t>(k)][0].n);
  }
  const auto& st = sim.estimator().array().state();
  std::printf("  noise scale: gyro %.2f accel %.2f mag %.2f\n", st.noise_scale[0], st.noise_scale[1],
              st.noise_scale[2]);
  for (int k = 0; k < sensors; ++k) {
    const auto h = sim.estimator().array().health(k);
    std::printf(
        "  sensor %d: read - latch %.3f ms RMS; accel - own truth %.4f m/s^2, gyro - bias - truth %.5f rad/s, field - "
        "truth %.3f uT",
        k, d.sample_age[static_cast<std::size_t>(k)].value(), d.sensor_accel[static_cast<std::size_t>(k)].value(),
        d.sensor_gyro[static_cast<std::size_t>(k)].value(), d.sensor_field[static_cast<std::size_t>(k)].value());
    for (int q = 0; q < 3; ++q) {
      const auto& ch = h.channel[static_cast<std::size_t>(q)];
      std::printf("; %s rej %u excl %u %s", q == 0 ? "gyro" : (q == 1 ? "accel" : "mag"), ch.rejections, ch.exclusions,
                  imu::fusion::to_string(ch.state));
    }
    std::printf("\n");
  }
}

// One IMU_DIAG_TRACE line: the errors against the filter's own sigmas, the NEES and the states
// the model switching and the bias bound change.
void print_trace_line(SimulatedDaemonRun& sim, const Config& c, double t_cycle, const Vec3& true_bias,
                      const imu::fusion::AttitudeErrorRad& e, double rate_radps, double accel_mps2) {
  const auto& est = sim.estimator();
  const Vec3 be = est.estimate().gyro_bias_radps - true_bias;
  // Consistency: the world-frame error rotation against what the filter reports (NEES,
  // ~3 for the attitude and ~3 for the bias when the covariance is honest).
  const Vec3 dtheta = imu::fusion::rotation_vector(est.estimate().q_world_from_board.normalized() *
                                                   sim.truth_now().q_world_from_board.normalized().conjugate());
  const Mat3 P_att = est.estimate().attitude_covariance_rad2;
  const Mat3 P_bias = est.ekf().state().P.block<3, 3>(3, 3);
  const double nees_att = dtheta.dot(P_att.ldlt().solve(dtheta));
  const double nees_bias = be.dot(P_bias.ldlt().solve(be));
  const double tilt_sigma = std::sqrt(std::max(0.0, est.ekf().state().P(0, 0) + est.ekf().state().P(1, 1)));
  const double bias_sigma = std::sqrt(std::max(0.0, P_bias.trace()));
  // The home dip (state 10) against the simulated field's.
  const Vec3& field = c.sim.params().environment.field_world_uT;
  const double true_dip = std::atan2(-field.z(), std::hypot(field.x(), field.y()));
  const double dip_sigma =
      std::sqrt(std::max(0.0, est.ekf().state().P(imu::fusion::kFieldDipState, imu::fusion::kFieldDipState)));
  std::printf(
      "  t %6.1f tilt %7.3f heading %7.3f bias err %8.5f %8.5f %8.5f |w| %.2f |a_lin| %.2f"
      " | tilt sd %6.2f heading sd %6.3f bias sd %.4f est %.4f NEES att %8.1f bias %8.1f"
      " dip err %.3f sd %.3f bound hits %u"
      " | %s travel %u%s\n",
      t_cycle, imu::fusion::rad_to_deg(e.inclination_rad), imu::fusion::rad_to_deg(e.heading_rad), be.x(), be.y(),
      be.z(), rate_radps, accel_mps2, imu::fusion::rad_to_deg(tilt_sigma),
      imu::fusion::rad_to_deg(std::sqrt(P_att(2, 2))), bias_sigma, est.estimate().gyro_bias_radps.norm(), nees_att,
      nees_bias, imu::fusion::rad_to_deg(est.ekf().state().field_dip_rad - true_dip),
      imu::fusion::rad_to_deg(dip_sigma), est.estimate().bias_bound_hits,
      est.estimate().motion_bounded ? "bounded" : "free", est.estimate().motion_resets,
      est.estimate().accel_rejected ? " gated" : "");
}

int diagnose(const std::string& motion, int sensors, std::uint64_t seed, double duration_s) {
  const Config c_in = base_config(sensors, motion, seed, g_bias_dps);
  const Config c = with_delayed_motion(c_in);
  SimulatedDaemonRun sim(c);
  delay_motion(sim, c_in);
  calibrate_accel_and_mag(sim);
  const long cycles = static_cast<long>(duration_s * c.fusion.rate_hz);
  // IMU_DIAG_TRACE=N prints a line every N cycles; IMU_DIAG_SKIP=S scores (and traces) from S s on.
  const char* trace = std::getenv("IMU_DIAG_TRACE");
  const char* skip_env = std::getenv("IMU_DIAG_SKIP");
  const double skip_s = skip_env != nullptr ? std::atof(skip_env) : kSkip_s;
  DiagnosisSums d(sensors);
  double t0 = -1.0;
  for (long i = 0; i < cycles; ++i) {
    sim.step();
    const double t_cycle = sim.cycle_time_s();
    if (t0 < 0.0) t0 = t_cycle;
    if (t_cycle - t0 < skip_s) continue;
    ++d.scored;
    const auto& est = sim.estimator();
    const imu::fusion::BoardSample& b = est.board_sample();
    const auto samples = sim.last_samples();
    // Mean latch time of the fused sensors and the mean true gyro bias (board axes).
    double t_latch = 0.0;
    Vec3 true_bias = Vec3::Zero();
    int fused = 0;
    for (int k = 0; k < sensors; ++k) {
      const double latch = sim.board().sensor(k).last_latch_time_s();
      d.sample_age[static_cast<std::size_t>(k)].add(1e3 *
                                                    (sim.record().sensors[static_cast<std::size_t>(k)].t_s - latch));
      const imu::hal::sim::SensorErrorState es = sim.physics().error_state(k);
      const Vec3 bias_board = sim.physics().placement(k).R_board_from_sensor * es.gyro_bias_radps;
      if ((b.gyro_sensor_mask & (1u << k)) != 0u) {
        t_latch += latch;
        true_bias += bias_board;
        ++fused;
      }
      const auto st = sim.physics().sensor_truth(k, latch);
      if (samples[static_cast<std::size_t>(k)].has_accel)
        d.sensor_accel[static_cast<std::size_t>(k)].add(
            (samples[static_cast<std::size_t>(k)].accel_mps2 - st.accel_mps2).norm());
      if (samples[static_cast<std::size_t>(k)].has_mag) {
        const auto ft = sim.physics().sensor_truth(k, t_cycle - sim.board().epoch_s());
        d.sensor_field[static_cast<std::size_t>(k)].add(
            (samples[static_cast<std::size_t>(k)].field_uT - ft.field_uT).norm());
      }
      if (samples[static_cast<std::size_t>(k)].has_gyro)
        d.sensor_gyro[static_cast<std::size_t>(k)].add(
            (samples[static_cast<std::size_t>(k)].gyro_radps - es.gyro_bias_radps - st.gyro_radps).norm());
    }
    for (int di = 0; di < kDelays; ++di) {
      const double age = 0.002 * di;
      const auto tr = sim.physics().truth(t_cycle - age - sim.board().epoch_s());
      if (b.has_mag) d.field_err_delay[static_cast<std::size_t>(di)].add((b.field_uT - tr.field_board_uT).norm());
      for (int k = 0; k < sensors; ++k) {
        const ImuSample& raw = samples[static_cast<std::size_t>(k)];
        if (!raw.has_mag) continue;
        const Vec3 cal = imu::fusion::calibrate_field(est.calibration(k), raw.field_uT);
        const Vec3 truth_sensor = sim.physics().placement(k).R_board_from_sensor.transpose() * tr.field_board_uT;
        d.sensor_field_delay[static_cast<std::size_t>(k)][static_cast<std::size_t>(di)].add(
            (cal - truth_sensor).norm());
      }
    }
    if (fused == 0) continue;
    t_latch /= fused;
    true_bias /= fused;
    const unsigned all = (1u << sensors) - 1u;
    if ((b.gyro_sensor_mask & all) != all) ++d.partial_gyro;
    if ((b.accel_sensor_mask & all) != all) ++d.partial_accel;
    const auto truth_t = sim.physics().truth(b.t_s - sim.board().epoch_s());
    const auto truth_l = sim.physics().truth(t_latch - sim.board().epoch_s());
    d.gyro_err.add((b.gyro_radps - true_bias - truth_t.angular_velocity_board_radps).norm());
    d.gyro_err_latch.add((b.gyro_radps - true_bias - truth_l.angular_velocity_board_radps).norm());
    d.accel_err.add((b.accel_mps2 - truth_t.specific_force_board_mps2).norm());
    d.accel_err_latch.add((b.accel_mps2 - truth_l.specific_force_board_mps2).norm());
    d.alpha_err.add((est.array().angular_accel_radps2() - truth_l.angular_acceleration_board_radps2).norm());
    d.bias_err.add((est.estimate().gyro_bias_radps - true_bias).norm());
    d.rate.add(truth_t.angular_velocity_board_radps.norm());
    // Per horizontal axis (what fusion.bounded_velocity_sigma_mps describes).
    d.horizontal_velocity.add(std::sqrt(0.5) * truth_t.velocity_world_mps.head<2>().norm());
    d.position_sum_m += truth_t.position_world_m.head<2>();
    d.position_sumsq_m2 += truth_t.position_world_m.head<2>().squaredNorm();
    ++d.position_count;
    const auto e = imu::fusion::attitude_error(est.estimate().q_world_from_board, sim.truth_now().q_world_from_board);
    if (b.has_mag) {
      ++d.mag_samples;
      if (!est.estimate().mag_unused) ++d.mag_used;
    }
    if (est.estimate().at_rest) ++d.at_rest;
    if (est.estimate().accel_rejected) ++d.accel_rejected;
    if (trace != nullptr && i % std::max(1, std::atoi(trace)) == 0)
      print_trace_line(sim, c, t_cycle, true_bias, e, truth_t.angular_velocity_board_radps.norm(),
                       truth_t.acceleration_world_mps2.norm());
    d.tilt.add(e.inclination_rad);
    d.heading.add(e.heading_rad);
  }
  print_diagnosis(d, sim, motion, sensors, seed, duration_s, skip_s);
  return 0;
}

const char* verdict(bool ok) { return ok ? "ok" : "MISSED"; }

// --quick: per-seed totals of 1 and 4 sensors for the listed motions (comma-separated), and
// their mean error over reported sigma; nothing else. Returns the exit status.
int run_quick(const std::string& list, int seeds, double duration_s) {
  for (std::size_t start = 0; start <= list.size();) {
    const std::size_t comma = std::min(list.find(',', start), list.size());
    const std::string motion = list.substr(start, comma - start);
    start = comma + 1;
    if (!motion_from_spec(motion)) {
      std::fprintf(
          stderr,
          "--quick: unknown motion '%s' (rest, moderate, fast, tumble or KIND:RATE_DPS:ACCEL_MPS2:BW_HZ[:RAMP_S])\n",
          motion.c_str());
      return 2;
    }
    const Config told = base_config(1, motion, 101, g_bias_dps);
    const imu::daemon::SensorTiming t = imu::daemon::resolved_timing(told, 0);
    std::printf("%-9s filter told: gyro delay %.2f ms, accel delay %.2f ms, field age %.2f ms\n", motion.c_str(),
                1e3 * t.gyro_delay_s, 1e3 * t.accel_delay_s, 1e3 * t.mag_age_s);
    for (int n : {1, 4}) {
      double sum = 0.0;
      std::array<double, 4> ratio{};  // error / sigma: world x, y, z, total
      std::printf("%-9s %d sensor(s):", motion.c_str(), n);
      for (int sd = 0; sd < seeds; ++sd) {
        const RunResult r = run(base_config(n, motion, static_cast<std::uint64_t>(101 + sd), g_bias_dps), duration_s);
        sum += r.rmse.total_deg;
        for (std::size_t a = 0; a < 3; ++a) ratio[a] += r.sigma.axis[a] / seeds;
        ratio[3] += r.sigma.total / seeds;
        std::printf(" %7.3f", r.rmse.total_deg);
      }
      std::printf("  mean %.3f°  error/sigma x %.2f y %.2f z %.2f total %.2f\n", sum / seeds, ratio[0], ratio[1],
                  ratio[2], ratio[3]);
      std::fflush(stdout);
    }
  }
  return 0;
}

// Quantised only (no white noise: chips quieter than one LSB): identical consecutive readings
// must not be taken for frozen registers, stuck channels or re-sent fields. At rest every
// reading repeats; in pure translation the gyro and the field do.
void print_quantised_only(int seeds, double duration_s) {
  std::printf("no white noise (quantised only): RMS error (target <= 0.5°) and cycles without a fused gyro (0)\n");
  for (const char* motion : {"rest", "moderate", "translation:0:2:0.5"}) {
    std::printf("  %-20s", motion);
    bool ok = true;
    for (const int n : {1, 4}) {
      const MeanResult quiet =
          mean_result([&](std::uint64_t seed) { return without_white_noise(base_config(n, motion, seed, 2.5)); }, seeds,
                      duration_s);
      std::printf("  %d sensor(s) %.3f° %ld", n, quiet.total_deg, quiet.rows_without_gyro);
      ok = ok && quiet.total_deg <= 0.5 && quiet.rows_without_gyro == 0;
    }
    std::printf("  %s\n", verdict(ok));
  }
}

// The calibration exact, but declared otherwise (fusion.mag_heading_residual_deg): the home dip
// then walks as the board turns, and the field's dip corrects the tilt only over the short term.
void print_declared_residual(int seeds, double duration_s) {
  std::printf("field's calibration residual declared (the tables: 0), 1 / 4 sensors, four against one:\n");
  for (const double residual_deg : {0.0, 0.25, 1.0}) {
    std::printf("  %4.2f°", residual_deg);
    for (const char* motion : {"moderate", "fast"}) {
      const auto mean_of = [&](int sensors) {
        const auto declared = [&](std::uint64_t seed) {
          Config c = base_config(sensors, motion, seed, 2.5);
          c.fusion.mag_heading_residual_deg = residual_deg;
          return c;
        };
        return mean_result(declared, seeds, duration_s).total_deg;
      };
      const double one = mean_of(1), four = mean_of(4);
      std::printf("   %-8s %.3f° / %.3f° (%.2f)", motion, one, four, four / one);
    }
    std::printf("\n");
  }
}

// 1 + 2: the three motions with 1 to 4 sensors against the targets, and the tumble (no accuracy
// target: the motion whose heading and field age are hardest to tell apart), how honest the 4
// sensors' reported sigma is, the quantised-only run and the declared-residual table. Returns the
// three motions' 4-sensor means.
std::array<double, 3> print_motion_table(int seeds, double duration_s) {
  struct Row {
    const char* motion;
    double target_deg;  // <= 0: none
  };
  const Row rows[] = {{"rest", 0.03}, {"moderate", 0.20}, {"fast", 0.45}, {"tumble", 0.0}};
  std::array<double, 3> four{};
  std::printf("%-10s %10s %10s %10s %10s   %-18s %s\n", "motion", "1 sensor", "2 sensors", "3 sensors", "4 sensors",
              "target (4 sensors)", "error/sigma (4; 0.7-1.4)");
  for (std::size_t m = 0; m < std::size(rows); ++m) {
    double r[4];
    MeanResult all4;
    for (int n = 1; n <= 4; ++n) {
      const MeanResult mr = mean_result(n, rows[m].motion, seeds, duration_s, 2.5);
      r[n - 1] = mr.total_deg;
      if (n == 4) all4 = mr;
    }
    if (m < four.size()) four[m] = r[3];
    char target[32] = "none";
    if (rows[m].target_deg > 0.0)
      std::snprintf(target, sizeof target, "<= %.2f° %s", rows[m].target_deg, verdict(r[3] <= rows[m].target_deg));
    const int width = rows[m].target_deg > 0.0 ? 21 : 20;  // "°" is two bytes
    std::printf("%-10s %9.3f° %9.3f° %9.3f° %9.3f°   %-*s %.2f %s\n", rows[m].motion, r[0], r[1], r[2], r[3], width,
                target, all4.sigma_ratio, verdict(all4.sigma_ratio >= 0.7 && all4.sigma_ratio <= 1.4));
  }
  print_quantised_only(seeds, duration_s);
  print_declared_residual(seeds, duration_s);
  return four;
}

// 4: a faulty sensor (imu1) for the middle third of a moderate run, against the clean run.
void print_faulty_sensor(double clean, int seeds, double duration_s) {
  std::printf("\none faulty sensor (imu1) from %.0f s to %.0f s, moderate motion, 4 sensors:\n", duration_s / 3.0,
              2.0 * duration_s / 3.0);
  const std::pair<FaultKind, const char*> kinds[] = {{FaultKind::bias_step, "bias_step (0.05 rad/s)"},
                                                     {FaultKind::spikes, "spikes (2 %, 10 rad/s, 50 m/s^2)"},
                                                     {FaultKind::stuck, "stuck registers"},
                                                     {FaultKind::disconnect, "disconnect"}};
  for (const auto& [kind, label] : kinds) {
    FaultSpec f;
    f.sensor = 1;
    f.kind = kind;
    f.start_s = duration_s / 3.0;
    f.end_s = 2.0 * duration_s / 3.0;
    const double with = mean_total(4, "moderate", seeds, duration_s, 2.5, {f});
    std::printf("  %-34s %8.3f° (clean %.3f°): growth %+.3f° (target < 0.1°) %s\n", label, with, clean, with - clean,
                verdict(with - clean < 0.1));
  }
}

// 4b: a magnet fixed to the board (3 cm above the grid's middle, 15 µT at the board's origin;
// every sensor sees it by its own distance) for the middle third of a moderate run, with the
// field's offset fitted out (the config's fusion.magnetic_rejection.offset_window_s) and without.
void print_attached_magnet(double clean, int seeds, double duration_s) {
  FaultSpec f;
  f.sensor = -1;
  f.kind = FaultKind::mag_disturbance;
  f.start_s = duration_s / 3.0;
  f.end_s = 2.0 * duration_s / 3.0;
  f.magnitude = 15.0;
  f.direction = Vec3(0.3, -0.2, 1.0);
  f.source_position_m = Vec3(0.0127, 0.0178, 0.03);
  std::printf(
      "\na magnet fixed to the board from %.0f s to %.0f s (15 uT at the origin), moderate motion, 4 sensors:\n",
      f.start_s, f.end_s);
  const double window_s = g_config.fusion.magnetic_rejection.offset_window_s;
  for (const double w : {window_s, 0.0}) {
    const MeanResult m = mean_result(
        [&](std::uint64_t seed) {
          Config c = base_config(4, "moderate", seed, 2.5);
          c.sim.params().faults = {f};
          c.fusion.magnetic_rejection.offset_window_s = w;
          return c;
        },
        seeds, duration_s);
    std::printf("  offset_window_s %-5g %8.3f° (clean %.3f°): growth %+.3f°  error/sigma %.2f\n", w, m.total_deg, clean,
                m.total_deg - clean, m.sigma_ratio);
  }
}

// 5: cost of the filter update, on preloaded samples of a moderate run.
void print_filter_cost(double duration_s) {
  std::printf("\nfilter cost (BoardEstimator::update, CPU time, preloaded moderate-motion samples):\n");
  for (int n : {1, 4}) {
    const Config c = base_config(n, "moderate", 101, 2.5);
    const RunResult r = run(c, duration_s, true);
    const imu::fusion::BoardEstimatorParams params = imu::daemon::estimator_params_from_config(c);
    // Each repetition on a fresh estimator: a reset filter would still leave the array with the
    // last repetition's clock, and the samples' time starts over. The run's calibration too: raw
    // samples into an identity calibration read the hard iron as a disturbed field, and the
    // estimator timed would skip its magnetometer updates.
    const int reps = 5;
    double cpu_s = 0.0;
    double sink = 0.0;
    long mag_fused = 0;
    for (int rep = 0; rep < reps; ++rep) {
      imu::fusion::BoardEstimator est(params);
      for (std::size_t k = 0; k < r.calibrations.size(); ++k)
        est.set_calibration(static_cast<int>(k), r.calibrations[k]);
      const double c0 = thread_cpu_s();
      for (const auto& s : r.samples) {
        const imu::fusion::AttitudeEstimate& e =
            est.update(std::span<const ImuSample>(s.data(), static_cast<std::size_t>(n)));
        sink += e.q_world_from_board.w();
        mag_fused += e.mag_unused ? 0 : 1;
      }
      cpu_s += thread_cpu_s() - c0;
    }
    const double updates = static_cast<double>(reps) * static_cast<double>(r.samples.size());
    const double ns = 1e9 * cpu_s / updates;
    const double target_ns = n == 1 ? 600.0 : 500.0;  // per sensor sample, as estimator_benchmark's
    // The share of updates that fused the field: the timed work is the accuracy runs' work.
    std::printf(
        "  %d sensor(s): %7.0f ns per update, %5.0f ns per sensor sample (target <= %.0f) %s; field fused in %.0f %% "
        "of updates%s\n",
        n, ns, ns / n, target_ns, verdict(ns / n <= target_ns), 100.0 * static_cast<double>(mag_fused) / updates,
        sink == 12345.0 ? " " : "");
  }
}

// 6: magnetometer calibration on a tumble, checked on a second recording of the same sensor.
void print_mag_calibration() {
  Config c = base_config(1, "tumble", 7, 2.5);
  c.sim.params().errors.mag_hard_iron_uT = 60.0;
  c.sim.params().errors.mag_soft_iron = 0.15;
  std::vector<Vec3> fit_field;
  Vec3 true_hard;
  Mat3 true_soft;
  {
    SimulatedDaemonRun sim(c);  // identity calibration: the record holds the raw field
    for (long i = 0; i < static_cast<long>(60.0 * c.fusion.rate_hz); ++i) {
      sim.step();
      const auto s = sim.last_samples()[0];
      if (s.has_mag) fit_field.push_back(s.field_uT);
    }
    true_hard = sim.physics().error_state(0).hard_iron_uT;
    true_soft = sim.physics().error_state(0).soft_iron_correction;
  }
  const imu::fusion::MagFitResult fit = imu::fusion::fit_mag_calibration(fit_field);
  // The second recording: the same sensor (same seed: same turn-on draws), other motion.
  Config c2 = c;
  c2.sim.params().motion = *imu::hal::sim::motion_preset("moderate");
  SimulatedDaemonRun sim2(c2);
  const bool same_sensor = (sim2.physics().error_state(0).hard_iron_uT - true_hard).norm() < 1e-12;
  double sum_sq = 0.0, sum_n = 0.0, sum_n2 = 0.0;
  std::size_t count = 0;
  for (long i = 0; i < static_cast<long>(60.0 * c.fusion.rate_hz); ++i) {
    sim2.step();
    const auto s = sim2.last_samples()[0];
    if (!s.has_mag || !fit.ok()) continue;
    // Direction error of the fitted calibration against the exact one on the same reading:
    // the calibration's own error, free of the sample's timing.
    const Vec3 m_fit = fit.soft_iron * (s.field_uT - fit.hard_iron_uT);
    const Vec3 m_true = true_soft * (s.field_uT - true_hard);
    const double ang = std::atan2(m_fit.cross(m_true).norm(), m_fit.dot(m_true));
    sum_sq += ang * ang;
    sum_n += m_fit.norm();
    sum_n2 += m_fit.squaredNorm();
    ++count;
  }
  const double nc = static_cast<double>(std::max<std::size_t>(count, 1));
  const double dir_rms_deg = imu::fusion::rad_to_deg(std::sqrt(sum_sq / nc));
  const double mean_n = sum_n / nc;
  const double spread = std::sqrt(std::max(0.0, sum_n2 / nc - mean_n * mean_n)) / mean_n;
  std::printf(
      "\nmagnetometer calibration (tumble 60 s, hard iron |b| = %.1f uT, soft iron up to 15 %%): fit %s, "
      "residual %.3f uT, coverage %.2f\n",
      true_hard.norm(), imu::fusion::to_string(fit.status), fit.residual_uT, fit.coverage.fraction);
  std::printf(
      "  on a second recording (moderate motion, %zu samples%s): direction RMS %.3f° (target <= 0.7°) %s, "
      "norm spread %.2f %% (target <= 1.2 %%; the AK8963's own 0.6 uT noise alone gives ~%.2f %%) %s\n",
      count, same_sensor ? "" : ", WARNING: other sensor draws", dir_rms_deg, verdict(dir_rms_deg <= 0.7),
      100.0 * spread, 100.0 * 0.6 / mean_n, verdict(spread <= 0.012));
}

}  // namespace

int main(int argc, char** argv) {
  int seeds = 3;
  double duration_s = 60.0;
  std::string quick, diagnose_motion;  // options act after all of them are read
  int diagnose_sensors = 1;
  std::uint64_t diagnose_seed = 101;
  std::string config_path;
  std::vector<std::string> assignments;  // --set KEY=VALUE, in command-line order
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--seeds" && i + 1 < argc) {
      seeds = std::max(1, std::atoi(argv[++i]));
    } else if (a == "--duration" && i + 1 < argc) {
      duration_s = std::max(kSkip_s + 5.0, std::atof(argv[++i]));
    } else if (a == "--config" && i + 1 < argc) {
      config_path = argv[++i];
    } else if (a == "--set" && i + 1 < argc) {
      assignments.emplace_back(argv[++i]);
    } else if (a == "--motion-start" && i + 1 < argc) {
      g_motion_start_s = std::atof(argv[++i]);
    } else if (a == "--motion-model" && i + 1 < argc) {
      assignments.push_back(std::string("fusion.motion_model=") + argv[++i]);  // validated with --set's
    } else if (a == "--timing-error" && i + 1 < argc) {
      if (!parse_timing_error(argv[++i])) {
        std::fprintf(stderr, "--timing-error: expected gyro|accel|mag=SECONDS, got '%s'\n", argv[i]);
        return 2;
      }
    } else if (a == "--bias" && i + 1 < argc) {
      g_bias_dps = std::atof(argv[++i]);
    } else if (a == "--quick" && i + 1 < argc) {
      quick = argv[++i];
    } else if (a == "--diagnose" && i + 3 < argc) {
      diagnose_motion = argv[i + 1];
      diagnose_sensors = std::clamp(std::atoi(argv[i + 2]), 1, 4);
      diagnose_seed = static_cast<std::uint64_t>(std::atoll(argv[i + 3]));
      i += 3;
    } else {
      std::fprintf(stderr,
                   "usage: sim_accuracy_benchmark [--config FILE] [--set KEY=VALUE ...] [--seeds N] [--duration S] "
                   "[--motion-model free|bounded|auto] [--bias DPS] [--motion-start S] "
                   "[--timing-error gyro|accel|mag=SECONDS ...] [--diagnose MOTION SENSORS SEED "
                   "| --quick MOTION[,MOTION...]]\n");
      return 2;
    }
  }
  try {
    if (!config_path.empty()) g_config = imu::daemon::load_config(config_path);
    g_config = imu::daemon::with_overrides(g_config, assignments);
  } catch (const imu::daemon::ConfigError& e) {
    std::fprintf(stderr, "sim_accuracy_benchmark: %s\n", e.what());
    return imu::kExitConfig;
  }
  if (!timing_told_is_an_age()) {
    std::fprintf(stderr, "--timing-error: a delay or field age told below 0 s\n");
    return 2;
  }
  if (!quick.empty()) return run_quick(quick, seeds, duration_s);
  if (!diagnose_motion.empty() && !motion_from_spec(diagnose_motion)) {
    std::fprintf(stderr, "--diagnose: unknown motion '%s'\n", diagnose_motion.c_str());
    return 2;
  }
  if (!diagnose_motion.empty()) return diagnose(diagnose_motion, diagnose_sensors, diagnose_seed, duration_s);
  const double c_start = thread_cpu_s();
  std::printf(
      "Simulated thesis board, 100 Hz, DLPF 41 Hz, datasheet noise; gyro turn-on bias +-2.5 dps uncalibrated;\n"
      "accel/mag errors of the datasheet preset, exactly calibrated. Total RMS error after %.0f s, mean of %d "
      "seeds x %.0f s.\n\n",
      kSkip_s, seeds, duration_s);

  const std::array<double, 3> four = print_motion_table(seeds, duration_s);

  // 3: four against one at rest without gyro bias.
  const double one_nb = mean_total(1, "rest", seeds, duration_s, 0.0);
  const double four_nb = mean_total(4, "rest", seeds, duration_s, 0.0);
  std::printf(
      "\nrest, no gyro bias: 1 sensor %.4f°, 4 sensors %.4f°, ratio %.2f (target <= 0.60, independent limit 0.50) %s\n",
      one_nb, four_nb, four_nb / one_nb, verdict(four_nb / one_nb <= 0.6));

  print_faulty_sensor(four[1], seeds, duration_s);
  print_attached_magnet(four[1], seeds, duration_s);

  print_filter_cost(duration_s);

  print_mag_calibration();
  std::printf("\nbenchmark CPU time %.1f s\n", thread_cpu_s() - c_start);
  return 0;
}
