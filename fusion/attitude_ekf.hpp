// Error-state (multiplicative) extended Kalman filter for attitude and heading from a gyro,
// an accelerometer and a magnetometer (Sola 2017, "Quaternion kinematics for the error-state
// Kalman filter"; Markley 2003). Shaped like VQF / x-io Fusion: a Params struct with
// documented defaults, a plain State that can be copied out and restored for identical
// continuation, separate update functions per sensor, no allocation, no exceptions, no clock.
//
// Nominal state: q_enu_from_board (unit quaternion; NED only at the output), gyro bias in
// board axes, and the horizontal linear acceleration left in the low-passed accelerometer
// direction. Error state (8): attitude error as a WORLD-frame rotation vector
// (q = Exp(dtheta) ⊗ q_hat), gyro bias error, and that linear-acceleration direction (2). The world-frame error splits cleanly into
// tilt (x, y) and heading (z): the accelerometer measurement has no heading column, and the
// magnetometer is a heading pseudo-measurement whose gain is restricted to heading and bias,
// so it can never change the inclination.
//
// BROAD benchmark (17 trials, default params, `accuracy_benchmark`), see the report in
// the block below the Params struct for the table and the rationale of the defaults.
#pragma once

#include <Eigen/Core>
#include <cstdint>

#include "fusion/types.hpp"
#include "fusion/world_frame.hpp"

namespace imu::fusion {

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
// Error state [dtheta_world (3); dbias_board (3); lin_dir_world_xy (2); unused (2)]; with the
// bounded-motion model [...; velocity_world_xy (2, m/s); position_world_xy (2, m)].
inline constexpr int kEkfStates = 10;
using EkfMat = Eigen::Matrix<double, kEkfStates, kEkfStates>;
using EkfVec = Eigen::Matrix<double, kEkfStates, 1>;

struct AttitudeEkfParams {
  WorldFrame world_frame = WorldFrame::enu;  // of the output; the filter runs in ENU
  // Magnetic declination (east positive): the horizontal field points this far clockwise
  // from the world's y (north) axis. 0 makes the world frame magnetic ENU.
  double declination_rad = 0.0;

  // --- Gyroscope ----------------------------------------------------------------------
  // Per-sample white noise (1 sigma) when the caller passes no variance. MPU-9250 class:
  // 0.01 °/s/√Hz at ~100 Hz bandwidth ≈ 0.1 °/s = 1.7e-3 rad/s.
  double gyro_noise_std_radps = 1.7e-3;
  // Bias instability modelled as a random walk; MEMS gyros of this class drift by
  // ~0.01 °/s over a minute of temperature change → ~2e-5 rad/s/√s.
  double gyro_bias_random_walk_radps_rts = 5e-5;
  // Unmodelled angle error per radian turned (scale factor and misalignment, ~0.5 % for an
  // uncalibrated MEMS gyro): process-noise std in rad/√rad, added as k²·|Δangle|.
  double gyro_rotation_noise_rad_rtrad = 0.001;
  // Age of a gyro reading at its timestamp (the sensor's low-pass group delay). Each step turns
  // by the rate at the middle of its interval, on the line through the last two readings; a
  // reading taken as the rate of the whole interval that ends at it is half a step early,
  // an attitude error of |ω|·dt/2 (1° at 200 °/s and 100 Hz). < 0: that simple rule.
  // Default: BROAD's IMU, whose gyro lags its optical truth by 3.5–4.0 ms (cross-correlation
  // over trials 02, 07, 21); BROAD 1.705° (simple rule) → 1.633°. The daemon sets the
  // MPU-9250's DLPF delay (datasheet), and 0 for the simulated chips, which have none
  // (simulated 4-sensor fast motion 1.091° → 0.506°).
  double gyro_delay_s = 0.0035;
  // Turn-on bias uncertainty (1 sigma): MPU-9250 datasheet ±5 °/s → 3 °/s.
  double init_bias_std_radps = 0.05;
  // Biases are clamped to this: no MEMS gyro of the class has a larger one.
  double max_bias_radps = 0.35;
  // Physical bound of the zero-rate offset per board axis (MPU-9250 datasheet: ZRO initial
  // tolerance ±5 °/s at 25 °C). An indirect correction (accelerometer, magnetometer) that
  // would move a bias component outward beyond it has that component of its gain scaled
  // down until the estimate lands on the bound (gain projection; P follows with the
  // Joseph form for the gain actually used, so the covariance stays honest for the refused
  // part). Counted in AttitudeEstimate::bias_bound_hits. The zero-rate update at rest is a
  // direct measurement of the bias and is not bounded (only clamped by max_bias_radps).
  // Why: under sustained motion the low-passed gravity direction carries linear
  // acceleration correlated over seconds, and the bias Jacobian J lets it pull the bias
  // estimate to 0.3 rad/s (7× the largest real bias) within seconds. 0 disables the bound.
  // Measured (10 seeds, 1/4 sensors, with mag_corrects_bias): off → moderate 1.39/1.61°,
  // fast 1.12/1.25°; on → 1.47/1.28°, 1.14/1.10° (seed spread 0.62–2.5° → 0.66–2.4°); BROAD
  // never reaches it (1.694° either way with mag_corrects_bias off).
  double gyro_bias_bound_radps = 0.087;

