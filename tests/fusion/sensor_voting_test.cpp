// The vote and fault detection: outliers, bias steps, stuck values, dropouts and two-sensor
// attribution, each injected into a synthetic board and timed against the injection.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <initializer_list>
#include <vector>

#include "fusion/sensor_array.hpp"
#include "fusion/sensor_voting.hpp"
#include "tests/fusion/sensor_array_rig.hpp"

namespace imu::fusion {
namespace {

using namespace test_rig;

// ---- The vote on its own ---------------------------------------------------------------------

std::array<VoteCandidate, kMaxSensors> candidates(std::initializer_list<Vec3> values, double var) {
  std::array<VoteCandidate, kMaxSensors> c{};
  std::size_t i = 0;
  for (const Vec3& v : values) {
    c[i].value = v;
    c[i].var = var;
    c[i].eligible = true;
    ++i;
  }
  return c;
}

TEST(SensorVoting, OutlierAmongFourIsDroppedAndTheRestKept) {
  // A 10σ outlier also pulls the others' leave-one-out residuals by 10σ/3; only it goes.
  auto c = candidates({Vec3(0, 0, 0), Vec3(0.5, 0, 0), Vec3(0, -0.5, 0), Vec3(10, 0, 0)}, 1.0);
  const VoteResult r = vote(c, VoteParams{});
  EXPECT_EQ(r.outcome[3], VoteOutcome::rejected);
  EXPECT_EQ(r.included_mask, 0x7u);
  EXPECT_LT((r.consensus - Vec3(0.5 / 3, -0.5 / 3, 0)).norm(), 1e-12);
  EXPECT_NEAR(r.consensus_var, 1.0 / 3.0, 1e-12);
  // Two bad ones of five: both go, worst first.
  auto c5 = candidates({Vec3(0, 0, 0), Vec3(0.3, 0, 0), Vec3(0, 0.3, 0), Vec3(12, 0, 0), Vec3(0, 0, -8)}, 1.0);
  const VoteResult r5 = vote(c5, VoteParams{});
  EXPECT_EQ(r5.included_mask, 0x7u);
  // A floor on the residual keeps a statistically large but physically small one in.
  VoteParams floor;
  floor.tolerance = 20.0;
  EXPECT_EQ(vote(c, floor).included_mask, 0xFu);
}

TEST(SensorVoting, TwoCandidatesAreOnlyBlamedOnEvidence) {
  const double var = 1.0;
  auto c = candidates({Vec3(0, 0, 0), Vec3(0, 0, 9)}, var);  // χ² = 81/2 > 25
  // No evidence: both stay, flagged ambiguous; the variance covers either being wrong.
  VoteResult r = vote(c, VoteParams{});
  EXPECT_EQ(r.included_mask, 0x3u);
  EXPECT_EQ(r.outcome[0], VoteOutcome::ambiguous);
  EXPECT_NEAR(r.ambiguity_var, 0.5 * (0.25 + 0.25) * 81.0 / 3.0, 1e-12);
  // A jump in sensor 1's own history: it is blamed.
  c[0].jump_chi2 = 1.0;
  c[1].jump_chi2 = 60.0;
  r = vote(c, VoteParams{});
  EXPECT_EQ(r.included_mask, 0x1u);
  EXPECT_EQ(r.outcome[1], VoteOutcome::rejected);
  // Both jump (a shock): no attribution by rule 1; a record of rejections decides.
  c[0].jump_chi2 = 50.0;
  c[0].suspect = true;
  r = vote(c, VoteParams{});
  EXPECT_EQ(r.included_mask, 0x2u);
}

// ---- Faults ----------------------------------------------------------------------------------

TEST(SensorArrayFaults, StuckGyroIsExcludedAndReadmitted) {
  // Registers freeze at the last value while the board keeps moving slowly.
  Board b = biased_board();
  Vec3 frozen = Vec3::Zero();
  const FaultRun r = run_fault(b, smooth_motion(0.3, 0.3), kCycles, 2, [&](int c, Rig::Samples& s) {
    if (c == kFaultStart - 1) frozen = s[2].gyro_radps;
    if (c >= kFaultStart && c < kFaultEnd) s[2].gyro_radps = frozen;
  });
  const int detect = r.first(
      kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state != SensorState::ok; });
  const int excluded = r.first(kFaultStart, [&](int i) {
    const ChannelHealth& h = r.health[static_cast<std::size_t>(i)].channel[0];
    return h.state == SensorState::excluded && h.fault == FaultKind::stuck;
  });
  const int readmit = r.first(
      kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
  ASSERT_GE(detect, 0);
  ASSERT_GE(excluded, 0);
  ASSERT_GE(readmit, 0);
  print_latency("stuck gyro (moving)", detect - kFaultStart, excluded - kFaultStart, readmit - kFaultEnd);
  // Ten identical samples = the first frozen one and nine repeats of it.
  EXPECT_LE(excluded - kFaultStart, 9);
  EXPECT_EQ(r.out[static_cast<std::size_t>(excluded)].gyro_sensor_mask & 0x4u, 0u);
  // The readmission time, after the residual mean has decayed from the stuck period.
  EXPECT_GE(readmit - kFaultEnd, static_cast<int>(1.0 / kDt));
  EXPECT_LE(readmit - kFaultEnd, static_cast<int>(1.5 / kDt));
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, kCycles), 5.0);
  for (int k : {0, 1, 3}) EXPECT_EQ(r.states.back()[static_cast<std::size_t>(k)], SensorState::ok);
}

