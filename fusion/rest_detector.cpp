#include "fusion/rest_detector.hpp"

namespace imu::fusion::rest_detector {
namespace {

// Low-passes x into lp and says whether lp is still within `drift` of where it was when the
// current rest run began.
bool low_pass_steady_since_rest_began(const RestDetectorParams& params, const RestDetectorState& state, const Vec3& x,
                                      double dt_s, Vec3& lp, bool& lp_valid, Vec3& anchor, double drift) {
  if (!lp_valid) {
    lp = x;
    lp_valid = true;
  }
  const double alpha = dt_s / (params.filter_tau_s + dt_s);
  lp += alpha * (x - lp);
  if (!(state.time_s > 0.0)) anchor = lp;  // a rest run starts here
  return (lp - anchor).squaredNorm() < drift * drift;
}

}  // namespace

bool update_gyro(const RestDetectorParams& params, RestDetectorState& s, const Vec3& gyro_radps, double dt_s,
                 const Vec3& bias_radps, double bias_sigma_radps) {
  if (!s.gyro_lp_valid) {
    s.gyro_lp_radps = gyro_radps;
    s.gyro_lp_valid = true;
  }
  const double alpha = dt_s / (params.filter_tau_s + dt_s);
  s.gyro_lp_radps += alpha * (gyro_radps - s.gyro_lp_radps);
  const double th = params.gyro_threshold_radps;
  // The rate itself must be small too (a slow steady turn has low variance), allowing for
  // the bias still unknown.
  const bool gyro_ok = (gyro_radps - s.gyro_lp_radps).squaredNorm() < th * th &&
                       (s.gyro_lp_radps - bias_radps).norm() < th + 3.0 * bias_sigma_radps;
  if (gyro_ok && s.accel_ok && s.field_ok) {
    s.time_s += dt_s;
  } else {
    s.time_s = 0.0;
  }
  s.at_rest = s.time_s >= params.min_duration_s;
  return s.at_rest;
}

void update_accel(const RestDetectorParams& params, RestDetectorState& s, const Vec3& accel_mps2, double dt_s) {
  const bool steady = low_pass_steady_since_rest_began(params, s, accel_mps2, dt_s, s.accel_lp_mps2, s.accel_lp_valid,
                                                       s.accel_anchor_mps2, params.accel_drift_mps2);
  const double th = params.accel_threshold_mps2;
  s.accel_ok = (accel_mps2 - s.accel_lp_mps2).squaredNorm() < th * th && steady;
}

void update_field(const RestDetectorParams& params, RestDetectorState& s, const Vec3& field_uT, double dt_s) {
  // A turn about the vertical moves the field, not gravity.
  s.field_ok = low_pass_steady_since_rest_began(params, s, field_uT, dt_s, s.field_lp_uT, s.field_lp_valid,
                                                s.field_anchor_uT, params.field_drift_uT);
}

}  // namespace imu::fusion::rest_detector
