// SensorArray against synthetic boards (tests/fusion/sensor_array_rig.hpp): geometry, noise
// weights, relative biases, saved state, one sensor and slow magnetometers. The vote and the
// faults are in sensor_voting_test.cpp, the lever arms in lever_arm_test.cpp.
#include <gtest/gtest.h>

#include <array>
#include <bit>
#include <cmath>
#include <cstdio>
#include <random>

#include "fusion/sensor_array.hpp"
#include "tests/fusion/sensor_array_rig.hpp"

namespace imu::fusion {
namespace {

using namespace test_rig;

// ---- Geometry --------------------------------------------------------------------------------

TEST(SensorArrayGeometry, RotationFollowsTheConfigConvention) {
  // R = Rz(yaw)·Ry(pitch)·Rx(roll): yaw 90° puts sensor x on board y, pitch 90° puts it on −z,
  // roll 90° puts sensor y on board z.
  EXPECT_LT((sensor_geometry(Vec3::Zero(), 90, 0, 0).R_board_from_sensor * Vec3::UnitX() - Vec3::UnitY()).norm(),
            1e-12);
  EXPECT_LT((sensor_geometry(Vec3::Zero(), 0, 90, 0).R_board_from_sensor * Vec3::UnitX() + Vec3::UnitZ()).norm(),
            1e-12);
  EXPECT_LT((sensor_geometry(Vec3::Zero(), 0, 0, 90).R_board_from_sensor * Vec3::UnitY() - Vec3::UnitZ()).norm(),
            1e-12);
  // Composition order: yaw applied last (outermost).
  const Mat3 R = sensor_geometry(Vec3::Zero(), 90, 0, 90).R_board_from_sensor;
  EXPECT_LT((R * Vec3::UnitY() - Vec3::UnitZ()).norm(), 1e-12);  // Rx: y→z, Rz leaves z
  EXPECT_LT((R * Vec3::UnitZ() - Vec3::UnitX()).norm(), 1e-12);  // Rx: z→−y, Rz: −y→x
}

TEST(SensorArrayGeometry, RotatedSensorsCombineExactly) {
  // Four sensors at the origin, each turned differently, no noise: every output equals the
  // board-frame truth.
  Board b = thesis_board(4);
  for (auto& g : b.params.geometry) g.position_m.setZero();
  b.noise = false;
  Rig rig(b, smooth_motion(2.0, 1.0));
  for (int i = 0; i < 300; ++i) {
    const BoardSample out = rig.step();
    ASSERT_TRUE(out.has_gyro && out.has_accel && out.has_mag);
    EXPECT_LT((out.gyro_radps - rig.truth().omega_radps).norm(), 1e-12);
    EXPECT_LT((out.accel_mps2 - rig.truth().f_origin_mps2).norm(), 1e-9);
    EXPECT_LT((out.field_uT - rig.truth().field_uT).norm(), 1e-10);
    EXPECT_EQ(out.gyro_sensor_mask, 0xFu);
    EXPECT_EQ(out.accel_sensor_mask, 0xFu);
    EXPECT_EQ(out.mag_sensor_mask, 0xFu);
  }
  for (int k = 0; k < 4; ++k) EXPECT_EQ(rig.array().sensor_state(k), SensorState::ok);
}

TEST(SensorArrayGeometry, ValidateRefusesBadParams) {
  SensorArrayParams p;
  EXPECT_EQ(validate(p), nullptr);
  p.sensor_count = 0;
  EXPECT_NE(validate(p), nullptr);
  p.sensor_count = 2;
  p.geometry[1].R_board_from_sensor(0, 0) = 2.0;  // not a rotation
  EXPECT_NE(validate(p), nullptr);
  p.geometry[1].R_board_from_sensor = Mat3::Identity();
  p.noise[1].gyro_var_radps2 = 0.0;
  EXPECT_NE(validate(p), nullptr);
  p.noise[1] = kMpu9250Noise;
  p.range[1].gyro_range_radps = 0.0;  // no quantisation step
  EXPECT_NE(validate(p), nullptr);
  p.range[1] = SensorRange{};
  EXPECT_EQ(validate(p), nullptr);
  p.gyro_time_var_s2[1] = -1e-8;  // a variance
  EXPECT_NE(validate(p), nullptr);
  p.gyro_time_var_s2[1] = 1e-6 / 12.0;
  EXPECT_EQ(validate(p), nullptr);
  p.accel.reject_chi2 = -1.0;
  EXPECT_NE(validate(p), nullptr);
}

TEST(SensorArrayGeometry, DatasheetNoiseFigures) {
  // 0.01 °/s/√Hz and 300 µg/√Hz at 41 Hz.
  EXPECT_NEAR(kMpu9250Noise.gyro_var_radps2, std::pow(0.01 * kPi / 180.0, 2) * 41.0, 1e-15);
  EXPECT_NEAR(kMpu9250Noise.accel_var_mps2sq, std::pow(300e-6 * 9.80665, 2) * 41.0, 1e-12);
  EXPECT_NEAR(kMpu9250Noise.field_var_uT2, 0.36, 1e-12);
  // The thesis's gyro figure, 3.046e-6 (rad/s)², is the same density at 100 Hz.
  EXPECT_NEAR(sensor_noise_from_density(0.01, 300, 0.6, 100, 100).gyro_var_radps2, 3.046e-6, 1e-9);
}

// ---- Noise weights ---------------------------------------------------------------------------

TEST(SensorArrayNoise, CombinedVarianceIsSigmaSquaredOverN) {
  const int cycles = 20000;
  std::array<double, 5> gyro_var{}, accel_var{};
  for (int n = 1; n <= 4; ++n) {
    Board b = thesis_board(n);
    Rig rig(b, at_rest(), 100 + static_cast<std::uint64_t>(n));
    ErrorStats g, a;
    for (int i = 0; i < cycles; ++i) {
      const BoardSample out = rig.step();
      ASSERT_TRUE(out.has_gyro && out.has_accel);
      if (i < 100) continue;
      g.add(out.gyro_radps - rig.truth().omega_radps, out.gyro_noise_var_radps2);
      a.add(out.accel_mps2 - rig.truth().f_origin_mps2, out.accel_noise_var_mps2sq);
    }
    gyro_var[static_cast<std::size_t>(n)] = g.var();
    accel_var[static_cast<std::size_t>(n)] = a.var();
    const double nominal_g = kMpu9250Noise.gyro_var_radps2 / n;
    const double nominal_a = kMpu9250Noise.accel_var_mps2sq / n;
    std::printf(
        "  N=%d gyro var %.4g (sigma^2/N %.4g, reported %.4g)  accel var %.4g (sigma^2/N %.4g, reported %.4g)\n", n,
        g.var(), nominal_g, g.reported_var(), a.var(), nominal_a, a.reported_var());
    EXPECT_NEAR(g.var() / nominal_g, 1.0, 0.04) << n;
    EXPECT_NEAR(g.reported_var() / g.var(), 1.0, 0.04) << n;
    // The accelerometer also carries the ω̇ estimate's share: the output is at the origin
    // (sensor 0, a corner), 2.2 cm from the sensors' centroid.
    EXPECT_NEAR(a.var() / nominal_a, 1.0, 0.08) << n;
    EXPECT_NEAR(a.reported_var() / a.var(), 1.0, 0.05) << n;
    EXPECT_LT(rig.array().state().noise_scale[0], 1.05);
  }
  std::printf("  variance ratio 1->4 sensors: gyro %.3f accel %.3f (ideal 0.25)\n", gyro_var[4] / gyro_var[1],
              accel_var[4] / accel_var[1]);
  EXPECT_NEAR(gyro_var[4] / gyro_var[1], 0.25, 0.015);
  EXPECT_NEAR(accel_var[4] / accel_var[1], 0.25, 0.02);
}

TEST(SensorArrayNoise, UnequalSensorsAreWeightedByInverseVariance) {
  Board b = thesis_board(4);
  const double base = kMpu9250Noise.gyro_var_radps2;
  for (int k = 0; k < 4; ++k) {
    const double f = std::pow(2.0, k);  // 1, 2, 4, 8
    b.params.noise[static_cast<std::size_t>(k)].gyro_var_radps2 = base * f;
    b.params.noise[static_cast<std::size_t>(k)].field_var_uT2 = 0.36 * f;
  }
  Rig rig(b, at_rest(), 7);
  ErrorStats g, m;
  for (int i = 0; i < 20000; ++i) {
    const BoardSample out = rig.step();
    if (i < 100) continue;
    g.add(out.gyro_radps - rig.truth().omega_radps, out.gyro_noise_var_radps2);
    m.add(out.field_uT - rig.truth().field_uT, out.field_noise_var_uT2);
  }
  const double expected = base / (1.0 + 0.5 + 0.25 + 0.125);  // 1/Σ(1/σ²); the plain mean: 0.94·base
  EXPECT_NEAR(g.var() / expected, 1.0, 0.04);
  EXPECT_NEAR(g.reported_var() / expected, 1.0, 0.03);
  EXPECT_NEAR(m.var() / (0.36 / 1.875), 1.0, 0.04);
  // Each sensor's share is its weight over the sum: 8, 4, 2 and 1 fifteenths of the gyro and the
  // field; the accelerometers, alike, a quarter each.
  for (int k = 0; k < 4; ++k) {
    const auto& health = rig.array().health(k);
    const double expected_share = std::pow(0.5, k) / 1.875;
    EXPECT_NEAR(health.channel[0].fused_share, expected_share, 1e-3) << k;
    EXPECT_NEAR(health.channel[1].fused_share, 0.25, 1e-3) << k;
    EXPECT_NEAR(health.channel[2].fused_share, expected_share, 1e-3) << k;
  }
}

TEST(SensorArrayNoise, ASensorNotFusedLosesItsShareToTheOthersWithinSeconds) {
  // Sensor 2's gyro drops out for 5 s: its share, a mean over about a second, falls to nothing
  // and the other three take a third each; back, it has its quarter again. In every cycle the
  // shares add up to one.
  Board b = thesis_board(4);
  Rig rig(b, at_rest(), 11);
  auto shares = [&] {
    std::array<double, 4> out{};
    for (int k = 0; k < 4; ++k) out[static_cast<std::size_t>(k)] = rig.array().health(k).channel[0].fused_share;
    return out;
  };
  auto sum = [](const std::array<double, 4>& a) { return a[0] + a[1] + a[2] + a[3]; };
  for (int i = 0; i < 300; ++i) rig.step();
  for (const double share : shares()) EXPECT_NEAR(share, 0.25, 1e-3);
  double previous = shares()[2];
  for (int i = 0; i < 500; ++i) {
    rig.step([](int, Rig::Samples& s) { s[2].has_gyro = false; });
    const std::array<double, 4> now = shares();
    ASSERT_LT(now[2], previous) << i;  // falling all the while
    previous = now[2];
    ASSERT_NEAR(sum(now), 1.0, 1e-9) << i;
  }
  EXPECT_LT(shares()[2], 0.01);
  EXPECT_NEAR(shares()[0], 1.0 / 3.0, 0.01);
  for (int i = 0; i < 1000; ++i) {
    rig.step();
    ASSERT_NEAR(sum(shares()), 1.0, 1e-9) << i;
  }
  EXPECT_EQ(rig.array().sensor_state(2), SensorState::ok);
  for (const double share : shares()) EXPECT_NEAR(share, 0.25, 1e-3);
}

// Each reading was sampled at an instant its delay states only within the chip's hold: the
// combined gyro's instant is as uncertain as the fused sensors' weighted mean makes it.
TEST(SensorArrayNoise, TheCombinedGyrosInstantVarianceIsThatOfTheFusedSensorsWeightedMean) {
  Board b = thesis_board(4);
  for (int k = 0; k < 4; ++k) b.params.gyro_time_var_s2[static_cast<std::size_t>(k)] = (k + 1) * 1e-8;
  Rig rig(b, at_rest(), 5);
  BoardSample out;
  for (int i = 0; i < 300; ++i) out = rig.step();
  EXPECT_DOUBLE_EQ(out.gyro_time_var_s2, (1 + 2 + 3 + 4) * 1e-8 / 16.0);  // equal weights, a quarter each
  out = rig.step([](int, Rig::Samples& s) { s[2].has_gyro = false; });
  EXPECT_EQ(out.gyro_sensor_mask, 0b1011u);
  EXPECT_DOUBLE_EQ(out.gyro_time_var_s2, (1 + 2 + 4) * 1e-8 / 9.0);  // a third each of the others

  // Weights 1/σ²: noise variances 1, 2, 4, 8 give weights 8, 4, 2, 1 fifteenths.
  Board weighted = thesis_board(4);
  for (int k = 0; k < 4; ++k) {
    weighted.params.noise[static_cast<std::size_t>(k)].gyro_var_radps2 =
        kMpu9250Noise.gyro_var_radps2 * std::pow(2.0, k);
    weighted.params.gyro_time_var_s2[static_cast<std::size_t>(k)] = 1e-8;
  }
  Rig weighted_rig(weighted, at_rest(), 5);
  for (int i = 0; i < 300; ++i) out = weighted_rig.step();
  EXPECT_NEAR(out.gyro_time_var_s2, 1e-8 * (64.0 + 16.0 + 4.0 + 1.0) / 225.0, 1e-20);

  // One sensor: its own.
  Board one = thesis_board(1);
  one.params.gyro_time_var_s2[0] = 3e-8;
  Rig one_rig(one, at_rest(), 5);
  EXPECT_DOUBLE_EQ(one_rig.step().gyro_time_var_s2, 3e-8);
}

// ---- Per-sensor biases -----------------------------------------------------------------------

TEST(SensorArrayBias, RelativeGyroBiasesAreLearnedAndTheOutputAveragesNoise) {
  Board b = biased_board();
  Vec3 common;
  const auto beta = board_biases(b, b.gyro_bias, Quantity::gyro, &common);
  Rig rig(b, smooth_motion(1.0, 0.5), 3);
  ErrorStats st;
  for (int i = 0; i < 3000; ++i) {
    const BoardSample out = rig.step();
    if (i < 1000) continue;
    st.add(out.gyro_radps - rig.truth().omega_radps - common, out.gyro_noise_var_radps2);
  }
  const double sigma_n = sigma_gyro() / 2.0;
  // The output's bias is the common (weighted mean) bias, its noise σ/√N.
  EXPECT_LT(st.mean().cwiseAbs().maxCoeff(), 4.0 * sigma_n / std::sqrt(st.n));
  EXPECT_NEAR(std::sqrt(st.var()) / sigma_n, 1.0, 0.03);
  for (int k = 0; k < 4; ++k) {
    const auto uk = static_cast<std::size_t>(k);
    EXPECT_LT((rig.array().relative_bias_board(k, Quantity::gyro) - beta[uk]).norm(), 1e-4) << k;
    // Per-sensor bias = EKF common bias (rotated to the sensor) + relative bias.
    EXPECT_LT((rig.array().gyro_bias_sensor_radps(k, common) - b.gyro_bias[uk]).norm(), 1e-4) << k;
    EXPECT_EQ(rig.array().sensor_state(k), SensorState::ok);
  }
  // The constraint: the weighted mean of the relative biases is zero.
  Vec3 mean = Vec3::Zero();
  for (int k = 0; k < 4; ++k) mean += rig.array().relative_bias_board(k, Quantity::gyro) / 4.0;
  EXPECT_LT(mean.norm(), 1e-12);
}

TEST(SensorArrayBias, RelativeBiasesKeepTheOneOverSqrtNGainWhenSensorsComeAndGo) {
  // Every sensor misses 20 % of its gyro samples at random. A plain average then jumps between
  // the biases of whichever sensors are present; with the relative biases removed the output
  // stays at the common bias and its noise follows the number of sensors present.
  Board b = biased_board();
  Vec3 common;
  board_biases(b, b.gyro_bias, Quantity::gyro, &common);
  Rig rig(b, smooth_motion(1.0, 0.5), 11);
  std::mt19937_64 drop_rng(5);
  std::bernoulli_distribution drop(0.2);
  ErrorStats ours, plain;
  double expected_var = 0.0;
  int expected_n = 0;
  for (int i = 0; i < 6000; ++i) {
    const BoardSample out = rig.step([&](int cycle, Rig::Samples& s) {
      if (cycle < 200) return;  // a clean start
      for (int k = 0; k < 4; ++k) s[static_cast<std::size_t>(k)].has_gyro = !drop(drop_rng);
    });
    if (i < 1000 || !out.has_gyro) continue;
    Vec3 avg = Vec3::Zero();
    int present = 0;
    for (int k = 0; k < 4; ++k) {
      const auto uk = static_cast<std::size_t>(k);
      if (!rig.samples()[uk].has_gyro) continue;
      avg += b.params.geometry[uk].R_board_from_sensor * rig.samples()[uk].gyro_radps;
      ++present;
    }
    avg /= present;
    const Vec3 truth = rig.truth().omega_radps + common;
    ours.add(out.gyro_radps - truth, out.gyro_noise_var_radps2);
    plain.add(avg - truth, 0.0);
    expected_var += kMpu9250Noise.gyro_var_radps2 / present;
    ++expected_n;
    EXPECT_EQ(std::popcount(out.gyro_sensor_mask), present);
  }
  expected_var /= expected_n;
  std::printf("  with 20%% dropouts: error std ours %.3g, plain average %.3g, ideal %.3g rad/s\n",
              std::sqrt(ours.rms() * ours.rms()), plain.rms(), std::sqrt(expected_var));
  EXPECT_NEAR(ours.rms() * ours.rms() / expected_var, 1.0, 0.05);
  EXPECT_NEAR(ours.reported_var() / expected_var, 1.0, 0.03);
  EXPECT_GT(plain.rms(), 3.0 * ours.rms());
  for (int k = 0; k < 4; ++k) EXPECT_NE(rig.array().sensor_state(k), SensorState::excluded);
}

TEST(SensorArrayBias, LargeTurnOnBiasesAreLearnedNotVotedOut) {
  // Uncalibrated MPU-9250 gyros: up to ±5 °/s each (hundreds of σ apart).
  Board b = thesis_board(4);
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(-deg_to_rad(5.0), deg_to_rad(5.0));
  for (int k = 0; k < 4; ++k) b.gyro_bias[static_cast<std::size_t>(k)] = Vec3(u(rng), u(rng), u(rng));
  const auto beta = board_biases(b, b.gyro_bias, Quantity::gyro, nullptr);
  Rig rig(b, smooth_motion(1.0, 0.5), 4);
  for (int i = 0; i < 1000; ++i) {
    const BoardSample out = rig.step();
    ASSERT_EQ(out.gyro_sensor_mask, 0xFu) << "cycle " << i;
  }
  for (int k = 0; k < 4; ++k) {
    EXPECT_EQ(rig.array().health(k).channel[0].rejections, 0u);
    EXPECT_LT((rig.array().relative_bias_board(k, Quantity::gyro) - beta[static_cast<std::size_t>(k)]).norm(), 2e-4);
  }
}

TEST(SensorArrayBias, AccelerometerRelativeBiasesAreLearnedAtRest) {
  Board b = thesis_board(4);
  b.accel_bias =
      vectors({Vec3(0.05, -0.03, 0.02), Vec3(-0.02, 0.04, -0.06), Vec3(0.0, 0.0, 0.08), Vec3(0.03, 0.01, 0.0)});
  Vec3 common;
  const auto beta = board_biases(b, b.accel_bias, Quantity::accel, &common);
  Rig rig(b, at_rest(), 21);
  for (int i = 0; i < 4000; ++i) rig.step();
  for (int k = 0; k < 4; ++k)
    EXPECT_LT((rig.array().relative_bias_board(k, Quantity::accel) - beta[static_cast<std::size_t>(k)]).norm(), 1.5e-3)
        << k;
  // Dropping a sensor does not move the output: compare means with and without sensor 3.
  ErrorStats all, without;
  for (int i = 0; i < 1000; ++i) {
    const bool drop = (i / 100) % 2 == 1;
    const BoardSample out = rig.step([&](int, Rig::Samples& s) { s[3].has_accel = !drop; });
    (drop ? without : all).add(out.accel_mps2 - rig.truth().f_origin_mps2 - common, 0.0);
  }
  const double sem = std::sqrt(kMpu9250Noise.accel_var_mps2sq / 3.0 / 500.0);
  EXPECT_LT((all.mean() - without.mean()).cwiseAbs().maxCoeff(), 5.0 * sem);
  // ... while a plain average would have moved by β_3 / 3.
  EXPECT_GT(beta[3].cwiseAbs().maxCoeff() / 3.0, 10.0 * sem);
}

TEST(SensorArrayNoise, MeasuredNoiseScaleFollowsNoisierSensors) {
  // The sensors are twice as noisy (variance) as their figures say: the inter-sensor residuals
  // show it, the reported variance follows, and the thresholds widen so nothing is voted out.
  Board b = thesis_board(4);
  Rig rig(b, smooth_motion(0.5, 0.3), 8);
  Board truth_board = b;
  for (auto& n : truth_board.params.noise) {
    n.gyro_var_radps2 *= 2.0;
    n.accel_var_mps2sq *= 2.0;
  }
  Rig noisy(truth_board, smooth_motion(0.5, 0.3), 8);  // generates the samples
  SensorArray array(b.params);                         // believes the datasheet
  ErrorStats g;
  for (int i = 0; i < 6000; ++i) {
    noisy.step();
    const BoardSample out = array.combine(std::span<const ImuSample>(noisy.samples().data(), 4));
    if (i < 4000) continue;
    g.add(out.gyro_radps - noisy.truth().omega_radps, out.gyro_noise_var_radps2);
  }
  EXPECT_NEAR(array.state().noise_scale[0], 2.0, 0.15);
  EXPECT_NEAR(g.reported_var() / g.var(), 1.0, 0.1);
  std::uint32_t rejections = 0;
  for (int k = 0; k < 4; ++k) {
    rejections += array.health(k).channel[0].rejections;
    EXPECT_EQ(array.sensor_state(k), SensorState::ok);
  }
  EXPECT_LE(rejections, 5u);
}

// ---- Saving and restoring --------------------------------------------------------------------

TEST(SensorArrayState, RestoredStateContinuesIdentically) {
  Board b = biased_board();
  Rig rig(b, smooth_motion(1.0, 0.5), 13);
  for (int i = 0; i < 500; ++i) {
    rig.step([](int cycle, Rig::Samples& s) {
      if (cycle % 37 == 0) s[2].gyro_radps.x() += 1.0;  // some history in the health too
    });
  }
  SensorArray copy(b.params);
  copy.set_state(rig.array().state());
  for (int i = 0; i < 300; ++i) {
    const BoardSample a = rig.step();
    const BoardSample c = copy.combine(std::span<const ImuSample>(rig.samples().data(), 4));
    ASSERT_EQ(a.gyro_radps, c.gyro_radps);
    ASSERT_EQ(a.accel_mps2, c.accel_mps2);
    ASSERT_EQ(a.field_uT, c.field_uT);
    ASSERT_EQ(a.gyro_noise_var_radps2, c.gyro_noise_var_radps2);
    ASSERT_EQ(a.gyro_sensor_mask, c.gyro_sensor_mask);
  }
  SensorArray fresh(b.params);
  fresh.set_state(rig.array().state());
  fresh.reset();
  EXPECT_EQ(fresh.state().cycles, 0u);
  EXPECT_EQ(fresh.sensor_state(0), SensorState::missing);
}

TEST(SensorArrayOneSensor, DropoutThenImmediateReturn) {
  Board b = thesis_board(1);
  const FaultRun r = run_fault(b, smooth_motion(0.5, 0.3), 1000, 0, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart && c < kFaultStart + 50) s[0].has_gyro = s[0].has_accel = s[0].has_mag = false;
  });
  EXPECT_FALSE(r.out[kFaultStart].has_gyro);
  EXPECT_EQ(r.health[kFaultStart + 20].state, SensorState::missing);
  EXPECT_TRUE(r.out[kFaultStart + 50].has_gyro);  // nothing to compare with: back at once
  EXPECT_EQ(r.health[kFaultStart + 50].state, SensorState::ok);
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart + 50, 1000), 5.0);
}

