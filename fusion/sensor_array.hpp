// The multi-IMU combination: N calibrated samples (each in its own sensor's axes) become one
// virtual sensor at the board origin, in board axes, plus the health of every sensor.
//
// Per cycle and quantity (gyro, accelerometer, magnetometer): rotate into board axes, remove
// each sensor's relative bias β_k (and, for the accelerometers, the lever-arm terms), vote the
// sensors against each other (fusion/sensor_voting.hpp), watch each for stuck values, bias
// steps and dropouts, and combine the fused ones by inverse-variance weights. One sensor runs
// the same steps with nothing to compare with. The derivations (lever arms and ω̇, noise
// weighting, relative-bias learning, the vote and its χ² gates, stuck/spike/step detection,
// readmission) are in docs/design/sensor-array.md.
//
// Real-time: combine() does no allocation, throws nothing and has no clock: time comes from
// the samples' t_s. Params, State and the health records are plain values.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include "fusion/rotation.hpp"
#include "fusion/sensor_voting.hpp"
#include "fusion/types.hpp"

namespace imu::fusion {

enum class Quantity : std::uint8_t { gyro = 0, accel = 1, mag = 2 };
inline constexpr int kQuantityCount = 3;

// A std::array of zero vectors (Eigen's default constructor leaves a Vec3 uninitialised,
// even under value-initialisation `{}`).
template <std::size_t N>
std::array<Vec3, N> zero_vectors() {
  std::array<Vec3, N> a;
  a.fill(Vec3::Zero());
  return a;
}

// ---- Geometry and noise figures ------------------------------------------------------------

struct SensorGeometry {
  Vec3 position_m = Vec3::Zero();               // board frame, from the board origin
  Mat3 R_board_from_sensor = Mat3::Identity();  // v_board = R · v_sensor
};

// From the config's position_m and rotation_deg [yaw, pitch, roll]: R = Rz(yaw)·Ry(pitch)·Rx(roll).
inline SensorGeometry sensor_geometry(const Vec3& position_m, double yaw_deg, double pitch_deg, double roll_deg) {
  return SensorGeometry{position_m,
                        rotation_from_yaw_pitch_roll(deg_to_rad(yaw_deg), deg_to_rad(pitch_deg), deg_to_rad(roll_deg))};
}

// Per-axis white-noise variance of one sample.
struct SensorNoise {
  double gyro_var_radps2 = 0.0;   // (rad/s)²
  double accel_var_mps2sq = 0.0;  // (m/s²)²
  double field_var_uT2 = 0.0;     // µT²
};

// Datasheet densities turned into per-sample variances: σ² = density² · bandwidth (the
// digital low-pass's bandwidth stands for the noise-equivalent bandwidth).
constexpr SensorNoise sensor_noise_from_density(double gyro_density_dps_rthz, double accel_density_ug_rthz,
                                                double mag_noise_uT, double gyro_bandwidth_hz,
                                                double accel_bandwidth_hz) {
  const double g = deg_to_rad(gyro_density_dps_rthz);
  const double a = accel_density_ug_rthz * 1e-6 * kStandardGravity_mps2;
  return SensorNoise{g * g * gyro_bandwidth_hz, a * a * accel_bandwidth_hz, mag_noise_uT * mag_noise_uT};
}

// MPU-9250 (gyro 0.01 °/s/√Hz, accel 300 µg/√Hz) with the DLPF at 41 Hz, AK8963 0.6 µT:
// gyro 1.25e-6 (rad/s)² (σ 1.1e-3 rad/s), accel 3.55e-4 (m/s²)² (σ 0.019 m/s²), mag 0.36 µT².
inline constexpr double kMpu9250DefaultBandwidth_hz = 41.0;
inline constexpr SensorNoise kMpu9250Noise =
    sensor_noise_from_density(0.01, 300.0, 0.6, kMpu9250DefaultBandwidth_hz, kMpu9250DefaultBandwidth_hz);

constexpr std::array<SensorNoise, kMaxSensors> same_noise_for_all(const SensorNoise& noise) {
  std::array<SensorNoise, kMaxSensors> all{};
  for (auto& n : all) n = noise;
  return all;
}

// Full scale of a chip's outputs, for the stuck test's quantisation step: one LSB is
// range / kFullScaleCounts (16-bit gyro and accelerometer); the AK8963's is fixed.
inline constexpr double kFullScaleCounts = 32768.0;
struct SensorRange {
  double gyro_range_radps = deg_to_rad(2000.0);           // config: the sensor's gyro_range_dps
  double accel_range_mps2 = 8.0 * kStandardGravity_mps2;  // config: the sensor's accel_range_g
  double field_lsb_uT = 0.15;                             // AK8963, 16-bit output
};

// ---- Parameters ----------------------------------------------------------------------------

// Detection and learning figures of one quantity (the same for every sensor).
struct ChannelParams {
  // Per-sample outlier test, χ² with 3 dof of the residual against the others. 25: a
  // Gaussian sample fails once in 60 000.
  double reject_chi2 = 25.0;
  // And the residual's norm must exceed this (rad/s, m/s², µT; 0 = χ² alone): the config's
  // fusion.fault_detection.{gyro,accel,mag}_tolerance_*, an absolute floor under the χ² tests.
  double tolerance = 0.0;
  // Bias-step test on the exponential mean of the residual (χ² of that mean, 3 dof).
  double step_chi2 = 25.0;
  double step_time_constant_s = 0.2;
  // Stuck: this many consecutive bit-identical samples spanning at least this long (config
  // fusion.fault_detection.stuck_sample_count for the gyro and accelerometer).
  int stuck_sample_count = 10;
  double stuck_min_duration_s = 0.0;
  // Health turns `missing` after no sample for this long (the mask drops it at once).
  double missing_timeout_s = 0.1;
  // Relative-bias tracking time constant once the first warmup_samples are averaged.
  double bias_time_constant_s = 10.0;
  bool learn_relative_bias = true;
};

enum class AngularAccelMethod : std::uint8_t {
  gyro_derivative,      // ω̇ from the combined gyro only
  accel_least_squares,  // ω̇ from the accelerometers (gyro derivative only where unobservable)
  joint,                // both, weighted by their variances
};

struct SensorArrayParams {
  int sensor_count = 1;  // 1..kMaxSensors; sensor k = k-th config entry
  std::array<SensorGeometry, kMaxSensors> geometry{};
  std::array<SensorNoise, kMaxSensors> noise = same_noise_for_all(kMpu9250Noise);
  std::array<SensorRange, kMaxSensors> range{};  // MPU-9250 at 2000 °/s and 8 g by default
  // Variance of the instant each sensor's gyro reading was sampled at, about the one its delay
  // states, s²: an output register read at instants unrelated to the chip's own output clock
  // holds a sample uniformly 0 to one output period old (T²/12). The combined reading's is
  // that of the vote's weighted mean of the fused sensors (BoardSample::gyro_time_var_s2).
  std::array<double, kMaxSensors> gyro_time_var_s2{};

