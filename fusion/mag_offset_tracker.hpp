// Tracking of a magnetometer offset that moves with the board: a magnet, a steel screw or a
// battery lead fixed to it adds a constant field b in board axes (a new hard iron), so the
// field read at attitude R is m = Rᵀ·m_w + b. Turning the board tells the two apart: R·m =
// m_w + R·b is linear in (m_w, b), and least squares over the samples since the field was last
// clean, with the attitude the gyro holds, gives both (docs/design/attitude-filter.md, "A field
// that moves with the board"). A field disturbed in the world (a magnet the board passes) fits
// no such b and is left to the disturbance detector. An offset is taken when it explains the
// refused field to within the norm's tolerance and gives back the home field; the fit starts
// again when more than twice that is left unexplained (an offset put on or taken off within
// its memory). An offset taken off is dropped without a fit, and so without turning, once the
// raw field is the home field and the offset in use is not.
#pragma once

#include "fusion/mag_disturbance_detector.hpp"
#include "fusion/types.hpp"

namespace imu::fusion {

struct MagOffsetParams {
  // Time constant of the fit's memory, s (config magnetic_rejection.offset_window_s): how long
  // the gyro-held attitude is trusted to hold the world field still while the field is refused.
  // 0: no offset is tracked.
  double window_s = 10.0;
  // The turning the fit needs, as the smallest eigenvalue of I − R̄ᵀR̄ (R̄: the mean attitude
  // matrix over the memory), 0..1: 0 for a board that never turned, 1 for attitudes spread
  // evenly over all axes. Below it the offset along the least-turned axis is not known.
  double min_turn_spread = 0.1;
  // The fit is tried only after this long of refused field, s.
  double min_fit_s = 1.0;
  // A fitted offset is taken only if it leaves at most this share of the mismatch power the
  // offset in use leaves (the field explained, not just refitted to its noise).
  double max_residual_share = 0.25;
};

struct MagOffsetState {
  Vec3 offset_uT = Vec3::Zero();  // the offset in use, board axes: taken from each field read
  // The fit's sums since the field was last clean, each sample weighted by the memory:
  double weight = 0.0;               // Σw
  Mat3 sum_attitude = Mat3::Zero();  // Σw·R (R: world from board at the field's instant)
  Vec3 sum_world_uT = Vec3::Zero();  // Σw·R·m
  Vec3 sum_board_uT = Vec3::Zero();  // Σw·m
  double sum_square_uT2 = 0.0;       // Σw·|m|²
  double refused_s = 0.0;            // refused field in the sums since they were started, s
};

namespace mag_offset {

// The field is clean again, or the sums mix two offsets: they are dropped, the offset kept.
void restart(MagOffsetState& state);

// One refused field reading m (board axes, raw: before the offset is taken out), read dt_s
// after the last, at the attitude q_world_from_board of its instant. Returns true when this
// sample changed the offset in use. home_norm_uT, home_dip_rad: the Earth field the heading is
// referred to; the fitted world field must match them within the disturbance detector's
// tolerances for the offset to be taken.
bool add(const MagOffsetParams& params, MagOffsetState& state, const Quat& q_world_from_board, const Vec3& field_uT,
         double dt_s, double home_norm_uT, double home_dip_rad, const MagDisturbanceParams& tolerances);

}  // namespace mag_offset
}  // namespace imu::fusion
