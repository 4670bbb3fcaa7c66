#include "daemon/calibration_manager.hpp"

#include <filesystem>
#include <thread>

#include "daemon/logging.hpp"

namespace imu::daemon {
namespace {

bool running(const CalibrationSession& session) {
  return session.state() == CalibrationSession::State::collecting ||
         session.state() == CalibrationSession::State::fitting;
}

// Posts to the sampler's mailbox, retrying while it is full (it drains 16 per cycle).
bool post_patiently(Sampler& sampler, const SamplerCommand& command) {
  bool posted = false;
  for (int attempt = 0; attempt < 500 && !(posted = sampler.post(command)); ++attempt)
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  return posted;
}

}  // namespace

CalibrationManager::CalibrationManager(const Config& config, const hal::Clock& clock)
    : config_(config), clock_(clock), path_(calibration_path(config.storage)) {}

CalibrationManager::~CalibrationManager() = default;

std::string CalibrationManager::sensor_key(int k) const {
  const SensorConfig& s = config_.board.sensors[static_cast<std::size_t>(k)];
  const std::string bus = config_.board.kind == BoardKind::simulated ? "sim" : config_.board.i2c_device;
  return calibration_key(bus, config_.board.mux.enabled, config_.board.mux.address, s.mux_channel, s.address);
}

void CalibrationManager::load(fusion::BoardEstimator& estimator) {
  std::lock_guard<std::mutex> lock(mutex_);
  loaded_ = load_calibration_store(path_);
  state_ = to_string(loaded_.state);
  if (loaded_.state == CalibrationFileState::loaded) {
    spdlog::info("calibration: {} ({} entries)", path_, loaded_.entries.size());
  } else if (loaded_.state == CalibrationFileState::missing) {
    spdlog::info("calibration: {}", loaded_.message);
  } else {
    spdlog::warn("calibration: {}", loaded_.message);
  }
  stored_ = loaded_.entries;
  int applied = 0;
  for (int k = 0; k < static_cast<int>(config_.board.sensors.size()); ++k) {
    const auto it = stored_.find(sensor_key(k));
    if (it == stored_.end()) continue;
    estimator.set_calibration(k, it->second.calibration);
    in_force_[static_cast<std::size_t>(k)] = it->second.calibration;
    ++applied;
  }
  if (loaded_.state == CalibrationFileState::loaded && applied == 0 && !stored_.empty()) {
    state_ = "mismatched";
    spdlog::warn("calibration: {} holds no entry for this board's sensors (keys like {}); identity used", path_,
                 sensor_key(0));
  }
}

std::shared_ptr<CalibrationSession> CalibrationManager::collecting_session() {
  std::lock_guard<std::mutex> lock(session_mutex_);
  if (session_ && session_->state() == CalibrationSession::State::collecting) return session_;
  return nullptr;
}

void CalibrationManager::poll_session() {
  std::lock_guard<std::mutex> lock(session_mutex_);
  if (session_) session_->poll(clock_.now_s());
}

nlohmann::json CalibrationManager::handle(const CalibrateRequest& request) {
  std::shared_ptr<CalibrationSession> session;
  int id = 0;
  {
    std::lock_guard<std::mutex> lock(session_mutex_);
    session = session_;
    id = session_id_;
  }
  if (request.action == "start") return start(request, session);
  if (!session) throw ControlFailure{"failed", "no calibration has been started (action start)"};
  if (request.action == "progress") {
    session->poll(clock_.now_s());
    CalibrateProgressReply p = session->progress_report(clock_.now_s());
    p.session = id;
    return p;
  }
  if (request.action == "cancel") {
    const bool was_running = running(*session);
    session->cancel();
    if (was_running)
      spdlog::info("calibration: {} calibration cancelled; the old calibration stays", to_string(session->kind()));
    return CalibrateCancelReply{id, was_running, "cancelled"};
  }
  if (request.action == "result") {
    session->poll(clock_.now_s());
    CalibrateResultReply r = session->result();
    r.session = id;
    return r;
  }
  if (request.action == "apply") {
    CalibrateApplyReply r = apply(*session);
    r.session = id;
    return r;
  }
  throw ControlFailure{"bad_request",
                       "unknown action '" + request.action + "'; use start, progress, cancel, result, apply"};
}

nlohmann::json CalibrationManager::start(const CalibrateRequest& request,
                                         const std::shared_ptr<CalibrationSession>& previous) {
  if (previous && running(*previous))
    throw ControlFailure{"busy", std::string("a ") + to_string(previous->kind()) +
                                     " calibration is running; cancel it first (action cancel)"};
  const std::optional<CalibrationKind> kind = parse_calibration_kind(request.kind);
  if (!kind) throw ControlFailure{"bad_request", "'kind' must be gyro, accel or mag"};
  const int n = static_cast<int>(config_.board.sensors.size());
  std::vector<int> indices;
  if (request.all_sensors) {
    for (int k = 0; k < n; ++k) indices.push_back(k);
  } else if (request.sensor >= 0 && request.sensor < n) {
    indices.push_back(request.sensor);
  } else {
    throw ControlFailure{"bad_request", "'sensor' must be \"all\" or an index 0.." + std::to_string(n - 1)};
  }
  CalibrationSessionOptions options;
  options.kind = *kind;
  options.duration_s =
      request_number_in(request.duration_s, "duration_s", default_calibration_duration_s(*kind), 1.0, 600.0);
  options.rate_hz = config_.fusion.rate_hz;
  options.start_s = clock_.now_s();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (int k : indices)
      options.sensors.push_back(
          {k, config_.board.sensors[static_cast<std::size_t>(k)].name, in_force_[static_cast<std::size_t>(k)]});
  }
  auto created = std::make_shared<CalibrationSession>(options);
  CalibrateStartReply reply;
  {
    std::lock_guard<std::mutex> lock(session_mutex_);
    session_ = created;
    reply.session = ++session_id_;
  }
  if (previous) previous->wait_for_fit();  // finished or cancelled
  for (const auto& s : options.sensors) reply.sensors.push_back(s.name);
  spdlog::info("calibration: {} calibration of {} started ({:.0f} s at most)", to_string(*kind),
               indices.size() == static_cast<std::size_t>(n) ? std::string("all sensors") : reply.sensors[0],
               options.duration_s);
  reply.kind = to_string(*kind);
  reply.duration_s = options.duration_s;
  reply.instructions = calibration_instructions(*kind);
  return reply;
}

