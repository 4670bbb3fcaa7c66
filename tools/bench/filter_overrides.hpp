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

using Ekf = fusion::AttitudeEkfParams;
struct NamedEkfNumber {
  const char* name;
  double& (*member)(Ekf&);  // the parameter in a set of parameters
};
struct NamedEkfSwitch {  // --set NAME=0|1 (any non-zero value is true)
  const char* name;
  bool& (*member)(Ekf&);
};
struct NamedSwitchingNumber {
  const char* name;
  double fusion::MotionSwitchingParams::*member;
};

inline constexpr NamedEkfNumber kEkfNumbers[] = {
    {"declination_rad", [](Ekf& e) -> double& { return e.declination_rad; }},
    {"gravity_mps2", [](Ekf& e) -> double& { return e.gravity_mps2; }},
    {"gyro.noise_sigma_radps", [](Ekf& e) -> double& { return e.gyro.noise_sigma_radps; }},
    {"gyro.bias_random_walk_radps_rts", [](Ekf& e) -> double& { return e.gyro.bias_random_walk_radps_rts; }},
    {"gyro.rotation_noise_rad_rtrad", [](Ekf& e) -> double& { return e.gyro.rotation_noise_rad_rtrad; }},
    {"gyro.delay_s", [](Ekf& e) -> double& { return e.gyro.delay_s; }},
    {"gyro.bias_initial_sigma_radps", [](Ekf& e) -> double& { return e.gyro.bias_initial_sigma_radps; }},
    {"gyro.max_bias_radps", [](Ekf& e) -> double& { return e.gyro.max_bias_radps; }},
    {"gyro.bias_bound_radps", [](Ekf& e) -> double& { return e.gyro.bias_bound_radps; }},
    {"max_gap_s", [](Ekf& e) -> double& { return e.max_gap_s; }},
    {"accel.noise_sigma_mps2", [](Ekf& e) -> double& { return e.accel.noise_sigma_mps2; }},
    {"accel.lp_tau_s", [](Ekf& e) -> double& { return e.accel.lp_tau_s; }},
    {"accel.motion_sigma_rad", [](Ekf& e) -> double& { return e.accel.motion_sigma_rad; }},
    {"accel.rate_sigma_rad_per_radps", [](Ekf& e) -> double& { return e.accel.rate_sigma_rad_per_radps; }},
    {"accel.lin_corr_s", [](Ekf& e) -> double& { return e.accel.lin_corr_s; }},
    {"accel.lin_floor_mps2", [](Ekf& e) -> double& { return e.accel.lin_floor_mps2; }},
    {"accel.start_sigma_rad", [](Ekf& e) -> double& { return e.accel.start_sigma_rad; }},
    {"accel.norm_tolerance_mps2", [](Ekf& e) -> double& { return e.accel.norm_tolerance_mps2; }},
    {"accel.gate_chi2", [](Ekf& e) -> double& { return e.accel.gate_chi2; }},
    {"accel.max_rejection_time_s", [](Ekf& e) -> double& { return e.accel.max_rejection_time_s; }},
    {"bounded.velocity_sigma_mps", [](Ekf& e) -> double& { return e.bounded.velocity_sigma_mps; }},
    {"bounded.velocity_corr_s", [](Ekf& e) -> double& { return e.bounded.velocity_corr_s; }},
    {"bounded.reset_sigma", [](Ekf& e) -> double& { return e.bounded.reset_sigma; }},
    {"bounded.position_sigma_m", [](Ekf& e) -> double& { return e.bounded.position_sigma_m; }},
    {"bounded.rest_velocity_sigma_mps", [](Ekf& e) -> double& { return e.bounded.rest_velocity_sigma_mps; }},
    {"mag.noise_sigma_uT", [](Ekf& e) -> double& { return e.mag.noise_sigma_uT; }},
    {"mag.model_max_sigma_rad", [](Ekf& e) -> double& { return e.mag.model_max_sigma_rad; }},
    {"mag.model_min_sigma_rad", [](Ekf& e) -> double& { return e.mag.model_min_sigma_rad; }},
    {"mag.model_gain", [](Ekf& e) -> double& { return e.mag.model_gain; }},
    {"mag.steady_tau_s", [](Ekf& e) -> double& { return e.mag.steady_tau_s; }},
    {"mag.timing_s", [](Ekf& e) -> double& { return e.mag.timing_s; }},
    {"mag.delay_s", [](Ekf& e) -> double& { return e.mag.delay_s; }},
    {"mag.norm_tolerance", [](Ekf& e) -> double& { return e.mag.norm_tolerance; }},
    {"mag.dip_tolerance_rad", [](Ekf& e) -> double& { return e.mag.dip_tolerance_rad; }},
    {"mag.current_tau_s", [](Ekf& e) -> double& { return e.mag.current_tau_s; }},
    {"mag.reference_tau_s", [](Ekf& e) -> double& { return e.mag.reference_tau_s; }},
    {"mag.min_undisturbed_time_s", [](Ekf& e) -> double& { return e.mag.min_undisturbed_time_s; }},
    {"mag.max_rejection_time_s", [](Ekf& e) -> double& { return e.mag.max_rejection_time_s; }},
    {"mag.gate_chi2", [](Ekf& e) -> double& { return e.mag.gate_chi2; }},
    {"mag.reacquire_s", [](Ekf& e) -> double& { return e.mag.reacquire_s; }},
    {"mag.reacquire_sigma_rad", [](Ekf& e) -> double& { return e.mag.reacquire_sigma_rad; }},
    {"rest.gyro_threshold_radps", [](Ekf& e) -> double& { return e.rest.gyro_threshold_radps; }},
    {"rest.accel_threshold_mps2", [](Ekf& e) -> double& { return e.rest.accel_threshold_mps2; }},
    {"rest.accel_drift_mps2", [](Ekf& e) -> double& { return e.rest.accel_drift_mps2; }},
    {"rest.field_drift_uT", [](Ekf& e) -> double& { return e.rest.field_drift_uT; }},
    {"rest.filter_tau_s", [](Ekf& e) -> double& { return e.rest.filter_tau_s; }},
    {"rest.min_duration_s", [](Ekf& e) -> double& { return e.rest.min_duration_s; }},
    {"rest.bias_noise_factor", [](Ekf& e) -> double& { return e.rest.bias_noise_factor; }},
    {"init.tilt_sigma_rad", [](Ekf& e) -> double& { return e.init.tilt_sigma_rad; }},
    {"init.tilt_sigma_per_radps", [](Ekf& e) -> double& { return e.init.tilt_sigma_per_radps; }},
    {"init.tilt_max_sigma_rad", [](Ekf& e) -> double& { return e.init.tilt_max_sigma_rad; }},
    {"init.heading_sigma_rad", [](Ekf& e) -> double& { return e.init.heading_sigma_rad; }},
};
inline constexpr NamedEkfSwitch kEkfSwitches[] = {
    {"bounded.enabled", [](Ekf& e) -> bool& { return e.bounded.enabled; }},
    {"use_magnetometer", [](Ekf& e) -> bool& { return e.use_magnetometer; }},
    {"mag.skip_repeated", [](Ekf& e) -> bool& { return e.mag.skip_repeated; }},
    {"mag.corrects_bias", [](Ekf& e) -> bool& { return e.mag.corrects_bias; }},
};
inline constexpr NamedSwitchingNumber kSwitchingNumbers[] = {
    {"travel_sigma", &fusion::MotionSwitchingParams::travel_sigma},
    {"travel_hold_s", &fusion::MotionSwitchingParams::travel_hold_s},
    {"travel_replay_s", &fusion::MotionSwitchingParams::travel_replay_s},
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
    for (const auto& [member, value] : numbers_) member(ekf) = value;
    for (const auto& [member, value] : switches_) member(ekf) = value;
    for (const auto& [member, value] : switching_) switching.*member = value;
  }

 private:
  std::vector<std::pair<double& (*)(Ekf&), double>> numbers_;
  std::vector<std::pair<bool& (*)(Ekf&), bool>> switches_;
  std::vector<std::pair<double fusion::MotionSwitchingParams::*, double>> switching_;
};

// Every name --set takes, with its value in `ekf` and `switching` (NAME=VALUE, one a line).
inline void print_filter_params(const fusion::AttitudeEkfParams& ekf, const fusion::MotionSwitchingParams& switching) {
  Ekf copy = ekf;
  for (const auto& p : kEkfNumbers) std::printf("%s=%g\n", p.name, p.member(copy));
  for (const auto& p : kEkfSwitches) std::printf("%s=%d\n", p.name, p.member(copy) ? 1 : 0);
  for (const auto& p : kSwitchingNumbers) std::printf("%s=%g\n", p.name, switching.*p.member);
}

}  // namespace imu::tools::bench
