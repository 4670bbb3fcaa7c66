#include "fusion/mag_disturbance_detector.hpp"

#include <algorithm>
#include <cmath>

#include "fusion/attitude_ekf_math.hpp"

namespace imu::fusion::mag_disturbance {

double field_heading(const Vec3& field_world) { return std::atan2(field_world.x(), field_world.y()); }

double field_dip(const Vec3& m) { return atan2_nonnegative_x(-m.z(), std::hypot(m.x(), m.y())); }

bool matches(const MagDisturbanceParams& params, double norm, double dip, double ref_norm, double ref_dip,
             double dip_allowance) {
  return std::abs(norm - ref_norm) < params.norm_tolerance * ref_norm &&
         std::abs(dip - ref_dip) < params.dip_tolerance_rad + dip_allowance;
}

namespace {
// A dip's weight in the reference's first mean: the inverse variance of the tilt it was seen
// through, 1/rad².
double dip_weight(double tilt_sigma_rad) {
  const double sigma = std::max(tilt_sigma_rad, 1e-6);
  return 1.0 / (sigma * sigma);
}

}  // namespace

void set_reference_heading(MagDisturbanceState& s, double heading_rad) {
  s.ref_heading_rad = heading_rad;
  s.ref_heading_sin = std::sin(heading_rad);
  s.ref_heading_cos = std::cos(heading_rad);
}

void start(const MagDisturbanceParams& params, MagDisturbanceState& s, double norm, double dip, double home_heading_rad,
           double tilt_sigma_rad) {
  if (!s.ref_valid) {
    s.ref_valid = true;
    s.home_norm_uT = norm;
    s.home_dip_rad = dip;
    s.home_dip_sigma_rad = tilt_sigma_rad;
    s.home_tilt_correction_rad.setZero();
    s.ref_samples = 1.0;
    s.ref_dip_weight = dip_weight(tilt_sigma_rad);
  }
  s.ref_norm_uT = s.home_norm_uT;
  s.ref_dip_rad = s.home_dip_rad;
  set_reference_heading(s, home_heading_rad);
  s.ref_is_home = true;
  s.norm_lp_uT = norm;
  s.dip_lp_rad = dip;
  s.lp_valid = true;
  s.undisturbed_s = params.min_undisturbed_time_s;
  s.cand_s = 0.0;
  s.disturbed = false;
}

namespace {

// A disturbed field: follow a candidate for a new reference (stable norm, dip and gyro-held
// world direction) and take it once it has held for max_rejection_time_s.
void follow_candidate(const MagDisturbanceParams& params, MagDisturbanceState& s, const Vec3& m_w, double dt) {
  const double th_dip = params.dip_tolerance_rad;
  const double horiz_angle =
      s.cand_s > 0.0 ? std::abs(wrap_pi(field_heading(m_w) - field_heading(s.cand_field_world_uT))) : 0.0;
  if (s.cand_s > 0.0 && matches(params, s.norm_lp_uT, s.dip_lp_rad, s.cand_norm_uT, s.cand_dip_rad, 0.0) &&
      horiz_angle < th_dip) {
    const double beta = dt / (1.0 + dt);  // 1 s smoothing of the candidate
    s.cand_norm_uT += beta * (s.norm_lp_uT - s.cand_norm_uT);
    s.cand_dip_rad += beta * (s.dip_lp_rad - s.cand_dip_rad);
    s.cand_field_world_uT += beta * (m_w - s.cand_field_world_uT);
    s.cand_s += dt;
  } else {
    s.cand_norm_uT = s.norm_lp_uT;
    s.cand_dip_rad = s.dip_lp_rad;
    s.cand_field_world_uT = m_w;
    s.cand_s = std::max(dt, 1e-9);
  }
  if (s.cand_s >= params.max_rejection_time_s) {
    s.ref_norm_uT = s.cand_norm_uT;
    s.ref_dip_rad = s.cand_dip_rad;
    set_reference_heading(s, field_heading(s.cand_field_world_uT));
    s.ref_is_home = false;
    s.cand_s = 0.0;
    s.undisturbed_s = params.min_undisturbed_time_s;
  }
}

}  // namespace

bool update(const MagDisturbanceParams& params, MagDisturbanceState& s, const Vec3& m_w, double norm, double dip,
            double dt, double home_heading_rad) {
  if (!s.lp_valid) {
    s.norm_lp_uT = norm;
    s.dip_lp_rad = dip;
    s.lp_valid = true;
  }
  const double alpha = dt / (params.current_tau_s + dt);
  s.norm_lp_uT += alpha * (norm - s.norm_lp_uT);
  s.dip_lp_rad += alpha * (dip - s.dip_lp_rad);

  const auto matches_lp = [&](double ref_norm, double ref_dip, double ref_dip_allowance) {
    return matches(params, s.norm_lp_uT, s.dip_lp_rad, ref_norm, ref_dip, ref_dip_allowance);
  };
  // Only the home reference was learned through a tilt of known uncertainty, and since
  // corrected; a new field's is taken as it stands.
  const double home_allowance = 3.0 * s.home_dip_sigma_rad + s.home_tilt_correction_rad.norm();
  const auto allowance_of_ref = [&] { return s.ref_is_home ? home_allowance : 0.0; };
  // Back home: the Earth field the heading was defined on is there again.
  if (!s.ref_is_home && matches_lp(s.home_norm_uT, s.home_dip_rad, home_allowance)) {
    s.ref_norm_uT = s.home_norm_uT;
    s.ref_dip_rad = s.home_dip_rad;
    set_reference_heading(s, home_heading_rad);
    s.ref_is_home = true;
  }
  const bool field_ok = matches_lp(s.ref_norm_uT, s.ref_dip_rad, allowance_of_ref());
  if (field_ok) {
    s.undisturbed_s += dt;
    s.cand_s = 0.0;
  } else {
    s.undisturbed_s = 0.0;
    follow_candidate(params, s, m_w, dt);
  }
  s.disturbed = !matches_lp(s.ref_norm_uT, s.ref_dip_rad, allowance_of_ref());
  return !s.disturbed && s.undisturbed_s >= params.min_undisturbed_time_s;
}

void learn(const MagDisturbanceParams& params, MagDisturbanceState& s, double norm, double dip, double dt,
           double tilt_sigma_rad) {
  s.ref_samples = std::min(s.ref_samples + 1.0, 1e9);
  const double a_ref = std::max(dt / params.reference_tau_s, 1.0 / s.ref_samples);
  s.ref_norm_uT += a_ref * (norm - s.ref_norm_uT);
  // The dip is seen through the estimated tilt: at first a mean weighted by the tilt's
  // certainty, so that the tilt errors of the first seconds do not stay in it.
  const double w = dip_weight(tilt_sigma_rad);
  s.ref_dip_weight = std::min(s.ref_dip_weight + w, 1e300);
  const double a_dip = std::max(dt / params.reference_tau_s, w / s.ref_dip_weight);
  s.ref_dip_rad += a_dip * (dip - s.ref_dip_rad);
  if (s.ref_is_home) {
    s.home_norm_uT = s.ref_norm_uT;
    s.home_dip_rad = s.ref_dip_rad;
    s.home_dip_sigma_rad += a_dip * (tilt_sigma_rad - s.home_dip_sigma_rad);
    s.home_tilt_correction_rad *= 1.0 - a_dip;
  }
}

}  // namespace imu::fusion::mag_disturbance