  // --- Timing ---------------------------------------------------------------------------
  // A gap between samples longer than this cannot be integrated honestly (the board may
  // have turned by anything): the filter re-initialises from the next accelerometer sample.
  double max_gap_s = 0.5;

  // --- Accelerometer ----------------------------------------------------------------------
  // Per-sample white noise when the caller passes none (MPU-9250: 300 µg/√Hz at ~100 Hz
  // bandwidth ≈ 0.03 m/s²).
  double accel_noise_std_mps2 = 0.03;
  // Time constant of a second-order Butterworth low-pass applied to the specific force in
  // the world frame before it is used (as VQF does): linear acceleration integrates to a
  // bounded velocity, so its world-frame mean over a few seconds is ~zero, while gravity
  // stays. 0 uses each raw sample.
  double accel_lp_tau_s = 1.0;
  // White direction noise (rad) per low-passed sample on top of the sensor noise: what the
  // linear-acceleration state below does not describe (hand-held jitter, vibration).
  double accel_motion_std_rad = 0.05;
  // Direction noise per rad/s of rotation: during fast turns the accelerometer also reads
  // centripetal/tangential acceleration of the hand-held body (~0.1 m/s² per rad/s).
  double accel_rate_std_rad_per_radps = 0.01;
  // Measurement model of the low-passed direction (why there are 8 error states).
  // The update compares u = LP[R̂·a]/|LP[R̂·a]| with "up". Two things in it are not white:
  //  1. The attitude error it sees is the low-pass of the PAST errors, LP[dtheta](t) =
  //     dtheta(t) + J·dbias with J = G(t) − LP[G](t), G(t) = ∫R dt (the bias turned past
  //     attitudes by ∫_τ^t R·dbias): the bias Jacobian is J, run through the same filter,
  //     so a bias is only learned from what the low-passed direction really says about it,
  //     also while the board turns (VQF does the same with a low-passed rotation matrix).
  //  2. Linear acceleration that the low-pass lets through (sway slower than it, a vehicle or
  //     a person walking: 0.1–0.5 Hz, ~2 m/s²) is correlated over seconds. It is a state:
  //     the horizontal world-frame linear acceleration over g, a first-order Gauss–Markov
  //     process with correlation time accel_lin_corr_s and a stationary std that follows the
  //     measured linear-acceleration level (below). Linear acceleration has no long-term
  //     mean (velocity stays bounded), gravity has: the filter learns tilt from the
  //     accelerometer's long-term mean while holding the attitude on the gyro over the sway,
  //     instead of averaging thousands of correlated samples as if they were independent.
  double accel_lin_corr_s = 2.0;
  double accel_lin_floor_mps2 = 0.02;
  // Bounded-motion model (off by default). The model above makes no assumption about where
  // the board goes, which suits a vehicle that drives away, but it cannot tell sway slower than
  // its low-pass (0.1-0.5 Hz) from tilt. A board that stays where it is (hand-held, a gimbal, a
  // swaying mast, a robot's wrist) has a horizontal world velocity and position that stay near
  // zero. Then states 6-7 are that velocity (m/s) and 8-9 that position (m), integrated from the
  // raw specific force (no low-pass): a tilt error δ shows as a velocity growing by g·δ a second
  // and a position by g·δ·t²/2, which the prior refuses. The prior is a damped oscillator,
  // a_lin = −ω0²·p − v/τ + w, ω0 = σ_v/σ_p, w white with PSD 2σ_v²/τ: with σ_p → ∞ the
  // first-order Gauss–Markov velocity (std σ_v, correlation time τ). Per sample it is a
  // measurement a_lin + v/τ + ω0²·p = 0 of variance 2σ_v²/(τ·dt) (the step of the prior with the
  // integration substituted): an update of tilt, heading, bias, velocity and position.
  // At rest the velocity is measured as zero (rest_velocity_std_mps).
  // A velocity or position beyond bounded_motion_reset_sigma · σ is not sway: the model does
  // not hold (a vehicle driving off), and both are forgotten (motion_resets), so that the tilt
  // it can pull stays what one such stretch gives.
  // Defaults: a board within about half a metre and half a metre a second of where it was (the
  // simulated motions: 0.26-0.42 m/s and 0.05-0.38 m RMS per axis, `sim_accuracy_benchmark
  // --diagnose`). Measured (2026-12-15, with mag_corrects_bias off, which the daemon's
  // fusion.motion_model: bounded also sets), 1 / 4 sensors:
  //   simulated, 3 seeds: rest 0.078/0.027 -> 0.046/0.020°, moderate 0.973/0.909 -> 0.544/0.374°,
  //   fast 0.406/0.412 -> 0.659/0.351°; 10 seeds: moderate 1.369/1.175 -> 0.690/0.546°, fast
  //   0.530/0.439 -> 0.699/0.348°. Velocity only (σ_p = 0): moderate 3 seeds 0.579/0.428°.
  //   BROAD 1.633 -> 1.775° (velocity only 1.856°).
  // With the field correcting the bias as well: moderate 10 seeds 1.255/1.007°. The field's
  // heading error follows the tilt, which this model finds slowly, and would feed the bias. One
  // gyro tumbling fast then learns its bias slowly (fast, 1 sensor, above). Off by default in
  // this filter: the service's users include vehicles, and BROAD's hand-held real data do better
  // without it. The daemon's default (fusion.motion_model: auto) has both models and follows
  // the one the motion fits (fusion/motion_switching_ekf.hpp).
  bool bounded_motion = false;
  double bounded_velocity_std_mps = 0.5;
  double bounded_velocity_corr_s = 0.5;
  double bounded_motion_reset_sigma = 8.0;
  double bounded_position_std_m = 0.5;
  double rest_velocity_std_mps = 0.01;
  // Samples whose norm is further than this from g carry no usable gravity direction.
  double accel_reject_mps2 = 3.0;
  // Innovation gate, χ² with 2 dof; beyond it the sample's weight is reduced (Huber-like)
  // so that its normalised innovation equals the gate.
  double accel_gate_chi2 = 9.2;  // 99 %
  // Recovery: once the accelerometer has been refused (norm or gate) this long without a
  // break, the tilt is relearned from it, keeping the heading and the bias estimate but giving
  // the bias its prior covariance back. A manoeuvre explains refusals of a few seconds; a
  // filter that refuses gravity for longer is sure of a wrong tilt (a slow turn taken for rest
  // taught it a wrong bias) and would otherwise never come back. Counted in reset_counter and
  // accel_recoveries. 0 = never.
  double accel_recovery_s = 10.0;
  double gravity_mps2 = kStandardGravity_mps2;

