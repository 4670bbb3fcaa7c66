// A test decorator around an I2cBus: records every transfer (time, address, bytes written)
// and can inject faults the chip models do not produce themselves (a NACK from one address,
// a write that is acknowledged but lost).
#pragma once

#include <cerrno>
#include <cstdint>
#include <vector>

#include "hal/clock.hpp"
#include "hal/i2c_bus.hpp"

namespace imu::hal::test {

class RecordingBus final : public I2cBus {
 public:
  struct Record {
    double t_s = 0.0;
    std::uint16_t address = 0;
    bool has_read = false;
    std::vector<std::uint8_t> written;  // bytes of the first message if it is a write
    std::error_code error;
  };

  RecordingBus(I2cBus& inner, const Clock& clock) : inner_(inner), clock_(clock) {}

  std::error_code transfer(std::span<I2cMessage> messages) override {
    Record r;
    r.t_s = clock_.now_s();
    r.address = messages.empty() ? 0 : messages[0].address;
    for (const I2cMessage& m : messages) {
      if (m.read) r.has_read = true;
      if (!m.read && r.written.empty()) r.written.assign(m.data, m.data + m.length);
    }
    if (messages.size() == 1 && !messages[0].read && messages[0].length >= 1 &&
        messages[0].data[0] == drop_write_to_register && messages[0].address == drop_write_address) {
      log.push_back(r);
      return {};  // acknowledged, never reached the chip
    }
    for (const I2cMessage& m : messages) {
      if (m.address == nack_address) {
        r.error = errno_error(ENXIO);
        log.push_back(r);
        return r.error;
      }
    }
    r.error = inner_.transfer(messages);
    log.push_back(r);
    return r.error;
  }

  // Single-message register writes [reg, value] to `address`, in order.
  std::vector<std::pair<std::uint8_t, std::uint8_t>> register_writes(std::uint16_t address) const {
    std::vector<std::pair<std::uint8_t, std::uint8_t>> out;
    for (const Record& r : log) {
      if (r.address == address && !r.has_read && r.written.size() == 2) {
        out.emplace_back(r.written[0], r.written[1]);
      }
    }
    return out;
  }

  int transfers_to(std::uint16_t address) const {
    int n = 0;
    for (const Record& r : log) n += r.address == address ? 1 : 0;
    return n;
  }

  std::vector<Record> log;
  std::uint16_t nack_address = 0xFFFF;
  std::uint16_t drop_write_address = 0xFFFF;
  int drop_write_to_register = -1;

 private:
  I2cBus& inner_;
  const Clock& clock_;
};

}  // namespace imu::hal::test