  ChannelParams gyro{};
  ChannelParams accel{.bias_time_constant_s = 30.0};
  // The AK8963 may run slower than the gyro (8 Hz, upsampled by a reader): a longer stuck
  // span and dropout timeout.
  ChannelParams mag{
      .stuck_sample_count = 25, .stuck_min_duration_s = 0.3, .missing_timeout_s = 0.5, .bias_time_constant_s = 30.0};

  // The accelerometers' relative biases are tracked (after the warmup) only while the board
  // turns slower than this: the lever-arm model's errors grow with ω² and ω̇.
  double accel_bias_max_rate_radps = 1.0;

  AngularAccelMethod angular_accel_method = AngularAccelMethod::joint;
  // Optional first-order low-pass of the gyro derivative (0 = off). Off by default: its lag
  // costs more than its noise reduction saves once the board turns.
  double angular_accel_lowpass_hz = 0.0;
  // Added to the gyro derivative's noise variance in the joint solve: what the backward
  // difference's truncation (≈ ω⃛·dt²/3) may add under brisk motion.
  double angular_accel_model_var_radps2sq = 0.01;
  // Samples further apart than this are not differentiated (and break the history).
  double max_gap_s = 0.1;

  int warmup_samples = 50;  // cycles of bias learning, without voting, at the start
  int exclude_after_rejections = 3;
  double suspect_clear_s = 0.5;    // clean samples this long end a suspect episode
  double recovery_time_s = 1.0;    // agreement this long readmits an excluded sensor (config key)
  double relearn_after_s = 20.0;   // excluded this long: learn its β afresh (<= 0: never)
  double attribution_ratio = 4.0;  // two-sensor jump rule, see fusion/sensor_voting.hpp

