// The sampling thread in data-ready mode: paced by the MPU-9250's INT edges (through the
// GpioEdgeInput libgpiod implements on hardware), and on the timer when the line goes dead.
// Real threads and real time on the simulated board; bounds are loose for a loaded machine.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>

#include "daemon/pipeline_params.hpp"
#include "daemon/sampler.hpp"
#include "hal/clock.hpp"
#include "hal/gpio_line.hpp"
#include "hal/imu_array_reader.hpp"
#include "tests/support/simulated_sampler_stack.hpp"

namespace imu::daemon {
namespace {

using namespace std::chrono_literals;

// An INT line another thread drives: wait_edge blocks until an edge or the timeout. Each
// edge carries its CLOCK_MONOTONIC time of the pulse, as the kernel stamps a real one.
class ThreadedEdgeLine final : public hal::GpioEdgeInput {
 public:
  void pulse() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      hal::GpioEdgeEvent edge;
      edge.timestamp_ns = std::llround(hal::MonotonicClock().now_s() * 1e9);
      pending_.push_back(edge);
    }
    cv_.notify_one();
  }
  std::error_code wait_edge(std::chrono::nanoseconds timeout, hal::GpioEdgeEvent& event) override {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!cv_.wait_for(lock, timeout, [&] { return !pending_.empty(); }))
      return std::make_error_code(std::errc::timed_out);
    event = pending_.front();
    pending_.pop_front();
    return {};
  }

 private:
  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<hal::GpioEdgeEvent> pending_;
};

// On the monotonic clock with real sleeps, at 100 Hz, every chip configured as the first
// sensor is, paced by `line`.
class DataReadyRig : public test::SimulatedSamplerStack {
 public:
  explicit DataReadyRig(hal::GpioEdgeInput* line) : SimulatedSamplerStack(stack_options(line)) {}

 private:
  static test::SimulatedSamplerStackOptions stack_options(hal::GpioEdgeInput* line) {
    test::SimulatedSamplerStackOptions o;
    o.real_time = true;
    o.board_seed_from_config = false;
    o.sensors = hal::thesis_board_sensors(chip_config_from(test::load_sim_config().board.sensors[0], 100.0));
    o.sampler = SamplerOptions{};
    o.data_ready = line;
    return o;
  }
};

// How many timer fallbacks a gap between edges can legitimately cause. The sampler waits for
// an edge until 1.5 periods after the last one it woke for (which came no earlier than that
// edge), and after a fallback until one more period past the previous wait: so a gap of G
// allows none if G <= 1.5 periods, else 1 + (G - 1.5 periods) / period.
int fallbacks_allowed_by(std::chrono::steady_clock::duration gap, std::chrono::nanoseconds period) {
  const auto wait = period + period / 2;
  if (gap <= wait) return 0;
  return 1 + static_cast<int>((gap - wait) / period);
}

TEST(SamplerDataReady, EdgesPaceTheLoopNotTheTimer) {
  // Edges at 80 Hz while the configured rate is 100 Hz: one cycle per edge, so about 80 a
  // second instead of the timer's 100. The test thread's own sleeps overshoot on a loaded
  // machine (sanitizers, ctest -j2), so the timer's share is bounded by the gaps this run
  // really had, measured, instead of by the nominal 12.5 ms.
  using Clock = std::chrono::steady_clock;
  constexpr std::chrono::nanoseconds kPeriod = 10ms;  // rate_hz 100
  ThreadedEdgeLine line;
  DataReadyRig rig(&line);
  constexpr int kEdges = 80;
  int records = 0;
  int fallbacks_allowed = 0;
  int late_gaps = 0;
  auto last_edge = Clock::now();
  rig.sampler().start();
  for (int i = 0; i < kEdges; ++i) {
    std::this_thread::sleep_for(12500us);
    const auto now = Clock::now();
    line.pulse();
    fallbacks_allowed += fallbacks_allowed_by(now - last_edge, kPeriod);
    late_gaps += (now - last_edge > kPeriod + kPeriod / 2) ? 1 : 0;
    last_edge = now;
    records += rig.drain();
  }
  // Every edge either made a cycle or was skipped: a sampler woken late by a loaded machine
  // finds two queued and takes the latest, so that one cycle follows one period.
  const auto edges_taken_or_skipped = [&] {
    return static_cast<int>(rig.sampler().progress() - rig.sampler().missed_data_ready_edges() +
                            rig.sampler().ignored_data_ready_edges());
  };
  // Let the sampler take every edge before stopping it (bounded: 5 s), draining meanwhile.
  for (int i = 0; i < 5000 && edges_taken_or_skipped() < kEdges; ++i) {
    std::this_thread::sleep_for(1ms);
    records += rig.drain();
  }
  rig.sampler().stop();
  fallbacks_allowed += fallbacks_allowed_by(Clock::now() - last_edge, kPeriod);
  records += rig.drain();
  const auto missed = static_cast<int>(rig.sampler().missed_data_ready_edges());
  const auto skipped = static_cast<int>(rig.sampler().ignored_data_ready_edges());
  const auto cycles = static_cast<int>(rig.sampler().progress());
  // Every cycle is either an edge's or a timer fallback, and each edge made one or was skipped.
  EXPECT_EQ(cycles - missed + skipped, kEdges)
      << "cycles " << cycles << ", missed " << missed << ", skipped " << skipped;
  // The timer took over only where an edge really came later than the wait: never while the
  // edges were on time, at most once per period of lateness when they were not.
  EXPECT_LE(missed, fallbacks_allowed) << "cycles " << cycles << ", " << late_gaps << " of " << kEdges
                                       << " edge gaps longer than 15 ms";
  EXPECT_GE(records, cycles - 2);  // nothing lost on the way to the publisher
}

TEST(SamplerDataReady, ADeadLineFallsBackToTheTimersPaceWithoutOverruns) {
  ThreadedEdgeLine line;  // never pulsed
  DataReadyRig rig(&line);
  rig.sampler().start();
  std::this_thread::sleep_for(1000ms);
  rig.sampler().stop();
  const auto cycles = static_cast<double>(rig.sampler().progress());
  // ~100 cycles in 1 s at the timer's pace (each half a period late); a loaded machine may
  // lose some, never half.
  EXPECT_GE(cycles, 60.0);
  EXPECT_LE(cycles, 105.0);
  EXPECT_GE(static_cast<double>(rig.sampler().missed_data_ready_edges()), cycles - 1.0);
  EXPECT_LE(rig.drain(), 1000);
}

}  // namespace
}  // namespace imu::daemon