  // --- Magnetometer -------------------------------------------------------------------------
  // false: 6-axis; the field is never fused and the heading drifts with the gyro bias.
  bool use_magnetometer = true;
  // Per-sample white noise when the caller passes none (AK8963: 0.15 µT/LSB, ~0.5 µT rms).
  double mag_noise_std_uT = 0.6;
  // Heading error of the field model itself (calibration residual, local field variation).
  // Adaptive: a field distortion that bends the heading by ε rad also changes the measured
  // norm (relative) and dip by ~ε, so the model std is taken from the steadiness of the
  // field against its learned reference: σ_model = clamp(mag_model_gain · rms_excess,
  // mag_model_min_std_rad, mag_model_std_rad), rms_excess being the running RMS (over
  // mag_steady_tau_s) of (|m| − ref)/ref and dip − ref_dip beyond what the sensor noise
  // alone gives. A clean, calibrated field (the simulator) gets the floor and the heading
  // averages the per-sample noise down; magnets and indoor steel (BROAD) get up to the
  // ceiling, as before.
  double mag_model_std_rad = 0.3;      // ceiling
  double mag_model_min_std_rad = 0.01; // floor (calibration residual of a good calibration)
  double mag_model_gain = 5.0;
  double mag_steady_tau_s = 2.0;
  // Timing uncertainty between magnetometer and gyro (the AK8963 samples at 100 Hz and is
  // read late): a heading error of rate·this during turns.
  double mag_timing_s = 0.01;
  // Age of a magnetometer sample relative to the gyro sample it arrives with: the field is
  // rotated back by rate·delay before use. The AK8963 in an MPU-9250 measures at 100 Hz on its
  // own clock and is read at unrelated instants (sample-and-hold: mean age 5 ms), plus its
  // conversion and the read; on BROAD's IMU the cross-correlation with optical truth gives
  // 10–12 ms. The daemon sets 5 ms for the simulated chips, which have no conversion time
  // (simulated 4-sensor moderate/fast motion 0.993/0.506° → 0.909/0.412°).
  double mag_delay_s = 0.01;
  // A reading identical on all three axes to the previous one is a re-sent old sample
  // (sample-and-hold at a slower rate), not a new measurement: skip it.
  bool mag_skip_repeated = true;
  // Whether a heading update may also correct the gyro bias (through their correlation).
  // Indoor field errors are slow and orientation-dependent, and feeding them into the bias
  // turns a passing heading error into a drift; but under sustained motion the bias
  // component about the vertical (and, as the board turns, every board axis spends time
  // near the vertical) is seen by the heading only: without it a wrong bias learned during
  // a start in motion stays (sim moderate, 1 sensor: bias error 0.04 rad/s after 20 s,
  // heading error 7°). The disturbance detector and the adaptive model std keep magnets
  // and steel out of it. Measured with gyro_bias_bound_radps (10 seeds, `--quick
  // moderate,fast --seeds 10`, 1/4 sensors): false → moderate 2.41/2.21°, fast 1.22/1.22°;
  // true → 1.47/1.28°, 1.14/1.10°. BROAD 1.694° → 1.705°.
  bool mag_corrects_bias = true;
  // Disturbance detection against the learned reference field (Earth: 25–65 µT, dip known
  // to a few degrees locally): |norm − ref| > fraction · ref or |dip − ref| > threshold.
  double mag_norm_threshold = 0.06;
  double mag_dip_threshold_rad = 0.1745;  // 10°
  // Low-pass of the norm and dip that are compared (suppresses per-sample noise).
  double mag_current_tau_s = 0.05;
  // Reference learning time constant (when undisturbed).
  double mag_ref_tau_s = 20.0;
  // After a disturbance the field must look clean this long before it is used again.
  double mag_min_undisturbed_s = 0.5;
  // A disturbed field that stays stable this long is accepted as the new reference,
  // with its horizontal direction taken from the current heading (no jump).
  double mag_new_field_s = 20.0;
  // Heading innovation gate, χ² with 1 dof.
  double mag_gate_chi2 = 10.8;  // 99.9 %
  // A clean field (norm and dip fine) that the gate refuses for this long means the heading
  // estimate is what is wrong: the heading is re-acquired from the field (a counted jump)
  // with this uncertainty.
  double mag_reacquire_s = 5.0;
  double mag_reacquire_std_rad = 0.17;

