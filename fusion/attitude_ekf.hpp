// Error-state (multiplicative) extended Kalman filter for attitude and heading from a gyro, an
// accelerometer and a magnetometer (Sola 2017; Markley 2003). Shaped like VQF / x-io Fusion: a
// Params struct of plain groups with documented defaults, a plain State that can be copied out
// and restored for an identical continuation, one update function per sensor, no allocation,
// no exceptions, no clock. The filter runs in ENU; the output frame is a parameter.
//
// Where each part lives (docs/design/attitude-filter.md has the derivations):
//   attitude_ekf.cpp          state, initialisation, reset, correction, estimate
//   attitude_ekf_predict.cpp  gyro propagation and covariance
//   attitude_ekf_accel.cpp    low-passed gravity-direction update, gating, recovery
//   attitude_ekf_bounded.cpp  the bounded-motion model's accelerometer update
//   attitude_ekf_mag.cpp      heading and dip updates
//   bounded_motion_states.*   error-state layout, states 6-9 per motion model
//   rest_detector.*, mag_disturbance_detector.*
#pragma once

#include <Eigen/Core>
#include <cstdint>

#include "fusion/attitude_ekf_history.hpp"
#include "fusion/bounded_motion_states.hpp"
#include "fusion/mag_disturbance_detector.hpp"
#include "fusion/mag_offset_tracker.hpp"
#include "fusion/rest_detector.hpp"
#include "fusion/types.hpp"
#include "fusion/world_frame.hpp"

