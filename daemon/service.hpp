// imu-fusiond as a whole: builds the board named by the config (simulated or Linux i2c-dev),
// the estimator, the calibration store, DDS and the control socket; runs the sampling thread,
// the publisher thread and the control thread; handles SIGTERM/SIGINT (clean stop, biases
// saved) and SIGHUP (reload what can change safely) on the main thread; talks to systemd.
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/accounting_bus.hpp"
#include "daemon/calibration_session.hpp"
#include "daemon/calibration_store.hpp"
#include "daemon/config.hpp"
#include "daemon/control_server.hpp"
#include "daemon/dds_publisher.hpp"
#include "daemon/jitter_histogram.hpp"
#include "daemon/logging.hpp"
#include "daemon/pipeline_params.hpp"
#include "daemon/sampler.hpp"
#include "daemon/systemd_notify.hpp"
#include "fusion/board_estimator.hpp"
#include "hal/clock.hpp"
#include "hal/gpio_line.hpp"
#include "hal/imu_array_reader.hpp"
#include "hal/linux_i2c_bus.hpp"
#include "hal/sim/board_physics.hpp"
#include "hal/sim/simulated_board.hpp"
#include "hal/tca9548a.hpp"

namespace imu::daemon {

// A configuration the service finds impossible only once it looks at the board (the bus
// budget, a GPIO line that does not exist): exit status 78 like a bad config file.
class ServiceConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The config's board on the register-level simulated bus, driven by `physics` (the daemon,
// `imuctl simulate` and the offline runs build it the same way).
std::unique_ptr<hal::sim::SimulatedBoard> make_simulated_board(const Config& config, hal::sim::SignalSource& physics,
                                                              const hal::Clock& clock);
// "4 sensors x (...) = N us per cycle at 100 kHz; 100 Hz allows 10000 us" or "" when it fits.
std::string bus_budget_problem(const Config& config);

class Service {
 public:
  explicit Service(Config config);
  ~Service();
  Service(const Service&) = delete;
  Service& operator=(const Service&) = delete;

  // Blocks until SIGTERM/SIGINT (the caller must not have other threads yet: the signals
  // are blocked process-wide and taken with sigtimedwait). Returns the exit status.
  int run();

 private:
  void build_board();
  void load_calibration();
  void build_publisher();
  void build_control();
  void publisher_main();
  nlohmann::json status_json();
  // Re-reads the config file; returns what was applied and what needs a restart.
  nlohmann::json reload();
  // Control request `calibrate` (start, progress, cancel, result, apply).
  nlohmann::json handle_calibrate(const nlohmann::json& request);
  nlohmann::json apply_calibration_session(CalibrationSession& session);
  // Control request `sim_motion`: simulated boards only.
  nlohmann::json handle_sim_motion(const nlohmann::json& request);
  CalibrationInfo calibration_info();
  void save_learned_biases(const char* why);
  std::string sensor_key(int k) const;

  Config config_;
  hal::MonotonicClock clock_;
  hal::ThreadSleeper sleeper_;
  SystemdNotifier systemd_;
  std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();

  // Board
  std::unique_ptr<hal::sim::BoardPhysics> physics_;
  std::unique_ptr<hal::sim::SimulatedBoard> sim_board_;
  hal::LinuxI2cBus linux_bus_;
  std::unique_ptr<hal::GpioOutput> mux_reset_;
  std::unique_ptr<hal::GpioEdgeInput> data_ready_;
  std::unique_ptr<AccountingBus> bus_;
  std::unique_ptr<hal::Tca9548a> mux_;
  std::unique_ptr<hal::ImuArrayReader> reader_;

  // Estimation and storage
  std::unique_ptr<fusion::BoardEstimator> estimator_;
  std::string calibration_path_;
  CalibrationLoadResult calibration_;
  std::string calibration_state_ = "identity";
  std::map<std::string, StoredCalibration> stored_;  // guarded by mutex_

  // Threads
  std::unique_ptr<Sampler> sampler_;
  std::unique_ptr<DdsPublisher> publisher_;
  std::unique_ptr<ControlServer> control_;
  std::thread publisher_thread_;
  std::atomic<bool> stopping_{false};

  // Shared between the publisher and the control/main threads (never the sampler).
  std::mutex mutex_;
  CycleRecord latest_{};
  bool have_latest_ = false;
  JitterHistogram jitter_;
  double measured_rate_hz_ = 0.0;
  double bus_time_us_ = 0.0;
  DdsPublisher::Subscribers subscribers_{};
  std::vector<std::string> init_messages_;
  // The calibration the sampler applies, per sensor (the service's own copy: the estimator's
  // belongs to the sampling thread).
  std::array<fusion::SensorCalibration, fusion::kMaxSensors> in_force_{};
  // When an operator calibration last replaced a sensor's gyro bias: learned biases are not
  // saved over it until the estimator has had time to re-learn on top of it.
  std::map<int, std::chrono::steady_clock::time_point> gyro_calibrated_at_;
  std::atomic<bool> calibration_changed_{true};  // the publisher republishes the calibration topic
  // What a reload changes while running (read by the publisher and the main loop); reloads,
  // from SIGHUP on the main thread or a control command, take turns.
  std::mutex reload_mutex_;
  std::atomic<double> health_period_s_{1.0};
  std::atomic<double> bias_save_period_s_{0.0};

  // The guided calibration: created by the control thread, fed by the publisher thread.
  std::mutex session_mutex_;
  std::shared_ptr<CalibrationSession> session_;
  int session_id_ = 0;
  // Serialises writers of the calibration file (control thread: apply; main thread: biases).
  std::mutex store_mutex_;
};

}  // namespace imu::daemon
