#include "daemon/service.hpp"

#include <signal.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>

#include "ImuFusion.h"
#include "daemon/control_protocol.hpp"
#include "daemon/publisher_pacer.hpp"
#include "daemon/realtime.hpp"
#include "daemon/sim_config.hpp"
#include "fusion/rotation.hpp"
#include "hal/bus_timing.hpp"
#include "hal/mpu9250_registers.hpp"

namespace imu::daemon {
namespace {

std::int64_t realtime_ns() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// Wall-clock time of a monotonic instant: wall time is read now, never fed to the filter, so
// a wall-clock step only shifts published header stamps.
std::int64_t realtime_of(double monotonic_s, const hal::Clock& clock) {
  return realtime_ns() - static_cast<std::int64_t>((clock.now_s() - monotonic_s) * 1e9);
}

std::string flags_text(std::uint32_t flags) {
  std::string out;
  const std::pair<std::uint32_t, const char*> names[] = {
      {imu_fusion_msg_ATTITUDE_INITIALISED, "initialised"}, {imu_fusion_msg_ATTITUDE_AT_REST, "at_rest"},
      {imu_fusion_msg_ATTITUDE_MAG_DISTURBED, "mag_disturbed"}, {imu_fusion_msg_ATTITUDE_MAG_UNUSED, "mag_unused"},
      {imu_fusion_msg_ATTITUDE_ACCEL_REJECTED, "accel_rejected"}, {imu_fusion_msg_ATTITUDE_DEGRADED, "degraded"},
      {imu_fusion_msg_ATTITUDE_BIAS_BOUNDED, "bias_bounded"}};
  for (const auto& [bit, name] : names)
    if ((flags & bit) != 0) out += (out.empty() ? "" : ",") + std::string(name);
  return out;
}

}  // namespace

std::string bus_budget_problem(const Config& config) {
  int magnetometers = 0;
  for (const SensorConfig& s : config.board.sensors) magnetometers += s.magnetometer ? 1 : 0;
  const int n = static_cast<int>(config.board.sensors.size());
  hal::CycleShape shape = hal::board_cycle_shape(n, false, config.board.mux.enabled);
  shape.magnetometers = magnetometers;
  const double bus_hz = config.board.bus_speed_hz;
  // 80 %: the gaps between transfers (driver, scheduling) need the rest.
  const hal::CycleBudget budget = hal::cycle_budget(shape, bus_hz, config.fusion.rate_hz, 0.8);
  if (budget.fits) return {};
  char text[512];
  std::snprintf(text, sizeof text,
                "%s: the bus cannot carry fusion.rate_hz = %.0f Hz: one cycle (%d mux selects, %d accel/gyro bursts, "
                "%d magnetometer reads) takes %.0f us on the wire at %.0f kHz, %.0f %% of the %.0f us period "
                "(at most 80 %%); this board reaches at most %.0f Hz at %.0f kHz. Lower fusion.rate_hz, raise "
                "board.bus_speed_hz to 400000, or turn magnetometers off.",
                config.source_path.c_str(), config.fusion.rate_hz, shape.mux_selects, shape.sensors,
                shape.magnetometers, budget.wire_time_s * 1e6, bus_hz / 1e3, budget.utilisation * 100.0,
                budget.period_s * 1e6, 0.8 * budget.max_rate_hz, bus_hz / 1e3);
  return text;
}

Service::Service(Config config) : config_(std::move(config)) {
  health_period_s_.store(config_.dds.health_period_s);
  bias_save_period_s_.store(config_.storage.bias_save_period_s);
  const std::string budget = bus_budget_problem(config_);
  if (!budget.empty()) throw ServiceConfigError(budget);
  build_board();
  estimator_ = std::make_unique<fusion::BoardEstimator>(estimator_params_from_config(config_));
  load_calibration();
  SamplerOptions options = sampler_options_from_config(config_);
  options.data_ready = config_.sampler.data_ready_mode ? data_ready_.get() : nullptr;
  sampler_ = std::make_unique<Sampler>(*reader_, *bus_, *estimator_, clock_, sleeper_, options);
  if (!sampler_->doorbell().valid())  // without it the publisher would see records only every 100 ms
    throw std::runtime_error(std::string("cannot create the sampler's doorbell (eventfd): ") +
                             std::strerror(sampler_->doorbell().error()));
  build_publisher();
  build_control();
}

Service::~Service() {
  stopping_ = true;
  if (control_) control_->stop();
  if (sampler_) sampler_->stop();
  if (sampler_) sampler_->doorbell().ring();  // a parked publisher sees stopping_ now, not at its timeout
  if (publisher_thread_.joinable()) publisher_thread_.join();
}

std::unique_ptr<hal::sim::SimulatedBoard> make_simulated_board(const Config& config, hal::sim::SignalSource& physics,
                                                              const hal::Clock& clock) {
  const BoardConfig& board = config.board;
  const std::vector<hal::ArraySensorConfig> sensors = array_sensor_configs(config);
  std::vector<hal::sim::SensorWiring> wiring;
  const auto thesis = hal::sim::thesis_board_wiring();
  for (std::size_t k = 0; k < sensors.size(); ++k) {
    hal::sim::SensorWiring w;
    w.name = sensors[k].name;
    w.mux_channel = sensors[k].mux_channel;
    w.address = sensors[k].address;
    if (k < thesis.size()) w.ak_fuse_rom = thesis[k].ak_fuse_rom;
    wiring.push_back(w);
  }
  hal::sim::SimulatedBoardOptions options;
  options.has_mux = board.mux.enabled;
  options.mux_address = static_cast<std::uint16_t>(board.mux.address);
  options.seed = config.sim.params.seed;
  return std::make_unique<hal::sim::SimulatedBoard>(std::move(wiring), physics, clock,
                                                    static_cast<double>(board.bus_speed_hz), config.sim.params.faults,
                                                    options);
}

void Service::build_board() {
  const BoardConfig& board = config_.board;
  std::vector<hal::ArraySensorConfig> sensors = array_sensor_configs(config_);
  hal::I2cBus* raw_bus = nullptr;
  if (board.kind == BoardKind::simulated) {
    physics_ = std::make_unique<hal::sim::BoardPhysics>(simulation_params(config_));
    sim_board_ = make_simulated_board(config_, *physics_, clock_);
    raw_bus = &sim_board_->bus();
  } else {
    const std::error_code ec = linux_bus_.open(board.i2c_device);
    if (ec)
      throw std::runtime_error("cannot open I2C bus " + board.i2c_device + ": " + ec.message() +
                               " (is the i2c-dev module loaded and the service in the i2c group?)");
    raw_bus = &linux_bus_;
    if (board.mux.reset_gpio.line >= 0) {
      std::error_code gpio_error;
      mux_reset_ = hal::LibgpiodOutput::open(board.mux.reset_gpio.chip,
                                             static_cast<unsigned>(board.mux.reset_gpio.line), true,
                                             "imu-fusiond mux reset", gpio_error);
      if (!mux_reset_)
        throw ServiceConfigError(config_.source_path + ": board.mux.reset_gpio: cannot request line " +
                                 std::to_string(board.mux.reset_gpio.line) + " of " + board.mux.reset_gpio.chip +
                                 ": " + gpio_error.message());
    }
    if (config_.sampler.data_ready_mode && board.data_ready_gpio.line >= 0) {
      std::error_code gpio_error;
      data_ready_ = hal::LibgpiodEdgeInput::open(board.data_ready_gpio.chip,
                                                 static_cast<unsigned>(board.data_ready_gpio.line),
                                                 "imu-fusiond data ready", gpio_error);
      if (!data_ready_)
        throw ServiceConfigError(config_.source_path + ": board.data_ready_gpio: " + gpio_error.message());
    }
  }
  bus_ = std::make_unique<AccountingBus>(*raw_bus, static_cast<double>(board.bus_speed_hz));
  if (board.mux.enabled) {
    // The simulated board has its own RESET line into the mux model, so a hung mux is
    // recovered the same way as on hardware.
    hal::GpioOutput* reset_line = sim_board_ ? &sim_board_->mux_reset_line() : mux_reset_.get();
    mux_ = std::make_unique<hal::Tca9548a>(*bus_, static_cast<std::uint16_t>(board.mux.address), reset_line);
  }
  reader_ = std::make_unique<hal::ImuArrayReader>(*bus_, mux_.get(), std::move(sensors));
  const std::vector<hal::SensorInitResult> results = reader_->initialise(sleeper_);
  for (std::size_t k = 0; k < results.size(); ++k) {
    const auto& r = results[k];
    const std::string& name = board.sensors[k].name;
    if (r.error) {
      init_messages_.push_back(name + ": not available (" + r.error.message() + "); retrying in the background");
      spdlog::warn("sensor {} (channel {}, 0x{:02x}): {}", name, board.sensors[k].mux_channel, board.sensors[k].address,
                   r.error.message());
    } else {
      spdlog::info("sensor {}: {} on channel {}, magnetometer {}", name, hal::to_string(r.chip),
                   board.sensors[k].mux_channel,
                   r.magnetometer_active ? "on" : ("off (" + r.magnetometer_error.message() + ")"));
    }
  }
}

std::string Service::sensor_key(int k) const {
  const SensorConfig& s = config_.board.sensors[static_cast<std::size_t>(k)];
  const std::string bus = config_.board.kind == BoardKind::simulated ? "sim" : config_.board.i2c_device;
  return calibration_key(bus, config_.board.mux.enabled, config_.board.mux.address, s.mux_channel, s.address);
}

void Service::load_calibration() {
  calibration_path_ = calibration_path(config_.storage);
  calibration_ = load_calibration_store(calibration_path_);
  calibration_state_ = to_string(calibration_.state);
  if (calibration_.state == CalibrationFileState::loaded) {
    spdlog::info("calibration: {} ({} entries)", calibration_path_, calibration_.entries.size());
  } else if (calibration_.state == CalibrationFileState::missing) {
    spdlog::info("calibration: {}", calibration_.message);
  } else {
    spdlog::warn("calibration: {}", calibration_.message);
  }
  stored_ = calibration_.entries;
  int applied = 0;
  for (int k = 0; k < static_cast<int>(config_.board.sensors.size()); ++k) {
    const auto it = stored_.find(sensor_key(k));
    if (it == stored_.end()) continue;
    estimator_->set_calibration(k, it->second.calibration);
    in_force_[static_cast<std::size_t>(k)] = it->second.calibration;
    ++applied;
  }
  if (calibration_.state == CalibrationFileState::loaded && applied == 0 && !stored_.empty()) {
    calibration_state_ = "mismatched";
    spdlog::warn("calibration: {} holds no entry for this board's sensors (keys like {}); identity used",
                 calibration_path_, sensor_key(0));
  }
}

void Service::build_publisher() {
  DdsPublisherOptions options;
  options.domain_id = config_.dds.domain_id;
  options.topic_prefix = config_.dds.topic_prefix;
  options.frame_id = config_.dds.frame_id;
  options.world_frame = world_frame_name(config_.fusion.world_frame);
  for (const SensorConfig& s : config_.board.sensors) options.sensor_names.push_back(s.name);
  options.publish_raw = config_.dds.publish_raw;
  options.publish_mag = config_.dds.publish_mag;
  options.security = config_.dds.security;
  options.commands_enabled = config_.dds.commands.enabled;
  options.commands.allow = config_.dds.commands.allow;
  options.commands.max_request_bytes = static_cast<std::size_t>(config_.control.max_request_bytes);
  // DDS requests go through the control socket: the control server's own thread runs them
  // with its handler table, one at a time with socket clients, never on the sampling thread.
  options.commands.execute = [socket = config_.control.socket_path](const nlohmann::json& request) {
    return control_request(socket, request, 10000);
  };
  if (config_.dds.commands.enabled && !config_.dds.security.enabled)
    spdlog::warn("dds.commands is enabled without dds.security: anyone on the DDS network may run {}",
                 nlohmann::json(config_.dds.commands.allow).dump());
  publisher_ = std::make_unique<DdsPublisher>(options);
  if (config_.dds.security.enabled) spdlog::info("DDS Security on (governance {})", config_.dds.security.governance);
  if (publisher_->command_bridge() != nullptr)
    spdlog::info("DDS commands on {}: allowed {}", TopicNames{config_.dds.topic_prefix}.command(),
                 nlohmann::json(config_.dds.commands.allow).dump());
}

void Service::build_control() {
  ControlServerOptions options;
  options.socket_path = config_.control.socket_path;
  options.mode = static_cast<unsigned>(config_.control.socket_mode);
  options.group = config_.control.socket_group;
  options.max_request_bytes = static_cast<std::size_t>(config_.control.max_request_bytes);
  control_ = std::make_unique<ControlServer>(options);
  control_->add_handler("version", [](const nlohmann::json&) {
    return nlohmann::json{{"version", IMU_VERSION}, {"protocol", kControlProtocolVersion}};
  });
  control_->add_handler("status", [this](const nlohmann::json&) { return status_json(); });
  control_->add_handler("reset_filter", [this](const nlohmann::json&) {
    SamplerCommand command;
    command.kind = SamplerCommand::Kind::reset_filter;
    if (!sampler_->post(command)) throw ControlFailure{"busy", "sampler command queue full; try again"};
    return nlohmann::json{{"reset", true}};
  });
  control_->add_handler("reload", [this](const nlohmann::json&) { return reload(); });
  control_->add_handler("calibrate", [this](const nlohmann::json& request) { return handle_calibrate(request); });
  control_->add_handler("sim_motion", [this](const nlohmann::json& request) { return handle_sim_motion(request); });
}

nlohmann::json Service::status_json() {
  const SamplerEvents events = sampler_->events();
  std::lock_guard<std::mutex> lock(mutex_);
  const CycleRecord& r = latest_;
  nlohmann::json sensors = nlohmann::json::array();
  for (std::size_t k = 0; k < config_.board.sensors.size(); ++k) {
    const SensorConfig& s = config_.board.sensors[k];
    const SensorCycleData& d = r.sensors[k];
    const auto it = stored_.find(sensor_key(static_cast<int>(k)));
    std::string calibration = "identity";
    if (it != stored_.end()) {
      calibration = it->second.updated_utc;
      if (it->second.has_mag) calibration += " mag " + std::to_string(it->second.mag_residual_uT).substr(0, 4) + " uT";
    }
    sensors.push_back({{"name", s.name},
                       {"state", have_latest_ ? to_string(d.state) : "starting"},
                       {"mux_channel", s.mux_channel},
                       {"address", s.address},
                       {"samples", d.samples},
                       {"read_errors", d.read_errors},
                       {"rejections", d.rejections},
                       {"mag_overflows", d.mag_overflows},
                       {"last_errno", d.last_errno},
                       {"temperature_degC", d.temperature_degC},
                       {"gyro_bias_dps",
                        {fusion::rad_to_deg(d.gyro_bias_radps[0]), fusion::rad_to_deg(d.gyro_bias_radps[1]),
                         fusion::rad_to_deg(d.gyro_bias_radps[2])}},
                       {"calibration", calibration}});
  }
  const fusion::YawPitchRoll ypr = fusion::yaw_pitch_roll_from(
      fusion::Quat(r.q_world_from_board[0], r.q_world_from_board[1], r.q_world_from_board[2], r.q_world_from_board[3]));
  const double uptime = std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
  return {{"version", IMU_VERSION},
          {"state", !have_latest_ ? "starting" : ((r.flags & imu_fusion_msg_ATTITUDE_DEGRADED) ? "degraded" : "running")},
          {"uptime_s", uptime},
          {"board", config_.board.kind == BoardKind::simulated ? "simulated" : config_.board.i2c_device},
          {"sensors", sensors},
          {"filter",
           {{"initialised", r.initialised},
            {"q_world_from_board", {r.q_world_from_board[0], r.q_world_from_board[1], r.q_world_from_board[2], r.q_world_from_board[3]}},
            {"yaw_deg", fusion::rad_to_deg(ypr.yaw_rad)},
            {"pitch_deg", fusion::rad_to_deg(ypr.pitch_rad)},
            {"roll_deg", fusion::rad_to_deg(ypr.roll_rad)},
            {"gyro_bias_dps",
             {fusion::rad_to_deg(r.gyro_bias_radps[0]), fusion::rad_to_deg(r.gyro_bias_radps[1]),
              fusion::rad_to_deg(r.gyro_bias_radps[2])}},
            {"flags", r.flags},
            {"flags_text", flags_text(r.flags)},
            {"reset_counter", r.reset_counter},
            {"sensors_used_mask", r.sensors_used_mask},
            {"world_frame", world_frame_name(config_.fusion.world_frame)},
            {"motion_model", motion_model_name(config_.fusion.motion_model)},
            {"motion_followed", r.motion_bounded ? "bounded" : "free"},
            {"motion_switches", r.motion_switches},
            {"motion_resets", r.motion_resets},
            {"accel_recoveries", r.accel_recoveries}}},
          {"loop",
           {{"target_rate_hz", config_.fusion.rate_hz},
            {"rate_hz", measured_rate_hz_},
            {"cycles", r.loop.cycles},
            {"overruns", r.loop.overruns},
            {"queue_drops", r.loop.queue_drops},
            {"publisher_wakeups", sampler_->doorbell().rings()},
            {"jitter_p50_us", jitter_.quantile_us(0.5)},
            {"jitter_p99_us", jitter_.quantile_us(0.99)},
            {"jitter_max_us", jitter_.max_us()},
            {"bus_time_us", bus_time_us_},
            {"realtime", sampler_->realtime_outcome().fifo},
            {"memory_locked", sampler_->realtime_outcome().memory_locked}}},
          {"faults",
           {{"sensor_failures", events.sensor_failures},
            {"sensor_retries", events.sensor_retries},
            {"sensor_recoveries", events.sensor_recoveries},
            {"sensor_resumes", events.sensor_resumes},
            {"mux_hangs", events.mux_hangs},
            {"mux_resets", events.mux_resets},
            {"mux_reset_failures", events.mux_reset_failures}}},
          {"dds",
           {{"domain_id", config_.dds.domain_id},
            {"topic_prefix", config_.dds.topic_prefix},
            {"subscribers",
             {{"imu", subscribers_.imu}, {"attitude", subscribers_.attitude}, {"mag", subscribers_.mag},
              {"raw", subscribers_.raw}, {"health", subscribers_.health}, {"calibration", subscribers_.calibration}}}}},
          {"calibration",
           {{"state", calibration_state_},
            // The health flag: false when the file was corrupt, unusable or for another board
            // (identity in force for the sensors it should have covered).
            {"ok", calibration_state_ == "loaded" || calibration_state_ == "missing"},
            {"message", calibration_.state == CalibrationFileState::loaded ? "" : calibration_.message},
            {"file", calibration_path_}}}};
}

void Service::publisher_main() {
  name_current_thread("imu-publisher");
  // Real-time below the sampler: on a busy machine the attitude still leaves within the cycle.
  std::vector<std::string> scheduling_warnings;
  set_current_thread_fifo(config_.sampler.publisher_priority, "publishing", scheduling_warnings);
  pin_current_thread(config_.sampler.publisher_cpu, "publishing", scheduling_warnings);
  for (const std::string& w : scheduling_warnings) spdlog::warn("{}", w);
  std::uint64_t window_records = 0;
  auto window_start = std::chrono::steady_clock::now();
  auto next_health = window_start;
  RateLimitedLog limited(config_.logging.rate_limit_per_s > 0 ? config_.logging.rate_limit_per_s : 1000000,
                         std::chrono::seconds(1));
  std::array<SensorState, fusion::kMaxSensors> last_state{};
  last_state.fill(SensorState::ok);
  // A sensor that did not come up was reported at start (with its errno): its first
  // record's "failed" is not news.
  for (int k = 0; k < reader_->sensor_count() && k < static_cast<int>(fusion::kMaxSensors); ++k) {
    if (reader_->init_result(k).error) last_state[static_cast<std::size_t>(k)] = SensorState::failed;
  }
  std::uint32_t last_resets = 0;
  SamplerEvents last_events{};
  int events_check = 0;
  CycleRecord record;
  std::vector<SensorHealthInfo> sensor_info;
  for (const SensorConfig& s : config_.board.sensors)
    sensor_info.push_back({s.name, static_cast<unsigned>(s.mux_channel), static_cast<unsigned>(s.address)});
  // paced: wake on the own timer when the next record is due, park on the doorbell only when
  // it is late (HandoffDoorbell, PublisherPacer). At most 100 ms either way: health and
  // stopping are looked after below.
  PublisherPacer pacer(1.0 / config_.fusion.rate_hz);
  Sampler::RecordQueue& records = sampler_->records();
  const auto has_records = [&records] { return records.size_approx() > 0; };
  while (!stopping_.load()) {
    sampler_->doorbell().await(has_records, pacer.has_due() ? pacer.due_s() : 0.0, 100);
    bool any = false;
    std::shared_ptr<CalibrationSession> session;
    {
      std::lock_guard<std::mutex> lock(session_mutex_);
      if (session_ && session_->state() == CalibrationSession::State::collecting) session = session_;
    }
    if (calibration_changed_.exchange(false)) publisher_->publish_calibration(calibration_info(), realtime_ns());
    while (records.try_pop(record)) {
      any = true;
      pacer.on_record(record.loop.handoff_s);
      // Wall time only ever reaches header stamps; on the simulated board a clock_step fault
      // steps it (read-only: the fault list does not change while running).
      const std::int64_t wall_step_ns =
          sim_board_ ? std::llround(sim_board_->wall_clock_offset_s() * 1e9) : std::int64_t{0};
      publisher_->publish_cycle(record, realtime_of(record.t_s, clock_) + wall_step_ns);
      if (session) session->feed(record);
      ++window_records;
      for (int k = 0; k < record.sensor_count; ++k) {
        const SensorState state = record.sensors[static_cast<std::size_t>(k)].state;
        if (state != last_state[static_cast<std::size_t>(k)]) {
          const auto level = state == SensorState::ok ? spdlog::level::info : spdlog::level::warn;
          const int error_number = record.sensors[static_cast<std::size_t>(k)].last_errno;
          const std::string cause =
              state == SensorState::ok || error_number == 0 ? std::string() : " (" + std::string(std::strerror(error_number)) + ")";
          limited.log("sensor " + config_.board.sensors[static_cast<std::size_t>(k)].name, level, "sensor {}: {} -> {}{}",
                      config_.board.sensors[static_cast<std::size_t>(k)].name,
                      to_string(last_state[static_cast<std::size_t>(k)]), to_string(state), cause);
          last_state[static_cast<std::size_t>(k)] = state;
        }
      }
      if (++events_check == 10) {  // ~10 Hz is often enough for these counters
        events_check = 0;
        const SamplerEvents events = sampler_->events();
        if (events.mux_resets != last_events.mux_resets)
          limited.log("mux reset", spdlog::level::warn, "multiplexer stopped answering: RESET pulsed ({} so far)",
                      events.mux_resets);
        if (events.mux_reset_failures != last_events.mux_reset_failures)
          limited.log("mux reset failure", spdlog::level::err,
                      "multiplexer stopped answering and cannot be reset (no RESET line or GPIO error)");
        last_events = events;
      }
      if (record.reset_counter != last_resets) {
        spdlog::info("filter output reset (reset counter {})", record.reset_counter);
        last_resets = record.reset_counter;
      }
      std::lock_guard<std::mutex> lock(mutex_);
      latest_ = record;
      have_latest_ = true;
      jitter_.add(record.loop.period_error_us);
      bus_time_us_ = record.loop.bus_time_us;
    }
    (void)any;
    const auto now = std::chrono::steady_clock::now();
    const double window_s = std::chrono::duration<double>(now - window_start).count();
    if (window_s >= 1.0) {
      std::lock_guard<std::mutex> lock(mutex_);
      measured_rate_hz_ = static_cast<double>(window_records) / window_s;
      window_records = 0;
      window_start = now;
      subscribers_ = publisher_->subscribers();
    }
    if (now >= next_health) {
      next_health = now + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                              std::chrono::duration<double>(health_period_s_.load(std::memory_order_relaxed)));
      HealthInfo info;
      CycleRecord latest;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (!have_latest_) continue;
        latest = latest_;
        info.rate_hz = measured_rate_hz_;
        info.period_jitter_p99_us = jitter_.quantile_us(0.99);
        info.period_jitter_max_us = jitter_.max_us();
        info.bus_time_per_cycle_us = bus_time_us_;
        info.calibration_state = calibration_state_;
        info.state = (latest.flags & imu_fusion_msg_ATTITUDE_DEGRADED) ? "degraded" : "running";
      }
      publisher_->publish_health(latest, info, sensor_info, realtime_ns());
    }
  }
}

