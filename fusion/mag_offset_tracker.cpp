#include "fusion/mag_offset_tracker.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace imu::fusion::mag_offset {

namespace {

// The sums as means over the memory.
struct FitMeans {
  Mat3 attitude;      // R̄
  Vec3 world_uT;      // mean of R·m
  Vec3 board_uT;      // mean of m
  double square_uT2;  // mean of |m|²
};

// Mean square of R·(m − b) − m_w about its mean, the m_w that fits best for this b: what the
// offset b leaves unexplained. mean|m − b|² − |mean R·(m − b)|², from the sums alone.
double residual_power_uT2(const FitMeans& f, const Vec3& b) {
  const Vec3 world_mean = f.world_uT - f.attitude * b;
  return std::max(0.0, f.square_uT2 - 2.0 * b.dot(f.board_uT) + b.squaredNorm() - world_mean.squaredNorm());
}

// The world field an offset b implies (the mean of R·(m − b)) is the home field, by the
// disturbance detector's tolerances on norm and dip.
bool gives_home_field(const FitMeans& f, const Vec3& b, double home_norm_uT, double home_dip_rad,
                      const MagDisturbanceParams& tolerances) {
  const Vec3 world_uT = f.world_uT - f.attitude * b;
  return mag_disturbance::matches(tolerances, world_uT.norm(), mag_disturbance::field_dip(world_uT), home_norm_uT,
                                  home_dip_rad, 0.0);
}

// The offset in use has been taken off: the raw field, with no offset, explains the readings to
// within the norm's tolerance and is the home field, while the offset in use gives another. No
// turning is needed to see it (a zero offset fits no parameter), so it is tested before the fit.
bool offset_is_gone(const FitMeans& f, const Vec3& offset_uT, double home_norm_uT, double home_dip_rad,
                    const MagDisturbanceParams& tolerances) {
  if (offset_uT.isZero()) return false;
  const double tolerance_uT = tolerances.norm_tolerance * home_norm_uT;
  return residual_power_uT2(f, Vec3::Zero()) <= tolerance_uT * tolerance_uT &&
         gives_home_field(f, Vec3::Zero(), home_norm_uT, home_dip_rad, tolerances) &&
         !gives_home_field(f, offset_uT, home_norm_uT, home_dip_rad, tolerances);
}

}  // namespace

void restart(MagOffsetState& s) {
  s.weight = 0.0;
  s.sum_attitude.setZero();
  s.sum_world_uT.setZero();
  s.sum_board_uT.setZero();
  s.sum_square_uT2 = 0.0;
  s.refused_s = 0.0;
}

bool add(const MagOffsetParams& p, MagOffsetState& s, const Quat& q_world_from_board, const Vec3& field_uT, double dt_s,
         double home_norm_uT, double home_dip_rad, const MagDisturbanceParams& tolerances) {
  if (!(p.window_s > 0.0) || !(dt_s >= 0.0) || !(home_norm_uT > 0.0)) return false;
  const double keep = std::exp(-dt_s / p.window_s);
  const Mat3 R = q_world_from_board.toRotationMatrix();
  s.weight = keep * s.weight + 1.0;
  s.sum_attitude = keep * s.sum_attitude + R;
  s.sum_world_uT = keep * s.sum_world_uT + R * field_uT;
  s.sum_board_uT = keep * s.sum_board_uT + field_uT;
  s.sum_square_uT2 = keep * s.sum_square_uT2 + field_uT.squaredNorm();
  s.refused_s += dt_s;
  if (s.refused_s < p.min_fit_s) return false;

  const double inv_n = 1.0 / s.weight;
  const FitMeans f{s.sum_attitude * inv_n, s.sum_world_uT * inv_n, s.sum_board_uT * inv_n, s.sum_square_uT2 * inv_n};
  const double tolerance_uT = tolerances.norm_tolerance * home_norm_uT;
  if (offset_is_gone(f, s.offset_uT, home_norm_uT, home_dip_rad, tolerances)) {
    s.offset_uT.setZero();
    return true;
  }
  // Normal equations with m_w eliminated: (I − R̄ᵀR̄)·b = mean m − R̄ᵀ·mean R·m.
  const Mat3 N = Mat3::Identity() - f.attitude.transpose() * f.attitude;
  Eigen::SelfAdjointEigenSolver<Mat3> eigen;
  eigen.computeDirect(0.5 * (N + N.transpose()));
  if (!(eigen.eigenvalues()[0] >= p.min_turn_spread)) return false;  // not turned enough to tell
  const Vec3 rhs = f.board_uT - f.attitude.transpose() * f.world_uT;
  const Vec3 fitted = eigen.eigenvectors() *
                      (eigen.eigenvalues().cwiseInverse().asDiagonal() * (eigen.eigenvectors().transpose() * rhs));

  const double fitted_power = residual_power_uT2(f, fitted);
  if (fitted_power > 4.0 * tolerance_uT * tolerance_uT) {
    // More than twice the norm's tolerance unexplained: the memory holds more than one offset
    // (one taken off, another put on) or a field disturbed in the world. Start again from here.
    restart(s);
    return false;
  }
  // No offset is the simpler model: preferred unless the fitted one leaves under half its rest.
  const double zero_power = residual_power_uT2(f, Vec3::Zero());
  const bool none = zero_power <= 2.0 * fitted_power;
  const Vec3 candidate = none ? Vec3::Zero() : fitted;
  if (candidate == s.offset_uT) return false;
  const double candidate_power = none ? zero_power : fitted_power;
  // Taken when it explains the field to within the norm's tolerance, and much better than the
  // offset in use does.
  if (candidate_power > tolerance_uT * tolerance_uT ||
      candidate_power > p.max_residual_share * residual_power_uT2(f, s.offset_uT))
    return false;
  // The world field it implies must be the Earth field the heading is referred to.
  if (!gives_home_field(f, candidate, home_norm_uT, home_dip_rad, tolerances)) return false;
  s.offset_uT = candidate;
  return true;
}

}  // namespace imu::fusion::mag_offset