std::map<std::string, StoredCalibration> CalibrationManager::entries_with(
    const CalibrationSession& session, const std::vector<CalibrationSession::SensorOutcome>& outcomes,
    CalibrateApplyReply& reply) {
  std::map<std::string, StoredCalibration> entries;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    entries = stored_;
  }
  for (const auto& o : outcomes) {
    if (!o.ok) {
      reply.skipped.push_back(CalibrateSkipped{o.name, o.message});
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
    reply.applied.push_back(o.name);
  }
  return entries;
}

void CalibrationManager::hand_to_sampler(const CalibrationSession& session,
                                         const std::vector<CalibrationSession::SensorOutcome>& outcomes) {
  for (const auto& o : outcomes) {
    if (!o.ok) continue;
    SamplerCommand command;
    command.kind = SamplerCommand::Kind::set_calibration;
    command.sensor = o.index;
    command.calibration = o.calibration;
    if (!post_patiently(*sampler_, command))
      throw ControlFailure{"failed", "sampler command queue stays full; saved but not yet in force"};
  }
  if (session.kind() == CalibrationKind::gyro) {
    // The filter's common-mode bias was learned on top of the old biases: start it afresh so
    // the correction is not counted twice (the output's reset counter increments).
    SamplerCommand reset;
    reset.kind = SamplerCommand::Kind::reset_filter;
    post_patiently(*sampler_, reset);
  }
}