nlohmann::json Service::reload() {
  std::lock_guard<std::mutex> reloading(reload_mutex_);
  systemd_.reloading();
  nlohmann::json reply{{"reloaded", false}, {"file", config_.source_path}};
  try {
    const Config reloaded = load_config(config_.source_path);
    std::vector<std::string> restart;
    const std::vector<std::string> live = reload_differences(config_, reloaded, &restart);
    for (const std::string& line : live) spdlog::info("reload: applied {}", line);
    for (const std::string& line : restart) spdlog::warn("reload: needs a restart, not applied: {}", line);
    // What is_live_reloadable() says is live, and only that (config_ is compared with the next
    // reload; the threads read the atomics).
    if (reloaded.logging.level != config_.logging.level) {
      spdlog::set_level(parse_log_level(to_string(reloaded.logging.level)));
      config_.logging.level = reloaded.logging.level;
    }
    config_.dds.health_period_s = reloaded.dds.health_period_s;
    health_period_s_.store(reloaded.dds.health_period_s, std::memory_order_relaxed);
    config_.storage.bias_save_period_s = reloaded.storage.bias_save_period_s;
    bias_save_period_s_.store(reloaded.storage.bias_save_period_s, std::memory_order_relaxed);
    if (live.empty() && restart.empty()) spdlog::info("reload: {} unchanged", config_.source_path);
    reply["reloaded"] = true;
    reply["applied"] = live;
    reply["needs_restart"] = restart;
  } catch (const ConfigError& e) {
    spdlog::error("reload refused, running configuration kept: {}", e.what());
    reply["error"] = e.what();
  }
  systemd_.status("running");
  if (systemd_.under_systemd()) systemd_.ready("reloaded");
  return reply;
}