TEST(SensorArrayFaults, StuckSensorAtRestIsFoundByRepeats) {
  // At rest a frozen value agrees with the others; only the repeats give it away.
  Board b = biased_board();
  Vec3 frozen = Vec3::Zero();
  const FaultRun r = run_fault(b, at_rest(), 1000, 1, [&](int c, Rig::Samples& s) {
    if (c == kFaultStart) frozen = s[1].accel_mps2;
    if (c >= kFaultStart) s[1].accel_mps2 = frozen;
  });
  const int excluded = r.first(
      kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[1].fault == FaultKind::stuck; });
  ASSERT_GE(excluded, 0);
  EXPECT_EQ(excluded - kFaultStart, 9);
  EXPECT_EQ(r.out.back().accel_sensor_mask, 0xDu);
  EXPECT_EQ(r.states.back()[1], SensorState::excluded);
}

TEST(SensorArrayFaults, SmallGyroBiasStepIsFoundByTheResidualMean) {
  // A step of 3.5 σ (single samples mostly pass the 5 σ test) on one axis.
  Board b = biased_board();
  const double step = 3.5 * sigma_gyro();
  const FaultRun r = run_fault(b, smooth_motion(1.0, 0.5), kCycles, 1, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart && c < kFaultEnd) s[1].gyro_radps.y() += step;
  });
  const int excluded = r.first(kFaultStart, [&](int i) {
    return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::excluded;
  });
  const int readmit = r.first(
      kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
  ASSERT_GE(excluded, 0);
  ASSERT_GE(readmit, 0);
  print_latency("small gyro bias step", excluded - kFaultStart, excluded - kFaultStart, readmit - kFaultEnd);
  EXPECT_LE(excluded - kFaultStart, 40);
  EXPECT_LE(readmit - kFaultEnd, static_cast<int>(2.0 / kDt));
  // Before detection the faulty sensor moved the output by at most its weight times the step;
  // after exclusion nothing remains of it.
  const Vec3 before = r.mean_gyro_error(kFaultStart - 200, kFaultStart);
  const Vec3 after = r.mean_gyro_error(excluded + 1, excluded + 201);
  EXPECT_LT((after - before).norm(), 4.0 * sigma_gyro() / std::sqrt(3.0 * 200.0));
  // While undetected the sensor pulls the output by its weight times the step; the output
  // steps back by that much at the exclusion (means over the detection window and after).
  const Vec3 during = r.mean_gyro_error(kFaultStart, excluded);
  const double jump = (during - after).norm();
  std::printf(
      "  small bias step %.2g rad/s: output step at exclusion %.2g rad/s (weight x step %.2g, "
      "noise sigma/2 %.2g)\n",
      step, jump, step / 4.0, sigma_gyro() / 2);
  EXPECT_LT(jump, step / 4.0 + 4.0 * sigma_gyro() / 2.0 / std::sqrt(excluded - kFaultStart));
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, kCycles), 5.5);
  // Its share of the output: a quarter until the residual mean fails the step test, which with
  // three others to blame it excludes it at once (no partial weight); then, a mean over about a
  // second, it falls to nothing while the sensor is excluded.
  auto share = [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].fused_share; };
  for (int i = kFaultStart - 100; i < excluded; ++i) ASSERT_NEAR(share(i), 0.25, 1e-9) << i;
  for (int i = excluded; i < excluded + 300; ++i) ASSERT_LT(share(i + 1), share(i)) << i;
  EXPECT_LT(share(excluded + 300), 0.25 * 0.06);
}

