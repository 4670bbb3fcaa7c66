// The config's types, defaults and derived values. Reading is in config_reader.cpp, the checks
// in config_rules.cpp, writing in config_writers.cpp, comparing in config_compare.cpp; the keys
// themselves (one description for all of them) in config_schema.hpp.
#include "daemon/config.hpp"

#include <unistd.h>

#include <filesystem>
#include <utility>

#include "daemon/config_values.hpp"
#include "daemon/sim_config.hpp"
#include "fusion/rotation.hpp"

namespace imu::daemon {

using namespace config_detail;

namespace {

std::string format_error(const std::string& file, int line, int column, const std::string& key_path,
                         const std::string& detail) {
  std::string s = file.empty() ? std::string("<config>") : file;
  if (line > 0) {
    s += ':';  // (appended piecewise: GCC 12 -Wrestrict false positive on ":" + to_string)
    s += std::to_string(line);
    if (column > 0) {
      s += ':';
      s += std::to_string(column);
    }
  }
  s += ": ";
  if (!key_path.empty()) s += key_path + ": ";
  s += detail;
  return s;
}

}  // namespace

ConfigError::ConfigError(std::string file, int line, int column, std::string key_path, std::string detail)
    : std::runtime_error(format_error(file, line, column, key_path, detail)),
      file_(std::move(file)),
      line_(line),
      column_(column),
      key_path_(std::move(key_path)),
      detail_(std::move(detail)) {}

const std::vector<std::string>& control_command_names() {
  static const std::vector<std::string> names{"calibrate", "reload", "reset_filter", "sim_motion", "status", "version"};
  return names;
}

SensorConfig default_sensor(int index) {
  SensorConfig s;
  s.name = "imu" + std::to_string(index);
  if (index >= 0 && index < static_cast<int>(kDefaultMuxChannels.size()))
    s.mux_channel = kDefaultMuxChannels[static_cast<std::size_t>(index)];
  return s;
}

Config default_config() {
  Config c;
  c.source_path = "<defaults>";
  const std::array<std::array<double, 3>, 4> positions{
      {{0.0, 0.0, 0.0}, {0.0254, 0.0, 0.0}, {0.0, 0.03556, 0.0}, {0.0254, 0.03556, 0.0}}};
  for (std::size_t i = 0; i < positions.size(); ++i) {
    SensorConfig s = default_sensor(static_cast<int>(i));
    s.position_m = positions[i];
    c.board.sensors.push_back(s);
  }
  c.sim.params() = simulation_params(c);
  return c;
}

fusion::Mat3 R_board_from_sensor(const SensorConfig& sensor) {
  return fusion::rotation_from_yaw_pitch_roll(fusion::deg_to_rad(sensor.rotation_deg[0]),
                                              fusion::deg_to_rad(sensor.rotation_deg[1]),
                                              fusion::deg_to_rad(sensor.rotation_deg[2]));
}

fusion::Vec3 position_m(const SensorConfig& sensor) {
  return {sensor.position_m[0], sensor.position_m[1], sensor.position_m[2]};
}

std::string calibration_path(const StorageConfig& storage) {
  return (std::filesystem::path(storage.state_directory) / storage.calibration_file).string();
}

hal::BusModel bus_model(const BoardConfig& board) {
  return {static_cast<double>(board.bus_speed_hz), board.bus_speed_ratio, board.bus_transfer_overhead_us * 1e-6};
}

bool paces_the_loop(const Config& config, std::size_t k) {
  return config.sampler.data_ready_mode && static_cast<std::size_t>(config.board.data_ready_gpio.sensor) == k;
}

bool reads_int_status(const Config& config, std::size_t k) {
  // On a shared line another chip's interrupt would be an edge of its own.
  return paces_the_loop(config, k) || (config.sampler.data_ready_mode && !config.board.data_ready_gpio.shared);
}

hal::CycleShape cycle_shape(const Config& config) {
  const BoardConfig& board = config.board;
  const int n = static_cast<int>(board.sensors.size());
  hal::CycleShape shape = hal::board_cycle_shape(n, false, board.mux.enabled);
  for (std::size_t k = 0; k < board.sensors.size(); ++k) {
    shape.magnetometers += board.sensors[k].magnetometer ? 1 : 0;
    shape.int_status_reads += reads_int_status(config, k) ? 1 : 0;
  }
  return shape;
}

hal::CycleBudget bus_cycle_budget(const Config& config) {
  return hal::cycle_budget(cycle_shape(config), bus_model(config.board), config.fusion.rate_hz, kBusMaxUtilisation);
}

std::string socket_path_for(const std::string& configured, bool as_root, const char* xdg_runtime_dir) {
  namespace fs = std::filesystem;
  const fs::path socket(configured);
  const fs::path dir = socket.parent_path();
  std::error_code ec;
  if (dir.empty() || fs::exists(dir, ec) || as_root) return configured;
  // A directory this process may create itself (its parent is writable) stays where it is.
  const fs::path parent = dir.parent_path().empty() ? fs::path(".") : dir.parent_path();
  if (::access(parent.c_str(), W_OK | X_OK) == 0) return configured;
  if (xdg_runtime_dir == nullptr || *xdg_runtime_dir == '\0') return configured;
  return (fs::path(xdg_runtime_dir) / "imu-fusion" / socket.filename()).string();
}

const char* to_string(BoardKind kind) { return name_of(kind, kBoardKinds); }
const char* to_string(LogLevel level) { return name_of(level, kLogLevels); }
const char* world_frame_name(fusion::WorldFrame frame) { return name_of(frame, kWorldFrames); }
const char* motion_model_name(MotionModel model) { return name_of(model, kMotionModels); }

}  // namespace imu::daemon
