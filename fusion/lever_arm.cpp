#include "fusion/lever_arm.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>

namespace imu::fusion {
namespace {

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

Mat3 skew(const Vec3& v) {
  Mat3 s;
  s << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return s;
}

}  // namespace

RateDerivative backward_derivative(std::span<const Vec3> values, std::span<const double> t_s,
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

OriginForceSolution solve_origin_specific_force(std::span<const Vec3> z_mps2,
                                                std::span<const Vec3> position_m,
                                                std::span<const double> var_mps2sq,
                                                std::uint32_t mask, const Vec3& alpha_prior_radps2,
                                                double alpha_prior_var) noexcept {
  OriginForceSolution out;
  const std::size_t n = std::min({z_mps2.size(), position_m.size(), var_mps2sq.size(),
                                  static_cast<std::size_t>(32)});
  Mat6 info = Mat6::Zero();
  Vec6 rhs = Vec6::Zero();
  int used = 0;
  for (std::size_t k = 0; k < n; ++k) {
    if ((mask & (1u << k)) == 0u) continue;
    const double v = var_mps2sq[k];
    if (!(v > 0.0) || !std::isfinite(v)) continue;
    // z = [I, -[r]x] [f; α]
    Eigen::Matrix<double, 3, 6> H;
    H.leftCols<3>().setIdentity();
    H.rightCols<3>() = -skew(position_m[k]);
    info.noalias() += H.transpose() * H / v;
    rhs.noalias() += H.transpose() * z_mps2[k] / v;
    ++used;
  }
  if (used == 0) return out;
  if (alpha_prior_var > 0.0 && std::isfinite(alpha_prior_var)) {
    info.bottomRightCorner<3, 3>().diagonal().array() += 1.0 / alpha_prior_var;
    rhs.tail<3>() += alpha_prior_radps2 / alpha_prior_var;
  }
  const Eigen::LDLT<Mat6> ldlt(info);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return out;
  // An unobservable direction shows as a pivot many orders below the largest.
  const Vec6 d = ldlt.vectorD();
  if (!(d.minCoeff() > 1e-12 * d.maxCoeff())) return out;
  const Vec6 x = ldlt.solve(rhs);
  // Column by column: a fixed-size vector solve each; solving against Mat6::Identity() at once
  // goes through Eigen's blocked dynamic-size kernels (~10 % of a 4-sensor update).
  Mat6 cov;
  for (int c = 0; c < 6; ++c) cov.col(c) = ldlt.solve(Vec6::Unit(c));
  if (!x.allFinite() || !cov.allFinite()) return out;
  out.specific_force_mps2 = x.head<3>();
  out.angular_accel_radps2 = x.tail<3>();
  out.specific_force_cov = cov.topLeftCorner<3, 3>();
  out.angular_accel_cov = cov.bottomRightCorner<3, 3>();
  out.valid = true;
  return out;
}

}  // namespace imu::fusion