TEST(SensorArrayFaults, LargeGyroBiasStepIsRejectedFromItsFirstSample) {
  Board b = biased_board();
  const FaultRun r = run_fault(b, smooth_motion(1.0, 0.5), kCycles, 3, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart && c < kFaultEnd) s[3].gyro_radps += Vec3(0.05, -0.03, 0.0);
  });
  const int excluded = r.first(kFaultStart, [&](int i) {
    return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::excluded;
  });
  const int readmit = r.first(
      kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
  ASSERT_GE(excluded, 0);
  ASSERT_GE(readmit, 0);
  print_latency("large gyro bias step", 0, excluded - kFaultStart, readmit - kFaultEnd);
  EXPECT_EQ(r.out[kFaultStart].gyro_sensor_mask & 0x8u, 0u);  // never fused
  EXPECT_LE(excluded - kFaultStart, 2);
  EXPECT_LE(readmit - kFaultEnd, static_cast<int>(1.5 / kDt));
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, kCycles), 5.0);
  EXPECT_EQ(r.health.back().channel[0].exclusions, 1u);
}

TEST(SensorArrayFaults, SpikesAreRejectedThenTheSensorExcluded) {
  Board b = biased_board();
  const FaultRun r = run_fault(b, smooth_motion(1.0, 0.5), kCycles, 0, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart && c < kFaultEnd && (c - kFaultStart) % 7 == 0) s[0].gyro_radps.z() += 0.3;
  });
  const int rejected =
      r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].rejections > 0; });
  const int excluded = r.first(kFaultStart, [&](int i) {
    return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::excluded;
  });
  const int readmit = r.first(
      kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
  ASSERT_GE(excluded, 0);
  ASSERT_GE(readmit, 0);
  print_latency("gyro spikes (1 in 7)", rejected - kFaultStart, excluded - kFaultStart, readmit - kFaultEnd);
  EXPECT_EQ(rejected, kFaultStart);       // the first spike itself
  EXPECT_EQ(excluded, kFaultStart + 14);  // the third
  EXPECT_EQ(r.health[static_cast<std::size_t>(excluded)].channel[0].fault, FaultKind::outlier);
  EXPECT_LE(readmit - kFaultEnd, static_cast<int>(1.2 / kDt));
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, kCycles), 5.0);
}

TEST(SensorArrayFaults, DropoutLeavesNoStepEvenWithLargeRelativeBias) {
  Board b = biased_board();
  b.gyro_bias[2] = Vec3(0.1, -0.08, 0.06);  // far from the others
  const FaultRun r = run_fault(b, smooth_motion(1.0, 0.5), kCycles, 2, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart && c < kFaultEnd) s[2].has_gyro = s[2].has_accel = s[2].has_mag = false;
  });
  const int missing =
      r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].state == SensorState::missing; });
  const int readmit =
      r.first(kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].state == SensorState::ok; });
  ASSERT_GE(missing, 0);
  ASSERT_GE(readmit, 0);
  print_latency("dropout", 0, missing - kFaultStart, readmit - kFaultEnd);
  EXPECT_EQ(r.out[kFaultStart].gyro_sensor_mask, 0xBu);                    // out of the mask at once
  EXPECT_EQ(missing - kFaultStart, 10);                                    // missing_timeout_s
  EXPECT_EQ(r.health[kFaultEnd].channel[0].state, SensorState::excluded);  // probation
  EXPECT_LE(readmit - kFaultEnd, static_cast<int>(1.1 / kDt));
  // No step at either transition: the mean error over 100 samples either side agrees.
  for (const int edge : {kFaultStart, readmit}) {
    const Vec3 d = r.mean_gyro_error(edge, edge + 100) - r.mean_gyro_error(edge - 100, edge);
    std::printf("  dropout edge at %d: output mean moved %.2g rad/s (plain average would: %.2g)\n", edge, d.norm(),
                (b.params.geometry[2].R_board_from_sensor * b.gyro_bias[2] - r.common_gyro).norm() / 3.0);
    EXPECT_LT(d.norm(), 5.0 * sigma_gyro() / std::sqrt(3.0 * 100.0));
  }
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, kCycles), 5.0);
}