CalibrationInfo Service::calibration_info() {
  std::lock_guard<std::mutex> lock(mutex_);
  CalibrationInfo info;
  info.source = calibration_state_ == "loaded" ? calibration_path_ : "identity (" + calibration_state_ + ")";
  for (std::size_t k = 0; k < config_.board.sensors.size(); ++k) {
    const fusion::SensorCalibration& c = in_force_[k];
    CalibrationInfo::Sensor s;
    s.name = config_.board.sensors[k].name;
    s.key = sensor_key(static_cast<int>(k));
    for (int i = 0; i < 3; ++i) {
      s.gyro_bias_radps[i] = c.gyro_bias_radps[i];
      s.accel_bias_mps2[i] = c.accel_bias_mps2[i];
      s.hard_iron_uT[i] = c.hard_iron_uT[i];
      for (int j = 0; j < 3; ++j) {
        s.accel_correction[3 * i + j] = c.accel_correction(i, j);
        s.soft_iron[3 * i + j] = c.soft_iron(i, j);
      }
    }
    const auto it = stored_.find(s.key);
    if (it != stored_.end()) s.mag_residual_uT = it->second.mag_residual_uT;
    info.sensors.push_back(std::move(s));
  }
  return info;
}

namespace {

double number_in(const nlohmann::json& request, const char* key, double fallback, double lo, double hi) {
  if (!request.contains(key)) return fallback;
  const nlohmann::json& v = request[key];
  if (!v.is_number() || !std::isfinite(v.get<double>()) || v.get<double>() < lo || v.get<double>() > hi)
    throw ControlFailure{"bad_request", std::string("'") + key + "' must be a number in [" + std::to_string(lo) +
                                            ", " + std::to_string(hi) + "]"};
  return v.get<double>();
}

}  // namespace

