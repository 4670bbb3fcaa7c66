// The sampler under injected faults, on the register-level simulated board with a ManualClock
// (deterministic: every cycle is 10 ms of simulated time, waits move the clock, nothing
// sleeps). Each test injects one fault kind through sim.faults and asserts what the service
// promises: the fused output keeps its rate and accuracy with the remaining sensors, a failed
// sensor is marked within 50 ms, excluded, retried with backoff and readmitted only after it
// passes its checks, a hung mux is recovered through its RESET line, every event is counted,
// and wall-clock steps never reach the filter.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "ImuFusion.h"
#include "daemon/sampler.hpp"
#include "hal/sim/simulated_board.hpp"
#include "tests/support/simulated_sampler_stack.hpp"

namespace imu::daemon {
namespace {

using hal::sim::FaultKind;
using hal::sim::FaultSpec;

constexpr double kPeriod_s = 0.01;  // 100 Hz, the configured rate
constexpr std::uint32_t kAllSensors = 0xF;

// The daemon's sampling path as Service::build_board wires it for the simulated board, on a
// ManualClock, with the mux RESET line wired to the mux model unless told otherwise.
class Rig : public test::SimulatedSamplerStack {
 public:
  explicit Rig(std::vector<FaultSpec> faults, SamplerOptions options = {}, bool wire_mux_reset = true)
      : SimulatedSamplerStack(stack_options(std::move(faults), options, wire_mux_reset)) {}

