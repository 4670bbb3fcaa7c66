// I2cBus over Linux i2c-dev (/dev/i2c-N): every transfer is one ioctl(I2C_RDWR), so the
// messages of a transfer are joined by repeated STARTs with a single STOP at the end.
#pragma once

#include <cstddef>
#include <string>
#include <system_error>

#include "hal/i2c_bus.hpp"

namespace imu::hal {

class LinuxI2cBus final : public I2cBus {
 public:
  // Messages per transfer; the i2c_msg array lives on the stack of transfer().
  static constexpr std::size_t kMaxMessages = 8;

  LinuxI2cBus() = default;
  ~LinuxI2cBus() override;
  LinuxI2cBus(const LinuxI2cBus&) = delete;
  LinuxI2cBus& operator=(const LinuxI2cBus&) = delete;
  LinuxI2cBus(LinuxI2cBus&& other) noexcept;
  LinuxI2cBus& operator=(LinuxI2cBus&& other) noexcept;

  // Opens the adapter (O_RDWR | O_CLOEXEC) and checks that it does plain I2C transfers
  // (I2C_FUNCS has I2C_FUNC_I2C; an SMBus-only adapter gives EOPNOTSUPP). Closes any
  // adapter opened before. Not real-time.
  std::error_code open(const std::string& device_path);
  std::error_code open(int bus_number);  // "/dev/i2c-<bus_number>"
  void close();

  bool is_open() const { return fd_ >= 0; }
  int fd() const { return fd_; }
  const std::string& device_path() const { return path_; }
  unsigned long functionality() const { return functionality_; }  // I2C_FUNCS bits

  // EBADF when not open, EINVAL for no messages, more than kMaxMessages, a 10-bit address,
  // or a null buffer; otherwise the errno of the ioctl (ENXIO/EREMOTEIO on NACK, ETIMEDOUT,
  // EAGAIN on arbitration loss, ...). No allocation.
  std::error_code transfer(std::span<I2cMessage> messages) override;

 private:
  int fd_ = -1;
  unsigned long functionality_ = 0;
  std::string path_;
};

}  // namespace imu::hal
