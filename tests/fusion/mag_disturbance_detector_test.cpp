// The magnetic-disturbance detector on its own (fusion/mag_disturbance_detector.hpp): a field
// whose norm or dip leaves the tolerance is disturbed; one that stays off but stable for
// max_rejection_time_s becomes the new reference; the home field is taken back when seen again.
#include "fusion/mag_disturbance_detector.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "fusion/rotation.hpp"
#include "tests/support/sensor_constants.hpp"

namespace imu::fusion {
namespace {

using test::kDt;

struct Field {
  Vec3 world_uT;
  double norm_uT;
  double dip_rad;
};
Field field(double horizontal_uT, double down_uT) {
  const Vec3 m(0.0, horizontal_uT, -down_uT);
  return {m, m.norm(), std::atan2(down_uT, horizontal_uT)};
}

const Field kHome = field(21.0, 43.0);

MagDisturbanceState started(const MagDisturbanceParams& p) {
  MagDisturbanceState s;
  mag_disturbance::start(p, s, kHome.norm_uT, kHome.dip_rad, 0.0, 0.0);
  return s;
}

bool feed(const MagDisturbanceParams& p, MagDisturbanceState& s, const Field& f) {
  return mag_disturbance::update(p, s, f.world_uT, f.norm_uT, f.dip_rad, kDt, 0.0);
}

TEST(MagDisturbanceDetector, TheHomeFieldIsCleanAndUsable) {
  const MagDisturbanceParams p;
  MagDisturbanceState s = started(p);
  for (int i = 0; i < 100; ++i) EXPECT_TRUE(feed(p, s, kHome)) << i;
  EXPECT_FALSE(s.disturbed);
}

TEST(MagDisturbanceDetector, ANormChangeBeyondTheToleranceIsDisturbedAndWithinItIsNot) {
  const MagDisturbanceParams p;
  const double scale_out = 1.0 + 2.0 * p.norm_tolerance;
  const double scale_in = 1.0 + 0.5 * p.norm_tolerance;
  MagDisturbanceState out = started(p), in = started(p);
  for (int i = 0; i < 100; ++i) {
    feed(p, out, field(21.0 * scale_out, 43.0 * scale_out));
    feed(p, in, field(21.0 * scale_in, 43.0 * scale_in));
  }
  EXPECT_TRUE(out.disturbed);
  EXPECT_FALSE(in.disturbed);
}

TEST(MagDisturbanceDetector, ADipChangeBeyondTheToleranceIsDisturbed) {
  const MagDisturbanceParams p;
  MagDisturbanceState s = started(p);
  const double dip = kHome.dip_rad + 2.0 * p.dip_tolerance_rad;  // same norm
  for (int i = 0; i < 100; ++i) feed(p, s, field(kHome.norm_uT * std::cos(dip), kHome.norm_uT * std::sin(dip)));
  EXPECT_TRUE(s.disturbed);
}

// The home dip was seen through a tilt that the filter then corrected by 25°: the same field,
// seen through the corrected tilt, has a dip 25° from the home's and is still the home field.
TEST(MagDisturbanceDetector, AHomeDipSeenThroughATiltSinceCorrectedStillMatches) {
  const MagDisturbanceParams p;
  const double correction_rad = 25.0 * kPi / 180.0;
  const double dip = kHome.dip_rad + correction_rad;  // same norm
  const Field seen_now = field(kHome.norm_uT * std::cos(dip), kHome.norm_uT * std::sin(dip));
  MagDisturbanceState uncorrected = started(p);
  MagDisturbanceState corrected = started(p);
  mag_disturbance::note_tilt_correction(corrected, Eigen::Vector2d(correction_rad, 0.0));
  bool usable = false;
  for (int i = 0; i < 100; ++i) {
    feed(p, uncorrected, seen_now);
    usable = feed(p, corrected, seen_now);
  }
  EXPECT_TRUE(uncorrected.disturbed) << "without the correction the dip is beyond the tolerance";
  EXPECT_FALSE(corrected.disturbed);
  EXPECT_TRUE(usable);
  // Learning the home from what it sees again spends the allowance: 20 s at reference_tau_s.
  for (int i = 0; i < 2000; ++i) mag_disturbance::learn(p, corrected, seen_now.norm_uT, seen_now.dip_rad, kDt, 0.0);
  EXPECT_NEAR(corrected.home_dip_rad, dip, 0.01);
  EXPECT_LT(corrected.home_tilt_correction_rad.norm(), 0.01 * correction_rad);
}

// The first seconds' dips are seen through a tilt still settling, 5° off; then the tilt is
// known to 0.3°. The home dip is the one seen through the settled tilt: each dip counts by the
// certainty of its tilt (a plain running mean would keep 2° of the early error).
TEST(MagDisturbanceDetector, TheHomeDipLearnedWhileTheTiltSettlesIsTheOneSeenThroughTheSettledTilt) {
  const MagDisturbanceParams p;
  MagDisturbanceState s;
  const double early_error_rad = 5.0 * kPi / 180.0;
  mag_disturbance::start(p, s, kHome.norm_uT, kHome.dip_rad + early_error_rad, 0.0, 0.2);
  for (int i = 0; i < 200; ++i) {
    const double tilt_sigma_rad = 0.2 - 0.15 * i / 200.0;  // 11° settling to 3°
    mag_disturbance::learn(p, s, kHome.norm_uT, kHome.dip_rad + early_error_rad, kDt, tilt_sigma_rad);
  }
  for (int i = 0; i < 300; ++i) mag_disturbance::learn(p, s, kHome.norm_uT, kHome.dip_rad, kDt, 0.005);
  EXPECT_NEAR(s.ref_dip_rad, kHome.dip_rad, 0.05 * kPi / 180.0);
  EXPECT_EQ(s.home_dip_rad, s.ref_dip_rad);
  EXPECT_NEAR(s.home_dip_sigma_rad, 0.005, 0.001);  // the settled tilt's
  EXPECT_NEAR(s.ref_norm_uT, kHome.norm_uT, 1e-9);
}

TEST(MagDisturbanceDetector, AStableNewFieldIsAcceptedAfterTheMaximumRejectionTime) {
  const MagDisturbanceParams p;
  MagDisturbanceState s = started(p);
  const Field moved = field(21.0 * 1.3, 43.0 * 1.3);
  const int steps = static_cast<int>(std::ceil(p.max_rejection_time_s / kDt));
  // The norm's low-pass takes a few samples to leave the tolerance.
  int first_disturbed = -1;
  for (int i = 0; i < 100 && first_disturbed < 0; ++i) {
    feed(p, s, moved);
    if (s.disturbed) first_disturbed = i;
  }
  ASSERT_GE(first_disturbed, 0);
  int first_usable = -1;
  for (int i = 0; i < 2 * steps && first_usable < 0; ++i) {
    if (feed(p, s, moved)) first_usable = i;
  }
  ASSERT_GE(first_usable, 0);
  // Taken as the new reference after max_rejection_time_s, then clean for min_undisturbed_time_s.
  EXPECT_GE(first_usable * kDt, p.max_rejection_time_s - 0.1);
  EXPECT_LE(first_usable * kDt, p.max_rejection_time_s + p.min_undisturbed_time_s + 0.5);
  EXPECT_FALSE(s.ref_is_home);
  EXPECT_NEAR(s.ref_norm_uT, moved.norm_uT, 0.01 * moved.norm_uT);
}

TEST(MagDisturbanceDetector, BackHomeTheHomeReferenceIsTakenAgain) {
  const MagDisturbanceParams p;
  MagDisturbanceState s = started(p);
  const Field moved = field(21.0 * 1.3, 43.0 * 1.3);
  for (int i = 0; i < static_cast<int>(1.5 * p.max_rejection_time_s / kDt); ++i) feed(p, s, moved);
  ASSERT_FALSE(s.ref_is_home);
  for (int i = 0; i < 100; ++i) feed(p, s, kHome);
  EXPECT_TRUE(s.ref_is_home);
  EXPECT_FALSE(s.disturbed);
}

TEST(MagDisturbanceDetector, AfterADisturbanceTheFieldMustBeCleanForTheMinimumTime) {
  const MagDisturbanceParams p;
  MagDisturbanceState s = started(p);
  for (int i = 0; i < 50; ++i) feed(p, s, field(30.0, 60.0));  // a magnet passes
  ASSERT_TRUE(s.disturbed);
  int clean_steps = 0;
  while (!feed(p, s, kHome) && clean_steps < 1000) ++clean_steps;
  EXPECT_GE((clean_steps + 1) * kDt, p.min_undisturbed_time_s - 1e-9);
  EXPECT_LE(clean_steps * kDt, p.min_undisturbed_time_s + 0.5);
}

}  // namespace
}  // namespace imu::fusion
