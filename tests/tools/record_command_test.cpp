// imuctl record against imu-fusiond on the simulated board (DDS domain 60): the replay-format
// columns, one row per cycle with matched topics, unit quaternions, the board's field in each
// sensor's axes, readable by the project's replay reader; the recording of a still board gives
// the simulator's noise back through imuctl allan; no daemon = exit 69.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "hal/recording/replay_csv.hpp"
#include "tests/tools/imuctl_test_support.hpp"

namespace imu::tools {
namespace {

using namespace testing_support;

constexpr int kRecordDomain = 60;

class RecordCommand : public test::ImuctlTest {};

TEST_F(RecordCommand, RecordsAStillBoardInTheReplayFormat) {
  const fs::path config = write_sim_config(dir_, kRecordDomain);
  DaemonProcess daemon(dir_, config, {"sim.motion.kind=rest"});
  ASSERT_TRUE(wait_until_publishing(dir_, kRecordDomain)) << daemon.log();
  const fs::path out = dir_ / "still.csv";
  const RunResult r =
      run_program(dir_, {imuctl_, "record", "--config", config.string(), "--duration", "12", "--output", out.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(r.out.empty()) << "record prints nothing on stdout: " << r.out;
  EXPECT_NE(r.err.find("wrote"), std::string::npos);
  EXPECT_EQ(r.err.find('\r'), std::string::npos) << "no progress line when stderr is not a terminal";

  const Csv csv = read_csv(out);
  ASSERT_EQ(csv.header.front(), "t");
  for (int k = 0; k < 4; ++k)
    for (const char* q : {"gyr", "acc", "mag"})
      for (const char* a : {"_x", "_y", "_z"}) EXPECT_GE(csv.column(q + std::to_string(k) + a), 0) << q << k << a;
  const int qw = csv.column("qw");
  const int bx = csv.column("field_board_x_uT");
  ASSERT_GE(qw, 0);
  ASSERT_GE(bx, 0);
  // 12 s at 100 Hz; a loaded machine may lose a few samples, never most of them.
  ASSERT_GE(csv.rows.size(), 1000u);
  ASSERT_LE(csv.rows.size(), 1300u);
  // A row is complete when it holds the attitude, the board field and every sensor's sample.
  const auto is_complete = [&](const std::vector<double>& row) {
    if (std::isnan(row[static_cast<std::size_t>(qw)]) || std::isnan(row[static_cast<std::size_t>(bx)])) return false;
    for (int k = 0; k < 4; ++k)
      for (const char* q : {"gyr", "acc"})
        if (std::isnan(row[static_cast<std::size_t>(csv.column(q + std::to_string(k) + "_z"))])) return false;
    return true;
  };
  // The recording's end waits for the last cycle's other topics as the middle does (a partly
  // received last cycle failed this test under load before).
  EXPECT_TRUE(is_complete(csv.rows.back())) << "the last row holds every topic of its cycle";
  std::size_t complete = 0;
  for (std::size_t i = 0; i < csv.rows.size(); ++i) {
    const auto& row = csv.rows[i];
    if (i > 0) {
      ASSERT_GT(row[0], csv.rows[i - 1][0]) << "t increases, row " << i;
    }
    if (!is_complete(row)) continue;
    ++complete;
    const double qn = std::hypot(row[qw], row[qw + 1], row[qw + 2]);
    EXPECT_NEAR(std::sqrt(qn * qn + row[qw + 3] * row[qw + 3]), 1.0, 1e-6);
    // Level and still: gravity on +z of every sensor (rotation_deg zero in sim.yaml).
    for (int k = 0; k < 4; ++k) {
      EXPECT_NEAR(row[static_cast<std::size_t>(csv.column("acc" + std::to_string(k) + "_z"))], 9.80665, 0.5);
      // Each sensor's own raw field (identity rotations, no iron in sim.yaml): the combined
      // board field within the AK8963's noise (0.6 uT) and quantisation (0.15 uT).
      const int mk = csv.column("mag" + std::to_string(k) + "_y");
      if (!std::isnan(row[static_cast<std::size_t>(mk)])) {
        EXPECT_NEAR(row[static_cast<std::size_t>(mk)], row[bx + 1], 3.0);
      }
    }
    const double field = std::hypot(row[bx], row[bx + 1], row[bx + 2]);
    EXPECT_NEAR(field, 49.0, 3.0);  // sim.yaml: [0, 21.5, -44] uT
  }
  // Topics of one cycle are matched into one row: nearly all rows hold all of them.
  EXPECT_GE(complete, csv.rows.size() * 9 / 10);
  // The median step is the 100 Hz period.
  std::vector<double> dt;
  for (std::size_t i = 1; i < csv.rows.size(); ++i) dt.push_back(csv.rows[i][0] - csv.rows[i - 1][0]);
  std::nth_element(dt.begin(), dt.begin() + static_cast<std::ptrdiff_t>(dt.size() / 2), dt.end());
  EXPECT_NEAR(dt[dt.size() / 2], 0.01, 0.001);

  // The project's replay reader takes it as it is.
  hal::ReplayCsvReader reader(out.string(), 4);
  hal::ReplayRow row;
  std::size_t read = 0;
  while (reader.next(row)) ++read;
  EXPECT_EQ(read, csv.rows.size());
  for (int k = 0; k < 4; ++k) EXPECT_TRUE(reader.has_mag(k));

  // The still recording's white noise is the simulator's (sim.yaml: 0.01 deg/s/sqrt(Hz),
  // 300 ug/sqrt(Hz)) in the daemon's density convention, within 10 %.
  const RunResult allan =
      run_program(dir_, {imuctl_, "allan", "--input", out.string(), "--config", config.string(), "--json"});
  ASSERT_EQ(allan.exit_code, 0) << allan.err;
  const nlohmann::json j = nlohmann::json::parse(allan.out);
  ASSERT_EQ(j["sensors"].size(), 4u);
  for (const auto& s : j["sensors"]) {
    EXPECT_NEAR(s["config"]["gyro_noise_density_dps_rthz"].get<double>(), 0.01, 0.001) << s["name"];
    EXPECT_NEAR(s["config"]["accel_noise_density_ug_rthz"].get<double>(), 300.0, 30.0) << s["name"];
  }
}

TEST_F(RecordCommand, WithoutConfigRecordsTheSensorsAsked) {
  const fs::path config = write_sim_config(dir_, kRecordDomain + 1);
  DaemonProcess daemon(dir_, config);
  ASSERT_TRUE(wait_until_publishing(dir_, kRecordDomain + 1)) << daemon.log();
  const fs::path out = dir_ / "short.csv";
  const RunResult r = run_program(dir_, {imuctl_, "record", "--domain", std::to_string(kRecordDomain + 1), "--sensors",
                                         "2", "--duration", "1", "--output", out.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Csv csv = read_csv(out);
  EXPECT_GE(csv.column("gyr1_x"), 0);
  EXPECT_EQ(csv.column("gyr2_x"), -1);
  EXPECT_GE(csv.column("mag1_z"), 0) << "each sensor's raw field, from rt/imu{k}/mag_raw";
  EXPECT_EQ(csv.column("mag2_x"), -1);
  EXPECT_GE(csv.column("field_board_z_uT"), 0);
  EXPECT_GE(csv.rows.size(), 50u);
}

TEST_F(RecordCommand, NoDaemonExits69AndWritesNothing) {
  const fs::path out = dir_ / "none.csv";
  const RunResult r = run_program(
      dir_, {imuctl_, "record", "--domain", "68", "--duration", "5", "--timeout", "1", "--output", out.string()});
  EXPECT_EQ(r.exit_code, 69);
  EXPECT_NE(r.err.find("imu-fusiond"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("domain 68"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
  // Nothing left behind beside it either (the temporary file is removed).
  for (const auto& e : fs::directory_iterator(dir_)) EXPECT_EQ(e.path().string().find("none.csv"), std::string::npos);
}

TEST_F(RecordCommand, UsageErrorsExit2) {
  EXPECT_EQ(run_program(dir_, {imuctl_, "record", "--output", (dir_ / "x.csv").string()}).exit_code, 2);
  EXPECT_EQ(run_program(dir_, {imuctl_, "record", "--duration", "-1", "--output", (dir_ / "x.csv").string()}).exit_code,
            2);
  EXPECT_EQ(run_program(dir_, {imuctl_, "record", "--duration", "1", "--output", (dir_ / "x.csv").string(), "--config",
                               "a.yaml", "--domain", "3"})
                .exit_code,
            2);
}

}  // namespace
}  // namespace imu::tools
