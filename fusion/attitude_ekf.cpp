#include "fusion/attitude_ekf.hpp"

#include <algorithm>
#include <cmath>

#include "fusion/fast_math.hpp"
#include "fusion/rotation.hpp"  // kPi

namespace imu::fusion {
namespace {

// Below this the low-pass's start-up share is exactly 0 (lowpass_accel).
constexpr double kNegligibleShare = 1e-30;

double wrap_pi(double a) {
  if (a > kPi || a <= -kPi) a = std::remainder(a, 2.0 * kPi);
  return a;
}

bool finite3(const Vec3& v) { return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z()); }

// Rotation by `angle` about the world z axis.
Quat quat_about_z(double angle_rad) { return Quat(std::cos(0.5 * angle_rad), 0.0, 0.0, std::sin(0.5 * angle_rad)); }

// Horizontal field direction, clockwise from the y (north) axis.
double field_heading(const Vec3& field_world) { return std::atan2(field_world.x(), field_world.y()); }

// P −= U·Vᵀ for a product that is symmetric in exact arithmetic (U = P·Hᵀ·S⁻¹, V = P·Hᵀ):
// only the upper triangle is computed and mirrored, which halves the work and keeps P
// exactly symmetric without a separate symmetrisation pass. Only the first `states` rows and
// columns: the states beyond them are unused (zero rows of P, so zero rows of U and V).
// Column by column down to the diagonal, where P and U are contiguous (packed arithmetic; a
// row-wise dot per entry was four fifths of a two-row update's instructions), then the column is
// mirrored into its row. The sum is the dot's, in the dot's order.
template <int N>
void subtract_symmetric(EkfMat& P, const Eigen::Matrix<double, kEkfStates, N>& U,
                        const Eigen::Matrix<double, kEkfStates, N>& V, int states) {
  for (int j = 0; j < states; ++j) {
    double* column = &P(0, j);
    double v[N];
    for (int n = 0; n < N; ++n) v[n] = V(j, n);
    for (int i = 0; i <= j; ++i) {
      double d = U(i, 0) * v[0];
      for (int n = 1; n < N; ++n) d += U(i, n) * v[n];
      column[i] -= d;
    }
    for (int i = 0; i < j; ++i) P(j, i) = column[i];
  }
}

}  // namespace

AttitudeEkf::AttitudeEkf(const AttitudeEkfParams& params) : params_(params) {}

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
  }
  s.q_enu_from_board = q.normalized();
  // Turning at the start: the first sample's "up" may be off by the linear acceleration.
  const double tilt_std = std::min(std::max(params_.init_tilt_max_std_rad, params_.init_tilt_std_rad),
                                   params_.init_tilt_std_rad + params_.init_tilt_std_per_radps * s.rate_radps.norm());
  const double tilt_var = tilt_std * tilt_std;
  const double heading_var = params_.init_heading_std_rad * params_.init_heading_std_rad;
  const double bias_var = params_.init_bias_std_radps * params_.init_bias_std_radps;
  const Mat3 P_bb = relearn ? Mat3(s.P.block<3, 3>(3, 3)) : Mat3(bias_var * Mat3::Identity());
  s.P.setZero();
  s.P(0, 0) = tilt_var;
  s.P(1, 1) = tilt_var;
  s.P(2, 2) = relearn ? heading_var : kPi * kPi;  // unknown until a field is seen
  s.P.block<3, 3>(3, 3) = P_bb;
  s.lin_dir.setZero();
  if (params_.bounded_motion) {
    restart_motion();
  } else {
    const double lin_std = params_.accel_lin_floor_mps2 / params_.gravity_mps2;
    s.P(6, 6) = lin_std * lin_std;
    s.P(7, 7) = lin_std * lin_std;
  }
  if (!relearn) s.gyro_bias_radps.setZero();
  s.initialised = true;
  s.acc_lp_valid = false;
  s.heading_initialised = false;
  s.lost = false;
  s.dt_since_accel_s = 0.0;
  s.dt_since_mag_s = 0.0;
  s.accel_rejected = false;
  s.mag_used = false;
  if (field_uT != nullptr && finite3(*field_uT) && field_uT->norm() > 1.0) {
    initialise_heading(s.q_enu_from_board * (*field_uT));
  }
}

void AttitudeEkf::initialise_heading(const Vec3& field_world_uT) {
  AttitudeEkfState& s = state_;
  // Turn the world about z so the horizontal field points along the reference direction.
  const double home_heading = params_.declination_rad;
  const double delta = wrap_pi(field_heading(field_world_uT) - home_heading);
  s.q_enu_from_board = (quat_about_z(delta) * s.q_enu_from_board).normalized();
  const Vec3 m_w = quat_about_z(delta) * field_world_uT;
  set_snapped_heading_covariance(m_w, params_.init_heading_std_rad * params_.init_heading_std_rad);
  const double norm = m_w.norm();
  const double dip = std::atan2(-m_w.z(), std::hypot(m_w.x(), m_w.y()));
  if (!s.mag_ref_valid) {
    s.mag_ref_valid = true;
    s.mag_home_norm_uT = norm;
    s.mag_home_dip_rad = dip;
    s.mag_home_dip_std_rad = std::sqrt(std::max(0.0, mean_tilt_var()));
    s.mag_ref_samples = 1.0;
  }
  s.mag_ref_norm_uT = s.mag_home_norm_uT;
  s.mag_ref_dip_rad = s.mag_home_dip_rad;
  set_mag_ref_heading(home_heading);
  s.mag_ref_is_home = true;
  s.mag_norm_lp_uT = norm;
  s.mag_dip_lp_rad = dip;
  s.mag_lp_valid = true;
  s.mag_undisturbed_s = params_.mag_min_undisturbed_s;
  s.mag_gated_s = 0.0;
  s.mag_cand_s = 0.0;
  s.mag_disturbed = false;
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
  // The heading was just set from the field through the estimated tilt, so its error is the
  // tilt error seen through the field plus the field's own noise: taken as independent of
  // the tilt, with the tilt variance added.
  AttitudeEkfState& s = state_;
  const Eigen::Vector2d h = heading_tilt_coupling(field_world_uT);
  s.P.row(2).setZero();
  s.P.col(2).setZero();
  s.P(2, 2) = heading_noise_var + h.squaredNorm() * mean_tilt_var();
}

