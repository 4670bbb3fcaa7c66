// accuracy_benchmark's figure for a BROAD trial (tools::config_for_recording, run_replay and
// score_replay on config/broad.yaml) is what `imuctl replay --config config/broad.yaml` followed
// by `imuctl evaluate` prints for it, to the benchmark's printed digit. Skipped when the BROAD
// data (IMU_SHARED_DIR/data/broad) is not there.
#include <cstdio>
#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

#include "daemon/config.hpp"
#include "hal/recording/replay_csv.hpp"
#include "tests/tools/imuctl_test_support.hpp"
#include "tools/imuctl/offline_run.hpp"

namespace imu::tools::test {
namespace {

std::string printed(double deg) {  // the benchmark's format (%8.3f, without the padding)
  char text[32];
  std::snprintf(text, sizeof text, "%.3f", deg);
  return text;
}

class BroadReplayAgreement : public ImuctlTest {};

TEST_F(BroadReplayAgreement, BenchmarkAndImuctlReplayPlusEvaluatePrintTheSameFigures) {
  const std::string shared = testing_support::env_or_empty("IMU_SHARED_DIR");
  const fs::path trial = fs::path(shared) / "data/broad/02_undisturbed_slow_rotation_B";
  if (shared.empty() || !fs::exists(trial / "input.csv.gz")) GTEST_SKIP() << "no BROAD data under " << shared;
  const std::string dataset_yaml = testing_support::source_file("config/broad.yaml").string();

  // The benchmark's path.
  const daemon::Config config =
      config_for_recording(daemon::load_config(dataset_yaml), daemon::load_config((trial / "config.yaml").string()));
  const ReplayRecording recording =
      read_replay_recording((trial / "input.csv.gz").string(), static_cast<int>(config.board.sensors.size()));
  const hal::QuaternionSeries truth = hal::read_quaternion_csv((trial / "truth.csv.gz").string());
  const ReplayScore bench = score_replay(recording, run_replay(config, recording), truth);
  ASSERT_GT(bench.scored.score.rmse.samples, 1000u);

  // The command line's.
  const RunResult replay = run("replay --quiet --config " + dataset_yaml + " --input " +
                               (trial / "input.csv.gz").string() + " --output " + path("estimate.csv"));
  ASSERT_EQ(replay.exit_code, 0) << replay.err;
  const RunResult evaluate =
      run("evaluate --json --output " + path("estimate.csv") + " --truth " + (trial / "truth.csv.gz").string());
  ASSERT_EQ(evaluate.exit_code, 0) << evaluate.err;
  const nlohmann::json j = nlohmann::json::parse(evaluate.out);

  EXPECT_EQ(j["samples"].get<std::size_t>(), bench.scored.score.rmse.samples);
  EXPECT_EQ(printed(j["total_deg"].get<double>()), printed(bench.scored.score.rmse.total_deg));
  EXPECT_EQ(printed(j["heading_deg"].get<double>()), printed(bench.scored.score.rmse.heading_deg));
  EXPECT_EQ(printed(j["inclination_deg"].get<double>()), printed(bench.scored.score.rmse.inclination_deg));
}

}  // namespace
}  // namespace imu::tools::test
