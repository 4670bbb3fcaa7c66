// Gyro propagation of the attitude filter: the nominal attitude and the error covariance.
#include <algorithm>
#include <cmath>

#include "fusion/attitude_ekf.hpp"
#include "fusion/attitude_ekf_math.hpp"
#include "fusion/fast_math.hpp"
#include "fusion/rotation.hpp"

namespace imu::fusion {

bool AttitudeEkf::predict(const Vec3& gyro_radps, double dt_s, double gyro_noise_var_radps2, double gyro_time_var_s2) {
  AttitudeEkfState& s = state_;
  if (!(dt_s > 0.0) || !std::isfinite(dt_s) || !finite3(gyro_radps)) return false;
  const double var = gyro_noise_var_radps2 > 0.0 ? gyro_noise_var_radps2
                                                 : params_.gyro.noise_sigma_radps * params_.gyro.noise_sigma_radps;
  s.dt_since_accel_s += dt_s;
  s.dt_since_mag_s += dt_s;
  if (dt_s > params_.max_gap_s && s.initialised) {
    s.lost = true;
    s.last_gyro_valid = false;
    s.history.clear();
    rest_detector::interrupt(s.rest);
    return false;
  }
  const bool tracking = s.initialised && !s.lost;
  set_rate(gyro_radps - s.gyro_bias_radps);  // untracked: for initialise(), is the board turning?
  // World from board, times dt: how this reading's rate turned the attitude (none untracked).
  Mat3 M = Mat3::Zero();
  if (tracking) {
    // The rate's change over the step, along the line through the last two readings (the bias
    // cancels in it).
    const Vec3 rate_change = s.last_gyro_valid ? Vec3(gyro_radps - s.last_gyro_radps) : Vec3::Zero();
    const Vec3 dtheta = step_turn(gyro_radps, rate_change, dt_s);
    s.q_enu_from_board = renormalized(s.q_enu_from_board * quat_exp(dtheta));
    s.history.push(dt_s, dtheta);
    M = s.q_enu_from_board.toRotationMatrix() * dt_s;
    const Vec3 up_dt = M.row(2).transpose();  // the board's up, times dt
    s.heading_bias_sensitivity_s += up_dt;
    for (int j = 0; j < 3; ++j) s.heading_scale_sensitivity_rad.col(j) += (dtheta[j] / dt_s) * up_dt;  // up·ωᵀ·dt
    if (params_.accel.lp_tau_s > 0.0) s.acc_G += M;
    // A reading sampled δ later than its delay states is the rate of that instant: off by
    // ω̇·δ ≈ (Δω/dt)·δ, which turns the step by Δω·δ (world frame R·Δω·δ, R·Δω = M·Δω/dt).
    const Vec3 instant_turn = M * rate_change / dt_s;
    propagate_covariance(M, dt_s, var, gyro_time_var_s2 * instant_turn * instant_turn.transpose());
  } else {
    s.last_gyro_valid = false;
    s.history.clear();
  }
  const double bias_std = std::sqrt(std::max(0.0, s.P.block<3, 3>(3, 3).diagonal().maxCoeff()));
  if (rest_detector::update_gyro(params_.rest, s.rest, gyro_radps, dt_s, s.gyro_bias_radps, bias_std) &&
      s.initialised) {
    update_rest_bias(gyro_radps, var, M);
  }
  return tracking;
}

Vec3 AttitudeEkf::step_turn(const Vec3& gyro_radps, const Vec3& rate_change_radps, double dt_s) {
  AttitudeEkfState& s = state_;
  s.last_gyro_radps = gyro_radps;
  s.last_gyro_valid = true;
  Vec3 interval_rate = s.rate_radps;
  if (params_.gyro.delay_s >= 0.0) {
    // The reading is the rate gyro.delay_s before its timestamp; the step needs the rate at
    // the middle of (t − dt, t]: along that line (extrapolated by at most one step, for a
    // delay far beyond the sample period).
    const double f = std::clamp((params_.gyro.delay_s - 0.5 * dt_s) / dt_s, -0.5, 1.0);
    interval_rate += f * rate_change_radps;
  }
  // Rotations about changing axes do not commute: a rate ω + (τ/dt)·Δω over the step (τ from
  // its middle) turns by ω·dt + (dt²/12)·ω × Δω to second order (the Bortz equation; the
  // coning term). Without it, fast turning about changing axes drifts the attitude as a gyro
  // bias would.
  return interval_rate * dt_s + (dt_s * dt_s / 12.0) * interval_rate.cross(rate_change_radps);
}

void AttitudeEkf::propagate_covariance(const Mat3& M, double dt_s, double var, const Mat3& instant_turn_cov_rad2) {
  // Error dynamics in the world frame: dtheta' = dtheta − M·dbias (M = R·dt) and, in the free
  // model, lin_dir' = φ·lin_dir: P' = Φ·P·Φᵀ + Q. Φ changes rows and columns 0-2 only (and
  // scales 6-7 by φ). With P = [A B; Bᵀ C]: A' = A − M·Bᵀ − B·Mᵀ + M·C·Mᵀ + Qa, B' = B − M·C,
  // C' = C + Qb. Columns 0-2 of P·Φᵀ first, then Φ from the left on their attitude rows;
  // mirrored into rows 0-2.
  AttitudeEkfState& s = state_;
  motion_model_.update_transition(dt_s, s.motion);
  Eigen::Matrix<double, kEkfStates, 3> X = s.P.leftCols<3>();  // columns 0-2 of P·Φᵀ
  X.noalias() -= s.P.middleCols<3>(3) * M.transpose();
  Mat3 A = X.topRows<3>();
  A.noalias() -= M * X.middleRows<3>(3);
  const double k_rot = params_.gyro.rotation_noise_rad_rtrad;
  const double q_att = var * dt_s * dt_s + k_rot * k_rot * s.rate_norm_radps * dt_s;
  A.diagonal().array() += q_att;
  A += instant_turn_cov_rad2;
  X.topRows<3>() = 0.5 * (A + A.transpose());
  motion_model_.decay_attitude_columns(X, s.motion);
  s.P.leftCols<3>() = X;
  s.P.topRows<3>() = X.transpose();
  const double q_bias = params_.gyro.bias_random_walk_radps_rts * params_.gyro.bias_random_walk_radps_rts * dt_s;
  s.P.block<3, 3>(3, 3).diagonal().array() += q_bias;
  // The field's calibration residual depends on the attitude: turning, the home dip as the
  // field shows it walks by mag.heading_residual_rad per √rad.
  const double k_dip = params_.mag.heading_residual_rad;
  s.P(kFieldDipState, kFieldDipState) += k_dip * k_dip * s.rate_norm_radps * dt_s;
  propagate_timing_variance(kMagAgeState, params_.mag.age_sigma_s, params_.mag.age_random_walk_s_rts, dt_s);
  propagate_timing_variance(kAccelDelayState, params_.accel.delay_sigma_s, params_.accel.delay_random_walk_s_rts, dt_s);
  motion_model_.decay(s.P, s.motion);
}

void AttitudeEkf::propagate_timing_variance(int i, double sigma0_s, double random_walk_s_rts, double dt_s) {
  // A timing error random-walks, its variance never above its prior's: beyond it, row and
  // column i are scaled down together, which keeps P positive semi-definite.
  AttitudeEkfState& s = state_;
  if (!(sigma0_s > 0.0)) return;  // the timing as told: its row of P stays zero
  double& var = s.P(i, i);
  var += random_walk_s_rts * random_walk_s_rts * dt_s;
  const double var_max = sigma0_s * sigma0_s;
  if (var <= var_max) return;
  const double c = std::sqrt(var_max / var);
  s.P.row(i) *= c;
  s.P.col(i) *= c;
  var = var_max;
}

}  // namespace imu::fusion
