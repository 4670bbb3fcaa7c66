// imuctl simulate: a recording with ground truth from the project's simulator.
//
//   imuctl simulate --config C --duration S --output-dir D [--motion rest|moderate|fast|tumble]
//                   [--seed N] [--set KEY=VALUE ...]
//
// Runs the daemon's own sampling path on the register-level simulated board with a manual
// clock (tools/imuctl/offline_run.hpp): the config's sensors, mux, DLPF, rate and sim.*
// (errors, environment, sim.faults) as imu-fusiond would run them, time stepped one period per
// cycle. Writes, each atomically, into D:
//   input.csv     the replay format: t, per sensor gyr{k}_*, acc{k}_*, mag{k}_* (sensor axes,
//                 raw, as read: empty cells where the sensor gave no sample of a quantity, e.g.
//                 between magnetometer samples or while it is disconnected)
//   truth.csv     t,qw,qx,qy,qz of the true q_world_from_board at each row's read time (ENU, or
//                 NED when fusion.world_frame is ned), then the true body rate w{x,y,z}_radps
//   estimate.csv  what the daemon's estimator output live in each cycle (replay's columns), so
//                 that `imuctl replay` of input.csv can be checked against it
// --motion takes a named preset (hal/sim/simulation_params.hpp: motion_preset) instead of
// sim.motion, keeping sim.motion.initial_ypr_deg; --seed replaces sim.seed; --set applies any
// config key (e.g. sim.errors.gyro_turn_on_bias_dps=2.5).
// Exit status: 0 written, 2 usage, 73 output not writable, 78 bad config.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "daemon/config.hpp"
#include "daemon/sim_config.hpp"
#include "fusion/attitude_error.hpp"
#include "fusion/world_frame.hpp"
#include "hal/recording/replay_csv.hpp"
#include "hal/sim/simulation_params.hpp"
#include "tools/imuctl/command_registry.hpp"
#include "tools/imuctl/offline_run.hpp"

namespace imu::tools {
namespace {

constexpr double kScoreSkip_s = 15.0;  // the simulated benchmarks leave out the start-up

struct SimulateOptions {
  std::string config;
  double duration_s = 0.0;
  std::string output_dir;
  std::string motion;
  std::optional<std::uint64_t> seed;
  std::vector<std::string> overrides;
  bool quiet = false;
};

int run_simulate(const SimulateOptions& o) {
  daemon::Config config;
  try {
    config = daemon::load_config(o.config);
    if (!o.overrides.empty()) config = daemon::with_overrides(config, o.overrides);
  } catch (const daemon::ConfigError& e) {
    std::fprintf(stderr, "imuctl simulate: %s\n", e.what());
    return kExitConfig;
  }
  if (!o.motion.empty()) {
    const auto preset = hal::sim::motion_preset(o.motion);
    if (!preset) {
      std::fprintf(stderr, "imuctl simulate: --motion '%s': allowed: rest, moderate, fast, tumble\n", o.motion.c_str());
      return kExitUsage;
    }
    hal::sim::MotionParams m = *preset;
    m.initial_ypr_deg = config.sim.params().motion.initial_ypr_deg;
    config.sim.params().motion = m;
  }
  if (o.seed) config.sim.params().seed = *o.seed;

  std::error_code ec;
  std::filesystem::create_directories(o.output_dir, ec);
  if (ec) {
    std::fprintf(stderr, "imuctl simulate: cannot create %s: %s\n", o.output_dir.c_str(), ec.message().c_str());
    return kExitCantCreate;
  }
  const std::filesystem::path dir(o.output_dir);

  std::unique_ptr<SimulatedDaemonRun> run;
  try {
    run = std::make_unique<SimulatedDaemonRun>(config);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "imuctl simulate: cannot build the simulated board: %s\n", e.what());
    return kExitConfig;
  }
  const int n = run->sensor_count();
  for (int k = 0; k < n; ++k) {
    const auto& r = run->init_results()[static_cast<std::size_t>(k)];
    if (r.error && !o.quiet)
      std::fprintf(stderr, "imuctl simulate: sensor %d did not initialise (%s); its columns stay empty until it does\n",
                   k, r.error.message().c_str());
  }

  std::array<bool, fusion::kMaxSensors> has_mag{};
  for (int k = 0; k < n; ++k)
    has_mag[static_cast<std::size_t>(k)] = config.board.sensors[static_cast<std::size_t>(k)].magnetometer;

