// The attitude EKF on synthetic signals generated here (no simulator): known answers for
// initialisation, integration, bias learning, heading updates (the dip's are in
// attitude_ekf_dip_test.cpp), disturbance rejection, save/restore and timing guards.
#include "fusion/attitude_ekf.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <vector>

#include "fusion/attitude_error.hpp"
#include "fusion/rotation.hpp"
#include "tests/support/random_draws.hpp"
#include "tests/support/rotation_vector.hpp"
#include "tests/support/sensor_constants.hpp"

namespace imu::fusion {
namespace {

const Vec3 kFieldEnu_uT(0.0, 20.0, -44.0);  // 48 µT, dip 65.6°, pointing north
using test::kG;

using test::quat_from_rotation_vector;

Quat from_ypr_deg(double yaw, double pitch, double roll) {
  return Quat(rotation_from_yaw_pitch_roll(deg_to_rad(yaw), deg_to_rad(pitch), deg_to_rad(roll)));
}

double deg(double rad) { return rad_to_deg(rad); }

// A board following q(t) with rate w(t) (board axes), read by sensors with white noise,
// a constant gyro bias and an optional field disturbance.
struct SyntheticBoard {
  Quat q_true = Quat::Identity();
  Vec3 gyro_bias_radps = Vec3::Zero();
  double gyro_noise = 0.0017, accel_noise = 0.03, mag_noise = 0.5;
  std::function<Vec3(double)> rate_radps = [](double) { return Vec3::Zero(); };
  std::function<Vec3(double, const Vec3&)> field_world = [](double, const Vec3& f) { return f; };
  std::mt19937 rng{42};
  std::normal_distribution<double> n01{0.0, 1.0};
  double t_s = 0.0;

  Vec3 noise(double sigma) { return sigma * imu::test::draw_vec3(n01, rng); }

