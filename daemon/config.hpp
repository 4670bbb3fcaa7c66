// The service configuration: one YAML file parsed once, here, into typed structs; every other
// module receives the struct it needs, never a YAML node. Every key has a default suited to an
// MPU-9250 board except board.sensors[].name, so the contract's minimal config (sensors with
// name/position/rotation, fusion rate and world frame) is complete.
//
// A bad file is refused with a ConfigError whose what() reads
//   FILE:LINE:COLUMN: key.path: what is wrong; what is allowed
// (LINE/COLUMN 1-based; COLUMN omitted where unknown). The daemon maps it to exit kExitConfig
// (daemon/exit_status.hpp).
// The key reference (every key, unit, default, allowed values) is config/README.md, and
// default_config_yaml() prints the same as a commented file.
#pragma once

#include <array>
#include <cstdint>
#include <iosfwd>
#include <map>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "fusion/types.hpp"
#include "fusion/world_frame.hpp"
#include "hal/bus_timing.hpp"

namespace imu::hal::sim {
struct SimulationParams;  // hal/sim/simulation_params.hpp, brought in by daemon/sim_config.hpp
}  // namespace imu::hal::sim

namespace imu::daemon {

namespace config_detail {
struct KeyLocations;  // daemon/config_values.hpp
}  // namespace config_detail

// ---- Errors -----------------------------------------------------------------------------------

class ConfigError : public std::runtime_error {
 public:
  // line/column are 1-based; 0 = unknown. key_path is e.g. "board.sensors[2].position_m"
  // ("" when the error is not about one key, e.g. a syntax error).
  ConfigError(std::string file, int line, int column, std::string key_path, std::string detail);

  const std::string& file() const { return file_; }
  int line() const { return line_; }
  int column() const { return column_; }
  const std::string& key_path() const { return key_path_; }
  const std::string& detail() const { return detail_; }  // the message after the key path

