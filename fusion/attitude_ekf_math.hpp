// Small helpers shared by the attitude filter's source files (fusion/attitude_ekf*.cpp and
// its detectors). Not part of the filter's interface.
#pragma once

#include <algorithm>
#include <cmath>

#include "fusion/attitude_ekf.hpp"
#include "fusion/fast_math.hpp"
#include "fusion/rotation.hpp"  // kPi
#include "fusion/types.hpp"

namespace imu::fusion {

inline double wrap_pi(double a) {
  if (a > kPi || a <= -kPi) a = std::remainder(a, 2.0 * kPi);
  return a;
}

inline bool finite3(const Vec3& v) { return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z()); }

// Rotation by `angle` about the world z axis.
inline Quat quat_about_z(double angle_rad) {
  return Quat(std::cos(0.5 * angle_rad), 0.0, 0.0, std::sin(0.5 * angle_rad));
}

// P −= U·Vᵀ for a product that is symmetric in exact arithmetic (U = P·Hᵀ·S⁻¹, V = P·Hᵀ):
// only the upper triangle is computed and mirrored into the lower, so P stays exactly
// symmetric. Each entry's sum is taken in the order n = 0..N-1.
template <int States, int N>
void subtract_symmetric(Eigen::Matrix<double, States, States>& P, const Eigen::Matrix<double, States, N>& U,
                        const Eigen::Matrix<double, States, N>& V) {
  for (int j = 0; j < States; ++j) {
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

// The horizontal world axis across the world field m_w (horizontal norm floored at 1 µT):
// a tilt about it changes the field's dip, (m_y, −m_x)/h (its z is 0).
inline Eigen::Vector2d axis_across_field(const Vec3& field_world_uT, double horizontal_uT) {
  const double h = std::max(horizontal_uT, 1.0);
  return Eigen::Vector2d(field_world_uT.y() / h, -field_world_uT.x() / h);
}

inline Vec3 AttitudeEkf::to_world_at_age(const Vec3& v_board, double age_s) const {
  const AttitudeEkfState& s = state_;
  if (age_s > 0.0) return s.q_enu_from_board * (s.history.then_from_now(age_s, s.rate_radps) * v_board);
  // A reading younger than the state (a negative age): ahead along the current rate.
  return age_s < 0.0 ? Vec3((s.q_enu_from_board * quat_exp(-age_s * s.rate_radps)) * v_board)
                     : Vec3(s.q_enu_from_board * v_board);
}

inline Mat3 AttitudeEkf::bias_jacobian_at_age(double age_s) const {
  return age_s > 0.0 ? Mat3(age_s * state_.q_enu_from_board.toRotationMatrix()) : Mat3(Mat3::Zero());
}

}  // namespace imu::fusion
