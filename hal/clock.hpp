// Time sources. Every timestamp in the system is monotonic seconds; wall time appears only
// on published headers. The simulated board and the sampler share one Clock so that the
// physics and the timestamps agree; offline simulation and tests step a ManualClock.
#pragma once

#include <time.h>

namespace imu::hal {

class Clock {
 public:
  virtual ~Clock() = default;
  virtual double now_s() const = 0;
};

// CLOCK_MONOTONIC in seconds (since boot).
class MonotonicClock final : public Clock {
 public:
  double now_s() const override {
    timespec ts{};
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
  }
};

class ManualClock final : public Clock {
 public:
  explicit ManualClock(double start_s = 0.0) : now_s_(start_s) {}
  double now_s() const override { return now_s_; }
  void set(double t_s) { now_s_ = t_s; }
  void advance(double dt_s) { now_s_ += dt_s; }

 private:
  double now_s_;
};

}  // namespace imu::hal
