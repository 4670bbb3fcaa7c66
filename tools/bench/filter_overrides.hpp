// --set NAME=VALUE of the accuracy benchmarks (accuracy_benchmark on BROAD, sim_accuracy_benchmark
// on the simulated board): any parameter of the attitude filter (fusion::AttitudeEkfParams) and
// of motion_model auto's switching (fusion::MotionSwitchingParams), by its field name, for
// experiments. The defaults are what ships; nothing here is used by the daemon.
//
// Header only: every .cpp in tools/bench is a benchmark executable of its own.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <string>
#include <utility>
#include <vector>

#include "fusion/attitude_ekf.hpp"
#include "fusion/motion_switching_ekf.hpp"

namespace imu::tools::bench {

struct NamedEkfNumber {
  const char* name;
  double fusion::AttitudeEkfParams::*member;
};
struct NamedEkfSwitch {  // --set NAME=0|1 (any non-zero value is true)
  const char* name;
  bool fusion::AttitudeEkfParams::*member;
};
struct NamedSwitchingNumber {
  const char* name;
  double fusion::MotionSwitchingParams::*member;
};

using Ekf = fusion::AttitudeEkfParams;
inline constexpr NamedEkfNumber kEkfNumbers[] = {
    {"declination_rad", &Ekf::declination_rad},
    {"gravity_mps2", &Ekf::gravity_mps2},
    {"gyro_noise_std_radps", &Ekf::gyro_noise_std_radps},
    {"gyro_bias_random_walk_radps_rts", &Ekf::gyro_bias_random_walk_radps_rts},
    {"gyro_rotation_noise_rad_rtrad", &Ekf::gyro_rotation_noise_rad_rtrad},
    {"gyro_delay_s", &Ekf::gyro_delay_s},
    {"init_bias_std_radps", &Ekf::init_bias_std_radps},
    {"max_bias_radps", &Ekf::max_bias_radps},
    {"gyro_bias_bound_radps", &Ekf::gyro_bias_bound_radps},
    {"max_gap_s", &Ekf::max_gap_s},
    {"accel_noise_std_mps2", &Ekf::accel_noise_std_mps2},
    {"accel_lp_tau_s", &Ekf::accel_lp_tau_s},
    {"accel_motion_std_rad", &Ekf::accel_motion_std_rad},
    {"accel_rate_std_rad_per_radps", &Ekf::accel_rate_std_rad_per_radps},
    {"accel_lin_corr_s", &Ekf::accel_lin_corr_s},
    {"accel_lin_floor_mps2", &Ekf::accel_lin_floor_mps2},
    {"accel_start_std_rad", &Ekf::accel_start_std_rad},
    {"accel_reject_mps2", &Ekf::accel_reject_mps2},
    {"accel_gate_chi2", &Ekf::accel_gate_chi2},
    {"accel_recovery_s", &Ekf::accel_recovery_s},
    {"bounded_velocity_std_mps", &Ekf::bounded_velocity_std_mps},
    {"bounded_velocity_corr_s", &Ekf::bounded_velocity_corr_s},
    {"bounded_motion_reset_sigma", &Ekf::bounded_motion_reset_sigma},
    {"bounded_position_std_m", &Ekf::bounded_position_std_m},
    {"rest_velocity_std_mps", &Ekf::rest_velocity_std_mps},
    {"mag_noise_std_uT", &Ekf::mag_noise_std_uT},
    {"mag_model_std_rad", &Ekf::mag_model_std_rad},
    {"mag_model_min_std_rad", &Ekf::mag_model_min_std_rad},
    {"mag_model_gain", &Ekf::mag_model_gain},
    {"mag_steady_tau_s", &Ekf::mag_steady_tau_s},
    {"mag_timing_s", &Ekf::mag_timing_s},
    {"mag_delay_s", &Ekf::mag_delay_s},
    {"mag_norm_threshold", &Ekf::mag_norm_threshold},
    {"mag_dip_threshold_rad", &Ekf::mag_dip_threshold_rad},
    {"mag_current_tau_s", &Ekf::mag_current_tau_s},
    {"mag_ref_tau_s", &Ekf::mag_ref_tau_s},
    {"mag_min_undisturbed_s", &Ekf::mag_min_undisturbed_s},
    {"mag_new_field_s", &Ekf::mag_new_field_s},
    {"mag_gate_chi2", &Ekf::mag_gate_chi2},
    {"mag_reacquire_s", &Ekf::mag_reacquire_s},
    {"mag_reacquire_std_rad", &Ekf::mag_reacquire_std_rad},
    {"rest_gyro_threshold_radps", &Ekf::rest_gyro_threshold_radps},
    {"rest_accel_threshold_mps2", &Ekf::rest_accel_threshold_mps2},
    {"rest_accel_drift_mps2", &Ekf::rest_accel_drift_mps2},
    {"rest_field_drift_uT", &Ekf::rest_field_drift_uT},
    {"rest_filter_tau_s", &Ekf::rest_filter_tau_s},
    {"rest_min_time_s", &Ekf::rest_min_time_s},
    {"rest_bias_noise_factor", &Ekf::rest_bias_noise_factor},
    {"init_tilt_std_rad", &Ekf::init_tilt_std_rad},
    {"init_tilt_std_per_radps", &Ekf::init_tilt_std_per_radps},
    {"init_tilt_max_std_rad", &Ekf::init_tilt_max_std_rad},
    {"init_heading_std_rad", &Ekf::init_heading_std_rad},
};
inline constexpr NamedEkfSwitch kEkfSwitches[] = {
    {"bounded_motion", &Ekf::bounded_motion},
    {"use_magnetometer", &Ekf::use_magnetometer},
    {"mag_skip_repeated", &Ekf::mag_skip_repeated},
    {"mag_corrects_bias", &Ekf::mag_corrects_bias},
};
inline constexpr NamedSwitchingNumber kSwitchingNumbers[] = {
    {"travel_sigma", &fusion::MotionSwitchingParams::travel_sigma},
    {"travel_hold_s", &fusion::MotionSwitchingParams::travel_hold_s},
    {"free_replay_window_s", &fusion::MotionSwitchingParams::free_replay_window_s},
};

// NAME=NUMBER split into its name and its value; false for a missing '=' or a value that is not
// wholly a number. Every --set of the benchmarks goes through it.
inline bool split_name_number(const std::string& name_equals_value, std::string& name, double& value) {
  const auto eq = name_equals_value.find('=');
  if (eq == std::string::npos) return false;
  name = name_equals_value.substr(0, eq);
  const char* text = name_equals_value.c_str() + eq + 1;
  char* end = nullptr;
  value = std::strtod(text, &end);
  return end != text && *end == '\0';
}

// The overrides given so far, applied in the order given.
class FilterOverrides {
 public:
  // NAME=VALUE; false (and nothing kept) for an unknown name or a missing or malformed value.
  bool parse(const std::string& name_equals_value) {
    std::string name;
    double value = 0.0;
    if (!split_name_number(name_equals_value, name, value)) return false;
    for (const auto& p : kEkfNumbers)
      if (name == p.name) return numbers_.emplace_back(p.member, value), true;
    for (const auto& p : kEkfSwitches)
      if (name == p.name) return switches_.emplace_back(p.member, value != 0.0), true;
    for (const auto& p : kSwitchingNumbers)
      if (name == p.name) return switching_.emplace_back(p.member, value), true;
    return false;
  }

  void apply(fusion::AttitudeEkfParams& ekf, fusion::MotionSwitchingParams& switching) const {
    for (const auto& [member, value] : numbers_) ekf.*member = value;
    for (const auto& [member, value] : switches_) ekf.*member = value;
    for (const auto& [member, value] : switching_) switching.*member = value;
  }

 private:
  std::vector<std::pair<double fusion::AttitudeEkfParams::*, double>> numbers_;
  std::vector<std::pair<bool fusion::AttitudeEkfParams::*, bool>> switches_;
  std::vector<std::pair<double fusion::MotionSwitchingParams::*, double>> switching_;
};

// Every name --set takes, with its value in `ekf` and `switching` (NAME=VALUE, one a line).
inline void print_filter_params(const fusion::AttitudeEkfParams& ekf, const fusion::MotionSwitchingParams& switching) {
  for (const auto& p : kEkfNumbers) std::printf("%s=%g\n", p.name, ekf.*p.member);
  for (const auto& p : kEkfSwitches) std::printf("%s=%d\n", p.name, ekf.*p.member ? 1 : 0);
  for (const auto& p : kSwitchingNumbers) std::printf("%s=%g\n", p.name, switching.*p.member);
}

}  // namespace imu::tools::bench
