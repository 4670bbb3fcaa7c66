// Accuracy of the attitude EKF on the 17 BROAD trials (shared/data/broad), scored by the
// benchmark's own rule (fusion/attitude_error.hpp), with ONE default parameter set.
//
//   accuracy_benchmark [--data DIR] [--trial SUBSTRING] [--motion-model free|bounded|auto]
//                      [--set NAME=VALUE ...] [--list-params]
//
// Prints per-trial total/heading/inclination RMSE, the means over all trials, undisturbed
// (01–21) and disturbed (24–36), and the filter's cost per sample (ns, timed over the filter
// loop only, data preloaded). --set overrides a parameter for experiments; the defaults in
// fusion/attitude_ekf.hpp are what the product ships. --motion-model is fusion.motion_model's
// choice, auto by default as in the daemon: the free filter with these parameters and its
// bounded twin (fusion/motion_switching_ekf.hpp; --set travel_sigma=, travel_hold_s= for its
// switching). The resets column counts the output's jumps;
// under auto the travel column counts the motions the bounded twin took for travel.
#include <algorithm>
#include <time.h>

#include <cstdio>
#include <cstdlib>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "fusion/attitude_ekf.hpp"
#include "fusion/attitude_error.hpp"
#include "fusion/motion_switching_ekf.hpp"
#include "hal/recording/replay_csv.hpp"