  const long cycles = static_cast<long>(std::floor(o.duration_s * config.fusion.rate_hz + 1e-9));
  fusion::AttitudeRmseAccumulator daemon_score;
  try {
    hal::ReplayInputWriter input((dir / "input.csv").string(), n,
                                 std::span<const bool>(has_mag.data(), static_cast<std::size_t>(n)));
    hal::ReplayCsvWriter truth((dir / "truth.csv").string(), {"wx_radps", "wy_radps", "wz_radps"});
    hal::ReplayCsvWriter estimate((dir / "estimate.csv").string(), estimate_columns());
    const double t0 = run->cycle_time_s();
    for (long i = 0; i < cycles; ++i) {
      run->step();
      const double t = run->cycle_time_s();
      const auto samples = run->last_samples();
      input.write_row(t, std::span<const fusion::ImuSample>(samples.data(), static_cast<std::size_t>(n)));
      const hal::sim::BoardTruth tr = run->truth_now();
      const fusion::Quat q_true = fusion::to_world_frame(tr.q_world_from_board, config.fusion.world_frame);
      const fusion::Vec3& w = tr.angular_velocity_board_radps;
      const double w_row[3] = {w.x(), w.y(), w.z()};
      truth.write_row(t, q_true, w_row);
      const fusion::AttitudeEstimate& e = run->estimator().estimate();
      estimate.write_row(t, e.q_world_from_board.normalized(), estimate_extras(e, run->estimator().board_sample(), n));
      if (t - t0 >= kScoreSkip_s) daemon_score.add(e.q_world_from_board, q_true);
    }
    input.commit();
    truth.commit();
    estimate.commit();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "imuctl simulate: %s\n", e.what());
    return kExitCantCreate;
  }
  if (!o.quiet) {
    std::printf(
        "simulated %.3g s (%ld cycles at %.4g Hz) of %d sensor(s), motion %s, seed %llu: "
        "%s/{input,truth,estimate}.csv\n",
        o.duration_s, cycles, config.fusion.rate_hz, n,
        std::string(hal::sim::to_string(config.sim.params().motion.kind)).c_str(),
        static_cast<unsigned long long>(config.sim.params().seed), o.output_dir.c_str());
    const fusion::AttitudeRmseDeg s = daemon_score.result();
    if (s.samples > 0)
      std::printf("daemon-path RMSE after %.0f s: total %.4f deg, heading %.4f deg, inclination %.4f deg\n",
                  kScoreSkip_s, s.total_deg, s.heading_deg, s.inclination_deg);
  }
  return kExitOk;
}

const RegisterCommand kSimulate{
    "simulate", 41, [](CLI::App& app) -> CommandRunner {
      auto o = std::make_shared<SimulateOptions>();
      CLI::App* sub = app.add_subcommand("simulate", "Write a simulated recording with ground truth");
      sub->add_option("--config,-c", o->config, "Service config (sensors, rate, sim.* motion, errors, faults)")
          ->required();
      sub->add_option("--duration,-d", o->duration_s, "Seconds of simulation")
          ->required()
          ->check(CLI::Range(0.01, 86400.0));
      sub->add_option("--output-dir,-o", o->output_dir, "Directory for input.csv, truth.csv, estimate.csv")->required();
      sub->add_option("--motion,-m", o->motion, "Named motion instead of sim.motion")
          ->check(CLI::IsMember({"rest", "moderate", "fast", "tumble"}));
      sub->add_option("--seed", o->seed, "Replaces sim.seed (motion, noise and turn-on errors)");
      sub->add_option("--set", o->overrides,
                      "KEY=VALUE config override, e.g. sim.errors.mag_hard_iron_uT=30 (repeatable)");
      sub->add_flag("--quiet,-q", o->quiet, "Print nothing on success");
      sub->footer(
          "Example:\n  imuctl simulate --config config/sim.yaml --duration 60 --motion moderate --output-dir /tmp/run\n"
          "  imuctl replay --config config/sim.yaml --input /tmp/run/input.csv --output /tmp/run/replay.csv\n"
          "  imuctl evaluate --output /tmp/run/replay.csv --truth /tmp/run/truth.csv --skip-s 15\n"
          "Exit status: 0 written, 2 usage, 73 output not writable, 78 bad config.");
      return [o]() { return run_simulate(*o); };
    }};

}  // namespace
}  // namespace imu::tools