namespace imu::fusion {

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

struct AttitudeEkfGyroParams {
  // White noise per sample (1 σ) when the caller passes no variance: MPU-9250, 0.01 °/s/√Hz
  // at ~100 Hz bandwidth.
  double noise_sigma_radps = 1.7e-3;
  // Bias random walk, rad/s/√s (config gyro_bias_random_walk_dps_rts).
  double bias_random_walk_radps_rts = 5e-5;
  // Attitude noise from the gyro's scale-factor and axis errors, rad/√rad: process noise
  // k²·|Δangle| (config gyro_rotation_noise_rad_rtrad; 0: calibrated in scale and axes).
  double rotation_noise_rad_rtrad = 0.001;
  // Scale and cross-axis error left in the rates, 1 σ per entry of the error matrix (config
  // gyro_scale_residual; MPU-9250 tolerances ±3 % / ±2 % as ~3 σ, not calibrated here): its
  // heading since the field last fixed it is a consider term of the published covariance.
  double scale_residual = 0.01;
  // Age of a reading at its timestamp (the sensor's low-pass group delay), s; < 0: each
  // reading is the rate of the interval ending at it. Default: BROAD's IMU (3.5-4 ms).
  double delay_s = 0.0035;
  // Turn-on bias uncertainty, 1 σ (config gyro_bias_initial_sigma_dps; datasheet ±5 °/s).
  double bias_initial_sigma_radps = 0.05;
  // Hard clamp of the bias estimate: no gyro of the class has a larger one.
  double max_bias_radps = 0.35;
  // Physical bound of the zero-rate offset per axis for indirect corrections (gain
  // projection, see the design doc); 0 disables. Datasheet ZRO tolerance ±5 °/s.
  double bias_bound_radps = 0.087;
};

struct AttitudeEkfAccelParams {
  // White noise per sample when the caller passes none (MPU-9250: 300 µg/√Hz, ~100 Hz).
  double noise_sigma_mps2 = 0.03;
  // Time constant of the world-frame Butterworth low-pass of the specific force (as VQF);
  // 0 uses each raw sample. Linear acceleration averages out over it, gravity stays.
  double lp_tau_s = 1.0;
  // White direction noise per low-passed sample on top of the sensor's: hand-held jitter.
  double motion_sigma_rad = 0.05;
  // Direction noise per rad/s of rotation: centripetal/tangential acceleration of the body.
  double rate_sigma_rad_per_radps = 0.01;
  // Free model's linear-acceleration state (Gauss–Markov): correlation time and std.
  double lin_corr_s = 2.0;
  double lin_floor_mps2 = 0.02;
  // A (low-passed) norm further than this from g carries no usable gravity direction
  // (config accel_rejection.norm_tolerance_mps2).
  double norm_tolerance_mps2 = 3.0;
  // Innovation gate, χ² with 2 dof (99 %); beyond it the sample is down-weighted onto it.
  double gate_chi2 = 9.2;
  // Refused this long without a break, the tilt is relearned from the accelerometer
  // (config accel_rejection.max_rejection_time_s); 0: never.
  double max_rejection_time_s = 10.0;
  // Extra direction std while the low-pass still repeats its first sample, scaled by that
  // sample's share of the output (so the repeats do not count as new measurements).
  double start_sigma_rad = 0.2;
  // Age of a reading at its timestamp (the DLPF group delay), s (config
  // board.timing.accel_delay_s): the specific force is turned into the world with the attitude
  // of that earlier instant. 0: the attitude of the timestamp.
  double delay_s = 0.0;
  // Uncertainty of delay_s (1 σ, s; config accel_delay_sigma_s): its error is state 12, learned
  // in the bounded model from the velocity a force turned at the wrong instant gives, variance
  // capped there; random walk s/√s. Default: a delay known to a few ms. 0: taken as exact.
  double delay_sigma_s = 0.003;
  double delay_random_walk_s_rts = 1e-4;
  // Residual bias of the combined accelerometer after calibration, 1 σ per axis, m/s² (config
  // accel_bias_residual_mps2): a tilt error of bias_residual/g the filter cannot observe, added to
  // the published covariance only. Default: a six-face calibration and a few °C of drift, ~3 mg.
  double bias_residual_mps2 = 0.03;
};

struct AttitudeEkfMagParams : MagDisturbanceParams {
  // White noise per sample when the caller passes none (AK8963: ~0.5 µT rms).
  double noise_sigma_uT = 0.6;
  // Adaptive heading-model std: clamp(model_gain · rms excess deviation of norm and dip
  // from the reference over steady_tau_s, model_min_sigma_rad, model_max_sigma_rad).
  double model_max_sigma_rad = 0.3;
  double model_min_sigma_rad = 0.01;  // calibration residual of a good calibration
  double model_gain = 5.0;
  double steady_tau_s = 2.0;
  // Timing uncertainty against the gyro, s (per sample): a heading error of the field's
  // turning rate (heading_rate_per_age) times this.
  double timing_s = 0.01;
  // Age of the field at its timestamp, s (config board.timing.mag_age_s; BROAD's IMU: 10-12 ms):
  // the field is compared with the attitude of that earlier instant.
  double age_s = 0.01;
  // Uncertainty of age_s (1 σ, s): the age's error against the gyro's time is error state 11,
  // learned from the field while it turns (a free-running AK8963 ages 0-10 ms), its variance
  // never above this; its random walk, s/√s. 0: age_s is taken as exact.
  double age_sigma_s = 0.005;
  double age_random_walk_s_rts = 1e-4;
  // Residual direction error of the field's calibration and surroundings, 1 σ, rad (config
  // mag_heading_residual_deg): systematic, so added to the published heading covariance; it
  // changes with the attitude, so the home dip's error walks by this per √rad turned. Default
  // 1°: a calibration residual of ~1 % of the field indoors.
  double heading_residual_rad = 0.0175;
  // true: a field identical on all axes to the previous one is the last measurement sent again
  // (config mag_skip_repeated): skipped. false: every field given is a new measurement, as the
  // drivers mark them (AK8963 data-ready); a magnetometer quieter than one LSB repeats for real.
  bool skip_repeated = false;
  // true: the home field's dip is a state (10) and the dip each clean field shows corrects the
  // tilt across the field (config mag_dip_corrects_tilt). false: heading and bias only.
  bool dip_corrects_tilt = true;
  // Heading innovation gate, χ² with 1 dof (99.9 %).
  double gate_chi2 = 10.8;
  // A clean field refused by the gate this long re-acquires the heading (a counted jump)
  // with this uncertainty.
  double reacquire_s = 5.0;
  double reacquire_sigma_rad = 0.17;
  // A refused field is tested for an offset that moves with the board (fusion/mag_offset_tracker.hpp).
  MagOffsetParams offset;
};

struct AttitudeEkfRestParams : RestDetectorParams {
  // Zero-rate update at rest: the gyro's noise inflated by this for non-white noise.
  double bias_noise_factor = 2.0;
  // Innovation gate of the zero-rate update, χ² with 1 dof per axis (99.9 %): beyond it the
  // board is starting to move.
  double bias_gate_chi2 = 10.8;
};

struct AttitudeEkfInitParams {
  double tilt_sigma_rad = 0.035;  // 2°: linear acceleration in the first sample
  // Per rad/s of the first gyro reading (a board already moving), up to tilt_max_sigma_rad.
  double tilt_sigma_per_radps = 0.2;
  double tilt_max_sigma_rad = 0.25;
  double heading_sigma_rad = 0.17;  // 10°: one magnetometer sample indoors
};

// Bounded-motion model (fusion.motion_model: bounded): the horizontal velocity and position
// stay near zero, a damped-oscillator prior (see the design doc). Off: the free model.
struct AttitudeEkfBoundedParams {
  bool enabled = false;
  double velocity_sigma_mps = 0.5;  // config bounded_velocity_sigma_mps
  // Correlation time of the sway's velocity, s: with ω0 = velocity_sigma / position_sigma
  // (1 rad/s at the defaults) the prior is critically damped, ζ = 1/(2·τ·ω0) = 1.
  double velocity_corr_s = 0.5;
  double position_sigma_m = 0.5;  // config bounded_position_sigma_m; 0: velocity only
  // A velocity or position beyond this many σ is not sway: both restart (motion_resets).
  double reset_sigma = 8.0;
  double rest_velocity_sigma_mps = 0.01;  // zero-velocity update at rest
};

struct AttitudeEkfParams {
  WorldFrame world_frame = WorldFrame::enu;  // of the output; the filter runs in ENU
  // Magnetic declination, east positive: the horizontal field points this far clockwise from
  // the world's y (north) axis. 0: the world frame is magnetic ENU.
  double declination_rad = 0.0;
  // A gap between samples longer than this re-initialises from the next accelerometer sample.
  double max_gap_s = 0.5;
  double gravity_mps2 = kStandardGravity_mps2;
  // false: 6-axis; the field is never fused and the heading drifts with the gyro bias.
  bool use_magnetometer = true;
  AttitudeEkfGyroParams gyro;
  AttitudeEkfAccelParams accel;
  AttitudeEkfMagParams mag;
  AttitudeEkfRestParams rest;
  AttitudeEkfInitParams init;
  AttitudeEkfBoundedParams bounded;
};

// Everything the filter remembers; copy it out with state() and back with set_state() for
// an identical continuation.
struct AttitudeEkfState {
  Quat q_enu_from_board = Quat::Identity();
  Vec3 gyro_bias_radps = Vec3::Zero();
  EkfMat P = EkfMat::Zero();            // error covariance, layout in fusion/bounded_motion_states.hpp
  MotionStates motion;                  // nominal states 6-9
  double field_dip_rad = 0.0;           // nominal state 10: the home field's dip below the horizon
  Vec3 rate_radps = Vec3::Zero();       // last bias-corrected rate, board axes
  Vec3 last_gyro_radps = Vec3::Zero();  // the reading predict() last integrated
  bool last_gyro_valid = false;
  // The last steps' rotations: the attitude at the instant an older reading was measured.
  AttitudeHistory history;
  double rate_norm_radps = 0.0;  // |rate_radps|
  double t_s = 0.0;              // time of the last sample seen by update(BoardSample)
  bool has_time = false;
  bool initialised = false;
  bool heading_initialised = false;
  bool lost = false;  // a gap was too long: re-initialise tilt/heading, keep the bias
  std::uint32_t reset_counter = 0;

