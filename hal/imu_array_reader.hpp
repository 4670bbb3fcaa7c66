// Reads a board of MPU-9250s, optionally behind a TCA9548A, once per sampling cycle.
// Construction and (re)initialisation may allocate and block; read_cycle() is real-time
// safe: no allocation, no exceptions, no waiting beyond the bus transfers themselves.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <system_error>
#include <vector>

#include "fusion/types.hpp"
#include "hal/bus_timing.hpp"
#include "hal/clock.hpp"
#include "hal/i2c_bus.hpp"
#include "hal/mpu9250.hpp"
#include "hal/sleeper.hpp"
#include "hal/tca9548a.hpp"

namespace imu::hal {

struct ArraySensorConfig {
  std::string name;
  int mux_channel = -1;          // 0..7 behind the mux; -1 = directly on the bus
  std::uint16_t address = 0x68;  // 0x68 (AD0 low) or 0x69
  Mpu9250Config chip{};
};

// The thesis board: imu0..imu3 on mux channels 2, 4, 5, 7 at 0x68.
std::vector<ArraySensorConfig> thesis_board_sensors(const Mpu9250Config& chip = {});

struct SensorInitResult {
  std::error_code error;               // {}: the sensor is read by read_cycle()
  std::error_code magnetometer_error;  // why the magnetometer is off (if it is)
  ChipKind chip = ChipKind::unknown;
  bool magnetometer_active = false;
};

// One sensor's result of one cycle.
struct SensorReading {
  fusion::ImuSample sample;  // sensor axes, SI (field in uT); t_s = clock right after the burst
  Mpu9250Status status;      // data_valid, stale, mag_fresh, mag_overflow, mag_overrun, chip
  std::error_code error;     // first failure this cycle (mux select, burst, magnetometer);
                             // for a sensor that is not initialised: its init error
};

struct SensorCounters {
  std::uint64_t cycles = 0;      // read_cycle() calls that covered this sensor
  std::uint64_t good_reads = 0;  // cycles with data_valid
  std::uint64_t errors = 0;      // failed transfers of any kind (mux, burst, magnetometer)
  std::uint64_t nacks = 0;       // of which ENXIO/EREMOTEIO
  std::uint64_t timeouts = 0;    // of which ETIMEDOUT
  std::uint64_t mux_errors = 0;  // of which the channel select
  std::uint64_t mag_errors = 0;  // of which the magnetometer read
  std::uint64_t stale_reads = 0;
  std::uint64_t mag_samples = 0;  // fresh field measurements delivered
  std::uint64_t mag_overflows = 0;
  std::uint64_t skipped = 0;               // cycles skipped because the sensor is not initialised
  std::uint32_t consecutive_failures = 0;  // cycles in a row without valid data
  int last_errno = 0;
};

class ImuArrayReader {
 public:
  // `mux` may be null when every sensor sits directly on the bus (mux_channel -1). Throws
  // std::invalid_argument for more than fusion::kMaxSensors sensors, a channel out of range,
  // a channel without a mux, two sensors that would answer at the same address on the same
  // segment, or an invalid chip config.
  ImuArrayReader(I2cBus& bus, Tca9548a* mux, std::vector<ArraySensorConfig> sensors);

  // Initialises every sensor; one failing sensor does not stop the others. Not real-time.
  std::vector<SensorInitResult> initialise(Sleeper& sleeper);
  // Retries one sensor (e.g. after it came back from a disconnect). Not real-time.
  SensorInitResult reinitialise(int sensor, Sleeper& sleeper);
  // The quick way back for a sensor that was initialised and then stopped answering: selects
  // it and checks its registers (Mpu9250::verify_configuration) without a reset or a wait.
  // {} = it is read again from the next cycle on; otherwise reinitialise() is needed
  // (EIO: its registers changed; ENODEV: never initialised). Real-time safe.
  std::error_code resume(int sensor);
  // reinitialise() for the sampling loop, without blocking (Mpu9250::begin_initialise /
  // continue_initialise): the sensor is not read meanwhile. continue_reinitialise() returns
  // EINPROGRESS (and puts nothing on the bus) until the chip's start-up waits have passed,
  // then {} when the sensor is read again from the next cycle on, or why it failed.
  std::error_code begin_reinitialise(int sensor, double now_s);
  std::error_code continue_reinitialise(int sensor, double now_s, Sleeper& sleeper);
  // Selects the sensor's channel and reads WHO_AM_I (one cheap check whether it answers at
  // all, before the cost of a re-initialisation). Real-time safe.
  std::error_code probe(int sensor);

  // The mux: whether there is one, and pulsing its RESET line (ENOTSUP without a line, or
  // without a mux). A hung TCA9548A answers nothing until reset; the reset leaves no channel
  // selected, which the driver's cache then knows. Blocks for the pulse only (1 us).
  bool has_mux() const { return mux_ != nullptr; }
  std::error_code reset_mux(Sleeper& sleeper);
  std::uint64_t mux_resets() const { return mux_resets_; }
  // Of the last read_cycle(): sensors routed through the mux, and how many of them failed
  // to select their channel. All of them failing, cycle after cycle, means the mux hangs.
  int last_cycle_mux_sensors() const { return last_mux_sensors_; }
  int last_cycle_mux_failures() const { return last_mux_failures_; }

  // Reads every configured sensor once, in config order: out[k] = sensor k (only the first
  // min(out.size(), sensor_count()) are read). Returns how many have data_valid.
  int read_cycle(std::span<SensorReading> out, const Clock& clock);

  int sensor_count() const { return static_cast<int>(sensors_.size()); }
  const ArraySensorConfig& sensor_config(int sensor) const {
    return sensors_.at(static_cast<std::size_t>(sensor)).config;
  }
  bool sensor_ready(int sensor) const { return sensors_.at(static_cast<std::size_t>(sensor)).ready; }
  const SensorInitResult& init_result(int sensor) const { return sensors_.at(static_cast<std::size_t>(sensor)).init; }
  const SensorCounters& counters(int sensor) const { return sensors_.at(static_cast<std::size_t>(sensor)).counters; }
  void reset_counters();
  Mpu9250& device(int sensor) { return sensors_.at(static_cast<std::size_t>(sensor)).device; }

  // What one cycle puts on the bus with every configured sensor (magnetometers as
  // configured, or as found once initialised): feed to cycle_budget() to check a rate.
  CycleShape cycle_shape() const;

 private:
  struct Slot {
    ArraySensorConfig config;
    Mpu9250 device;
    bool ready = false;
    SensorInitResult init;
    SensorCounters counters;
  };

  std::error_code select(const Slot& slot);
  void count_error(Slot& slot, const std::error_code& ec);

  I2cBus& bus_;
  Tca9548a* mux_;
  std::vector<Slot> sensors_;
  std::uint64_t mux_resets_ = 0;
  int last_mux_sensors_ = 0;
  int last_mux_failures_ = 0;
};

}  // namespace imu::hal