nlohmann::json Service::handle_calibrate(const nlohmann::json& request) {
  if (!request.contains("action") || !request["action"].is_string())
    throw ControlFailure{"bad_request", "'action' must be one of start, progress, cancel, result, apply"};
  const std::string action = request["action"].get<std::string>();
  std::shared_ptr<CalibrationSession> session;
  int id = 0;
  {
    std::lock_guard<std::mutex> lock(session_mutex_);
    session = session_;
    id = session_id_;
  }
  if (action == "start") {
    if (session && (session->state() == CalibrationSession::State::collecting ||
                    session->state() == CalibrationSession::State::fitting))
      throw ControlFailure{"busy", std::string("a ") + to_string(session->kind()) +
                                       " calibration is running; cancel it first (action cancel)"};
    const std::string kind_text = request.value("kind", std::string());
    const std::optional<CalibrationKind> kind = parse_calibration_kind(kind_text);
    if (!kind) throw ControlFailure{"bad_request", "'kind' must be gyro, accel or mag"};
    const int n = static_cast<int>(config_.board.sensors.size());
    std::vector<int> indices;
    if (!request.contains("sensor") || (request["sensor"].is_string() && request["sensor"] == "all")) {
      for (int k = 0; k < n; ++k) indices.push_back(k);
    } else if (request["sensor"].is_number_integer() && request["sensor"].get<int>() >= 0 &&
               request["sensor"].get<int>() < n) {
      indices.push_back(request["sensor"].get<int>());
    } else {
      throw ControlFailure{"bad_request", "'sensor' must be \"all\" or an index 0.." + std::to_string(n - 1)};
    }
    CalibrationSessionOptions options;
    options.kind = *kind;
    options.duration_s = number_in(request, "duration_s", default_calibration_duration_s(*kind), 1.0, 600.0);
    options.rate_hz = config_.fusion.rate_hz;
    options.start_s = clock_.now_s();
    {
      std::lock_guard<std::mutex> lock(mutex_);
      for (int k : indices)
        options.sensors.push_back({k, config_.board.sensors[static_cast<std::size_t>(k)].name,
                                   in_force_[static_cast<std::size_t>(k)]});
    }
    auto created = std::make_shared<CalibrationSession>(options);
    {
      std::lock_guard<std::mutex> lock(session_mutex_);
      session_ = created;
      id = ++session_id_;
    }
    if (session) session->wait_for_fit();  // the previous one, finished or cancelled
    nlohmann::json names = nlohmann::json::array();
    for (const auto& s : options.sensors) names.push_back(s.name);
    spdlog::info("calibration: {} calibration of {} started ({:.0f} s at most)", to_string(*kind),
                 indices.size() == static_cast<std::size_t>(n) ? std::string("all sensors") : names[0].get<std::string>(),
                 options.duration_s);
    return {{"session", id},
            {"kind", to_string(*kind)},
            {"sensors", names},
            {"duration_s", options.duration_s},
            {"instructions", calibration_instructions(*kind)}};
  }
  if (!session) throw ControlFailure{"failed", "no calibration has been started (action start)"};
  if (action == "progress") {
    session->poll(clock_.now_s());
    nlohmann::json p = session->progress(clock_.now_s());
    p["session"] = id;
    return p;
  }
  if (action == "cancel") {
    const bool was_running = session->state() == CalibrationSession::State::collecting ||
                             session->state() == CalibrationSession::State::fitting;
    session->cancel();
    if (was_running) spdlog::info("calibration: {} calibration cancelled; the old calibration stays", to_string(session->kind()));
    return {{"session", id}, {"cancelled", was_running}, {"state", "cancelled"}};
  }
  if (action == "result") {
    session->poll(clock_.now_s());
    nlohmann::json r = session->result_json();
    r["session"] = id;
    return r;
  }
  if (action == "apply") {
    nlohmann::json r = apply_calibration_session(*session);
    r["session"] = id;
    return r;
  }
  throw ControlFailure{"bad_request", "unknown action '" + action + "'; use start, progress, cancel, result, apply"};
}