  // Time since the last accel / mag update (accumulated by predict).
  double dt_since_accel_s = 0.0;
  double dt_since_mag_s = 0.0;
  // How long the accelerometer has been refused without a break, and the recoveries from it.
  double accel_refused_s = 0.0;
  std::uint32_t accel_recoveries = 0;

  // World-frame accelerometer low-pass (direct form II transposed) and its coefficients for
  // the last dt (recomputed only when dt changes).
  Vec3 acc_lp_s1 = Vec3::Zero();
  Vec3 acc_lp_s2 = Vec3::Zero();
  bool acc_lp_valid = false;
  // Bias Jacobian of the low-passed direction: G = ∫R dt (re-centred to 0 after each
  // accelerometer update), the same low-pass run on G, and J = G − LP[G].
  Mat3 acc_G = Mat3::Zero();
  Mat3 acc_J_s1 = Mat3::Zero();
  Mat3 acc_J_s2 = Mat3::Zero();
  Mat3 acc_J = Mat3::Zero();
  // Weight of the first sample in the low-pass output (the same filter on a unit step down).
  double acc_lp_share = 0.0;
  double acc_lp_share_s1 = 0.0;
  double acc_lp_share_s2 = 0.0;
  double acc_lp_dt_s = 0.0;
  double acc_lp_b0 = 0.0, acc_lp_b1 = 0.0, acc_lp_b2 = 0.0, acc_lp_a1 = 0.0, acc_lp_a2 = 0.0;

