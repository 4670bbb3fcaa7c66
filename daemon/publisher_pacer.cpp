#include "daemon/publisher_pacer.hpp"

#include <algorithm>

namespace imu::daemon {

PublisherPacer::PublisherPacer(double nominal_period_s, PublisherPacerParams params)
    : params_(params), nominal_period_s_(nominal_period_s), period_s_(nominal_period_s) {}

void PublisherPacer::on_record(double handoff_s) {
  if (have_last_) {
    const double interval = handoff_s - last_handoff_s_;
    // Only intervals in the loop's rhythm teach: a skipped cycle (an overrun, a bus stall, a
    // missed data-ready edge) or a burst after one says nothing about the jitter.
    if (interval > 0.5 * nominal_period_s_ && interval < 1.5 * nominal_period_s_) {
      const double lateness = interval - period_s_;
      // Stochastic quantile: up by step·q when above, down by step·(1 − q) when not.
      lateness_quantile_s_ += lateness > lateness_quantile_s_ ? params_.quantile_step_s * params_.quantile
                                                              : -params_.quantile_step_s * (1.0 - params_.quantile);
      lateness_quantile_s_ = std::clamp(lateness_quantile_s_, 0.0, params_.max_margin_fraction * nominal_period_s_);
      period_s_ += params_.period_smoothing * (interval - period_s_);
    }
  }
  last_handoff_s_ = handoff_s;
  have_last_ = true;
}

}  // namespace imu::daemon