nlohmann::json Service::apply_calibration_session(CalibrationSession& session) {
  if (session.state() != CalibrationSession::State::done)
    throw ControlFailure{"failed", "the calibration has not finished (state " + session.progress(clock_.now_s())["state"].get<std::string>() +
                                       "); wait for state done"};
  if (session.applied()) throw ControlFailure{"failed", "this calibration has already been applied"};
  const std::vector<CalibrationSession::SensorOutcome> outcomes = session.outcomes();
  std::lock_guard<std::mutex> store_lock(store_mutex_);
  std::map<std::string, StoredCalibration> entries;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    entries = stored_;
  }
  nlohmann::json applied = nlohmann::json::array(), skipped = nlohmann::json::array();
  for (const auto& o : outcomes) {
    if (!o.ok) {
      skipped.push_back({{"name", o.name}, {"error", o.message}});
      continue;
    }
    const std::string key = sensor_key(o.index);
    StoredCalibration& e = entries[key];
    e.key = key;
    e.name = o.name;
    e.updated_utc.clear();  // stamped now by the store
    e.calibration = o.calibration;
    switch (session.kind()) {
      case CalibrationKind::gyro: e.has_gyro = true; break;
      case CalibrationKind::accel:
        e.has_accel = true;
        e.accel_residual_mps2 = o.accel_residual_mps2;
        break;
      case CalibrationKind::mag:
        e.has_mag = true;
        e.mag_residual_uT = o.mag_residual_uT;
        e.mag_coverage = o.mag_coverage;
        break;
    }
    applied.push_back(o.name);
  }
  if (applied.empty()) throw ControlFailure{"failed", "no sensor's fit succeeded; nothing applied (see action result)"};
  // Persist first: a calibration in force that the next start would not load is worse than
  // one refused now.
  std::error_code ec;
  std::filesystem::create_directories(config_.storage.state_directory, ec);
  const std::string error = save_calibration_store(calibration_path_, entries);
  if (!error.empty()) throw ControlFailure{"failed", "cannot save " + calibration_path_ + ": " + error + "; nothing applied"};
  for (const auto& o : outcomes) {
    if (!o.ok) continue;
    SamplerCommand command;
    command.kind = SamplerCommand::Kind::set_calibration;
    command.sensor = o.index;
    command.calibration = o.calibration;
    bool posted = false;
    for (int attempt = 0; attempt < 500 && !(posted = sampler_->post(command)); ++attempt)
      std::this_thread::sleep_for(std::chrono::milliseconds(2));  // the sampler drains 16 per cycle
    if (!posted) throw ControlFailure{"failed", "sampler command queue stays full; saved but not yet in force"};
  }
  if (session.kind() == CalibrationKind::gyro) {
    // The filter's common-mode bias was learned on top of the old biases: start it afresh so
    // the correction is not counted twice (the output's reset counter increments).
    SamplerCommand reset;
    reset.kind = SamplerCommand::Kind::reset_filter;
    for (int attempt = 0; attempt < 500 && !sampler_->post(reset); ++attempt)
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stored_ = entries;
    for (const auto& o : outcomes) {
      if (!o.ok) continue;
      in_force_[static_cast<std::size_t>(o.index)] = o.calibration;
      if (session.kind() == CalibrationKind::gyro) gyro_calibrated_at_[o.index] = std::chrono::steady_clock::now();
    }
    calibration_state_ = "loaded";
    calibration_.state = CalibrationFileState::loaded;
  }
  session.mark_applied();
  calibration_changed_ = true;
  spdlog::info("calibration: {} calibration applied to {} and saved to {}", to_string(session.kind()), applied.dump(),
               calibration_path_);
  return {{"applied", applied}, {"skipped", skipped}, {"file", calibration_path_}};
}