TEST(SensorArrayOneSensor, StuckIsStillDetected) {
  Board b = thesis_board(1);
  Vec3 frozen;
  const FaultRun r = run_fault(b, smooth_motion(0.5, 0.3), 800, 0, [&](int c, Rig::Samples& s) {
    if (c == kFaultStart) frozen = s[0].gyro_radps;
    if (c >= kFaultStart && c < 600) s[0].gyro_radps = frozen;
  });
  EXPECT_FALSE(r.out[kFaultStart + 9].has_gyro);
  EXPECT_EQ(r.health[kFaultStart + 9].channel[0].fault, FaultKind::stuck);
  EXPECT_FALSE(r.out[600 + static_cast<int>(0.9 / kDt)].has_gyro);  // recovery_time_s of good values first
  EXPECT_TRUE(r.out[600 + static_cast<int>(1.05 / kDt)].has_gyro);
}

TEST(SensorArrayMag, SlowMagnetometerWithRelativeOffsets) {
  // Magnetometers deliver every 5th cycle, sensor 2's misses half of them; residual hard-iron
  // differences of a few µT are learned, so the output does not step with the mask.
  Board b = thesis_board(4);
  b.mag_bias = vectors({Vec3(2.0, -1.0, 0.5), Vec3(-1.5, 0.0, 2.0), Vec3(3.0, 3.0, -3.0), Vec3(0.0, -2.0, 0.0)});
  Vec3 common;
  board_biases(b, b.mag_bias, Quantity::mag, &common);
  Rig rig(b, smooth_motion(0.5, 0.3), 31);
  ErrorStats st;
  int outputs = 0;
  for (int i = 0; i < 6000; ++i) {
    const BoardSample out = rig.step([](int c, Rig::Samples& s) {
      for (auto& x : s) x.has_mag = c % 5 == 0;
      if ((c / 5) % 2 == 1) s[2].has_mag = false;
    });
    EXPECT_EQ(out.has_mag, i % 5 == 0);
    if (!out.has_mag) continue;
    ++outputs;
    EXPECT_EQ(out.mag_sensor_mask, ((i / 5) % 2 == 1) ? 0xBu : 0xFu);
    if (i < 3000) continue;
    st.add(out.field_uT - rig.truth().field_uT - common, out.field_noise_var_uT2);
  }
  EXPECT_EQ(outputs, 1200);
  EXPECT_LT(st.mean().cwiseAbs().maxCoeff(), 0.1);
  EXPECT_NEAR(st.var() / st.reported_var(), 1.0, 0.1);
  for (int k = 0; k < 4; ++k) EXPECT_EQ(rig.array().health(k).channel[2].state, SensorState::ok);
}

}  // namespace
}  // namespace imu::fusion
