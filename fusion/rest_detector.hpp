// Rest detection for the attitude filter: the board is at rest once, for min_duration_s, the
// gyro has stayed near its own low-pass and near the bias, the accelerometer near its low-pass,
// and neither the low-passed accelerometer nor the low-passed field has drifted from where
// they were when the run began (a turn slower than the gyro threshold still moves them).
// At rest the filter measures the gyro bias directly (zero-rate update).
#pragma once

#include "fusion/types.hpp"

namespace imu::fusion {

struct RestDetectorParams {
  // Gyro deviation from its low-pass (and rate beyond the bias), rad/s: 2 °/s.
  double gyro_threshold_radps = 0.035;
  // Accelerometer deviation from its low-pass, m/s².
  double accel_threshold_mps2 = 0.5;
  // Drift of the low-passed accelerometer since the run began: 0.05 m/s² is ~0.3° of tilt.
  double accel_drift_mps2 = 0.05;
  // Drift of the low-passed field since the run began: 0.5 µT is ~1.3° of a 21 µT field.
  double field_drift_uT = 0.5;
  // Time constant of the three low-passes, s.
  double filter_tau_s = 0.5;
  // How long all conditions must hold before the board counts as at rest, s.
  double min_duration_s = 1.5;
};

struct RestDetectorState {
  Vec3 gyro_lp_radps = Vec3::Zero();
  Vec3 accel_lp_mps2 = Vec3::Zero();
  bool gyro_lp_valid = false;
  bool accel_lp_valid = false;
  bool accel_ok = false;
  // Where the low-passed accelerometer and field were when the current run began.
  Vec3 accel_anchor_mps2 = Vec3::Zero();
  Vec3 field_lp_uT = Vec3::Zero();
  Vec3 field_anchor_uT = Vec3::Zero();
  bool field_lp_valid = false;
  bool field_ok = true;  // true without a magnetometer
  double time_s = 0.0;   // how long every condition has held
  bool at_rest = false;
};

namespace rest_detector {

// Gyro half, once per gyro sample of dt_s: the rate must stay within the threshold of its
// low-pass, and the low-pass within threshold + 3·bias_sigma of the bias estimate. Advances
// the run with the accelerometer's and field's last verdicts; returns at_rest.
bool update_gyro(const RestDetectorParams& params, RestDetectorState& state, const Vec3& gyro_radps, double dt_s,
                 const Vec3& bias_radps, double bias_sigma_radps);
// Accelerometer half, once per accelerometer sample.
void update_accel(const RestDetectorParams& params, RestDetectorState& state, const Vec3& accel_mps2, double dt_s);
// Field half, once per magnetometer sample.
void update_field(const RestDetectorParams& params, RestDetectorState& state, const Vec3& field_uT, double dt_s);
// Ends the current run (a gap, a recovery): not at rest until min_duration_s again.
inline void interrupt(RestDetectorState& state) {
  state.time_s = 0.0;
  state.at_rest = false;
}

}  // namespace rest_detector
}  // namespace imu::fusion