 private:
  std::string file_;
  int line_;
  int column_;
  std::string key_path_;
  std::string detail_;
};

// ---- board ------------------------------------------------------------------------------------

enum class BoardKind { simulated, linux_i2c };

// A GPIO line through the character device (libgpiod). line -1: not connected.
struct GpioLineConfig {
  std::string chip = "gpiochip0";  // name in /dev, or a full path
  int line = -1;                   // offset on the chip; -1 = none
};

// The data-ready line (docs/design/data-ready.md): the INT pin of one sensor, the reference
// that paces the loop, on its own GPIO line (shared: every sensor's INT pin on it, which
// needs open-drain, active-low and a pull-up; only the reference's interrupt is enabled).
enum class IntDrive { push_pull, open_drain };
enum class IntPolarity { active_high, active_low };
struct DataReadyGpioConfig : GpioLineConfig {
  int sensor = 0;  // board.sensors index of the reference
  IntDrive drive = IntDrive::push_pull;
  IntPolarity polarity = IntPolarity::active_high;  // active_low: falling edges
  bool shared = false;
};

// TCA9548A multiplexer in front of the sensors.
struct MuxConfig {
  bool enabled = true;        // false: all sensors on the bus directly (then addresses must differ)
  int address = 0x70;         // 0x70..0x77 (A0..A2 straps)
  GpioLineConfig reset_gpio;  // active-low RESET of the mux; -1 = not wired
};

// Per-sensor replacement of the fusion's datasheet noise figures (e.g. from `imuctl allan`);
// unset = use the fusion.* value.
struct SensorNoiseOverrides {
  std::optional<double> gyro_noise_density_dps_rthz;
  std::optional<double> accel_noise_density_ug_rthz;
  std::optional<double> mag_noise_uT;
};

// How old a sample is at its timestamp, in seconds; unset = implied (see resolved_timing() in
// daemon/pipeline_params.hpp: the chip's DLPF group delay, the magnetometer's read age).
struct TimingConfig {
  std::optional<double> gyro_delay_s;   // the gyroscope's (its DLPF group delay)
  std::optional<double> accel_delay_s;  // the accelerometer's (its A_DLPF group delay)
  std::optional<double> mag_age_s;      // the magnetometer's when it is read
};

struct SensorConfig {
  std::string name;                             // required, unique
  std::array<double, 3> position_m{0, 0, 0};    // board frame
  std::array<double, 3> rotation_deg{0, 0, 0};  // [yaw, pitch, roll], R = Rz·Ry·Rx
  int mux_channel = 2;                          // 0..7; default by index, see default_sensor()
  int address = 0x68;                           // 0x68 (AD0 low) or 0x69
  bool magnetometer = true;                     // read the AK8963
  int gyro_range_dps = 2000;                    // 250 | 500 | 1000 | 2000
  int accel_range_g = 8;                        // 2 | 4 | 8 | 16
  int dlpf_hz = 41;                             // 5 | 10 | 20 | 41 | 92 | 184 | 250
  SensorNoiseOverrides noise;
  TimingConfig timing;  // this sensor's, replacing board.timing
};

struct BoardConfig {
  BoardKind kind = BoardKind::linux_i2c;
  std::string i2c_device = "/dev/i2c-1";
  int bus_speed_hz = 400000;                // 100000 | 400000
  double bus_speed_ratio = 0.625;           // the SCL the adapter produces / bus_speed_hz
  double bus_transfer_overhead_us = 100.0;  // fixed cost of one transfer beyond its wire time
  int i2c_timeout_ms = 0;                   // the adapter's per-transfer timeout; 0 = from fusion.rate_hz
  MuxConfig mux;
  DataReadyGpioConfig data_ready_gpio;  // the reference sensor's INT; line -1 = none
  TimingConfig timing;                  // every sensor's, unless its own says otherwise
  std::vector<SensorConfig> sensors;    // 1..8, sensor k = k-th entry
};

// ---- fusion -----------------------------------------------------------------------------------

struct MagneticRejectionConfig {
  bool enabled = true;
  double norm_tolerance_percent = 6.0;  // |m| may differ this much from the learned field norm
  double dip_tolerance_deg = 10.0;      // the dip angle may differ this much from the learned one
  double min_undisturbed_time_s = 0.5;  // the field must look clean this long before it is used again
  double max_rejection_time_s = 20.0;   // a new field steady this long is accepted as the reference
  double offset_window_s = 10.0;        // memory of the fit for an offset fixed to the board; 0: off
};

struct AccelRejectionConfig {
  bool enabled = true;
  double norm_tolerance_mps2 = 3.0;    // | |a| - g | above this (low-passed): the accelerometer is not gravity now
  double max_rejection_time_s = 10.0;  // refused this long: the tilt is relearned from it (it would drift)
};

struct RestDetectionConfig {
  bool enabled = true;
  double gyro_threshold_dps = 2.0;    // |w| below this (after bias removal) ...
  double accel_threshold_mps2 = 0.5;  // ... and a deviating this little from its mean ...
  double min_duration_s = 1.5;        // ... for this long = at rest (gyro bias observable directly)
};

struct FaultDetectionConfig {
  bool enabled = true;
  double gyro_tolerance_dps = 3.0;    // a sensor this far from the consensus is excluded
  double accel_tolerance_mps2 = 1.0;  // after lever-arm correction
  double mag_tolerance_uT = 15.0;
  int stuck_sample_count = 10;   // this many bit-identical gyro+accel samples = stuck
  int error_limit = 3;           // consecutive failed transfers before a sensor is failed
  int frozen_read_limit = 4;     // identical 14-byte bursts in a row = frozen registers
  double retry_period_s = 1.0;   // first re-initialisation of a failed sensor
  double retry_max_s = 30.0;     // the doubling back-off stops here
  double retry_stable_s = 10.0;  // back this long = not flapping: back-off starts over
  double recovery_time_s = 1.0;  // consistent this long before an excluded sensor is fused again
};

// What the filter may assume about the board's linear motion (fusion::AttitudeEkfParams).
enum class MotionModel {
  free,     // nothing: it may drive away (the low-passed accelerometer direction)
  bounded,  // its horizontal velocity and position stay near zero (hand-held, gimbal, mast)
  // both run; the output follows bounded while the motion is sway, free once it travels
  // (fusion::MotionSwitchingEkf)
  automatic,
};

struct FusionConfig {
  double rate_hz = 100.0;  // 50..1000; fractional rates allowed (replay)
  fusion::WorldFrame world_frame = fusion::WorldFrame::enu;
  bool use_magnetometer = true;  // false: 6-axis, heading drifts freely
  MotionModel motion_model = MotionModel::automatic;
  double bounded_velocity_sigma_mps = 0.5;        // motion_model bounded/auto: 1 sigma of the velocity
  double bounded_position_sigma_m = 0.5;          // motion_model bounded/auto: 1 sigma of the position
  double travel_sigma = 3.0;                      // motion_model auto: beyond this many sigma it is travel
  double travel_hold_s = 60.0;                    // motion_model auto: the free model this long after travel
  double travel_replay_s = 30.0;                  // motion_model auto: the free model's restart point before travel
  double gyro_noise_density_dps_rthz = 0.01;      // MPU-9250 datasheet
  double accel_noise_density_ug_rthz = 300.0;     // MPU-9250 datasheet
  double mag_noise_uT = 0.6;                      // AK8963, 1 sigma per sample
  double mag_age_sigma_s = 0.005;                 // uncertainty of the field's age, learned; 0: exact
  double accel_delay_sigma_s = 0.003;             // uncertainty of the accelerometer's delay, learned; 0: exact
  bool mag_skip_repeated = false;                 // a field equal to the last one is a re-send (recordings)
  bool mag_dip_corrects_tilt = true;              // the home field's dip is a tilt reference
  double accel_bias_residual_mps2 = 0.03;         // calibration residual: published tilt sigma floor
  double mag_heading_residual_deg = 1.0;          // calibration residual: heading sigma floor, dip walk
  double gyro_bias_random_walk_dps_rts = 0.0005;  // bias process noise, deg/s/sqrt(s)
  double gyro_bias_initial_sigma_dps = 3.0;       // 1 sigma of the turn-on bias (+-5 dps uniform)
  double gyro_rotation_noise_rad_rtrad = 0.001;   // scale and axis error: attitude noise per sqrt(rad) turned
  double gyro_scale_residual = 0.01;              // scale and axis error, 1 sigma: published heading sigma
  MagneticRejectionConfig magnetic_rejection;
  AccelRejectionConfig accel_rejection;
  RestDetectionConfig rest_detection;
  FaultDetectionConfig fault_detection;
};

// ---- the service ------------------------------------------------------------------------------

// How the publishing thread learns of the sampler's records. paced: it sleeps on its own timer
// until the next record is due and is woken by the sampler only when that one is late (no
// wake-up across threads most cycles; a record waits up to a margin). every_cycle: the sampler
// wakes it after each record (lowest latency; one wake-up across threads a cycle).
enum class PublisherWake { paced, every_cycle };

struct SamplerConfig {
  int realtime_priority = 50;    // SCHED_FIFO 1..99; 0 = normal scheduling
  int publisher_priority = 0;    // SCHED_FIFO of the DDS publishing thread (below the sampler's); 0 = normal
  bool lock_memory = true;       // mlockall
  int cpu = -1;                  // pin the sampling thread; -1 = any
  int publisher_cpu = -1;        // pin the DDS publishing thread; -1 = any
  bool data_ready_mode = false;  // wake on board.data_ready_gpio instead of a timer
  PublisherWake publisher_wake = PublisherWake::paced;
};

// DDS Security (Cyclone's builtin authentication, access-control and crypto plugins). The
// loader resolves relative paths against the config file's directory, so the struct holds
// paths usable as they are.
struct DdsSecurityConfig {
  bool enabled = false;
  std::string identity_ca;           // PEM, the CA that signed every trusted identity
  std::string identity_certificate;  // PEM, this participant's identity
  std::string private_key;           // PEM, its key
  std::string permissions_ca;        // PEM, the CA that signed governance and permissions
  std::string governance;            // S/MIME signed governance XML
  std::string permissions;           // S/MIME signed permissions XML
  std::string plugin_directory;      // "" = found at run time next to libddsc (libddsc0debian/)
};

// Requests over DDS (<prefix>imu_fusion/command -> command_reply), run like control-socket
// requests but only for the allow-listed commands.
struct DdsCommandsConfig {
  bool enabled = false;                      // false: no command reader exists at all
  std::vector<std::string> allow{"status"};  // control commands a DDS request may run
};

// The control commands the service knows (the handler table of the control socket), which
// dds.commands.allow is validated against.
const std::vector<std::string>& control_command_names();

struct DdsConfig {
  int domain_id = 0;                  // 0..232
  std::string topic_prefix = "rt/";   // "rt/" = ROS 2 topic names
  std::string frame_id = "imu_link";  // header.frame_id of every message
  bool publish_raw = true;            // rt/imu{k}/data_raw per sensor
  bool publish_mag = true;            // rt/imu/mag
  double health_period_s = 1.0;
  DdsSecurityConfig security;
  DdsCommandsConfig commands;
};

struct ControlConfig {
  std::string socket_path = "/run/imu-fusion/control.sock";
  std::string socket_group;  // "" = the service's own group
  int socket_mode = 0660;    // permission bits, written in octal in YAML
  int max_request_bytes = 65536;
};

struct StorageConfig {
  std::string state_directory = "/var/lib/imu-fusion";
  std::string calibration_file = "calibration.yaml";  // relative = inside state_directory
  double bias_save_period_s = 600.0;                  // 0 = save at shutdown only
};

enum class LogLevel { trace, debug, info, warn, error };

struct LoggingConfig {
  LogLevel level = LogLevel::info;
  int rate_limit_per_s = 5;  // repeats of one message per second; 0 = unlimited
};

// The simulated board (used when board.kind is simulated). params.sensors is derived from
// board.sensors by the loader (see simulation_params()); everything else maps sim.* keys.
// The simulator's types are complete in daemon/sim_config.hpp only: the params live on the
// heap, so this header does not depend on the simulator. Copies are deep.
class SimConfig {
 public:
  SimConfig();
  SimConfig(const SimConfig& other);
  SimConfig& operator=(const SimConfig& other);
  ~SimConfig();
  hal::sim::SimulationParams& params();
  const hal::sim::SimulationParams& params() const;

