#include "fusion/attitude_error.hpp"

#include <algorithm>
#include <cmath>

namespace imu::fusion {

AttitudeErrorRad attitude_error(const Quat& q_est_world_from_board, const Quat& q_true_world_from_board) {
  const Quat e = q_est_world_from_board.normalized() * q_true_world_from_board.normalized().conjugate();
  const double w = std::abs(e.w());
  const double z = std::abs(e.z());
  const double xy = std::hypot(e.x(), e.y());
  AttitudeErrorRad out;
  // The benchmark's 2·acos(|w|) and 2·acos(sqrt(w² + z²)), written as atan2 of the sine and
  // cosine halves (equal for a unit e): acos cannot resolve angles below ~3e-8 rad (its
  // argument rounds to 1 ± 1e-16), atan2 is exact down to the smallest error.
  out.total_rad = 2.0 * std::atan2(std::hypot(xy, e.z()), w);
  // atan2 equals atan(|z/w|) for w > 0 and stays defined at w = 0 (a 180° heading error).
  out.heading_rad = 2.0 * std::atan2(z, w);
  out.inclination_rad = 2.0 * std::atan2(xy, std::hypot(w, z));
  return out;
}

void AttitudeRmseAccumulator::add(const Quat& q_est, const Quat& q_true) {
  if (!q_est.coeffs().allFinite() || !q_true.coeffs().allFinite()) return;
  if (q_est.squaredNorm() <= 0.0 || q_true.squaredNorm() <= 0.0) return;
  const AttitudeErrorRad e = attitude_error(q_est, q_true);
  sum_total_ += e.total_rad * e.total_rad;
  sum_heading_ += e.heading_rad * e.heading_rad;
  sum_inclination_ += e.inclination_rad * e.inclination_rad;
  ++n_;
}

AttitudeRmseDeg AttitudeRmseAccumulator::result() const {
  AttitudeRmseDeg r;
  r.samples = n_;
  if (n_ == 0) return r;
  constexpr double kDegPerRad = 57.295779513082320876798;
  const double n = static_cast<double>(n_);
  r.total_deg = std::sqrt(sum_total_ / n) * kDegPerRad;
  r.heading_deg = std::sqrt(sum_heading_ / n) * kDegPerRad;
  r.inclination_deg = std::sqrt(sum_inclination_ / n) * kDegPerRad;
  return r;
}

Vec3 rotation_vector(const Quat& q_in) {
  const Quat q = q_in.w() < 0.0 ? Quat(-q_in.w(), -q_in.x(), -q_in.y(), -q_in.z()) : q_in;
  const double s = q.vec().norm();
  if (!(s > 0.0)) return Vec3::Zero();
  return (2.0 * std::atan2(s, q.w()) / s) * q.vec();
}

void AttitudeSigmaRatioAccumulator::add(const Quat& q_est, const Quat& q_true, const Vec3& sigma_world_rad) {
  if (!q_est.coeffs().allFinite() || !q_true.coeffs().allFinite() || !sigma_world_rad.allFinite()) return;
  if (q_est.squaredNorm() <= 0.0 || q_true.squaredNorm() <= 0.0) return;
  const Vec3 e = rotation_vector(q_est.normalized() * q_true.normalized().conjugate());
  for (int a = 0; a < 3; ++a) {
    error_sq_[static_cast<std::size_t>(a)] += e[a] * e[a];
    sigma_sq_[static_cast<std::size_t>(a)] += sigma_world_rad[a] * sigma_world_rad[a];
  }
  ++n_;
}

AttitudeSigmaRatio AttitudeSigmaRatioAccumulator::result() const {
  AttitudeSigmaRatio r;
  r.samples = n_;
  if (n_ == 0) return r;
  for (std::size_t a = 0; a < 3; ++a) r.axis[a] = std::sqrt(error_sq_[a] / sigma_sq_[a]);
  r.total = std::sqrt((error_sq_[0] + error_sq_[1] + error_sq_[2]) / (sigma_sq_[0] + sigma_sq_[1] + sigma_sq_[2]));
  return r;
}

AttitudeScore score_attitude(std::span<const double> est_t_s, std::span<const Quat> est_q,
                             std::span<const double> truth_t_s, std::span<const Quat> truth_q,
                             std::span<const double> truth_movement, double max_time_offset_s) {
  AttitudeScore score;
  AttitudeRmseAccumulator acc;
  const std::size_t n_est = std::min(est_t_s.size(), est_q.size());
  const std::size_t n_truth = std::min(truth_t_s.size(), truth_q.size());
  std::size_t j = 0;  // both series increase, so one forward walk pairs them
  for (std::size_t i = 0; i < n_truth; ++i) {
    if (!truth_movement.empty() && (i >= truth_movement.size() || !(truth_movement[i] == 1.0))) continue;
    if (!truth_q[i].coeffs().allFinite()) continue;
    const double t = truth_t_s[i];
    while (j + 1 < n_est && std::abs(est_t_s[j + 1] - t) <= std::abs(est_t_s[j] - t)) ++j;
    if (n_est == 0 || !(std::abs(est_t_s[j] - t) <= max_time_offset_s) || !est_q[j].coeffs().allFinite()) {
      ++score.unmatched;
      continue;
    }
    acc.add(est_q[j], truth_q[i]);
  }
  score.rmse = acc.result();
  return score;
}

}  // namespace imu::fusion
