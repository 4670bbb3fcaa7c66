// BROAD scoring on hand-made quaternion pairs with known heading/inclination splits.
#include "fusion/attitude_error.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "fusion/rotation.hpp"

namespace imu::fusion {
namespace {

Quat about(const Vec3& axis, double deg) { return Quat(Eigen::AngleAxisd(deg_to_rad(deg), axis.normalized())); }

const std::vector<Quat>& reference_attitudes() {
  static const std::vector<Quat> refs = {
      Quat::Identity(), about(Vec3::UnitX(), 35.0), about(Vec3(1, -2, 0.5), 120.0),
      Quat(rotation_from_yaw_pitch_roll(deg_to_rad(-70), deg_to_rad(40), deg_to_rad(170)))};
  return refs;
}

TEST(AttitudeError, IdenticalAttitudesScoreZero) {
  for (const Quat& q : reference_attitudes()) {
    const AttitudeErrorRad e = attitude_error(q, q);
    EXPECT_NEAR(e.total_rad, 0.0, 1e-7);
    EXPECT_NEAR(e.heading_rad, 0.0, 1e-7);
    EXPECT_NEAR(e.inclination_rad, 0.0, 1e-7);
  }
}

TEST(AttitudeError, WorldVerticalRotationIsPureHeading) {
  for (const Quat& q_true : reference_attitudes()) {
    const Quat q_est = about(Vec3::UnitZ(), 12.0) * q_true;
    const AttitudeErrorRad e = attitude_error(q_est, q_true);
    EXPECT_NEAR(rad_to_deg(e.total_rad), 12.0, 1e-9);
    EXPECT_NEAR(rad_to_deg(e.heading_rad), 12.0, 1e-9);
    EXPECT_NEAR(rad_to_deg(e.inclination_rad), 0.0, 1e-6);
  }
}

TEST(AttitudeError, HorizontalAxisRotationIsPureInclination) {
  for (const Quat& q_true : reference_attitudes()) {
    const Quat q_est = about(Vec3(1, 1, 0), 7.0) * q_true;
    const AttitudeErrorRad e = attitude_error(q_est, q_true);
    EXPECT_NEAR(rad_to_deg(e.total_rad), 7.0, 1e-9);
    EXPECT_NEAR(rad_to_deg(e.heading_rad), 0.0, 1e-9);
    EXPECT_NEAR(rad_to_deg(e.inclination_rad), 7.0, 1e-9);
  }
}

TEST(AttitudeError, HeadingThenTiltSplitsExactly) {
  // e = Rz(a)·Rx(b): e_z/e_w = tan(a/2) and e_w² + e_z² = cos²(b/2), so the split is exact.
  const double a = 25.0, b = 9.0;
  for (const Quat& q_true : reference_attitudes()) {
    const Quat q_est = about(Vec3::UnitZ(), a) * about(Vec3::UnitX(), b) * q_true;
    const AttitudeErrorRad e = attitude_error(q_est, q_true);
    EXPECT_NEAR(rad_to_deg(e.heading_rad), a, 1e-9);
    EXPECT_NEAR(rad_to_deg(e.inclination_rad), b, 1e-9);
    const double total = 2.0 * std::acos(std::cos(deg_to_rad(a) / 2) * std::cos(deg_to_rad(b) / 2));
    EXPECT_NEAR(e.total_rad, total, 1e-12);
  }
}

TEST(AttitudeError, QuaternionSignAndScaleDoNotMatter) {
  const Quat q_true = reference_attitudes()[2];
  const Quat q_est = about(Vec3::UnitZ(), 30.0) * q_true;
  Quat flipped(-q_est.w(), -q_est.x(), -q_est.y(), -q_est.z());
  Quat scaled(3.0 * q_true.w(), 3.0 * q_true.x(), 3.0 * q_true.y(), 3.0 * q_true.z());
  const AttitudeErrorRad a = attitude_error(q_est, q_true);
  const AttitudeErrorRad b = attitude_error(flipped, scaled);
  EXPECT_NEAR(a.total_rad, b.total_rad, 1e-12);
  EXPECT_NEAR(a.heading_rad, b.heading_rad, 1e-12);
  EXPECT_NEAR(rad_to_deg(b.heading_rad), 30.0, 1e-9);
}

TEST(AttitudeError, HalfTurnHeadingIsDefined) {
  const AttitudeErrorRad e = attitude_error(about(Vec3::UnitZ(), 180.0), Quat::Identity());
  EXPECT_NEAR(rad_to_deg(e.heading_rad), 180.0, 1e-9);
  EXPECT_NEAR(rad_to_deg(e.total_rad), 180.0, 1e-6);
}

TEST(AttitudeRmse, RootMeanSquareOfKnownErrors) {
  AttitudeRmseAccumulator acc;
  acc.add(about(Vec3::UnitZ(), 3.0), Quat::Identity());
  acc.add(about(Vec3::UnitY(), 4.0), Quat::Identity());
  acc.add(Quat(std::numeric_limits<double>::quiet_NaN(), 0, 0, 0), Quat::Identity());  // skipped
  const AttitudeRmseDeg r = acc.result();
  EXPECT_EQ(r.samples, 2u);
  EXPECT_NEAR(r.total_deg, std::sqrt((9.0 + 16.0) / 2.0), 1e-9);
  EXPECT_NEAR(r.heading_deg, std::sqrt(9.0 / 2.0), 1e-9);
  EXPECT_NEAR(r.inclination_deg, std::sqrt(16.0 / 2.0), 1e-9);
}

TEST(AttitudeSigmaRatio, ErrorOverReportedSigmaPerWorldAxisAndInTotal) {
  // Half the samples 2° off about world x, half 1° off about z (estimate ⊗ truth⁻¹: world axes
  // whatever the truth), each reported with σ 1° per axis: RMS over σ is x √2, y 0, z √½,
  // total √(5/6).
  AttitudeSigmaRatioAccumulator acc;
  const Vec3 sigma = deg_to_rad(1.0) * Vec3::Ones();
  for (const Quat& truth : reference_attitudes()) {
    acc.add(about(Vec3::UnitX(), 2.0) * truth, truth, sigma);
    acc.add(about(Vec3::UnitZ(), 1.0) * truth, truth, sigma);
  }
  acc.add(Quat::Identity(), Quat::Identity(), Vec3(std::numeric_limits<double>::quiet_NaN(), 0, 0));  // skipped
  const AttitudeSigmaRatio r = acc.result();
  EXPECT_EQ(r.samples, 2 * reference_attitudes().size());
  EXPECT_NEAR(r.axis[0], std::sqrt(2.0), 1e-9);  // RMS of 2° and 0° over σ 1°
  EXPECT_NEAR(r.axis[1], 0.0, 1e-9);
  EXPECT_NEAR(r.axis[2], std::sqrt(0.5), 1e-9);
  EXPECT_NEAR(r.total, std::sqrt(5.0 / 6.0), 1e-9);
  EXPECT_NEAR(rotation_vector(about(Vec3(0, 3, 4), 30.0)).norm(), deg_to_rad(30.0), 1e-12);
}

TEST(AttitudeRmse, ScoresOnlyMovementSamplesWithTruthAndMatchesByTime) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  // Truth at 10 Hz; estimate at 20 Hz. Errors: 2° heading at t=0.1, 6° at t=0.2,
  // a huge error at t=0 (movement 0: not scored) and at t=0.3 (no truth: not scored).
  const std::vector<double> truth_t = {0.0, 0.1, 0.2, 0.3, 0.4};
  const std::vector<Quat> truth_q = {Quat::Identity(), Quat::Identity(), Quat::Identity(), Quat(nan, nan, nan, nan),
                                     Quat::Identity()};
  const std::vector<double> movement = {0, 1, 1, 1, 1};
  std::vector<double> est_t;
  std::vector<Quat> est_q;
  for (int i = 0; i <= 7; ++i) {
    const double t = 0.05 * i;
    est_t.push_back(t);
    double deg = 90.0;
    if (std::abs(t - 0.1) < 1e-9) deg = 2.0;
    if (std::abs(t - 0.2) < 1e-9) deg = 6.0;
    est_q.push_back(about(Vec3::UnitZ(), deg));
  }
  // t = 0.4 has no estimate within 10 ms (the last estimate is 0.35): unmatched.
  const AttitudeScore s = score_attitude(est_t, est_q, truth_t, truth_q, movement, 0.01);
  EXPECT_EQ(s.rmse.samples, 2u);
  EXPECT_EQ(s.unmatched, 1u);
  EXPECT_NEAR(s.rmse.heading_deg, std::sqrt((4.0 + 36.0) / 2.0), 1e-9);
  EXPECT_NEAR(s.rmse.inclination_deg, 0.0, 1e-6);
}

}  // namespace
}  // namespace imu::fusion
