#include "hal/sim/simulated_i2c_bus.hpp"

#include <cerrno>
#include <stdexcept>

#include "hal/bus_timing.hpp"

namespace imu::hal::sim {

SimulatedI2cBus::SimulatedI2cBus(const Clock& clock, double epoch_s, double bus_speed_hz, std::uint64_t seed)
    : clock_(clock), epoch_s_(epoch_s), bus_speed_hz_(bus_speed_hz), rng_state_(seed ^ 0x6A09E667F3BCC909ULL) {}

void SimulatedI2cBus::attach_mux(I2cDeviceModel& mux, const MuxRouting& routing) {
  attach(mux, kRootSegment);
  routing_ = &routing;
}

void SimulatedI2cBus::attach(I2cDeviceModel& device, int segment) {
  if (segment < kRootSegment || segment > 7) {
    throw std::invalid_argument("SimulatedI2cBus: segment must be -1 (root) or 0..7");
  }
  if (device_count_ >= kMaxDevices) throw std::length_error("SimulatedI2cBus: too many devices");
  devices_[static_cast<std::size_t>(device_count_++)] = Attachment{&device, segment};
}

double SimulatedI2cBus::next_uniform() {
  // SplitMix64: deterministic for a seed on every platform, no allocation.
  rng_state_ += 0x9E3779B97F4A7C15ULL;
  std::uint64_t z = rng_state_;
  z = (z ^ (z >> 30U)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27U)) * 0x94D049BB133111EBULL;
  z ^= z >> 31U;
  return static_cast<double>(z >> 11U) * 0x1.0p-53;
}

void SimulatedI2cBus::stop_all(double t_s) {
  for (int i = 0; i < device_count_; ++i) devices_[static_cast<std::size_t>(i)].device->on_stop(t_s);
}

void SimulatedI2cBus::finish(std::uint32_t clocks, bool failed) {
  counters_.clocks += clocks;
  last_wire_time_s_ = clocks_to_seconds(clocks, bus_speed_hz_);
  counters_.wire_time_s += last_wire_time_s_;
  if (failed) ++counters_.failed_transfers;
}

std::error_code SimulatedI2cBus::transfer(std::span<I2cMessage> messages) {
  if (messages.empty() || messages.size() > kMaxI2cMessagesPerTransfer) return errno_error(EINVAL);
  for (const I2cMessage& m : messages) {
    if (m.address > 0x7FU || (m.length > 0 && m.data == nullptr)) return errno_error(EINVAL);
  }
  const double t = now_s();
  if (observer_ != nullptr) observer_->before_transfer(t);
  ++counters_.transfers;

  bool error_drawn = false;  // one draw per transfer, at the first faulty device it reaches
  for (std::size_t i = 0; i < messages.size(); ++i) {
    const I2cMessage& m = messages[i];
    ++counters_.messages;
    // The routing is fixed for the whole transfer: the mux switches only at the STOP.
    const std::uint8_t channels = routing_ != nullptr ? routing_->active_channels() : 0;
    std::array<I2cDeviceModel*, kMaxDevices> acked{};
    int n_acked = 0;
    double error_rate = 0.0;
    for (int d = 0; d < device_count_; ++d) {
      const Attachment& a = devices_[static_cast<std::size_t>(d)];
      const bool connected = a.segment == kRootSegment || (channels & (1U << static_cast<unsigned>(a.segment))) != 0;
      if (!connected || a.device->faults().disconnected) continue;
      if (a.device->on_address(m.address, m.read, t)) {
        acked[static_cast<std::size_t>(n_acked++)] = a.device;
        if (a.device->faults().bus_error_rate > error_rate) error_rate = a.device->faults().bus_error_rate;
      }
    }
    if (n_acked == 0) {
      ++counters_.nacks;
      stop_all(t);
      finish(aborted_transfer_clocks(messages, i), true);
      return errno_error(ENXIO);
    }
    const bool draw = error_rate > 0.0 && !error_drawn;
    error_drawn = error_drawn || draw;
    if (draw && next_uniform() < error_rate) {
      // A glitch on the wire: the adapter reports an I/O error or gives up on a stretched clock.
      ++counters_.bus_errors;
      stop_all(t);
      finish(aborted_transfer_clocks(messages, i), true);
      return errno_error(next_uniform() < 0.5 ? EIO : ETIMEDOUT);
    }
    for (std::uint16_t b = 0; b < m.length; ++b) {
      if (m.read) {
        std::uint8_t wired = 0xFF;  // open drain: any device pulling low wins
        for (int d = 0; d < n_acked; ++d) wired &= acked[static_cast<std::size_t>(d)]->on_read_byte();
        m.data[b] = wired;
      } else {
        for (int d = 0; d < n_acked; ++d) acked[static_cast<std::size_t>(d)]->on_write_byte(m.data[b]);
      }
    }
    counters_.bytes += m.length;
  }
  stop_all(t);
  finish(transfer_clocks(messages), false);
  return {};
}

}  // namespace imu::hal::sim