  // Advances by dt (exact rotation for the rate at the step midpoint) and returns the sample.
  BoardSample step(double dt) {
    const Vec3 w = rate_radps(t_s + 0.5 * dt);
    q_true = (q_true * quat_from_rotation_vector(w * dt)).normalized();
    t_s += dt;
    BoardSample s;
    s.t_s = t_s;
    s.gyro_radps = w + gyro_bias_radps + noise(gyro_noise);
    s.accel_mps2 = q_true.conjugate() * Vec3(0, 0, kG) + noise(accel_noise);
    s.field_uT = q_true.conjugate() * field_world(t_s, kFieldEnu_uT) + noise(mag_noise);
    s.has_gyro = s.has_accel = s.has_mag = true;
    return s;
  }
  BoardSample first_sample() {
    BoardSample s = step(0.0);
    return s;
  }
};

AttitudeErrorRad error_of(const AttitudeEkf& ekf, const Quat& q_true) {
  return attitude_error(ekf.estimate().q_world_from_board, q_true);
}

TEST(AttitudeEkf, StaticBoardIsRightFromTheFirstSampleAndStays) {
  const double orientations[][3] = {{0, 0, 0}, {90, 0, 0}, {-135, 20, -30}, {45, -60, 10}, {10, 5, 175}};
  for (const auto& ypr : orientations) {
    SyntheticBoard board;
    board.q_true = from_ypr_deg(ypr[0], ypr[1], ypr[2]);
    AttitudeEkf ekf;
    ekf.update(board.first_sample());
    ASSERT_TRUE(ekf.estimate().initialised);
    // One noisy sample: tilt within ~0.5°, heading within what one noisy field sample allows.
    EXPECT_LT(deg(error_of(ekf, board.q_true).inclination_rad), 0.5) << ypr[0] << "," << ypr[1];
    EXPECT_LT(deg(error_of(ekf, board.q_true).heading_rad), 3.0) << ypr[0] << "," << ypr[1];
    double worst_deg = 0.0;
    for (int i = 0; i < 1000; ++i) {  // 10 s at 100 Hz
      ekf.update(board.step(0.01));
      worst_deg = std::max(worst_deg, deg(error_of(ekf, board.q_true).total_rad));
    }
    EXPECT_LT(worst_deg, 3.0) << "no settling transient";
    EXPECT_LT(deg(error_of(ekf, board.q_true).total_rad), 1.0);
    EXPECT_TRUE(ekf.estimate().at_rest);
    EXPECT_EQ(ekf.estimate().reset_counter, 0u);
  }
}

// RMS inclination error over the last half of 30 s of a board rolling at 2 rad/s about its x
// axis whose accelerometer reading is 10 ms old (one sample), fused with accel.delay_s.
double rolling_board_tilt_error_deg(double accel_delay_s) {
  AttitudeEkfParams params;
  params.use_magnetometer = false;
  params.gyro.delay_s = 0.0;
  params.accel.delay_s = accel_delay_s;
  AttitudeEkf ekf(params);
  const double dt = 0.01;
  const Vec3 rate(2.0, 0.0, 0.0);
  Quat q_true = Quat::Identity();
  Quat q_before = q_true;  // the attitude one sample earlier, when the accelerometer measured
  double sum_sq = 0.0;
  int count = 0;
  for (int i = 0; i < 3000; ++i) {
    BoardSample s;
    s.t_s = i * dt;
    s.gyro_radps = rate;
    s.accel_mps2 = q_before.conjugate() * Vec3(0, 0, kG);
    s.has_gyro = s.has_accel = true;
    ekf.update(s);
    if (i >= 1500) {
      sum_sq += std::pow(error_of(ekf, q_true).inclination_rad, 2);
      ++count;
    }
    q_before = q_true;
    q_true = (q_true * quat_from_rotation_vector(rate * dt)).normalized();
  }
  return deg(std::sqrt(sum_sq / count));
}

TEST(AttitudeEkf, AnAccelerometerDelayTheFilterIsToldOfCostsNoTilt) {
  // Told nothing, the filter compares each specific force with the attitude one sample too
  // late: 2 rad/s x 10 ms = 1.15 deg of direction error, part of which it learns as tilt.
  const double untold_deg = rolling_board_tilt_error_deg(0.0);
  const double told_deg = rolling_board_tilt_error_deg(0.01);
  EXPECT_GT(untold_deg, 0.2);
  EXPECT_LT(told_deg, 0.25 * untold_deg);
}

TEST(AttitudeEkf, WrongHeadingIsCorrectedByTheMagnetometer) {
  for (double wrong_deg : {30.0, 90.0, 179.0, -120.0}) {
    SyntheticBoard board;
    board.q_true = from_ypr_deg(20, 10, -5);
    AttitudeEkf ekf;
    ekf.update(board.first_sample());
    // Plant a wrong heading with a confident covariance: the gate refuses the field at
    // first, then the filter must admit it is lost and re-acquire.
    AttitudeEkfState st = ekf.state();
    st.q_enu_from_board =
        (Quat(Eigen::AngleAxisd(deg_to_rad(wrong_deg), Vec3::UnitZ())) * st.q_enu_from_board).normalized();
    ekf.set_state(st);
    ASSERT_GT(deg(error_of(ekf, board.q_true).heading_rad), std::abs(wrong_deg) - 1.0);
    for (int i = 0; i < 3000; ++i) ekf.update(board.step(0.01));  // 30 s
    EXPECT_LT(deg(error_of(ekf, board.q_true).heading_rad), 2.0) << wrong_deg;
    EXPECT_LT(deg(error_of(ekf, board.q_true).inclination_rad), 1.0) << wrong_deg;
    if (std::abs(wrong_deg) >= 90.0) {
      EXPECT_GT(ekf.estimate().reset_counter, 0u) << "re-acquisition is a jump and must be counted";
    }
  }
}

// use_magnetometer false (fusion.use_magnetometer): a 6-axis filter starts from the first
// accelerometer sample alone and never takes its heading from the field, which here points
// 20° away from where the board's start heading (zero) says.
TEST(AttitudeEkf, SixAxisStartsWithoutAFieldAndNeverTakesItsHeadingFromIt) {
  AttitudeEkfParams six_axis;
  six_axis.use_magnetometer = false;
  SyntheticBoard board;
  board.q_true = from_ypr_deg(20, 10, -5);
  AttitudeEkf ekf(six_axis);
  ekf.update(board.first_sample());
  ASSERT_TRUE(ekf.estimate().initialised);
  for (int i = 0; i < 1000; ++i) ekf.update(board.step(0.01));  // 10 s
  EXPECT_LT(deg(error_of(ekf, board.q_true).inclination_rad), 0.5);
  EXPECT_NEAR(deg(error_of(ekf, board.q_true).heading_rad), 20.0, 1.0);
  EXPECT_TRUE(ekf.estimate().mag_unused);
  // The same board with the field fused: the heading is the field's.
  SyntheticBoard board9;
  board9.q_true = board.q_true;
  AttitudeEkf nine_axis;
  nine_axis.update(board9.first_sample());
  for (int i = 0; i < 1000; ++i) nine_axis.update(board9.step(0.01));
  EXPECT_LT(deg(error_of(nine_axis, board9.q_true).heading_rad), 2.0);
}

// Started while accelerating (a restart on a moving vehicle): the first samples carry 6 m/s²
// of linear acceleration, so the tilt, and the field's dip seen through it, start 30° off.
// The home dip is learned through that tilt; the fields that follow must correct it rather
// than all look disturbed. (Here the filter manages that without the home dip's uncertainty
// too; the run where it did not, a heading locked 30-56° off for 100 s, is end to end in
// SimulateCommand.SlowLargeMotionStartedAbruptlyKeepsTheAttitude.)
TEST(AttitudeEkf, StartedUnderAccelerationLearnsTheTrueDipAndHeading) {
  SyntheticBoard board;
  board.q_true = from_ypr_deg(40, 5, -3);
  board.rate_radps = [](double t) { return Vec3(0.0, 0.0, 0.2 * std::sin(0.5 * t)); };
  AttitudeEkf ekf;
  for (int i = 0; i < 3000; ++i) {  // 30 s
    BoardSample s = i == 0 ? board.first_sample() : board.step(0.01);
    if (board.t_s < 1.0) s.accel_mps2 += board.q_true.conjugate() * Vec3(6.0, 0.0, 0.0);
    ekf.update(s);
    if (i == 0) {
      ASSERT_GT(deg(error_of(ekf, board.q_true).inclination_rad), 20.0) << "the start must be wrong";
    }
  }
  EXPECT_LT(deg(error_of(ekf, board.q_true).inclination_rad), 1.0);
  EXPECT_LT(deg(error_of(ekf, board.q_true).heading_rad), 2.0);
  EXPECT_FALSE(ekf.estimate().mag_disturbed);
  const double true_dip = std::atan2(-kFieldEnu_uT.z(), std::hypot(kFieldEnu_uT.x(), kFieldEnu_uT.y()));
  EXPECT_NEAR(deg(ekf.state().mag.home_dip_rad), deg(true_dip), 1.0);
}

// A magnetometer quieter than one LSB on a board that does not turn reads the same field
// every time: each reading is a measurement (the drivers give only new ones) and is fused. A
// recording that repeats its last field between measurements says so (mag.skip_repeated), and
// then only the first of the repeats is.
TEST(AttitudeEkf, AQuietFieldThatRepeatsIsFusedUnlessTheSourceResendsIt) {
  for (const bool resends : {false, true}) {
    SyntheticBoard board;
    board.mag_noise = 0.0;
    AttitudeEkfParams params;
    params.mag.skip_repeated = resends;
    AttitudeEkf ekf(params);
    ekf.update(board.first_sample());
    int fused = 0;
    for (int i = 0; i < 500; ++i) {
      ekf.update(board.step(0.01));
      fused += ekf.estimate().mag_unused ? 0 : 1;
    }
    EXPECT_EQ(fused, resends ? 1 : 500) << (resends ? "resends" : "measures");
  }
}

TEST(AttitudeEkf, GyroBiasConvergesAtRest) {
  SyntheticBoard board;
  board.q_true = from_ypr_deg(-40, 15, 25);
  board.gyro_bias_radps = Vec3::Constant(deg_to_rad(2.0));
  AttitudeEkf ekf;
  ekf.update(board.first_sample());
  for (int i = 0; i < 500; ++i) ekf.update(board.step(0.01));  // 5 s
  const AttitudeEstimate e = ekf.estimate();
  // The first 1.5 s (before rest is declared) integrate the unknown 2 °/s; that error is
  // then corrected by gravity and the field.
  EXPECT_LT(deg(error_of(ekf, board.q_true).total_rad), 2.5);
  EXPECT_TRUE(e.at_rest);
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(deg(e.gyro_bias_radps[k]), 2.0, 0.05) << "axis " << k;
    EXPECT_LT(deg(e.gyro_bias_std_radps[k]), 0.05);
  }
  for (int i = 0; i < 2000; ++i) ekf.update(board.step(0.01));  // 20 s more
  EXPECT_LT(deg(error_of(ekf, board.q_true).total_rad), 1.0);
}

// At rest each reading is both a step's turn and a zero-rate measurement of the bias: its
// noise n turns the attitude by −R·n·dt and shows in the reading, so the update takes back the
// share of that turn the reading explains. The factor f in the update's noise (f²·σ², the rest
// rate the detector admits) leaves a board really jittering at (f² − 1)·σ² a heading spread of
// (1 − 1/f²)·N·σ²·dt² after N steps, not N·σ²·dt², and the covariance says the same. No field,
// so nothing else turns the heading; the bias known, so its error adds nothing.
TEST(AttitudeEkf, AtRestTheZeroRateReadingTakesBackTheTurnItsOwnNoiseMade) {
  AttitudeEkfParams params;
  params.gyro.bias_initial_sigma_radps = 1e-7;
  params.gyro.bias_random_walk_radps_rts = 0.0;
  params.gyro.rotation_noise_rad_rtrad = 0.0;
  params.gyro.delay_s = -1.0;  // each reading the rate of its step: the step turns by it alone
  params.rest.min_duration_s = 0.0;
  params.init.tilt_sigma_rad = params.init.tilt_max_sigma_rad = 1e-6;  // no tilt to learn, nor a
  params.init.tilt_sigma_per_radps = 0.0;                              // heading through it
  const double f = params.rest.bias_noise_factor;
  const double sigma = 1e-3;  // rad/s per reading
  const double jitter = sigma * std::sqrt(f * f - 1.0);
  const int trials = 400, steps = 500;
  std::mt19937 rng(11);
  std::normal_distribution<double> n01(0.0, 1.0);
  double spread = 0.0, claimed = 0.0;
  for (int trial = 0; trial < trials; ++trial) {
    AttitudeEkf ekf(params);
    ekf.initialise(Vec3(0, 0, kG), &kFieldEnu_uT);
    const double p0 = ekf.state().P(2, 2);
    double heading_true = 0.0;
    BoardSample s;
    s.has_gyro = s.has_accel = true;
    s.gyro_noise_var_radps2 = sigma * sigma;
    s.accel_noise_var_mps2sq = 1e-4;
    for (int i = 1; i <= steps; ++i) {
      const double rate = jitter * n01(rng);  // white: the turn over the step is rate·dt
      heading_true += rate * test::kDt;
      s.t_s = i * test::kDt;
      s.gyro_radps = Vec3(0.0, 0.0, rate + sigma * n01(rng));
      s.accel_mps2 = Vec3(0, 0, kG);
      ekf.update(s);
    }
    ASSERT_TRUE(ekf.estimate().at_rest);
    const double e = rotation_vector(ekf.estimate().q_world_from_board).z() - heading_true;
    spread += e * e / trials;
    claimed += (ekf.state().P(2, 2) - p0) / trials;
  }
  const double untaken = steps * sigma * sigma * test::kDt * test::kDt;  // the turns all kept
  std::printf("heading spread %.3g rad², claimed %.3g, all turns kept %.3g\n", spread, claimed, untaken);
  EXPECT_NEAR(spread / untaken, 1.0 - 1.0 / (f * f), 0.1);  // 400 trials: the spread's σ about 7 %
  EXPECT_NEAR(spread / claimed, 1.0, 0.15);
}

TEST(AttitudeEkf, ConstantRateIntegratesExactlyWithIrregularSteps) {
  AttitudeEkf ekf;
  const Quat q0 = from_ypr_deg(30, -20, 10);
  const Vec3 accel = q0.conjugate() * Vec3(0, 0, kG);
  const Vec3 field = q0.conjugate() * kFieldEnu_uT;
  ekf.initialise(accel, &field);
  const Quat q_start = ekf.state().q_enu_from_board;
  const Vec3 w(deg_to_rad(90.0), deg_to_rad(-30.0), deg_to_rad(45.0));
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> dt_dist(0.001, 0.02);  // 50 Hz – 1 kHz, jittered
  double total_s = 0.0;
  for (int i = 0; i < 400; ++i) {
    const double dt = dt_dist(rng);
    ASSERT_TRUE(ekf.predict(w, dt));
    total_s += dt;
  }
  const Quat expected = q_start * quat_from_rotation_vector(w * total_s);
  EXPECT_LT(attitude_error(ekf.state().q_enu_from_board, expected).total_rad, 1e-9);
  EXPECT_GT(deg(w.norm() * total_s), 300.0);  // really turned a lot
}

// A rate that changes within a step: a reading taken as the rate of the whole interval that
// ends at it is half a step early (|ω|·dt/2); integrated at each interval's middle for the
// reading's age, the attitude follows. Rate ω(t) = A·sin(2πft) about one axis, angle known.
TEST(AttitudeEkf, ChangingRateIsIntegratedAtTheMiddleOfEachStepForTheReadingsAge) {
  constexpr double kA = 4.0, kF = 1.0, kDt = 0.01;  // 230 °/s peak, 100 Hz
  const Vec3 axis = Vec3(1.0, -2.0, 0.5).normalized();
  auto rate = [&](double t) { return kA * std::sin(2.0 * kPi * kF * t); };
  auto angle = [&](double t) { return kA / (2.0 * kPi * kF) * (1.0 - std::cos(2.0 * kPi * kF * t)); };
  // Worst attitude error over 2 s, readings `age_s` old at their timestamps.
  auto worst_error_deg = [&](double age_s, double assumed_delay_s) {
    AttitudeEkfParams p;
    p.gyro.delay_s = assumed_delay_s;
    AttitudeEkf ekf(p);
    const Vec3 accel(0.0, 0.0, kG);
    ekf.initialise(accel, &kFieldEnu_uT);
    const Quat q_start = ekf.state().q_enu_from_board;
    double worst = 0.0;
    for (int k = 1; k <= 200; ++k) {
      const double t = k * kDt;
      EXPECT_TRUE(ekf.predict(rate(t - age_s) * axis, kDt));
      const Quat truth = q_start * Quat(Eigen::AngleAxisd(angle(t), axis));
      worst = std::max(worst, deg(attitude_error(ekf.state().q_enu_from_board, truth).total_rad));
    }
    return worst;
  };
  // Instant readings (the simulated chips).
  EXPECT_LT(worst_error_deg(0.0, 0.0), 0.1);
  EXPECT_GT(worst_error_deg(0.0, -1.0), 0.8);  // the simple rule: A·dt/2 = 1.15°
  // Readings 5.9 ms old (the MPU-9250's 41 Hz DLPF).
  EXPECT_LT(worst_error_deg(5.9e-3, 5.9e-3), 0.1);
  EXPECT_GT(worst_error_deg(5.9e-3, 0.0), 0.8);  // A·5.9 ms = 1.35°
}

// Coning: the board's z axis circles a cone of half-angle β at Ω, body rate Ω·(−sinβ·sinΩt,
// sinβ·cosΩt, cosβ − 1), read at 100 Hz. Rotations about changing axes do not commute: steps
// of the mean rate times dt drift about z, by about (Ω·dt)²/12 of the cone's own turn. Known
// answer: a rate linear between the readings, integrated in 100 sub-steps per step; the
// filter's step, with the second-order (coning) term, leaves what is of third order.
TEST(AttitudeEkf, ConingMotionIsIntegratedWithoutDrift) {
  constexpr double kOmega = 2.0 * kPi * 2.0, kBeta = 10.0 * kPi / 180.0, kDt = 0.01;  // 2 Hz, 100 Hz
  auto rate = [&](double t) -> Vec3 {
    return kOmega *
           Vec3(-std::sin(kBeta) * std::sin(kOmega * t), std::sin(kBeta) * std::cos(kOmega * t), std::cos(kBeta) - 1.0);
  };
  AttitudeEkfParams p;
  p.gyro.delay_s = 0.0;  // each reading is the rate at its timestamp
  AttitudeEkf ekf(p);
  const Vec3 accel(0.0, 0.0, kG);
  ekf.initialise(accel, &kFieldEnu_uT);
  ASSERT_TRUE(ekf.predict(rate(0.0), kDt));  // the first reading: no line yet
  const Quat q_start = ekf.state().q_enu_from_board;
  Quat fine = q_start, first_order = q_start;
  constexpr int kSteps = 1000, kSub = 100;  // 10 s: 20 turns of the cone
  for (int k = 1; k <= kSteps; ++k) {
    const Vec3 w_then = rate((k - 1) * kDt), w_now = rate(k * kDt);
    ASSERT_TRUE(ekf.predict(w_now, kDt));
    first_order = (first_order * quat_exp(0.5 * (w_then + w_now) * kDt)).normalized();
    for (int j = 0; j < kSub; ++j) {
      const double x = (j + 0.5) / kSub;  // sub-step middle, 0..1 across the step
      fine = (fine * quat_exp(((1.0 - x) * w_then + x * w_now) * (kDt / kSub))).normalized();
    }
  }
  const double first_order_deg = deg(attitude_error(first_order, fine).total_rad);
  const double filter_deg = deg(attitude_error(ekf.state().q_enu_from_board, fine).total_rad);
  EXPECT_GT(first_order_deg, 0.2);                // 0.28°
  EXPECT_LT(filter_deg, 1e-3 * first_order_deg);  // 3e-5°
}

TEST(AttitudeEkf, TracksRotationWithIrregularTimestamps) {
  SyntheticBoard board;
  board.q_true = from_ypr_deg(0, 10, 0);
  board.gyro_bias_radps = Vec3(0.01, -0.005, 0.008);
  board.rate_radps = [](double t) {
    if (t < 3.0) return Vec3(0, 0, 0);
    return Vec3(1.5 * std::sin(0.9 * t), 1.0 * std::cos(1.3 * t), 2.0 * std::sin(0.4 * t + 1.0));
  };
  AttitudeEkf ekf;
  ekf.update(board.first_sample());
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> dt_dist(0.002, 0.02);
  AttitudeRmseAccumulator rmse;
  for (int i = 0; i < 4000; ++i) {
    ekf.update(board.step(dt_dist(rng)));
    if (board.t_s > 3.0) rmse.add(ekf.estimate().q_world_from_board, board.q_true);
  }
  ASSERT_GT(rmse.result().samples, 1000u);
  EXPECT_LT(rmse.result().total_deg, 1.5);
}

// The heading update proper: with the dip off (mag.dip_corrects_tilt, attitude_ekf_dip_test.cpp
// for the dip), the field never moves the tilt.
TEST(AttitudeEkf, WithoutTheDipTheFieldNeverChangesTilt) {
  SyntheticBoard board;
  board.q_true = from_ypr_deg(50, 25, -35);
  board.rate_radps = [](double t) { return Vec3(0.6 * std::sin(t), 0.4, -0.5 * std::cos(2 * t)); };
  AttitudeEkfParams heading_only;
  heading_only.mag.dip_corrects_tilt = false;
  AttitudeEkf ekf(heading_only);
  ekf.update(board.first_sample());
  for (int i = 0; i < 300; ++i) ekf.update(board.step(0.01));  // fills P with correlations
  ASSERT_NE(ekf.state().P(0, 2), 0.0);
  // A field 5° off in heading: inside the gate, so the update must act.
  const Quat q_before = ekf.state().q_enu_from_board;
  const Vec3 field_b =
      board.q_true.conjugate() * (Quat(Eigen::AngleAxisd(deg_to_rad(5.0), Vec3::UnitZ())) * kFieldEnu_uT);
  const Vec3 up_board_before = q_before.conjugate() * Vec3::UnitZ();
  ASSERT_TRUE(ekf.update_mag(field_b + Vec3(0.01, 0.02, -0.01)));
  const Quat q_after = ekf.state().q_enu_from_board;
  const Vec3 up_board_after = q_after.conjugate() * Vec3::UnitZ();
  EXPECT_LT((up_board_after - up_board_before).norm(), 1e-9);
  EXPECT_GT(attitude_error(q_after, q_before).heading_rad, 1e-6) << "the update did change heading";
  EXPECT_LT(attitude_error(q_after, q_before).inclination_rad, 1e-9);
}

// The bias direction the field corrects along (heading_bias_sensitivity_s): without a heading
// update, the board's up integrated since the start, ∫ Rx(ωt)ᵀ·e_z dt = (0, (1 − cos ωT)/ω,
// sin ωT/ω) for a level start turning at ω about board x; held still under heading updates,
// the present up, and zero again once the heading is snapped from the field.
TEST(AttitudeEkf, TheFieldCorrectsTheBiasAlongTheUpTheHeadingIntegrated) {
  constexpr double kRate_radps = 1.0;
  SyntheticBoard turning;
  turning.gyro_noise = 0.0;
  turning.accel_noise = 0.0;
  turning.rate_radps = [w = kRate_radps](double) { return Vec3(w, 0.0, 0.0); };
  AttitudeEkfParams six_axis;  // no heading update: the up integrates undisturbed
  six_axis.use_magnetometer = false;
  AttitudeEkf ekf(six_axis);
  ekf.update(turning.first_sample());
  for (int i = 0; i < 200; ++i) ekf.update(turning.step(0.01));  // 2 s
  const double T = turning.t_s;
  const Vec3 expected(0.0, (1.0 - std::cos(kRate_radps * T)) / kRate_radps, std::sin(kRate_radps * T) / kRate_radps);
  EXPECT_LT((ekf.state().heading_bias_sensitivity_s - expected).norm(), 0.02 * expected.norm())
      << ekf.state().heading_bias_sensitivity_s.transpose() << " vs " << expected.transpose();

  SyntheticBoard still;
  still.q_true = from_ypr_deg(20, 30, -15);
  AttitudeEkf fused;
  fused.update(still.first_sample());
  EXPECT_EQ(fused.state().heading_bias_sensitivity_s, Vec3::Zero()) << "the heading was just snapped";
  for (int i = 0; i < 1000; ++i) fused.update(still.step(0.01));
  const Vec3 g = fused.state().heading_bias_sensitivity_s;
  const Vec3 up_board = fused.state().q_enu_from_board.conjugate() * Vec3::UnitZ();
  ASSERT_GT(g.norm(), 0.0);
  EXPECT_LT(g.norm(), 10.0) << "each heading update keeps only part of it";
  EXPECT_GT(g.normalized().dot(up_board), 1.0 - 1e-6);

  // On a board turning about all axes, a heading update moves the bias along that direction
  // only, and it is not the present up (the dip, which corrects tilt and bias too, off).
  SyntheticBoard tumbling;
  tumbling.q_true = from_ypr_deg(50, 25, -35);
  tumbling.rate_radps = [](double t) { return Vec3(0.6 * std::sin(t), 0.4, -0.5 * std::cos(2 * t)); };
  AttitudeEkfParams heading_only;
  heading_only.mag.dip_corrects_tilt = false;
  AttitudeEkf turned(heading_only);
  turned.update(tumbling.first_sample());
  for (int i = 0; i < 300; ++i) turned.update(tumbling.step(0.01));
  const Vec3 d = turned.state().heading_bias_sensitivity_s.normalized();
  const Vec3 up_now = turned.state().q_enu_from_board.conjugate() * Vec3::UnitZ();
  EXPECT_LT(d.dot(up_now), 0.99) << "the board has turned since the heading was last fixed";
  const Vec3 bias_before = turned.state().gyro_bias_radps;
  const Vec3 field_b = tumbling.q_true.conjugate() * (from_ypr_deg(3.0, 0.0, 0.0) * kFieldEnu_uT);
  ASSERT_TRUE(turned.update_mag(field_b));
  const Vec3 dbias = turned.state().gyro_bias_radps - bias_before;
  ASSERT_GT(dbias.norm(), 0.0) << "the update did correct the bias";
  EXPECT_LT(dbias.cross(d).norm(), 1e-9 * dbias.norm());
}

// A disturbance that starts at 10 s and lasts 15 s, on a tilted board that turns slowly.
double heading_error_under_disturbance(const std::function<Vec3(const Vec3&)>& disturb, bool* detected) {
  SyntheticBoard board;
  board.q_true = from_ypr_deg(-30, 25, 15);
  board.rate_radps = [](double t) { return t < 5.0 ? Vec3(0, 0, 0) : Vec3(0.0, 0.0, 0.3 * std::sin(0.5 * t)); };
  board.field_world = [disturb](double t, const Vec3& f) { return (t > 10.0 && t < 25.0) ? disturb(f) : f; };
  AttitudeEkf ekf;
  ekf.update(board.first_sample());
  double worst = 0.0;
  int disturbed = 0, during = 0;
  for (int i = 0; i < 3000; ++i) {
    ekf.update(board.step(0.01));
    if (board.t_s > 10.1 && board.t_s < 25.0) {
      ++during;
      disturbed += ekf.estimate().mag_disturbed ? 1 : 0;
    }
    worst = std::max(worst, error_of(ekf, board.q_true).heading_rad);
  }
  *detected = during > 0 && disturbed > 0.95 * during;
  return deg(worst);
}

TEST(AttitudeEkf, HeadingSurvivesANormDisturbance) {
  bool detected = false;
  const double worst =
      heading_error_under_disturbance([](const Vec3& f) { return Vec3(1.3 * f + Vec3(8.0, -5.0, 0.0)); }, &detected);
  EXPECT_TRUE(detected);
  EXPECT_LT(worst, 2.0);
}

TEST(AttitudeEkf, HeadingSurvivesADipDisturbanceOfUnchangedNorm) {
  bool detected = false;
  // Same norm, dip 20° shallower and the horizontal part turned by 40°.
  const double worst = heading_error_under_disturbance(
      [](const Vec3& f) {
        const Quat tilt(Eigen::AngleAxisd(deg_to_rad(20.0), Vec3::UnitX()));
        const Quat turn(Eigen::AngleAxisd(deg_to_rad(40.0), Vec3::UnitZ()));
        return Vec3(turn * (tilt * f));
      },
      &detected);
  EXPECT_TRUE(detected);
  EXPECT_LT(worst, 2.0);
}

// A tumbling board that carries a magnet from 20 s to 60 s: an offset of kAttachedMagnet_uT in
// board axes. Gives the share of the field used while it is attached (after 25 s), the worst
// heading error then, the offset in use at 60 s and at 80 s, how long after 60 s the offset was
// dropped, and the share used after 70 s.
const Vec3 kAttachedMagnet_uT(4.0, -2.0, 12.0);
struct AttachedMagnetRun {
  double used_share = 0.0;
  double worst_heading_deg = 0.0;
  Vec3 offset_attached_uT = Vec3::Zero();
  Vec3 offset_after_uT = Vec3::Zero();
  double dropped_after_s = -1.0;  // -1: never
  double used_share_after = 0.0;
};
AttachedMagnetRun attached_magnet_run(double offset_window_s) {
  SyntheticBoard board;
  board.q_true = from_ypr_deg(20, 10, -5);
  board.gyro_bias_radps = Vec3(0.004, -0.003, 0.005);
  board.rate_radps = [](double t) {
    return t < 5.0 ? Vec3(0, 0, 0) : Vec3(0.9 * std::sin(1.3 * t), 0.7 * std::sin(0.8 * t + 1.0), 0.5);
  };
  AttitudeEkfParams p;
  p.mag.offset.window_s = offset_window_s;
  AttitudeEkf ekf(p);
  ekf.update(board.first_sample());
  AttachedMagnetRun run;
  int used = 0, during = 0, used_after = 0, after = 0;
  for (int i = 0; i < 8000; ++i) {
    BoardSample s = board.step(0.01);
    const bool attached = board.t_s > 20.0 && board.t_s < 60.0;
    if (attached) s.field_uT += kAttachedMagnet_uT;
    ekf.update(s);
    if (attached && board.t_s > 25.0) {
      ++during;
      used += ekf.estimate().mag_unused ? 0 : 1;
      run.worst_heading_deg = std::max(run.worst_heading_deg, deg(error_of(ekf, board.q_true).heading_rad));
    }
    if (board.t_s > 70.0) {
      ++after;
      used_after += ekf.estimate().mag_unused ? 0 : 1;
    }
    if (i == 5999) run.offset_attached_uT = ekf.estimate().field_offset_uT;
    if (board.t_s > 60.0 && run.dropped_after_s < 0.0 && ekf.estimate().field_offset_uT.isZero(0.0))
      run.dropped_after_s = board.t_s - 60.0;
  }
  run.offset_after_uT = ekf.estimate().field_offset_uT;
  run.used_share = static_cast<double>(used) / during;
  run.used_share_after = static_cast<double>(used_after) / after;
  return run;
}

TEST(AttitudeEkf, AMagnetAttachedToTheBoardIsFittedOutAndItsFieldUsedAgain) {
  const AttachedMagnetRun tracked = attached_magnet_run(10.0);
  EXPECT_GT(tracked.used_share, 0.9);
  EXPECT_LT((tracked.offset_attached_uT - kAttachedMagnet_uT).norm(), 0.5) << tracked.offset_attached_uT.transpose();
  EXPECT_LT(tracked.worst_heading_deg, 0.5);
  // Taken off again: the raw field is home, the offset goes back to zero within little more
  // than min_fit_s of refused field, and the field is used.
  std::printf("  offset dropped %.2f s after the magnet was taken off\n", tracked.dropped_after_s);
  EXPECT_GT(tracked.dropped_after_s, 0.0);
  EXPECT_LT(tracked.dropped_after_s, 1.5);
  EXPECT_TRUE(tracked.offset_after_uT.isZero(0.0)) << tracked.offset_after_uT.transpose();
  EXPECT_GT(tracked.used_share_after, 0.9);
  // Without the fit the attached magnet's field is refused for as long as it is there.
  const AttachedMagnetRun untracked = attached_magnet_run(0.0);
  EXPECT_LT(untracked.used_share, 0.1);
  EXPECT_GT(untracked.worst_heading_deg, 1.0);
  EXPECT_GT(untracked.used_share_after, 0.9);
}

TEST(AttitudeEkf, SaveAndRestoreContinuesBitIdentically) {
  SyntheticBoard board;
  board.q_true = from_ypr_deg(10, 30, -20);
  board.gyro_bias_radps = Vec3(0.02, -0.01, 0.015);
  board.rate_radps = [](double t) { return Vec3(std::sin(t), 0.5 * std::cos(0.7 * t), 0.3); };
  std::vector<BoardSample> samples;
  samples.push_back(board.first_sample());
  for (int i = 0; i < 1500; ++i) samples.push_back(board.step(0.005));

  AttitudeEkf a;
  for (int i = 0; i < 700; ++i) a.update(samples[i]);
  const AttitudeEkfState saved = a.state();
  for (int i = 700; i < 1500; ++i) a.update(samples[i]);

  AttitudeEkf b;
  b.set_state(saved);
  for (int i = 700; i < 1500; ++i) b.update(samples[i]);
  EXPECT_EQ(a.state().q_enu_from_board.coeffs(), b.state().q_enu_from_board.coeffs());
  EXPECT_EQ(a.state().gyro_bias_radps, b.state().gyro_bias_radps);
  EXPECT_EQ(a.state().P, b.state().P);
}

TEST(AttitudeEkf, RefusesBadTimeStepsAndReinitialisesAfterAGap) {
  SyntheticBoard board;
  board.q_true = from_ypr_deg(0, 0, 20);
  AttitudeEkf ekf;
  ekf.update(board.first_sample());
  const AttitudeEkfState before = ekf.state();
  EXPECT_FALSE(ekf.predict(Vec3(1, 2, 3), 0.0));
  EXPECT_FALSE(ekf.predict(Vec3(1, 2, 3), -0.01));
  EXPECT_FALSE(ekf.predict(Vec3(1, 2, 3), std::nan("")));
  EXPECT_EQ(ekf.state().q_enu_from_board.coeffs(), before.q_enu_from_board.coeffs());
  // A sample that goes back in time must not be integrated either.
  BoardSample back = board.first_sample();
  back.t_s = -1.0;
  back.gyro_radps = Vec3(5, 5, 5);
  ekf.update(back);
  // Integrated over any step, 5 rad/s would turn it by degrees.
  EXPECT_LT(deg(error_of(ekf, board.q_true).total_rad), 1.5);

  for (int i = 0; i < 100; ++i) ekf.update(board.step(0.01));
  const std::uint32_t resets = ekf.estimate().reset_counter;
  // 2 s without samples while the board turns by 90° about z: the filter must not pretend.
  board.q_true = (Quat(Eigen::AngleAxisd(deg_to_rad(90.0), Vec3::UnitZ())) * board.q_true).normalized();
  board.t_s += 2.0;
  ekf.update(board.step(0.01));
  EXPECT_GT(ekf.estimate().reset_counter, resets);
  for (int i = 0; i < 100; ++i) ekf.update(board.step(0.01));
  EXPECT_LT(deg(error_of(ekf, board.q_true).total_rad), 3.0);
}

TEST(AttitudeEkf, NedOutputIsTheSameAttitudeInTheOtherFrame) {
  SyntheticBoard board;
  board.q_true = from_ypr_deg(70, -15, 40);
  AttitudeEkfParams ned_params;
  ned_params.world_frame = WorldFrame::ned;
  AttitudeEkf enu, ned(ned_params);
  const BoardSample s = board.first_sample();
  enu.update(s);
  ned.update(s);
  const Quat q_ned = ned.estimate().q_world_from_board;
  // At rest the accelerometer reads +g on the up axis: NED z is down.
  const Vec3 accel_world = q_ned * s.accel_mps2;
  EXPECT_NEAR(accel_world.z(), -kG, 0.1);
  EXPECT_LT(attitude_error(q_ned, q_ned_from_enu() * enu.estimate().q_world_from_board).total_rad, 1e-12);
  // NED x is north: the field's horizontal part points along +x.
  const Vec3 field_world = q_ned * s.field_uT;
  EXPECT_GT(field_world.x(), 15.0);
  EXPECT_NEAR(field_world.y(), 0.0, 2.0);
}

TEST(AttitudeEkf, CalibrationResidualsWidenThePublishedCovariance) {
  // A residual accelerometer bias b tilts the gravity it reads by b/g about each horizontal
  // axis, and changes no estimate; the heading residual is about the vertical (it also walks
  // the home dip while the board turns: attitude_ekf_dip_test.cpp). Both are added to the
  // filter's own P.
  SyntheticBoard board_a, board_b;
  board_a.q_true = board_b.q_true = from_ypr_deg(40, 10, -20);
  AttitudeEkfParams exact;
  exact.accel.bias_residual_mps2 = 0.0;
  AttitudeEkfParams residual = exact;
  residual.accel.bias_residual_mps2 = 0.049;  // 5 mg: 0.005 rad of tilt
  AttitudeEkf a(exact), b(residual);
  for (int i = 0; i < 500; ++i) {
    a.update(board_a.step(0.01));
    b.update(board_b.step(0.01));
  }
  const AttitudeEstimate ea = a.estimate(), eb = b.estimate();
  EXPECT_EQ(ea.q_world_from_board.coeffs(), eb.q_world_from_board.coeffs());
  const double tilt = 0.049 / residual.gravity_mps2;
  const Mat3 added = eb.attitude_covariance_rad2 - ea.attitude_covariance_rad2;
  EXPECT_NEAR(added(0, 0), tilt * tilt, 1e-15);
  EXPECT_NEAR(added(1, 1), tilt * tilt, 1e-15);
  EXPECT_NEAR(added(2, 2), 0.0, 1e-15);
  EXPECT_NEAR(added(0, 1), 0.0, 1e-15);
  EXPECT_NEAR(added(0, 2), 0.0, 1e-15);

  // NED: the same terms about north, east and down; 6-axis: no heading term (the heading's
  // drift is the filter's own).
  AttitudeEkfParams ned = residual;
  ned.world_frame = WorldFrame::ned;
  ned.accel.bias_residual_mps2 = 0.0;
  ned.mag.heading_residual_rad = 0.02;
  AttitudeEkfParams ned_exact = ned;
  ned_exact.mag.heading_residual_rad = 0.0;
  AttitudeEkf c(ned), d(ned_exact);
  const BoardSample first = board_a.first_sample();
  c.update(first);
  d.update(first);
  EXPECT_NEAR((c.estimate().attitude_covariance_rad2 - d.estimate().attitude_covariance_rad2)(2, 2), 0.02 * 0.02,
              1e-15);
  AttitudeEkfParams six_axis = residual;
  six_axis.use_magnetometer = false;
  EXPECT_EQ(AttitudeEkf(six_axis).consider_covariance_enu()(2, 2), 0.0);
  EXPECT_NEAR(AttitudeEkf(six_axis).consider_covariance_enu()(0, 0), tilt * tilt, 1e-18);
}

// A level board, still for 3 s with its field, then turning about the vertical at 1 rad/s for
// turning_s with no field (a magnetometer dropout) or with it; its gyro reads
// (1 + scale_error)·rate. Returns the filter at the end.
AttitudeEkf spin_about_the_vertical(double scale_error, double scale_residual, bool field_while_turning = false,
                                    double turning_s = 10.0) {
  AttitudeEkfParams params;
  params.gyro.delay_s = 0.0;
  params.gyro.scale_residual = scale_residual;
  AttitudeEkf ekf(params);
  SyntheticBoard board;
  board.gyro_noise = board.accel_noise = board.mag_noise = 0.0;
  board.rate_radps = [](double t) { return t > 3.0 ? Vec3(0.0, 0.0, 1.0) : Vec3::Zero(); };
  ekf.update(board.first_sample());
  const int steps = static_cast<int>(std::lround((3.0 + turning_s) / 0.01));
  for (int i = 0; i < steps; ++i) {
    BoardSample s = board.step(0.01);
    s.gyro_radps *= 1.0 + scale_error;
    s.has_mag = s.t_s <= 3.0 || field_while_turning;
    ekf.update(s);
  }
  return ekf;
}

TEST(AttitudeEkf, AGyroScaleResidualWidensTheHeadingSigmaByTheAngleTurnedWithoutAField) {
  // The heading that a scale or cross-axis error E turns is Σ E_kj·∫up_k·ω_j dt: the angle
  // turned about the vertical, σ times it unfixed, a consider term (the estimate does not
  // change). The filter turned 10 rad less half a step (its first step's rate is the mean of
  // 0 and 1 rad/s).
  const auto added_variance = [](bool field, double turning_s) {
    const AttitudeEkf with = spin_about_the_vertical(0.0, 0.01, field, turning_s);
    const AttitudeEkf without = spin_about_the_vertical(0.0, 0.0, field, turning_s);
    EXPECT_EQ(with.estimate().q_world_from_board.coeffs(), without.estimate().q_world_from_board.coeffs());
    return Mat3(with.estimate().attitude_covariance_rad2 - without.estimate().attitude_covariance_rad2);
  };
  const Mat3 added = added_variance(false, 10.0);
  EXPECT_NEAR(added(2, 2), std::pow(0.01 * (10.0 - 0.005), 2), 1e-12);
  EXPECT_NEAR(added(0, 0), 0.0, 1e-15);
  EXPECT_NEAR(added(1, 1), 0.0, 1e-15);
  EXPECT_NEAR(added_variance(false, 20.0)(2, 2), std::pow(0.01 * (20.0 - 0.005), 2), 1e-12);
  // With the field while it turns, each heading update takes its share away: the term stays
  // near where the updates take what the turn adds, instead of growing with the angle (four
  // times the variance for twice the angle, above).
  const double with_field = added_variance(true, 10.0)(2, 2);
  EXPECT_LT(with_field, 0.5 * added(2, 2));
  EXPECT_LT(added_variance(true, 20.0)(2, 2), 1.5 * with_field);
}

TEST(AttitudeEkf, AGyroWithAScaleErrorTurningWithoutAFieldIsAsFarOffAsItsHeadingSigmaSays) {
  // 1 % too much rate for 10 rad: 0.1 rad of heading. Told the residual, the published σ covers
  // it; told nothing, the filter would claim a few times less than its error.
  const AttitudeEkf told = spin_about_the_vertical(0.01, 0.01), untold = spin_about_the_vertical(0.01, 0.0);
  const Quat q_true(Eigen::AngleAxisd(10.0, Vec3::UnitZ()));  // the board turned 10 rad
  const double error = error_of(told, q_true).heading_rad;
  EXPECT_NEAR(error, 0.1, 0.01);
  const double ratio_told = error / std::sqrt(told.estimate().attitude_covariance_rad2(2, 2));
  const double ratio_untold = error / std::sqrt(untold.estimate().attitude_covariance_rad2(2, 2));
  EXPECT_GT(ratio_told, 0.7);
  EXPECT_LT(ratio_told, 1.4);
  EXPECT_GT(ratio_untold, 3.0);
}

TEST(AttitudeEkf, ResetForgetsAndCounts) {
  SyntheticBoard board;
  AttitudeEkf ekf;
  ekf.update(board.first_sample());
  ekf.reset();
  EXPECT_FALSE(ekf.estimate().initialised);
  EXPECT_EQ(ekf.estimate().reset_counter, 1u);
  ekf.update(board.step(0.01));
  EXPECT_TRUE(ekf.estimate().initialised);
}

}  // namespace
}  // namespace imu::fusion
