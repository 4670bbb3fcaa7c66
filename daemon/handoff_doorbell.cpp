#include "daemon/handoff_doorbell.hpp"

#include <poll.h>
#include <sys/eventfd.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>

#include "hal/clock.hpp"
#include "hal/sleeper.hpp"

namespace imu::daemon {

HandoffDoorbell::HandoffDoorbell(bool paced) : paced_(paced), fd_(::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC)) {
  if (fd_ < 0) error_ = errno;
}

HandoffDoorbell::~HandoffDoorbell() {
  if (fd_ >= 0) ::close(fd_);
}

void HandoffDoorbell::ring_if_parked() noexcept {
  std::atomic_thread_fence(std::memory_order_seq_cst);  // the push before the look (see the header)
  if (parked_.load(std::memory_order_relaxed) && parked_.exchange(false, std::memory_order_relaxed)) ring();
}

void HandoffDoorbell::ring() noexcept {
  const std::uint64_t one = 1;
  [[maybe_unused]] const ssize_t written = ::write(fd_, &one, sizeof one);  // EFD_NONBLOCK: never waits
  rings_.fetch_add(1, std::memory_order_relaxed);
}

void HandoffDoorbell::wait(int timeout_ms) {
  pollfd p{fd_, POLLIN, 0};
  ::poll(&p, 1, timeout_ms);
}

void HandoffDoorbell::sleep_until_due(double due_s, int timeout_ms) {
  hal::ThreadSleeper::sleep_until(std::min(due_s, hal::MonotonicClock().now_s() + 1e-3 * timeout_ms));
}

void HandoffDoorbell::drain() {
  std::uint64_t count = 0;
  [[maybe_unused]] const ssize_t n = ::read(fd_, &count, sizeof count);  // EAGAIN when none
}

}  // namespace imu::daemon
