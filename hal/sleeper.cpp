#include "hal/sleeper.hpp"

#include <cerrno>
#include <cmath>
#include <ctime>

namespace imu::hal {

void ThreadSleeper::sleep_for(double duration_s) {
  if (!(duration_s > 0.0)) return;
  // Sleep until an absolute deadline so that EINTR restarts do not stretch the wait.
  timespec deadline{};
  clock_gettime(CLOCK_MONOTONIC, &deadline);
  const double whole_s = std::floor(duration_s);
  deadline.tv_sec += static_cast<time_t>(whole_s);
  deadline.tv_nsec += static_cast<long>((duration_s - whole_s) * 1e9);
  if (deadline.tv_nsec >= 1'000'000'000L) {
    deadline.tv_sec += 1;
    deadline.tv_nsec -= 1'000'000'000L;
  }
  // Bounded: each EINTR is a delivered signal; give up after many rather than spin forever.
  for (int attempt = 0; attempt < 1000; ++attempt) {
    const int rc = clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, nullptr);
    if (rc != EINTR) return;
  }
}

}  // namespace imu::hal