TEST(SensorArrayFaults, AccelerometerSpikeAndMagnetometerStepOnAMovingBoard) {
  // Lever arms active (brisk motion); sensor 1's accelerometer spikes, its magnetometer steps.
  Board b = biased_board();
  const FaultRun r = run_fault(b, smooth_motion(2.0, 1.0), kCycles, 1, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart && c < kFaultEnd) {
      if ((c - kFaultStart) % 5 == 0) s[1].accel_mps2.x() += 1.0;
      s[1].field_uT.y() += 6.0;
    }
  });
  const int acc_excl = r.first(kFaultStart, [&](int i) {
    return r.health[static_cast<std::size_t>(i)].channel[1].state == SensorState::excluded;
  });
  const int mag_excl = r.first(kFaultStart, [&](int i) {
    return r.health[static_cast<std::size_t>(i)].channel[2].state == SensorState::excluded;
  });
  ASSERT_GE(acc_excl, 0);
  ASSERT_GE(mag_excl, 0);
  EXPECT_EQ(acc_excl, kFaultStart + 10);
  EXPECT_LE(mag_excl - kFaultStart, 3);
  print_latency("accel spikes (1 in 5)", 0, acc_excl - kFaultStart, -1);
  print_latency("mag step 6 uT", 0, mag_excl - kFaultStart, -1);
  double worst_acc = 0.0, worst_mag = 0.0;
  for (int i = kFaultStart - 100; i < kFaultEnd; ++i) {
    const BoardSample& o = r.out[static_cast<std::size_t>(i)];
    worst_acc = std::max(
        worst_acc,
        (o.accel_mps2 - r.truth[static_cast<std::size_t>(i)].f_origin_mps2 - r.common_accel).cwiseAbs().maxCoeff() /
            std::sqrt(o.accel_noise_var_mps2sq));
    worst_mag = std::max(worst_mag, (o.field_uT - r.truth[static_cast<std::size_t>(i)].field_uT).cwiseAbs().maxCoeff() /
                                        std::sqrt(o.field_noise_var_uT2));
  }
  EXPECT_LT(worst_acc, 5.0);
  EXPECT_LT(worst_mag, 5.0);
  EXPECT_EQ(r.health.back().channel[0].state, SensorState::ok);  // its gyro was never at fault
}

TEST(SensorArrayFaults, SensorFirstSeenLateLearnsBeforeItIsFused) {
  Board b = biased_board();
  b.gyro_bias[3] = Vec3(0.08, 0.05, -0.07);
  const FaultRun r = run_fault(b, smooth_motion(1.0, 0.5), 1200, 3, [&](int c, Rig::Samples& s) {
    if (c < kFaultStart) s[3].has_gyro = s[3].has_accel = s[3].has_mag = false;
  });
  EXPECT_EQ(r.health[kFaultStart].channel[0].state, SensorState::excluded);
  EXPECT_EQ(r.health[kFaultStart].channel[0].fault, FaultKind::learning);
  const int fused =
      r.first(kFaultStart, [&](int i) { return (r.out[static_cast<std::size_t>(i)].gyro_sensor_mask & 0x8u) != 0u; });
  ASSERT_GE(fused, 0);
  EXPECT_LE(fused - kFaultStart, static_cast<int>(1.6 / kDt));
  const Vec3 d = r.mean_gyro_error(fused, fused + 100) - r.mean_gyro_error(fused - 100, fused);
  EXPECT_LT(d.norm(), 5.0 * sigma_gyro() / std::sqrt(3.0 * 100.0));
}

