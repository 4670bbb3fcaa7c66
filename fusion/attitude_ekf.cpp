#include "fusion/attitude_ekf.hpp"

#include <algorithm>
#include <cmath>

#include "fusion/attitude_ekf_math.hpp"
#include "fusion/fast_math.hpp"
#include "fusion/rotation.hpp"

namespace imu::fusion {
namespace {

// A timing error's estimate after a correction dx_s: within 3 σ of its prior, which the sensor's
// own clock or its DLPF row bounds (0 for a timing taken as exact).
double corrected_timing_offset(double offset_s, double dx_s, double prior_sigma_s) {
  const double bound = 3.0 * prior_sigma_s;
  return std::clamp(offset_s + dx_s, -bound, bound);
}

}  // namespace

AttitudeEkf::AttitudeEkf(const AttitudeEkfParams& params)
    : params_(params),
      motion_model_(params.bounded.enabled, params.bounded.velocity_sigma_mps, params.bounded.position_sigma_m,
                    params.accel.lin_floor_mps2, params.accel.lin_corr_s, params.gravity_mps2) {}

void AttitudeEkf::reset() {
  const std::uint32_t counter = state_.reset_counter + 1;
  state_ = AttitudeEkfState{};
  state_.reset_counter = counter;
}

void AttitudeEkf::initialise(const Vec3& accel_mps2, const Vec3* field_uT) {
  AttitudeEkfState& s = state_;
  const bool relearn = s.lost;  // after a gap: keep the bias and what is known about it
  // Tilt: R^T·up = a/|a| with R = Ry(pitch)·Rx(roll); heading left at zero, or kept after a gap.
  const double roll = std::atan2(accel_mps2.y(), accel_mps2.z());
  const double pitch = std::atan2(-accel_mps2.x(), std::hypot(accel_mps2.y(), accel_mps2.z()));
  Quat q = Quat(Eigen::AngleAxisd(pitch, Vec3::UnitY())) * Quat(Eigen::AngleAxisd(roll, Vec3::UnitX()));
  if (relearn) {
    // Keep the old heading: rotate the new tilt-only attitude so its board x axis points
    // where the old one did horizontally.
    const Vec3 x_old = s.q_enu_from_board * Vec3::UnitX();
    const Vec3 x_new = q * Vec3::UnitX();
    const double yaw = std::atan2(x_old.y(), x_old.x()) - std::atan2(x_new.y(), x_new.x());
    q = quat_about_z(yaw) * q;
    // The home field's dip was seen through the tilt this replaces (as a correction would).
    const Eigen::AngleAxisd turn(q.normalized() * s.q_enu_from_board.conjugate());
    mag_disturbance::note_tilt_correction(s.mag, (turn.angle() * turn.axis()).head<2>());
  }
  s.q_enu_from_board = q.normalized();
  // Turning at the start: the first sample's "up" may be off by the linear acceleration.
  const AttitudeEkfInitParams& init = params_.init;
  const double tilt_std = std::min(std::max(init.tilt_max_sigma_rad, init.tilt_sigma_rad),
                                   init.tilt_sigma_rad + init.tilt_sigma_per_radps * s.rate_radps.norm());
  const double tilt_var = tilt_std * tilt_std;
  const double heading_var = init.heading_sigma_rad * init.heading_sigma_rad;
  const double bias_var = params_.gyro.bias_initial_sigma_radps * params_.gyro.bias_initial_sigma_radps;
  const Mat3 P_bb = relearn ? Mat3(s.P.block<3, 3>(3, 3)) : Mat3(bias_var * Mat3::Identity());
  // The field's age is the sensor's timing, not the attitude's: kept after a gap as the bias is.
  const double age_sigma = params_.mag.age_sigma_s;
  const double age_var = relearn ? s.P(kMagAgeState, kMagAgeState) : age_sigma * age_sigma;
  const double delay_sigma = params_.accel.delay_sigma_s;
  const double delay_var = relearn ? s.P(kAccelDelayState, kAccelDelayState) : delay_sigma * delay_sigma;
  s.P.setZero();
  s.P(0, 0) = tilt_var;
  s.P(1, 1) = tilt_var;
  s.P(2, 2) = relearn ? heading_var : kPi * kPi;  // unknown until a field is seen
  s.P.block<3, 3>(3, 3) = P_bb;
  s.P(kMagAgeState, kMagAgeState) = age_var;
  s.P(kAccelDelayState, kAccelDelayState) = delay_var;
  if (!relearn) s.mag_age_offset_s = 0.0;
  if (!relearn) s.accel_delay_offset_s = 0.0;
  s.motion.lin_dir.setZero();
  motion_model_.restart(s.P, s.motion);
  if (!relearn) s.gyro_bias_radps.setZero();
  s.initialised = true;
  s.history.clear();  // the steps before led to another attitude
  s.acc_lp_valid = false;
  s.heading_initialised = false;
  s.lost = false;
  s.dt_since_accel_s = 0.0;
  s.dt_since_mag_s = 0.0;
  s.accel_rejected = false;
  s.mag_used = false;
  keep_heading_sensitivities(0.0);
  if (field_uT != nullptr && finite3(*field_uT) && field_uT->norm() > 1.0) {
    initialise_heading(s.q_enu_from_board * (*field_uT));
  }
}

void AttitudeEkf::initialise_heading(const Vec3& field_world_uT) {
  AttitudeEkfState& s = state_;
  // Turn the world about z so the horizontal field points along the reference direction.
  const double home_heading = params_.declination_rad;
  const double delta = wrap_pi(mag_disturbance::field_heading(field_world_uT) - home_heading);
  s.q_enu_from_board = (quat_about_z(delta) * s.q_enu_from_board).normalized();
  const Vec3 m_w = quat_about_z(delta) * field_world_uT;
  set_snapped_heading_covariance(m_w, params_.init.heading_sigma_rad * params_.init.heading_sigma_rad);
  const double norm = m_w.norm();
  // One dip for the detector's home reference and the dip state, as update_mag computes it.
  const double dip = mag_disturbance::field_dip(m_w);
  mag_disturbance::start(params_.mag, s.mag, norm, dip, home_heading, std::sqrt(std::max(0.0, mean_tilt_var())));
  start_field_dip(m_w, dip);
  s.mag_gated_s = 0.0;
  s.heading_initialised = true;
}

Eigen::Vector2d AttitudeEkf::heading_tilt_coupling(const Vec3& m_w) const {
  // ∂(field heading)/∂(tilt error) = (−m_x·m_z, −m_y·m_z)/h², tan(dip) capped at 10 (a field
  // near vertical says little about heading).
  const double h2 = std::max(m_w.x() * m_w.x() + m_w.y() * m_w.y(), 1.0);
  const double cap = std::min(1.0, 10.0 * std::sqrt(h2) / std::max(std::abs(m_w.z()), 1e-12));
  const double zs = -cap * m_w.z() / h2;
  return Eigen::Vector2d(zs * m_w.x(), zs * m_w.y());
}

void AttitudeEkf::set_snapped_heading_covariance(const Vec3& field_world_uT, double heading_noise_var) {
  // The heading was just set from the field through the estimated tilt: the field's heading
  // innovation c·e_tilt + e_heading is zero but for the field's noise, so the heading error is
  // −c·e_tilt plus that noise, correlated with everything the tilt error is.
  AttitudeEkfState& s = state_;
  const Eigen::Vector2d c = heading_tilt_coupling(field_world_uT);
  EkfVec row = -(s.P.topRows<2>().transpose() * c);
  row[2] = c.dot(s.P.topLeftCorner<2, 2>() * c) + heading_noise_var;
  s.P.row(2) = row.transpose();
  s.P.col(2) = row;
  keep_heading_sensitivities(0.0);  // no bias or scale error integrated into the new heading yet
}

void AttitudeEkf::keep_heading_sensitivities(double share) {
  state_.heading_bias_sensitivity_s *= share;
  state_.heading_scale_sensitivity_rad *= share;
}

void AttitudeEkf::set_rate(const Vec3& rate_radps) {
  state_.rate_radps = rate_radps;
  state_.rate_norm_radps = rate_radps.norm();
}

void AttitudeEkf::apply_correction(const EkfVec& dx) {
  AttitudeEkfState& s = state_;
  if (s.acc_lp_valid) {
    // The low-pass holds world-frame vectors of past attitudes: they turn with the world
    // estimate, and with what the bias correction says about the past (J·dbias).
    const Vec3 dtheta = dx.head<3>() + s.acc_J * dx.segment<3>(3);
    s.acc_lp_s1 += dtheta.cross(s.acc_lp_s1);
    s.acc_lp_s2 += dtheta.cross(s.acc_lp_s2);
  }
  motion_model_.correct(dx, s.motion);
  mag_disturbance::note_tilt_correction(s.mag, dx.head<2>());
  s.q_enu_from_board = renormalized(quat_exp(dx.head<3>()) * s.q_enu_from_board);
  s.gyro_bias_radps += dx.segment<3>(3);
  s.field_dip_rad += dx[kFieldDipState];
  s.mag_age_offset_s = corrected_timing_offset(s.mag_age_offset_s, dx[kMagAgeState], params_.mag.age_sigma_s);
  s.accel_delay_offset_s =
      corrected_timing_offset(s.accel_delay_offset_s, dx[kAccelDelayState], params_.accel.delay_sigma_s);
  const double lim = params_.gyro.max_bias_radps;
  s.gyro_bias_radps = s.gyro_bias_radps.cwiseMax(-lim).cwiseMin(lim);
}

Vec3 AttitudeEkf::bias_gain_scale(const Vec3& dbias) {
  AttitudeEkfState& s = state_;
  Vec3 f = Vec3::Ones();
  const double bound = params_.gyro.bias_bound_radps;
  if (!(bound > 0.0)) return f;
  bool limited = false;
  for (int i = 0; i < 3; ++i) {
    const double b = s.gyro_bias_radps[i];
    const double nb = b + dbias[i];
    if (std::abs(nb) <= bound || std::abs(nb) <= std::abs(b)) continue;  // inside, or inward
    // Land on the bound; an estimate already beyond it (set at rest) is not pushed further.
    f[i] = std::abs(b) >= bound ? 0.0 : std::clamp((std::copysign(bound, nb) - b) / dbias[i], 0.0, 1.0);
    limited = true;
  }
  if (limited) {
    s.bias_bounded = true;  // cleared by the next accelerometer update
    ++s.bias_bound_hits;
  }
  return f;
}

void AttitudeEkf::bound_bias_rows(Eigen::Matrix<double, kEkfStates, 2>& K, const Eigen::Vector2d& nu,
                                  const Eigen::Matrix2d& S_inv) {
  // Physical bias bound: scale the bias rows of K where the estimate would leave it. For
  // K = K_opt + Δ the Joseph form is P − K_opt·S_u·K_optᵀ + Δ·S_u·Δᵀ; Δ lives in the bias
  // rows only, so the bias block gets back the certainty the refused part would have taken.
  AttitudeEkfState& s = state_;
  const Vec3 f = bias_gain_scale(K.middleRows<3>(3) * nu);
  if ((f.array() < 1.0).any()) {
    Eigen::Matrix<double, 3, 2> delta = K.middleRows<3>(3);
    for (int i = 0; i < 3; ++i) {
      delta.row(i) *= f[i] - 1.0;
      K.row(3 + i) *= f[i];
    }
    const Eigen::Matrix2d S_used = S_inv.inverse();
    const Mat3 add = delta * S_used * delta.transpose();
    s.P.block<3, 3>(3, 3) += 0.5 * (add + add.transpose());
  }
}

void AttitudeEkf::gated_update(const Eigen::Matrix<double, kEkfStates, 2>& PHt, const Eigen::Matrix2d& S,
                               const Eigen::Vector2d& nu) {
  AttitudeEkfState& s = state_;
  Eigen::Matrix2d S_inv = S.inverse();
  const double m2 = nu.dot(S_inv * nu);
  if (m2 > params_.accel.gate_chi2) {
    // Huber-like: inflate S (equivalently R by a PSD amount) until the sample sits on the gate.
    S_inv *= params_.accel.gate_chi2 / m2;
    s.accel_rejected = true;
  }
  Eigen::Matrix<double, kEkfStates, 2> K = PHt * S_inv;
  // Joseph form for the gain that is optimal for the used S_u = c⁻¹·S (c = 1, or the gate
  // scale): P − K·PHtᵀ − PHt·Kᵀ + K·S_u·Kᵀ = P − c·PHt·S⁻¹·PHtᵀ = P − K·PHtᵀ, a symmetric
  // rank-2 update.
  subtract_symmetric(s.P, K, PHt);
  bound_bias_rows(K, nu, S_inv);
  apply_correction(K * nu);
}

void AttitudeEkf::update_rest_bias(const Vec3& gyro_radps, double noise_var, const Mat3& turn_per_rate) {
  // Zero-rate update: the gyro reads its bias. Three scalar updates (H = unit rows on the
  // bias block). The reading's noise n also turned the attitude by −turn_per_rate·n in this
  // step's prediction, so the innovation and the attitude error share it: Cov(δθ, ν_i) =
  // P(θ, b_i) − turn_per_rate.col(i)·σ², and the update takes back the share of that turn the
  // reading explains (docs/design/attitude-filter.md, "Rest detection").
  AttitudeEkfState& s = state_;
  const double r = noise_var * params_.rest.bias_noise_factor * params_.rest.bias_noise_factor;
  // A reading further from the bias than its noise and the bias's uncertainty allow is the
  // board starting to turn (the detector's low-pass still says rest), not the bias.
  for (int i = 0; i < 3; ++i) {
    const double innov = gyro_radps[i] - s.gyro_bias_radps[i];
    if (innov * innov > params_.rest.bias_gate_chi2 * (s.P(3 + i, 3 + i) + r)) return;
  }
  EkfVec dx = EkfVec::Zero();
  for (int i = 0; i < 3; ++i) {
    const int j = 3 + i;
    const double innov = gyro_radps[i] - (s.gyro_bias_radps[i] + dx[j]);
    const double S = s.P(j, j) + r;
    EkfVec p = s.P.col(j);
    p.head<3>() -= turn_per_rate.col(i) * noise_var;
    const EkfVec k = p * (1.0 / S);
    dx += k * innov;
    subtract_symmetric(s.P, k, p);
  }
  apply_correction(dx);
}

void AttitudeEkf::take_over_from(const AttitudeEkf& other) {
  const std::uint32_t reset_counter = state_.reset_counter;
  const std::uint32_t motion_resets = state_.motion.motion_resets;
  const std::uint32_t accel_recoveries = state_.accel_recoveries;
  const std::uint32_t bias_bound_hits = state_.bias_bound_hits;
  state_ = other.state_;
  state_.reset_counter = reset_counter;
  state_.motion.motion_resets = motion_resets;
  state_.accel_recoveries = accel_recoveries;
  state_.bias_bound_hits = bias_bound_hits;
  // States 6-9 mean something else under the other motion model.
  if (motion_model_.bounded() != other.motion_model_.bounded()) {
    motion_model_.restart(state_.P, state_.motion);
    if (!motion_model_.bounded()) state_.acc_lp_valid = false;
  }
}

void AttitudeEkf::update(const BoardSample& sample) {
  AttitudeEkfState& s = state_;
  const double dt = s.has_time ? sample.t_s - s.t_s : 0.0;
  if (dt > 0.0 || !s.has_time) {
    s.t_s = sample.t_s;
    s.has_time = true;
  }
  if (dt > 0.0) {
    if (sample.has_gyro) {
      predict(sample.gyro_radps, dt, sample.gyro_noise_var_radps2, sample.gyro_time_var_s2);
    } else if (s.initialised) {
      // Gyro dropout: hold the last rate, with its noise doubled for the doubt.
      predict(s.rate_radps + s.gyro_bias_radps, dt,
              4.0 * params_.gyro.noise_sigma_radps * params_.gyro.noise_sigma_radps);
    }
  }
  // Before the first attitude: the rate initialise() judges the first sample by.
  if (!s.initialised && sample.has_gyro && finite3(sample.gyro_radps)) set_rate(sample.gyro_radps - s.gyro_bias_radps);
  const bool fuses_field = sample.has_mag && params_.use_magnetometer;
  if (sample.has_accel) {
    if (!s.initialised && fuses_field) {
      const double n = sample.accel_mps2.norm();
      if (finite3(sample.accel_mps2) && n > 0.5 * params_.gravity_mps2 && n < 1.5 * params_.gravity_mps2) {
        initialise(sample.accel_mps2, &sample.field_uT);
        return;
      }
    }
    update_accel(sample.accel_mps2, sample.accel_noise_var_mps2sq);
  }
  if (fuses_field) update_mag(sample.field_uT, sample.field_noise_var_uT2);
}

Mat3 AttitudeEkf::consider_covariance_enu() const {
  // Schmidt "consider" terms: systematic errors no measurement here can reveal. A bias b of the
  // accelerometer tilts the gravity it reads by b/g about each horizontal axis; the heading
  // residual is about the vertical (none in 6-axis mode: the heading's drift is in P). The
  // gyro's scale and cross-axis errors E turn the heading by Σ E_kj·G_kj since the field last
  // fixed it (G: heading_scale_sensitivity_rad), variance σ²·|G|² for independent entries.
  const double tilt = params_.accel.bias_residual_mps2 / params_.gravity_mps2;
  const double heading = params_.use_magnetometer ? params_.mag.heading_residual_rad : 0.0;
  const double scale = params_.gyro.scale_residual;
  const double heading_var = heading * heading + scale * scale * state_.heading_scale_sensitivity_rad.squaredNorm();
  return Eigen::Vector3d(tilt * tilt, tilt * tilt, heading_var).asDiagonal();
}

AttitudeEstimate AttitudeEkf::estimate() const {
  const AttitudeEkfState& s = state_;
  AttitudeEstimate e;
  e.q_world_from_board = to_world_frame(s.q_enu_from_board, params_.world_frame);
  e.angular_velocity_radps = s.rate_radps;
  e.attitude_covariance_rad2 =
      covariance_to_world_frame(s.P.topLeftCorner<3, 3>() + consider_covariance_enu(), params_.world_frame);
  e.gyro_bias_radps = s.gyro_bias_radps;
  e.gyro_bias_std_radps = s.P.block<3, 3>(3, 3).diagonal().cwiseMax(0.0).cwiseSqrt();
  e.initialised = s.initialised && !s.lost;
  e.at_rest = s.rest.at_rest;
  e.mag_disturbed = s.mag.disturbed;
  e.mag_unused = !s.mag_used;
  e.accel_rejected = s.accel_rejected;
  e.bias_bounded = s.bias_bounded;
  e.bias_bound_hits = s.bias_bound_hits;
  e.reset_counter = s.reset_counter;
  e.motion_resets = s.motion.motion_resets;
  e.motion_bounded = params_.bounded.enabled;
  e.accel_recoveries = s.accel_recoveries;
  e.field_offset_uT = s.mag_offset.offset_uT;
  return e;
}

}  // namespace imu::fusion