 private:
  std::unique_ptr<hal::sim::SimulationParams> storage_;  // never null
};

struct Config {
  std::string source_path;  // the file it came from (or the source name given to parse_config)
  BoardConfig board;
  FusionConfig fusion;
  SamplerConfig sampler;
  DdsConfig dds;
  ControlConfig control;
  StorageConfig storage;
  LoggingConfig logging;
  SimConfig sim;
  // Where each key was written (and which ones --set overrode), for the checks that run after
  // loading (check_service_config); null for a config built in code. Not a setting.
  std::shared_ptr<const config_detail::KeyLocations> locations;
};

// ---- loading ----------------------------------------------------------------------------------

// Reads, parses and validates a file. Throws ConfigError (also when the file cannot be read).
Config load_config(const std::string& path);
// The same from text; source_name is what error messages call the file.
Config parse_config(const std::string& yaml_text, const std::string& source_name);
// Checks a Config built or modified in code (ranges and cross-key rules); throws ConfigError
// without a line number. load_config/parse_config already did this.
void validate_config(const Config& config);
// The checks start-up makes beyond the file's own rules, for the service that would run this
// config: the bus budget of a sampling cycle (bus_cycle_budget) and that control.socket_group
// exists. `imu-fusiond --check-config`, the service's start and its reload all run this one
// function. Throws ConfigError at the key's FILE:LINE (or the --set override that gave it).
void check_service_config(const Config& config);
// Returns `base` with KEY.PATH=VALUE assignments applied (VALUE is YAML, e.g.
// "sim.motion.kind=rest", "board.sensors[1].position_m=[0.03, 0, 0]"), validated. Lets the
// command line and tests override any key. Throws ConfigError naming the assignment.
Config with_overrides(const Config& base, const std::vector<std::string>& assignments);

// ---- defaults and documentation ---------------------------------------------------------------

// Sensor `index`'s defaults: name "imuK", mux channel by index from the thesis board
// (2, 4, 5, 7, then the free channels 0, 1, 3, 6), everything else the SensorConfig defaults.
SensorConfig default_sensor(int index);
// The defaults for the thesis board on hardware: linux_i2c, four sensors imu0..imu3 on mux
// channels 2, 4, 5, 7 at (0,0,0), (0.0254,0,0), (0,0.03556,0), (0.0254,0.03556,0).
Config default_config();
// default_config() as a complete YAML file, every key with a comment (meaning, unit, default,
// allowed values). Parses back to default_config(). config/imu-fusiond.yaml is this text.
std::string default_config_yaml();
void print_default_config(std::ostream& out);
// Any config as YAML (every key; comments optional). parse_config(config_to_yaml(c)) == c.
std::string config_to_yaml(const Config& config, bool with_comments = false);
// The key reference as Markdown tables, one per section (the tables of config/README.md).
std::string config_reference_markdown();

// ---- comparing and reloading ------------------------------------------------------------------

// Every setting as "key.path" -> canonical value text ("board.sensors[1].address" -> "0x68").
// source_path and the derived sim sensor placements are not settings and are left out.
std::map<std::string, std::string> flatten_config(const Config& config);

struct ConfigChange {
  std::string key;        // key path, e.g. "fusion.magnetic_rejection.dip_tolerance_deg"
  std::string old_value;  // canonical text; "(absent)" when the key did not exist (a list grew)
  std::string new_value;
  bool live = false;  // SIGHUP may apply it to the running service
};

// Whether a change to this key can be applied on SIGHUP: logging.level, dds.health_period_s,
// storage.bias_save_period_s. Everything else (board, fusion, sampler, dds domain/prefix/frame/
// topics, the log rate limit, control socket, storage paths, sim) needs a restart.
bool is_live_reloadable(const std::string& key_path);
// All settings that differ, in key order.
std::vector<ConfigChange> config_changes(const Config& running, const Config& reloaded);
// The same as lines "key: old -> new": the live-appliable ones returned, the ones needing a
// restart appended to *needs_restart (when not null).
std::vector<std::string> reload_differences(const Config& running, const Config& reloaded,
                                            std::vector<std::string>* needs_restart);

// ---- derived values ---------------------------------------------------------------------------

fusion::Mat3 R_board_from_sensor(const SensorConfig& sensor);
fusion::Vec3 position_m(const SensorConfig& sensor);
// simulation_params(config), the simulated board's parameters: daemon/sim_config.hpp.
// storage.calibration_file resolved against storage.state_directory.
std::string calibration_path(const StorageConfig& storage);

// The share of a sampling period the bus may take; the rest is the cycle's other work.
inline constexpr double kBusMaxUtilisation = 0.8;
// The bus model of board.bus_speed_hz, board.bus_speed_ratio, board.bus_transfer_overhead_us.
hal::BusModel bus_model(const BoardConfig& board);
// Whether sensor k is the data-ready reference whose edges pace the loop (in
// sampler.data_ready_mode): read as its sample appears.
bool paces_the_loop(const Config& config, std::size_t k);
// Whether sensor k's chip has its data-ready interrupt on, so that each burst also reads
// INT_STATUS: in sampler.data_ready_mode the reference, and every sensor on unshared lines.
bool reads_int_status(const Config& config, std::size_t k);
// What one sampling cycle of this board puts on its bus (a mux select per sensor when there
// are two or more behind the mux, a burst per sensor, a read per magnetometer, an INT_STATUS
// byte per burst of a chip that reads_int_status).
hal::CycleShape cycle_shape(const Config& config);
// That cycle against the period of fusion.rate_hz, at most kBusMaxUtilisation of it.
hal::CycleBudget bus_cycle_budget(const Config& config);

// Where the control socket is when `configured`'s directory does not exist and this process
// cannot create it (not root): $XDG_RUNTIME_DIR/imu-fusion/<its file name>, when
// `xdg_runtime_dir` is set and `as_root` is false; `configured` otherwise. The service binds
// there and imuctl looks there, so both agree without a --socket.
std::string socket_path_for(const std::string& configured, bool as_root, const char* xdg_runtime_dir);

const char* to_string(BoardKind kind);
const char* to_string(LogLevel level);
const char* world_frame_name(fusion::WorldFrame frame);  // "enu" | "ned"
const char* motion_model_name(MotionModel model);        // "free" | "bounded" | "auto"

}  // namespace imu::daemon