  // Measured noise scale: exponential mean of χ²/3 of the fused sensors' residuals (1 when
  // the noise figures are right). Scales the thresholds and the reported variances.
  double noise_scale_time_constant_s = 10.0;  // <= 0: fixed at 1
  double max_noise_scale = 100.0;

  // Optionally pulls the weighted mean of the fused sensors' β back to zero. Off by default:
  // it moves the output by up to |β_k|/(N−1), the step the relative biases avoid.
  double recenter_time_constant_s = 0.0;  // <= 0: never
};

// nullptr when the params are usable, else a static message naming the first problem.
const char* validate(const SensorArrayParams& params);

// ---- Health --------------------------------------------------------------------------------

enum class SensorState : std::uint8_t {
  ok,        // fused
  suspect,   // fused, but rejected recently or in an unresolved two-sensor disagreement
  excluded,  // not fused until it agrees again for recovery_time_s
  missing,   // no sample for missing_timeout_s (or never any)
};

enum class FaultKind : std::uint8_t {
  none,
  outlier,       // samples failed the per-sample test (spikes, large steps, wrong values)
  bias_step,     // the residual's mean moved (a step too small for single samples)
  stuck,         // identical values
  dropout,       // samples missing
  disagreement,  // two sensors disagree and neither can be blamed
  learning,      // first seen after the warmup: its relative bias is being learned
};

const char* to_string(SensorState state);
const char* to_string(FaultKind kind);

struct ChannelHealth {
  SensorState state = SensorState::missing;
  FaultKind fault = FaultKind::none;       // why it is not ok (none when ok)
  FaultKind last_fault = FaultKind::none;  // the latest fault ever seen
  bool seen = false;                       // has ever delivered a sample
  bool fused = false;                      // contributed to the latest output
  std::uint32_t rejections = 0;            // samples rejected, in total
  std::uint32_t episode_rejections = 0;    // in the current suspect episode
  std::uint32_t exclusions = 0;            // times excluded
  std::uint32_t consecutive_agreements = 0;
  double residual_chi2 = 0.0;    // latest per-sample χ² / noise scale (0: no reference)
  double step_chi2 = 0.0;        // latest bias-step χ² / noise scale
  Vec3 residual = Vec3::Zero();  // latest y_k − mean of the others, board frame
  // Its share of the combined value, 0-1, over about the last second: its inverse-variance weight
  // over the sum of the fused sensors' (0 while not fused; the shares add up to 1 while some are
  // fused every cycle). A sensor noisier than its peers, or off them by more than its noise, has
  // less.
  double fused_share = 0.0;
  double last_sample_t_s = 0.0;
  double state_since_t_s = 0.0;
  double fault_t_s = 0.0;        // when last_fault was raised
  double agree_since_t_s = 0.0;  // start of the current agreement run
};

struct SensorHealth {
  // Overall, from the gyro and accelerometer it has delivered (a sensor with neither: its
  // magnetometer's state): missing if both are missing; excluded if either is excluded or
  // missing; suspect if any channel is suspect or the magnetometer is excluded or missing;
  // else ok.
  SensorState state = SensorState::missing;
  std::array<ChannelHealth, kQuantityCount> channel{};  // indexed by Quantity
};

// ---- State ---------------------------------------------------------------------------------

struct ChannelState {
  ChannelHealth health;
  Vec3 relative_bias = Vec3::Zero();  // β, board frame
  Vec3 step_mean = Vec3::Zero();      // fast mean of the (clipped) residual
  // The step mean's square beyond what the step test allows the noise, per axis (the
  // quantity's unit squared): an error the sensor shows but nothing explains, added to its
  // variance in the next cycle's weighting. Zero while the step test passes.
  double step_excess_var = 0.0;
  std::uint32_t learn_count = 0;  // samples in the running mean of β
  bool relearning = false;
  bool stuck = false;
  Vec3 last_raw = Vec3::Zero();  // sensor axes, for the stuck test
  bool has_last_raw = false;
  std::uint32_t identical_count = 1;  // length of the current run of identical samples
  double identical_since_t_s = 0.0;
  double change_rate = 0.0;               // mean fraction of samples that differ from the last
  double change_rate_at_run_start = 0.0;  // its value when the current run began
  Vec3 run_reference = Vec3::Zero();      // the others' mean (board, before β) when the run
  std::uint32_t run_reference_mask = 0;   // began, and which others it is of (0: none)
  // The sensor's own recent corrected values, oldest first (two-sensor attribution).
  std::array<Vec3, 2> history = zero_vectors<2>();
  std::array<double, 2> history_t_s{};
  int history_count = 0;
};

struct SensorArrayState {
  std::array<std::array<ChannelState, kQuantityCount>, kMaxSensors> channel{};
  std::array<double, kQuantityCount> noise_scale{1.0, 1.0, 1.0};
  std::array<double, kQuantityCount> noise_scale_mean{1.0, 1.0, 1.0};  // unclamped
  std::array<std::uint32_t, kQuantityCount> warmup_cycles{};
  // Combined rate history for ω̇ (oldest first).
  std::array<Vec3, 3> rate_history = zero_vectors<3>();
  std::array<double, 3> rate_history_t_s{};
  int rate_history_count = 0;
  Vec3 angular_accel_gyro_radps2 = Vec3::Zero();  // from the gyro (filtered if configured)
  double angular_accel_gyro_var = 0.0;            // per axis; 0 = unknown
  bool angular_accel_gyro_valid = false;
  Vec3 angular_accel_radps2 = Vec3::Zero();  // as used for the last accelerometer output
  Vec3 last_rate_radps = Vec3::Zero();
  bool has_last_rate = false;
  double last_t_s = 0.0;
  bool has_time = false;
  std::uint64_t cycles = 0;
};

// ---- The combiner --------------------------------------------------------------------------

class SensorArray {
 public:
  // Params that fail validate() are used anyway with sensor_count clamped to 1..kMaxSensors;
  // check validate() first.
  explicit SensorArray(const SensorArrayParams& params = {});

