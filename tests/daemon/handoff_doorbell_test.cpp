// The sampler-to-publisher doorbell: a record pushed just before the publisher parks is never
// slept through, and a publisher that is not parked costs the sampler no ring.
#include "daemon/handoff_doorbell.hpp"

#include <gtest/gtest.h>

#include <sys/resource.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdint>
#include <random>
#include <thread>

#include "daemon/spsc_queue.hpp"
#include "hal/clock.hpp"

namespace {

using imu::daemon::HandoffDoorbell;
using imu::daemon::SpscQueue;
using Clock = std::chrono::steady_clock;

TEST(HandoffDoorbell, RingsOnlyAParkedConsumer) {
  HandoffDoorbell bell;
  ASSERT_TRUE(bell.valid());
  for (int i = 0; i < 100; ++i) bell.ring_if_parked();
  EXPECT_EQ(bell.rings(), 0u);  // nobody waits: not one system call
  bell.ring();
  EXPECT_EQ(bell.rings(), 1u);
  // That ring is pending: a park returns at once, and drains it.
  const auto t0 = Clock::now();
  bell.park([] { return false; }, 2000);
  EXPECT_LT(Clock::now() - t0, std::chrono::milliseconds(1000));
  // Drained: the next park waits for its timeout.
  const auto t1 = Clock::now();
  bell.park([] { return false; }, 50);
  EXPECT_GE(Clock::now() - t1, std::chrono::milliseconds(40));
}

// await(): paced, the consumer keeps its own time and a push before the due time costs no
// ring; every_cycle, it parks at once and the push rings it.
TEST(HandoffDoorbell, AwaitSleepsToTheDueTimeWhenPacedAndIsRungOtherwise) {
  for (const bool paced : {true, false}) {
    HandoffDoorbell bell(paced);
    std::atomic<bool> work{false};
    const auto has_work = [&work] { return work.load(); };
    const auto t0 = Clock::now();
    const double due_s = imu::hal::MonotonicClock().now_s() + 0.08;
    std::thread producer([&] {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      work = true;
      bell.pushed();
    });
    bell.await(has_work, due_s, 2000);
    const auto waited = Clock::now() - t0;
    producer.join();
    EXPECT_TRUE(work.load()) << paced;
    if (paced) {
      EXPECT_GE(waited, std::chrono::milliseconds(75));  // its own timer, not the push
      EXPECT_EQ(bell.rings(), 0u);
    } else {
      EXPECT_EQ(bell.rings(), 1u);
    }
    EXPECT_LT(waited, std::chrono::milliseconds(1500)) << paced;  // never the park's timeout
  }
}

TEST(HandoffDoorbell, SaysWhyItCouldNotBeMade) {
  // No file descriptor left (a soft limit below the ones already open): eventfd fails.
  rlimit old{};
  ASSERT_EQ(getrlimit(RLIMIT_NOFILE, &old), 0);
  rlimit low = old;
  low.rlim_cur = 3;
  ASSERT_EQ(setrlimit(RLIMIT_NOFILE, &low), 0);
  bool valid = true;
  int error = 0;
  {
    HandoffDoorbell bell;
    valid = bell.valid();
    error = bell.error();
  }
  ASSERT_EQ(setrlimit(RLIMIT_NOFILE, &old), 0);
  EXPECT_FALSE(valid);
  EXPECT_EQ(error, EMFILE);
}

TEST(HandoffDoorbell, ParkSeesWorkQueuedBeforeIt) {
  HandoffDoorbell bell;
  const auto t0 = Clock::now();
  bell.park([] { return true; }, 2000);
  EXPECT_LT(Clock::now() - t0, std::chrono::milliseconds(1000));
}

// A producer pushes at random moments, sometimes in bursts, ringing only a parked consumer;
// the consumer parks whenever it finds the queue empty, with a 2 s timeout. A lost wake-up
// would show as a park that lasts the whole timeout while a record waits.
TEST(HandoffDoorbell, NoRecordIsSleptThrough) {
  constexpr int kItems = 3000;
  SpscQueue<int, 64> queue;
  HandoffDoorbell bell;
  std::atomic<bool> done{false};
  std::thread producer([&] {
    std::mt19937 rng(5);
    std::uniform_int_distribution<int> pause_us(0, 300);
    for (int i = 0; i < kItems; ++i) {
      while (!queue.try_push(i)) std::this_thread::yield();  // bounded by the consumer draining
      bell.ring_if_parked();
      if (i % 7 != 0) std::this_thread::sleep_for(std::chrono::microseconds(pause_us(rng)));
    }
    done = true;
    bell.ring();
  });
  int received = 0, parks = 0, next = 0;
  Clock::duration longest_park{};
  const auto has_work = [&queue] { return queue.size_approx() > 0; };
  for (int round = 0; round < 10 * kItems && !(done && !has_work()); ++round) {
    int value = 0;
    bool any = false;
    while (queue.try_pop(value)) {
      ASSERT_EQ(value, next++);
      ++received;
      any = true;
    }
    if (!any && !done) {
      ++parks;
      const auto t0 = Clock::now();
      bell.park(has_work, 2000);
      longest_park = std::max(longest_park, Clock::now() - t0);
    }
  }
  producer.join();
  int value = 0;
  while (queue.try_pop(value)) ++received;
  EXPECT_EQ(received, kItems);
  EXPECT_LT(longest_park, std::chrono::milliseconds(1000)) << "a record waited for the park's timeout";
  EXPECT_GT(parks, 100);                                           // the race was exercised
  EXPECT_LE(bell.rings(), static_cast<std::uint64_t>(parks) + 1);  // one ring per park at most, + the last
}

}  // namespace