CalibrateApplyReply CalibrationManager::apply(CalibrationSession& session) {
  if (session.state() != CalibrationSession::State::done)
    throw ControlFailure{"failed", "the calibration has not finished (state " +
                                       session.progress_report(clock_.now_s()).state + "); wait for state done"};
  if (session.applied()) throw ControlFailure{"failed", "this calibration has already been applied"};
  const std::vector<CalibrationSession::SensorOutcome> outcomes = session.outcomes();
  std::lock_guard<std::mutex> store_lock(store_mutex_);
  CalibrateApplyReply reply;
  const std::map<std::string, StoredCalibration> entries = entries_with(session, outcomes, reply);
  if (reply.applied.empty())
    throw ControlFailure{"failed", "no sensor's fit succeeded; nothing applied (see action result)"};
  // Persist first: a calibration in force that the next start would not load is worse than
  // one refused now.
  std::error_code ec;
  std::filesystem::create_directories(config_.storage.state_directory, ec);
  const std::string error = save_calibration_store(path_, entries);
  if (!error.empty()) throw ControlFailure{"failed", "cannot save " + path_ + ": " + error + "; nothing applied"};
  hand_to_sampler(session, outcomes);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stored_ = entries;
    for (const auto& o : outcomes) {
      if (!o.ok) continue;
      in_force_[static_cast<std::size_t>(o.index)] = o.calibration;
      if (session.kind() == CalibrationKind::gyro) gyro_calibrated_at_[o.index] = std::chrono::steady_clock::now();
    }
    state_ = "loaded";
    loaded_.state = CalibrationFileState::loaded;
  }
  session.mark_applied();
  changed_ = true;
  spdlog::info("calibration: {} calibration applied to {} and saved to {}", to_string(session.kind()),
               nlohmann::json(reply.applied).dump(), path_);
  reply.file = path_;
  return reply;
}

void CalibrationManager::save_learned_biases(const char* why, const CycleRecord& latest) {
  // The estimator's per-sensor biases include relative biases learned against the previous
  // calibration; they need this long to settle on top of an operator's fresh gyro fit.
  constexpr auto kRelearnAfterCalibration = std::chrono::minutes(10);
  std::lock_guard<std::mutex> store_lock(store_mutex_);
  std::map<std::string, StoredCalibration> entries;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    entries = stored_;
    for (std::size_t k = 0; k < config_.board.sensors.size(); ++k) {
      const SensorCycleData& d = latest.sensors[k];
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
  const std::string error = save_calibration_store(path_, entries);
  if (error.empty()) {
    spdlog::info("calibration: learned gyro biases saved to {} ({})", path_, why);
    std::lock_guard<std::mutex> lock(mutex_);
    stored_ = entries;
  } else {
    spdlog::error("calibration: cannot save ({}): {}; carrying on with what is in memory", why, error);
  }
}

CalibrationInfo CalibrationManager::calibration_info() {
  std::lock_guard<std::mutex> lock(mutex_);
  CalibrationInfo info;
  info.source = state_ == "loaded" ? path_ : "identity (" + state_ + ")";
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

StatusReport::Calibration CalibrationManager::status() {
  std::lock_guard<std::mutex> lock(mutex_);
  StatusReport::Calibration c;
  c.state = state_;
  c.ok = state_ == "loaded" || state_ == "missing";
  c.message = loaded_.state == CalibrationFileState::loaded ? "" : loaded_.message;
  c.file = path_;
  return c;
}

std::vector<std::string> CalibrationManager::sensor_summaries() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::string> out;
  for (std::size_t k = 0; k < config_.board.sensors.size(); ++k) {
    const auto it = stored_.find(sensor_key(static_cast<int>(k)));
    std::string text = "identity";
    if (it != stored_.end()) {
      text = it->second.updated_utc;
      if (it->second.has_mag) text += " mag " + std::to_string(it->second.mag_residual_uT).substr(0, 4) + " uT";
    }
    out.push_back(std::move(text));
  }
  return out;
}

std::string CalibrationManager::state() {
  std::lock_guard<std::mutex> lock(mutex_);
  return state_;
}

}  // namespace imu::daemon
