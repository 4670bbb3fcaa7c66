// How drivers wait during (non-real-time) initialisation. Drivers never sleep by themselves:
// the caller hands them a Sleeper, so tests and offline simulation advance a ManualClock
// instead of waiting, and the daemon decides which thread blocks.
#pragma once

#include "hal/clock.hpp"

namespace imu::hal {

class Sleeper {
 public:
  virtual ~Sleeper() = default;
  virtual void sleep_for(double duration_s) = 0;
};

// Really waits (clock_nanosleep on CLOCK_MONOTONIC, resumed after signals).
class ThreadSleeper final : public Sleeper {
 public:
  void sleep_for(double duration_s) override;
  // Until a CLOCK_MONOTONIC instant in seconds (MonotonicClock's); at once if it has passed.
  static void sleep_until(double monotonic_s);
};

// Advances a ManualClock by the requested time: simulated waits take no real time.
class ManualClockSleeper final : public Sleeper {
 public:
  explicit ManualClockSleeper(ManualClock& clock) : clock_(clock) {}
  void sleep_for(double duration_s) override {
    if (duration_s > 0.0) {
      clock_.advance(duration_s);
      total_s_ += duration_s;
    }
    ++calls_;
  }
  double total_slept_s() const { return total_s_; }
  int calls() const { return calls_; }

 private:
  ManualClock& clock_;
  double total_s_ = 0.0;
  int calls_ = 0;
};

}  // namespace imu::hal
