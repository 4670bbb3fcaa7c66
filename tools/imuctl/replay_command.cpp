// imuctl replay: runs a recording through the daemon's estimator, offline.
//
//   imuctl replay --config C --input IN.csv[.gz] --output OUT.csv
//                 [--calibration STORE.yaml] [--sensor-calibration K=CAL.yaml ...]
//
// The estimator is the daemon's: fusion::BoardEstimator with the params that
// daemon::estimator_params_from_config makes of the same config (sensors, geometry, noise,
// fault detection, world frame), run row by row by tools::OfflineReplay (offline_run.hpp),
// the code accuracy_benchmark scores BROAD with. Each input row is one sampling cycle; a quantity a row does
// not carry (empty or `nan` cells: a slower magnetometer, a dropout) is absent for that cycle,
// exactly as the sampler hands a missing sample to the estimator. Calibrations are identity
// unless given: --calibration takes the daemon's store (looked up by the config's sensor
// locations, as imu-fusiond does at start), --sensor-calibration the contract's single-sensor
// file of `imuctl calibrate`.
//
// Output: t,qw,qx,qy,qz (q_world_from_board, the configured world frame) and the columns of
// tools/imuctl/offline_run.hpp, one row per input row, written atomically: a refused or failed
// replay leaves no output file behind (and never a partial one).
// An --output that is one of the files read (by any path to it) is refused, exit 2.
// Exit status: 0 done, 2 usage, 65 bad input (file:line: column 'NAME': what), 66 input
// unreadable, 73 output not writable, 78 bad config.
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "daemon/calibration_store.hpp"
#include "daemon/config.hpp"
#include "fusion/board_estimator.hpp"
#include "hal/recording/replay_csv.hpp"
#include "tools/imuctl/command_registry.hpp"
#include "tools/imuctl/offline_run.hpp"

namespace imu::tools {
namespace {

struct ReplayOptions {
  std::string config;
  std::string input;
  std::string output;
  std::string calibration_store;
  std::vector<std::string> sensor_calibrations;  // K=FILE
  bool quiet = false;
};

// The key imu-fusiond files sensor k's calibration under (Service::sensor_key).
std::string store_key(const daemon::Config& c, int k) {
  const daemon::SensorConfig& s = c.board.sensors[static_cast<std::size_t>(k)];
  const std::string bus = c.board.kind == daemon::BoardKind::simulated ? "sim" : c.board.i2c_device;
  return daemon::calibration_key(bus, c.board.mux.enabled, c.board.mux.address, s.mux_channel, s.address);
}

// Applies the requested calibrations; returns an exit code (0 = fine) after printing why not.
int load_calibrations(const ReplayOptions& o, const daemon::Config& config, fusion::BoardEstimator& estimator) {
  const int n = static_cast<int>(config.board.sensors.size());
  if (!o.calibration_store.empty()) {
    const daemon::CalibrationLoadResult store = daemon::load_calibration_store(o.calibration_store);
    if (store.state != daemon::CalibrationFileState::loaded) {
      std::fprintf(stderr, "imuctl replay: --calibration %s: %s\n", o.calibration_store.c_str(), store.message.c_str());
      return kExitDataError;
    }
    for (int k = 0; k < n; ++k) {
      const auto it = store.entries.find(store_key(config, k));
      if (it != store.entries.end()) estimator.set_calibration(k, it->second.in_use());
    }
  }
  for (const std::string& spec : o.sensor_calibrations) {
    const auto eq = spec.find('=');
    int k = -1;
    if (eq != std::string::npos && eq > 0) {
      try {
        std::size_t used = 0;
        k = std::stoi(spec.substr(0, eq), &used);
        if (used != eq) k = -1;
      } catch (const std::exception&) {
        k = -1;
      }
    }
    if (k < 0 || k >= n) {
      std::fprintf(stderr, "imuctl replay: --sensor-calibration '%s': expected K=FILE with K in 0..%d\n", spec.c_str(),
                   n - 1);
      return kExitUsage;
    }
    try {
      estimator.set_calibration(k, daemon::load_sensor_calibration_file(spec.substr(eq + 1)).calibration);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "imuctl replay: --sensor-calibration: %s\n", e.what());
      return kExitDataError;
    }
  }
  return kExitOk;
}

// An --output that is one of the files read (the same inode, by any path) would be replaced by
// the estimate: a usage error, refused before anything is read or written.
int refuse_output_onto_input(const ReplayOptions& o) {
  std::vector<std::pair<std::string, std::string>> inputs{
      {"--input", o.input}, {"--config", o.config}, {"--calibration", o.calibration_store}};
  for (const std::string& spec : o.sensor_calibrations)
    inputs.emplace_back("--sensor-calibration", spec.substr(spec.find('=') + 1));
  for (const auto& [option, path] : inputs) {
    const std::string one[1] = {path};
    if (hal::input_written_over(o.output, one).empty()) continue;
    std::fprintf(stderr,
                 "imuctl replay: --output %s is the same file as %s %s; the estimate would replace it: choose "
                 "another --output\n",
                 o.output.c_str(), option.c_str(), path.c_str());
    return kExitUsage;
  }
  return kExitOk;
}

int run_replay(const ReplayOptions& o) {
  if (const int rc = refuse_output_onto_input(o); rc != kExitOk) return rc;
  daemon::Config config;
  try {
    config = daemon::load_config(o.config);
  } catch (const daemon::ConfigError& e) {
    std::fprintf(stderr, "imuctl replay: %s\n", e.what());
    return kExitConfig;
  }
  {
    std::ifstream probe(o.input, std::ios::binary);
    if (!probe) {
      std::fprintf(stderr, "imuctl replay: cannot open %s\n", o.input.c_str());
      return kExitNoInput;
    }
  }
  const int n = static_cast<int>(config.board.sensors.size());
  OfflineReplay replay(config);
  if (const int rc = load_calibrations(o, config, replay.estimator()); rc != kExitOk) return rc;

  std::unique_ptr<hal::ReplayCsvReader> reader;
  try {
    reader = std::make_unique<hal::ReplayCsvReader>(o.input, n);
  } catch (const hal::ReplayCsvError& e) {
    std::fprintf(stderr, "imuctl replay: %s\n", e.what());
    return e.line() == 0 ? kExitNoInput : kExitDataError;
  }
  std::unique_ptr<hal::ReplayCsvWriter> writer;
  try {
    writer = std::make_unique<hal::ReplayCsvWriter>(o.output, estimate_columns());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "imuctl replay: %s\n", e.what());
    return kExitCantCreate;
  }

