// Gravity-direction update of the attitude filter (free motion model): the world-frame
// low-pass of the specific force, its bias Jacobian, the innovation gate and the recovery from
// a long refusal. docs/design/attitude-filter.md derives the model.
#include <algorithm>
#include <cmath>

#include "fusion/attitude_ekf.hpp"
#include "fusion/attitude_ekf_math.hpp"
#include "fusion/fast_math.hpp"
#include "fusion/rotation.hpp"

namespace imu::fusion {
namespace {

// Below this the low-pass's start-up share is exactly 0 (lowpass_accel).
constexpr double kNegligibleShare = 1e-30;

}  // namespace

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
  if (params_.accel.max_rejection_time_s > 0.0 && s.accel_refused_s > params_.accel.max_rejection_time_s &&
      std::abs(accel_mps2.norm() - g) < params_.accel.norm_tolerance_mps2) {
    recover_tilt(accel_mps2);
  }
  return fused;
}
void AttitudeEkf::recover_tilt(const Vec3& accel_mps2) {
  AttitudeEkfState& s = state_;
  s.lost = true;  // initialise() keeps the heading and the bias as after a gap
  initialise(accel_mps2, nullptr);
  // The bias it was sure of is what led the tilt astray: back to its prior uncertainty.
  const double bias_var = params_.gyro.bias_initial_sigma_radps * params_.gyro.bias_initial_sigma_radps;
  s.P.block<3, 3>(3, 3) = bias_var * Mat3::Identity();
  rest_detector::interrupt(s.rest);
  s.accel_refused_s = 0.0;
  ++s.reset_counter;
  ++s.accel_recoveries;
}
bool AttitudeEkf::fuse_accel(const Vec3& accel_mps2, double accel_noise_var_mps2sq) {
  AttitudeEkfState& s = state_;
  const double g = params_.gravity_mps2;
  const double var = accel_noise_var_mps2sq > 0.0 ? accel_noise_var_mps2sq
                                                  : params_.accel.noise_sigma_mps2 * params_.accel.noise_sigma_mps2;
  // Rest detector, accelerometer half.
  const double dt = s.dt_since_accel_s;
  s.dt_since_accel_s = 0.0;
  rest_detector::update_accel(params_.rest, s.rest, accel_mps2, dt);

  const double n = accel_mps2.norm();
  if (!s.initialised || s.lost) {
    if (n < 0.5 * g || n > 1.5 * g) return false;  // no usable gravity direction to start from
    const bool relearn = s.lost;
    initialise(accel_mps2, nullptr);
    if (relearn) ++s.reset_counter;
    return false;
  }
  if (motion_model_.bounded()) return update_accel_bounded_motion(accel_mps2, dt, var);
  const double delay = accel_delay_in_use_s();
  Vec3 v = to_world_at_age(accel_mps2, delay);  // specific force in the world
  const bool lowpassed = params_.accel.lp_tau_s > 0.0 && dt > 0.0;
  if (lowpassed) {
    v = lowpass_accel(v, dt);
    lowpass_rotation_integral();
  } else {
    s.acc_J.setZero();
    s.acc_G.setZero();
  }
  // Every sample in the low-pass was measured the delay in use before its step: its attitude
  // error carries the bias error of that span too. (This model has no column for the delay's
  // error; the bounded model's filter learns it.)
  if (delay > 0.0) s.acc_J += bias_jacobian_at_age(delay);
  const double n_lp = v.norm();
  const double dnorm = std::abs(n_lp - g);
  if (dnorm > params_.accel.norm_tolerance_mps2 || n_lp < 1e-6) {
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
  const Eigen::Vector2d nu = Eigen::Vector2d(u.x(), u.y()) - s.motion.lin_dir;
  const double rate_std = params_.accel.rate_sigma_rad_per_radps * s.rate_norm_radps;
  const double start_std = lowpassed ? s.acc_lp_share * params_.accel.start_sigma_rad : 0.0;
  const double r = var / (g * g) + params_.accel.motion_sigma_rad * params_.accel.motion_sigma_rad +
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

double AttitudeEkf::accel_delay_in_use_s() const {
  return std::max(0.0, params_.accel.delay_s + state_.accel_delay_offset_s);
}

Vec3 AttitudeEkf::lowpass_accel(const Vec3& x, double dt_s) {
  AttitudeEkfState& s = state_;
  if (std::abs(dt_s - s.acc_lp_dt_s) > 1e-4 * s.acc_lp_dt_s) {  // timestamps jitter: reuse within 0.01 %
    // Bilinear-transform Butterworth, cutoff sqrt(2)/(2·pi·tau) as in VQF.
    const double fc = std::sqrt(2.0) / (2.0 * kPi * params_.accel.lp_tau_s);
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
  // The share decays geometrically and would end in the subnormal range, where it would stay
  // (the smallest subnormal times the decay rounds back to itself). Far below any term it is
  // added to (a variance of 1e-64 rad² next to >= 1e-6), it is exactly 0 from then on.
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

}  // namespace imu::fusion