TEST(SensorArrayFaults, BiasStepThatStaysIsRelearnedAndReadmitted) {
  Board b = biased_board();
  b.params.relearn_after_s = 3.0;
  const FaultRun r = run_fault(b, smooth_motion(1.0, 0.5), 1500, 1, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart) s[1].gyro_radps += Vec3(0.0, 0.02, 0.0);
  });
  const int excluded = r.first(kFaultStart, [&](int i) {
    return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::excluded;
  });
  ASSERT_GE(excluded, 0);
  const int readmit = r.first(
      excluded, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
  ASSERT_GE(readmit, 0);
  EXPECT_GE(readmit - excluded, static_cast<int>(3.0 / kDt));
  EXPECT_LE(readmit - excluded, static_cast<int>(5.0 / kDt));
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, 1500), 5.0);
}

TEST(SensorArrayFaults, ABiasStepWithinTheToleranceWeighsTheSensorDownUntilItsBiasIsRelearned) {
  // 0.05 rad/s is under a 3 °/s tolerance: no fault, the sensor stays fused. Its residual mean,
  // which the noise cannot explain, takes it out of the weighting instead of a quarter of the
  // step reaching the output; once its relative bias has absorbed the step it weighs as before.
  Board b = biased_board();
  b.params.gyro.tolerance = deg_to_rad(3.0);
  constexpr int kCyclesLong = 5000;
  const double step = 0.05;
  const FaultRun r = run_fault(b, smooth_motion(1.0, 0.5), kCyclesLong, 1, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart) s[1].gyro_radps.x() += step;
  });
  for (int i = kFaultStart; i < kCyclesLong; ++i) {
    ASSERT_NE(r.out[static_cast<std::size_t>(i)].gyro_sensor_mask & 0x2u, 0u) << "cycle " << i;
    ASSERT_EQ(r.health[static_cast<std::size_t>(i)].channel[0].state, SensorState::ok) << "cycle " << i;
  }
  auto mean_var = [&](int a, int e) {
    double v = 0.0;
    for (int i = a; i < e; ++i) v += r.out[static_cast<std::size_t>(i)].gyro_noise_var_radps2;
    return v / (e - a);
  };
  const int onset = kFaultStart + 50;  // the residual mean's rise: 0.5 s
  const double during = std::abs(r.mean_gyro_error(onset, onset + 500).x());
  const double after = std::abs(r.mean_gyro_error(kCyclesLong - 500, kCyclesLong).x());
  const double var_before = mean_var(kFaultStart - 300, kFaultStart);
  const double var_during = mean_var(onset, onset + 500);
  const double var_after = mean_var(kCyclesLong - 500, kCyclesLong);
  std::printf(
      "  step within tolerance: mean error %.2g rad/s during, %.2g after (equal weights: %.2g); "
      "reported var x%.2f during, x%.2f after\n",
      during, after, step / 4.0, var_during / var_before, var_after / var_before);
  EXPECT_LT(during, step / 4.0 / 5.0);
  EXPECT_LT(after, step / 4.0 / 10.0);
  EXPECT_GT(var_during, 1.2 * var_before);  // three sensors' worth, not four
  EXPECT_LT(var_after, 1.1 * var_before);
  EXPECT_LT(r.max_gyro_error_sigmas(onset, kCyclesLong), 6.0);
}

// ---- Two sensors, one sensor ---------------------------------------------------------------

Board two_sensor_board() {
  Board b = thesis_board(2);
  b.gyro_bias = vectors({Vec3(0.01, -0.02, 0.005), Vec3(-0.01, 0.0, 0.02)});
  return b;
}

TEST(SensorArrayTwoSensors, SpikeIsAttributedByItsOwnHistory) {
  const FaultRun r = run_fault(two_sensor_board(), smooth_motion(0.5, 0.3), 1000, 1, [&](int c, Rig::Samples& s) {
    if (c == kFaultStart) s[1].gyro_radps.x() += 0.2;
  });
  EXPECT_EQ(r.out[kFaultStart].gyro_sensor_mask, 0x1u);
  EXPECT_EQ(r.health[kFaultStart].channel[0].state, SensorState::suspect);
  EXPECT_EQ(r.health[kFaultStart].channel[0].fault, FaultKind::outlier);
  EXPECT_EQ(r.states[kFaultStart][0], SensorState::ok);
  EXPECT_EQ(r.states.back()[1], SensorState::ok);  // a single spike does not exclude
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, 1000), 5.0);
}