nlohmann::json Service::handle_sim_motion(const nlohmann::json& request) {
  if (!physics_ || !sim_board_)
    throw ControlFailure{"failed", "sim_motion is only available on a simulated board (board.kind: simulated)"};
  const std::string motion = request.value("motion", std::string());
  const double now = sim_board_->sim_time_s() + 0.02;  // a little ahead of the sampling thread
  auto switch_to = [&](const hal::sim::MotionParams& params, double at_s) {
    const std::optional<double> t = physics_->set_motion(params, at_s);
    if (!t) throw ControlFailure{"failed", "the simulated trajectory holds no more motion changes; restart the daemon"};
    return *t;
  };
  hal::sim::MotionParams params;
  params.ramp_s = number_in(request, "ramp_s", 0.5, 0.0, 60.0);
  if (motion == "rest") {
    params.kind = hal::sim::MotionKind::rest;
    switch_to(params, now);
    return {{"motion", "rest"}};
  }
  if (motion == "tumble") {
    params.kind = hal::sim::MotionKind::tumble;
    params.tumble_period_s = number_in(request, "tumble_period_s", 60.0, 5.0, 3600.0);
    switch_to(params, now);
    return {{"motion", "tumble"}, {"tumble_period_s", params.tumble_period_s}};
  }
  if (motion == "rotation") {
    params.kind = hal::sim::MotionKind::rotation;
    params.max_rate_dps = number_in(request, "max_rate_dps", 45.0, 0.0, 2000.0);
    switch_to(params, now);
    return {{"motion", "rotation"}, {"max_rate_dps", params.max_rate_dps}};
  }
  if (motion == "faces") {
    const double hold_s = number_in(request, "hold_s", 2.5, 1.5, 60.0);
    const std::optional<double> duration = schedule_faces_tour(*physics_, now, hold_s);
    if (!duration) throw ControlFailure{"failed", "the simulated trajectory holds no more motion changes; restart the daemon"};
    return {{"motion", "faces"}, {"duration_s", *duration}, {"hold_s", hold_s}};
  }
  throw ControlFailure{"bad_request", "'motion' must be rest, tumble, rotation or faces"};
}

