// The attitude EKF under sustained motion, on synthetic signals generated here: rotation
// about all axes with slow sway (linear acceleration of a vehicle or a walking person,
// 0.15-0.25 Hz, ~2 m/s²) and an unknown turn-on gyro bias. Known answers: the bias is
// learned from the accelerometer through the low-pass-consistent Jacobian instead of
// diverging, the tilt stays small, and the magnetometer model noise follows the field's
// steadiness (floor for a clean field, ceiling for a fluctuating one).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "fusion/attitude_ekf.hpp"
#include "fusion/attitude_error.hpp"
#include "fusion/motion_switching_ekf.hpp"
#include "fusion/rotation.hpp"
#include "tests/fusion/motion_boards.hpp"
#include "tests/support/random_draws.hpp"
#include "tests/support/rotation_vector.hpp"
#include "tests/support/sensor_constants.hpp"

namespace imu::fusion {
namespace {

struct MotionResult {
  double tilt_rms_deg = 0.0;  // after 30 s
  double bias_err_final_radps = 0.0;
  double bias_err_start_radps = 0.0;
};

// `steps` cycles of 10 ms: the tilt RMS after t = 30 s and the largest bias component seen.
struct CyclesRun {
  double tilt_rms_deg = 0.0;        // after 30 s
  double bias_err_rms_radps = 0.0;  // after 30 s
  double max_abs_bias_radps = 0.0;
};
CyclesRun run_cycles(SwayingBoard& board, AttitudeEkf& ekf, long steps) {
  CyclesRun r;
  double sum = 0.0;
  double bias_sum = 0.0;
  long n = 0;
  for (long i = 0; i < steps; ++i) {
    ekf.update(board.step(0.01));
    r.max_abs_bias_radps = std::max(r.max_abs_bias_radps, ekf.estimate().gyro_bias_radps.cwiseAbs().maxCoeff());
    if (board.t_s >= 30.0) {
      const double tilt = attitude_error(ekf.estimate().q_world_from_board, board.q_true).inclination_rad;
      sum += tilt * tilt;
      bias_sum += (ekf.estimate().gyro_bias_radps - board.gyro_bias_radps).squaredNorm();
      ++n;
    }
  }
  r.tilt_rms_deg = rad_to_deg(std::sqrt(sum / static_cast<double>(std::max(n, 1L))));
  r.bias_err_rms_radps = std::sqrt(bias_sum / static_cast<double>(std::max(n, 1L)));
  return r;
}

MotionResult run_swaying(const AttitudeEkfParams& params, double duration_s) {
  SwayingBoard board;
  AttitudeEkf ekf(params);
  ekf.update(board.step(0.0));
  MotionResult r;
  r.bias_err_start_radps = board.gyro_bias_radps.norm();
  r.tilt_rms_deg = run_cycles(board, ekf, static_cast<long>(duration_s * 100.0)).tilt_rms_deg;
  r.bias_err_final_radps = (ekf.estimate().gyro_bias_radps - board.gyro_bias_radps).norm();
  return r;
}

TEST(AttitudeEkfMotion, BiasIsLearnedUnderRotationAndSwayAndTiltStaysSmall) {
  const MotionResult r = run_swaying(AttitudeEkfParams{}, 90.0);
  std::printf("swaying board: tilt RMS after 30 s %.3f deg, bias error %.5f rad/s (start %.4f)\n", r.tilt_rms_deg,
              r.bias_err_final_radps, r.bias_err_start_radps);
  EXPECT_LT(r.tilt_rms_deg, 4.0);           // measured 3.94° (2.78° without accel.start_sigma_rad)
  EXPECT_LT(r.bias_err_final_radps, 0.01);  // measured 0.0038 rad/s from 0.044
}

TEST(AttitudeEkfMotion, BiasConvergesWithAndWithoutTheLowPass) {
  // Raw samples (no low-pass, J = 0) are a consistent model too (measured here: 0.0024 rad/s
  // against 0.0038 with the low-pass); both must converge. Guards the J bookkeeping
  // (re-centring, retro-rotation of the low-pass on bias corrections): a wrong sign or a
  // missing J diverges under this rotation (bias error above the turn-on bias).
  AttitudeEkfParams raw;
  raw.accel.lp_tau_s = 0.0;
  const MotionResult with_lp = run_swaying(AttitudeEkfParams{}, 90.0);
  const MotionResult without = run_swaying(raw, 90.0);
  std::printf("bias error: low-passed %.5f rad/s, raw %.5f rad/s\n", with_lp.bias_err_final_radps,
              without.bias_err_final_radps);
  EXPECT_LT(with_lp.bias_err_final_radps, 0.25 * with_lp.bias_err_start_radps);
  EXPECT_LT(without.bias_err_final_radps, 0.25 * without.bias_err_start_radps);
}

// The share is the low-pass's own response: started on x0 and fed zeros, the low-pass output
// is share·x0 (accel.start_sigma_rad weights the start-up by it). Checked through the filter: a first sample tilted by
// a small angle δ about x, the rest exact; with the attitude held (accelerometer updates off by a huge noise) the
// low-passed "up" leans by share·δ, which the state's low-pass output shows directly.
TEST(AttitudeEkfMotion, FirstSampleShareIsTheLowPassResponse) {
  AttitudeEkfParams p;
  p.accel.noise_sigma_mps2 = 1e6;  // no correction: the low-pass sees the raw samples only
  p.accel.motion_sigma_rad = 1e3;
  AttitudeEkf ekf(p);
  const double delta = 1e-3;
  auto sample = [&](double t, const Vec3& accel) {
    BoardSample s;
    s.t_s = t;
    s.gyro_radps = Vec3::Zero();
    s.accel_mps2 = accel;
    s.has_gyro = s.has_accel = true;
    return s;
  };
  ekf.update(sample(0.0, kG * Vec3(0.0, std::sin(delta), std::cos(delta))));  // initialises
  const Quat q0 = ekf.state().q_enu_from_board;
  ekf.update(sample(0.01, kG * Vec3(0.0, std::sin(delta), std::cos(delta))));  // starts the low-pass
  double worst = 0.0;
  for (int i = 2; i <= 300; ++i) {
    ekf.update(sample(0.01 * i, Vec3(0.0, 0.0, kG)));
    const AttitudeEkfState& s = ekf.state();
    // y = b0·x + s1 for the next input; with the next input "up" (world: q0·up) the
    // offset of s1 from its steady state for "up" is the first sample's remaining share.
    const Vec3 up_w = q0 * Vec3(0.0, 0.0, kG);
    const Vec3 first_w = q0 * (kG * Vec3(0.0, std::sin(delta), std::cos(delta)));
    const Vec3 s1_excess = s.acc_lp_s1 - (1.0 - s.acc_lp_b0) * up_w;
    const Vec3 share_s1_excess = s.acc_lp_share_s1 * (first_w - up_w);
    worst = std::max(worst, (s1_excess - share_s1_excess).norm() / (first_w - up_w).norm());
  }
  EXPECT_LT(worst, 1e-6);
  EXPECT_LT(ekf.state().acc_lp_share, 0.05);  // forgotten after 3 s (tau 1 s)
}

// A start in the middle of the motion with a large tilt error: the board turns (1 rad/s per
// axis) and sways (2 m/s²), and the filter's attitude starts 20° off in tilt (honestly: its
// tilt std says so). While the tilt is being found, the low-passed direction's error looks
// like a bias through J; the physical bound (±5 °/s, MPU-9250 datasheet) must hold the
// estimate inside it, and the bias must still converge to the true one.
struct BoundedRun {
  double max_abs_bias_radps = 0.0;  // largest |component| of the estimate after the start
  double bias_err_final_radps = 0.0;
  double bias_err_rms_radps = 0.0;  // after 30 s
  double tilt_rms_deg = 0.0;        // after 30 s
  std::uint32_t bound_hits = 0;
};

BoundedRun run_tilted_start(const AttitudeEkfParams& params, const Vec3& true_bias_radps, double tilt_error_rad) {
  SwayingBoard board;
  board.gyro_bias_radps = true_bias_radps;
  AttitudeEkf ekf(params);
  ekf.update(board.step(0.0));
  for (int i = 0; i < 20; ++i) ekf.update(board.step(0.01));  // the low-pass has started
  AttitudeEkfState st = ekf.state();
  st.q_enu_from_board = (quat_from_rotation_vector(Vec3(tilt_error_rad, 0.0, 0.0)) * st.q_enu_from_board).normalized();
  st.P(0, 0) = std::max(st.P(0, 0), tilt_error_rad * tilt_error_rad);
  st.P(1, 1) = std::max(st.P(1, 1), tilt_error_rad * tilt_error_rad);
  ekf.set_state(st);
  BoundedRun r;
  const CyclesRun run = run_cycles(board, ekf, 9000);
  r.max_abs_bias_radps = run.max_abs_bias_radps;
  r.tilt_rms_deg = run.tilt_rms_deg;
  r.bias_err_rms_radps = run.bias_err_rms_radps;
  r.bias_err_final_radps = (ekf.estimate().gyro_bias_radps - board.gyro_bias_radps).norm();
  r.bound_hits = ekf.estimate().bias_bound_hits;
  return r;
}

TEST(AttitudeEkfMotion, BiasStaysWithinThePhysicalBoundAndConverges) {
  AttitudeEkfParams bounded;
  AttitudeEkfParams unbounded;
  unbounded.gyro.bias_bound_radps = 0.0;
  const Vec3 bias(0.03, -0.025, 0.02);
  const double bound = bounded.gyro.bias_bound_radps;
  const BoundedRun with = run_tilted_start(bounded, bias, deg_to_rad(20.0));
  const BoundedRun without = run_tilted_start(unbounded, bias, deg_to_rad(20.0));
  std::printf(
      "20° tilted start: max |bias| bounded %.4f rad/s (%u refusals), unbounded %.4f; final bias error "
      "%.5f / %.5f rad/s; tilt RMS after 30 s %.3f / %.3f deg\n",
      with.max_abs_bias_radps, with.bound_hits, without.max_abs_bias_radps, with.bias_err_final_radps,
      without.bias_err_final_radps, with.tilt_rms_deg, without.tilt_rms_deg);
  EXPECT_GT(without.max_abs_bias_radps, bound) << "the scenario must provoke the runaway the bound is for";
  EXPECT_LE(with.max_abs_bias_radps, bound + 1e-12);
  EXPECT_GT(with.bound_hits, 0u);
  EXPECT_LT(with.bias_err_final_radps, 0.01);  // measured 0.0023 rad/s (unbounded 0.0063)
  EXPECT_LT(with.tilt_rms_deg, 4.0);           // measured 2.42° (unbounded 5.76°)
}

TEST(AttitudeEkfMotion, BoundDoesNotSlowHonestBiasLearning) {
  // A correct start. Measured: even so the unbounded estimate runs to the 0.35 rad/s clamp
  // under this rotation and sway (the low-passed sway seen through J), so the bound acts;
  // the refused corrections must learn the bias about as well as the unbounded filter, also
  // for a true bias of 3.4 °/s close to the 5 °/s bound.
  AttitudeEkfParams unbounded;
  unbounded.gyro.bias_bound_radps = 0.0;
  for (const Vec3& bias : {Vec3(0.03, -0.025, 0.02), Vec3(0.06, -0.02, 0.03)}) {
    const BoundedRun with = run_tilted_start(AttitudeEkfParams{}, bias, 0.0);
    const BoundedRun without = run_tilted_start(unbounded, bias, 0.0);
    std::printf(
        "correct start, bias %.3f rad/s: final error %.5f (bounded) / %.5f rad/s, RMS after 30 s %.5f / %.5f, "
        "max |bias| %.4f / %.4f, %u refusals\n",
        bias.norm(), with.bias_err_final_radps, without.bias_err_final_radps, with.bias_err_rms_radps,
        without.bias_err_rms_radps, with.max_abs_bias_radps, without.max_abs_bias_radps, with.bound_hits);
    EXPECT_LE(with.max_abs_bias_radps, AttitudeEkfParams{}.gyro.bias_bound_radps + 1e-12);
    // Over the last minute, not at one instant (a learned bias wanders within its noise): the
    // refusals may cost a little.
    EXPECT_LE(with.bias_err_rms_radps, 1.3 * without.bias_err_rms_radps);
    EXPECT_LT(with.bias_err_final_radps, 0.01);
  }
}

TEST(AttitudeEkfMotion, MagModelNoiseFollowsFieldSteadiness) {
  for (const double wobble : {0.0, 0.08}) {
    SwayingBoard board;
    board.rate_amp_radps = 0.0;
    board.sway_amp_mps2 = 0.0;
    board.gyro_bias_radps.setZero();
    board.field_wobble = wobble;
    AttitudeEkfParams p;
    p.mag.norm_tolerance = 0.2;  // the wobble must not count as a disturbance here
    AttitudeEkf ekf(p);
    ekf.update(board.step(0.0));
    for (int i = 0; i < 1000; ++i) ekf.update(board.step(0.01));
    const double model_std = ekf.state().mag_model_sigma_rad;
    if (wobble == 0.0) {
      EXPECT_LT(model_std, 2.0 * p.mag.model_min_sigma_rad) << "clean field";
      EXPECT_LT(rad_to_deg(attitude_error(ekf.estimate().q_world_from_board, board.q_true).heading_rad), 0.3);
    } else {
      // RMS of an 8 % sine is 5.7 %: gain 5 puts it at the 0.3 rad ceiling.
      EXPECT_GT(model_std, 0.2) << "fluctuating field";
    }
  }
}

// The bounded-motion model on the swaying board, whose sway (0.15 and 0.25 Hz, 2 m/s²) the
// 1 s low-pass lets through: the velocity and position it integrates stay bounded, so the tilt
// it would take for sway is refused. (The sway here reaches 2 m/s and 2 m, beyond the model's
// 0.5 m/s and 0.5 m: it helps even so.)
AttitudeEkfParams bounded_motion_params() { return fusion::bounded_motion_params(AttitudeEkfParams{}); }

TEST(AttitudeEkfMotion, BoundedMotionModelRefusesTheSwayTheLowPassTakesForTilt) {
  const MotionResult low_pass = run_swaying(AttitudeEkfParams{}, 90.0);
  const MotionResult bounded = run_swaying(bounded_motion_params(), 90.0);
  std::printf(
      "swaying board: tilt RMS after 30 s low-pass %.3f deg, bounded motion %.3f deg; bias error %.5f / %.5f "
      "rad/s\n",
      low_pass.tilt_rms_deg, bounded.tilt_rms_deg, low_pass.bias_err_final_radps, bounded.bias_err_final_radps);
  // Measured 1.171° against 2.616° (1.14° against 2.71° before the sixth session's filter
  // changes).
  EXPECT_LT(bounded.tilt_rms_deg, 0.6 * low_pass.tilt_rms_deg);
  EXPECT_LT(bounded.bias_err_final_radps, 0.01);
}

// A level board that accelerates at 2 m/s² along x for 20 s (to 40 m/s: a vehicle driving
// off) and then cruises: the velocity is not sway, and the model must let go of it instead of
// tilting the attitude to make it vanish.
struct DriveOffRun {
  double max_tilt_deg = 0.0;    // during the acceleration
  double final_tilt_deg = 0.0;  // 20 s into the cruise
  std::uint32_t motion_resets = 0;
};

DriveOffRun run_drive_off(const AttitudeEkfParams& params) {
  DriveOffBoard drive;
  AttitudeEkf ekf(params);
  ekf.update(drive.board.step(0.0));
  DriveOffRun r;
  for (int i = 0; i < 6000; ++i) {
    ekf.update(drive.step());
    const double tilt = drive.tilt_deg(ekf.estimate().q_world_from_board);
    if (drive.accelerating()) r.max_tilt_deg = std::max(r.max_tilt_deg, tilt);
    r.final_tilt_deg = tilt;
  }
  r.motion_resets = ekf.estimate().motion_resets;
  return r;
}

TEST(AttitudeEkfMotion, BoundedMotionModelLetsGoOfAVelocityThatIsNotSway) {
  const DriveOffRun low_pass = run_drive_off(AttitudeEkfParams{});
  const DriveOffRun bounded = run_drive_off(bounded_motion_params());
  AttitudeEkfParams never_forgets = bounded_motion_params();
  never_forgets.bounded.reset_sigma = 1e9;
  never_forgets.accel.max_rejection_time_s = 0.0;  // the tilt recovery would rescue it later: forgetting alone
  const DriveOffRun held = run_drive_off(never_forgets);
  std::printf(
      "20 s at 2 m/s^2: max tilt low-pass %.2f, bounded %.2f (%u resets), never forgetting %.2f deg; 20 s "
      "later %.3f / %.3f / %.3f deg\n",
      low_pass.max_tilt_deg, bounded.max_tilt_deg, bounded.motion_resets, held.max_tilt_deg, low_pass.final_tilt_deg,
      bounded.final_tilt_deg, held.final_tilt_deg);
  EXPECT_GT(bounded.motion_resets, 0u);
  EXPECT_EQ(low_pass.motion_resets, 0u);
  // Measured: 9.21° (low-pass), 8.76° (9 resets), 7.91° (never forgetting) at most while
  // accelerating; 20 s into the cruise 1.308°, 0.009° and 0.469° (9.10°, 8.46°, 7.48° and 1.41°,
  // 0.006°, 0.62° before the sixth session's filter changes).
  EXPECT_LT(bounded.max_tilt_deg, 1.2 * low_pass.max_tilt_deg);
  EXPECT_LT(bounded.final_tilt_deg, 0.1);
  EXPECT_GT(held.final_tilt_deg, 10.0 * bounded.final_tilt_deg) << "the scenario must show what forgetting is for";
}

// Still, with the turn-on bias unknown: until the rest detector fires (1.5 s) both models drift
// by the bias (measured: 1.73° bounded, 2.06° low-pass at most); from then on the zero-velocity
// update holds the tilt (measured 0.034° at most after 2.5 s, against 0.36° low-passed).
TEST(AttitudeEkfMotion, BoundedMotionModelHoldsAStillBoardAndMeasuresZeroVelocity) {
  SwayingBoard board;
  board.rate_amp_radps = 0.0;
  board.sway_amp_mps2 = 0.0;
  AttitudeEkf ekf(bounded_motion_params());
  AttitudeEkf low_pass(AttitudeEkfParams{});
  const BoardSample first = board.step(0.0);
  ekf.update(first);
  low_pass.update(first);
  double max_tilt_deg = 0.0, max_tilt_low_pass_deg = 0.0;  // after 2.5 s
  for (int i = 0; i < 3000; ++i) {
    const BoardSample s = board.step(0.01);
    ekf.update(s);
    low_pass.update(s);
    if (board.t_s < 2.5) continue;
    const auto tilt_deg = [&](const AttitudeEkf& f) {
      return rad_to_deg(attitude_error(f.estimate().q_world_from_board, board.q_true).inclination_rad);
    };
    max_tilt_deg = std::max(max_tilt_deg, tilt_deg(ekf));
    max_tilt_low_pass_deg = std::max(max_tilt_low_pass_deg, tilt_deg(low_pass));
  }
  std::printf("still board, after 2.5 s: max tilt %.3f deg (low-pass %.3f)\n", max_tilt_deg, max_tilt_low_pass_deg);
  EXPECT_TRUE(ekf.estimate().at_rest);
  EXPECT_LT(ekf.state().motion.velocity_xy_mps.norm(), 0.01);
  EXPECT_LT(max_tilt_deg, 0.1);
  EXPECT_LT(max_tilt_deg, max_tilt_low_pass_deg);
  EXPECT_LT((ekf.estimate().gyro_bias_radps - board.gyro_bias_radps).norm(), 0.002);
}

// The accelerometer low-pass's start-up share decays by a constant factor a sample: left alone
// it reaches the subnormal range after about 70 000 samples (12 min at 100 Hz) and stays there
// (the smallest subnormal times the factor rounds back to itself), and arithmetic on subnormals
// is slow on x86 (the free filter's update 341 → 390 ns on this input). It is held at exactly 0
// once negligible.
TEST(AttitudeEkfMotion, TheLowPassStartShareEndsAtZeroNotInTheSubnormals) {
  SwayingBoard board;
  AttitudeEkf ekf(AttitudeEkfParams{});
  for (int i = 0; i < 90000; ++i) ekf.update(board.step(i == 0 ? 0.0 : 0.01));
  const AttitudeEkfState& s = ekf.state();
  ASSERT_TRUE(s.acc_lp_valid);
  EXPECT_EQ(s.acc_lp_share, 0.0);
  EXPECT_EQ(s.acc_lp_share_s1, 0.0);
  EXPECT_EQ(s.acc_lp_share_s2, 0.0);
  for (int k = 0; k < kEkfStates * kEkfStates; ++k) EXPECT_NE(std::fpclassify(s.P.data()[k]), FP_SUBNORMAL) << k;
  EXPECT_LT(rad_to_deg(attitude_error(ekf.estimate().q_world_from_board, board.q_true).total_rad), 2.0);
}

}  // namespace
}  // namespace imu::fusion