TEST(SensorArrayTwoSensors, LargeStepIsAttributedAtItsOnsetAndExcluded) {
  const FaultRun r = run_fault(two_sensor_board(), smooth_motion(0.5, 0.3), kCycles, 1, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart && c < kFaultEnd) s[1].gyro_radps.z() -= 0.05;
  });
  const int excluded = r.first(kFaultStart, [&](int i) {
    return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::excluded;
  });
  const int readmit = r.first(
      kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
  ASSERT_GE(excluded, 0);
  ASSERT_GE(readmit, 0);
  EXPECT_EQ(excluded, kFaultStart + 2);
  EXPECT_EQ(r.states[kFaultStart + 100][0], SensorState::ok);
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, kCycles), 5.0);
}

TEST(SensorArrayTwoSensors, SlowDriftIsAmbiguousAndWidensTheVariance) {
  // Sensor 1 drifts by 0.03 rad/s over 10 s: no jump, no record — neither can be blamed.
  const FaultRun r = run_fault(two_sensor_board(), smooth_motion(0.5, 0.3), 2000, 1, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart) s[1].gyro_radps.y() += 0.03 * std::min(1.0, (c - kFaultStart) * kDt / 10.0);
  });
  const int ambiguous = r.first(kFaultStart, [&](int i) {
    return r.health[static_cast<std::size_t>(i)].channel[0].fault == FaultKind::disagreement;
  });
  ASSERT_GE(ambiguous, 0);
  EXPECT_EQ(r.states.back()[0], SensorState::suspect);
  EXPECT_EQ(r.states.back()[1], SensorState::suspect);
  EXPECT_EQ(r.out.back().gyro_sensor_mask, 0x3u);
  // The output is off by half the drift, and says so: its normalised error stays bounded.
  double worst_nees = 0.0;
  for (int i = kFaultStart; i < 2000; ++i) {
    const Vec3 e = r.gyro_error(i);
    worst_nees =
        std::max(worst_nees, e.squaredNorm() / (3.0 * r.out[static_cast<std::size_t>(i)].gyro_noise_var_radps2));
  }
  EXPECT_GT(r.gyro_error(1999).norm(), 0.01);
  EXPECT_LT(worst_nees, 12.0);
}

// ---- Quantised chips without white noise ---------------------------------------------------

// What chips whose noise is under one LSB deliver: the truth (with each sensor's biases) in the
// sensor's axes, rounded to its LSB.
Rig::Samples quantised(const Board& b, const Truth& tr) {
  Rig::Samples s{};
  auto round_to = [](const Vec3& v, double lsb) { return Vec3(((v / lsb).array().round() * lsb).matrix()); };
  for (int k = 0; k < b.params.sensor_count; ++k) {
    const auto uk = static_cast<std::size_t>(k);
    const SensorGeometry& g = b.params.geometry[uk];
    const SensorRange& r = b.params.range[uk];
    const Mat3 Rt = g.R_board_from_sensor.transpose();
    const Vec3 f = tr.f_origin_mps2 + lever_arm_accel_mps2(tr.omega_radps, tr.alpha_radps2, g.position_m);
    s[uk].t_s = tr.t_s;
    s[uk].gyro_radps = round_to(Rt * tr.omega_radps + b.gyro_bias[uk], r.gyro_range_radps / kFullScaleCounts);
    s[uk].accel_mps2 = round_to(Rt * f + b.accel_bias[uk], r.accel_range_mps2 / kFullScaleCounts);
    s[uk].field_uT = round_to(Rt * tr.field_uT + b.mag_bias[uk], r.field_lsb_uT);
    s[uk].has_gyro = s[uk].has_accel = s[uk].has_mag = true;
  }
  return s;
}

struct QuantisedRun {
  std::vector<BoardSample> out;
  std::vector<std::array<ChannelHealth, 4>> gyro;  // per cycle, per sensor
  std::uint32_t longest_gyro_run = 0;              // identical gyro values in a row, any sensor
};

