// Accuracy of the daemon's estimator on the 17 BROAD trials (shared/data/broad): each trial
// replayed through the code of `imuctl replay` (tools::run_replay, tools/imuctl/offline_run.hpp)
// and scored by the rule of `imuctl evaluate` (tools::score_estimate, BROAD's own).
//
//   accuracy_benchmark [--data DIR] [--trial SUBSTRING ...] [--config FILE] [--set KEY=VALUE ...]
//                      [--motion-model free|bounded|auto]
//
// The config is the dataset's IMU, config/broad.yaml by default (--config to change), with each
// trial's sensors placed as its own config.yaml says (tools::config_for_recording); --set
// applies imu-fusiond's KEY=VALUE overrides after that (daemon/config.hpp: validated with the
// daemon's errors, exit 78); --motion-model M is --set fusion.motion_model=M. Nothing else
// sets a parameter: a figure printed here is what
//   imuctl replay --config CONFIG --input TRIAL/input.csv.gz --output OUT.csv
//   imuctl evaluate --output OUT.csv --truth TRIAL/truth.csv.gz
// gives for the same config.
// Prints per-trial total/heading/inclination RMSE, the share of field samples the heading used,
// of accelerometer samples rejected and of rest, the output's jumps (resets) and the motions
// the bounded model took for travel; the means over all trials, undisturbed (01-21) and
// disturbed (24-36); the covariance's honesty (r_x, r_y, r_z, r_tot: RMS error over RMS reported
// 1 sigma about the world axes, tools::sigma_ratio, as `imuctl evaluate` reports it; 1 = honest)
// and its mean over the trials; and the replay's CPU time per sample (thread CPU time, data
// preloaded).
#include <time.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "daemon/config.hpp"
#include "hal/recording/replay_csv.hpp"
#include "tools/imuctl/offline_run.hpp"

namespace {

struct TrialResult {
  std::string name;
  imu::tools::ReplayScore score;
  double replay_cpu_s = 0.0;
};

// CPU time of this thread: the figure stays meaningful on a machine shared with builds.
double thread_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

int usage() {
  std::fprintf(stderr,
               "usage: accuracy_benchmark [--data DIR] [--trial SUBSTRING ...] [--config FILE] "
               "[--set KEY=VALUE ...] [--motion-model free|bounded|auto]\n");
  return 2;
}

struct Options {
  std::string data_dir = std::string(IMU_SHARED_DIR) + "/data/broad";
  std::string config_path = std::string(IMU_SOURCE_DIR) + "/config/broad.yaml";
  std::vector<std::string> trial_filters;
  std::vector<std::string> assignments;  // --set, in command-line order
};

std::vector<std::filesystem::path> find_trials(const Options& o) {
  std::vector<std::filesystem::path> trials;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(o.data_dir, ec)) {
    if (!entry.is_directory() || !std::filesystem::exists(entry.path() / "input.csv.gz")) continue;
    const std::string name = entry.path().filename().string();
    bool keep = o.trial_filters.empty();
    for (const auto& f : o.trial_filters) keep = keep || name.find(f) != std::string::npos;
    if (keep) trials.push_back(entry.path());
  }
  std::sort(trials.begin(), trials.end());
  return trials;
}

// One trial through the replay; throws daemon::ConfigError, hal::ReplayCsvError.
TrialResult run_trial(const imu::daemon::Config& dataset, const std::vector<std::string>& assignments,
                      const std::filesystem::path& dir) {
  TrialResult res;
  res.name = dir.filename().string();
  const imu::daemon::Config trial = imu::daemon::load_config((dir / "config.yaml").string());
  const imu::daemon::Config config =
      imu::daemon::with_overrides(imu::tools::config_for_recording(dataset, trial), assignments);
  const imu::tools::ReplayRecording recording = imu::tools::read_replay_recording(
      (dir / "input.csv.gz").string(), static_cast<int>(config.board.sensors.size()));
  const imu::hal::QuaternionSeries truth = imu::hal::read_quaternion_csv((dir / "truth.csv.gz").string());
  const double c0 = thread_cpu_s();
  const imu::tools::OfflineReplayResult replay = imu::tools::run_replay(config, recording);
  res.replay_cpu_s = thread_cpu_s() - c0;
  res.score = imu::tools::score_replay(recording, replay, truth);
  return res;
}

