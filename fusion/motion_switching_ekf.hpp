// fusion.motion_model: auto. Two attitude filters on the same samples, one per motion model,
// and an output that follows the one whose assumption holds: the bounded-motion filter until it
// refuses a motion as travel (a velocity or displacement beyond travel_sigma σ), then the free
// filter until travel_hold_s have passed without another refusal. The free filter runs only
// while followed, catching up from a checkpoint kept before the travel began.
// docs/design/attitude-filter.md ("Motion-model switching") has the details.
#pragma once

#include <cstdint>
#include <variant>
#include <vector>

#include "fusion/attitude_ekf.hpp"
#include "fusion/types.hpp"

namespace imu::fusion {

struct MotionSwitchingParams {
  double travel_sigma = 3.0;    // config travel_sigma: the bounded twin's bounded.reset_sigma
  double travel_hold_s = 60.0;  // config travel_hold_s: follow the free filter this long after
  // Config travel_replay_s: checkpoint spacing of the waiting free filter, s; 0: both filters
  // run on every sample.
  double travel_replay_s = 30.0;
  int free_catch_up_samples = 128;  // kept samples the catching-up free filter sees per new one
  // Samples kept, allocated at construction: two windows at 300 Hz. A faster input keeps
  // windows of free_replay_capacity / 2 samples instead (the daemon sizes it for its rate).
  int free_replay_capacity = 18000;
};

// The bounded-motion twin of a free filter's parameters, as motion_model: bounded runs it: the
// same sensors and noise, with bounded.enabled.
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
  // The free filter (while the bounded one is followed, its state is that of its last use).
  const AttitudeEkf& free_filter() const { return free_; }
  bool catching_up() const { return catching_up_; }

 private:
  bool free_waits() const { return !ring_.empty(); }
  // The ring position of the kept sample `offset` after the oldest (offset <= ring size).
  std::size_t ring_index(std::size_t offset) const {
    const std::size_t i = ring_begin_ + offset;
    return i >= ring_.size() ? i - ring_.size() : i;
  }
  // Keeps the sample for a later catch-up, after moving the checkpoints on where due.
  void keep_for_replay(const BoardSample& sample);
  // The newer checkpoint becomes the older (the samples before it are dropped), the bounded
  // filter's state now the newer.
  void rotate_checkpoints(double t_s);
  // Both checkpoints the bounded filter's state now, no sample kept.
  void restart_replay(double t_s);
  // Feeds the free filter up to max_samples kept samples; true once it has seen them all.
  bool catch_up_free(std::size_t max_samples);
  void switch_to_free(double t_s);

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
  // The waiting free filter's start: the bounded filter at two checkpoints, and the samples
  // since the older one in a ring (empty when the free filter runs on every sample).
  AttitudeEkf older_checkpoint_;
  AttitudeEkf newer_checkpoint_;
  double newer_checkpoint_t_s_ = 0.0;
  bool checkpoint_time_known_ = false;  // false until the first sample after a (re)start
  std::vector<BoardSample> ring_;
  std::size_t ring_begin_ = 0;
  std::size_t ring_size_ = 0;
  std::size_t newer_offset_ = 0;  // kept samples before the newer checkpoint
  bool catching_up_ = false;
  std::size_t catch_up_next_ = 0;  // the next kept sample the catching-up free filter is to see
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
