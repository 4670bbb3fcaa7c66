// When the publisher should next look for a record of the sampler (see HandoffDoorbell for
// why it does not simply wait to be woken): one period after the last hand-off, the period
// being the one measured between hand-offs (a data-ready chip's clock is not the nominal
// rate), plus a margin that follows how much later than that hand-offs come — a running 95th
// percentile of the lateness. So at most about one record in twenty finds the publisher parked
// on the doorbell (a wake-up the sampler pays for), and the rest are taken on the publisher's
// own timer, at most a margin after they were handed off. Pure arithmetic: no clock, no thread.
#pragma once

namespace imu::daemon {

struct PublisherPacerParams {
  double quantile = 0.95;            // of the lateness the margin follows
  double quantile_step_s = 5e-6;     // per record: up by step·quantile, down by step·(1 − quantile)
  double period_smoothing = 0.02;    // weight of each in-rhythm interval in the measured period
  double guard_s = 20e-6;            // added to the margin: timer wake-ups are a little late too
  double max_margin_fraction = 0.5;  // the margin stays below this share of the period
};

class PublisherPacer {
 public:
  explicit PublisherPacer(double nominal_period_s, PublisherPacerParams params = {});

  // Every record taken, in hand-off order: its hand-off time (monotonic seconds).
  void on_record(double handoff_s);
  // Whether due_s() means anything (a first record has come).
  bool has_due() const { return have_last_; }
  // Monotonic time at which the next record should be waiting.
  double due_s() const { return last_handoff_s_ + period_s_ + margin_s(); }
  double margin_s() const { return lateness_quantile_s_ + params_.guard_s; }
  double period_s() const { return period_s_; }

 private:
  PublisherPacerParams params_;
  double nominal_period_s_;
  double period_s_;
  double last_handoff_s_ = 0.0;
  bool have_last_ = false;
  double lateness_quantile_s_ = 0.0;
};

}  // namespace imu::daemon
