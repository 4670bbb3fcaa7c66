// Accuracy of the daemon's estimator on the 17 BROAD trials (shared/data/broad): each trial
// replayed through the code of `imuctl replay` (tools::run_replay, tools/imuctl/offline_run.hpp)
// and scored by the rule of `imuctl evaluate` (tools::score_estimate, BROAD's own).
//
//   accuracy_benchmark [--data DIR] [--trial SUBSTRING ...] [--config FILE] [--set KEY=VALUE ...]
//                      [--motion-model free|bounded|auto] [--folds K --fit KEY=V1,V2,... ...]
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
// --fit KEY=V1,V2,... (repeatable: every combination) chooses config values held out instead:
// for each of --folds K folds (default 5; trial i, in name order, in fold i mod K) the grid
// point with the lowest mean total RMSE on the other folds' trials, scored on the fold's own;
// printed per trial and as the mean held-out figure next to the in-sample one (the best point
// on all trials), and for the undisturbed -> disturbed split (chosen on 01-21, scored on 24-36)
// and its reverse. The values are --set's (scalars: a value holds no comma). --fit-score sigma
// chooses by the covariance's honesty instead (the point whose RMS error / RMS reported sigma is
// closest to 1 about each world axis on the training trials: the mean |ln ratio| least) and
// prints the total ratio.
#include <time.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "daemon/config.hpp"
#include "daemon/exit_status.hpp"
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
               "[--set KEY=VALUE ...] [--motion-model free|bounded|auto] [--folds K] [--fit KEY=V1,V2,... ...] "
               "[--fit-score rmse|sigma]\n");
  return 2;
}

