// The attitude filter and the age of its readings, on synthetic signals generated here:
// the kept steps give the attitude of a reading's instant exactly, a delayed reading fused
// with its age costs nothing, a wrong age costs what the arithmetic says (rate × error), the
// field's age error and the accelerometer's delay error are learned, and the reported
// covariance never claims more than the error.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <vector>
#include <random>

#include "fusion/attitude_ekf.hpp"
#include "fusion/attitude_ekf_history.hpp"
#include "fusion/attitude_error.hpp"
#include "fusion/rotation.hpp"
#include "tests/fusion/motion_boards.hpp"
#include "tests/support/rotation_vector.hpp"
#include "tests/support/sensor_constants.hpp"

namespace imu::fusion {
namespace {

double quat_distance(const Quat& a, const Quat& b) { return 2.0 * std::acos(std::min(1.0, std::abs(a.dot(b)))); }

TEST(AttitudeHistory, AnInstantInsideTheKeptStepsIsTurnedBackByExactlyThoseSteps) {
  AttitudeHistory h;
  const Vec3 step1(0.0, 0.0, 0.02);   // 2 rad/s about z for 10 ms
  const Vec3 step2(0.03, 0.0, 0.0);   // 3 rad/s about x for 10 ms
  const Vec3 step3(0.0, -0.01, 0.0);  // -2 rad/s about y for 5 ms
  h.push(0.010, step1);
  h.push(0.010, step2);
  h.push(0.005, step3);
  // 17.5 ms back: all of step 3, all of step 2, and the last quarter of step 1.
  const Quat expected = quat_exp(-step3) * quat_exp(-step2) * quat_exp(-0.25 * step1);
  EXPECT_LT(quat_distance(h.then_from_now(0.0175, Vec3::Zero()), expected), 1e-15);
  // Inside the newest step: a part of it in proportion.
  EXPECT_LT(quat_distance(h.then_from_now(0.002, Vec3::Zero()), quat_exp(-0.4 * step3)), 1e-15);
  EXPECT_LT(quat_distance(h.then_from_now(0.0, Vec3(1, 2, 3)), Quat::Identity()), 1e-15);
  // Beyond the kept steps: the rest along the oldest step's rate (2 rad/s about z).
  const Quat beyond = quat_exp(-step3) * quat_exp(-step2) * quat_exp(-step1) * quat_exp(Vec3(0.0, 0.0, -2.0 * 0.005));
  EXPECT_LT(quat_distance(h.then_from_now(0.030, Vec3::Zero()), beyond), 1e-15);
}

TEST(AttitudeHistory, KeepsTheNewestStepsAndFallsBackToTheGivenRateWhenEmpty) {
  AttitudeHistory h;
  const Vec3 fallback(0.0, 0.5, 0.0);
  EXPECT_LT(quat_distance(h.then_from_now(0.01, fallback), quat_exp(-0.01 * fallback)), 1e-15);
  for (int i = 0; i < 3 * kAttitudeHistorySteps; ++i) h.push(0.01, Vec3(0.001 * i, 0.0, 0.0));
  EXPECT_EQ(h.size(), kAttitudeHistorySteps);
  // The newest two steps were i = 3N-1 and 3N-2.
  const int n = 3 * kAttitudeHistorySteps;
  const Quat expected = quat_exp(Vec3(-0.001 * (n - 1), 0, 0)) * quat_exp(Vec3(-0.001 * (n - 2), 0, 0));
  EXPECT_LT(quat_distance(h.then_from_now(0.02, fallback), expected), 1e-15);
  h.clear();
  EXPECT_EQ(h.size(), 0);
}

// A board turning about the vertical with a rate that flips sign every step (so the rate of the
// newest step says nothing about the one before), exact sensors, the field read `field_age_steps`
// steps after it was measured. Returns the largest heading error after the first second.
double zigzag_heading_error_deg(int field_age_steps, double told_age_s) {
  AttitudeEkfParams params;
  params.gyro.delay_s = -1.0;  // each reading is the rate of the step that ends at it
  params.mag.age_s = told_age_s;
  params.mag.age_sigma_s = 0.0;  // the age as told
  AttitudeEkf ekf(params);
  const double dt = 0.01;
  std::vector<Quat> past{Quat::Identity()};
  double worst = 0.0;
  for (int i = 0; i < 500; ++i) {
    const double rate = i < 100 ? 0.0 : ((i % 2 == 0) ? 3.0 : -1.0);
    const Vec3 w(0.0, 0.0, rate);
    past.push_back((past.back() * test::quat_from_rotation_vector(w * dt)).normalized());
    const Quat& q_now = past.back();
    const Quat& q_field = past[past.size() - 1 - static_cast<std::size_t>(std::min<int>(field_age_steps, i))];
    BoardSample s;
    s.t_s = i * dt;
    s.gyro_radps = w;
    s.accel_mps2 = q_now.conjugate() * Vec3(0, 0, test::kG);
    s.field_uT = q_field.conjugate() * kMotionFieldEnu_uT;
    s.has_gyro = s.has_accel = s.has_mag = true;
    ekf.update(s);
    if (i > 100)
      worst = std::max(worst, rad_to_deg(attitude_error(ekf.estimate().q_world_from_board, q_now).heading_rad));
  }
  return worst;
}

TEST(AttitudeEkf, ADelayedFieldIsComparedWithTheAttitudeOfItsInstant) {
  // Two steps old: the attitude 20 ms back is two zig-zag steps back, which only the kept steps
  // know (turning back along the newest rate would miss by the two steps' difference).
  EXPECT_LT(zigzag_heading_error_deg(2, 0.02), 1e-6);
  EXPECT_LT(zigzag_heading_error_deg(1, 0.01), 1e-6);
  // Told nothing, the filter compares the field with the wrong attitude.
  EXPECT_GT(zigzag_heading_error_deg(2, 0.0), 1e-3);
}

// Steady inclination error of a board rolling at `rate` rad/s about its x axis whose
// accelerometer is read `true_delay_s` after it measured, fused as `told_delay_s` old.
double rolling_tilt_error_rad(double rate, double true_delay_s, double told_delay_s) {
  AttitudeEkfParams params;
  params.use_magnetometer = false;
  params.gyro.delay_s = -1.0;
  params.accel.delay_s = told_delay_s;
  AttitudeEkf ekf(params);
  const double dt = 0.005;
  const Vec3 w(rate, 0.0, 0.0);
  double error = 0.0;
  for (int i = 0; i < 12000; ++i) {  // 60 s
    const double t = i * dt;
    const Quat q_now = test::quat_from_rotation_vector(w * t);
    const Quat q_meas = test::quat_from_rotation_vector(w * (t - true_delay_s));
    BoardSample s;
    s.t_s = t;
    s.gyro_radps = w;
    s.accel_mps2 = q_meas.conjugate() * Vec3(0, 0, test::kG);
    s.has_gyro = s.has_accel = true;
    ekf.update(s);
    error = attitude_error(ekf.estimate().q_world_from_board, q_now).inclination_rad;
  }
  return error;
}

TEST(AttitudeEkf, AnAccelerometerDelayErrorTiltsTheEstimateByTheRateTimesTheError) {
  // Rolling about a fixed axis, the specific force turned with an attitude δ too late is gravity
  // tilted by ω·δ about that axis, every sample alike: the filter ends tilted by exactly that.
  const double rate = 1.0;
  EXPECT_LT(rolling_tilt_error_rad(rate, 0.005, 0.005), 1e-6);
  for (double error_s : {0.005, -0.005, 0.010}) {
    const double expected = rate * std::abs(error_s);
    EXPECT_NEAR(rolling_tilt_error_rad(rate, 0.005, 0.005 + error_s), expected, 0.05 * expected) << error_s;
  }
}

// The attitude 12 ms before the newest of `past` (one a 10 ms step): between the attitudes one
// and two steps back. A field read then is 12 ms old.
Quat attitude_12ms_before_newest(const std::vector<Quat>& past) {
  return past[past.size() - 2].slerp(0.2, past[past.size() - 3]);
}

TEST(AttitudeEkf, LearnsTheFieldsAgeErrorWhileTheFieldTurns) {
  // A board turning at up to 2 rad/s whose field is 12 ms old, fused as 5 ms old: the age error
  // (7 ms) is learned, and the heading error drops by more than half.
  auto run = [](double told_age_s, double age_sigma_s, double* learned_s) {
    SwayingBoard board;
    board.rate_amp_radps = 2.0;
    board.sway_amp_mps2 = 0.0;
    AttitudeEkfParams params;
    params.gyro.delay_s = -1.0;
    params.mag.age_s = told_age_s;
    params.mag.age_sigma_s = age_sigma_s;
    AttitudeEkf ekf(params);
    std::vector<Quat> past;
    double sum = 0.0;
    int n = 0;
    for (int i = 0; i < 12000; ++i) {  // 120 s, scored over the last 30 s
      BoardSample s = board.step(0.01);
      past.push_back(board.q_true);
      if (past.size() >= 3) s.field_uT = attitude_12ms_before_newest(past).conjugate() * kMotionFieldEnu_uT;
      ekf.update(s);
      if (i >= 9000) {
        sum += std::pow(attitude_error(ekf.estimate().q_world_from_board, board.q_true).heading_rad, 2);
        ++n;
      }
    }
    if (learned_s != nullptr) *learned_s = told_age_s + ekf.state().mag_age_offset_s;
    return std::sqrt(sum / n);
  };
  double learned_s = 0.0;
  const double told_right = run(0.012, 0.0, nullptr);
  const double told_wrong_fixed = run(0.005, 0.0, nullptr);
  const double told_wrong_learned = run(0.005, 0.005, &learned_s);
  EXPECT_NEAR(learned_s, 0.012, 0.001);
  EXPECT_LT(told_right, 0.5 * told_wrong_fixed);
  EXPECT_LT(told_wrong_learned, 0.5 * told_wrong_fixed);
}

// A reading sampled δ later than its delay states is the rate of that instant, off by ω̇·δ: on
// a board whose rate changes fast that is rate noise the white figure does not hold. Filters fed
// the same turning board's readings, exact or sampled at instants uniform within ±0.5 ms (a
// hold of one 1 kHz output period), and nothing else: the attitude they part by is the
// instants' doing alone, and its spread over the trials is what the covariance added by
// gyro_time_var_s2 says, about each world axis.
TEST(AttitudeEkf, AReadingsUncertainInstantAddsTheAttitudeNoiseItCauses) {
  const auto true_rate = [](double t) {
    return Vec3(5.0 * std::sin(kTwoPi * 1.5 * t), 4.0 * std::cos(kTwoPi * 1.1 * t), 3.0 * std::sin(kTwoPi * 0.7 * t));
  };
  const double hold_s = 1e-3;
  const double time_var = hold_s * hold_s / 12.0;  // uniform over the hold
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> instant(-0.5 * hold_s, 0.5 * hold_s);
  const int trials = 400, steps = 100;
  Vec3 spread = Vec3::Zero();  // Σ d² per world axis
  Mat3 added = Mat3::Zero();   // Σ (P_jittered − P_exact), attitude block
  for (int trial = 0; trial < trials; ++trial) {
    AttitudeEkfParams params;
    params.gyro.noise_sigma_radps = 1e-9;
    AttitudeEkf exact(params), jittered(params);
    exact.initialise(Vec3(0, 0, test::kG), &kMotionFieldEnu_uT);
    jittered.initialise(Vec3(0, 0, test::kG), &kMotionFieldEnu_uT);
    for (int i = 1; i <= steps; ++i) {
      const double t = i * test::kDt;
      ASSERT_TRUE(exact.predict(true_rate(t), test::kDt, 1e-18));
      ASSERT_TRUE(jittered.predict(true_rate(t + instant(rng)), test::kDt, 1e-18, time_var));
    }
    const Vec3 d =
        rotation_vector(jittered.estimate().q_world_from_board * exact.estimate().q_world_from_board.conjugate());
    spread += d.cwiseProduct(d);
    added += jittered.state().P.topLeftCorner<3, 3>() - exact.state().P.topLeftCorner<3, 3>();
  }
  for (int a = 0; a < 3; ++a) {
    const double measured = spread[a] / trials, predicted = added(a, a) / trials;
    std::printf("axis %d: spread %.3g rad², added to P %.3g rad²\n", a, measured, predicted);
    EXPECT_GT(predicted, 0.0) << a;
    EXPECT_NEAR(measured / predicted, 1.0, 0.25) << a;  // 400 trials: the spread's own σ about 7 %
  }
}

TEST(AttitudeEkf, ReportedAttitudeCovarianceNeverClaimsMoreThanTheErrorOnATurningBoard) {
  // RMS error over RMS reported σ about each world axis: never above 1.4 (a filter that claims
  // more than it knows misleads every node downstream). A board turning about all axes with
  // white sensor noise and a gyro bias to learn, no linear acceleration. The free model allows
  // for hand-held jitter this board has not, so its tilt σ is cautious; the heading's follows,
  // as the field's heading carries the tilt error through the dip (tan 65.6° ≈ 2.2).
  SwayingBoard board;
  board.sway_amp_mps2 = 0.0;
  AttitudeEkfParams params;
  params.gyro.delay_s = 0.005;            // the board's reading is the rate of the step's middle
  params.accel.bias_residual_mps2 = 0.0;  // its sensors have no calibration residual
  params.mag.heading_residual_rad = 0.0;
  params.gyro.scale_residual = 0.0;
  AttitudeEkf ekf(params);
  AttitudeSigmaRatioAccumulator acc;
  for (int i = 0; i < 24000; ++i) {  // 240 s, scored after the bias is learned (60 s)
    ekf.update(board.step(0.01));
    if (i < 6000) continue;
    const AttitudeEstimate e = ekf.estimate();
    acc.add(e.q_world_from_board, board.q_true, e.attitude_covariance_rad2.diagonal().cwiseMax(0.0).cwiseSqrt());
  }
  const std::array<double, 3> ratio = acc.result().axis;
  std::printf("error / sigma: x %.2f y %.2f z %.2f\n", ratio[0], ratio[1], ratio[2]);
  for (int a = 0; a < 3; ++a) {
    EXPECT_LT(ratio[a], 1.4) << a;
    EXPECT_GT(ratio[a], 0.1) << a;  // cautious, not blind
  }
}

TEST(AttitudeEkf, ASteadyTurnLeavesHeadingAndFieldAgeAmbiguousAndTheHeadingSigmaSaysSo) {
  // A board spinning about the vertical at a steady 2 rad/s, wobbling a little in tilt, whose
  // field is 12 ms old but said to be 5 ms: a wrong age then turns the field's heading by a
  // near-constant 14 mrad, which the heading's own error explains as well as the age's. The
  // filter cannot tell them apart, and its reported heading σ must say so: RMS error over RMS σ
  // about the vertical at most 1.4 over the last minute of two (an age estimate kept out of P
  // gave 4.6).
  std::mt19937 rng(7);
  std::normal_distribution<double> n01(0.0, 1.0);
  const auto noise = [&](double sigma) { return Vec3(sigma * test::draw_vec3(n01, rng)); };
  const auto world_rate = [](double t) {
    return Vec3(0.2 * std::sin(kTwoPi * 0.3 * t), 0.2 * std::cos(kTwoPi * 0.2 * t), 2.0);
  };
  const Vec3 bias_radps(0.01, -0.01, 0.01);
  AttitudeEkfParams params;
  params.gyro.delay_s = -1.0;  // each reading is the rate of the interval ending at it
  params.mag.age_s = 0.005;
  params.mag.age_sigma_s = 0.005;
  params.accel.bias_residual_mps2 = 0.0;  // exact sensors: only P is published
  params.mag.heading_residual_rad = 0.0;
  params.gyro.scale_residual = 0.0;
  AttitudeEkf ekf(params);
  AttitudeSigmaRatioAccumulator acc;
  Quat q_true = Quat::Identity();
  std::vector<Quat> past;
  for (int i = 0; i < 12000; ++i) {
    const double t = 0.01 * i;
    const Vec3 w = world_rate(t + 0.005);
    const Quat q_before = q_true;
    q_true = (quat_exp(0.01 * w) * q_true).normalized();
    past.push_back(q_true);
    BoardSample s;
    s.t_s = t + 0.01;
    s.has_gyro = s.has_accel = s.has_mag = true;
    s.gyro_radps = q_before.conjugate() * w + bias_radps + noise(0.002);
    s.accel_mps2 = q_true.conjugate() * Vec3(0.0, 0.0, test::kG) + noise(0.03);
    const Quat q_field = past.size() >= 3 ? attitude_12ms_before_newest(past) : q_true;
    s.field_uT = q_field.conjugate() * kMotionFieldEnu_uT + noise(0.5);
    ekf.update(s);
    if (i < 6000) continue;
    const AttitudeEstimate e = ekf.estimate();
    acc.add(e.q_world_from_board, q_true, e.attitude_covariance_rad2.diagonal().cwiseMax(0.0).cwiseSqrt());
  }
  const std::array<double, 3> ratio = acc.result().axis;
  std::printf("error / sigma: x %.2f y %.2f z %.2f\n", ratio[0], ratio[1], ratio[2]);
  EXPECT_LT(ratio[2], 1.4);
  EXPECT_GT(ratio[2], 0.1);  // cautious, not blind
}

// The swaying, turning board (brisk turns, little sway) under the bounded-motion model, its
// accelerometer read one 10 ms step after it measured and fused as `told_delay_s` old, with
// that delay's uncertainty `delay_sigma_s`. The RMS tilt error after 20 s, and the delay the
// filter ends with.
struct DelayRun {
  double tilt_rms_deg = 0.0;
  double delay_in_use_s = 0.0;
};
DelayRun swaying_with_delayed_accel(double told_delay_s, double delay_sigma_s) {
  SwayingBoard board;
  board.rate_amp_radps = 2.0;
  board.sway_amp_mps2 = 0.2;
  AttitudeEkfParams params;
  params.bounded.enabled = true;
  params.gyro.delay_s = -1.0;  // each reading the rate of the step that ends at it
  params.mag.age_s = 0.0;      // the field of the timestamp's instant, as told
  params.mag.age_sigma_s = 0.0;
  params.accel.delay_s = told_delay_s;
  params.accel.delay_sigma_s = delay_sigma_s;
  AttitudeEkf ekf(params);
  constexpr double kStep_s = 0.01;
  double sum2 = 0.0;
  long n = 0;
  while (board.t_s < 120.0) {
    const Quat q_then = board.q_true;
    const Vec3 lin_then = board.lin_world(board.t_s);
    BoardSample s = board.step(kStep_s);
    s.accel_mps2 = q_then.conjugate() * (Vec3(0, 0, test::kG) + lin_then) + board.noise(0.03);
    ekf.update(s);
    if (board.t_s < 20.0) continue;
    const double e = rad_to_deg(attitude_error(ekf.estimate().q_world_from_board, board.q_true).inclination_rad);
    sum2 += e * e;
    ++n;
  }
  return {std::sqrt(sum2 / static_cast<double>(n)), ekf.state().accel_delay_offset_s + told_delay_s};
}

TEST(AttitudeEkf, AnAccelerometerDelayToldFiveMillisecondsWrongCostsLittleOnceItsErrorIsAState) {
  // Turning at up to 2 rad/s with little sway, a force turned with an attitude 5 ms off tilts the
  // world by up to 0.6°, and the bounded model takes the velocity that gives for tilt. With the
  // delay's uncertainty declared, its error is a state the same velocity corrects. Measured: RMS
  // 0.41° / 0.46° declared exact, 0.29° / 0.32° learned (0.28° told right), delay 9.7 / 10.2 ms.
  const DelayRun right_exact = swaying_with_delayed_accel(0.010, 0.0);
  const DelayRun right = swaying_with_delayed_accel(0.010, 0.003);
  std::printf("  delay as it is: tilt RMS %.3f° (declared exact) %.3f° (sigma 3 ms)\n", right_exact.tilt_rms_deg,
              right.tilt_rms_deg);
  EXPECT_LT(right.tilt_rms_deg, 1.1 * right_exact.tilt_rms_deg);
  for (const double told : {0.005, 0.015}) {
    const DelayRun exact = swaying_with_delayed_accel(told, 0.0);
    const DelayRun learned = swaying_with_delayed_accel(told, 0.003);
    std::printf("  told %.0f ms: tilt RMS %.3f° (declared exact) %.3f° (sigma 3 ms), delay in use %.1f ms\n",
                told * 1e3, exact.tilt_rms_deg, learned.tilt_rms_deg, learned.delay_in_use_s * 1e3);
    EXPECT_LT(learned.tilt_rms_deg, 0.8 * exact.tilt_rms_deg) << told;
    EXPECT_LT(std::abs(learned.delay_in_use_s - 0.010), 0.5 * std::abs(told - 0.010)) << told;
  }
}

}  // namespace
}  // namespace imu::fusion
