// The libm replacements of the filter's per-sample path against libm itself, over the ranges
// where the filter uses them and at their edges.
#include "fusion/fast_math.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

namespace {

using imu::fusion::Quat;
using imu::fusion::Vec3;

// Distance in units of the last place of `expected` (the spacing above it; never zero).
double ulps(double got, double expected) {
  const double ulp = std::max(std::abs(std::nextafter(expected, std::numeric_limits<double>::infinity()) - expected),
                              std::numeric_limits<double>::denorm_min());
  return std::abs(got - expected) / ulp;
}

TEST(FastMath, Atan2NonnegativeXAgreesWithLibmOverEveryDipAndScale) {
  std::mt19937_64 rng(20261223);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  double worst_ulps = 0.0;
  for (int i = 0; i < 200000; ++i) {
    // Magnitudes from 1e-3 to 1e3 (µT and beyond), every ratio, both signs of y.
    const double y = unit(rng) * std::pow(10.0, 3.0 * unit(rng));
    const double x = std::abs(unit(rng)) * std::pow(10.0, 3.0 * unit(rng));
    const double expected = std::atan2(y, x);
    const double got = imu::fusion::atan2_nonnegative_x(y, x);
    // Absolute: near zero an ulp of the result is far below one of the inputs' rounding.
    ASSERT_NEAR(got, expected, 4.5e-16) << "y " << y << " x " << x;
    if (std::abs(expected) > 0.1) worst_ulps = std::max(worst_ulps, ulps(got, expected));
  }
  EXPECT_LE(worst_ulps, 2.0);
  // Each of the table's breakpoints (t = j/8) and the switch between y/x and x/y (t = 1).
  for (int j = 0; j <= 8; ++j) {
    for (double nudge : {-1e-12, 0.0, 1e-12}) {
      const double t = j / 8.0 + nudge;
      if (t < 0.0) continue;
      EXPECT_NEAR(imu::fusion::atan2_nonnegative_x(t, 1.0), std::atan2(t, 1.0), 4.5e-16) << "t " << t;
      EXPECT_NEAR(imu::fusion::atan2_nonnegative_x(-1.0, t), std::atan2(-1.0, t), 4.5e-16) << "t " << t;
    }
  }
}

TEST(FastMath, Atan2NonnegativeXEdgesAreLibms) {
  using imu::fusion::atan2_nonnegative_x;
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_EQ(atan2_nonnegative_x(0.0, 5.0), 0.0);
  EXPECT_TRUE(std::signbit(atan2_nonnegative_x(-0.0, 5.0)));  // −0, as atan2 gives
  EXPECT_EQ(atan2_nonnegative_x(0.0, 0.0), 0.0);
  EXPECT_DOUBLE_EQ(atan2_nonnegative_x(3.0, 0.0), 0.5 * imu::fusion::kPi);    // straight down...
  EXPECT_DOUBLE_EQ(atan2_nonnegative_x(-3.0, 0.0), -0.5 * imu::fusion::kPi);  // ...and up
  EXPECT_DOUBLE_EQ(atan2_nonnegative_x(1.0, inf), std::atan2(1.0, inf));
  EXPECT_DOUBLE_EQ(atan2_nonnegative_x(inf, 1.0), std::atan2(inf, 1.0));
  EXPECT_TRUE(std::isnan(atan2_nonnegative_x(std::nan(""), 1.0)));
  EXPECT_TRUE(std::isnan(atan2_nonnegative_x(1.0, std::nan(""))));
  // Outside its domain (x < 0) it is libm's atan2.
  EXPECT_EQ(atan2_nonnegative_x(1.0, -2.0), std::atan2(1.0, -2.0));
}

TEST(FastMath, Atan2NearZeroIsLibmsInItsSeriesRangeAndLibmBeyond) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  for (int i = 0; i < 100000; ++i) {
    const double x = 0.01 + std::abs(unit(rng)) * 100.0;
    const double y = 0.1 * x * unit(rng);  // the series' range: |y| < x / 10
    ASSERT_NEAR(imu::fusion::atan2_near_zero(y, x), std::atan2(y, x), 2e-17) << "y " << y << " x " << x;
  }
  for (double y : {1.0, -1.0, 5.0}) {
    for (double x : {-3.0, 0.0, 2.0}) EXPECT_EQ(imu::fusion::atan2_near_zero(y, x), std::atan2(y, x));
  }
}

TEST(FastMath, QuatExpIsTheRotationOfTheVectorOnBothSidesOfItsSeries) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  for (int i = 0; i < 20000; ++i) {
    const Vec3 axis = Vec3(unit(rng), unit(rng), unit(rng)).normalized();
    // Steps of a gyro (≤ 0.1 rad, the series) and larger corrections (sin/cos).
    const double angle = (i % 2 == 0 ? 0.1 : 3.0) * std::abs(unit(rng));
    const Quat expected(Eigen::AngleAxisd(angle, axis));
    const Quat got = imu::fusion::quat_exp(angle * axis);
    // The series to rounding; sin/cos and Eigen's AngleAxis round apart by a few ulp.
    const double tolerance = angle < 0.1 ? 3e-16 : 1e-15;
    ASSERT_LT((got.coeffs() - expected.coeffs()).cwiseAbs().maxCoeff(), tolerance) << "angle " << angle;
  }
  EXPECT_EQ(imu::fusion::quat_exp(Vec3::Zero()).coeffs(), Quat::Identity().coeffs());
}

TEST(FastMath, RenormalizedIsNormalizedForTheProductsTheFilterForms) {
  std::mt19937_64 rng(13);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  Quat q = Quat::Identity();
  Quat reference = Quat::Identity();
  // A long chain of small rotations, each renormalised: the error must not build up.
  for (int i = 0; i < 1000000; ++i) {
    const Quat step = imu::fusion::quat_exp(0.05 * Vec3(unit(rng), unit(rng), unit(rng)));
    q = imu::fusion::renormalized(q * step);
    reference = (reference * step).normalized();
  }
  EXPECT_NEAR(q.norm(), 1.0, 4e-16);
  EXPECT_LT((q.coeffs() - reference.coeffs()).cwiseAbs().maxCoeff(), 1e-12);
  // One product of two unit quaternions: as normalized() to the last bits.
  const Quat a = imu::fusion::quat_exp(Vec3(0.3, -0.2, 0.05));
  const Quat b = imu::fusion::quat_exp(Vec3(-0.01, 0.02, 0.03));
  EXPECT_LT((imu::fusion::renormalized(a * b).coeffs() - (a * b).normalized().coeffs()).cwiseAbs().maxCoeff(), 3e-16);
}

}  // namespace
