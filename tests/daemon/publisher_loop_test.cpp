// The publisher loop stamps each record with the board's wall clock (never the simulator's
// faults directly): when that clock steps, the published stamps step with it, and the
// records' monotonic spacing is kept.
#include "daemon/publisher_loop.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <mutex>
#include <thread>
#include <vector>

#include "daemon/calibration_manager.hpp"
#include "daemon/config.hpp"
#include "hal/board_controls.hpp"
#include "hal/clock.hpp"

namespace {

using namespace imu::daemon;

// A board wall clock that runs with `clock` from a fixed epoch, and steps when the test says.
class SteppingWallClock final : public imu::hal::WallClock {
 public:
  explicit SteppingWallClock(const imu::hal::Clock& clock) : clock_(clock), start_s_(clock.now_s()) {}
  std::int64_t wall_time_ns() const override {
    return kEpoch_ns + std::llround((clock_.now_s() - start_s_) * 1e9) + step_ns_.load();
  }
  void step(std::int64_t ns) { step_ns_ += ns; }

 private:
  static constexpr std::int64_t kEpoch_ns = 1'700'000'000'000'000'000;
  const imu::hal::Clock& clock_;
  const double start_s_;
  std::atomic<std::int64_t> step_ns_{0};
};

class RecordingSink final : public PublishSink {
 public:
  void publish_cycle(const CycleRecord& record, std::int64_t stamp_ns) override {
    std::lock_guard<std::mutex> lock(mutex_);
    cycles_.push_back({record.cycle, stamp_ns});
  }
  void publish_health(const CycleRecord&, const HealthInfo&, const std::vector<SensorHealthInfo>&,
                      std::int64_t) override {}
  void publish_calibration(const CalibrationInfo&, std::int64_t) override {}
  StatusReport::Subscribers subscribers() override { return {}; }
  std::vector<std::pair<std::uint64_t, std::int64_t>> cycles() {
    std::lock_guard<std::mutex> lock(mutex_);
    return cycles_;
  }

 private:
  std::mutex mutex_;
  std::vector<std::pair<std::uint64_t, std::int64_t>> cycles_;
};

struct Rig {
  Config config = default_config();
  imu::hal::MonotonicClock clock;
  SteppingWallClock wall{clock};
  RecordingSink sink;
  Sampler::RecordQueue records;
  HandoffDoorbell doorbell;
  CalibrationManager calibration{config, clock};
  PublisherLoop loop{config,     RecordSource{records, doorbell, [] { return SamplerEvents{}; }, {}}, sink, clock, wall,
                     calibration};
  std::atomic<bool> stopping{false};
  std::thread thread{[this] { loop.run(stopping); }};

  ~Rig() {
    stopping = true;
    doorbell.ring();
    thread.join();
  }
  void hand_off(std::uint64_t cycle) {
    CycleRecord r{};
    r.cycle = cycle;
    r.t_s = clock.now_s();
    r.loop.handoff_s = r.t_s;
    r.sensor_count = 0;
    ASSERT_TRUE(records.try_push(r));
    doorbell.pushed();
  }
  // Waits (bounded) until `n` records have been published.
  bool wait_for(std::size_t n) {
    for (int i = 0; i < 400; ++i) {
      if (sink.cycles().size() >= n) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return false;
  }
};

TEST(PublisherLoop, WallStampFollowsABoardWallClockThatSteps) {
  Rig rig;
  constexpr std::int64_t kStep_ns = 3600LL * 1'000'000'000;
  rig.hand_off(1);
  ASSERT_TRUE(rig.wait_for(1));
  rig.wall.step(kStep_ns);
  rig.hand_off(2);
  ASSERT_TRUE(rig.wait_for(2));
  const auto cycles = rig.sink.cycles();
  ASSERT_EQ(cycles.size(), 2u);
  EXPECT_EQ(cycles[0].first, 1u);
  EXPECT_EQ(cycles[1].first, 2u);
  // The step shows in full; what is left is the time between the two hand-offs, however
  // late each record was taken (its age is subtracted).
  const double between_s = static_cast<double>(cycles[1].second - cycles[0].second - kStep_ns) * 1e-9;
  EXPECT_GE(between_s, -1e-3);
  EXPECT_LT(between_s, 1.0);
}

TEST(PublisherLoop, WallStampOfAnOlderInstantIsEarlierByItsAge) {
  Rig rig;
  const double now_s = rig.clock.now_s();
  const std::int64_t fresh = rig.loop.wall_stamp_ns(now_s);
  const std::int64_t older = rig.loop.wall_stamp_ns(now_s - 0.25);
  EXPECT_NEAR(static_cast<double>(fresh - older) * 1e-9, 0.25, 0.01);
  EXPECT_NEAR(static_cast<double>(fresh - rig.wall.wall_time_ns()) * 1e-9, 0.0, 0.01);
}

TEST(PublisherLoop, PublishedStateHoldsTheNewestRecord) {
  Rig rig;
  EXPECT_FALSE(rig.loop.published().have_latest);
  rig.hand_off(7);
  rig.hand_off(8);
  ASSERT_TRUE(rig.wait_for(2));
  const PublishedState published = rig.loop.published();
  EXPECT_TRUE(published.have_latest);
  EXPECT_EQ(published.latest.cycle, 8u);
}

}  // namespace
