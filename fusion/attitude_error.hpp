// Attitude error metrics of the BROAD benchmark (Laidig et al., Data 6(7):72, 2021).
// For an estimate q_est and a reference q_true, both q_world_from_board, the error
// quaternion e = q_est ⊗ q_true⁻¹ is a rotation in the world frame; its part about the
// world vertical is the heading error and the rest is the inclination (tilt) error:
//   total       = 2·acos|e_w|
//   heading     = 2·atan(|e_z / e_w|)
//   inclination = 2·acos(sqrt(e_w² + e_z²))
// A trial's figure is the RMS of each over the scored samples (movement = 1, truth present).
#pragma once

#include <array>
#include <cstddef>
#include <span>

#include "fusion/types.hpp"

namespace imu::fusion {

struct AttitudeErrorRad {
  double total_rad = 0.0;
  double heading_rad = 0.0;
  double inclination_rad = 0.0;
};

// Per-sample errors; both quaternions need not be normalised (they are). Requires a world
// frame with z vertical (ENU or NED).
AttitudeErrorRad attitude_error(const Quat& q_est_world_from_board, const Quat& q_true_world_from_board);

struct AttitudeRmseDeg {
  double total_deg = 0.0;
  double heading_deg = 0.0;
  double inclination_deg = 0.0;
  std::size_t samples = 0;  // scored samples
};

// Running sums of squared errors; add() skips pairs with a non-finite component.
class AttitudeRmseAccumulator {
 public:
  void add(const Quat& q_est_world_from_board, const Quat& q_true_world_from_board);
  AttitudeRmseDeg result() const;  // zeros with samples = 0 when nothing was added

 private:
  double sum_total_ = 0.0;
  double sum_heading_ = 0.0;
  double sum_inclination_ = 0.0;
  std::size_t n_ = 0;
};

// How honest a reported covariance is: the RMS of the attitude error (rotation vector of
// q_est ⊗ q_true⁻¹, world axes) over the RMS of the reported 1 σ about the same axes, per axis
// and in total (the square root of the summed squares' ratio). 1: honest; > 1: the filter
// claims more than it knows; < 1: it claims less.
struct AttitudeSigmaRatio {
  std::array<double, 3> axis{};  // world x, y, z
  double total = 0.0;
  std::size_t samples = 0;
};

// Running sums for AttitudeSigmaRatio; add() skips a pair or a σ with a non-finite component.
class AttitudeSigmaRatioAccumulator {
 public:
  void add(const Quat& q_est_world_from_board, const Quat& q_true_world_from_board, const Vec3& sigma_world_rad);
  AttitudeSigmaRatio result() const;  // zeros with samples = 0 when nothing was added

 private:
  std::array<double, 3> error_sq_{};
  std::array<double, 3> sigma_sq_{};
  std::size_t n_ = 0;
};

// The rotation vector (rad) of q: axis times angle, the angle in [0, π].
Vec3 rotation_vector(const Quat& q);

// Scores an estimate series against a truth series by time: every truth sample with
// movement = 1 (or every sample when `truth_movement` is empty) and a finite quaternion is
// paired with the estimate sample nearest in time, if one lies within `max_time_offset_s`.
// Truth samples with no such estimate are counted in `unmatched` and left out.
// Both time series must be increasing.
struct AttitudeScore {
  AttitudeRmseDeg rmse;
  std::size_t unmatched = 0;
};
AttitudeScore score_attitude(std::span<const double> est_t_s, std::span<const Quat> est_q,
                             std::span<const double> truth_t_s, std::span<const Quat> truth_q,
                             std::span<const double> truth_movement, double max_time_offset_s);

}  // namespace imu::fusion
