#include "daemon/jitter_histogram.hpp"

#include <gtest/gtest.h>

TEST(JitterHistogram, QuantilesOfKnownDistribution) {
  imu::daemon::JitterHistogram h;
  for (int i = 1; i <= 1000; ++i) h.add(static_cast<double>(i % 100));  // 0..99 us uniform
  h.add(5000.0);                                                        // one 5 ms stall
  EXPECT_EQ(h.count(), 1001u);
  EXPECT_NEAR(h.quantile_us(0.5), 50.0, 1.0);
  EXPECT_NEAR(h.quantile_us(0.99), 99.0, 1.0);
  EXPECT_DOUBLE_EQ(h.max_us(), 5000.0);
  EXPECT_DOUBLE_EQ(h.quantile_us(1.0), 5000.0);
}

TEST(JitterHistogram, EmptyAndNegative) {
  imu::daemon::JitterHistogram h;
  EXPECT_EQ(h.quantile_us(0.99), 0.0);
  h.add(-20.0);  // early wake-ups count by magnitude
  EXPECT_NEAR(h.quantile_us(0.5), 20.0, 1.0);
}
