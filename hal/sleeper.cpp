#include "hal/sleeper.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <ctime>

namespace imu::hal {

void ThreadSleeper::sleep_for(double duration_s) {
  // An absolute deadline, so that EINTR restarts do not stretch the wait.
  if (duration_s > 0.0) sleep_until(MonotonicClock().now_s() + duration_s);
}

void ThreadSleeper::sleep_until(double monotonic_s) {
  if (!(monotonic_s > 0.0)) return;
  const double whole_s = std::floor(monotonic_s);
  timespec deadline{};
  deadline.tv_sec = static_cast<time_t>(whole_s);
  deadline.tv_nsec = std::min(static_cast<long>((monotonic_s - whole_s) * 1e9), 999'999'999L);
  // Bounded: each EINTR is a delivered signal; give up after many rather than spin forever.
  for (int attempt = 0; attempt < 1000; ++attempt) {
    const int rc = clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, nullptr);
    if (rc != EINTR) return;
  }
}

}  // namespace imu::hal
