// Where the simulated board takes its notion of "now" from. The daemon uses the monotonic
// clock; offline simulation and tests step a manual clock so runs are reproducible.
#pragma once

namespace imu::hal::sim {

class SimClock {
 public:
  virtual ~SimClock() = default;
  virtual double now_s() const = 0;  // seconds since the simulation started
};

class ManualClock final : public SimClock {
 public:
  double now_s() const override { return now_s_; }
  void set(double t_s) { now_s_ = t_s; }
  void advance(double dt_s) { now_s_ += dt_s; }

 private:
  double now_s_ = 0.0;
};

}  // namespace imu::hal::sim
