// Magnetic-disturbance detection for the attitude filter: the low-passed norm and dip of the
// world-frame field are compared with a learned reference. A field off by more than the
// tolerances is disturbed and not fused; one that stays off but stable for
// max_rejection_time_s becomes the new reference (its horizontal direction taken from the
// gyro-held heading, so the heading does not jump). The reference the heading was first
// initialised on ("home") is remembered and taken back when it is seen again.
#pragma once

#include "fusion/types.hpp"

namespace imu::fusion {

struct MagDisturbanceParams {
  // Disturbed when |norm − ref| > norm_tolerance · ref (a fraction: 0.06 = 6 %) ...
  double norm_tolerance = 0.06;
  // ... or |dip − ref| > dip_tolerance_rad (+ 3 σ of the home dip's tilt uncertainty): 10°.
  double dip_tolerance_rad = 0.1745;
  // Low-pass of the compared norm and dip, s: suppresses the per-sample noise.
  double current_tau_s = 0.05;
  // Time constant of learning the reference from clean, used samples, s.
  double reference_tau_s = 20.0;
  // After a disturbance the field must look clean this long before it is used again, s.
  double min_undisturbed_time_s = 0.5;
  // A disturbed field that stays stable this long becomes the new reference, s.
  double max_rejection_time_s = 20.0;
};

struct MagDisturbanceState {
  bool ref_valid = false;
  double ref_norm_uT = 0.0;
  double ref_dip_rad = 0.0;
  double ref_heading_rad = 0.0;                         // direction of the horizontal field, clockwise from y
  double ref_heading_sin = 0.0, ref_heading_cos = 1.0;  // of ref_heading_rad
  bool ref_is_home = true;                              // the reference the heading was initialised on
  double home_norm_uT = 0.0;
  double home_dip_rad = 0.0;
  // The home dip is seen through the estimated tilt: its uncertainty, the tilt's when it was
  // learned. It widens the dip tolerance, so that a home learned through a wrong tilt is
  // corrected by the fields that follow instead of refusing them all.
  double home_dip_sigma_rad = 0.0;
  // The tilt corrections (world x, y rotation, rad) made since the home dip was learned: the
  // dip was seen through the tilt before them, so the home's dip tolerance widens by their size.
  Eigen::Vector2d home_tilt_correction_rad = Eigen::Vector2d::Zero();
  double ref_samples = 0.0;     // for fast early learning (a running mean at first)
  double ref_dip_weight = 0.0;  // the dip's: the sum of its samples' weights, 1/rad²
  double norm_lp_uT = 0.0;
  double dip_lp_rad = 0.0;
  bool lp_valid = false;
  double undisturbed_s = 0.0;
  // Candidate for a new reference field while disturbed.
  double cand_norm_uT = 0.0;
  double cand_dip_rad = 0.0;
  Vec3 cand_field_world_uT = Vec3::Zero();
  double cand_s = 0.0;
  bool disturbed = false;
};

namespace mag_disturbance {

// Horizontal field direction, clockwise from the y (north) axis.
double field_heading(const Vec3& field_world_uT);
// The field's dip below the horizon, rad.
double field_dip(const Vec3& field_world_uT);
// A field of this norm and dip is within the tolerances of a reference (the dip's widened by
// dip_allowance_rad).
bool matches(const MagDisturbanceParams& params, double norm_uT, double dip_rad, double ref_norm_uT, double ref_dip_rad,
             double dip_allowance_rad);
void set_reference_heading(MagDisturbanceState& state, double heading_rad);
// The heading has just been set from this field (world frame, norm and dip given): the home
// reference is learned from it if there is none yet, and becomes the reference.
void start(const MagDisturbanceParams& params, MagDisturbanceState& state, double norm_uT, double dip_rad,
           double home_heading_rad, double tilt_sigma_rad);
// One sample dt_s after the last: updates the low-passes, the reference (back home, or a new
// field) and `disturbed`. Returns whether the sample may be fused (clean for long enough).
bool update(const MagDisturbanceParams& params, MagDisturbanceState& state, const Vec3& field_world_uT, double norm_uT,
            double dip_rad, double dt_s, double home_heading_rad);
// The filter corrected its tilt by this world-frame rotation (x, y components, rad).
inline void note_tilt_correction(MagDisturbanceState& state, const Eigen::Vector2d& dtheta_xy_rad) {
  state.home_tilt_correction_rad += dtheta_xy_rad;
}
// Learns the reference from a clean sample that was fused (tilt_sigma_rad: the estimate's).
void learn(const MagDisturbanceParams& params, MagDisturbanceState& state, double norm_uT, double dip_rad, double dt_s,
           double tilt_sigma_rad);

}  // namespace mag_disturbance
}  // namespace imu::fusion