  // Forget everything learned (relative biases, health, history).
  void reset();
  // Forget sensor k's learned relative bias of one quantity (its calibration changed, and β_k
  // was learned relative to the old one); health and history are kept.
  void forget_relative_bias(int sensor, Quantity q) noexcept;

  // One sampling cycle: samples[k] is sensor k (missing quantities have has_* false; a
  // shorter span means the rest are missing, entries beyond sensor_count are ignored). The
  // cycle's time is the mean t_s of the samples that carry anything; with none, the latest
  // t_s given (callers should stamp absent samples too, so dropout timers advance).
  BoardSample combine(std::span<const ImuSample> samples) noexcept;

  const SensorArrayParams& params() const { return params_; }
  const SensorArrayState& state() const { return state_; }
  void set_state(const SensorArrayState& state) { state_ = state; }

  SensorHealth health(int sensor) const;
  SensorState sensor_state(int sensor) const { return health(sensor).state; }

  // β_k of one quantity, board frame (gyro rad/s, accel m/s², mag µT).
  Vec3 relative_bias_board(int sensor, Quantity q) const;
  // Sensor k's whole gyro bias in its own axes, given the common bias the EKF estimated for
  // the combined output (board axes): R_kᵀ (common + β_k).
  Vec3 gyro_bias_sensor_radps(int sensor, const Vec3& common_bias_board_radps) const;
  // ω̇ used for the latest accelerometer output (board frame).
  Vec3 angular_accel_radps2() const { return state_.angular_accel_radps2; }

