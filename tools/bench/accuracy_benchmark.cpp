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
// bounded twin (fusion/motion_switching_ekf.hpp; --set travel_sigma=, travel_hold_s=, travel_replay_s= for its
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
#include "tools/bench/filter_overrides.hpp"

namespace {

using imu::fusion::AttitudeEkfParams;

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
               "[--motion-model free|bounded|auto] [--mag-corrects-bias 0|1] "
               "[--list-params]\n");
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  std::string data_dir = std::string(IMU_SHARED_DIR) + "/data/broad";
  std::vector<std::string> filters;
  AttitudeEkfParams params;
  std::string motion_model = "auto";
  imu::fusion::MotionSwitchingParams switching_params;  // --set travel_sigma=, travel_hold_s=, travel_replay_s=
  imu::tools::bench::FilterOverrides overrides;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--data" && i + 1 < argc) {
      data_dir = argv[++i];
    } else if (arg == "--trial" && i + 1 < argc) {
      filters.emplace_back(argv[++i]);
    } else if (arg == "--list-params") {
      imu::tools::bench::print_filter_params(params, switching_params);
      return 0;
    } else if (arg == "--mag-corrects-bias" && i + 1 < argc) {
      params.mag.corrects_bias = std::atoi(argv[++i]) != 0;
    } else if (arg == "--motion-model" && i + 1 < argc) {
      motion_model = argv[++i];
      if (motion_model != "free" && motion_model != "bounded" && motion_model != "auto") return usage();
    } else if (arg == "--set" && i + 1 < argc) {
      if (!overrides.parse(argv[++i])) {
        std::fprintf(stderr, "--set %s: expected NAME=NUMBER with a NAME of --list-params\n", argv[i]);
        return 2;
      }
    } else {
      return usage();
    }
  }

  overrides.apply(params, switching_params);  // after the flags: --set has the last word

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
        at_rest += st.rest.at_rest ? 1u : 0u;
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
