// The byte-level bus every chip driver talks through: Linux i2c-dev on hardware, the
// register-level simulated board in tests. Errors come back as values carrying errno.
#pragma once

#include <cstdint>
#include <span>
#include <system_error>

namespace imu::hal {

// One segment of a combined transfer (a START, the address, the bytes). Segments of one
// transfer are joined by repeated STARTs and the transfer ends with a single STOP, exactly
// as one ioctl(I2C_RDWR) does.
struct I2cMessage {
  std::uint16_t address = 0;  // 7-bit
  bool read = false;
  std::uint8_t* data = nullptr;
  std::uint16_t length = 0;
};

class I2cBus {
 public:
  virtual ~I2cBus() = default;
  // Performs all messages as one transfer. Returns {} on success or an errno-valued error
  // (ENXIO/EREMOTEIO for a NACK, ETIMEDOUT, EIO, ...). Must not allocate.
  virtual std::error_code transfer(std::span<I2cMessage> messages) = 0;
};

inline std::error_code errno_error(int errno_value) {
  return {errno_value, std::generic_category()};
}

}  // namespace imu::hal
