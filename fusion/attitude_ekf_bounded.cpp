// The bounded-motion model's accelerometer update: the raw specific force integrates to a
// horizontal velocity and position whose damped-oscillator prior is the measurement
// (docs/design/attitude-filter.md). States 6-9 as fusion/bounded_motion_states.hpp says.
#include "fusion/attitude_ekf.hpp"
#include "fusion/attitude_ekf_math.hpp"

namespace imu::fusion {

bool AttitudeEkf::update_accel_bounded_motion(const Vec3& accel_mps2, double dt, double var) {
  AttitudeEkfState& s = state_;
  if (!(dt > 0.0)) return false;
  const double delay = accel_delay_in_use_s();
  const Vec3 f = to_world_at_age(accel_mps2, delay);  // specific force in the world
  // d(velocity error)/dt = dtheta × f (world-frame attitude error): F, the rows x and y of −[f]×.
  Eigen::Matrix<double, 2, 3> F;
  F << 0.0, f.z(), -f.y(), -f.z(), 0.0, f.x();
  // The attitude of the specific force's instant carries the bias error since then: the bias
  // columns F·bias_jacobian_at_age (zero without a delay).
  const bool delayed = delay > 0.0;
  const Eigen::Matrix<double, 2, 3> F_bias =
      delayed ? Eigen::Matrix<double, 2, 3>(F * bias_jacobian_at_age(delay)) : Eigen::Matrix<double, 2, 3>::Zero();
  // A reading older than taken for by δ was turned into the world with an attitude δ·ω_w too
  // late: the delay error's column (state 12) is F·(−ω_w).
  const Eigen::Vector2d F_delay = -(F * (s.q_enu_from_board * s.rate_radps));
  // Propagate over the interval: P' = T·P·Tᵀ + Q with T = I except rows 6, 7 (+= dt·F on the
  // attitude, dt·F_bias on the bias, dt·F_delay on the delay) and, with the position, rows 8, 9
  // (+= dt on the velocity). Only rows and columns 6-9 change: their columns first, P·Tᵀ, then
  // the 4×4 block takes T from the left; the columns are mirrored into the rows.
  const bool with_position = motion_model_.tracks_position();
  if (with_position) s.motion.position_xy_m += dt * s.motion.velocity_xy_mps;
  const Eigen::Matrix<double, 2, 3> F_dt = F * dt;
  Eigen::Matrix<double, kEkfStates, 4> cols = s.P.middleCols<4>(6);
  cols.leftCols<2>() += s.P.leftCols<3>() * F_dt.transpose();
  if (delayed) cols.leftCols<2>() += s.P.middleCols<3>(3) * (dt * F_bias).transpose();
  cols.leftCols<2>() += s.P.col(kAccelDelayState) * (dt * F_delay).transpose();
  if (with_position) cols.rightCols<2>() += dt * s.P.middleCols<2>(6);
  Eigen::Matrix4d block = cols.middleRows<4>(6);
  block.topRows<2>() += F_dt * cols.topRows<3>();
  if (delayed) block.topRows<2>() += (dt * F_bias) * cols.middleRows<3>(3);
  block.topRows<2>() += (dt * F_delay) * cols.row(kAccelDelayState);
  if (with_position) block.bottomRows<2>() += dt * cols.middleRows<2>(6);
  cols.middleRows<4>(6) = 0.5 * (block + block.transpose());  // equal in exact arithmetic
  s.P.middleCols<4>(6) = cols;
  s.P.middleRows<4>(6) = cols.transpose();
  s.P(6, 6) += var * dt * dt;
  s.P(7, 7) += var * dt * dt;
  s.motion.velocity_xy_mps += Eigen::Vector2d(f.x(), f.y()) * dt;  // gravity has no horizontal part
  const double sigma = params_.bounded.velocity_sigma_mps;
  const double k_reset2 = params_.bounded.reset_sigma * params_.bounded.reset_sigma;
  if (s.motion.velocity_xy_mps.squaredNorm() > k_reset2 * sigma * sigma ||
      (with_position && s.motion.position_xy_m.squaredNorm() >
                            k_reset2 * params_.bounded.position_sigma_m * params_.bounded.position_sigma_m)) {
    motion_model_.restart(s.P, s.motion);  // not sway: the board is going somewhere
    ++s.motion.motion_resets;
  }
  s.accel_rejected = false;
  s.bias_bounded = false;
  // The prior: a_lin + v/τ + ω0²·p = w, w white with PSD 2σ_v²/τ, so per sample variance
  // 2σ_v²/(τ·dt); the accelerometer's own noise, and the centripetal jitter of a turning
  // hand-held body (accel.rate_sigma_rad_per_radps), on top. Predicted 0; h = f_xy + v/τ + ω0²·p.
  const double tau = params_.bounded.velocity_corr_s;
  const double w0sq =
      with_position ? sigma * sigma / (params_.bounded.position_sigma_m * params_.bounded.position_sigma_m) : 0.0;
  const double rate_std = params_.accel.rate_sigma_rad_per_radps * s.rate_norm_radps * params_.gravity_mps2;
  const double r = 2.0 * sigma * sigma / (tau * dt) + var + rate_std * rate_std;
  const Eigen::Vector2d h =
      Eigen::Vector2d(f.x(), f.y()) + s.motion.velocity_xy_mps / tau + w0sq * s.motion.position_xy_m;
  apply_bounded_motion_update(F, F_bias, 1.0 / tau, w0sq, F_delay, -h, r);  // H = [F, F_bias, I2/τ, ω0²·I2, F_delay]
  if (s.rest.at_rest) {                                                     // zero-velocity update: H = [0, 0, I2, 0]
    const double r_rest = params_.bounded.rest_velocity_sigma_mps * params_.bounded.rest_velocity_sigma_mps;
    const Eigen::Matrix<double, 2, 3> zero = Eigen::Matrix<double, 2, 3>::Zero();
    apply_bounded_motion_update(zero, zero, 1.0, 0.0, Eigen::Vector2d::Zero(), -s.motion.velocity_xy_mps, r_rest);
  }
  return true;
}
void AttitudeEkf::apply_bounded_motion_update(const Eigen::Matrix<double, 2, 3>& H_attitude,
                                              const Eigen::Matrix<double, 2, 3>& H_bias, double h_velocity,
                                              double h_position, const Eigen::Vector2d& h_delay,
                                              const Eigen::Vector2d& nu, double noise_var) {
  const EkfMat& P = state_.P;
  const bool with_bias = !H_bias.isZero(0.0);
  Eigen::Matrix<double, kEkfStates, 2> PHt = h_velocity * P.middleCols<2>(6);
  PHt.noalias() += P.leftCols<3>() * H_attitude.transpose();
  if (with_bias) PHt.noalias() += P.middleCols<3>(3) * H_bias.transpose();
  if (h_position != 0.0) PHt += h_position * P.middleCols<2>(8);
  PHt.noalias() += P.col(kAccelDelayState) * h_delay.transpose();
  Eigen::Matrix2d S = h_velocity * PHt.middleRows<2>(6);
  S.noalias() += H_attitude * PHt.topRows<3>();
  if (with_bias) S.noalias() += H_bias * PHt.middleRows<3>(3);
  if (h_position != 0.0) S += h_position * PHt.middleRows<2>(8);
  S.noalias() += h_delay * PHt.row(kAccelDelayState);
  S(0, 0) += noise_var;
  S(1, 1) += noise_var;
  S(0, 1) = S(1, 0) = 0.5 * (S(0, 1) + S(1, 0));
  gated_update(PHt, S, nu);
}

}  // namespace imu::fusion