  std::size_t rows = 0;
  hal::ReplayRow row;
  try {
    while (reader->next(row)) {
      const EstimateRow& e =
          replay.update(row.t_s, std::span<const fusion::ImuSample>(row.sensors.data(), static_cast<std::size_t>(n)));
      writer->write_row(e.t_s, e.q_world_from_board, e.extras);
      ++rows;
    }
  } catch (const hal::ReplayCsvError& e) {
    std::fprintf(stderr, "imuctl replay: %s\n", e.what());
    return kExitDataError;  // the writer's destructor removes the temporary file
  } catch (const std::exception& e) {
    std::fprintf(stderr, "imuctl replay: %s\n", e.what());
    return kExitCantCreate;
  }
  if (rows == 0) {
    std::fprintf(stderr, "imuctl replay: %s:2: no data rows after the header\n", o.input.c_str());
    return kExitDataError;
  }
  try {
    writer->commit();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "imuctl replay: %s\n", e.what());
    return kExitCantCreate;
  }
  if (!o.quiet) {
    std::printf("replayed %zu rows of %d sensor(s) from %s into %s\n", rows, n, o.input.c_str(), o.output.c_str());
  }
  return kExitOk;
}

const RegisterCommand kReplay{
    "replay", 40, [](CLI::App& app) -> CommandRunner {
      auto o = std::make_shared<ReplayOptions>();
      CLI::App* sub = app.add_subcommand("replay", "Run a recording through the daemon's estimator offline");
      sub->add_option("--config,-c", o->config, "Service config (sensors, geometry, fusion settings)")->required();
      sub->add_option("--input,-i", o->input, "Replay CSV (plain or gzip): t, gyr{k}_*, acc{k}_*, mag{k}_*")
          ->required();
      sub->add_option("--output,-o", o->output, "Estimate CSV to write (atomically): t,qw,qx,qy,qz,...")->required();
      sub->add_option("--calibration", o->calibration_store,
                      "The daemon's calibration store to apply (entries matched by sensor location)");
      sub->add_option("--sensor-calibration", o->sensor_calibrations,
                      "K=CAL.yaml: sensor K's calibration file from 'imuctl calibrate' (repeatable)");
      sub->add_flag("--quiet,-q", o->quiet, "Print nothing on success");
      sub->footer(
          "Columns may come in any order; unknown columns are ignored; an empty or nan cell means no "
          "sample of that quantity in that row. Bad input (missing column, a cell that is not a number, "
          "t not increasing) is refused naming the line and the column.\n"
          "Timing: the estimator allows for how old each sample is at its timestamp (board.timing: "
          "gyro_delay_s, accel_delay_s, mag_age_s; for an MPU-9250 its dlpf_hz implies them). For a "
          "recording from another IMU, find them and write them in --config: the gyroscope's delay is "
          "the lag at the peak of the cross-correlation of its rate with a truth's angular rate; the "
          "accelerometer's, relative to the gyroscope, the lag that best matches its tilt to the tilt "
          "integrated from the gyroscope (config/README.md, 'Sample timing'). A delay 5 ms wrong costs "
          "about the turn rate times 5 ms of attitude.\n"
          "Example:\n  imuctl replay --config board.yaml --input run.csv.gz --output estimate.csv\n"
          "Exit status: 0 done, 2 usage (also --output naming a file read: --input, --config, a calibration), 65 bad "
          "input, 66 input unreadable, 73 output not writable, 78 bad config.");
      return [o]() { return run_replay(*o); };
    }};

}  // namespace
}  // namespace imu::tools