QuantisedRun run_quantised(const Board& b, const MotionFn& motion, int cycles, const Rig::Fault& fault = {}) {
  SensorArray array(b.params);
  QuantisedRun r;
  Rig::Samples last{};
  std::array<std::uint32_t, 4> run{};
  for (int i = 0; i < cycles; ++i) {
    Rig::Samples s = quantised(b, motion(static_cast<double>(i) * kDt));
    if (fault) fault(i, s);
    std::array<ChannelHealth, 4> h{};
    r.out.push_back(array.combine(std::span<const ImuSample>(s.data(), 4)));
    for (std::size_t k = 0; k < 4; ++k) {
      run[k] = i > 0 && s[k].gyro_radps == last[k].gyro_radps ? run[k] + 1 : 1;
      r.longest_gyro_run = std::max(r.longest_gyro_run, run[k]);
      h[k] = array.health(static_cast<int>(k)).channel[0];
    }
    r.gyro.push_back(h);
    last = s;
  }
  return r;
}

TEST(SensorArrayQuantised, StillBoardReadingConstantValuesKeepsEverySensorFused) {
  // A still board: every chip repeats its reading from the first sample on. The four agree
  // with each other and quantisation explains the repeats: none is stuck.
  const Board b = biased_board();
  const QuantisedRun r = run_quantised(b, at_rest(), 1500);
  EXPECT_EQ(r.longest_gyro_run, 1500u);
  for (std::size_t i = 0; i < r.out.size(); ++i) {
    ASSERT_EQ(r.out[i].gyro_sensor_mask, 0xFu) << i;
    ASSERT_EQ(r.out[i].accel_sensor_mask, 0xFu) << i;
    ASSERT_EQ(r.out[i].mag_sensor_mask, 0xFu) << i;
  }
  for (const ChannelHealth& h : r.gyro.back()) EXPECT_EQ(h.state, SensorState::ok);
}

TEST(SensorArrayQuantised, SlowTurnBelowOneLsbPerSampleKeepsEverySensorFused) {
  // The board turns to and fro about z at under 0.1 LSB of gyro change per sample: each chip
  // repeats for tens of samples, then steps one LSB, each at its own time.
  const double w = 2.0 * kPi * 0.05, amp = 0.02;
  const MotionFn slow = [=](double t) {
    Truth tr = at_rest()(t);
    tr.omega_radps = Vec3(0.0, 0.0, amp * std::sin(w * t));
    tr.alpha_radps2 = Vec3(0.0, 0.0, amp * w * std::cos(w * t));
    const double heading = amp / w * (1.0 - std::cos(w * t));
    tr.field_uT = Eigen::AngleAxisd(-heading, Vec3::UnitZ()) * tr.field_uT;
    return tr;
  };
  const Board b = biased_board();
  const double lsb = b.params.range[0].gyro_range_radps / kFullScaleCounts;
  ASSERT_LT(amp * w * kDt, 0.1 * lsb);
  const QuantisedRun r = run_quantised(b, slow, 2000);
  EXPECT_GE(r.longest_gyro_run, 2u * static_cast<std::uint32_t>(b.params.gyro.stuck_sample_count));
  for (std::size_t i = 0; i < r.out.size(); ++i) {
    ASSERT_EQ(r.out[i].gyro_sensor_mask, 0xFu) << i;
    ASSERT_EQ(r.out[i].accel_sensor_mask, 0xFu) << i;
    ASSERT_EQ(r.out[i].mag_sensor_mask, 0xFu) << i;
  }
  for (const ChannelHealth& h : r.gyro.back()) EXPECT_EQ(h.state, SensorState::ok);
}