void print_trial(const TrialResult& r) {
  const imu::tools::ReplayScore& s = r.score;
  const imu::fusion::AttitudeRmseDeg& e = s.scored.score.rmse;
  std::printf("%-46s %8.3f %8.3f %8.3f   %6.1f %6.1f %6.1f %6u %6u   %5.2f %5.2f %5.2f %5.2f\n", r.name.c_str(),
              e.total_deg, e.heading_deg, e.inclination_deg, 100.0 * s.mag_used_fraction,
              100.0 * s.accel_rejected_fraction, 100.0 * s.rest_fraction, s.resets, s.travel, s.sigma.axis[0],
              s.sigma.axis[1], s.sigma.axis[2], s.sigma.total);
}

void print_means(const std::vector<TrialResult>& results) {
  auto mean_of = [&](auto pred, const char* label) {
    double t = 0, h = 0, inc = 0;
    int n = 0;
    for (const auto& r : results) {
      if (!pred(r.name)) continue;
      const imu::fusion::AttitudeRmseDeg& e = r.score.scored.score.rmse;
      t += e.total_deg;
      h += e.heading_deg;
      inc += e.inclination_deg;
      ++n;
    }
    if (n > 0) std::printf("%-46s %8.3f %8.3f %8.3f\n", label, t / n, h / n, inc / n);
  };
  auto trial_number = [](const std::string& name) { return std::atoi(name.c_str()); };
  std::printf("%s\n", std::string(73, '-').c_str());
  mean_of([](const std::string&) { return true; }, "mean, all trials");
  mean_of([&](const std::string& n) { return trial_number(n) <= 21; }, "mean, undisturbed (01-21)");
  mean_of([&](const std::string& n) { return trial_number(n) >= 24; }, "mean, disturbed (24-36)");
  std::array<double, 4> ratio{};
  for (const auto& r : results) {
    for (std::size_t a = 0; a < 3; ++a) ratio[a] += r.score.sigma.axis[a];
    ratio[3] += r.score.sigma.total;
  }
  for (double& x : ratio) x /= static_cast<double>(std::max<std::size_t>(results.size(), 1));
  std::printf("RMS error / RMS reported sigma (r_*, world axes), mean of the trials: x %.2f y %.2f z %.2f total %.2f\n",
              ratio[0], ratio[1], ratio[2], ratio[3]);
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--data" && i + 1 < argc) {
      o.data_dir = argv[++i];
    } else if (arg == "--trial" && i + 1 < argc) {
      o.trial_filters.emplace_back(argv[++i]);
    } else if (arg == "--config" && i + 1 < argc) {
      o.config_path = argv[++i];
    } else if (arg == "--set" && i + 1 < argc) {
      o.assignments.emplace_back(argv[++i]);
    } else if (arg == "--motion-model" && i + 1 < argc) {
      o.assignments.push_back(std::string("fusion.motion_model=") + argv[++i]);  // validated with --set's
    } else {
      return usage();
    }
  }
  imu::daemon::Config dataset;
  try {
    dataset = imu::daemon::load_config(o.config_path);
    (void)imu::daemon::with_overrides(dataset, o.assignments);  // a bad --set is refused before any trial
  } catch (const imu::daemon::ConfigError& e) {
    std::fprintf(stderr, "accuracy_benchmark: %s\n", e.what());
    return imu::daemon::kExitConfig;
  }
  const std::vector<std::filesystem::path> trials = find_trials(o);
  if (trials.empty()) {
    std::fprintf(stderr, "accuracy_benchmark: no BROAD trials under %s\n", o.data_dir.c_str());
    return 1;
  }

  std::vector<TrialResult> results;
  std::printf("%-46s %8s %8s %8s   %6s %6s %6s %6s %6s   %5s %5s %5s %5s\n", "trial", "total", "heading", "incl.",
              "mag%", "accrj%", "rest%", "resets", "travel", "r_x", "r_y", "r_z", "r_tot");
  for (const auto& dir : trials) {
    try {
      results.push_back(run_trial(dataset, o.assignments, dir));
    } catch (const imu::daemon::ConfigError& e) {
      std::fprintf(stderr, "accuracy_benchmark: %s\n", e.what());
      return imu::daemon::kExitConfig;
    } catch (const std::exception& e) {
      std::fprintf(stderr, "accuracy_benchmark: %s: %s\n", dir.filename().string().c_str(), e.what());
      return 1;
    }
    print_trial(results.back());
  }
  print_means(results);
  double total_s = 0;
  std::size_t total_n = 0;
  for (const auto& r : results) {
    total_s += r.replay_cpu_s;
    total_n += r.score.rows;
  }
  std::printf("filter cost: %.1f ns CPU time per sample (the replay: estimator update and output row), %zu samples\n",
              1e9 * total_s / static_cast<double>(std::max<std::size_t>(total_n, 1)), total_n);
  return 0;
}