  // --- Rest detection -----------------------------------------------------------------------
  double rest_gyro_threshold_radps = 0.035;  // 2 °/s deviation from the low-pass
  double rest_accel_threshold_mps2 = 0.5;
  // And nothing turns: from where a rest began, the low-passed accelerometer may move this
  // far (0.05 m/s² ≈ 0.3° of tilt) and the low-passed field this far (0.5 µT ≈ 1.3° of a 21 µT
  // horizontal field). A turn slower than the gyro threshold is otherwise taken for rest and
  // learned as bias: 1.7 °/s about x moves the accelerometer 0.3 m/s² a second.
  double rest_accel_drift_mps2 = 0.05;
  double rest_field_drift_uT = 0.5;
  double rest_filter_tau_s = 0.5;
  double rest_min_time_s = 1.5;
  // At rest the gyro measures its bias directly; its per-sample noise is the measurement
  // noise of this zero-rate update, inflated by this factor for correlated (non-white) noise.
  double rest_bias_noise_factor = 2.0;

  // --- Initialisation -----------------------------------------------------------------------
  double init_tilt_std_rad = 0.035;     // 2°: linear acceleration in the first sample
  // A board that already turns when the filter starts is being moved: its first sample may
  // carry linear acceleration of a few m/s² (2 m/s² tilts "up" by 0.2 rad). The initial tilt
  // std grows by this much per rad/s of the first gyro reading (bias not yet known), up to
  // init_tilt_max_std_rad. With a 2° start the filter blamed the real error, once the
  // low-pass showed it, on the gyro bias (sim moderate, 4 sensors: bias error 0.3 rad/s).
  double init_tilt_std_per_radps = 0.2;
  double init_tilt_max_std_rad = 0.25;
  // Start-up of the accelerometer low-pass: it starts in steady state on the first sample,
  // so until it has forgotten that sample its output repeats the sample the tilt was
  // initialised from. Each update adds (share · accel_start_std_rad)² to the direction
  // variance, share = the first sample's weight in the low-pass output (1 → 0 over ~2·tau):
  // otherwise those repeats shrink the tilt covariance as if they were new measurements.
  double accel_start_std_rad = 0.2;
  double init_heading_std_rad = 0.17;   // 10°: one magnetometer sample indoors
};

// Everything the filter remembers; copy it out with state() and back with set_state() for
// an identical continuation.
struct AttitudeEkfState {
  Quat q_enu_from_board = Quat::Identity();
  Vec3 gyro_bias_radps = Vec3::Zero();
  EkfMat P = EkfMat::Zero();  // error covariance, states as kEkfStates says
  // Horizontal world-frame linear acceleration / g in the low-passed direction (Gauss–Markov).
  Eigen::Vector2d lin_dir = Eigen::Vector2d::Zero();
  // With params.bounded_motion, states 6-7 are instead the horizontal world velocity, 8-9 the
  // position (from where the model last started).
  Eigen::Vector2d velocity_xy_mps = Eigen::Vector2d::Zero();
  Eigen::Vector2d position_xy_m = Eigen::Vector2d::Zero();
  std::uint32_t motion_resets = 0;  // motions the bounded model refused as not sway
  // Gauss–Markov transition exp(−dt/accel_lin_corr_s) for the last dt (recomputed only when dt changes).
  double lin_phi_dt_s = 0.0;
  double lin_phi = 1.0;
  Vec3 rate_radps = Vec3::Zero();  // last bias-corrected rate, board axes
  Vec3 last_gyro_radps = Vec3::Zero();  // the reading predict() last integrated
  bool last_gyro_valid = false;
  double rate_norm_radps = 0.0;    // |rate_radps|, which three noise terms need
  double t_s = 0.0;       // time of the last sample seen by update(BoardSample)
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
  // accelerometer update), the same low-pass run on G (3x3 states), and J = G − LP[G].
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