 private:
  static test::SimulatedSamplerStackOptions stack_options(std::vector<FaultSpec> faults, SamplerOptions options,
                                                          bool wire_mux_reset) {
    test::SimulatedSamplerStackOptions o;
    o.faults = std::move(faults);
    o.sampler = options;
    o.wire_mux_reset = wire_mux_reset;
    return o;
  }
};

FaultSpec fault(int sensor, FaultKind kind, double start_s, double end_s, double magnitude = 0.0) {
  FaultSpec f;
  f.sensor = sensor;
  f.kind = kind;
  f.start_s = start_s;
  f.end_s = end_s;
  f.magnitude = magnitude;
  return f;
}

// Converged and accurate with all four sensors before any fault: the reference the fault
// tests are held to.
TEST(SamplerFaults, FaultFreeRunIsAccurateWithEverySensorFused) {
  Rig rig({});
  double worst_deg = 0.0;
  int fused_all = 0, counted = 0;
  rig.run_until(12.0, [&](const CycleRecord& r, double t) {
    if (t < 4.0) return;
    ++counted;
    worst_deg = std::max(worst_deg, rig.error_deg(r));
    fused_all += r.sensors_used_mask == kAllSensors ? 1 : 0;
    for (int k = 0; k < 4; ++k) EXPECT_EQ(r.sensors[static_cast<std::size_t>(k)].state, SensorState::ok);
  });
  EXPECT_TRUE(rig.last().initialised);
  EXPECT_LT(worst_deg, 2.0);
  EXPECT_EQ(fused_all, counted);
  EXPECT_EQ(rig.sampler().events().sensor_failures, 0u);
}

TEST(SamplerFaults, DisconnectedSensorIsFailedWithin50msExcludedRetriedAndReadmittedAfterProbation) {
  constexpr double kStart = 5.0, kEnd = 7.5;
  Rig rig({fault(1, FaultKind::disconnect, kStart, kEnd)});
  std::optional<double> failed_at, back_at, fused_again_at;
  double worst_deg = 0.0;
  int cycles_after_start = 0;
  rig.run_until(14.0, [&](const CycleRecord& r, double t) {
    const SensorCycleData& s1 = r.sensors[1];
    if (t >= 4.0) worst_deg = std::max(worst_deg, rig.error_deg(r));
    if (t >= kStart) ++cycles_after_start;
    if (!failed_at && s1.state == SensorState::failed) failed_at = t;
    if (failed_at && !back_at && s1.state != SensorState::failed) back_at = t;
    if (back_at && !fused_again_at && (r.sensors_used_mask & 2u) != 0) fused_again_at = t;
    if (t >= kStart + 0.05 && t < kEnd) {
      EXPECT_EQ(r.sensors_used_mask & 2u, 0u) << "a disconnected sensor is not fused, t=" << t;
      EXPECT_EQ(r.sensors_used_mask, kAllSensors & ~2u) << "the other three are, t=" << t;
    }
    EXPECT_EQ(r.sensors[0].state == SensorState::failed, false);
  });
  ASSERT_TRUE(failed_at);
  EXPECT_GE(*failed_at, kStart);
  EXPECT_LE(*failed_at - kStart, 0.05 + 1e-9) << "marked within 50 ms";
  // Rate: one record every cycle, fault or not.
  EXPECT_NEAR(cycles_after_start, (14.0 - kStart) / kPeriod_s, 2);
  EXPECT_LT(worst_deg, 2.0) << "accuracy kept with the remaining three";
  // Retries at +1 s (still disconnected) and then +2 s more (connected again): backoff.
  ASSERT_TRUE(back_at);
  EXPECT_GT(*back_at, kEnd);
  EXPECT_NEAR(*back_at - *failed_at, 1.0 + 2.0, 0.05);
  const SamplerEvents e = rig.sampler().events();
  EXPECT_EQ(e.sensor_failures, 1u);
  EXPECT_EQ(e.sensor_retries, 2u);
  EXPECT_EQ(e.sensor_recoveries, 1u);
  EXPECT_EQ(e.sensor_resumes, 1u) << "registers were kept: resumed without a reset";
  // Readmission only after probation: back on the bus is not fused yet.
  ASSERT_TRUE(fused_again_at) << "readmitted by the end";
  EXPECT_GE(*fused_again_at - *back_at, 0.5) << "fused only after agreeing for a while";
  EXPECT_EQ(rig.last().sensors_used_mask, kAllSensors);
  // Counted in health: the read errors of the outage.
  EXPECT_GT(rig.last().sensors[1].read_errors, 100u);
  EXPECT_EQ(rig.last().sensors[0].read_errors, 0u);
}

TEST(SamplerFaults, PermanentDisconnectIsRetriedWithDoublingIntervalUpToTheCap) {
  SamplerOptions options;
  options.retry_period_s = 0.5;
  options.retry_max_s = 4.0;
  Rig rig({fault(2, FaultKind::disconnect, 2.0, 1e300)}, options);
  std::vector<double> retry_times;
  std::uint64_t retries = 0;
  rig.run_until(30.0, [&](const CycleRecord&, double t) {
    const std::uint64_t now = rig.sampler().events().sensor_retries;
    if (now != retries) retry_times.push_back(t);
    retries = now;
  });
  ASSERT_GE(retry_times.size(), 6u);
  const double expected[] = {1.0, 2.0, 4.0, 4.0, 4.0};  // 0.5 -> 1 -> 2 -> 4 (cap) -> 4
  for (std::size_t i = 0; i + 1 < retry_times.size() && i < 5; ++i)
    EXPECT_NEAR(retry_times[i + 1] - retry_times[i], expected[i], 0.021) << "interval " << i;
  EXPECT_EQ(rig.sampler().events().sensor_recoveries, 0u);
  EXPECT_EQ(rig.last().sensors[2].state, SensorState::failed);
  EXPECT_EQ(rig.last().sensors_used_mask, kAllSensors & ~4u);
}

TEST(SamplerFaults, FrozenRegistersAreFailedWithin50msAndOnlyAResetBringsTheSensorBack) {
  constexpr double kStart = 5.0, kEnd = 7.5;
  Rig rig({fault(3, FaultKind::stuck, kStart, kEnd)});
  std::optional<double> failed_at;
  double worst_deg = 0.0, longest_cycle_us = 0.0;
  rig.run_until(14.0, [&](const CycleRecord& r, double t) {
    if (t >= 4.0) worst_deg = std::max(worst_deg, rig.error_deg(r));
    longest_cycle_us = std::max(longest_cycle_us, r.loop.cycle_time_us);
    if (!failed_at && r.sensors[3].state == SensorState::failed) failed_at = t;
    if (t >= kStart + 0.05 && t < kEnd) {
      EXPECT_EQ(r.sensors_used_mask & 8u, 0u) << t;
    }
  });
  ASSERT_TRUE(failed_at);
  EXPECT_LE(*failed_at - kStart, 0.05 + 1e-9);
  EXPECT_LT(worst_deg, 2.0);
  const SamplerEvents e = rig.sampler().events();
  // A frozen chip still answers: the retry re-initialises it (no resume), and while it is
  // still frozen that fails again; after the window it stays.
  EXPECT_EQ(e.sensor_resumes, 0u);
  // The reset's 150 ms of start-up waits pass between cycles: no cycle takes a period.
  EXPECT_LT(longest_cycle_us, 1e6 * kPeriod_s) << "re-initialisation never blocks the loop";
  EXPECT_GE(e.sensor_recoveries, 1u);
  EXPECT_GE(e.sensor_failures, e.sensor_recoveries);
  EXPECT_NE(rig.last().sensors[3].state, SensorState::failed);
  EXPECT_EQ(rig.last().sensors_used_mask, kAllSensors);
}

// A board at rest whose chips' noise is below one LSB: every burst repeats the last. The repeats
// of a chip whose bytes were not changing before are no frozen registers: none is failed, and
// the board stays fused. (A chip that freezes while it was changing is: the tests around.)
TEST(SamplerFaults, AQuietBoardAtRestStaysFused) {
  test::SimulatedSamplerStackOptions o;
  o.simulate = [](hal::sim::SimulationParams& p) {
    p.motion.kind = hal::sim::MotionKind::rest;
    p.errors.gyro_noise_density_dps_rthz = 0.0;
    p.errors.accel_noise_density_ug_rthz = 0.0;
    p.errors.mag_noise_uT = 0.0;
    p.errors.gyro_bias_random_walk_dps_rts = 0.0;
    p.errors.accel_bias_random_walk_mps2_rts = 0.0;
    p.environment.temperature_warmup_degC = 0.0;
  };
  test::SimulatedSamplerStack rig(o);
  double worst_deg = 0.0;
  int fused_all = 0, counted = 0, repeating = 0;
  rig.run_until(12.0, [&](const CycleRecord& r, double t) {
    if (t < 4.0) return;
    ++counted;
    worst_deg = std::max(worst_deg, rig.error_deg(r));
    fused_all += r.sensors_used_mask == kAllSensors ? 1 : 0;
    repeating += rig.reader().device(0).consecutive_stale_reads() > 0 ? 1 : 0;
  });
  EXPECT_GT(repeating, counted / 2) << "the bursts must repeat for the test to mean anything";
  EXPECT_EQ(rig.sampler().events().sensor_failures, 0u);
  EXPECT_EQ(fused_all, counted);
  EXPECT_LT(worst_deg, 1.0);
}

// Frozen for good: every retry re-initialises the chip, finds the same bytes again and fails
// it again; it is never fused, however many retries (1, 2, 4, 8, 16 s apart) it takes.
TEST(SamplerFaults, AChipFrozenForGoodIsFailedAgainAfterEveryReset) {
  constexpr double kStart = 5.0;
  Rig rig({fault(3, FaultKind::stuck, kStart, 1e300)});
  int fused_frozen = 0;
  rig.run_until(40.0, [&](const CycleRecord& r, double t) {
    if (t >= kStart + 0.05 && (r.sensors_used_mask & 8u) != 0) ++fused_frozen;
  });
  const SamplerEvents e = rig.sampler().events();
  std::printf("frozen for good: %llu failures, %llu re-initialisations\n",
              static_cast<unsigned long long>(e.sensor_failures), static_cast<unsigned long long>(e.sensor_recoveries));
  EXPECT_GE(e.sensor_recoveries, 4u) << "the retries must have come";
  EXPECT_EQ(e.sensor_failures, e.sensor_recoveries + 1) << "each re-initialisation fails again";
  EXPECT_EQ(rig.last().sensors[3].state, SensorState::failed);
  EXPECT_EQ(fused_frozen, 0);
}

TEST(SamplerFaults, FrozenReadLimitIsHowManyIdenticalBurstsFailAChip) {
  // A chip frozen from kStart repeats its last burst: the limit-th identical read (counting
  // the last good one) fails it, (limit − 1) cycles in.
  constexpr double kStart = 5.0;
  for (const int limit : {4, 12}) {
    SamplerOptions options;
    options.frozen_read_limit = limit;
    Rig rig({fault(3, FaultKind::stuck, kStart, 1e300)}, options);
    std::optional<double> failed_at;
    rig.run_until(kStart + 0.5, [&](const CycleRecord& r, double t) {
      if (!failed_at && r.sensors[3].state == SensorState::failed) failed_at = t;
    });
    ASSERT_TRUE(failed_at) << "limit " << limit;
    EXPECT_NEAR(*failed_at - kStart, (limit - 1) * kPeriod_s, 1.5 * kPeriod_s) << "limit " << limit;
  }
}

TEST(SamplerFaults, RetryStableSDecidesWhetherAFlappingSensorKeepsItsBackOff) {
  // imu2 drops out at 2 s and at 4 s for 0.2 s each. The first retry (0.5 s) brings it back at
  // ~2.5 s; it fails again 1.5 s later. Stable for less than retry_stable_s, it waits twice as
  // long (1 s) for the next retry; with retry_stable_s below 1.5 s it starts over from 0.5 s.
  for (const double stable_s : {10.0, 1.0}) {
    SamplerOptions options;
    options.retry_period_s = 0.5;
    options.retry_max_s = 8.0;
    options.retry_stable_s = stable_s;
    Rig rig({fault(2, FaultKind::disconnect, 2.0, 2.2), fault(2, FaultKind::disconnect, 4.0, 4.2)}, options);
    std::vector<double> failed_at, retried_at;
    SensorState last_state = SensorState::ok;
    std::uint64_t retries = 0;
    rig.run_until(8.0, [&](const CycleRecord& r, double t) {
      if (r.sensors[2].state == SensorState::failed && last_state != SensorState::failed) failed_at.push_back(t);
      last_state = r.sensors[2].state;
      const std::uint64_t now = rig.sampler().events().sensor_retries;
      if (now != retries) retried_at.push_back(t);
      retries = now;
    });
    ASSERT_EQ(failed_at.size(), 2u) << "stable_s " << stable_s;
    ASSERT_EQ(retried_at.size(), 2u) << "stable_s " << stable_s;
    EXPECT_NEAR(retried_at[0] - failed_at[0], 0.5, 1.5 * kPeriod_s);
    const double expected_wait_s = stable_s > 1.5 ? 1.0 : 0.5;
    EXPECT_NEAR(retried_at[1] - failed_at[1], expected_wait_s, 1.5 * kPeriod_s) << "stable_s " << stable_s;
  }
}

TEST(SamplerFaults, HungMuxIsResetThroughItsResetLineAndEverySensorResumes) {
  constexpr double kHang = 5.0;
  Rig rig({fault(-1, FaultKind::mux_hang, kHang, 1e300)});
  std::optional<double> all_failed_at, all_back_at;
  std::uint32_t resets_before = 0;
  rig.run_until(kHang - 0.5, [&](const CycleRecord& r, double) { resets_before = r.reset_counter; });
  double worst_after_deg = 0.0;
  rig.run_until(12.0, [&](const CycleRecord& r, double t) {
    bool all_failed = true, none_failed = true;
    for (int k = 0; k < 4; ++k) {
      const bool failed = r.sensors[static_cast<std::size_t>(k)].state == SensorState::failed;
      all_failed = all_failed && failed;
      none_failed = none_failed && !failed;
    }
    if (!all_failed_at && all_failed) all_failed_at = t;
    if (all_failed_at && !all_back_at && none_failed) all_back_at = t;
    if (all_back_at && t > *all_back_at + 3.0) worst_after_deg = std::max(worst_after_deg, rig.error_deg(r));
  });
  EXPECT_EQ(rig.board().mux_hangs(), 1u);
  ASSERT_TRUE(all_failed_at);
  EXPECT_LE(*all_failed_at - kHang, 0.05 + 1e-9);
  ASSERT_TRUE(all_back_at) << "recovered through the RESET line";
  EXPECT_LE(*all_back_at - *all_failed_at, 0.05);
  const SamplerEvents e = rig.sampler().events();
  EXPECT_EQ(e.mux_hangs, 1u);
  EXPECT_EQ(e.mux_resets, 1u);
  EXPECT_EQ(e.mux_reset_failures, 0u);
  EXPECT_EQ(e.sensor_resumes, 4u) << "the sensors kept their registers";
  EXPECT_EQ(rig.reader().mux_resets(), 1u);
  // The line was pulsed: asserted then released.
  const std::vector<bool>& pulses = rig.board().mux_reset_line().history();
  ASSERT_EQ(pulses.size(), 2u);
  EXPECT_TRUE(pulses[0]);
  EXPECT_FALSE(pulses[1]);
  EXPECT_FALSE(rig.board().mux()->hung());
  EXPECT_EQ(rig.last().sensors_used_mask, kAllSensors);
  EXPECT_LT(worst_after_deg, 2.0);
  // Whether the outage made the output jump is the filter's call; if it did, the reset
  // counter says so, and it never goes back.
  EXPECT_GE(rig.last().reset_counter, resets_before);
}

TEST(SamplerFaults, HungMuxWithoutResetLineIsReportedAndRetriedWithBackoffNotHammered) {
  Rig rig({fault(-1, FaultKind::mux_hang, 3.0, 1e300)}, {}, /*wire_mux_reset=*/false);
  rig.run_until(10.0);
  const SamplerEvents e = rig.sampler().events();
  EXPECT_EQ(e.mux_hangs, 1u);
  EXPECT_EQ(e.mux_resets, 0u);
  // Attempts at 3.03 s, then +1, +2, +4 s: four in seven seconds, not one per cycle.
  EXPECT_GE(e.mux_reset_failures, 3u);
  EXPECT_LE(e.mux_reset_failures, 4u);
  for (int k = 0; k < 4; ++k) EXPECT_EQ(rig.last().sensors[static_cast<std::size_t>(k)].state, SensorState::failed);
}

TEST(SamplerFaults, IntermittentBusErrorsOnOneSensorCostNeitherRateNorAccuracy) {
  Rig rig({fault(0, FaultKind::bus_errors, 4.0, 12.0, 0.2)});
  double worst_deg = 0.0;
  int cycles = 0;
  rig.run_until(12.0, [&](const CycleRecord& r, double t) {
    if (t < 4.0) return;
    ++cycles;
    worst_deg = std::max(worst_deg, rig.error_deg(r));
    EXPECT_EQ(r.sensors_used_mask & 0xEu, 0xEu) << "the healthy three are always fused, t=" << t;
  });
  EXPECT_NEAR(cycles, 800, 2);
  EXPECT_LT(worst_deg, 2.0);
  // At 20 % per transfer the sensor loses many reads; they are all counted.
  EXPECT_GT(rig.last().sensors[0].read_errors, 100u);
  EXPECT_GT(rig.board().counters().bus_errors, 100u);
}

TEST(SamplerFaults, SpikesBiasStepAndSaturationOnOneSensorAreOutvoted) {
  for (const FaultKind kind : {FaultKind::spikes, FaultKind::bias_step, FaultKind::saturation}) {
    SCOPED_TRACE(std::string(hal::sim::to_string(kind)));
    const double magnitude = kind == FaultKind::bias_step ? 0.2 : 0.0;
    Rig rig({fault(2, kind, 5.0, 9.0, magnitude)});
    double worst_deg = 0.0;
    bool excluded_seen = false;
    rig.run_until(11.0, [&](const CycleRecord& r, double t) {
      if (t < 4.0) return;
      worst_deg = std::max(worst_deg, rig.error_deg(r));
      if (t > 5.5 && t < 9.0 && (r.sensors_used_mask & 4u) == 0) excluded_seen = true;
      EXPECT_EQ(r.sensors_used_mask & 0xBu, 0xBu) << t;
    });
    EXPECT_LT(worst_deg, 2.0);
    if (kind != FaultKind::spikes) {
      EXPECT_TRUE(excluded_seen);
    }
    EXPECT_GT(rig.last().sensors[2].rejections, 0u);
    // Not a bus fault: the sampler never failed it.
    EXPECT_EQ(rig.sampler().events().sensor_failures, 0u);
  }
}

TEST(SamplerFaults, MagneticDisturbanceIsFlaggedAndHeadingHolds) {
  hal::sim::FaultSpec magnet = fault(-1, FaultKind::mag_disturbance, 5.0, 9.0, 30.0);
  magnet.direction = fusion::Vec3(1.0, 0.0, 0.0);
  Rig rig({magnet});
  double worst_deg = 0.0;
  bool flagged = false;
  rig.run_until(11.0, [&](const CycleRecord& r, double t) {
    if (t < 4.0) return;
    worst_deg = std::max(worst_deg, rig.error_deg(r));
    if (t > 5.0 && t < 9.0 && (r.flags & imu_fusion_msg_ATTITUDE_MAG_DISTURBED) != 0) flagged = true;
  });
  EXPECT_TRUE(flagged) << "ATTITUDE_MAG_DISTURBED raised";
  EXPECT_LT(worst_deg, 3.0);
}

TEST(SamplerFaults, StalledCycleIsMeasuredAndHarmless) {
  Rig rig({fault(-1, FaultKind::stall, 5.0, 1e300, 0.06)});
  double worst_deg = 0.0, longest_cycle_us = 0.0;
  rig.run_until(10.0, [&](const CycleRecord& r, double t) {
    if (t < 4.0) return;
    worst_deg = std::max(worst_deg, rig.error_deg(r));
    longest_cycle_us = std::max(longest_cycle_us, r.loop.cycle_time_us);
  });
  EXPECT_EQ(rig.board().stalls(), 1u);
  EXPECT_GE(longest_cycle_us, 59000.0) << "the late cycle shows in the loop statistics";
  EXPECT_LT(worst_deg, 2.0);
  EXPECT_EQ(rig.sampler().events().sensor_failures, 0u) << "late is not failed";
  EXPECT_EQ(rig.last().sensors_used_mask, kAllSensors);
}

// Wall time never reaches the filter: a run whose wall clock steps by an hour (and back by
// two) gives bit-identical output and timestamps to one without.
TEST(SamplerFaults, WallClockStepsNeverReachTheFilter) {
  Rig stepped(
      {fault(-1, FaultKind::clock_step, 3.0, 1e300, 3600.0), fault(-1, FaultKind::clock_step, 5.0, 1e300, -7200.0)});
  Rig plain({});
  std::vector<CycleRecord> a, b;
  stepped.run_until(7.0, [&](const CycleRecord& r, double) { a.push_back(r); });
  plain.run_until(7.0, [&](const CycleRecord& r, double) { b.push_back(r); });
  EXPECT_NEAR(stepped.board().wall_clock_offset_s(), -3600.0, 1e-9);
  EXPECT_NEAR(static_cast<double>(stepped.board().wall_time_ns()) * 1e-9 -
                  static_cast<double>(plain.board().wall_time_ns()) * 1e-9,
              -3600.0, 5.0);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i].t_s, b[i].t_s) << i;
    for (int j = 0; j < 4; ++j) ASSERT_EQ(a[i].q_world_from_board[j], b[i].q_world_from_board[j]) << i;
    if (i > 0) {
      ASSERT_GT(a[i].t_s, a[i - 1].t_s);
    }
  }
}

}  // namespace
}  // namespace imu::daemon