 private:
  struct Cycle;           // the samples and the clock of one combine()
  struct QuantityInput;   // one quantity's values as the vote sees them
  struct QuantityOutput;  // its vote and combined value
  struct QuantityCycle;   // the figures one quantity's steps share
  struct AccelTransport;  // the accelerometers' lever-arm terms

  // The cycle, quantity by quantity.
  void advance_clock(Cycle& cycle) noexcept;
  QuantityInput rotated_input(const Cycle& cycle, Quantity q) const noexcept;
  Vec3 combine_gyro(const Cycle& cycle, BoardSample& out, bool& valid) noexcept;
  void update_angular_accel(double t_s, const Vec3& rate_radps, double rate_var) noexcept;
  void combine_accel(const Cycle& cycle, const Vec3& omega, bool gyro_valid, BoardSample& out) noexcept;
  QuantityInput accel_input(const Cycle& cycle, const Vec3& omega, AccelTransport& tr) const noexcept;
  void accel_at_origin(const AccelTransport& tr, const QuantityOutput& res, BoardSample& out) noexcept;
  void combine_mag(const Cycle& cycle, BoardSample& out) noexcept;

  // One quantity: its own checks, the vote, attribution, health, learning, in that order.
  QuantityOutput process_quantity(Quantity q, const QuantityInput& in, double t_s, double dt_s) noexcept;
  // The variance of the consensus's sample instant (gyro_time_var_s2 through the vote's weights).
  double consensus_time_var(const QuantityCycle& cy, const VoteResult& vote) const noexcept;
  QuantityCycle begin_quantity(Quantity q, double t_s, double dt_s) const noexcept;
  static std::span<const VoteCandidate> voters(const QuantityCycle& cy);
  int update_presence(const QuantityInput& in, const QuantityCycle& cy) noexcept;
  void detect_stuck(const QuantityInput& in, const QuantityCycle& cy) noexcept;
  double coarsest_lsb(const QuantityInput& in, const QuantityCycle& cy) const noexcept;
  void build_candidates(const QuantityInput& in, QuantityCycle& cy) noexcept;
  VoteResult vote_quantity(const QuantityInput& in, QuantityCycle& cy) noexcept;
  bool take_back_returning(const QuantityInput& in, QuantityCycle& cy) noexcept;
  void readmit_fused(const VoteResult& result, const QuantityCycle& cy) noexcept;
  VoteResidual residual_of(int k, QuantityCycle& cy, const QuantityOutput& out) noexcept;
  void measure_residuals(const QuantityInput& in, QuantityCycle& cy, const QuantityOutput& out) noexcept;
  void attribute_bias_step(const QuantityInput& in, QuantityCycle& cy, QuantityOutput& out) noexcept;
  // Sensor k's bias-step mean passes: its χ² within the gate, or its norm within the tolerance.
  bool step_within_limits(const QuantityCycle& cy, int k) const noexcept;
  int largest_failing_step(const QuantityCycle& cy, const QuantityOutput& out) const noexcept;
  int blame_one_of_two(const QuantityCycle& cy, QuantityOutput& out) const noexcept;
  void exclude_for_bias_step(int blamed, const QuantityInput& in, QuantityCycle& cy, QuantityOutput& out) noexcept;
  void update_health(const QuantityInput& in, const QuantityCycle& cy, const QuantityOutput& out) noexcept;
  void readmit_or_relearn(int k, bool agree, const QuantityCycle& cy) noexcept;
  void learn_relative_biases(const QuantityInput& in, const QuantityCycle& cy, const QuantityOutput& out) noexcept;
  void update_noise_scale(const QuantityCycle& cy, const QuantityOutput& out) noexcept;
  void recenter_relative_biases(const QuantityInput& in, const QuantityCycle& cy) noexcept;
  void end_warmup(const QuantityCycle& cy) noexcept;
  int count() const { return params_.sensor_count; }

  SensorArrayParams params_;
  SensorArrayState state_;
};

}  // namespace imu::fusion
