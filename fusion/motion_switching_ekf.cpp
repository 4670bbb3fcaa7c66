#include "fusion/motion_switching_ekf.hpp"

#include <algorithm>

namespace imu::fusion {

AttitudeEkfParams bounded_motion_params(AttitudeEkfParams free) {
  free.bounded.enabled = true;
  return free;
}

namespace {

AttitudeEkfParams travel_detecting_twin(const AttitudeEkfParams& free, const MotionSwitchingParams& params) {
  AttitudeEkfParams p = bounded_motion_params(free);
  p.bounded.reset_sigma = params.travel_sigma;
  return p;
}

}  // namespace

MotionSwitchingEkf::MotionSwitchingEkf(const AttitudeEkfParams& free, const MotionSwitchingParams& params)
    : params_(params),
      free_(free),
      bounded_(travel_detecting_twin(free, params)),
      older_checkpoint_(bounded_),
      newer_checkpoint_(bounded_) {
  params_.free_catch_up_samples = std::max(params_.free_catch_up_samples, 2);  // it must gain on the input
  if (params_.travel_replay_s > 0.0 && params_.free_replay_capacity >= 4)
    ring_.resize(static_cast<std::size_t>(params_.free_replay_capacity));
}

void MotionSwitchingEkf::reset() {
  free_.reset();
  bounded_.reset();
  if (free_waits()) {
    restart_replay(0.0);
    checkpoint_time_known_ = false;
  }
  if (!following_bounded_) ++switches_;
  following_bounded_ = true;
  seen_motion_resets_ = bounded_.state().motion.motion_resets;
  seen_free_resets_ = free_.state().reset_counter;
  seen_bounded_resets_ = bounded_.state().reset_counter;
  ++reset_counter_;
}

void MotionSwitchingEkf::restart_replay(double t_s) {
  older_checkpoint_ = bounded_;
  newer_checkpoint_ = bounded_;
  newer_checkpoint_t_s_ = t_s;
  checkpoint_time_known_ = true;
  ring_begin_ = 0;
  ring_size_ = 0;
  newer_offset_ = 0;
  catching_up_ = false;
}

void MotionSwitchingEkf::rotate_checkpoints(double t_s) {
  ring_begin_ = ring_index(newer_offset_);
  ring_size_ -= newer_offset_;
  older_checkpoint_ = newer_checkpoint_;
  newer_checkpoint_ = bounded_;
  newer_offset_ = ring_size_;
  newer_checkpoint_t_s_ = t_s;
}

void MotionSwitchingEkf::keep_for_replay(const BoardSample& sample) {
  if (!checkpoint_time_known_) {
    newer_checkpoint_t_s_ = sample.t_s;
    checkpoint_time_known_ = true;
  }
  if (catching_up_) {
    // Every kept sample is still to come for the free filter: none may be dropped. A full ring
    // is taken at once; all seen, the ring starts empty again (ring_size_ stays <= its size).
    if (ring_size_ == ring_.size()) {
      catch_up_free(ring_size_);
      ring_begin_ = 0;
      ring_size_ = 0;
      newer_offset_ = 0;
      catch_up_next_ = 0;
    }
  } else if (sample.t_s - newer_checkpoint_t_s_ >= params_.travel_replay_s ||
             2 * (ring_size_ - newer_offset_) >= ring_.size()) {
    rotate_checkpoints(sample.t_s);  // a window gone by, or half the ring since the newer one
  }
  ring_[ring_index(ring_size_)] = sample;
  ++ring_size_;
}

bool MotionSwitchingEkf::catch_up_free(std::size_t max_samples) {
  const std::size_t end = std::min(ring_size_, catch_up_next_ + max_samples);
  for (; catch_up_next_ < end; ++catch_up_next_) free_.update(ring_[ring_index(catch_up_next_)]);
  seen_free_resets_ = free_.state().reset_counter;  // its jumps before it is followed are not the output's
  return catch_up_next_ == ring_size_;
}

void MotionSwitchingEkf::switch_to_free(double t_s) {
  bounded_.take_over_from(free_);
  travel_t_s_ = t_s;
  if (following_bounded_) {
    following_bounded_ = false;
    ++switches_;
    ++reset_counter_;
  }
}

void MotionSwitchingEkf::update(const BoardSample& sample) {
  const bool free_runs = !free_waits() || !following_bounded_;
  if (free_runs)
    free_.update(sample);
  else
    keep_for_replay(sample);
  bounded_.update(sample);
  // The followed filter's own jumps (initialisation, recovery, a new field) are the output's.
  const std::uint32_t free_resets = free_.state().reset_counter;
  const std::uint32_t bounded_resets = bounded_.state().reset_counter;
  reset_counter_ += following_bounded_ ? bounded_resets - seen_bounded_resets_ : free_resets - seen_free_resets_;
  seen_free_resets_ = free_resets;
  seen_bounded_resets_ = bounded_resets;

  // Both filters keep the sample clock (they advance only with the samples' timestamps).
  const double t_s = bounded_.state().t_s;
  // Travel: the bounded filter's attitude has been pulled by a motion its model refuses.
  const bool refused = bounded_.state().motion.motion_resets != seen_motion_resets_;
  seen_motion_resets_ = bounded_.state().motion.motion_resets;
  if (!free_runs) {
    if (refused && !catching_up_) {
      free_.take_over_from(older_checkpoint_);
      catch_up_next_ = 0;
      catching_up_ = true;
    }
    // A refusal while it catches up changes nothing: the switch takes over the free filter's
    // state, whatever the bounded filter's.
    if (catching_up_ && catch_up_free(static_cast<std::size_t>(params_.free_catch_up_samples))) {
      catching_up_ = false;
      switch_to_free(t_s);
    }
    return;
  }
  if (refused) {
    switch_to_free(t_s);
  } else if (!following_bounded_ && t_s - travel_t_s_ >= params_.travel_hold_s) {
    // Sway for long enough: the bounded filter again, from the free one's attitude, so that
    // the output does not move.
    bounded_.take_over_from(free_);
    following_bounded_ = true;
    ++switches_;
    if (free_waits()) restart_replay(t_s);
  }
}

AttitudeEstimate MotionSwitchingEkf::estimate() const {
  AttitudeEstimate e = followed().estimate();
  e.reset_counter = reset_counter_;
  e.motion_resets = bounded_.state().motion.motion_resets;
  e.motion_bounded = following_bounded_;
  e.motion_switches = switches_;
  return e;
}

}  // namespace imu::fusion
