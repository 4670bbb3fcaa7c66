// An I2cBus made of register-level chip models: the upstream segment, optionally a TCA9548A
// model whose selected channels connect downstream segments, and the devices on each.
// Every message is routed as on real wires: an address is ACKed by whichever connected
// devices answer to it (nothing there = NACK, ENXIO), several answering to one read drive
// the open-drain line together (their bytes are ANDed). The bus keeps wire-time counters
// from hal/bus_timing.hpp and injects the faults the device models carry.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <system_error>

#include "hal/clock.hpp"
#include "hal/i2c_bus.hpp"

namespace imu::hal::sim {

// Faults a device carries; the bus applies the first and the last, the device the middle.
struct DeviceFaults {
  bool disconnected = false;    // NACKs every address byte
  bool frozen = false;          // registers stop updating (the device model applies it)
  double bus_error_rate = 0.0;  // chance per transfer reaching it of failing, EIO or ETIMEDOUT
};

// One chip as the bus sees it. Byte-level so that the bus can combine several devices.
class I2cDeviceModel {
 public:
  virtual ~I2cDeviceModel() = default;
  // A START (or repeated START) with `address` and direction: true = ACK. Devices that do
  // not own `address` return false and change nothing. t_s: simulation time of the transfer.
  virtual bool on_address(std::uint16_t address, bool read, double t_s) = 0;
  // Bytes of the message the device ACKed last.
  virtual void on_write_byte(std::uint8_t byte) = 0;
  virtual std::uint8_t on_read_byte() = 0;
  // The STOP that ends every transfer (sent to every device on the bus).
  virtual void on_stop(double t_s) { (void)t_s; }

  DeviceFaults& faults() { return faults_; }
  const DeviceFaults& faults() const { return faults_; }

 private:
  DeviceFaults faults_;
};

// The mux as the bus needs to see it (Tca9548aModel implements it).
class MuxRouting {
 public:
  virtual ~MuxRouting() = default;
  virtual std::uint8_t active_channels() const = 0;  // bit c: channel c connected
};

// Called before every transfer with the simulation time (the board applies faults here).
class TransferObserver {
 public:
  virtual ~TransferObserver() = default;
  virtual void before_transfer(double t_s) = 0;
};

struct BusCounters {
  std::uint64_t transfers = 0;  // attempted
  std::uint64_t failed_transfers = 0;
  std::uint64_t messages = 0;    // messages started
  std::uint64_t bytes = 0;       // data bytes moved (address bytes not counted)
  std::uint64_t nacks = 0;       // address not acknowledged (ENXIO)
  std::uint64_t bus_errors = 0;  // injected EIO / ETIMEDOUT
  std::uint64_t clocks = 0;      // SCL periods on the wire, bus_timing model
  double wire_time_s = 0.0;      // clocks / bus speed
};

class SimulatedI2cBus final : public I2cBus {
 public:
  static constexpr int kRootSegment = -1;
  static constexpr int kMaxDevices = 32;

  // Simulation time passed to the devices = clock.now_s() - epoch_s.
  SimulatedI2cBus(const Clock& clock, double epoch_s, double bus_speed_hz, std::uint64_t seed = 1);

  // Wiring (not real-time). The mux device sits on the root segment; `routing` says which
  // channels it connects. A device on channel c is reached only while c is connected.
  void attach_mux(I2cDeviceModel& mux, const MuxRouting& routing);
  void attach(I2cDeviceModel& device, int segment = kRootSegment);  // segment: -1 or 0..7
  void set_observer(TransferObserver* observer) { observer_ = observer; }

  // No allocation. EINVAL for an empty transfer, more than kMaxI2cMessagesPerTransfer
  // messages, a 10-bit address or a null buffer.
  std::error_code transfer(std::span<I2cMessage> messages) override;

  const BusCounters& counters() const { return counters_; }
  void reset_counters() { counters_ = BusCounters{}; }
  double last_transfer_wire_time_s() const { return last_wire_time_s_; }
  double bus_speed_hz() const { return bus_speed_hz_; }
  void set_bus_speed_hz(double hz) { bus_speed_hz_ = hz; }
  double now_s() const { return clock_.now_s() - epoch_s_; }

 private:
  struct Attachment {
    I2cDeviceModel* device = nullptr;
    int segment = kRootSegment;
  };

  void finish(std::uint32_t clocks, bool failed);
  void stop_all(double t_s);
  double next_uniform();

  const Clock& clock_;
  double epoch_s_;
  double bus_speed_hz_;
  std::uint64_t rng_state_;
  std::array<Attachment, kMaxDevices> devices_{};
  int device_count_ = 0;
  const MuxRouting* routing_ = nullptr;
  TransferObserver* observer_ = nullptr;
  BusCounters counters_;
  double last_wire_time_s_ = 0.0;
};

}  // namespace imu::hal::sim