struct Options {
  std::string data_dir = std::string(IMU_SHARED_DIR) + "/data/broad";
  std::string config_path = std::string(IMU_SOURCE_DIR) + "/config/broad.yaml";
  std::vector<std::string> trial_filters;
  std::vector<std::string> assignments;  // --set, in command-line order
  int folds = 5;                         // --folds
  std::vector<std::string> fits;         // --fit KEY=V1,V2,...
  bool fit_sigma = false;                // --fit-score sigma: the covariance's honesty, not the RMSE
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

// A trial's files, read once.
struct LoadedTrial {
  std::string name;
  imu::daemon::Config placement;  // its config.yaml: the sensors' placement
  imu::tools::ReplayRecording recording;
  imu::hal::QuaternionSeries truth;
};

// Throws daemon::ConfigError, hal::ReplayCsvError.
LoadedTrial load_trial(const std::filesystem::path& dir) {
  LoadedTrial t;
  t.name = dir.filename().string();
  t.placement = imu::daemon::load_config((dir / "config.yaml").string());
  t.recording = imu::tools::read_replay_recording((dir / "input.csv.gz").string(),
                                                  static_cast<int>(t.placement.board.sensors.size()));
  t.truth = imu::hal::read_quaternion_csv((dir / "truth.csv.gz").string());
  return t;
}

// One trial through the replay with the dataset's config and `assignments`; throws
// daemon::ConfigError.
TrialResult run_trial(const imu::daemon::Config& dataset, const std::vector<std::string>& assignments,
                      const LoadedTrial& trial) {
  TrialResult res;
  res.name = trial.name;
  const imu::daemon::Config config =
      imu::daemon::with_overrides(imu::tools::config_for_recording(dataset, trial.placement), assignments);
  const double c0 = thread_cpu_s();
  const imu::tools::OfflineReplayResult replay = imu::tools::run_replay(config, trial.recording);
  res.replay_cpu_s = thread_cpu_s() - c0;
  res.score = imu::tools::score_replay(trial.recording, replay, trial.truth);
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

// The ordinary report: every trial with the config, the means, the cost.
int print_table(const imu::daemon::Config& dataset, const Options& o, const std::vector<LoadedTrial>& trials) {
  std::vector<TrialResult> results;
  std::printf("%-46s %8s %8s %8s   %6s %6s %6s %6s %6s   %5s %5s %5s %5s\n", "trial", "total", "heading", "incl.",
              "mag%", "accrj%", "rest%", "resets", "travel", "r_x", "r_y", "r_z", "r_tot");
  for (const LoadedTrial& t : trials) {
    results.push_back(run_trial(dataset, o.assignments, t));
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

// --fit KEY=v1,v2,...: the grid's points, each a list of KEY=VALUE (every combination of the
// fits' values, the first fit varying slowest). Empty when a fit has no '=' or no value.
std::vector<std::vector<std::string>> grid_points(const std::vector<std::string>& fits) {
  std::vector<std::vector<std::string>> points{{}};
  for (const std::string& fit : fits) {
    const auto eq = fit.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 >= fit.size()) return {};
    const std::string key = fit.substr(0, eq);
    std::vector<std::string> values;
    for (std::size_t start = eq + 1; start <= fit.size();) {
      const std::size_t comma = std::min(fit.find(',', start), fit.size());
      if (comma == start) return {};
      values.push_back(fit.substr(start, comma - start));
      start = comma + 1;
    }
    std::vector<std::vector<std::string>> next;
    for (const auto& p : points)
      for (const std::string& v : values) {
        next.push_back(p);
        next.back().push_back(key + "=" + v);
      }
    points = std::move(next);
  }
  return points;
}

std::string describe(const std::vector<std::string>& point) {
  std::string text;
  for (const std::string& a : point) text += (text.empty() ? "" : " ") + a;
  return text;
}

double mean_over(const std::vector<double>& v, const std::vector<bool>& use) {
  double sum = 0.0;
  int n = 0;
  for (std::size_t i = 0; i < v.size(); ++i)
    if (use[i]) sum += v[i], ++n;
  return n > 0 ? sum / n : 0.0;
}

// A grid's figures: shown[g][t] is trial t's printed figure with grid point g, score[g][t] the
// one the choice minimises (the same for the RMSE; |ln ratio| for the covariance's honesty).
struct GridFigures {
  std::vector<std::vector<double>> shown;
  std::vector<std::vector<double>> score;
};

// Trained on the trials `train` selects, scored on the others: the chosen point's mean there,
// next to the best point's on those trials themselves.
void print_split(const char* label, const GridFigures& grid, const std::vector<std::vector<std::string>>& points,
                 const std::vector<bool>& train, const std::vector<int>& agreement) {
  std::vector<bool> test(train.size());
  for (std::size_t t = 0; t < train.size(); ++t) test[t] = !train[t];
  if (std::find(train.begin(), train.end(), true) == train.end() ||
      std::find(test.begin(), test.end(), true) == test.end())
    return;
  const std::size_t chosen = imu::tools::best_point(grid.score, train, agreement);
  const std::size_t own = imu::tools::best_point(grid.score, test, agreement);
  std::printf("%-28s held out %8.3f (%s)   in-sample %8.3f (%s)\n", label, mean_over(grid.shown[chosen], test),
              describe(points[chosen]).c_str(), mean_over(grid.shown[own], test), describe(points[own]).c_str());
}

// Per grid point, how many of its KEY=VALUE are the product's defaults, compared as the config
// writes them (flatten_config's canonical text): of equal points the choice keeps the defaults.
std::vector<int> agreement_with_defaults(const std::vector<std::vector<std::string>>& points) {
  const imu::daemon::Config defaults = imu::daemon::default_config();
  const std::map<std::string, std::string> default_text = imu::daemon::flatten_config(defaults);
  const auto is_default = [&](const std::string& assignment) {
    const std::string key = assignment.substr(0, assignment.find('='));
    std::map<std::string, std::string> set;
    try {
      set = imu::daemon::flatten_config(imu::daemon::with_overrides(defaults, {assignment}));
    } catch (const imu::daemon::ConfigError&) {
      return false;  // a key of the dataset's board that the default board does not have
    }
    const auto it = default_text.find(key);
    const auto now = set.find(key);
    return it != default_text.end() && now != set.end() && now->second == it->second;
  };
  std::vector<int> agreement;
  for (const auto& point : points)
    agreement.push_back(static_cast<int>(std::count_if(point.begin(), point.end(), is_default)));
  return agreement;
}

// --folds K --fit ...: held-out choice of the fitted keys (trial i, in name order, is in fold
// i mod K). Of equal points the one with more defaults is chosen: a key the training trials do
// not exercise keeps the product's default.
int run_folds(const imu::daemon::Config& dataset, const Options& o, const std::vector<LoadedTrial>& trials) {
  const std::vector<std::vector<std::string>> points = grid_points(o.fits);
  if (points.empty()) {
    std::fprintf(stderr, "accuracy_benchmark: --fit expects KEY=V1,V2,... with no empty value\n");
    return 2;
  }
  const int folds = std::clamp(o.folds, 1, static_cast<int>(trials.size()));
  std::vector<int> fold_of(trials.size());
  for (std::size_t t = 0; t < trials.size(); ++t) fold_of[t] = static_cast<int>(t % static_cast<std::size_t>(folds));
  GridFigures grid{std::vector<std::vector<double>>(points.size(), std::vector<double>(trials.size())), {}};
  grid.score = grid.shown;
  for (std::size_t g = 0; g < points.size(); ++g) {
    std::vector<std::string> assignments = o.assignments;
    assignments.insert(assignments.end(), points[g].begin(), points[g].end());
    for (std::size_t t = 0; t < trials.size(); ++t) {
      const imu::tools::ReplayScore r = run_trial(dataset, assignments, trials[t]).score;
      grid.shown[g][t] = o.fit_sigma ? r.sigma.total : r.scored.score.rmse.total_deg;
      grid.score[g][t] = o.fit_sigma ? imu::tools::sigma_dishonesty(r.sigma) : grid.shown[g][t];
    }
    std::fprintf(stderr, "grid point %zu of %zu: %s\n", g + 1, points.size(), describe(points[g]).c_str());
  }
  const std::vector<int> agreement = agreement_with_defaults(points);
  const imu::tools::HeldOutChoice choice = imu::tools::choose_held_out(grid.score, fold_of, agreement);
  std::vector<double> held_out(trials.size());
  for (std::size_t t = 0; t < trials.size(); ++t)
    held_out[t] = grid.shown[choice.chosen_point[static_cast<std::size_t>(fold_of[t])]][t];
  std::printf("held-out choice of %s over %zu grid point(s), %d folds (trial i in fold i mod %d); %s\n",
              describe(o.fits).c_str(), points.size(), folds, folds,
              o.fit_sigma ? "RMS error / RMS reported sigma (total), chosen closest to 1 per axis" : "total RMSE, deg");
  std::printf("of equal points, the one with more of the product's defaults is chosen\n");
  std::printf("%-46s %4s %9s %9s   %s\n", "trial", "fold", "held-out", "in-sample", "point chosen without the trial");
  for (std::size_t t = 0; t < trials.size(); ++t) {
    const std::size_t g = choice.chosen_point[static_cast<std::size_t>(fold_of[t])];
    std::printf("%-46s %4d %9.3f %9.3f   %s\n", trials[t].name.c_str(), fold_of[t], held_out[t],
                grid.shown[choice.in_sample_point][t], describe(points[g]).c_str());
  }
  const std::vector<bool> all(trials.size(), true);
  std::printf("%s\n", std::string(73, '-').c_str());
  std::printf("%-28s held out %8.3f (%d folds)   in-sample %8.3f (%s)\n", "mean, all trials", mean_over(held_out, all),
              folds, mean_over(grid.shown[choice.in_sample_point], all),
              describe(points[choice.in_sample_point]).c_str());
  std::vector<bool> undisturbed(trials.size());
  for (std::size_t t = 0; t < trials.size(); ++t) undisturbed[t] = std::atoi(trials[t].name.c_str()) <= 21;
  std::vector<bool> disturbed(trials.size());
  for (std::size_t t = 0; t < trials.size(); ++t) disturbed[t] = !undisturbed[t];
  print_split("undisturbed -> disturbed", grid, points, undisturbed, agreement);
  print_split("disturbed -> undisturbed", grid, points, disturbed, agreement);
  return 0;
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
    } else if (arg == "--folds" && i + 1 < argc) {
      o.folds = std::atoi(argv[++i]);
      if (o.folds < 2) return usage();
    } else if (arg == "--fit" && i + 1 < argc) {
      o.fits.emplace_back(argv[++i]);
    } else if (arg == "--fit-score" && i + 1 < argc) {
      const std::string score = argv[++i];
      if (score != "rmse" && score != "sigma") return usage();
      o.fit_sigma = score == "sigma";
    } else {
      return usage();
    }
  }
  imu::daemon::Config dataset;
  try {
    dataset = imu::daemon::load_config(o.config_path);
    (void)imu::daemon::with_overrides(dataset, o.assignments);  // a bad --set is refused before any trial
    for (const auto& point : grid_points(o.fits)) {             // and so is a bad --fit value
      std::vector<std::string> a = o.assignments;
      a.insert(a.end(), point.begin(), point.end());
      (void)imu::daemon::with_overrides(dataset, a);
    }
  } catch (const imu::daemon::ConfigError& e) {
    std::fprintf(stderr, "accuracy_benchmark: %s\n", e.what());
    return imu::kExitConfig;
  }
  const std::vector<std::filesystem::path> dirs = find_trials(o);
  if (dirs.empty()) {
    std::fprintf(stderr, "accuracy_benchmark: no BROAD trials under %s\n", o.data_dir.c_str());
    return 1;
  }
  std::vector<LoadedTrial> trials;
  try {
    for (const auto& dir : dirs) trials.push_back(load_trial(dir));
    return o.fits.empty() ? print_table(dataset, o, trials) : run_folds(dataset, o, trials);
  } catch (const imu::daemon::ConfigError& e) {
    std::fprintf(stderr, "accuracy_benchmark: %s\n", e.what());
    return imu::kExitConfig;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "accuracy_benchmark: %s\n", e.what());
    return 1;
  }
}