TEST(SensorArrayQuantised, SensorFrozenWhileTheOthersMoveIsVotedOut) {
  // Still for 3 s, then the board turns; 1 s later sensor 2's gyro freezes.
  const MotionFn motion = [](double t) {
    Truth tr = at_rest()(t);
    if (t < 3.0) return tr;
    const double w = 2.0 * kPi * 0.5, u = t - 3.0;
    tr.omega_radps = Vec3(0.3 * std::sin(w * u), 0.2 * std::sin(1.3 * w * u), 0.4 * std::sin(0.7 * w * u));
    tr.alpha_radps2 =
        Vec3(0.3 * w * std::cos(w * u), 0.26 * w * std::cos(1.3 * w * u), 0.28 * w * std::cos(0.7 * w * u));
    return tr;
  };
  constexpr int kFreeze = 400;
  Vec3 frozen = Vec3::Zero();
  const Board b = biased_board();
  const QuantisedRun r = run_quantised(b, motion, 700, [&](int c, Rig::Samples& s) {
    if (c == kFreeze) frozen = s[2].gyro_radps;
    if (c >= kFreeze) s[2].gyro_radps = frozen;
  });
  for (int i = 0; i < kFreeze; ++i) ASSERT_EQ(r.out[static_cast<std::size_t>(i)].gyro_sensor_mask, 0xFu) << i;
  int excluded = -1;
  for (int i = kFreeze; i < 700 && excluded < 0; ++i) {
    const ChannelHealth& h = r.gyro[static_cast<std::size_t>(i)][2];
    if (h.state == SensorState::excluded && h.fault == FaultKind::stuck) excluded = i;
  }
  ASSERT_GE(excluded, 0);
  EXPECT_LE(excluded - kFreeze, b.params.gyro.stuck_sample_count - 1);
  for (int i = excluded; i < 700; ++i) ASSERT_EQ(r.out[static_cast<std::size_t>(i)].gyro_sensor_mask, 0xBu) << i;
  for (const std::size_t k : {0u, 1u, 3u}) EXPECT_EQ(r.gyro.back()[k].state, SensorState::ok) << k;
}

TEST(SensorArrayQuantised, SensorsThatAllFreezeTogetherAreNotAllExcluded) {
  // Every gyro repeats its last value from one cycle on (a reader that stopped updating): the
  // four agree with each other, and nothing says which is wrong; none is voted out.
  const MotionFn motion = smooth_motion(0.5, 0.3);
  std::array<Vec3, 4> frozen{};
  const QuantisedRun r = run_quantised(biased_board(), motion, 900, [&](int c, Rig::Samples& s) {
    for (std::size_t k = 0; k < 4; ++k) {
      if (c == 500) frozen[k] = s[k].gyro_radps;
      if (c >= 500) s[k].gyro_radps = frozen[k];
    }
  });
  for (std::size_t i = 0; i < r.out.size(); ++i) ASSERT_EQ(r.out[i].gyro_sensor_mask, 0xFu) << i;
}

TEST(SensorArrayFaults, NothingFusedIsSaidInTheSameCycle) {
  // All gyros absent for one cycle, then a lone sensor excluded as stuck: the output has no
  // gyro and an empty mask in that very cycle (the estimator then holds its last rate).
  Rig rig(biased_board(), smooth_motion(0.5, 0.3), 3);
  for (int i = 0; i < 300; ++i) ASSERT_TRUE(rig.step().has_gyro);
  const BoardSample gone = rig.step([](int, Rig::Samples& s) {
    for (auto& x : s) x.has_gyro = false;
  });
  EXPECT_FALSE(gone.has_gyro);
  EXPECT_EQ(gone.gyro_sensor_mask, 0u);
  EXPECT_TRUE(gone.has_accel);
  EXPECT_EQ(gone.accel_sensor_mask, 0xFu);
  EXPECT_EQ(rig.step().gyro_sensor_mask, 0xFu);  // back at once: it was never excluded

  Vec3 frozen = Vec3::Zero();
  const FaultRun lone = run_fault(thesis_board(1), smooth_motion(0.5, 0.3), 700, 0, [&](int c, Rig::Samples& s) {
    if (c == kFaultStart) frozen = s[0].gyro_radps;
    if (c >= kFaultStart) s[0].gyro_radps = frozen;
  });
  const int excluded = lone.first(kFaultStart, [&](int i) {
    return lone.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::excluded;
  });
  ASSERT_GE(excluded, 0);
  EXPECT_FALSE(lone.out[static_cast<std::size_t>(excluded)].has_gyro);
  EXPECT_EQ(lone.out[static_cast<std::size_t>(excluded)].gyro_sensor_mask, 0u);
  EXPECT_TRUE(lone.out[static_cast<std::size_t>(excluded - 1)].has_gyro);
}

}  // namespace
}  // namespace imu::fusion
