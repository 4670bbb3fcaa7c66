#include "daemon/spsc_queue.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cstdint>
#include <thread>

namespace {

using imu::daemon::SpscQueue;

TEST(SpscQueue, RefusesWhenFullAndKeepsOrder) {
  SpscQueue<int, 4> queue;
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(queue.try_push(i));
  EXPECT_FALSE(queue.try_push(99));  // full: refused, nothing overwritten
  int out = -1;
  for (int i = 0; i < 4; ++i) {
    ASSERT_TRUE(queue.try_pop(out));
    EXPECT_EQ(out, i);
  }
  EXPECT_FALSE(queue.try_pop(out));
}

TEST(SpscQueue, WrapsAroundManyTimes) {
  SpscQueue<std::uint64_t, 8> queue;
  std::uint64_t next_in = 0, next_out = 0, out = 0;
  for (int round = 0; round < 1000; ++round) {
    for (int k = 0; k < 5; ++k) ASSERT_TRUE(queue.try_push(next_in++));
    for (int k = 0; k < 5; ++k) {
      ASSERT_TRUE(queue.try_pop(out));
      ASSERT_EQ(out, next_out++);
    }
  }
}

// Two threads: every pushed value arrives exactly once and in order; drops happen only when
// the queue was full (counted by the producer), never silently.
TEST(SpscQueue, ConcurrentProducerConsumerLosesNothingUnaccounted) {
  struct Item {
    std::uint64_t seq;
    double payload[6];
  };
  SpscQueue<Item, 64> queue;
  constexpr std::uint64_t kCount = 200000;
  std::atomic<std::uint64_t> refused{0};
  std::atomic<bool> producer_done{false};
  std::thread producer([&] {
    for (std::uint64_t i = 0; i < kCount; ++i) {
      const Item item{i, {double(i), 0, 0, 0, 0, 0}};
      if (!queue.try_push(item)) refused.fetch_add(1, std::memory_order_relaxed);
    }
    producer_done.store(true, std::memory_order_release);
  });
  std::uint64_t received = 0, last = 0;
  bool ordered = true, first = true;
  Item item{};
  auto take = [&] {
    if (!first && item.seq <= last) ordered = false;
    if (item.payload[0] != double(item.seq)) ordered = false;
    last = item.seq;
    first = false;
    ++received;
  };
  for (std::uint64_t spins = 0; spins < 4000000000ULL; ++spins) {  // bounded
    if (queue.try_pop(item)) {
      take();
    } else if (producer_done.load(std::memory_order_acquire)) {
      break;
    }
  }
  producer.join();
  while (queue.try_pop(item)) take();
  EXPECT_TRUE(ordered);
  EXPECT_EQ(received + refused.load(), kCount);
  EXPECT_GT(received, 0u);
}

}  // namespace
