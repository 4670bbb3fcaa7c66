#include "hal/linux_i2c_bus.hpp"

#include <fcntl.h>
#include <linux/i2c-dev.h>
#include <linux/i2c.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <utility>

namespace imu::hal {

LinuxI2cBus::~LinuxI2cBus() { close(); }

LinuxI2cBus::LinuxI2cBus(LinuxI2cBus&& other) noexcept
    : fd_(std::exchange(other.fd_, -1)),
      functionality_(std::exchange(other.functionality_, 0UL)),
      path_(std::move(other.path_)) {}

LinuxI2cBus& LinuxI2cBus::operator=(LinuxI2cBus&& other) noexcept {
  if (this != &other) {
    close();
    fd_ = std::exchange(other.fd_, -1);
    functionality_ = std::exchange(other.functionality_, 0UL);
    path_ = std::move(other.path_);
  }
  return *this;
}

std::error_code LinuxI2cBus::open(int bus_number) {
  if (bus_number < 0) return errno_error(EINVAL);
  return open("/dev/i2c-" + std::to_string(bus_number));
}

std::error_code LinuxI2cBus::open(const std::string& device_path) {
  close();
  const int fd = ::open(device_path.c_str(), O_RDWR | O_CLOEXEC);
  if (fd < 0) return errno_error(errno);
  unsigned long funcs = 0;
  if (::ioctl(fd, I2C_FUNCS, &funcs) < 0) {
    const int err = errno;
    ::close(fd);
    return errno_error(err);
  }
  if ((funcs & I2C_FUNC_I2C) == 0) {
    ::close(fd);
    return errno_error(EOPNOTSUPP);
  }
  fd_ = fd;
  functionality_ = funcs;
  path_ = device_path;
  return {};
}

void LinuxI2cBus::close() {
  if (fd_ >= 0) {
    // close() may report EINTR/EIO, but the descriptor is released either way on Linux.
    ::close(fd_);
    fd_ = -1;
  }
  functionality_ = 0;
  path_.clear();
}

std::error_code LinuxI2cBus::transfer(std::span<I2cMessage> messages) {
  if (fd_ < 0) return errno_error(EBADF);
  if (messages.empty() || messages.size() > kMaxMessages) return errno_error(EINVAL);
  std::array<i2c_msg, kMaxMessages> msgs{};
  for (std::size_t i = 0; i < messages.size(); ++i) {
    const I2cMessage& m = messages[i];
    if (m.address > 0x7FU || (m.length > 0 && m.data == nullptr)) return errno_error(EINVAL);
    msgs[i].addr = m.address;
    msgs[i].flags = m.read ? static_cast<__u16>(I2C_M_RD) : static_cast<__u16>(0);
    msgs[i].len = m.length;
    msgs[i].buf = m.data;
  }
  i2c_rdwr_ioctl_data data{};
  data.msgs = msgs.data();
  data.nmsgs = static_cast<__u32>(messages.size());
  const int rc = ::ioctl(fd_, I2C_RDWR, &data);
  if (rc < 0) return errno_error(errno);
  // The kernel returns the number of messages done; anything short is a failed transfer.
  if (static_cast<std::size_t>(rc) != messages.size()) return errno_error(EIO);
  return {};
}

}  // namespace imu::hal
