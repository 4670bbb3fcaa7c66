#include "fusion/lever_arm.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>

namespace imu::fusion {
namespace {

Mat3 skew(const Vec3& v) {
  Mat3 s;
  s << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return s;
}

// The pivots D of the LDLᵀ factorisation of a symmetric 3x3 matrix with diagonal pivoting
// (largest remaining diagonal first, as Eigen::LDLT does). False unless all are positive.
bool symmetric_pivots(const Mat3& a, Vec3& d) {
  int p = 0;
  if (a(1, 1) > a(p, p)) p = 1;
  if (a(2, 2) > a(p, p)) p = 2;
  int j = (p + 1) % 3, k = (p + 2) % 3;
  d(0) = a(p, p);
  if (!(d(0) > 0.0)) return false;
  // The 2x2 Schur complement after eliminating p.
  double sjj = a(j, j) - a(j, p) * a(j, p) / d(0);
  double skk = a(k, k) - a(k, p) * a(k, p) / d(0);
  const double sjk = a(j, k) - a(j, p) * a(k, p) / d(0);
  if (skk > sjj) std::swap(sjj, skk);
  d(1) = sjj;
  if (!(d(1) > 0.0)) return false;
  d(2) = skk - sjk * sjk / d(1);
  return d(2) > 0.0 && d.allFinite();
}

}  // namespace

OriginForceSolution solve_origin_specific_force(std::span<const Vec3> z_mps2, std::span<const Vec3> position_m,
                                                std::span<const double> var_mps2sq, std::uint32_t mask,
                                                const Vec3& alpha_prior_radps2, double alpha_prior_var) noexcept {
  // The normal equations of z_k = [I, -[r_k]x] [f; α] have the blocks
  //   [ s·I      -[m]x ] [f]   [Σ w z        ]      s = Σ w_k, m = Σ w_k r_k, w_k = 1/var_k,
  //   [ [m]x      C    ] [α] = [Σ w r×z + p  ],     C = Σ w (|r|² I − r rᵀ) + prior·I.
  // The f block is a multiple of the identity, so f is eliminated in closed form: about the
  // weighted centroid r̄ = m/s (and z̄ = Σ w z / s) the Schur complement is
  //   C' = Σ w (|r − r̄|² I − (r − r̄)(r − r̄)ᵀ) + prior·I,   C' α = Σ w (r − r̄)×(z − z̄) + p,
  // then f = z̄ + r̄×α, cov α = C'⁻¹, cov f = I/s + [r̄]x C'⁻¹ [r̄]xᵀ: a 3x3 problem in place of
  // the 6x6 factorisation and inverse (which cost a third of a two-sensor update). Centring
  // first also keeps the common 1 g out of the cross products.
  OriginForceSolution out;
  const std::size_t n = std::min({z_mps2.size(), position_m.size(), var_mps2sq.size(), static_cast<std::size_t>(32)});
  std::uint32_t used = 0;
  double s = 0.0;
  Vec3 m = Vec3::Zero();
  Vec3 wz = Vec3::Zero();
  for (std::size_t k = 0; k < n; ++k) {
    if ((mask & (1u << k)) == 0u) continue;
    const double v = var_mps2sq[k];
    if (!(v > 0.0) || !std::isfinite(v)) continue;
    const double w = 1.0 / v;
    s += w;
    m += w * position_m[k];
    wz += w * z_mps2[k];
    used |= 1u << k;
  }
  if (used == 0u) return out;
  const Vec3 r_bar = m / s;
  const Vec3 z_bar = wz / s;
  Mat3 info = Mat3::Zero();  // C'
  Vec3 rhs = Vec3::Zero();
  for (std::size_t k = 0; k < n; ++k) {
    if ((used & (1u << k)) == 0u) continue;
    const double w = 1.0 / var_mps2sq[k];
    const Vec3 d = position_m[k] - r_bar;
    info.diagonal().array() += w * d.squaredNorm();
    info.noalias() -= (w * d) * d.transpose();
    rhs += w * d.cross(z_mps2[k] - z_bar);
  }
  if (alpha_prior_var > 0.0 && std::isfinite(alpha_prior_var)) {
    info.diagonal().array() += 1.0 / alpha_prior_var;
    rhs += alpha_prior_radps2 / alpha_prior_var;
  }
  // An unobservable direction shows as a pivot many orders below the largest. The full 6x6
  // factorisation's pivots are s (three times, eliminating f) and then those of C', so the
  // test is the one that system would make.
  Vec3 d;
  if (!symmetric_pivots(info, d) || !(d.minCoeff() > 1e-12 * std::max(s, d.maxCoeff()))) return out;
  // Well conditioned by now: the closed-form inverse (cofactors) is both covariance and solver.
  const Mat3 alpha_cov = info.inverse();
  const Vec3 alpha = alpha_cov * rhs;
  const Mat3 lever = skew(r_bar);
  Mat3 f_cov = lever * alpha_cov * lever.transpose();
  f_cov.diagonal().array() += 1.0 / s;
  const Vec3 f = z_bar + r_bar.cross(alpha);
  if (!alpha.allFinite() || !f.allFinite() || !alpha_cov.allFinite() || !f_cov.allFinite()) return out;
  out.specific_force_mps2 = f;
  out.angular_accel_radps2 = alpha;
  out.specific_force_cov = f_cov;
  out.angular_accel_cov = alpha_cov;
  out.valid = true;
  return out;
}

}  // namespace imu::fusion