  // Rest detector.
  Vec3 rest_gyro_lp_radps = Vec3::Zero();
  Vec3 rest_accel_lp_mps2 = Vec3::Zero();
  bool rest_lp_valid = false;
  bool rest_accel_lp_valid = false;
  bool rest_accel_ok = false;
  // Where the low-passed accelerometer and field were when the current rest run began.
  Vec3 rest_accel_anchor_mps2 = Vec3::Zero();
  Vec3 rest_field_lp_uT = Vec3::Zero();
  Vec3 rest_field_anchor_uT = Vec3::Zero();
  bool rest_field_lp_valid = false;
  bool rest_field_ok = true;  // true without a magnetometer
  double rest_time_s = 0.0;
  bool at_rest = false;

  // Magnetometer reference and disturbance detector.
  bool mag_ref_valid = false;
  double mag_ref_norm_uT = 0.0;
  double mag_ref_dip_rad = 0.0;
  double mag_ref_heading_rad = 0.0;  // direction of the horizontal field, clockwise from y
  double mag_ref_heading_sin = 0.0, mag_ref_heading_cos = 1.0;  // of mag_ref_heading_rad
  bool mag_ref_is_home = true;       // the reference the heading was initialised on
  double mag_home_norm_uT = 0.0;
  double mag_home_dip_rad = 0.0;
  // The home dip is seen through the estimated tilt: its uncertainty, the tilt's when it was
  // learned. It widens the dip tolerance, so that a home learned through a wrong tilt (a start
  // under acceleration) is corrected by the fields that follow instead of refusing them all.
  double mag_home_dip_std_rad = 0.0;
  double mag_ref_samples = 0.0;      // for fast early learning
  double mag_norm_lp_uT = 0.0;
  double mag_dip_lp_rad = 0.0;
  bool mag_lp_valid = false;
  double mag_undisturbed_s = 0.0;
  // Field steadiness: running mean square of the relative norm and dip deviations from the
  // reference.
  double mag_dev_ms = 0.0;
  bool mag_dev_valid = false;
  double mag_model_std_now_rad = 0.0;
  double mag_gated_s = 0.0;
  // Candidate for a new reference field while disturbed.
  double mag_cand_norm_uT = 0.0;
  double mag_cand_dip_rad = 0.0;
  Vec3 mag_cand_field_world_uT = Vec3::Zero();
  double mag_cand_s = 0.0;
  Vec3 mag_last_field_uT = Vec3::Zero();
  bool mag_disturbed = false;
  bool mag_used = false;
  bool accel_rejected = false;
  // Corrections whose bias part the physical bound refused (gyro_bias_bound_radps), and
  // whether the last accelerometer/magnetometer correction was one of them.
  std::uint32_t bias_bound_hits = 0;
  bool bias_bounded = false;
};

struct AttitudeEstimate {
  Quat q_world_from_board = Quat::Identity();
  Vec3 angular_velocity_radps = Vec3::Zero();  // board axes, bias corrected
  Mat3 attitude_covariance_rad2 = Mat3::Identity();  // world-frame rotation-vector error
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
  std::uint32_t reset_counter = 0;  // increments whenever the output may jump
  std::uint32_t motion_resets = 0;  // bounded-motion model: motions refused as not sway
  // The output assumes bounded motion (motion_model bounded, or auto while the motion is sway),
  // and how often motion_model auto changed the model it follows (MotionSwitchingEkf).
  bool motion_bounded = false;
  std::uint32_t motion_switches = 0;
  std::uint32_t accel_recoveries = 0;  // tilts relearned after accel_recovery_s of refusals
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
  // variance <= 0 uses params.gyro_noise_std_radps. Returns false (and does nothing) for
  // dt <= 0 or non-finite input; a dt beyond max_gap_s marks the attitude lost.
  bool predict(const Vec3& gyro_radps, double dt_s, double gyro_noise_var_radps2 = 0.0);
  // Gravity-direction update; false if the sample was rejected (or used to initialise).
  bool update_accel(const Vec3& accel_mps2, double accel_noise_var_mps2sq = 0.0);
  // Heading-only update; false if the field was not used (disturbed, gated, ...).
  bool update_mag(const Vec3& field_uT, double field_noise_var_uT2 = 0.0);
  // One combined sample: dt from the timestamps, then gyro, accel, mag as flagged.
  void update(const BoardSample& sample);