void AttitudeEkf::set_rate(const Vec3& rate_radps) {
  state_.rate_radps = rate_radps;
  state_.rate_norm_radps = rate_radps.norm();
}

void AttitudeEkf::set_mag_ref_heading(double heading_rad) {
  state_.mag_ref_heading_rad = heading_rad;
  state_.mag_ref_heading_sin = std::sin(heading_rad);
  state_.mag_ref_heading_cos = std::cos(heading_rad);
}

Vec3 AttitudeEkf::lowpass_accel(const Vec3& x, double dt_s) {
  AttitudeEkfState& s = state_;
  if (std::abs(dt_s - s.acc_lp_dt_s) > 1e-4 * s.acc_lp_dt_s) {  // timestamps jitter: reuse within 0.01 %
    // Bilinear-transform Butterworth, cutoff sqrt(2)/(2·pi·tau) as in VQF.
    const double fc = std::sqrt(2.0) / (2.0 * kPi * params_.accel_lp_tau_s);
    const double w = std::tan(kPi * std::min(fc * dt_s, 0.45));
    const double d = 1.0 + std::sqrt(2.0) * w + w * w;
    s.acc_lp_b0 = w * w / d;
    s.acc_lp_b1 = 2.0 * s.acc_lp_b0;
    s.acc_lp_b2 = s.acc_lp_b0;
    s.acc_lp_a1 = 2.0 * (w * w - 1.0) / d;
    s.acc_lp_a2 = (1.0 - std::sqrt(2.0) * w + w * w) / d;
    s.acc_lp_dt_s = dt_s;
  }
  const bool first = !s.acc_lp_valid;
  if (first) {  // start in steady state at the first sample
    s.acc_lp_s1 = (1.0 - s.acc_lp_b0) * x;
    s.acc_lp_s2 = (s.acc_lp_b2 - s.acc_lp_a2) * x;
    s.acc_lp_share_s1 = 1.0 - s.acc_lp_b0;
    s.acc_lp_share_s2 = s.acc_lp_b2 - s.acc_lp_a2;
    s.acc_lp_valid = true;
    // The rotation-integral filter starts in steady state too: no memory of other attitudes.
    s.acc_G.setZero();
    s.acc_J_s1.setZero();
    s.acc_J_s2.setZero();
    s.acc_J.setZero();
  }
  const Vec3 y = s.acc_lp_b0 * x + s.acc_lp_s1;
  s.acc_lp_s1 = s.acc_lp_b1 * x - s.acc_lp_a1 * y + s.acc_lp_s2;
  s.acc_lp_s2 = s.acc_lp_b2 * x - s.acc_lp_a2 * y;
  // The first sample's share: the filter's response to it alone, fed zeros afterwards.
  const double x_share = first ? 1.0 : 0.0;
  s.acc_lp_share = s.acc_lp_b0 * x_share + s.acc_lp_share_s1;
  s.acc_lp_share_s1 = s.acc_lp_b1 * x_share - s.acc_lp_a1 * s.acc_lp_share + s.acc_lp_share_s2;
  s.acc_lp_share_s2 = s.acc_lp_b2 * x_share - s.acc_lp_a2 * s.acc_lp_share;
  // The share decays geometrically and would end in the subnormal range, where it stays (the
  // smallest subnormal times the decay rounds back to itself) and makes every sample's
  // arithmetic on it slow: ~50 ns a sample after 12 min at 100 Hz on x86. Far below any term it
  // is added to (a variance of 1e-64 rad² next to ≥ 1e-6), it is exactly 0 from then on.
  if (std::abs(s.acc_lp_share) < kNegligibleShare && std::abs(s.acc_lp_share_s1) < kNegligibleShare &&
      std::abs(s.acc_lp_share_s2) < kNegligibleShare) {
    s.acc_lp_share = s.acc_lp_share_s1 = s.acc_lp_share_s2 = 0.0;
  }
  return y;
}

void AttitudeEkf::lowpass_rotation_integral() {
  // The same filter (coefficients of the last lowpass_accel) on G = ∫R dt; J = G − LP[G].
  // Re-centring keeps G and the states bounded: the filter has unit DC gain, so subtracting
  // a constant from its input shifts its states by their steady-state values for it.
  AttitudeEkfState& s = state_;
  const Mat3 G = s.acc_G;
  const Mat3 y = s.acc_lp_b0 * G + s.acc_J_s1;
  s.acc_J_s1 = s.acc_lp_b1 * G - s.acc_lp_a1 * y + s.acc_J_s2;
  s.acc_J_s2 = s.acc_lp_b2 * G - s.acc_lp_a2 * y;
  s.acc_J = G - y;
  s.acc_J_s1 -= (1.0 - s.acc_lp_b0) * G;
  s.acc_J_s2 -= (s.acc_lp_b2 - s.acc_lp_a2) * G;
  s.acc_G.setZero();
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
  if (params_.bounded_motion) {
    s.velocity_xy_mps += dx.segment<2>(6);
    s.position_xy_m += dx.segment<2>(8);
  } else {
    s.lin_dir += dx.segment<2>(6);
  }
  s.q_enu_from_board = renormalized(quat_exp(dx.head<3>()) * s.q_enu_from_board);
  s.gyro_bias_radps += dx.segment<3>(3);
  const double lim = params_.max_bias_radps;
  s.gyro_bias_radps = s.gyro_bias_radps.cwiseMax(-lim).cwiseMin(lim);
}