void Service::save_learned_biases(const char* why) {
  // The estimator's per-sensor biases include relative biases learned against the previous
  // calibration; they need this long to settle on top of an operator's fresh gyro fit.
  constexpr auto kRelearnAfterCalibration = std::chrono::minutes(10);
  std::lock_guard<std::mutex> store_lock(store_mutex_);
  std::map<std::string, StoredCalibration> entries;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!have_latest_ || !latest_.initialised) return;
    entries = stored_;
    for (std::size_t k = 0; k < config_.board.sensors.size(); ++k) {
      const SensorCycleData& d = latest_.sensors[k];
      if (d.state != SensorState::ok && d.state != SensorState::suspect) continue;
      const auto calibrated = gyro_calibrated_at_.find(static_cast<int>(k));
      if (calibrated != gyro_calibrated_at_.end() &&
          std::chrono::steady_clock::now() - calibrated->second < kRelearnAfterCalibration)
        continue;
      StoredCalibration& e = entries[sensor_key(static_cast<int>(k))];
      e.key = sensor_key(static_cast<int>(k));
      e.name = config_.board.sensors[k].name;
      e.updated_utc.clear();
      e.calibration.gyro_bias_radps = fusion::Vec3(d.gyro_bias_radps[0], d.gyro_bias_radps[1], d.gyro_bias_radps[2]);
      e.has_gyro = true;
    }
  }
  std::error_code ec;
  std::filesystem::create_directories(config_.storage.state_directory, ec);
  const std::string error = save_calibration_store(calibration_path_, entries);
  if (error.empty()) {
    spdlog::info("calibration: learned gyro biases saved to {} ({})", calibration_path_, why);
    std::lock_guard<std::mutex> lock(mutex_);
    stored_ = entries;
  } else {
    spdlog::error("calibration: cannot save ({}): {}; carrying on with what is in memory", why, error);
  }
}

