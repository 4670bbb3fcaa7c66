#include "fusion/motion_switching_ekf.hpp"

namespace imu::fusion {

AttitudeEkfParams bounded_motion_params(AttitudeEkfParams free) {
  free.bounded_motion = true;
  free.mag_corrects_bias = false;
  return free;
}

namespace {

AttitudeEkfParams travel_detecting_twin(const AttitudeEkfParams& free, const MotionSwitchingParams& params) {
  AttitudeEkfParams p = bounded_motion_params(free);
  p.bounded_motion_reset_sigma = params.travel_sigma;
  return p;
}

}  // namespace

MotionSwitchingEkf::MotionSwitchingEkf(const AttitudeEkfParams& free, const MotionSwitchingParams& params)
    : params_(params), free_(free), bounded_(travel_detecting_twin(free, params)) {}

void MotionSwitchingEkf::reset() {
  free_.reset();
  bounded_.reset();
  if (!following_bounded_) ++switches_;
  following_bounded_ = true;
  seen_motion_resets_ = bounded_.state().motion_resets;
  seen_free_resets_ = free_.state().reset_counter;
  seen_bounded_resets_ = bounded_.state().reset_counter;
  ++reset_counter_;
}

void MotionSwitchingEkf::update(const BoardSample& sample) {
  free_.update(sample);
  bounded_.update(sample);
  // The followed filter's own jumps (initialisation, recovery, a new field) are the output's.
  const std::uint32_t free_resets = free_.state().reset_counter;
  const std::uint32_t bounded_resets = bounded_.state().reset_counter;
  reset_counter_ += following_bounded_ ? bounded_resets - seen_bounded_resets_ : free_resets - seen_free_resets_;
  seen_free_resets_ = free_resets;
  seen_bounded_resets_ = bounded_resets;

  // The free filter keeps the sample clock (it advances only with the samples' timestamps).
  const double t_s = free_.state().t_s;
  if (bounded_.state().motion_resets != seen_motion_resets_) {
    // Travel: the bounded filter's attitude has been pulled by a motion its model refuses.
    seen_motion_resets_ = bounded_.state().motion_resets;
    bounded_.take_over_from(free_);
    travel_t_s_ = t_s;
    if (following_bounded_) {
      following_bounded_ = false;
      ++switches_;
      ++reset_counter_;
    }
  } else if (!following_bounded_ && t_s - travel_t_s_ >= params_.travel_hold_s) {
    // Sway for long enough: the bounded filter again, from the free one's attitude, so that
    // the output does not move.
    bounded_.take_over_from(free_);
    following_bounded_ = true;
    ++switches_;
  }
}

AttitudeEstimate MotionSwitchingEkf::estimate() const {
  AttitudeEstimate e = followed().estimate();
  e.reset_counter = reset_counter_;
  e.motion_resets = bounded_.state().motion_resets;
  e.motion_bounded = following_bounded_;
  e.motion_switches = switches_;
  return e;
}

}  // namespace imu::fusion