  RestDetectorState rest;
  MagDisturbanceState mag;
  MagOffsetState mag_offset;  // the field's offset that moves with the board, taken from each reading
  // Field steadiness: running mean square of the relative norm and dip deviations from the
  // reference, and the heading-model std it gives.
  double mag_dev_ms = 0.0;
  bool mag_dev_valid = false;
  double mag_model_sigma_rad = 0.0;
  double mag_gated_s = 0.0;  // how long the heading gate has refused a clean field
  // ∂(heading error)/∂(gyro bias error), board axes, s: the board's up integrated over time
  // since the heading was set, each heading update keeping (1 − its heading gain) of it.
  Vec3 heading_bias_sensitivity_s = Vec3::Zero();
  // ∂(heading error)/∂(gyro error matrix entry (k, j)), rad: ∫ up_k·ω_j dt (up: the board's up,
  // ω: the rate), kept by the heading updates as heading_bias_sensitivity_s is.
  Mat3 heading_scale_sensitivity_rad = Mat3::Zero();
  // Nominal state 11: the estimated error of mag.age_s (the field is older by this), s.
  double mag_age_offset_s = 0.0;
  // Nominal state 12: the estimated error of accel.delay_s (the reading is older by this), s.
  double accel_delay_offset_s = 0.0;
  Vec3 mag_last_field_uT = Vec3::Zero();
  bool mag_used = false;
  bool accel_rejected = false;
  // Corrections whose bias part the physical bound refused (gyro.bias_bound_radps), and
  // whether the last accelerometer/magnetometer correction was one of them.
  std::uint32_t bias_bound_hits = 0;
  bool bias_bounded = false;
};

struct AttitudeEstimate {
  Quat q_world_from_board = Quat::Identity();
  Vec3 angular_velocity_radps = Vec3::Zero();  // board axes, bias corrected
  // World-frame rotation-vector error: the filter's covariance and the calibration residuals.
  Mat3 attitude_covariance_rad2 = Mat3::Identity();
  Vec3 gyro_bias_radps = Vec3::Zero();
  Vec3 gyro_bias_std_radps = Vec3::Zero();
  bool initialised = false;
  bool at_rest = false;
  bool mag_disturbed = false;
  bool mag_unused = true;  // the last magnetometer sample did not correct the heading
  bool accel_rejected = false;
  // The last indirect correction had its bias part limited by the physical bound.
  bool bias_bounded = false;
  std::uint32_t bias_bound_hits = 0;  // how often that happened since start
  std::uint32_t reset_counter = 0;    // increments whenever the output may jump
  std::uint32_t motion_resets = 0;    // bounded-motion model: motions refused as not sway
  // The output assumes bounded motion (motion_model bounded, or auto while the motion is sway),
  // and how often motion_model auto changed the model it follows (MotionSwitchingEkf).
  bool motion_bounded = false;
  std::uint32_t motion_switches = 0;
  std::uint32_t accel_recoveries = 0;  // tilts relearned after accel.max_rejection_time_s refused
  // The offset fixed to the board taken out of every field reading, board axes, µT
  // (fusion/mag_offset_tracker.hpp); zero while none is.
  Vec3 field_offset_uT = Vec3::Zero();
};

class AttitudeEkf {
 public:
  explicit AttitudeEkf(const AttitudeEkfParams& params = {});

  // Forget the attitude and bias; the next accelerometer sample initialises again.
  void reset();

  // Starts from one accelerometer sample (tilt) and, if given, a magnetometer sample
  // (heading). Called automatically by the first update_accel()/update().
  void initialise(const Vec3& accel_mps2, const Vec3* field_uT = nullptr);

  // Propagates by dt with the bias-corrected rate (exact quaternion exponential). A
  // variance <= 0 uses params.gyro.noise_sigma_radps. gyro_time_var_s2: how uncertain the
  // reading's instant is (BoardSample::gyro_time_var_s2); the rate's change over the step
  // turns it into rate noise. Returns false (and does nothing) for dt <= 0 or non-finite
  // input; a dt beyond max_gap_s marks the attitude lost.
  bool predict(const Vec3& gyro_radps, double dt_s, double gyro_noise_var_radps2 = 0.0, double gyro_time_var_s2 = 0.0);
  // Gravity-direction update; false if the sample was rejected (or used to initialise).
  bool update_accel(const Vec3& accel_mps2, double accel_noise_var_mps2sq = 0.0);
  // Heading update, then (mag.dip_corrects_tilt) the dip's; false if the field was not used
  // (disturbed, gated, ...).
  bool update_mag(const Vec3& field_uT, double field_noise_var_uT2 = 0.0);
  // One combined sample: dt from the timestamps, then gyro, accel, mag as flagged.
  void update(const BoardSample& sample);

