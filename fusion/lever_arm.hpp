// Rigid-body kinematics of accelerometers that do not sit at the board origin.
//
// An accelerometer at r (board frame, metres from the origin) on a rigid board reads
//   f(r) = f_origin + ω̇×r + ω×(ω×r)
// (specific force, board axes). The centripetal term needs only ω; the tangential term needs
// ω̇, which is either differentiated from the gyro (cheap, but noisy and a little late) or
// solved from the accelerometers themselves when their positions span the board (no lag,
// but noisy: the lever arms are centimetres). solve_origin_specific_force() does the joint
// weighted least squares with the gyro derivative as a prior, which contains both extremes.
// Derivations: docs/design/sensor-array.md ("Lever arms and ω̇"). Pure functions, no allocation.
#pragma once

#include <algorithm>
#include <cstdint>
#include <span>

#include "fusion/types.hpp"

namespace imu::fusion {

// ω̇×r + ω×(ω×r): what an accelerometer at r reads on top of the origin's specific force.
inline Vec3 lever_arm_accel_mps2(const Vec3& omega_radps, const Vec3& angular_accel_radps2, const Vec3& position_m) {
  return angular_accel_radps2.cross(position_m) + omega_radps.cross(omega_radps.cross(position_m));
}

inline Vec3 centripetal_accel_mps2(const Vec3& omega_radps, const Vec3& position_m) {
  return omega_radps.cross(omega_radps.cross(position_m));
}

// Derivative at the newest of up to three samples (oldest first), by the second-order backward
// difference formula with uneven steps (first-order with two samples). `var` is the per-axis
// white-noise variance of each sample; the result carries the variance of the estimate.
struct RateDerivative {
  Vec3 value = Vec3::Zero();
  double var = 0.0;  // per axis
  bool valid = false;
};
inline RateDerivative backward_derivative(std::span<const Vec3> values, std::span<const double> t_s,
                                          double var) noexcept {
  RateDerivative out;
  const std::size_t n = std::min(values.size(), t_s.size());
  if (n < 2) return out;
  if (n == 2) {
    const double h = t_s[1] - t_s[0];
    if (!(h > 0.0)) return out;
    out.value = (values[1] - values[0]) / h;
    out.var = 2.0 * var / (h * h);
    out.valid = true;
    return out;
  }
  // The newest three: f'(t2) ≈ c0 f0 + c1 f1 + c2 f2, exact for quadratics.
  const std::size_t i = n - 3;
  const double h1 = t_s[i + 1] - t_s[i];
  const double h2 = t_s[i + 2] - t_s[i + 1];
  if (!(h1 > 0.0) || !(h2 > 0.0)) return out;
  const double c0 = h2 / (h1 * (h1 + h2));
  const double c1 = -(h1 + h2) / (h1 * h2);
  const double c2 = (h1 + 2.0 * h2) / (h2 * (h1 + h2));
  out.value = c0 * values[i] + c1 * values[i + 1] + c2 * values[i + 2];
  out.var = var * (c0 * c0 + c1 * c1 + c2 * c2);
  out.valid = true;
  return out;
}

// Weighted least squares for the origin's specific force f and the angular acceleration α from
// accelerometers whose centripetal term is already removed:
//   z_k = f + α×r_k + n_k,  n_k ~ N(0, var_k I)
// with a prior α ~ N(alpha_prior, alpha_prior_var I). Only sensors whose bit is set in `mask`
// take part. A weak prior (large variance) gives the accelerometer-only solution wherever the
// geometry determines α and falls back on the prior where it does not (collinear sensors:
// the component of α along their line is invisible to them).
struct OriginForceSolution {
  Vec3 specific_force_mps2 = Vec3::Zero();
  Vec3 angular_accel_radps2 = Vec3::Zero();
  Mat3 specific_force_cov = Mat3::Zero();  // (m/s²)²
  Mat3 angular_accel_cov = Mat3::Zero();   // (rad/s²)²
  bool valid = false;
};
OriginForceSolution solve_origin_specific_force(std::span<const Vec3> z_mps2, std::span<const Vec3> position_m,
                                                std::span<const double> var_mps2sq, std::uint32_t mask,
                                                const Vec3& alpha_prior_radps2, double alpha_prior_var) noexcept;

}  // namespace imu::fusion
