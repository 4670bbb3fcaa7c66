// The publisher's own schedule: it expects each record one measured period after the last,
// plus a margin that follows the 95th percentile of the hand-off jitter, so about one record
// in twenty is late for it (and costs the sampler a wake-up) and the others wait little.
#include "daemon/publisher_pacer.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace {

using imu::daemon::PublisherPacer;

struct Outcome {
  double late_fraction = 0.0;  // records handed off after the due time computed before them
  double mean_wait_s = 0.0;    // due − hand-off, for the records that were on time
  double period_s = 0.0;
  double margin_s = 0.0;
};

// Hand-offs at `true_period_s` with a wake-up jitter (exponential, mean `jitter_mean_s`: a
// timer is late, never early), scored after a warm-up.
Outcome run(double nominal_period_s, double true_period_s, double jitter_mean_s, int records, unsigned seed) {
  PublisherPacer pacer(nominal_period_s);
  std::mt19937_64 rng(seed);
  std::exponential_distribution<double> jitter(1.0 / jitter_mean_s);
  int scored = 0, late = 0;
  double wait_sum = 0.0;
  for (int i = 0; i < records; ++i) {
    const double handoff = 1000.0 + i * true_period_s + jitter(rng);
    if (i >= records / 4 && pacer.has_due()) {
      ++scored;
      if (handoff > pacer.due_s()) {
        ++late;
      } else {
        wait_sum += pacer.due_s() - handoff;
      }
    }
    pacer.on_record(handoff);
  }
  Outcome o;
  o.late_fraction = static_cast<double>(late) / scored;
  o.mean_wait_s = wait_sum / (scored - late);
  o.period_s = pacer.period_s();
  o.margin_s = pacer.margin_s();
  return o;
}

TEST(PublisherPacer, NothingIsDueBeforeTheFirstRecord) {
  PublisherPacer pacer(0.01);
  EXPECT_FALSE(pacer.has_due());
  pacer.on_record(5.0);
  ASSERT_TRUE(pacer.has_due());
  EXPECT_NEAR(pacer.due_s(), 5.0 + 0.01 + pacer.margin_s(), 1e-12);
  EXPECT_GT(pacer.margin_s(), 0.0);  // the guard: a timer wakes a little late too
}

TEST(PublisherPacer, AboutOneRecordInTwentyIsLateAndTheRestWaitLittle) {
  for (const double jitter_s : {20e-6, 60e-6, 200e-6}) {
    const Outcome o = run(0.01, 0.01, jitter_s, 8000, 7);
    // Well above the 20 µs guard the margin is the 95th percentile alone; near it, fewer
    // records are late.
    if (jitter_s > 50e-6) {
      EXPECT_GT(o.late_fraction, 0.02) << jitter_s;
    }
    EXPECT_LT(o.late_fraction, 0.10) << jitter_s;
    // Intervals between exponential jitters have a spread of about 2·mean at the 95th
    // percentile; the wait of an on-time record stays within a few times the jitter.
    EXPECT_LT(o.mean_wait_s, 5.0 * jitter_s + 50e-6) << jitter_s;
    EXPECT_NEAR(o.period_s, 0.01, 0.02 * jitter_s + 1e-6) << jitter_s;
  }
}

TEST(PublisherPacer, FollowsAChipWhoseClockIsNotTheNominalRate) {
  // A data-ready line paced by a chip clock 1 % slow: 10.1 ms between records.
  const Outcome o = run(0.01, 0.0101, 50e-6, 8000, 11);
  EXPECT_NEAR(o.period_s, 0.0101, 5e-6);
  EXPECT_GT(o.late_fraction, 0.02);
  EXPECT_LT(o.late_fraction, 0.10);
}

TEST(PublisherPacer, ASkippedCycleTeachesNeitherThePeriodNorTheMargin) {
  PublisherPacer pacer(0.01);
  double t = 0.0;
  for (int i = 0; i < 2000; ++i) pacer.on_record(t += 0.01);
  const double period = pacer.period_s(), margin = pacer.margin_s();
  pacer.on_record(t += 0.05);   // a 50 ms bus stall
  pacer.on_record(t += 0.001);  // and the burst after it
  EXPECT_EQ(pacer.period_s(), period);
  EXPECT_EQ(pacer.margin_s(), margin);
  EXPECT_NEAR(pacer.due_s(), t + period + margin, 1e-12);  // anchored on the newest hand-off
}

TEST(PublisherPacer, TheMarginStaysBelowHalfAPeriod) {
  // Wild jitter (uniform over a whole period): the margin is capped, so the publisher still
  // looks once a cycle instead of sleeping through records.
  PublisherPacer pacer(0.01);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> jitter(0.0, 0.0099);
  for (int i = 0; i < 5000; ++i) pacer.on_record(i * 0.01 + jitter(rng));
  EXPECT_LE(pacer.margin_s(), 0.005 + 20e-6 + 1e-12);
}

}  // namespace