  // The attitude and its published covariance: the filter's own P plus the systematic
  // residuals of calibration (consider_covariance_enu).
  AttitudeEstimate estimate() const;
  Mat3 consider_covariance_enu() const;
  const AttitudeEkfState& state() const { return state_; }
  void set_state(const AttitudeEkfState& state) { state_ = state; }
  // Continues from another filter's state on the same board (MotionSwitchingEkf): its attitude,
  // bias, covariance and detectors. This filter keeps its own counters; states 6-9 restart
  // when the other filter's motion model gives them another meaning.
  void take_over_from(const AttitudeEkf& other);
  const AttitudeEkfParams& params() const { return params_; }

 private:
  // One field sample as both field updates see it: turned into the world with the attitude of
  // its instant (age_s before the state's time), the bias Jacobian of that instant, and how the
  // world field would turn per second of age (−ω_w × field: the error of a wrong age).
  struct FieldInWorld {
    Vec3 field_uT = Vec3::Zero();
    double norm_uT = 0.0;
    double horizontal_uT = 0.0;
    double dip_rad = 0.0;
    double age_s = 0.0;
    Mat3 bias_jacobian = Mat3::Zero();  // bias_jacobian_at_age(age_s)
    Vec3 turn_per_age_uT = Vec3::Zero();
  };