Vec3 AttitudeEkf::bias_gain_scale(const Vec3& dbias) {
  AttitudeEkfState& s = state_;
  Vec3 f = Vec3::Ones();
  const double bound = params_.gyro_bias_bound_radps;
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

void AttitudeEkf::update_rest_gyro(const Vec3& gyro_radps, double dt_s, double noise_var) {
  AttitudeEkfState& s = state_;
  if (!s.rest_lp_valid) {
    s.rest_gyro_lp_radps = gyro_radps;
    s.rest_lp_valid = true;
  }
  const double alpha = dt_s / (params_.rest_filter_tau_s + dt_s);
  s.rest_gyro_lp_radps += alpha * (gyro_radps - s.rest_gyro_lp_radps);
  const double th = params_.rest_gyro_threshold_radps;
  // The rate itself must be small too (a slow steady turn has low variance), allowing for
  // the bias still unknown.
  const double bias_std = std::sqrt(std::max(0.0, s.P.block<3, 3>(3, 3).diagonal().maxCoeff()));
  const bool gyro_ok = (gyro_radps - s.rest_gyro_lp_radps).squaredNorm() < th * th &&
                       (s.rest_gyro_lp_radps - s.gyro_bias_radps).norm() < th + 3.0 * bias_std;
  if (gyro_ok && s.rest_accel_ok && s.rest_field_ok) {
    s.rest_time_s += dt_s;
  } else {
    s.rest_time_s = 0.0;
  }
  s.at_rest = s.rest_time_s >= params_.rest_min_time_s;
  if (!s.at_rest || !s.initialised) return;
  // Zero-rate update: the gyro reads its bias. Three scalar updates (H = unit rows on the
  // bias block) cost less than one 3x3 inverse.
  const double r = noise_var * params_.rest_bias_noise_factor * params_.rest_bias_noise_factor;
  EkfVec dx = EkfVec::Zero();
  for (int i = 0; i < 3; ++i) {
    const int j = 3 + i;
    const double innov = gyro_radps[i] - (s.gyro_bias_radps[i] + dx[j]);
    const double S = s.P(j, j) + r;
    const EkfVec p = s.P.col(j);
    const EkfVec k = p * (1.0 / S);  // one division, not one per state
    dx += k * innov;
    subtract_symmetric<1>(s.P, k, p, used_states());
  }
  apply_correction(dx);
}

bool AttitudeEkf::low_pass_steady_since_rest_began(const Vec3& x, double dt_s, Vec3& lp, bool& lp_valid,
                                                   Vec3& anchor, double drift) {
  if (!lp_valid) {
    lp = x;
    lp_valid = true;
  }
  const double alpha = dt_s / (params_.rest_filter_tau_s + dt_s);
  lp += alpha * (x - lp);
  if (!(state_.rest_time_s > 0.0)) anchor = lp;  // a rest run starts here
  return (lp - anchor).squaredNorm() < drift * drift;
}

bool AttitudeEkf::predict(const Vec3& gyro_radps, double dt_s, double gyro_noise_var_radps2) {
  AttitudeEkfState& s = state_;
  if (!(dt_s > 0.0) || !std::isfinite(dt_s) || !finite3(gyro_radps)) return false;
  const double var = gyro_noise_var_radps2 > 0.0 ? gyro_noise_var_radps2
                                                 : params_.gyro_noise_std_radps * params_.gyro_noise_std_radps;
  s.dt_since_accel_s += dt_s;
  s.dt_since_mag_s += dt_s;
  if (dt_s > params_.max_gap_s && s.initialised) {
    s.lost = true;
    s.last_gyro_valid = false;
    s.rest_time_s = 0.0;
    s.at_rest = false;
    return false;
  }
  if (!s.initialised || s.lost) {
    set_rate(gyro_radps - s.gyro_bias_radps);  // for initialise(): is the board turning?
    s.last_gyro_valid = false;
    update_rest_gyro(gyro_radps, dt_s, var);
    return false;
  }
  set_rate(gyro_radps - s.gyro_bias_radps);
  Vec3 interval_rate = s.rate_radps;
  if (params_.gyro_delay_s >= 0.0 && s.last_gyro_valid) {
    // The reading is the rate gyro_delay_s before its timestamp; the step needs the rate at
    // the middle of (t − dt, t]: along the line through the last two readings (extrapolated
    // by at most one step, for a delay far beyond the sample period).
    const double f = std::clamp((params_.gyro_delay_s - 0.5 * dt_s) / dt_s, -0.5, 1.0);
    interval_rate += f * (gyro_radps - s.last_gyro_radps);
  }
  s.last_gyro_radps = gyro_radps;
  s.last_gyro_valid = true;
  const Vec3 dtheta = interval_rate * dt_s;
  s.q_enu_from_board = renormalized(s.q_enu_from_board * quat_exp(dtheta));

  // Error dynamics in the world frame: dtheta' = dtheta − M·dbias (M = R·dt) and, in the free
  // model, lin_dir' = φ·lin_dir: P' = Φ·P·Φᵀ + Q. Φ changes rows and columns 0-2 only (and
  // scales 6-7 by φ). Columns 0-2 of P·Φᵀ first (contiguous in P: packed arithmetic), then Φ from the
  // left on their attitude rows; mirrored into rows 0-2. (Block by block with transposed stores
  // it cost twice the instructions.) With P = [A B; Bᵀ C]: A' = A − M·Bᵀ − B·Mᵀ + M·C·Mᵀ + Qa,
  // B' = B − M·C, C' = C + Qb.
  const Mat3 M = s.q_enu_from_board.toRotationMatrix() * dt_s;
  if (params_.accel_lp_tau_s > 0.0) s.acc_G += M;
  // Linear-acceleration direction: first-order Gauss–Markov, d' = φ·d + w, with the
  // stationary variance the measured linear-acceleration level gives.
  // The sample period rarely changes: exp only when it does (and never under bounded motion,
  // which does not use it; lin_phi and lin_phi_dt_s change together, so a free filter that
  // takes over this state still finds a φ that belongs to its dt).
  if (!params_.bounded_motion && dt_s != s.lin_phi_dt_s) {
    s.lin_phi = std::exp(-dt_s / std::max(params_.accel_lin_corr_s, 1e-3));
    s.lin_phi_dt_s = dt_s;
  }
  Eigen::Matrix<double, kEkfStates, 3> X = s.P.leftCols<3>();  // columns 0-2 of P·Φᵀ
  X.noalias() -= s.P.middleCols<3>(3) * M.transpose();
  Mat3 A = X.topRows<3>();
  A.noalias() -= M * X.middleRows<3>(3);
  const double k_rot = params_.gyro_rotation_noise_rad_rtrad;
  const double q_att = var * dt_s * dt_s + k_rot * k_rot * s.rate_norm_radps * dt_s;
  A.diagonal().array() += q_att;
  X.topRows<3>() = 0.5 * (A + A.transpose());
  // The free model's decay; bounded motion has none here (its prior acts in
  // update_accel_bounded_motion), so its rows and columns 6-7 are left as they are.
  const double phi = s.lin_phi;
  if (!params_.bounded_motion) X.middleRows<2>(6) *= phi;
  s.P.leftCols<3>() = X;
  s.P.topRows<3>() = X.transpose();
  const double q_bias = params_.gyro_bias_random_walk_radps_rts * params_.gyro_bias_random_walk_radps_rts * dt_s;
  s.P.block<3, 3>(3, 3).diagonal().array() += q_bias;
  if (!params_.bounded_motion) {
    const double g = params_.gravity_mps2;
    const double lin_var = (params_.accel_lin_floor_mps2 * params_.accel_lin_floor_mps2) / (g * g);
    s.P.block<3, 2>(3, 6) *= phi;
    s.P.block<2, 3>(6, 3) *= phi;
    s.P.block<2, 2>(6, 6) *= phi * phi;
    s.P.block<2, 2>(6, 6).diagonal().array() += lin_var * (1.0 - phi * phi);
    s.lin_dir *= phi;
  }

  update_rest_gyro(gyro_radps, dt_s, var);
  return true;
}

bool AttitudeEkf::update_accel(const Vec3& accel_mps2, double accel_noise_var_mps2sq) {
  AttitudeEkfState& s = state_;
  if (!finite3(accel_mps2)) return false;
  const bool tracking = s.initialised && !s.lost;
  const double dt = s.dt_since_accel_s;  // fuse_accel consumes it
  const bool fused = fuse_accel(accel_mps2, accel_noise_var_mps2sq);
  // Counted only while tracking, before and after this sample (not when it initialised).
  if (!tracking || !s.initialised || s.lost || !s.accel_rejected) {
    s.accel_refused_s = 0.0;
    return fused;
  }
  s.accel_refused_s += dt;
  // Relearn only from a sample that is mostly gravity: not in the middle of a manoeuvre.
  const double g = params_.gravity_mps2;
  if (params_.accel_recovery_s > 0.0 && s.accel_refused_s > params_.accel_recovery_s &&
      std::abs(accel_mps2.norm() - g) < params_.accel_reject_mps2) {
    recover_tilt(accel_mps2);
  }
  return fused;
}

void AttitudeEkf::recover_tilt(const Vec3& accel_mps2) {
  AttitudeEkfState& s = state_;
  s.lost = true;  // initialise() keeps the heading and the bias as after a gap
  initialise(accel_mps2, nullptr);
  // The bias it was sure of is what led the tilt astray: back to its prior uncertainty.
  const double bias_var = params_.init_bias_std_radps * params_.init_bias_std_radps;
  s.P.block<3, 3>(3, 3) = bias_var * Mat3::Identity();
  s.rest_time_s = 0.0;
  s.at_rest = false;
  s.accel_refused_s = 0.0;
  ++s.reset_counter;
  ++s.accel_recoveries;
}

bool AttitudeEkf::fuse_accel(const Vec3& accel_mps2, double accel_noise_var_mps2sq) {
  AttitudeEkfState& s = state_;
  const double g = params_.gravity_mps2;
  const double var = accel_noise_var_mps2sq > 0.0 ? accel_noise_var_mps2sq
                                                  : params_.accel_noise_std_mps2 * params_.accel_noise_std_mps2;
  // Rest detector, accelerometer half.
  const double dt = s.dt_since_accel_s;
  s.dt_since_accel_s = 0.0;
  const bool steady = low_pass_steady_since_rest_began(accel_mps2, dt, s.rest_accel_lp_mps2, s.rest_accel_lp_valid,
                                                       s.rest_accel_anchor_mps2, params_.rest_accel_drift_mps2);
  const double th_a = params_.rest_accel_threshold_mps2;
  s.rest_accel_ok = (accel_mps2 - s.rest_accel_lp_mps2).squaredNorm() < th_a * th_a && steady;

  const double n = accel_mps2.norm();
  if (!s.initialised || s.lost) {
    if (n < 0.5 * g || n > 1.5 * g) return false;  // no usable gravity direction to start from
    const bool relearn = s.lost;
    initialise(accel_mps2, nullptr);
    if (relearn) ++s.reset_counter;
    return false;
  }
  if (params_.bounded_motion) return update_accel_bounded_motion(accel_mps2, dt, var);
  Vec3 v = s.q_enu_from_board * accel_mps2;  // specific force in the world
  const bool lowpassed = params_.accel_lp_tau_s > 0.0 && dt > 0.0;
  if (lowpassed) {
    v = lowpass_accel(v, dt);
    lowpass_rotation_integral();
  } else {
    s.acc_J.setZero();
    s.acc_G.setZero();
  }
  const double n_lp = v.norm();
  const double dnorm = std::abs(n_lp - g);
  if (dnorm > params_.accel_reject_mps2 || n_lp < 1e-6) {
    s.accel_rejected = true;
    return false;
  }
  const Vec3 u = v / n_lp;  // measured "up" in the world
  // Model (see the header): u_xy = up × (dtheta + J·dbias) + lin_dir + white noise, where
  // up × x = (−x_y, x_x). H = [Hθ, Hθ·J, I2] with Hθ = [[0, −1, 0], [1, 0, 0]]:
  //   row 0 = [0, −1, 0, −J(1,:), 1, 0],  row 1 = [1, 0, 0, J(0,:), 0, 1].
  // H is unit entries apart from the bias block, so P·Hᵀ and H·P·Hᵀ are assembled from the
  // columns it selects instead of dense 8×8 products.
  const Vec3 j0 = s.acc_J.row(0).transpose();
  const Vec3 j1 = s.acc_J.row(1).transpose();
  Eigen::Matrix<double, kEkfStates, 2> PHt;
  PHt.col(0) = s.P.col(6) - s.P.col(1);
  PHt.col(0).noalias() -= s.P.middleCols<3>(3) * j1;
  PHt.col(1) = s.P.col(7) + s.P.col(0);
  PHt.col(1).noalias() += s.P.middleCols<3>(3) * j0;
  const double S01 = PHt(6, 1) - PHt(1, 1) - j1.dot(PHt.block<3, 1>(3, 1));
  const double S10 = PHt(7, 0) + PHt(0, 0) + j0.dot(PHt.block<3, 1>(3, 0));
  const Eigen::Vector2d nu = Eigen::Vector2d(u.x(), u.y()) - s.lin_dir;
  const double rate_std = params_.accel_rate_std_rad_per_radps * s.rate_norm_radps;
  const double start_std = lowpassed ? s.acc_lp_share * params_.accel_start_std_rad : 0.0;
  const double r = var / (g * g) + params_.accel_motion_std_rad * params_.accel_motion_std_rad +
                   rate_std * rate_std + start_std * start_std;
  Eigen::Matrix2d S;
  S(0, 0) = PHt(6, 0) - PHt(1, 0) - j1.dot(PHt.block<3, 1>(3, 0)) + r;
  S(1, 1) = PHt(7, 1) + PHt(0, 1) + j0.dot(PHt.block<3, 1>(3, 1)) + r;
  S(0, 1) = 0.5 * (S01 + S10);
  S(1, 0) = S(0, 1);
  s.accel_rejected = false;
  s.bias_bounded = false;
  gated_update(PHt, S, nu);
  return true;
}

void AttitudeEkf::gated_update(const Eigen::Matrix<double, kEkfStates, 2>& PHt, const Eigen::Matrix2d& S,
                               const Eigen::Vector2d& nu) {
  AttitudeEkfState& s = state_;
  Eigen::Matrix2d S_inv = S.inverse();
  const double m2 = nu.dot(S_inv * nu);
  if (m2 > params_.accel_gate_chi2) {
    // Huber-like: inflate S (equivalently R by a PSD amount) until the sample sits on the gate.
    S_inv *= params_.accel_gate_chi2 / m2;
    s.accel_rejected = true;
  }
  Eigen::Matrix<double, kEkfStates, 2> K = PHt * S_inv;
  // Joseph form for the gain that is optimal for the used S_u = c⁻¹·S (c = 1, or the gate
  // scale): P − K·PHtᵀ − PHt·Kᵀ + K·S_u·Kᵀ = P − c·PHt·S⁻¹·PHtᵀ = P − K·PHtᵀ, a symmetric
  // rank-2 update.
  subtract_symmetric<2>(s.P, K, PHt, used_states());
  bound_bias_rows(K, nu, S_inv);
  apply_correction(K * nu);
}

void AttitudeEkf::restart_motion() {
  AttitudeEkfState& s = state_;
  s.velocity_xy_mps.setZero();
  s.position_xy_m.setZero();
  s.P.middleRows<4>(6).setZero();
  s.P.middleCols<4>(6).setZero();
  const double var = params_.bounded_velocity_std_mps * params_.bounded_velocity_std_mps;
  s.P(6, 6) = var;
  s.P(7, 7) = var;
  const double pvar = params_.bounded_position_std_m * params_.bounded_position_std_m;
  s.P(8, 8) = pvar;
  s.P(9, 9) = pvar;
}

void AttitudeEkf::take_over_from(const AttitudeEkf& other) {
  const std::uint32_t reset_counter = state_.reset_counter;
  const std::uint32_t motion_resets = state_.motion_resets;
  const std::uint32_t accel_recoveries = state_.accel_recoveries;
  const std::uint32_t bias_bound_hits = state_.bias_bound_hits;
  state_ = other.state_;
  state_.reset_counter = reset_counter;
  state_.motion_resets = motion_resets;
  state_.accel_recoveries = accel_recoveries;
  state_.bias_bound_hits = bias_bound_hits;
  // States 6-9 mean something else in a free filter (the linear-acceleration direction).
  if (params_.bounded_motion && !other.params_.bounded_motion) restart_motion();
  if (!params_.bounded_motion && other.params_.bounded_motion) restart_linear_acceleration();
}

void AttitudeEkf::restart_linear_acceleration() {
  AttitudeEkfState& s = state_;
  s.lin_dir.setZero();
  s.P.middleRows<4>(6).setZero();
  s.P.middleCols<4>(6).setZero();
  const double lin_std = params_.accel_lin_floor_mps2 / params_.gravity_mps2;
  s.P(6, 6) = lin_std * lin_std;
  s.P(7, 7) = lin_std * lin_std;
  s.acc_lp_valid = false;
}

bool AttitudeEkf::update_accel_bounded_motion(const Vec3& accel_mps2, double dt, double var) {
  AttitudeEkfState& s = state_;
  if (!(dt > 0.0)) return false;
  const Vec3 f = s.q_enu_from_board * accel_mps2;  // specific force in the world
  // d(velocity error)/dt = dtheta × f (world-frame attitude error): F, the rows x and y of −[f]×.
  Eigen::Matrix<double, 2, 3> F;
  F << 0.0, f.z(), -f.y(), -f.z(), 0.0, f.x();
  // Propagate over the interval: P' = T·P·Tᵀ + Q with T = I except rows 6, 7 (+= dt·F on the
  // attitude) and, with the position, rows 8, 9 (+= dt on the velocity). Only rows and columns 6-9
  // change. Their columns first, P·Tᵀ (contiguous in P: packed arithmetic), then the 4×4 block
  // takes T from the left; the columns are mirrored into the rows (row-wise updates of the
  // column-major P were half of this function's instructions).
  const bool with_position = tracks_position();
  if (with_position) s.position_xy_m += dt * s.velocity_xy_mps;
  const Eigen::Matrix<double, 2, 3> F_dt = F * dt;
  Eigen::Matrix<double, kEkfStates, 4> cols = s.P.middleCols<4>(6);
  cols.leftCols<2>() += s.P.leftCols<3>() * F_dt.transpose();
  if (with_position) cols.rightCols<2>() += dt * s.P.middleCols<2>(6);
  Eigen::Matrix4d block = cols.middleRows<4>(6);
  block.topRows<2>() += F_dt * cols.topRows<3>();
  if (with_position) block.bottomRows<2>() += dt * cols.middleRows<2>(6);
  cols.middleRows<4>(6) = 0.5 * (block + block.transpose());  // equal in exact arithmetic
  s.P.middleCols<4>(6) = cols;
  s.P.middleRows<4>(6) = cols.transpose();
  s.P(6, 6) += var * dt * dt;
  s.P(7, 7) += var * dt * dt;
  s.velocity_xy_mps += Eigen::Vector2d(f.x(), f.y()) * dt;  // gravity has no horizontal part
  const double sigma = params_.bounded_velocity_std_mps;
  const double k_reset2 = params_.bounded_motion_reset_sigma * params_.bounded_motion_reset_sigma;
  if (s.velocity_xy_mps.squaredNorm() > k_reset2 * sigma * sigma ||
      (with_position && s.position_xy_m.squaredNorm() >
                            k_reset2 * params_.bounded_position_std_m * params_.bounded_position_std_m)) {
    restart_motion();  // not sway: the board is going somewhere
    ++s.motion_resets;
  }
  s.accel_rejected = false;
  s.bias_bounded = false;
  // The prior: a_lin + v/τ + ω0²·p = w, w white with PSD 2σ_v²/τ, so per sample variance
  // 2σ_v²/(τ·dt); the accelerometer's own noise, and the centripetal jitter of a turning
  // hand-held body (accel_rate_std), on top. Predicted 0; h = f_xy + v/τ + ω0²·p.
  const double tau = params_.bounded_velocity_corr_s;
  const double w0sq =
      with_position ? sigma * sigma / (params_.bounded_position_std_m * params_.bounded_position_std_m) : 0.0;
  const double rate_std = params_.accel_rate_std_rad_per_radps * s.rate_norm_radps * params_.gravity_mps2;
  const double r = 2.0 * sigma * sigma / (tau * dt) + var + rate_std * rate_std;
  const Eigen::Vector2d h = Eigen::Vector2d(f.x(), f.y()) + s.velocity_xy_mps / tau + w0sq * s.position_xy_m;
  apply_bounded_motion_update(F, 1.0 / tau, w0sq, -h, r);  // H = [F, 0, I2/τ, ω0²·I2]
  if (s.at_rest) {  // zero-velocity update: H = [0, 0, I2, 0]
    const double r_rest = params_.rest_velocity_std_mps * params_.rest_velocity_std_mps;
    apply_bounded_motion_update(Eigen::Matrix<double, 2, 3>::Zero(), 1.0, 0.0, -s.velocity_xy_mps, r_rest);
  }
  return true;
}

void AttitudeEkf::apply_bounded_motion_update(const Eigen::Matrix<double, 2, 3>& H_attitude, double h_velocity,
                                              double h_position, const Eigen::Vector2d& nu, double noise_var) {
  const EkfMat& P = state_.P;
  Eigen::Matrix<double, kEkfStates, 2> PHt = h_velocity * P.middleCols<2>(6);
  PHt.noalias() += P.leftCols<3>() * H_attitude.transpose();
  if (h_position != 0.0) PHt += h_position * P.middleCols<2>(8);
  Eigen::Matrix2d S = h_velocity * PHt.middleRows<2>(6);
  S.noalias() += H_attitude * PHt.topRows<3>();
  if (h_position != 0.0) S += h_position * PHt.middleRows<2>(8);
  S(0, 0) += noise_var;
  S(1, 1) += noise_var;
  S(0, 1) = S(1, 0) = 0.5 * (S(0, 1) + S(1, 0));
  gated_update(PHt, S, nu);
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

bool AttitudeEkf::update_mag(const Vec3& field_uT, double field_noise_var_uT2) {
  AttitudeEkfState& s = state_;
  s.mag_used = false;
  if (!finite3(field_uT) || !s.initialised || s.lost) return false;
  if (params_.mag_skip_repeated && field_uT == s.mag_last_field_uT) return false;
  s.mag_last_field_uT = field_uT;
  const double dt = s.dt_since_mag_s;
  s.dt_since_mag_s = 0.0;
  // Rest detector, field half: a turn about the vertical moves the field, not gravity.
  s.rest_field_ok = low_pass_steady_since_rest_began(field_uT, dt, s.rest_field_lp_uT, s.rest_field_lp_valid,
                                                     s.rest_field_anchor_uT, params_.rest_field_drift_uT);
  const double var = field_noise_var_uT2 > 0.0 ? field_noise_var_uT2 : params_.mag_noise_std_uT * params_.mag_noise_std_uT;
  // The field was measured mag_delay_s ago: express it with the attitude of that instant.
  const Vec3 m_w = params_.mag_delay_s != 0.0
                       ? Vec3((s.q_enu_from_board * quat_exp(-params_.mag_delay_s * s.rate_radps)) * field_uT)
                       : Vec3(s.q_enu_from_board * field_uT);
  const double norm = m_w.norm();
  const double h = std::sqrt(m_w.x() * m_w.x() + m_w.y() * m_w.y());  // µT: no overflow to guard against
  if (norm < 1.0) return false;  // no field worth the name (a dead sensor reads zeros)
  if (!s.heading_initialised) {
    initialise_heading(m_w);
    ++s.reset_counter;  // the heading snaps to the field: the output jumps
    return false;
  }
  const double dip = atan2_nonnegative_x(-m_w.z(), h);
  if (!s.mag_lp_valid) {
    s.mag_norm_lp_uT = norm;
    s.mag_dip_lp_rad = dip;
    s.mag_lp_valid = true;
  }
  const double alpha = dt / (params_.mag_current_tau_s + dt);
  s.mag_norm_lp_uT += alpha * (norm - s.mag_norm_lp_uT);
  s.mag_dip_lp_rad += alpha * (dip - s.mag_dip_lp_rad);

  const double th_norm = params_.mag_norm_threshold;
  const double th_dip = params_.mag_dip_threshold_rad;
  auto matches = [&](double ref_norm, double ref_dip, double ref_dip_std) {
    return std::abs(s.mag_norm_lp_uT - ref_norm) < th_norm * ref_norm &&
           std::abs(s.mag_dip_lp_rad - ref_dip) < th_dip + 3.0 * ref_dip_std;
  };
  // Only the home reference was learned through a tilt of known uncertainty; a new field's is
  // taken as it stands.
  const auto ref_dip_std = [&s] { return s.mag_ref_is_home ? s.mag_home_dip_std_rad : 0.0; };
  // Back home: the Earth field the heading was defined on is there again.
  if (!s.mag_ref_is_home && matches(s.mag_home_norm_uT, s.mag_home_dip_rad, s.mag_home_dip_std_rad)) {
    s.mag_ref_norm_uT = s.mag_home_norm_uT;
    s.mag_ref_dip_rad = s.mag_home_dip_rad;
    set_mag_ref_heading(params_.declination_rad);
    s.mag_ref_is_home = true;
  }
  const bool field_ok = matches(s.mag_ref_norm_uT, s.mag_ref_dip_rad, ref_dip_std());
  if (field_ok) {
    s.mag_undisturbed_s += dt;
    s.mag_cand_s = 0.0;
  } else {
    s.mag_undisturbed_s = 0.0;
    // A new field candidate: stable norm, dip and (gyro-held) world direction.
    const double horiz_angle = s.mag_cand_s > 0.0
                                   ? std::abs(wrap_pi(field_heading(m_w) - field_heading(s.mag_cand_field_world_uT)))
                                   : 0.0;
    if (s.mag_cand_s > 0.0 && std::abs(s.mag_norm_lp_uT - s.mag_cand_norm_uT) < th_norm * s.mag_cand_norm_uT &&
        std::abs(s.mag_dip_lp_rad - s.mag_cand_dip_rad) < th_dip && horiz_angle < th_dip) {
      const double beta = dt / (1.0 + dt);  // 1 s smoothing of the candidate
      s.mag_cand_norm_uT += beta * (s.mag_norm_lp_uT - s.mag_cand_norm_uT);
      s.mag_cand_dip_rad += beta * (s.mag_dip_lp_rad - s.mag_cand_dip_rad);
      s.mag_cand_field_world_uT += beta * (m_w - s.mag_cand_field_world_uT);
      s.mag_cand_s += dt;
    } else {
      s.mag_cand_norm_uT = s.mag_norm_lp_uT;
      s.mag_cand_dip_rad = s.mag_dip_lp_rad;
      s.mag_cand_field_world_uT = m_w;
      s.mag_cand_s = std::max(dt, 1e-9);
    }
    if (s.mag_cand_s >= params_.mag_new_field_s) {
      s.mag_ref_norm_uT = s.mag_cand_norm_uT;
      s.mag_ref_dip_rad = s.mag_cand_dip_rad;
      set_mag_ref_heading(field_heading(s.mag_cand_field_world_uT));
      s.mag_ref_is_home = false;
      s.mag_cand_s = 0.0;
      s.mag_undisturbed_s = params_.mag_min_undisturbed_s;
    }
  }
  s.mag_disturbed = !matches(s.mag_ref_norm_uT, s.mag_ref_dip_rad, ref_dip_std());
  // Field steadiness against the reference -> the model std of this heading update.
  {
    const double dn = (norm - s.mag_ref_norm_uT) / std::max(s.mag_ref_norm_uT, 1.0);
    const double dd = wrap_pi(dip - s.mag_ref_dip_rad);
    const double dev2 = dn * dn + dd * dd;
    if (!s.mag_dev_valid) {
      s.mag_dev_ms = dev2;
      s.mag_dev_valid = true;
    }
    const double a_dev = dt / (params_.mag_steady_tau_s + dt);
    s.mag_dev_ms += a_dev * (dev2 - s.mag_dev_ms);
    // Sensor noise alone: var/|m|² in the relative norm and about the same in the dip.
    const double excess = std::max(0.0, s.mag_dev_ms - 2.0 * var / (norm * norm));
    s.mag_model_std_now_rad = std::clamp(params_.mag_model_gain * std::sqrt(excess), params_.mag_model_min_std_rad,
                                         std::max(params_.mag_model_std_rad, params_.mag_model_min_std_rad));
  }
  if (s.mag_disturbed || s.mag_undisturbed_s < params_.mag_min_undisturbed_s) return false;

  // field_heading(m_w) − reference, as the heading of the field turned back by the reference.
  const double innov = atan2_near_zero(m_w.x() * s.mag_ref_heading_cos - m_w.y() * s.mag_ref_heading_sin,
                                       m_w.y() * s.mag_ref_heading_cos + m_w.x() * s.mag_ref_heading_sin);
  const double h_safe = std::max(h, 1.0);
  const double timing_std = params_.mag_timing_s * s.rate_norm_radps;
  const double model_std = s.mag_model_std_now_rad;
  double r = var / (h_safe * h_safe) + model_std * model_std + timing_std * timing_std;
  // Tilt errors leak into the horizontal projection by tan(dip): their variance is added.
  const Eigen::Vector2d coupling = heading_tilt_coupling(m_w);
  const EkfVec p = s.P.col(2);  // P·Hᵀ, H = [0, 0, 1, 0…]
  r += coupling.squaredNorm() * mean_tilt_var();  // tan²(dip), capped
  const double S = p[2] + r;
  if (innov * innov > params_.mag_gate_chi2 * S) {
    s.mag_gated_s += dt;
    if (s.mag_gated_s > params_.mag_reacquire_s) {
      // A clean field (right norm and dip) refused for this long: the heading is what is
      // wrong. Re-acquire it from the field against the current reference; a counted jump.
      const double delta = innov;
      s.q_enu_from_board = (quat_about_z(delta) * s.q_enu_from_board).normalized();
      set_snapped_heading_covariance(quat_about_z(delta) * m_w,
                                     params_.mag_reacquire_std_rad * params_.mag_reacquire_std_rad);
      s.mag_gated_s = 0.0;
      ++s.reset_counter;
    }
    return false;
  }
  s.mag_gated_s = 0.0;
  // Gain restricted to heading and bias (Schmidt-style); the Joseph form keeps P right for
  // the suboptimal gain: P' = P - k p^T - p k^T + S k k^T, p = P·H^T.
  EkfVec k = p * (1.0 / S);  // one division, not one per state
  k[0] = 0.0;
  k[1] = 0.0;
  k[6] = 0.0;
  k[7] = 0.0;
  k[8] = 0.0;
  k[9] = 0.0;
  if (!params_.mag_corrects_bias) k.segment<3>(3).setZero();
  if (k[3] != 0.0 || k[4] != 0.0 || k[5] != 0.0) {
    // The Joseph form below is exact for any gain: bounding the bias rows needs nothing else.
    k.segment<3>(3) = k.segment<3>(3).cwiseProduct(bias_gain_scale(k.segment<3>(3) * innov));
  }
  // k is zero outside heading (2) and bias (3..5), and outside heading alone by default:
  // only the rows (and mirrored columns) of the non-zero entries change. Each entry is
  // written in a form symmetric in (i, j), so P stays exactly symmetric.
  const bool bias_gain = k[3] != 0.0 || k[4] != 0.0 || k[5] != 0.0;
  const int last_row = bias_gain ? 5 : 2;
  for (int i = 2; i <= last_row; ++i) {
    for (int j = 0; j < used_states(); ++j) {
      if (j >= 2 && j < i) continue;  // done as row j
      s.P(i, j) -= k[i] * p[j] + p[i] * k[j] - S * (k[i] * k[j]);
      s.P(j, i) = s.P(i, j);
    }
  }
  apply_correction(k * innov);

  // Learn the reference from clean, used samples (fast at first: a running mean).
  s.mag_ref_samples = std::min(s.mag_ref_samples + 1.0, 1e9);
  const double a_ref = std::max(dt / params_.mag_ref_tau_s, 1.0 / s.mag_ref_samples);
  s.mag_ref_norm_uT += a_ref * (norm - s.mag_ref_norm_uT);
  s.mag_ref_dip_rad += a_ref * (dip - s.mag_ref_dip_rad);
  if (s.mag_ref_is_home) {
    s.mag_home_norm_uT = s.mag_ref_norm_uT;
    s.mag_home_dip_rad = s.mag_ref_dip_rad;
    s.mag_home_dip_std_rad += a_ref * (std::sqrt(std::max(0.0, mean_tilt_var())) - s.mag_home_dip_std_rad);
  }
  s.mag_used = true;
  return true;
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
      predict(sample.gyro_radps, dt, sample.gyro_noise_var_radps2);
    } else if (s.initialised) {
      // Gyro dropout: hold the last rate, with its noise doubled for the doubt.
      predict(s.rate_radps + s.gyro_bias_radps, dt, 4.0 * params_.gyro_noise_std_radps * params_.gyro_noise_std_radps);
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

void AttitudeEkf::estimate(AttitudeEstimate& e) const {
  const AttitudeEkfState& s = state_;
  e = AttitudeEstimate{};
  e.q_world_from_board = to_world_frame(s.q_enu_from_board, params_.world_frame);
  e.angular_velocity_radps = s.rate_radps;
  if (params_.world_frame == WorldFrame::enu) {
    // Straight from P: through the Mat3 the conversion returns, the copy stalled on store
    // forwarding (half of this function's time).
    e.attitude_covariance_rad2 = s.P.topLeftCorner<3, 3>();
  } else {
    e.attitude_covariance_rad2 = covariance_to_world_frame(s.P.topLeftCorner<3, 3>(), params_.world_frame);
  }
  e.gyro_bias_radps = s.gyro_bias_radps;
  e.gyro_bias_std_radps = s.P.block<3, 3>(3, 3).diagonal().cwiseMax(0.0).cwiseSqrt();
  e.initialised = s.initialised && !s.lost;
  e.at_rest = s.at_rest;
  e.mag_disturbed = s.mag_disturbed;
  e.mag_unused = !s.mag_used;
  e.accel_rejected = s.accel_rejected;
  e.bias_bounded = s.bias_bounded;
  e.bias_bound_hits = s.bias_bound_hits;
  e.reset_counter = s.reset_counter;
  e.motion_resets = s.motion_resets;
  e.motion_bounded = params_.bounded_motion;
  e.accel_recoveries = s.accel_recoveries;
}

}  // namespace imu::fusion
