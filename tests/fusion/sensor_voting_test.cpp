// The vote and fault detection: outliers, bias steps, stuck values, dropouts and two-sensor
// attribution, each injected into a synthetic board and timed against the injection.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <initializer_list>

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
  const int detect = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state != SensorState::ok; });
  const int excluded = r.first(kFaultStart, [&](int i) {
    const ChannelHealth& h = r.health[static_cast<std::size_t>(i)].channel[0];
    return h.state == SensorState::excluded && h.fault == FaultKind::stuck;
  });
  const int readmit = r.first(kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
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
  const int excluded = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[1].fault == FaultKind::stuck; });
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
  const int excluded = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::excluded; });
  const int readmit = r.first(kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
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
  std::printf("  small bias step %.2g rad/s: output step at exclusion %.2g rad/s (weight x step %.2g, "
              "noise sigma/2 %.2g)\n", step, jump, step / 4.0, sigma_gyro() / 2);
  EXPECT_LT(jump, step / 4.0 + 4.0 * sigma_gyro() / 2.0 / std::sqrt(excluded - kFaultStart));
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, kCycles), 5.5);
}

TEST(SensorArrayFaults, LargeGyroBiasStepIsRejectedFromItsFirstSample) {
  Board b = biased_board();
  const FaultRun r = run_fault(b, smooth_motion(1.0, 0.5), kCycles, 3, [&](int c, Rig::Samples& s) {
    if (c >= kFaultStart && c < kFaultEnd) s[3].gyro_radps += Vec3(0.05, -0.03, 0.0);
  });
  const int excluded = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::excluded; });
  const int readmit = r.first(kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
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
  const int rejected = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].rejections > 0; });
  const int excluded = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::excluded; });
  const int readmit = r.first(kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
  ASSERT_GE(excluded, 0);
  ASSERT_GE(readmit, 0);
  print_latency("gyro spikes (1 in 7)", rejected - kFaultStart, excluded - kFaultStart, readmit - kFaultEnd);
  EXPECT_EQ(rejected, kFaultStart);  // the first spike itself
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
  const int missing = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].state == SensorState::missing; });
  const int readmit = r.first(kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].state == SensorState::ok; });
  ASSERT_GE(missing, 0);
  ASSERT_GE(readmit, 0);
  print_latency("dropout", 0, missing - kFaultStart, readmit - kFaultEnd);
  EXPECT_EQ(r.out[kFaultStart].gyro_sensor_mask, 0xBu);  // out of the mask at once
  EXPECT_EQ(missing - kFaultStart, 10);                  // missing_timeout_s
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
  const int acc_excl = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[1].state == SensorState::excluded; });
  const int mag_excl = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[2].state == SensorState::excluded; });
  ASSERT_GE(acc_excl, 0);
  ASSERT_GE(mag_excl, 0);
  EXPECT_EQ(acc_excl, kFaultStart + 10);
  EXPECT_LE(mag_excl - kFaultStart, 3);
  print_latency("accel spikes (1 in 5)", 0, acc_excl - kFaultStart, -1);
  print_latency("mag step 6 uT", 0, mag_excl - kFaultStart, -1);
  double worst_acc = 0.0, worst_mag = 0.0;
  for (int i = kFaultStart - 100; i < kFaultEnd; ++i) {
    const BoardSample& o = r.out[static_cast<std::size_t>(i)];
    worst_acc = std::max(worst_acc, (o.accel_mps2 - r.truth[static_cast<std::size_t>(i)].f_origin_mps2 - r.common_accel).cwiseAbs().maxCoeff() / std::sqrt(o.accel_noise_var_mps2sq));
    worst_mag = std::max(worst_mag, (o.field_uT - r.truth[static_cast<std::size_t>(i)].field_uT).cwiseAbs().maxCoeff() / std::sqrt(o.field_noise_var_uT2));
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
  const int fused = r.first(kFaultStart, [&](int i) { return (r.out[static_cast<std::size_t>(i)].gyro_sensor_mask & 0x8u) != 0u; });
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
  const int excluded = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::excluded; });
  ASSERT_GE(excluded, 0);
  const int readmit = r.first(excluded, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
  ASSERT_GE(readmit, 0);
  EXPECT_GE(readmit - excluded, static_cast<int>(3.0 / kDt));
  EXPECT_LE(readmit - excluded, static_cast<int>(5.0 / kDt));
  EXPECT_LT(r.max_gyro_error_sigmas(kFaultStart - 100, 1500), 5.0);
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
  const int excluded = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::excluded; });
  const int readmit = r.first(kFaultEnd, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].state == SensorState::ok; });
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
  const int ambiguous = r.first(kFaultStart, [&](int i) { return r.health[static_cast<std::size_t>(i)].channel[0].fault == FaultKind::disagreement; });
  ASSERT_GE(ambiguous, 0);
  EXPECT_EQ(r.states.back()[0], SensorState::suspect);
  EXPECT_EQ(r.states.back()[1], SensorState::suspect);
  EXPECT_EQ(r.out.back().gyro_sensor_mask, 0x3u);
  // The output is off by half the drift, and says so: its normalised error stays bounded.
  double worst_nees = 0.0;
  for (int i = kFaultStart; i < 2000; ++i) {
    const Vec3 e = r.gyro_error(i);
    worst_nees = std::max(worst_nees, e.squaredNorm() / (3.0 * r.out[static_cast<std::size_t>(i)].gyro_noise_var_radps2));
  }
  EXPECT_GT(r.gyro_error(1999).norm(), 0.01);
  EXPECT_LT(worst_nees, 12.0);
}

}  // namespace
}  // namespace imu::fusion