  void apply_correction(const EkfVec& dx);
  // Per-axis factors in [0, 1] for the bias rows of an indirect correction's gain that
  // would change the bias by dbias: 1 inside the physical bound (or moving inward), less
  // where the estimate would leave it. Counts the refusals.
  Vec3 bias_gain_scale(const Vec3& dbias_radps);
  // Zero-rate update at rest (the gyro reads its bias); turn_per_rate is the step's world from
  // board times dt, through which the same reading turned the attitude.
  void update_rest_bias(const Vec3& gyro_radps, double noise_var, const Mat3& turn_per_rate);
  void lowpass_rotation_integral();
  Vec3 lowpass_accel(const Vec3& accel_world_mps2, double dt_s);
  // The board's turn over the step (t − dt, t] that this reading ends, rad, board axes, from
  // the bias-corrected rate and its change since the last reading; keeps this one for the
  // next step.
  Vec3 step_turn(const Vec3& gyro_radps, const Vec3& rate_change_radps, double dt_s);
  // The covariance propagation of predict() over dt_s with rotation matrix M = R·dt, white
  // rate noise gyro_var and, from the reading's uncertain instant, an attitude noise of
  // covariance instant_turn_cov_rad2 (world frame).
  void propagate_covariance(const Mat3& M, double dt_s, double gyro_var, const Mat3& instant_turn_cov_rad2);
  // A timing error's random walk over dt_s (state i: the field's age, the accelerometer's
  // delay), its variance bounded by its prior sigma0_s.
  void propagate_timing_variance(int i, double sigma0_s, double random_walk_s_rts, double dt_s);
  // The tilt error's variance, the mean of its two axes.
  double mean_tilt_var() const { return 0.5 * (state_.P(0, 0) + state_.P(1, 1)); }
  // update_accel() under the bounded-motion model.
  bool update_accel_bounded_motion(const Vec3& accel_mps2, double dt_s, double noise_var);
  // update_accel() without the recovery's accounting.
  bool fuse_accel(const Vec3& accel_mps2, double accel_noise_var_mps2sq);
  // Relearns the tilt from this sample (params.accel.max_rejection_time_s).
  void recover_tilt(const Vec3& accel_mps2);
  // A 2-row update of the bounded-motion model (gated as the accelerometer's), for the only
  // shape its measurements have: H = [H_attitude, H_bias, h_velocity·I2, h_position·I2, 0, 0,
  // h_delay]. P·Hᵀ is assembled from the columns H selects.
  void apply_bounded_motion_update(const Eigen::Matrix<double, 2, 3>& H_attitude,
                                   const Eigen::Matrix<double, 2, 3>& H_bias, double h_velocity, double h_position,
                                   const Eigen::Vector2d& h_delay, const Eigen::Vector2d& nu, double noise_var);
  // The end of a 2-row update from P·Hᵀ and S = H·P·Hᵀ + R: the innovation gate (χ², Huber-like,
  // counted in accel_rejected), the gain, P, the physical bias bound and the correction.
  void gated_update(const Eigen::Matrix<double, kEkfStates, 2>& PHt, const Eigen::Matrix2d& S,
                    const Eigen::Vector2d& nu);
  // The physical bias bound applied to the bias rows of a 2-row gain (gyro.bias_bound_radps).
  void bound_bias_rows(Eigen::Matrix<double, kEkfStates, 2>& K, const Eigen::Vector2d& nu,
                       const Eigen::Matrix2d& S_inv);
  void initialise_heading(const Vec3& field_world_uT);
  void set_rate(const Vec3& rate_radps);
  // A board-frame vector measured age_s before the current time, in the world: turned with the
  // attitude of that instant, interpolated in the kept steps (state_.history). age_s = 0: the
  // current attitude.
  Vec3 to_world_at_age(const Vec3& v_board, double age_s) const;
  // ∂(attitude error at age_s before now)/∂(bias error): age_s·R, world from board (the bias
  // error turned the attitude by −R·δb per second since then).
  Mat3 bias_jacobian_at_age(double age_s) const;
  // (∂heading/∂tilt_x, ∂heading/∂tilt_y) of the field heading for the world field m_w.
  Eigen::Vector2d heading_tilt_coupling(const Vec3& field_world_uT) const;
  // Row and column 2 of P after the heading has been set from the field.
  void set_snapped_heading_covariance(const Vec3& field_world_uT, double heading_noise_var);
  // Keeps this share of the bias's and the scale error's imprints on the heading
  // (heading_*_sensitivity_*): what a heading update left of the heading error; 0 when it is set.
  void keep_heading_sensitivities(double share);
  // Feeds a refused raw reading (age_s old) to the board-fixed offset fit; restarts the fit on a
  // field clean enough to be fused.
  void track_field_offset(const Vec3& field_uT, double age_s, double dt_s, bool clean);
  // The heading model's std from the field's steadiness against the reference.
  void update_mag_model_sigma(double norm_uT, double dip_rad, double noise_var, double dt_s);
  // The field sample in the world at its instant (mag_age_in_use_s before now).
  FieldInWorld field_in_world(const Vec3& field_board_uT) const;
  // The heading update proper, once the field is clean; false if gated.
  bool fuse_heading(const FieldInWorld& field, double noise_var, double dt_s);
  // The home field's dip (state 10) as the field shows it now (dip_rad, of field_world_uT), with
  // the uncertainty and correlations of the tilt it was seen through.
  void start_field_dip(const Vec3& field_world_uT, double dip_rad);
  // The dip update, once the heading has taken the field: the dip the field shows against the
  // home field's corrects the tilt across the field (not when gated or when the reference is not
  // the home field).
  void fuse_dip(const FieldInWorld& field, double noise_var);
  // d(dip of the world field)/d(age), rad/s, while the board turns.
  static double dip_rate_per_age(const FieldInWorld& field);
  // The Kalman step of fuse_heading with P·Hᵀ = p, innovation variance S and the gain
  // gain_basis / S restricted to heading, bias and the field's age (the Joseph form keeps P
  // exact for it).
  void apply_heading_update(const EkfVec& p, const EkfVec& gain_basis, double S, double innov);
  // P·Hᵀ = p and H·P·Hᵀ = hph of a field update gain the bias columns h_b of H (the bias error
  // since the field's instant, h_b = the update's rows of bias_jacobian_at_age).
  void add_bias_columns(const Vec3& h_b, EkfVec& p, double& hph) const;
  // The same for the age error's column h_a of H (state 11).
  void add_age_column(double h_a, EkfVec& p, double& hph) const;
  // The field's age in use: mag.age_s plus its estimated error.
  double mag_age_in_use_s() const;
  // The accelerometer's delay in use: accel.delay_s plus its estimated error.
  double accel_delay_in_use_s() const;
  // d(heading innovation)/d(age), rad/s, of the world field while the board turns.
  static double heading_rate_per_age(const FieldInWorld& field);

  AttitudeEkfParams params_;
  MotionStateModel motion_model_;
  AttitudeEkfState state_;
};

}  // namespace imu::fusion
