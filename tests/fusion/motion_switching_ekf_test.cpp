// fusion.motion_model auto: the free filter and its bounded twin (MotionSwitchingEkf), on the
// synthetic boards of tests/fusion/motion_boards.hpp.
#include "fusion/motion_switching_ekf.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "fusion/attitude_ekf.hpp"
#include "fusion/attitude_error.hpp"
#include "fusion/rotation.hpp"
#include "tests/fusion/motion_boards.hpp"

namespace imu::fusion {
namespace {

AttitudeEkfParams bounded_motion_params() { return fusion::bounded_motion_params(AttitudeEkfParams{}); }

// Sway within the bounded model's σ (0.5 m/s², so about 0.55 m/s and 0.55 m at most, against
// the 3 σ = 1.5 m/s and 1.5 m at which the twin takes it for travel): the pair follows the
// bounded filter all along, sample for sample what that filter alone would give.
TEST(MotionSwitchingEkf, FollowsTheBoundedFilterThroughSwayAndGivesExactlyItsOutput) {
  SwayingBoard board;
  board.sway_amp_mps2 = 0.5;
  const MotionSwitchingParams switching;
  AttitudeEkfParams twin = fusion::bounded_motion_params(AttitudeEkfParams{});
  twin.bounded.reset_sigma = switching.travel_sigma;
  MotionSwitchingEkf pair(AttitudeEkfParams{}, switching);
  AttitudeEkf bounded(twin);
  AttitudeEkf free_model(AttitudeEkfParams{});
  double sum_pair = 0.0, sum_free = 0.0;
  long n = 0, identical = 0, steps = 0;
  for (int i = 0; i < 9000; ++i) {
    const BoardSample s = board.step(i == 0 ? 0.0 : 0.01);
    pair.update(s);
    bounded.update(s);
    free_model.update(s);
    ++steps;
    identical += pair.estimate().q_world_from_board.coeffs() == bounded.estimate().q_world_from_board.coeffs() ? 1 : 0;
    if (board.t_s < 30.0) continue;
    const double e_pair = attitude_error(pair.estimate().q_world_from_board, board.q_true).inclination_rad;
    const double e_free = attitude_error(free_model.estimate().q_world_from_board, board.q_true).inclination_rad;
    sum_pair += e_pair * e_pair;
    sum_free += e_free * e_free;
    ++n;
  }
  const double pair_deg = rad_to_deg(std::sqrt(sum_pair / static_cast<double>(n)));
  const double free_deg = rad_to_deg(std::sqrt(sum_free / static_cast<double>(n)));
  std::printf(
      "gentle sway: tilt RMS after 30 s pair %.3f deg, free %.3f deg; %ld of %ld outputs the bounded filter's\n",
      pair_deg, free_deg, identical, steps);
  EXPECT_TRUE(pair.following_bounded());
  EXPECT_EQ(pair.estimate().motion_resets, 0u);
  EXPECT_EQ(pair.estimate().motion_switches, 0u);
  EXPECT_TRUE(pair.estimate().motion_bounded);
  EXPECT_EQ(identical, steps);
  EXPECT_LT(pair_deg, free_deg);
}

// The drive-off: the twin takes the acceleration for travel within a second or two, the
// output follows the free filter from then on (exactly its output: the refusal comes before the
// first checkpoint of the waiting free filter is 30 s old, so it catches up from the start and
// is sample for sample the filter that ran all along), and once the cruise has
// lasted travel_hold_s the bounded filter again, from the free one's attitude: that switch does
// not move the output, and the bounded model then clears the tilt the free one kept.
TEST(MotionSwitchingEkf, FollowsTheFreeFilterOnceTheBoardTravelsAndReturnsWithoutAJump) {
  MotionSwitchingParams switching;
  switching.travel_hold_s = 20.0;
  DriveOffBoard drive;
  MotionSwitchingEkf pair(AttitudeEkfParams{}, switching);
  AttitudeEkf free_model(AttitudeEkfParams{});
  const BoardSample first = drive.board.step(0.0);
  pair.update(first);
  free_model.update(first);
  double switched_to_free_s = -1.0, switched_back_s = -1.0, jump_at_return_deg = -1.0;
  long following_free = 0, identical_to_free = 0;
  std::uint32_t resets_before_return = 0;
  for (int i = 0; i < 9000; ++i) {
    const std::uint32_t resets_before = pair.estimate().reset_counter;
    const bool was_bounded = pair.following_bounded();
    const BoardSample s = drive.step();
    pair.update(s);
    free_model.update(s);
    if (was_bounded && !pair.following_bounded() && switched_to_free_s < 0.0) switched_to_free_s = drive.board.t_s;
    if (!was_bounded && pair.following_bounded() && switched_back_s < 0.0) {
      switched_back_s = drive.board.t_s;
      // The free filter's attitude of this very sample: the output moves only as the free one does.
      jump_at_return_deg = rad_to_deg(
          attitude_error(pair.estimate().q_world_from_board, free_model.estimate().q_world_from_board).total_rad);
      resets_before_return = resets_before;
      EXPECT_EQ(pair.estimate().reset_counter, resets_before) << "the return must not count as a jump";
    }
    if (!pair.following_bounded()) {
      ++following_free;
      identical_to_free +=
          pair.estimate().q_world_from_board.coeffs() == free_model.estimate().q_world_from_board.coeffs() ? 1 : 0;
    }
  }
  const double final_pair_deg = drive.tilt_deg(pair.estimate().q_world_from_board);
  const double final_free_deg = drive.tilt_deg(free_model.estimate().q_world_from_board);
  std::printf(
      "drive-off: free from %.2f s, bounded again at %.2f s (jump %.5f deg); travel taken %u times; final tilt "
      "pair %.3f deg, free %.3f deg\n",
      switched_to_free_s, switched_back_s, jump_at_return_deg, pair.estimate().motion_resets, final_pair_deg,
      final_free_deg);
  EXPECT_GT(switched_to_free_s, 10.0);
  EXPECT_LT(switched_to_free_s, 13.0);
  EXPECT_GT(following_free, 0);
  EXPECT_EQ(identical_to_free, following_free);
  // The twin, restarted from the free filter's tilt (a degree off after the acceleration), still
  // takes the start of the cruise for travel a few times. Measured: free from 10.83 s, the last
  // refusal at 37.55 s, bounded again at 57.55 s.
  EXPECT_GE(switched_back_s, switched_to_free_s + switching.travel_hold_s);
  EXPECT_LT(switched_back_s, 30.0 + 15.0 + switching.travel_hold_s);
  EXPECT_EQ(jump_at_return_deg, 0.0);
  EXPECT_EQ(pair.estimate().motion_switches, 2u);
  EXPECT_EQ(pair.estimate().reset_counter, resets_before_return);
  EXPECT_GT(resets_before_return, 0u) << "the switch to the free filter may jump: it counts";
  EXPECT_LT(final_pair_deg, 0.5 * final_free_deg);
}

// The default pair runs the free filter only while it is followed. A drive-off at 75 s: until
// the refusal the free filter has not run (its clock is the start's); at the refusal it starts
// from the bounded filter's state of 45 s before (the checkpoints, 30 s apart, were taken at 30
// and 60 s) and catches up on the 4500 samples kept since, 128 a sample: the output switches to
// it 36 samples later, and from then on it is exactly its output. A pair whose free filter runs
// on every sample (travel_replay_s = 0) switches at the refusal itself; while both follow
// their free filter the outputs differ by what the later start left: at most 2 % of the tilt
// the acceleration gives the free model (measured: 0.11° against 7.1-7.2°).
TEST(MotionSwitchingEkf, AWaitingFreeFilterCatchesUpFromTheCheckpointBeforeTheTravel) {
  MotionSwitchingParams lazy;
  lazy.travel_hold_s = 20.0;
  ASSERT_EQ(lazy.travel_replay_s, 30.0);
  ASSERT_EQ(lazy.free_catch_up_samples, 128);
  MotionSwitchingParams eager = lazy;
  eager.travel_replay_s = 0.0;
  DriveOffBoard drive;
  drive.start_s = 75.0;
  MotionSwitchingEkf pair(AttitudeEkfParams{}, lazy);
  MotionSwitchingEkf both_run(AttitudeEkfParams{}, eager);
  const BoardSample first = drive.board.step(0.0);
  pair.update(first);
  both_run.update(first);
  long refused_at = -1, switched_at = -1, eager_switched_at = -1, following_free = 0, identical = 0;
  double max_tilt_gap_deg = 0.0, max_tilt_pair_deg = 0.0, max_tilt_eager_deg = 0.0;
  for (long i = 1; i <= 15000; ++i) {
    const BoardSample s = drive.step();
    const bool was_bounded = pair.following_bounded();
    const double free_clock_s = pair.free_filter().state().t_s;
    pair.update(s);
    both_run.update(s);
    if (refused_at < 0 && pair.estimate().motion_resets > 0) {
      refused_at = i;
      EXPECT_EQ(free_clock_s, 0.0) << "the free filter ran before it was needed";
      // It starts from the 30 s checkpoint and has seen its first 128 samples.
      EXPECT_NEAR(pair.free_filter().state().t_s, 30.0 + 1.27, 0.015);
      EXPECT_TRUE(pair.catching_up());
    }
    if (was_bounded && !pair.following_bounded() && switched_at < 0) switched_at = i;
    if (eager_switched_at < 0 && !both_run.following_bounded()) eager_switched_at = i;
    if (!pair.following_bounded()) {
      ++following_free;
      identical +=
          pair.estimate().q_world_from_board.coeffs() == pair.free_filter().estimate().q_world_from_board.coeffs() ? 1
                                                                                                                   : 0;
    }
    if (switched_at > 0 && pair.estimate().motion_switches == 1) {  // both follow their free filter
      const double pair_deg = drive.tilt_deg(pair.estimate().q_world_from_board);
      const double eager_deg = drive.tilt_deg(both_run.estimate().q_world_from_board);
      max_tilt_gap_deg = std::max(max_tilt_gap_deg, std::abs(pair_deg - eager_deg));
      max_tilt_pair_deg = std::max(max_tilt_pair_deg, pair_deg);
      max_tilt_eager_deg = std::max(max_tilt_eager_deg, eager_deg);
    }
  }
  std::printf(
      "drive-off at 75 s: refusal at sample %ld, switch %ld samples later (both running: at %ld); while "
      "free is followed max tilt %.4f deg (both running %.4f deg), gap at most %.4f deg\n",
      refused_at, switched_at - refused_at, eager_switched_at, max_tilt_pair_deg, max_tilt_eager_deg, max_tilt_gap_deg);
  ASSERT_GT(refused_at, 7500);
  ASSERT_LT(refused_at, 7800);
  EXPECT_EQ(eager_switched_at, refused_at);
  // 4500 + n kept samples seen at 128 a sample: n = ceil(4500 / 127) ± the samples about 75 s.
  EXPECT_GE(switched_at - refused_at, 33);
  EXPECT_LE(switched_at - refused_at, 40);
  EXPECT_GT(following_free, 0);
  EXPECT_EQ(identical, following_free);
  EXPECT_LT(max_tilt_gap_deg, 0.02 * max_tilt_eager_deg);
  EXPECT_EQ(pair.estimate().motion_switches, 2u);  // back to the bounded filter after the hold
  EXPECT_TRUE(pair.following_bounded());
}

// A ring far too small for two windows (64 samples against 6000) and a catch-up of 2 kept
// samples a sample: the checkpoints move on every 32 samples instead of every 30 s, and the
// catch-up, gaining one sample a sample, finds the ring full and takes the rest at once: the
// switch comes within the ring's length, no sample is lost (ASan watches the indices), the
// output is the free filter's. A reset while it catches up starts everything afresh (the
// filters initialise again, under the push), and the travel is taken again the same way.
TEST(MotionSwitchingEkf, ASmallReplayRingStillSwitchesAndAResetWhileCatchingUpStartsAfresh) {
  MotionSwitchingParams tiny;
  tiny.travel_hold_s = 20.0;
  tiny.free_replay_capacity = 64;
  tiny.free_catch_up_samples = 2;
  for (const bool reset_while_catching_up : {false, true}) {
    SCOPED_TRACE(reset_while_catching_up ? "reset while catching up" : "no reset");
    DriveOffBoard drive;
    drive.start_s = 75.0;
    MotionSwitchingEkf pair(AttitudeEkfParams{}, tiny);
    pair.update(drive.board.step(0.0));
    long refused_at = -1, switched_at = -1, following_free = 0, identical = 0, resets = 0;
    for (long i = 1; i <= 12000; ++i) {
      const bool was_bounded = pair.following_bounded();
      pair.update(drive.step());
      if (refused_at < 0 && pair.estimate().motion_resets > 0) refused_at = i;
      if (reset_while_catching_up && resets == 0 && pair.catching_up()) {
        pair.reset();
        ++resets;
        EXPECT_FALSE(pair.catching_up());
        EXPECT_TRUE(pair.following_bounded());
        EXPECT_EQ(pair.estimate().motion_resets, 0u);
        refused_at = -1;  // the reset filter, initialised under the push, takes it again
        continue;
      }
      if (was_bounded && !pair.following_bounded() && switched_at < 0) switched_at = i;
      if (!pair.following_bounded()) {
        ++following_free;
        identical +=
            pair.estimate().q_world_from_board.coeffs() == pair.free_filter().estimate().q_world_from_board.coeffs()
                ? 1
                : 0;
      }
    }
    ASSERT_GT(refused_at, 7500);
    ASSERT_GT(switched_at, refused_at);
    EXPECT_LE(switched_at - refused_at, 64);
    EXPECT_GT(following_free, 1000);
    EXPECT_EQ(identical, following_free);
    // Without the reset the filters had the still start to learn the tilt from.
    if (!reset_while_catching_up) {
      EXPECT_LT(drive.tilt_deg(pair.estimate().q_world_from_board), 1.0);
    }
  }
}

// take_over_from: a bounded filter continuing from a free one has its attitude, bias and
// covariance of them, a velocity and position that start afresh, and its own counters.
TEST(MotionSwitchingEkf, TakingOverKeepsTheAttitudeAndBiasAndRestartsTheMotionStates) {
  SwayingBoard board;
  AttitudeEkf free_model(AttitudeEkfParams{});
  AttitudeEkf bounded(bounded_motion_params());
  for (int i = 0; i < 2000; ++i) {
    const BoardSample s = board.step(i == 0 ? 0.0 : 0.01);
    free_model.update(s);
    bounded.update(s);
  }
  const std::uint32_t own_resets = bounded.state().reset_counter;
  ASSERT_GT(bounded.state().motion.velocity_xy_mps.norm(), 0.0);
  bounded.take_over_from(free_model);
  const AttitudeEkfState& b = bounded.state();
  const AttitudeEkfState& f = free_model.state();
  EXPECT_EQ(b.q_enu_from_board.coeffs(), f.q_enu_from_board.coeffs());
  EXPECT_EQ(b.gyro_bias_radps, f.gyro_bias_radps);
  EXPECT_TRUE((b.P.topLeftCorner<6, 6>() == f.P.topLeftCorner<6, 6>()));
  EXPECT_EQ(b.motion.velocity_xy_mps.norm(), 0.0);
  EXPECT_EQ(b.motion.position_xy_m.norm(), 0.0);
  EXPECT_EQ((b.P.block<6, 4>(0, 6).norm()), 0.0);
  EXPECT_DOUBLE_EQ(b.P(6, 6), 0.25);  // bounded.velocity_sigma_mps²
  EXPECT_DOUBLE_EQ(b.P(8, 8), 0.25);  // bounded.position_sigma_m²
  EXPECT_EQ(b.reset_counter, own_resets);
}

}  // namespace
}  // namespace imu::fusion