  AttitudeEstimate estimate() const {
    AttitudeEstimate e;
    estimate(e);
    return e;
  }
  // The same into `out` (every field written): a cycle that keeps the estimate (BoardEstimator)
  // writes it once, where a returned one was copied right after its stores, a copy that stalled
  // on store forwarding.
  void estimate(AttitudeEstimate& out) const;
  const AttitudeEkfState& state() const { return state_; }
  void set_state(const AttitudeEkfState& state) { state_ = state; }
  // Continues from another filter's state on the same board (MotionSwitchingEkf): its attitude,
  // bias, covariance and detectors. This filter keeps its own counters; a bounded-motion filter
  // taking over from a free one starts its velocity and position afresh.
  void take_over_from(const AttitudeEkf& other);
  const AttitudeEkfParams& params() const { return params_; }

 private:
  void apply_correction(const EkfVec& dx);
  // Per-axis factors in [0, 1] for the bias rows of an indirect correction's gain that
  // would change the bias by dbias: 1 inside the physical bound (or moving inward), less
  // where the estimate would leave it. Counts the refusals.
  Vec3 bias_gain_scale(const Vec3& dbias_radps);
  void lowpass_rotation_integral();
  Vec3 lowpass_accel(const Vec3& accel_world_mps2, double dt_s);
  void update_rest_gyro(const Vec3& gyro_radps, double dt_s, double noise_var);
  // Rest detector, accelerometer and field: low-passes x (rest_filter_tau_s) into lp and says
  // whether lp is still within `drift` of where it was when the current rest run began.
  bool low_pass_steady_since_rest_began(const Vec3& x, double dt_s, Vec3& lp, bool& lp_valid, Vec3& anchor,
                                        double drift);
  // The tilt error's variance, the mean of its two axes.
  double mean_tilt_var() const { return 0.5 * (state_.P(0, 0) + state_.P(1, 1)); }
  // update_accel() under params.bounded_motion.
  bool update_accel_bounded_motion(const Vec3& accel_mps2, double dt_s, double noise_var);
  // update_accel() without the recovery's accounting.
  bool fuse_accel(const Vec3& accel_mps2, double accel_noise_var_mps2sq);
  // Relearns the tilt from this sample (params.accel_recovery_s).
  void recover_tilt(const Vec3& accel_mps2);
  // Velocity and position back to zero with their prior covariance, uncorrelated with the rest
  // (at initialisation, and when a motion is not sway).
  void restart_motion();
  void restart_linear_acceleration();
  // The position (states 8, 9) is tracked only in the bounded-motion model with a position bound.
  bool tracks_position() const { return params_.bounded_motion && params_.bounded_position_std_m > 0.0; }
  // States in use. The position's rows of P stay zero when it is not tracked, and the updates
  // skip them (the cost of a free update).
  int used_states() const { return tracks_position() ? kEkfStates : kEkfStates - 2; }
  // A 2-row update of the bounded-motion model (gated as the accelerometer's), for the only
  // shape its measurements have: H = [H_attitude, 0 (bias), h_velocity·I2, h_position·I2].
  // P·Hᵀ is assembled from the columns H selects: a dense 10×10 by 10×2 product is a GEMM
  // call in Eigen and cost half of this function.
  void apply_bounded_motion_update(const Eigen::Matrix<double, 2, 3>& H_attitude, double h_velocity,
                                   double h_position, const Eigen::Vector2d& nu, double noise_var);
  // The end of a 2-row update from P·Hᵀ and S = H·P·Hᵀ + R: the innovation gate (χ², Huber-like,
  // counted in accel_rejected), the gain, P, the physical bias bound and the correction.
  void gated_update(const Eigen::Matrix<double, kEkfStates, 2>& PHt, const Eigen::Matrix2d& S,
                    const Eigen::Vector2d& nu);
  // The physical bias bound applied to the bias rows of a 2-row gain (see gyro_bias_bound_radps).
  void bound_bias_rows(Eigen::Matrix<double, kEkfStates, 2>& K, const Eigen::Vector2d& nu,
                       const Eigen::Matrix2d& S_inv);
  void initialise_heading(const Vec3& field_world_uT);
  void set_rate(const Vec3& rate_radps);
  // (∂heading/∂tilt_x, ∂heading/∂tilt_y) of the field heading for the world field m_w.
  Eigen::Vector2d heading_tilt_coupling(const Vec3& field_world_uT) const;
  // Row and column 2 of P after the heading has been set from the field.
  void set_snapped_heading_covariance(const Vec3& field_world_uT, double heading_noise_var);
  void set_mag_ref_heading(double heading_rad);

  AttitudeEkfParams params_;
  AttitudeEkfState state_;
};

}  // namespace imu::fusion