namespace {

using imu::fusion::AttitudeEkf;
using imu::fusion::AttitudeEkfParams;

struct NamedParam {
  const char* name;
  double AttitudeEkfParams::*member;
};

constexpr NamedParam kParams[] = {
    {"declination_rad", &AttitudeEkfParams::declination_rad},
    {"gyro_noise_std_radps", &AttitudeEkfParams::gyro_noise_std_radps},
    {"gyro_bias_random_walk_radps_rts", &AttitudeEkfParams::gyro_bias_random_walk_radps_rts},
    {"gyro_rotation_noise_rad_rtrad", &AttitudeEkfParams::gyro_rotation_noise_rad_rtrad},
    {"init_bias_std_radps", &AttitudeEkfParams::init_bias_std_radps},
    {"max_bias_radps", &AttitudeEkfParams::max_bias_radps},
    {"gyro_bias_bound_radps", &AttitudeEkfParams::gyro_bias_bound_radps},
    {"max_gap_s", &AttitudeEkfParams::max_gap_s},
    {"accel_noise_std_mps2", &AttitudeEkfParams::accel_noise_std_mps2},
    {"accel_lp_tau_s", &AttitudeEkfParams::accel_lp_tau_s},
    {"accel_motion_std_rad", &AttitudeEkfParams::accel_motion_std_rad},
    {"accel_norm_error_gain", &AttitudeEkfParams::accel_norm_error_gain},
    {"accel_rate_std_rad_per_radps", &AttitudeEkfParams::accel_rate_std_rad_per_radps},
    {"accel_lin_gain", &AttitudeEkfParams::accel_lin_gain},
    {"accel_lin_noise_gain", &AttitudeEkfParams::accel_lin_noise_gain},
    {"accel_start_std_rad", &AttitudeEkfParams::accel_start_std_rad},
    {"init_tilt_std_per_radps", &AttitudeEkfParams::init_tilt_std_per_radps},
    {"accel_lin_tau_s", &AttitudeEkfParams::accel_lin_tau_s},
    {"accel_lin_corr_s", &AttitudeEkfParams::accel_lin_corr_s},
    {"gyro_delay_s", &AttitudeEkfParams::gyro_delay_s},
    {"accel_lin_floor_mps2", &AttitudeEkfParams::accel_lin_floor_mps2},
    {"bounded_velocity_std_mps", &AttitudeEkfParams::bounded_velocity_std_mps},
    {"bounded_velocity_corr_s", &AttitudeEkfParams::bounded_velocity_corr_s},
    {"rest_velocity_std_mps", &AttitudeEkfParams::rest_velocity_std_mps},
    {"bounded_motion_reset_sigma", &AttitudeEkfParams::bounded_motion_reset_sigma},
    {"bounded_position_std_m", &AttitudeEkfParams::bounded_position_std_m},
    {"mag_timing_s", &AttitudeEkfParams::mag_timing_s},
    {"mag_delay_s", &AttitudeEkfParams::mag_delay_s},
    {"accel_reject_mps2", &AttitudeEkfParams::accel_reject_mps2},
    {"accel_gate_chi2", &AttitudeEkfParams::accel_gate_chi2},
    {"mag_noise_std_uT", &AttitudeEkfParams::mag_noise_std_uT},
    {"mag_model_std_rad", &AttitudeEkfParams::mag_model_std_rad},
    {"mag_model_min_std_rad", &AttitudeEkfParams::mag_model_min_std_rad},
    {"mag_model_gain", &AttitudeEkfParams::mag_model_gain},
    {"mag_steady_tau_s", &AttitudeEkfParams::mag_steady_tau_s},
    {"mag_bias_steady_s", &AttitudeEkfParams::mag_bias_steady_s},
    {"mag_bias_max_model_std_rad", &AttitudeEkfParams::mag_bias_max_model_std_rad},
    {"mag_norm_threshold", &AttitudeEkfParams::mag_norm_threshold},
    {"mag_dip_threshold_rad", &AttitudeEkfParams::mag_dip_threshold_rad},
    {"mag_current_tau_s", &AttitudeEkfParams::mag_current_tau_s},
    {"mag_ref_tau_s", &AttitudeEkfParams::mag_ref_tau_s},
    {"mag_min_undisturbed_s", &AttitudeEkfParams::mag_min_undisturbed_s},
    {"mag_new_field_s", &AttitudeEkfParams::mag_new_field_s},
    {"mag_gate_chi2", &AttitudeEkfParams::mag_gate_chi2},
    {"mag_reacquire_s", &AttitudeEkfParams::mag_reacquire_s},
    {"mag_reacquire_std_rad", &AttitudeEkfParams::mag_reacquire_std_rad},
    {"rest_gyro_threshold_radps", &AttitudeEkfParams::rest_gyro_threshold_radps},
    {"rest_accel_threshold_mps2", &AttitudeEkfParams::rest_accel_threshold_mps2},
    {"rest_accel_drift_mps2", &AttitudeEkfParams::rest_accel_drift_mps2},
    {"rest_field_drift_uT", &AttitudeEkfParams::rest_field_drift_uT},
    {"accel_recovery_s", &AttitudeEkfParams::accel_recovery_s},
    {"rest_filter_tau_s", &AttitudeEkfParams::rest_filter_tau_s},
    {"rest_min_time_s", &AttitudeEkfParams::rest_min_time_s},
    {"rest_bias_noise_factor", &AttitudeEkfParams::rest_bias_noise_factor},
    {"init_tilt_std_rad", &AttitudeEkfParams::init_tilt_std_rad},
    {"init_heading_std_rad", &AttitudeEkfParams::init_heading_std_rad},
};

struct TrialResult {
  std::string name;
  imu::fusion::AttitudeRmseDeg rmse;
  std::size_t samples = 0;
  double filter_s = 0.0;
  std::uint32_t resets = 0;
  std::uint32_t travel = 0;
  double mag_used_fraction = 0.0;
  double accel_rejected_fraction = 0.0;
  double rest_fraction = 0.0;
};

// CPU time of this thread: the figure stays meaningful on a machine shared with builds.
double thread_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

int usage() {
  std::fprintf(stderr,
               "usage: accuracy_benchmark [--data DIR] [--trial SUBSTRING] [--set NAME=VALUE ...] "
               "[--motion-model free|bounded|auto] [--mag-corrects-bias 0|1] [--mag-tilt-in-model 0|1] "
               "[--list-params]\n");
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  std::string data_dir = std::string(IMU_SHARED_DIR) + "/data/broad";
  std::vector<std::string> filters;
  AttitudeEkfParams params;
  std::string motion_model = "auto";
  imu::fusion::MotionSwitchingParams switching_params;  // --set travel_sigma=, travel_hold_s=
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--data" && i + 1 < argc) {
      data_dir = argv[++i];
    } else if (arg == "--trial" && i + 1 < argc) {
      filters.emplace_back(argv[++i]);
    } else if (arg == "--list-params") {
      for (const auto& p : kParams) std::printf("%s=%g\n", p.name, params.*p.member);
      return 0;
    } else if (arg == "--mag-corrects-bias" && i + 1 < argc) {
      params.mag_corrects_bias = std::atoi(argv[++i]) != 0;
    } else if (arg == "--motion-model" && i + 1 < argc) {
      motion_model = argv[++i];
      if (motion_model != "free" && motion_model != "bounded" && motion_model != "auto") return usage();
    } else if (arg == "--mag-tilt-in-model" && i + 1 < argc) {
      params.mag_tilt_in_model = std::atoi(argv[++i]) != 0;
    } else if (arg == "--set" && i + 1 < argc) {
      const std::string kv = argv[++i];
      const auto eq = kv.find('=');
      if (eq == std::string::npos) return usage();
      const std::string key = kv.substr(0, eq);
      bool found = false;
      if (key == "travel_sigma" || key == "travel_hold_s") {
        (key == "travel_sigma" ? switching_params.travel_sigma : switching_params.travel_hold_s) =
            std::strtod(kv.c_str() + eq + 1, nullptr);
        found = true;
      }
      for (const auto& p : kParams) {
        if (key == p.name) {
          params.*p.member = std::strtod(kv.c_str() + eq + 1, nullptr);
          found = true;
        }
      }
      if (!found) {
        std::fprintf(stderr, "unknown parameter '%s' (see --list-params)\n", key.c_str());
        return 2;
      }
    } else {
      return usage();
    }
  }

  std::vector<std::filesystem::path> trials;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(data_dir, ec)) {
    if (!entry.is_directory() || !std::filesystem::exists(entry.path() / "input.csv.gz")) continue;
    const std::string name = entry.path().filename().string();
    bool keep = filters.empty();
    for (const auto& f : filters) keep = keep || name.find(f) != std::string::npos;
    if (keep) trials.push_back(entry.path());
  }
  if (ec || trials.empty()) {
    std::fprintf(stderr, "accuracy_benchmark: no BROAD trials under %s\n", data_dir.c_str());
    return 1;
  }
  std::sort(trials.begin(), trials.end());

  std::vector<TrialResult> results;
  std::vector<imu::fusion::BoardSample> samples;
  std::vector<imu::fusion::Quat> estimates;
  std::printf("%-46s %8s %8s %8s   %6s %6s %6s %6s %6s\n", "trial", "total", "heading", "incl.", "mag%", "accrj%",
              "rest%", "resets", "travel");
  for (const auto& dir : trials) {
    TrialResult res;
    res.name = dir.filename().string();
    try {
      samples.clear();
      imu::hal::ReplayCsvReader reader((dir / "input.csv.gz").string(), 1);
      imu::hal::ReplayRow row;
      std::vector<double> t_s;
      while (reader.next(row)) {
        const auto& in = row.sensors[0];  // config.yaml: one sensor, identity mounting
        imu::fusion::BoardSample s;
        s.t_s = row.t_s;
        s.gyro_radps = in.gyro_radps;
        s.accel_mps2 = in.accel_mps2;
        s.field_uT = in.field_uT;
        s.has_gyro = in.has_gyro;
        s.has_accel = in.has_accel;
        s.has_mag = in.has_mag;
        samples.push_back(s);
        t_s.push_back(row.t_s);
      }
      const auto truth = imu::hal::read_quaternion_csv((dir / "truth.csv.gz").string());

      // fusion.motion_model's filter, as BoardEstimator runs it.
      imu::fusion::MotionModelEkf filter(motion_model == "bounded" ? imu::fusion::bounded_motion_params(params) : params,
                                         motion_model == "auto", switching_params);
      estimates.resize(samples.size());
      const double c0 = thread_cpu_s();
      std::size_t mag_used = 0, mag_seen = 0, accel_rejected = 0, at_rest = 0;
      for (std::size_t i = 0; i < samples.size(); ++i) {
        filter.update(samples[i]);
        const auto& st = filter.followed().state();
        estimates[i] = st.q_enu_from_board;
        mag_seen += samples[i].has_mag ? 1u : 0u;
        mag_used += (samples[i].has_mag && st.mag_used) ? 1u : 0u;
        accel_rejected += st.accel_rejected ? 1u : 0u;
        at_rest += st.at_rest ? 1u : 0u;
      }
      const double c1 = thread_cpu_s();
      const double n_samples = static_cast<double>(std::max<std::size_t>(samples.size(), 1));
      const imu::fusion::AttitudeEstimate end = filter.estimate();
      res.resets = end.reset_counter;
      res.travel = end.motion_resets;
      res.mag_used_fraction = static_cast<double>(mag_used) / static_cast<double>(std::max<std::size_t>(mag_seen, 1));
      res.accel_rejected_fraction = static_cast<double>(accel_rejected) / n_samples;
      res.rest_fraction = static_cast<double>(at_rest) / n_samples;
      res.filter_s = c1 - c0;
      res.samples = samples.size();
      const double half_period = samples.size() > 1 ? 0.5 * (t_s.back() - t_s.front()) / static_cast<double>(samples.size() - 1) : 1e-3;
      const auto score = imu::fusion::score_attitude(t_s, estimates, truth.t_s, truth.q, truth.movement, half_period);
      res.rmse = score.rmse;
    } catch (const std::exception& e) {
      std::fprintf(stderr, "%s: %s\n", res.name.c_str(), e.what());
      return 1;
    }
    std::printf("%-46s %8.3f %8.3f %8.3f   %6.1f %6.1f %6.1f %6u %6u\n", res.name.c_str(), res.rmse.total_deg,
                res.rmse.heading_deg, res.rmse.inclination_deg, 100.0 * res.mag_used_fraction,
                100.0 * res.accel_rejected_fraction, 100.0 * res.rest_fraction, res.resets, res.travel);
    results.push_back(res);
  }

  auto mean_of = [&](auto pred, const char* label) {
    double t = 0, h = 0, inc = 0;
    int n = 0;
    for (const auto& r : results) {
      if (!pred(r.name)) continue;
      t += r.rmse.total_deg;
      h += r.rmse.heading_deg;
      inc += r.rmse.inclination_deg;
      ++n;
    }
    if (n > 0) std::printf("%-46s %8.3f %8.3f %8.3f\n", label, t / n, h / n, inc / n);
  };
  auto trial_number = [](const std::string& name) { return std::atoi(name.c_str()); };
  std::printf("%s\n", std::string(73, '-').c_str());
  mean_of([](const std::string&) { return true; }, "mean, all trials");
  mean_of([&](const std::string& n) { return trial_number(n) <= 21; }, "mean, undisturbed (01-21)");
  mean_of([&](const std::string& n) { return trial_number(n) >= 24; }, "mean, disturbed (24-36)");
  double total_s = 0;
  std::size_t total_n = 0;
  for (const auto& r : results) {
    total_s += r.filter_s;
    total_n += r.samples;
  }
  std::printf("filter cost: %.1f ns CPU time per sample (predict + accel + mag update), %zu samples\n",
              1e9 * total_s / static_cast<double>(std::max<std::size_t>(total_n, 1)), total_n);
  return 0;
}