int Service::run() {
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);  // inherited by every thread started below

  RealtimeOutcome memory;
  lock_process_memory({config_.sampler.realtime_priority, config_.sampler.lock_memory, config_.sampler.cpu}, memory);
  for (const std::string& w : memory.warnings) spdlog::warn("{}", w);
  control_->start();
  sampler_->start();
  publisher_thread_ = std::thread([this] { publisher_main(); });

  // READY only once the loop runs and DDS is up.
  for (int i = 0; i < 200 && sampler_->progress() < 2; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  for (const std::string& w : sampler_->realtime_outcome().warnings) spdlog::warn("{}", w);
  const auto status_line = [this] {
    std::lock_guard<std::mutex> lock(mutex_);
    int ok = 0;
    for (std::size_t k = 0; k < config_.board.sensors.size(); ++k)
      ok += (latest_.sensors[k].state == SensorState::ok) ? 1 : 0;
    char text[160];
    std::snprintf(text, sizeof text, "%.1f Hz, %d/%zu sensors ok, %s", measured_rate_hz_, ok,
                  config_.board.sensors.size(), latest_.initialised ? "attitude valid" : "initialising");
    return std::string(text);
  };
  spdlog::info("imu-fusiond {} running: {} board, {} sensors, {:.0f} Hz, DDS domain {}, control {}", IMU_VERSION,
               to_string(config_.board.kind), config_.board.sensors.size(), config_.fusion.rate_hz,
               config_.dds.domain_id, config_.control.socket_path);
  systemd_.ready(status_line());

  std::uint64_t last_progress = sampler_->progress();
  auto last_status = std::chrono::steady_clock::now();
  auto last_bias_save = last_status;
  const double watchdog_s = systemd_.watchdog_interval_s();
  int exit_code = 0;
  for (;;) {
    const timespec wait{0, 100'000'000};
    siginfo_t info{};
    const int sig = sigtimedwait(&signals, &info, &wait);
    if (sig == SIGTERM || sig == SIGINT) {
      spdlog::info("{}: stopping", sig == SIGTERM ? "SIGTERM" : "SIGINT");
      break;
    }
    if (sig == SIGHUP) reload();
    {
      std::lock_guard<std::mutex> lock(session_mutex_);
      if (session_) session_->poll(clock_.now_s());
    }
    // The watchdog is fed only while the sampling loop makes progress.
    const std::uint64_t progress = sampler_->progress();
    if (progress != last_progress && watchdog_s > 0) systemd_.watchdog();
    last_progress = progress;
    const auto now = std::chrono::steady_clock::now();
    if (now - last_status >= std::chrono::seconds(5)) {
      systemd_.status(status_line());
      last_status = now;
    }
    const double bias_save_period_s = bias_save_period_s_.load(std::memory_order_relaxed);
    if (bias_save_period_s > 0 && now - last_bias_save >= std::chrono::duration<double>(bias_save_period_s)) {
      save_learned_biases("periodic");
      last_bias_save = now;
    }
  }
  systemd_.stopping();
  control_->stop();
  sampler_->stop();
  stopping_ = true;
  sampler_->doorbell().ring();  // a parked publisher sees stopping_ now, not at its timeout
  if (publisher_thread_.joinable()) publisher_thread_.join();
  save_learned_biases("stop");
  return exit_code;
}

}  // namespace imu::daemon
