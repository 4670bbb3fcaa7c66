// fusion.motion_model: auto. Two attitude filters on the same samples, one per motion model,
// and an output that follows the one whose assumption holds.
//
// The bounded-motion model (AttitudeEkfParams::bounded_motion) tells sway from tilt by the
// velocity that sway would build up, which the free model cannot: on the simulated board it
// more than halves the error in moderate motion. A board that travels breaks its assumption,
// and there it is worse than the free model (slow, large motion). The bounded filter itself
// says when that happens: it refuses a velocity or displacement beyond
// bounded_motion_reset_sigma · σ as travel (motion_resets). Its twin here refuses from
// travel_sigma σ on (3 σ, below the 8 σ of motion_model: bounded). The simulated sway regimes
// (10 seeds each, one and four sensors) never reach that, and BROAD's hand-held trials reach it
// only where the bounded model loses to the free one; every slow-travel regime reaches it
// within seconds.
//
// So the output follows the bounded filter until it refuses a motion, then the free filter,
// which the travel did not mislead, until travel_hold_s have gone by without another refusal.
// At each refusal the bounded filter takes over the free one's attitude, bias, covariance and
// detectors (its velocity and position start afresh), and again when it is followed once more,
// so that the switch back does not move the output. The switch to the free filter may: it
// counts in reset_counter.
//
// Both filters run on every sample: twice the filter's cost.
#pragma once

#include <cstdint>
#include <variant>

#include "fusion/attitude_ekf.hpp"
#include "fusion/types.hpp"

namespace imu::fusion {

struct MotionSwitchingParams {
  double travel_sigma = 3.0;    // the bounded twin's bounded_motion_reset_sigma
  double travel_hold_s = 60.0;  // after the last refusal, follow the free filter this long
};

// The bounded-motion twin of a free filter's parameters, as motion_model: bounded runs it: the
// same sensors and noise, the velocity model on, and the field kept out of the bias. The
// field's heading error follows the tilt, which the bounded model finds slowly, and would feed
// the bias (simulated board, moderate motion, 10 seeds: 1.007° with it, 0.546° without).
AttitudeEkfParams bounded_motion_params(AttitudeEkfParams free);

class MotionSwitchingEkf {
 public:
  MotionSwitchingEkf(const AttitudeEkfParams& free, const MotionSwitchingParams& params);

  void reset();
  void update(const BoardSample& sample);

  // The followed filter's estimate, with the pair's own reset counter and switch count.
  AttitudeEstimate estimate() const;
  const AttitudeEkf& followed() const { return following_bounded_ ? bounded_ : free_; }
  bool following_bounded() const { return following_bounded_; }

 private:
  MotionSwitchingParams params_;
  AttitudeEkf free_;
  AttitudeEkf bounded_;
  bool following_bounded_ = true;
  double travel_t_s_ = 0.0;               // sample time of the bounded filter's last refusal
  std::uint32_t seen_motion_resets_ = 0;  // its refusals already acted on
  std::uint32_t switches_ = 0;
  // The output's reset counter: the followed filter's own increments, plus each switch to free.
  std::uint32_t reset_counter_ = 0;
  std::uint32_t seen_free_resets_ = 0;
  std::uint32_t seen_bounded_resets_ = 0;
};

// The attitude filter that fusion.motion_model names: one AttitudeEkf (free, or bounded with
// bounded_motion_params already applied to `ekf`), or, with switch_motion_model, the pair above
// with `ekf` as the free filter's. BoardEstimator and the BROAD benchmark run it. Only the
// chosen one exists.
class MotionModelEkf {
 public:
  MotionModelEkf(const AttitudeEkfParams& ekf, bool switch_motion_model, const MotionSwitchingParams& switching)
      : filter_(make(ekf, switch_motion_model, switching)) {}

  void reset() {
    std::visit([](auto& f) { f.reset(); }, filter_);
  }
  void update(const BoardSample& sample) {
    std::visit([&](auto& f) { f.update(sample); }, filter_);
  }
  AttitudeEstimate estimate() const {
    return std::visit([](const auto& f) { return f.estimate(); }, filter_);
  }
  // The filter the output comes from (with switching, the one followed now).
  const AttitudeEkf& followed() const {
    if (const auto* pair = std::get_if<MotionSwitchingEkf>(&filter_)) return pair->followed();
    return *std::get_if<AttitudeEkf>(&filter_);
  }

 private:
  using Filter = std::variant<AttitudeEkf, MotionSwitchingEkf>;
  static Filter make(const AttitudeEkfParams& ekf, bool switch_motion_model, const MotionSwitchingParams& switching) {
    if (switch_motion_model) return Filter(std::in_place_type<MotionSwitchingEkf>, ekf, switching);
    return Filter(std::in_place_type<AttitudeEkf>, ekf);
  }

  Filter filter_;
};

}  // namespace imu::fusion
